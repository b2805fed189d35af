//! Run outputs that never lie: `--out` is checked before the first step, the run streams its
//! files into a fresh temporary folder beside `--out`, and that folder is renamed into place
//! only once it is complete. A failed or interrupted run leaves `--out` as it was.
//!
//! The observer [`RunRecorder`] writes `energy.csv` row by row (nothing is held in memory or
//! pre-allocated from the step count), stops the run on an interrupt (SIGINT/SIGTERM, see
//! [`request_interrupt`]) and on a blow-up:
//!
//! `growth = |E(t) − E(0)| / S`, `S = K₀ + Σᵢ |Uᵢ(y₀)| + ‖F(y₀, ẏ₀, 0)‖₂ · ℓ`,
//!
//! where `Uᵢ` are the forces' potentials and `ℓ` is the model's size: the diagonal of the
//! bounding box of `y₀` taken `dofs_per_node` at a time (at least `max |y₀ᵢ|`). A chain starting
//! at rest with zero energy still has a scale (its weight times its length). `S = 0` (nothing
//! moves, no force) falls back to 1 J. The run stops once `growth > G` (`--max-energy-growth`).

use crate::error::{PbmError, Result};
use crate::io::output::Num;
use crate::model::Model;
use crate::time::driver::Observer;
use crate::time::integrators::{State, StepStats};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Ask every running [`RunRecorder`] to stop at its next observation (signal-safe: one store).
pub fn request_interrupt() {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Whether an interrupt was requested.
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::Relaxed)
}

/// The environment variable naming a file (relative to the output folder, e.g. `energy.csv`,
/// `summary.json`, `frames/frame_00001.obj`) whose creation or writes fail: the test seam for
/// "an I/O error at any write leaves `--out` as it was".
pub const INJECT_FAILURE_ENV: &str = "PBM_INJECT_IO_FAILURE";

fn io_err(path: &Path, e: impl std::fmt::Display) -> PbmError {
    PbmError::Io { path: path.display().to_string(), reason: e.to_string() }
}

