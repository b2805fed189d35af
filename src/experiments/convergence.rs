//! Convergence experiment: the error at a fixed time `T` against the step `h` for every
//! integrator, the fitted order `p` in `error ≈ C·h^p` (least squares in log-log, with the
//! slope's standard error), and work-precision diagrams (error against median wall time).
//!
//! Errors: the damped oscillator against [`crate::physics::models::oscillator::exact`],
//! `e = √((x − x*)² + ((ẋ − ẋ*)/ω)²)` with `ω = √(k/m)`; every other model against a reference
//! run (`reference_integrator` at `h_min / reference_factor`), `e = max_i |y_i − y*_i|`.
//!
//! Output: `reports/convergence/{errors.csv, summary.json, *.png, *.svg}`.

use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use super::stability::{
    check_integrators, csv_text, default_param, fit_loglog, params_cell, progress_bar, sci, LogLogFit,
};
use super::{FigureEntry, Report};
use crate::error::{PbmError, Result};
use crate::io::output;
use crate::io::plot::{Figure, LegendPosition, Series};
use crate::model::Model;
use crate::physics::models::{self, oscillator};
use crate::time::driver::{self, RunConfig};
use crate::time::integrators::{self, NewtonSettings};

/// What the convergence experiment runs.
#[derive(Debug, Clone, Serialize)]
pub struct Options {
    /// Models with overrides (the oscillator gets `c = oscillator_c` unless overridden).
    pub models: Vec<(String, Vec<(String, String)>)>,
    pub integrators: Vec<String>,
    pub oscillator_c: f64,
    /// Time at which the error is measured (s), per model kind.
    pub t_end_oscillator: f64,
    pub t_end_other: f64,
    /// Largest step (s) and number of halvings, per model kind: `h_i = h_largest / 2^i`.
    pub h_largest_oscillator: f64,
    pub h_largest_other: f64,
    pub h_count: usize,
    /// Reference run for models without a closed form.
    pub reference_integrator: String,
    pub reference_factor: usize,
    /// Linear solvers compared in the work-precision diagram (models other than the oscillator).
    pub solvers: Vec<String>,
    /// Integrators run with every solver in `solvers`.
    pub solver_integrators: Vec<String>,
    /// Repeats per timed run (the median wall time is reported).
    pub repeats: usize,
    pub progress: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            models: vec![("oscillator".into(), vec![]), ("chain".into(), vec![])],
            integrators: integrators::NAMES.iter().map(|s| s.to_string()).collect(),
            oscillator_c: 1.0,
            t_end_oscillator: 1.0,
            t_end_other: 0.5,
            h_largest_oscillator: 1e-3,
            h_largest_other: 1e-3,
            h_count: 5,
            reference_integrator: "implicit-midpoint".into(),
            reference_factor: 64,
            solvers: ["dense-lu", "sparse-cholesky", "sparse-lu", "cg"].iter().map(|s| s.to_string()).collect(),
            solver_integrators: vec!["backward-euler".into(), "implicit-midpoint".into()],
            repeats: 3,
            progress: true,
        }
    }
}

impl Options {
    /// A few-second version for the tests: the damped oscillator only.
    pub fn tiny() -> Options {
        Options {
            models: vec![("oscillator".into(), vec![])],
            integrators: [
                "explicit-euler",
                "symplectic-euler",
                "backward-euler",
                "semi-implicit",
                "implicit-midpoint",
                "bdf2",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect(),
            repeats: 1,
            progress: false,
            ..Options::default()
        }
    }
}

/// One measured point.
#[derive(Debug, Clone, Serialize)]
pub struct ErrorRow {
    pub model: String,
    pub integrator: String,
    /// The linear solver actually used.
    pub solver: String,
    /// The solver asked for (`auto` for the convergence series).
    pub solver_requested: String,
    pub h: f64,
    pub steps: usize,
    pub error: f64,
    /// Median over the repeats of the stepping loop's wall time (s).
    pub wall_s: f64,
    pub newton_iterations: usize,
    pub linear_iterations: usize,
}

/// The fitted order of one integrator on one model.
#[derive(Debug, Clone, Serialize)]
pub struct OrderRow {
    pub model: String,
    pub integrator: String,
    /// The integrator's declared order.
    pub declared: u32,
    pub fit: Option<LogLogFit>,
}

#[derive(Serialize)]
struct Summary<'a> {
    experiment: &'static str,
    definitions: Definitions,
    options: &'a Options,
    notes: &'a [String],
    orders: &'a [OrderRow],
    errors: &'a [ErrorRow],
    wall_s: f64,
}

#[derive(Serialize)]
struct Definitions {
    oscillator_error: &'static str,
    reference_error: &'static str,
    fitted_order: &'static str,
    wall_s: &'static str,
}

