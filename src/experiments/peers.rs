//! Time per step of the damped chain beside the peer programs (diffsol and russell_ode, in
//! `../shared/peers/`), measured in one run on one machine, with the ratios and a check that
//! every program reached the same state.
//!
//! The chain contract: particle 0 pinned at the origin, free particles `i = 1..n` of mass `m` at
//! `(iL, 0, 0)` at rest, springs `k` of rest length `L` with damping `c` along each spring,
//! gravity `−g·ẑ`; backward Euler at a fixed `h` for `steps` steps. Each program times its steps
//! alone (set-up excluded); the figure is the median over `repeats` runs. Not part of the main
//! job or of CI: `scripts/peers.sh` builds the peers and runs this.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use serde::Serialize;

use super::newton::{build_model, fitted_exponent, write_csv};
use super::{FigureEntry, Report};
use crate::error::{PbmError, Result};
use crate::io::output;
use crate::io::plot::{Figure, Series};
use crate::time::integrators::{self, NewtonSettings, State, Workspace};

/// What to time.
#[derive(Debug, Clone, Serialize)]
pub struct Options {
    /// Free particles of each chain (3n positions).
    pub ns: Vec<usize>,
    pub k: f64,
    pub m: f64,
    pub l: f64,
    pub c: f64,
    pub g: f64,
    pub h: f64,
    pub steps: usize,
    /// Runs per program and size; the median time per step is reported.
    pub repeats: usize,
    /// The diffsol peer's binary (`diffsol_chain3d`), if built.
    pub diffsol: Option<PathBuf>,
    /// The russell peer's binary (`russell_chain3d`), if built.
    pub russell: Option<PathBuf>,
    /// Russell's full Newton refactorises every iteration: timed only up to this `n`.
    pub russell_full_max_n: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            ns: vec![100, 300, 1000, 3000, 10000],
            k: 100.0,
            m: 0.1,
            l: 0.1,
            c: 0.1,
            g: 9.81,
            h: 1e-3,
            steps: 200,
            repeats: 3,
            diffsol: None,
            russell: None,
            russell_full_max_n: 3000,
        }
    }
}

/// One program at one size.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    pub program: String,
    pub n: usize,
    /// Median over the repeats of the time per step (µs); NaN if it failed.
    pub us_per_step: f64,
    pub us_per_step_min: f64,
    pub newton_iterations: Option<u64>,
    /// Largest distance of a particle's final position from pbm's backward Euler, over `n·L`.
    pub distance_from_pbm: Option<f64>,
    pub failure: Option<String>,
}

/// A pbm variant: its label, integrator and Newton settings.
fn pbm_variants() -> Vec<(&'static str, &'static str)> {
    vec![("pbm backward Euler", "backward-euler"), ("pbm semi-implicit", "semi-implicit")]
}

/// Run pbm's `integrator` on the chain of `n` once: (µs a step, Newton iterations, free positions).
fn run_pbm(opts: &Options, n: usize, integrator: &str) -> Result<(f64, u64, Vec<f64>)> {
    let s = |x: f64| format!("{x}");
    let model = build_model(
        "chain",
        &[
            ("n", n.to_string()),
            ("k", s(opts.k)),
            ("m", s(opts.m)),
            ("L", s(opts.l)),
            ("c", s(opts.c)),
            ("g", s(opts.g)),
        ],
    )?;
    let method = integrators::by_name(integrator, NewtonSettings::default())?;
    let mut ws = Workspace::new(&model, "auto")?;
    method.prepare(&model, &mut ws)?;
    let mut state = State::initial(&model);
    let mut iterations = 0u64;
    let start = Instant::now();
    for _ in 0..opts.steps {
        let st = method.step(&model, &mut state, opts.h, &mut ws)?;
        iterations += st.newton_iterations as u64;
    }
    let us = 1e6 * start.elapsed().as_secs_f64() / opts.steps as f64;
    // The state holds the free particles 1..n, as the peers' `x_end` does.
    Ok((us, iterations, state.y.clone()))
}