/// Refuse an `--out` that cannot become a folder holding only this run's files: an existing
/// file, a non-empty folder without `force`, or a path whose nearest existing ancestor is not a
/// writable folder. Touches nothing.
pub fn check_out(out: &Path, force: bool) -> Result<()> {
    if out.as_os_str().is_empty() {
        return Err(io_err(out, "an empty path is no output folder"));
    }
    match std::fs::metadata(out) {
        Ok(md) if !md.is_dir() => return Err(io_err(out, "exists and is not a folder; choose a folder for --out")),
        Ok(_) => {
            let mut entries = std::fs::read_dir(out).map_err(|e| io_err(out, e))?;
            if entries.next().is_some() && !force {
                return Err(PbmError::OutputNotEmpty { path: out.display().to_string() });
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(io_err(out, e)),
    }
    let parent = parent_of(out);
    let mut ancestor = parent.as_path();
    loop {
        match std::fs::metadata(ancestor) {
            Ok(md) if md.is_dir() => break,
            Ok(_) => return Err(io_err(ancestor, "is not a folder, so --out cannot be created under it")),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => match ancestor.parent() {
                Some(p) if !p.as_os_str().is_empty() => ancestor = p,
                _ => return Err(io_err(out, "no existing folder above it")),
            },
            Err(e) => return Err(io_err(ancestor, e)),
        }
    }
    let md = std::fs::metadata(ancestor).map_err(|e| io_err(ancestor, e))?;
    if md.permissions().readonly() {
        return Err(io_err(ancestor, "folder is read-only"));
    }
    Ok(())
}

fn parent_of(out: &Path) -> PathBuf {
    match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// A fresh temporary folder beside `--out` that becomes `--out` on [`Staging::commit`] and is
/// removed if dropped uncommitted (a failed run).
#[derive(Debug)]
pub struct Staging {
    out: PathBuf,
    tmp: PathBuf,
    force: bool,
    fail_at: Option<String>,
    committed: bool,
}

impl Staging {
    /// Check `out` ([`check_out`]), create its parents, and a fresh hidden folder beside it.
    pub fn begin(out: &Path, force: bool) -> Result<Staging> {
        check_out(out, force)?;
        let parent = parent_of(out);
        std::fs::create_dir_all(&parent).map_err(|e| io_err(&parent, e))?;
        let name = out.file_name().map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
        let fail_at = std::env::var(INJECT_FAILURE_ENV).ok();
        for k in 0..1000u32 {
            let tmp = parent.join(format!(".{name}.pbm-partial.{}.{k}", std::process::id()));
            match std::fs::create_dir(&tmp) {
                Ok(()) => return Ok(Staging { out: out.to_path_buf(), tmp, force, fail_at, committed: false }),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(io_err(&tmp, e)),
            }
        }
        Err(io_err(&parent, "no fresh temporary folder name"))
    }

    /// The temporary folder the run writes into.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// The final destination.
    pub fn out(&self) -> &Path {
        &self.out
    }

    fn injected(&self, rel: &str) -> bool {
        self.fail_at.as_deref() == Some(rel)
    }

    /// Create `rel` (a path relative to the folder) for buffered writing.
    pub fn create(&self, rel: &str) -> Result<StagedFile> {
        let path = self.tmp.join(rel);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        }
        let file = File::create(&path).map_err(|e| io_err(&path, e))?;
        Ok(StagedFile { w: BufWriter::new(file), fail: self.injected(rel), path })
    }

    /// Write `bytes` as the whole of `rel`.
    pub fn write(&self, rel: &str, bytes: &[u8]) -> Result<()> {
        let mut f = self.create(rel)?;
        f.write_all(bytes)?;
        f.finish()
    }

    /// Move the finished folder into place: `out` now holds exactly this run's files. With
    /// `force`, an old `out` is moved aside first and removed afterwards (never a mix of two runs).
    pub fn commit(mut self) -> Result<()> {
        if self.injected("commit") {
            return Err(io_err(&self.out, "injected failure"));
        }
        let exists = std::fs::symlink_metadata(&self.out).is_ok();
        if exists {
            let empty = std::fs::read_dir(&self.out).map(|mut d| d.next().is_none()).unwrap_or(false);
            if !empty && !self.force {
                return Err(PbmError::OutputNotEmpty { path: self.out.display().to_string() });
            }
            let old = self.tmp.with_extension("old");
            std::fs::rename(&self.out, &old).map_err(|e| io_err(&self.out, e))?;
            if let Err(e) = std::fs::rename(&self.tmp, &self.out) {
                let _ = std::fs::rename(&old, &self.out);
                return Err(io_err(&self.out, e));
            }
            let _ = std::fs::remove_dir_all(&old);
        } else {
            std::fs::rename(&self.tmp, &self.out).map_err(|e| io_err(&self.out, e))?;
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

/// A buffered file inside a [`Staging`] folder whose errors name the file.
#[derive(Debug)]
pub struct StagedFile {
    w: BufWriter<File>,
    fail: bool,
    path: PathBuf,
}

impl StagedFile {
    /// Append `bytes`.
    pub fn write_all(&mut self, bytes: &[u8]) -> Result<()> {
        if self.fail {
            return Err(io_err(&self.path, "injected failure"));
        }
        self.w.write_all(bytes).map_err(|e| io_err(&self.path, e))
    }

    /// Append formatted text (no allocation: straight into the buffer).
    pub fn write_fmt(&mut self, args: std::fmt::Arguments<'_>) -> Result<()> {
        if self.fail {
            return Err(io_err(&self.path, "injected failure"));
        }
        self.w.write_fmt(args).map_err(|e| io_err(&self.path, e))
    }

    /// Flush to the file.
    pub fn finish(mut self) -> Result<()> {
        self.w.flush().map_err(|e| io_err(&self.path, e))
    }
}

/// Why a run stopped early (for `summary.json`'s `status`).
pub fn status_of(e: &PbmError) -> &'static str {
    match e {
        PbmError::BlewUp { .. } | PbmError::NonFiniteState { .. } => "blew_up",
        PbmError::NewtonDidNotConverge { .. } => "newton_failed",
        PbmError::Interrupted { .. } => "interrupted",
        _ => "failed",
    }
}

/// The blow-up scale `S = K₀ + Σᵢ|Uᵢ(y₀)| + ‖F(y₀, ẏ₀, 0)‖₂·ℓ` of the module docs (1 J if zero).
pub fn energy_scale(model: &Model, y: &[f64], v: &[f64], t: f64) -> f64 {
    let k = model.kinetic_energy(y, v).abs();
    let u: f64 = model.forces.iter().filter_map(|f| f.potential(y)).map(f64::abs).sum();
    let mut f = vec![0.0; y.len()];
    model.force(y, v, t, &mut f);
    model.zero_fixed(&mut f);
    let fnorm = f.iter().map(|x| x * x).sum::<f64>().sqrt();
    let d = model.dofs_per_node.max(1);
    let mut diag2 = 0.0;
    for c in 0..d {
        let comp = y.iter().skip(c).step_by(d);
        let (lo, hi) = comp.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| (lo.min(x), hi.max(x)));
        if hi >= lo {
            diag2 += (hi - lo) * (hi - lo);
        }
    }
    let size = diag2.sqrt().max(y.iter().fold(0.0f64, |m, x| m.max(x.abs())));
    let s = k + u + fnorm * size;
    if s > 0.0 && s.is_finite() {
        s
    } else {
        1.0
    }
}

/// The observer of a CLI run: streams `t,kinetic,potential,total` rows to `energy.csv`, keeps the
/// last state (for a partial summary), and stops the run on an interrupt or a blow-up.
pub struct RunRecorder {
    csv: Option<StagedFile>,
    started: bool,
    max_growth: f64,
    scale: f64,
    /// Energy row `[t, K, U, K + U]` at the start and at the last observation.
    pub first: [f64; 4],
    pub last: [f64; 4],
    /// Steps observed after the start.
    pub steps: usize,
    /// The last observed state (`t`, `y`, `v`).
    pub t: f64,
    pub y: Vec<f64>,
    pub v: Vec<f64>,
}

impl RunRecorder {
    /// Write `energy.csv` into `staging` (header now) and stop past `max_growth`.
    pub fn new(staging: &Staging, model: &Model, max_growth: f64) -> Result<RunRecorder> {
        let mut csv = staging.create("energy.csv")?;
        csv.write_all(b"t,kinetic,potential,total\n")?;
        let n = model.ndof();
        Ok(RunRecorder {
            csv: Some(csv),
            started: false,
            max_growth,
            scale: 1.0,
            first: [0.0; 4],
            last: [0.0; 4],
            steps: 0,
            t: 0.0,
            y: vec![0.0; n],
            v: vec![0.0; n],
        })
    }

    /// The energy growth `|E − E₀| / S` at the last observation.
    pub fn growth(&self) -> f64 {
        (self.last[3] - self.first[3]).abs() / self.scale
    }

    /// Flush `energy.csv`.
    pub fn finish(&mut self) -> Result<()> {
        match self.csv.take() {
            Some(f) => f.finish(),
            None => Ok(()),
        }
    }
}

impl Observer for RunRecorder {
    fn observe(&mut self, model: &Model, s: &State, _stats: &StepStats) -> Result<()> {
        let first = !self.started;
        self.started = true;
        let k = model.kinetic_energy(&s.y, &s.v);
        let u = model.potential_energy(&s.y);
        let row = [s.t, k, u, k + u];
        if first {
            self.first = row;
            self.scale = energy_scale(model, &s.y, &s.v, s.t);
        } else {
            self.steps += 1;
        }
        self.last = row;
        self.t = s.t;
        self.y.copy_from_slice(&s.y);
        self.v.copy_from_slice(&s.v);
        if let Some(csv) = self.csv.as_mut() {
            writeln!(csv, "{},{},{},{}", Num(row[0]), Num(row[1]), Num(row[2]), Num(row[3]))?;
        }
        if !row.iter().all(|x| x.is_finite()) {
            return Err(PbmError::NonFiniteState { t: s.t, step: self.steps });
        }
        let growth = self.growth();
        if growth > self.max_growth {
            return Err(PbmError::BlewUp { step: self.steps, t: s.t, growth, limit: self.max_growth });
        }
        if interrupted() {
            return Err(PbmError::Interrupted { step: self.steps, t: s.t });
        }
        Ok(())
    }
}

/// Most bytes of an `energy.csv` row: four shortest round-trip numbers of ≤ 24 characters
/// (`-1.2345678901234567e-300`), three commas and the newline.
pub const ENERGY_ROW_BYTES: f64 = 100.0;

/// An upper estimate of what `pbm simulate` writes for `model` over `steps` steps with a frame
/// every `obj_every`: `energy.csv` (a row per step and the start), the frames
/// ([`crate::io::obj::frame_bytes`] each) and `summary.json` (its final state and velocity, 25
/// characters a number, and 16 KiB of settings and counters).
pub fn output_bytes(model: &crate::model::Model, steps: f64, obj_every: Option<usize>) -> f64 {
    let csv = ENERGY_ROW_BYTES * (steps + 1.0);
    let frames = match (obj_every, model.drawing.as_ref()) {
        (Some(k), Some(d)) if k > 0 => ((steps / k as f64).floor() + 1.0) * crate::io::obj::frame_bytes(d),
        _ => 0.0,
    };
    csv + frames + 50.0 * model.ndof() as f64 + 16384.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pbm-run-output-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn leftovers(dir: &Path) -> Vec<String> {
        std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains("pbm-partial"))
            .collect()
    }

    #[test]
    fn an_existing_file_or_a_full_folder_is_refused_before_anything_is_written() {
        let d = scratch("refuse");
        std::fs::write(d.join("file"), "x").unwrap();
        assert!(matches!(check_out(&d.join("file"), true), Err(PbmError::Io { .. })));
        assert!(matches!(check_out(&d.join("file/below"), false), Err(PbmError::Io { .. })));
        std::fs::create_dir(d.join("full")).unwrap();
        std::fs::write(d.join("full/a"), "x").unwrap();
        assert!(matches!(check_out(&d.join("full"), false), Err(PbmError::OutputNotEmpty { .. })));
        assert!(check_out(&d.join("full"), true).is_ok());
        assert!(check_out(&d.join("new/deeper"), false).is_ok());
        assert!(!d.join("new").exists(), "the check creates nothing");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_failed_write_leaves_the_old_folder_and_no_temporary_one() {
        let d = scratch("fail");
        let out = d.join("out");
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("energy.csv"), "old").unwrap();
        {
            let s = Staging::begin(&out, true).unwrap();
            s.write("energy.csv", b"new").unwrap();
            // summary.json cannot be created: a folder of that name is in the way
            std::fs::create_dir(s.path().join("summary.json")).unwrap();
            assert!(matches!(s.write("summary.json", b"{}"), Err(PbmError::Io { .. })));
        }
        assert_eq!(std::fs::read_to_string(out.join("energy.csv")).unwrap(), "old");
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), 1);
        assert!(leftovers(&d).is_empty(), "{:?}", leftovers(&d));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn force_replaces_the_old_folder_whole() {
        let d = scratch("force");
        let out = d.join("out");
        std::fs::create_dir_all(out.join("frames")).unwrap();
        std::fs::write(out.join("frames/frame_00010.obj"), "old").unwrap();
        let s = Staging::begin(&out, true).unwrap();
        s.write("energy.csv", b"new").unwrap();
        s.commit().unwrap();
        assert_eq!(std::fs::read_to_string(out.join("energy.csv")).unwrap(), "new");
        assert!(!out.join("frames").exists(), "nothing of the old run is left");
        assert!(std::fs::read_dir(&d).unwrap().count() == 1, "no temporary or old folder beside it");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn the_energy_scale_of_a_chain_at_rest_is_its_weight_times_its_size() {
        // chain n=4 starting horizontal at rest: K₀ = 0, and U(y₀) = 0 at zero height and rest
        // lengths, so S = ‖F(y₀)‖·ℓ with ‖F‖ = m·g·√(free nodes) and ℓ its length n·L
        let p = vec![("n".to_string(), "4".to_string())];
        let m = crate::physics::models::build("chain", &p).unwrap();
        let s = energy_scale(&m, &m.y0, &m.v0, 0.0);
        // four free particles at x = L..4L: ‖F‖ = m·g·√4, ℓ = max(3L bounding box, 4L) = 4L
        let expect = 0.1 * 9.81 * 2.0 * 0.4;
        assert!((s - expect).abs() < 1e-12 * expect, "S = {s}, expected {expect}");
    }
}
