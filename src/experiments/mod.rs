//! Experiments: measurements of how each integrator behaves on each model, written as data
//! (CSV, `summary.json`) and figures (PNG + SVG) into `reports/<experiment>/`.
//!
//! Each experiment is a module with an `Options` struct (sweep ranges, models; `Default` is the
//! size the committed reports use, `tiny()` the size the tests use) and a `run(&Options, &Path)`
//! that returns a [`Report`]. The binaries under `experiments/` parse options and call `run`;
//! `reports` runs them all and writes `reports/README.md` from the returned captions.

use serde::Serialize;

/// A figure written by an experiment, with a caption whose numbers come from the measured data.
#[derive(Debug, Clone, Serialize)]
pub struct FigureEntry {
    /// Path relative to `reports/` without extension (both `.png` and `.svg` exist).
    pub file: String,
    pub title: String,
    /// Two or three sentences, numbers generated from the data.
    pub caption: String,
}

/// What an experiment returns: its figures and data files, for the reports index.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub experiment: String,
    pub figures: Vec<FigureEntry>,
    /// Data files relative to `reports/`.
    pub data: Vec<String>,
}

/// Models every experiment runs over, at sizes that keep the sweeps fast. The hair strand is
/// left out of the default sweeps (its stretch mode puts explicit limits near 1e-7 s, so its
/// bisections and 20-s horizons alone cost minutes); add it with `--models strand`.
pub fn default_models() -> Vec<(String, Vec<(String, String)>)> {
    let p = |pairs: &[(&str, &str)]| pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    vec![
        ("oscillator".into(), vec![]),
        ("chain".into(), vec![]),
        ("cube".into(), vec![]),
        ("cloth".into(), p(&[("n", "6"), ("pins", "top-edge")])),
    ]
}
pub mod blowup;
pub mod cloth_perf;
pub mod cloth_render;
pub mod convergence;
pub mod energy_drift;
pub mod head;
pub mod newton;
pub mod peers;
pub mod scaling;
pub mod space_convergence;
pub mod stability;
pub mod strand;

/// Drive one experiment from its binary: run it, print each figure's file and caption on stdout,
/// and the wall time on stderr.
pub fn run_from_binary(name: &str, run: impl FnOnce() -> crate::Result<Report>) -> crate::Result<Report> {
    let start = std::time::Instant::now();
    let report = run()?;
    for f in &report.figures {
        println!("{}: {}", f.file, f.caption);
    }
    eprintln!("{name}: done in {:.1} s", start.elapsed().as_secs_f64());
    Ok(report)
}