/// Run a peer binary once: (µs a step, Newton iterations, free positions).
fn run_peer(binary: &Path, opts: &Options, n: usize, flags: &[&str]) -> Result<(f64, u64, Vec<f64>)> {
    let fail = |reason: String| PbmError::InvalidSetting {
        what: "peer program",
        requirement: "a program that exits 0 and prints one JSON line",
        value: format!("{}: {reason}", binary.display()),
    };
    let args: Vec<String> = [n as f64, opts.k, opts.m, opts.l, opts.c, opts.g, opts.h, opts.steps as f64]
        .iter()
        .enumerate()
        .map(|(i, x)| if i == 0 || i == 7 { format!("{}", *x as usize) } else { format!("{x}") })
        .collect();
    let out = Command::new(binary).args(&args).args(flags).output().map_err(|e| fail(e.to_string()))?;
    if !out.status.success() {
        return Err(fail(format!(
            "exit {}: {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("")
        )));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line =
        text.lines().rev().find(|l| l.trim_start().starts_with('{')).ok_or_else(|| fail("no JSON line".into()))?;
    let v: serde_json::Value = serde_json::from_str(line).map_err(|e| fail(e.to_string()))?;
    let us = v["us_per_step"].as_f64().ok_or_else(|| fail("no us_per_step".into()))?;
    let iterations = v["newton_iterations"].as_u64().unwrap_or(0);
    let x: Vec<f64> =
        v["x_end"].as_array().ok_or_else(|| fail("no x_end".into()))?.iter().filter_map(|x| x.as_f64()).collect();
    if x.len() != 3 * n {
        return Err(fail(format!("x_end has {} numbers, expected {}", x.len(), 3 * n)));
    }
    Ok((us, iterations, x))
}

/// Largest particle distance between two sets of free positions, over the chain's length.
fn distance(a: &[f64], b: &[f64], length: f64) -> f64 {
    a.chunks_exact(3)
        .zip(b.chunks_exact(3))
        .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
        .fold(0.0, f64::max)
        / length
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Time one program `repeats` times; the reference positions give its distance from pbm.
fn time(
    program: &str,
    n: usize,
    opts: &Options,
    reference: Option<&[f64]>,
    mut run: impl FnMut() -> Result<(f64, u64, Vec<f64>)>,
) -> (Timing, Option<Vec<f64>>) {
    let mut us = Vec::new();
    let mut last = None;
    let mut iterations = None;
    for _ in 0..opts.repeats.max(1) {
        match run() {
            Ok((t, it, x)) => {
                us.push(t);
                iterations = Some(it);
                last = Some(x);
            }
            Err(e) => {
                let t = Timing {
                    program: program.into(),
                    n,
                    us_per_step: f64::NAN,
                    us_per_step_min: f64::NAN,
                    newton_iterations: None,
                    distance_from_pbm: None,
                    failure: Some(e.to_string()),
                };
                return (t, None);
            }
        }
    }
    let length = n as f64 * opts.l;
    let distance_from_pbm = match (reference, &last) {
        (Some(r), Some(x)) => Some(distance(r, x, length)),
        _ => None,
    };
    let min = us.iter().copied().fold(f64::INFINITY, f64::min);
    (
        Timing {
            program: program.into(),
            n,
            us_per_step: median(us),
            us_per_step_min: min,
            newton_iterations: iterations,
            distance_from_pbm,
            failure: None,
        },
        last,
    )
}

#[derive(Serialize)]
struct Ratio {
    n: usize,
    peer: String,
    /// The peer's time per step over pbm backward Euler's (above 1: pbm is faster).
    peer_over_pbm_backward_euler: f64,
}

#[derive(Serialize)]
struct Summary<'a> {
    experiment: &'static str,
    timings_machine_dependent: bool,
    options: &'a Options,
    timings: &'a [Timing],
    ratios: &'a [Ratio],
    exponents: Vec<(String, Option<f64>)>,
}

/// Run the comparison, writing into `reports_dir/peers/`.
pub fn run(opts: &Options, reports_dir: &Path) -> Result<Report> {
    let dir = reports_dir.join("peers");
    output::ensure_dir(&dir)?;
    let mut timings = Vec::new();
    for &n in &opts.ns {
        eprintln!("peers: n = {n}");
        let mut reference: Option<Vec<f64>> = None;
        for (label, integrator) in pbm_variants() {
            let (t, x) = time(label, n, opts, reference.as_deref(), || run_pbm(opts, n, integrator));
            if integrator == "backward-euler" {
                reference = x;
            }
            timings.push(t);
        }
        let r = reference.as_deref();
        if let Some(b) = &opts.diffsol {
            timings.push(time("diffsol (Jacobian reused)", n, opts, r, || run_peer(b, opts, n, &[])).0);
            timings.push(
                time("diffsol (Jacobian every step)", n, opts, r, || run_peer(b, opts, n, &["--jac-every-step"])).0,
            );
        }
        if let Some(b) = &opts.russell {
            timings
                .push(time("russell (modified Newton)", n, opts, r, || run_peer(b, opts, n, &["--modified-newton"])).0);
            if n <= opts.russell_full_max_n {
                timings.push(time("russell (full Newton)", n, opts, r, || run_peer(b, opts, n, &[])).0);
            }
        }
    }
    let programs: Vec<String> = {
        let mut p: Vec<String> = Vec::new();
        for t in &timings {
            if !p.contains(&t.program) {
                p.push(t.program.clone());
            }
        }
        p
    };
    let num = |x: f64| output::Num(x).to_string();
    write_csv(
        &dir.join("timings.csv"),
        &["program", "n", "dofs", "us_per_step", "us_per_step_min", "newton_iterations", "distance_from_pbm", "failed"],
        &timings
            .iter()
            .map(|t| {
                vec![
                    format!("\"{}\"", t.program),
                    t.n.to_string(),
                    (3 * t.n).to_string(),
                    num(t.us_per_step),
                    num(t.us_per_step_min),
                    t.newton_iterations.map_or(String::new(), |i| i.to_string()),
                    t.distance_from_pbm.map_or(String::new(), num),
                    u8::from(t.failure.is_some()).to_string(),
                ]
            })
            .collect::<Vec<_>>(),
    )?;
    let pbm_be =
        |n: usize| timings.iter().find(|t| t.n == n && t.program == "pbm backward Euler").map(|t| t.us_per_step);
    let ratios: Vec<Ratio> = timings
        .iter()
        .filter(|t| !t.program.starts_with("pbm") && t.failure.is_none())
        .filter_map(|t| {
            pbm_be(t.n).map(|p| Ratio {
                n: t.n,
                peer: t.program.clone(),
                peer_over_pbm_backward_euler: t.us_per_step / p,
            })
        })
        .collect();

    let mut fig = Figure::new(
        format!("Damped chain, backward Euler, h = {} s: time per step beside the peers", opts.h),
        "free particles n [-]",
        "time per step [µs] (median of runs)",
    );
    fig.x_log = true;
    fig.y_log = true;
    let mut exponents = Vec::new();
    for p in &programs {
        let pts: Vec<(f64, f64)> = timings
            .iter()
            .filter(|t| &t.program == p && t.failure.is_none())
            .map(|t| (t.n as f64, t.us_per_step))
            .collect();
        let e = fitted_exponent(&pts);
        exponents.push((p.clone(), e));
        let label = match e {
            Some(e) => format!("{p} (exponent {e:.2})"),
            None => p.clone(),
        };
        fig.series.push(Series::line_and_points(label, pts));
    }
    fig.save(&dir.join("peers_chain"))?;

    let mut md = String::from("# pbm beside the peers: the damped chain\n\n");
    md.push_str(&format!(
        "Generated by `scripts/peers.sh` (not part of the main job). Chain contract: k = {}, m = {}, L = {}, c = {}, g = {}, \
         backward Euler at h = {} s for {} steps; each program times its steps alone (set-up excluded), median of {} runs. \
         `distance` is the largest particle distance from pbm's backward Euler at the end, over the chain's length n·L.\n\n",
        opts.k, opts.m, opts.l, opts.c, opts.g, opts.h, opts.steps, opts.repeats
    ));
    md.push_str("![time per step against n](peers_chain.png)\n\n| program | n | µs a step | Newton iterations | distance | peer / pbm backward Euler |\n|---|---|---|---|---|---|\n");
    for t in &timings {
        let ratio = ratios
            .iter()
            .find(|r| r.n == t.n && r.peer == t.program)
            .map_or("–".to_string(), |r| format!("{:.1}", r.peer_over_pbm_backward_euler));
        let us = match &t.failure {
            Some(f) => format!("failed: {f}"),
            None => format!("{:.1}", t.us_per_step),
        };
        md.push_str(&format!(
            "| {} | {} | {us} | {} | {} | {ratio} |\n",
            t.program,
            t.n,
            t.newton_iterations.map_or("–".into(), |i| i.to_string()),
            t.distance_from_pbm.map_or("–".into(), |d| format!("{d:.1e}"))
        ));
    }
    output::write_atomic(&dir.join("README.md"), md.as_bytes())?;
    let summary = Summary {
        experiment: "peers",
        timings_machine_dependent: true,
        options: opts,
        timings: &timings,
        ratios: &ratios,
        exponents,
    };
    output::write_json(&dir.join("summary.json"), &summary)?;
    let n_quoted =
        if ratios.iter().any(|r| r.n == 1000) { 1000 } else { ratios.iter().map(|r| r.n).max().unwrap_or(0) };
    let caption = ratios
        .iter()
        .filter(|r| r.n == n_quoted)
        .map(|r| format!("{} {:.1}×", r.peer, r.peer_over_pbm_backward_euler))
        .collect::<Vec<_>>()
        .join(", ");
    Ok(Report {
        experiment: "peers".into(),
        figures: vec![FigureEntry {
            file: "peers/peers_chain".into(),
            title: fig.title.clone(),
            caption: if caption.is_empty() {
                "pbm alone: no peer program was given. Timings are machine-dependent.".to_string()
            } else {
                format!("Peer time per step over pbm backward Euler's at n = {n_quoted}: {caption}. Timings are machine-dependent.")
            },
        }],
        data: vec!["peers/timings.csv".into(), "peers/summary.json".into(), "peers/README.md".into()],
    })
}