/// A model with its reference, its steps `h` and its end time.
type Case = (Model, Reference, Vec<f64>, f64);

/// The model's reference final state: the closed form (oscillator) or a fine reference run.
enum Reference {
    Oscillator { m: f64, k: f64, c: f64, x0: f64, v0: f64 },
    Run(Vec<f64>),
}

fn param(model: &Model, key: &str) -> f64 {
    model.params.iter().find(|(k, _)| k == key).and_then(|(_, v)| v.parse().ok()).unwrap_or(f64::NAN)
}

impl Reference {
    fn error(&self, y: &[f64], v: &[f64], t: f64) -> f64 {
        match self {
            Reference::Oscillator { m, k, c, x0, v0 } => {
                let (xe, ve) = oscillator::exact(*m, *k, *c, *x0, *v0, t);
                let omega = (k / m).sqrt();
                ((y[0] - xe).powi(2) + ((v[0] - ve) / omega).powi(2)).sqrt()
            }
            Reference::Run(r) => y.iter().zip(r).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max),
        }
    }
}

/// Run `integrator` with `solver` for `steps` steps of `h`, `repeats` times; the error and the
/// median wall time.
fn timed(
    model: &Model,
    reference: &Reference,
    integrator: &str,
    solver: &str,
    h: f64,
    steps: usize,
    repeats: usize,
) -> Result<ErrorRow> {
    let integ = integrators::by_name(integrator, NewtonSettings::default())?;
    let cfg = RunConfig { h, steps, solver: solver.to_string(), newton: NewtonSettings::default(), progress: false };
    let mut walls = Vec::new();
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let out = driver::run(model, integ.as_ref(), &cfg, &mut [])?;
        walls.push(out.wall_s);
        last = Some(out);
    }
    let out = last.expect("at least one repeat");
    walls.sort_by(|a, b| a.partial_cmp(b).unwrap());
    Ok(ErrorRow {
        model: model.name.clone(),
        integrator: integrator.to_string(),
        solver: out.solver.clone(),
        solver_requested: solver.to_string(),
        h,
        steps,
        error: reference.error(&out.state.y, &out.state.v, out.state.t),
        wall_s: walls[walls.len() / 2],
        newton_iterations: out.stats.newton_iterations,
        linear_iterations: out.stats.linear_iterations,
    })
}

/// Run the convergence experiment, writing into `reports_dir/convergence/`.
pub fn run(opts: &Options, reports_dir: &Path) -> Result<Report> {
    let start = std::time::Instant::now();
    check_integrators(&opts.integrators)?;
    check_integrators(&opts.solver_integrators)?;
    check_integrators(std::slice::from_ref(&opts.reference_integrator))?;
    for s in &opts.solvers {
        crate::linalg::solvers::validate_name(s)?;
    }
    if opts.h_count < 2 {
        return Err(PbmError::InvalidSetting {
            what: "h_count",
            requirement: "at least 2",
            value: opts.h_count.to_string(),
        });
    }
    let dir = reports_dir.join("convergence");
    output::ensure_dir(&dir)?;
    let mut notes = Vec::new();

    // Models and their references (reference runs in parallel).
    let mut built = Vec::new();
    for (name, overrides) in &opts.models {
        let p = if name == "oscillator" {
            default_param(overrides, "c", opts.oscillator_c.to_string())
        } else {
            overrides.clone()
        };
        match models::build(name, &p) {
            Ok(m) => built.push((name.clone(), p, m)),
            Err(e) => notes.push(format!("skipped model {name}: {e}")),
        }
    }
    let setups: Vec<std::result::Result<Case, String>> = built
        .into_par_iter()
        .map(|(name, p, m)| {
            let osc = name == "oscillator";
            let (t_end, h0) = if osc {
                (opts.t_end_oscillator, opts.h_largest_oscillator)
            } else {
                (opts.t_end_other, opts.h_largest_other)
            };
            let hs: Vec<f64> = (0..opts.h_count).map(|i| h0 / 2f64.powi(i as i32)).collect();
            let reference = if osc {
                Reference::Oscillator {
                    m: param(&m, "m"),
                    k: param(&m, "k"),
                    c: param(&m, "c"),
                    x0: param(&m, "x0"),
                    v0: param(&m, "v0"),
                }
            } else {
                let h_ref = hs[hs.len() - 1] / opts.reference_factor.max(1) as f64;
                let steps = (t_end / h_ref).round() as usize;
                let integ = integrators::by_name(&opts.reference_integrator, NewtonSettings::default())
                    .map_err(|e| e.to_string())?;
                let mut cfg = RunConfig::new(h_ref, steps);
                cfg.progress = opts.progress;
                let out = driver::run(&m, integ.as_ref(), &cfg, &mut [])
                    .map_err(|e| format!("reference run for {name} failed: {e}"))?;
                Reference::Run(out.state.y)
            };
            let _ = params_cell(&p);
            Ok((m, reference, hs, t_end))
        })
        .collect();
    let mut cases = Vec::new();
    for s in setups {
        match s {
            Ok(c) => cases.push(c),
            Err(e) => notes.push(e),
        }
    }

    // Timed runs, one at a time so that the wall times do not compete for cores.
    let mut jobs: Vec<(usize, String, String, f64)> = Vec::new();
    for (ci, (m, _, hs, _)) in cases.iter().enumerate() {
        for integ in &opts.integrators {
            for &h in hs {
                jobs.push((ci, integ.clone(), "auto".into(), h));
            }
        }
        if m.name != "oscillator" {
            for integ in &opts.solver_integrators {
                for s in &opts.solvers {
                    for &h in hs {
                        jobs.push((ci, integ.clone(), s.clone(), h));
                    }
                }
            }
        }
    }
    let bar = progress_bar(jobs.len(), "convergence: timed runs", opts.progress);
    let mut rows = Vec::new();
    for (ci, integ, solver, h) in &jobs {
        let (m, reference, _, t_end) = &cases[*ci];
        let steps = (t_end / h).round() as usize;
        match timed(m, reference, integ, solver, *h, steps, opts.repeats) {
            Ok(r) => rows.push(r),
            Err(e) => notes.push(format!("{} / {integ} / {solver} / h = {h}: {e}", m.name)),
        }
        bar.inc(1);
    }
    bar.finish_and_clear();

    // errors.csv
    let header = [
        "model",
        "integrator",
        "solver",
        "solver_requested",
        "h",
        "steps",
        "error",
        "wall_s",
        "newton_iterations",
        "linear_iterations",
    ];
    let csv_rows: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                r.model.clone(),
                r.integrator.clone(),
                r.solver.clone(),
                r.solver_requested.clone(),
                format!("{}", r.h),
                r.steps.to_string(),
                format!("{:e}", r.error),
                format!("{:e}", r.wall_s),
                r.newton_iterations.to_string(),
                r.linear_iterations.to_string(),
            ]
        })
        .collect();
    output::write_atomic(&dir.join("errors.csv"), csv_text(&header, &csv_rows).as_bytes())?;

    // Orders and figures
    let mut orders = Vec::new();
    let mut figures = Vec::new();
    for (m, _, hs, t_end) in &cases {
        let name = &m.name;
        let conv: Vec<&ErrorRow> = rows.iter().filter(|r| &r.model == name && r.solver_requested == "auto").collect();
        let title = format!("Convergence at t = {t_end} s: {name}");
        let y_label = if name == "oscillator" {
            "error √((x − x*)² + ((ẋ − ẋ*)/ω)²) [m]"
        } else {
            "error max_i |y_i − y*_i| [m]"
        };
        let mut fig = Figure::new(title.clone(), "step h [s]", y_label);
        fig.x_log = true;
        fig.y_log = true;
        fig.legend = LegendPosition::LowerRight;
        let mut parts = Vec::new();
        let mut anchors: [Option<(f64, f64)>; 2] = [None, None];
        for integ in &opts.integrators {
            let pts: Vec<(f64, f64)> = conv.iter().filter(|r| &r.integrator == integ).map(|r| (r.h, r.error)).collect();
            if pts.is_empty() {
                continue;
            }
            let declared = integrators::by_name(integ, NewtonSettings::default())?.order();
            let fit = fit_loglog(&pts);
            if let Some(f) = fit {
                parts.push(format!("{integ} {:.2} ± {:.2}", f.slope, f.slope_stderr));
            }
            let slot = if declared >= 2 { 1 } else { 0 };
            if anchors[slot].is_none() {
                anchors[slot] = pts.first().copied();
            }
            let label = match fit {
                Some(f) => format!("{integ} (p = {:.2})", f.slope),
                None => integ.clone(),
            };
            fig.series.push(Series::line_and_points(label, pts));
            orders.push(OrderRow { model: name.clone(), integrator: integ.clone(), declared, fit });
        }
        let h_lo = hs.iter().cloned().fold(f64::INFINITY, f64::min);
        for (slot, p) in [(0usize, 1.0f64), (1, 2.0)] {
            if let Some((h0, e0)) = anchors[slot] {
                let e = |h: f64| 2.0 * e0 * (h / h0).powf(p);
                fig.series.push(Series::dashed(format!("slope {p}"), vec![(h0, e(h0)), (h_lo, e(h_lo))]));
            }
        }
        let file = format!("convergence_{name}");
        fig.save(&dir.join(&file))?;
        let against = if name == "oscillator" {
            "the exact solution".to_string()
        } else {
            format!(
                "a reference run ({}) at h = {} s",
                opts.reference_integrator,
                sci(h_lo / opts.reference_factor as f64)
            )
        };
        let caption = format!(
            "Error at t = {t_end} s of the {name} against {against}, for h from {} to {} s. Fitted orders (least-squares log-log slope ± standard error): {}.",
            sci(h_lo),
            sci(hs[0]),
            parts.join(", ")
        );
        figures.push(FigureEntry { file: format!("convergence/{file}"), title, caption });

        // Work-precision across integrators
        let title = format!("Work-precision: {name}");
        let mut fig = Figure::new(title.clone(), "median wall time of the run [s]", y_label);
        fig.x_log = true;
        fig.y_log = true;
        let mut best: Vec<(String, f64, f64)> = Vec::new();
        for integ in &opts.integrators {
            let pts: Vec<(f64, f64)> =
                conv.iter().filter(|r| &r.integrator == integ).map(|r| (r.wall_s, r.error)).collect();
            if let Some(r) =
                conv.iter().filter(|r| &r.integrator == integ).min_by(|a, b| a.h.partial_cmp(&b.h).unwrap())
            {
                best.push((integ.clone(), r.error, r.wall_s));
            }
            if !pts.is_empty() {
                fig.series.push(Series::line_and_points(integ.clone(), pts));
            }
        }
        let file = format!("work_precision_{name}");
        fig.save(&dir.join(&file))?;
        best.sort_by(|a, b| a.1.partial_cmp(&b.1).unwrap());
        let caption = if let (Some(lo), Some(hi)) = (best.first(), best.last()) {
            format!(
                "Error against median wall time ({} repeats) of the {name} runs with the automatic solver. At the finest h = {} s the errors range from {} ({}, {} s) to {} ({}, {} s).",
                opts.repeats,
                sci(h_lo),
                sci(lo.1),
                lo.0,
                sci(lo.2),
                sci(hi.1),
                hi.0,
                sci(hi.2)
            )
        } else {
            format!("No completed runs for the {name}.")
        };
        figures.push(FigureEntry { file: format!("convergence/{file}"), title, caption });

        // Work-precision across solvers
        let solver_rows: Vec<&ErrorRow> =
            rows.iter().filter(|r| &r.model == name && r.solver_requested != "auto").collect();
        if !solver_rows.is_empty() {
            let title = format!("Work-precision by linear solver: {name}");
            let mut fig = Figure::new(title.clone(), "median wall time of the run [s]", y_label);
            fig.x_log = true;
            fig.y_log = true;
            let mut parts = Vec::new();
            for integ in &opts.solver_integrators {
                let mut times = Vec::new();
                for s in &opts.solvers {
                    let mine: Vec<&&ErrorRow> =
                        solver_rows.iter().filter(|r| &r.integrator == integ && &r.solver_requested == s).collect();
                    if mine.is_empty() {
                        continue;
                    }
                    if let Some(r) = mine.iter().min_by(|a, b| a.h.partial_cmp(&b.h).unwrap()) {
                        times.push(format!("{s} {} s", sci(r.wall_s)));
                    }
                    fig.series.push(Series::line_and_points(
                        format!("{integ} / {s}"),
                        mine.iter().map(|r| (r.wall_s, r.error)).collect(),
                    ));
                }
                if !times.is_empty() {
                    parts.push(format!("{integ}: {}", times.join(", ")));
                }
            }
            let file = format!("work_precision_solvers_{name}");
            fig.save(&dir.join(&file))?;
            let caption = format!(
                "The same runs of the {name} with each linear solver (errors agree across solvers up to the Newton tolerance). Median wall time at the finest h = {} s: {}.",
                sci(h_lo),
                parts.join("; ")
            );
            figures.push(FigureEntry { file: format!("convergence/{file}"), title, caption });
        }
    }

    let summary = Summary {
        experiment: "convergence",
        definitions: Definitions {
            oscillator_error: "e = sqrt((x(T) − x*(T))² + ((ẋ(T) − ẋ*(T))/ω)²), ω = sqrt(k/m), x* from models::oscillator::exact",
            reference_error: "e = max_i |y_i(T) − y*_i(T)| against reference_integrator at h_min/reference_factor",
            fitted_order: "least-squares slope of log10 e against log10 h over all h; slope_stderr = sqrt(Σ residual²/(n−2) / Σ(log h − mean)²)",
            wall_s: "median over `repeats` runs of the driver's stepping-loop wall time (runs executed one at a time)",
        },
        options: opts,
        notes: &notes,
        orders: &orders,
        errors: &rows,
        wall_s: start.elapsed().as_secs_f64(),
    };
    output::write_json(&dir.join("summary.json"), &summary)?;
    Ok(Report {
        experiment: "convergence".into(),
        figures,
        data: vec!["convergence/errors.csv".into(), "convergence/summary.json".into()],
    })
}
