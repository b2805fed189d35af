//! Newton's method inside the implicit integrators: iterations per step against `h` and the
//! stiffness `k`, the residual history of one step (quadratic convergence), and how far the
//! single-step semi-implicit result departs from the converged backward-Euler result.
//!
//! Also compares backward Euler's `--newton-jacobian` policies with the semi-implicit step
//! (iterations, factorisations, time and distance from converged backward Euler a step).
//!
//! Writes `iterations.csv`, `residuals.csv`, `departure.csv`, `policies.csv`, `summary.json` and figures into
//! `<reports>/newton/`.

use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use super::{FigureEntry, Report};
use crate::error::{PbmError, Result};
use crate::io::output;
use crate::io::plot::{Figure, Series};
use crate::model::Model;
use crate::time::driver::{self, RunConfig};
use crate::time::integrators::{self, NewtonSettings, State, Workspace};

/// What to sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Options {
    /// Models of the iteration sweep (each built with `k` overridden).
    pub models: Vec<String>,
    /// Implicit integrators of the iteration sweep.
    pub integrators: Vec<String>,
    /// Spring stiffnesses `k` (N/m).
    pub ks: Vec<f64>,
    /// Step sizes (s).
    pub hs: Vec<f64>,
    /// Simulated time of each sweep run (s).
    pub duration: f64,
    /// Chain stiffness of the residual-history step (N/m).
    pub residual_k: f64,
    /// Step size of the residual-history step (s).
    pub residual_h: f64,
    /// Relative Newton tolerance of the residual-history step.
    pub residual_rel_tol: f64,
    /// Steps of the run searched for the step with the most Newton iterations.
    pub residual_scan_steps: usize,
    /// Models of the semi-implicit vs backward-Euler comparison.
    pub departure_models: Vec<String>,
    /// Step sizes of that comparison (s).
    pub departure_hs: Vec<f64>,
    /// The common start state is reached by backward Euler (h = 1e-3) over this time (s).
    pub departure_settle: f64,
    /// Simulated time of the run comparison (s).
    pub departure_run: f64,
    /// Steps of each run of the Jacobian-policy comparison (`policies.csv`).
    pub policy_steps: usize,
    /// That comparison on small instances (the tests), else the sizes users run.
    pub policy_small: bool,
    /// Progress bar on stderr.
    pub progress: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            models: vec!["chain".into(), "cube".into()],
            integrators: vec!["backward-euler".into(), "implicit-midpoint".into(), "bdf2".into()],
            ks: vec![100.0, 1000.0, 10000.0],
            hs: log_space(1e-3, 1e-1, 7),
            duration: 1.0,
            residual_k: 1000.0,
            residual_h: 0.05,
            residual_rel_tol: 1e-13,
            residual_scan_steps: 20,
            departure_models: vec!["oscillator".into(), "chain".into(), "cube".into()],
            departure_hs: log_space(1e-3, 1e-1, 9),
            departure_settle: 0.3,
            departure_run: 1.0,
            policy_steps: 100,
            policy_small: false,
            progress: true,
        }
    }
}

impl Options {
    /// A few-second version for the tests.
    pub fn tiny() -> Options {
        Options {
            models: vec!["chain".into()],
            integrators: vec!["backward-euler".into()],
            ks: vec![100.0, 1000.0],
            hs: vec![1e-2, 3e-2, 1e-1],
            duration: 0.2,
            departure_models: vec!["oscillator".into(), "chain".into()],
            departure_hs: log_space(1e-3, 1e-1, 5),
            departure_settle: 0.1,
            departure_run: 0.2,
            policy_steps: 4,
            policy_small: true,
            progress: false,
            ..Options::default()
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Helpers shared by the experiments of this group
// ---------------------------------------------------------------------------------------------

/// `count` values from `lo` to `hi`, equally spaced in `log10`.
pub fn log_space(lo: f64, hi: f64, count: usize) -> Vec<f64> {
    if count <= 1 {
        return vec![lo];
    }
    let (a, b) = (lo.log10(), hi.log10());
    (0..count).map(|i| 10f64.powf(a + (b - a) * i as f64 / (count - 1) as f64)).collect()
}

/// One method on one model in the Jacobian-policy comparison (`policies.csv`).
#[derive(Debug, Clone, Serialize)]
pub struct PolicyRow {
    pub model: String,
    pub h: f64,
    /// `full-newton`, `every-step`, `reuse` (backward Euler with that `--newton-jacobian`) or
    /// `semi-implicit`.
    pub method: String,
    pub steps: usize,
    pub iterations_per_step: f64,
    pub factorizations_per_step: f64,
    /// Wall time of the method's steps alone (µs a step).
    pub us_per_step: f64,
    /// Largest `‖v − v_BE‖ / ‖v_BE‖` over the steps, `v_BE` converged backward Euler (full
    /// Newton) from the same state.
    pub max_rel_distance: f64,
}

/// Backward Euler with each Jacobian policy, and the semi-implicit step, on the damped chain, the
/// default cloth and a rod strand: each step from converged backward Euler's state (so that the
/// distance is one step's), the method's workspace kept across steps (as a run keeps it).
fn policies(opts: &Options) -> Result<Vec<PolicyRow>> {
    use crate::time::integrators::JacobianPolicy;
    let small = opts.policy_small;
    let cases: [(&str, &str, Vec<(&str, String)>, f64); 3] = [
        ("chain c=0.1", "chain", vec![("n", if small { "100" } else { "1000" }.into()), ("c", "0.1".into())], 1e-3),
        ("cloth (default)", "cloth", vec![("n", if small { "8" } else { "32" }.into())], 1.0 / 60.0),
        ("strand (rod)", "strand", vec![("elements", if small { "6" } else { "20" }.into())], 1e-3),
    ];
    let methods = [
        ("full-newton", "backward-euler", JacobianPolicy::EveryIteration),
        ("every-step", "backward-euler", JacobianPolicy::EveryStep),
        ("reuse", "backward-euler", JacobianPolicy::Reuse),
        ("semi-implicit", "semi-implicit", JacobianPolicy::EveryIteration),
    ];
    let mut rows = Vec::new();
    for (label, name, params, h) in cases {
        let model = build_model(name, &params)?;
        let reference = integrators::by_name("backward-euler", NewtonSettings::default())?;
        for (method, integrator, policy) in methods {
            let integ =
                integrators::by_name(integrator, NewtonSettings { jacobian: policy, ..NewtonSettings::default() })?;
            let mut ws = Workspace::new(&model, "auto")?;
            let mut ws_ref = Workspace::new(&model, "auto")?;
            integ.prepare(&model, &mut ws)?;
            let mut s = State::initial(&model);
            let (mut iterations, mut factorizations, mut wall, mut dist) = (0usize, 0usize, 0.0f64, 0.0f64);
            for _ in 0..opts.policy_steps {
                let mut be = s.clone();
                reference.step(&model, &mut be, h, &mut ws_ref)?;
                let mut t = s.clone();
                let t0 = std::time::Instant::now();
                let st = integ.step(&model, &mut t, h, &mut ws)?;
                wall += t0.elapsed().as_secs_f64();
                iterations += st.newton_iterations;
                factorizations += st.factorizations;
                let diff: Vec<f64> = t.v.iter().zip(&be.v).map(|(a, b)| a - b).collect();
                dist = dist.max(norm(&diff) / norm(&be.v).max(f64::MIN_POSITIVE));
                s = be;
            }
            let per = |x: f64| x / opts.policy_steps.max(1) as f64;
            rows.push(PolicyRow {
                model: label.into(),
                h,
                method: method.into(),
                steps: opts.policy_steps,
                iterations_per_step: per(iterations as f64),
                factorizations_per_step: per(factorizations as f64),
                us_per_step: per(wall) * 1e6,
                max_rel_distance: dist,
            });
        }
    }
    Ok(rows)
}

/// Least-squares slope of `log y` against `log x` over the points with both positive and finite.
pub fn fitted_exponent(points: &[(f64, f64)]) -> Option<f64> {
    let logs: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if logs.len() < 2 {
        return None;
    }
    let n = logs.len() as f64;
    let mx = logs.iter().map(|p| p.0).sum::<f64>() / n;
    let my = logs.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = logs.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = logs.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// The linear solver the experiments use for `model`: dense LU for small systems (the cube's
/// friction makes its system unsymmetric, and a sparse LU is slower than dense below a few
/// hundred unknowns), the automatic choice otherwise.
pub fn solver_for(model: &Model) -> &'static str {
    if model.ndof() <= 400 {
        "dense-lu"
    } else {
        "auto"
    }
}

/// Build a model with `key=value` overrides.
pub fn build_model(name: &str, overrides: &[(&str, String)]) -> Result<Model> {
    let o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
    crate::physics::models::build(name, &o)
}

/// A CSV file of text cells (the caller formats numbers), written atomically.
pub fn write_csv(path: &Path, header: &[&str], rows: &[Vec<String>]) -> Result<()> {
    let mut s = header.join(",");
    s.push('\n');
    for r in rows {
        s.push_str(&r.join(","));
        s.push('\n');
    }
    output::write_atomic(path, s.as_bytes())
}

/// A progress bar on stderr (hidden when `show` is false or stderr is not a terminal).
pub fn progress_bar(show: bool, len: usize, what: &str) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::with_draw_target(Some(len as u64), indicatif::ProgressDrawTarget::stderr());
    b.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    b.set_message(what.to_string());
    b
}

fn fmt_opt(x: Option<f64>) -> String {
    x.map_or_else(|| "n/a".to_string(), |v| format!("{v:.2}"))
}

fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

// ---------------------------------------------------------------------------------------------
// The measurements
// ---------------------------------------------------------------------------------------------

/// Newton iterations over one run.
#[derive(Debug, Clone, Serialize)]
pub struct IterationRow {
    pub model: String,
    pub integrator: String,
    pub k: f64,
    pub h: f64,
    pub steps: usize,
    /// `NaN` when the run failed.
    pub mean_iterations: f64,
    pub max_iterations: usize,
    /// `None`: the run finished; otherwise why it stopped.
    pub failure: Option<String>,
}

fn iteration_run(model: &str, integrator: &str, k: f64, h: f64, duration: f64) -> IterationRow {
    let steps = ((duration / h).round() as usize).max(1);
    let mut row = IterationRow {
        model: model.into(),
        integrator: integrator.into(),
        k,
        h,
        steps,
        mean_iterations: f64::NAN,
        max_iterations: 0,
        failure: None,
    };
    let result = build_model(model, &[("k", format!("{k}"))]).and_then(|m| {
        let integ = integrators::by_name(integrator, NewtonSettings::default())?;
        let cfg = RunConfig { solver: solver_for(&m).into(), ..RunConfig::new(h, steps) };
        driver::run(&m, integ.as_ref(), &cfg, &mut [])
    });
    match result {
        Ok(out) => {
            row.mean_iterations = out.stats.newton_iterations as f64 / out.stats.steps.max(1) as f64;
            row.max_iterations = out.stats.max_newton_iterations;
        }
        Err(e) => row.failure = Some(e.to_string()),
    }
    row
}

/// The residual history `‖r‖` after each Newton iteration of one step.
#[derive(Debug, Clone, Serialize)]
pub struct ResidualHistory {
    pub integrator: String,
    /// Index of the step (0-based) in the run.
    pub step: usize,
    pub residuals: Vec<f64>,
    /// `rates[i] = log(r[i+2]/r[i+1]) / log(r[i+1]/r[i])` (None when a residual is below the floor).
    pub rates: Vec<Option<f64>>,
}

/// Below this residual (N·s) round-off dominates; rates are not computed from such values.
pub const ROUND_OFF_FLOOR: f64 = 1e-13;

/// Measured convergence rates of a residual sequence.
pub fn convergence_rates(r: &[f64]) -> Vec<Option<f64>> {
    r.windows(3)
        .map(|w| {
            let ok = w.iter().all(|&x| x.is_finite() && x > ROUND_OFF_FLOOR);
            (ok && w[1] != w[0]).then(|| (w[2] / w[1]).ln() / (w[1] / w[0]).ln())
        })
        .collect()
}

/// Residual histories of one step of `integrators` on the chain, at the step (among the first
/// `scan` of a backward-Euler run) whose tight-tolerance backward-Euler solve takes the most iterations.
fn residual_histories(opts: &Options, names: &[&str]) -> Result<Vec<ResidualHistory>> {
    let m = build_model("chain", &[("k", format!("{}", opts.residual_k))])?;
    let tight = NewtonSettings {
        abs_tol: 0.0,
        rel_tol: opts.residual_rel_tol,
        max_iterations: 12,
        ..NewtonSettings::default()
    };
    let h = opts.residual_h;
    // The states of a backward-Euler run with default settings.
    let be = integrators::by_name("backward-euler", NewtonSettings::default())?;
    let mut ws = Workspace::new(&m, solver_for(&m))?;
    be.prepare(&m, &mut ws)?;
    let mut states = vec![State::initial(&m)];
    for _ in 1..opts.residual_scan_steps.max(1) {
        let mut s = states.last().expect("non-empty").clone();
        be.step(&m, &mut s, h, &mut ws)?;
        states.push(s);
    }
    let history = |name: &str, s: &State| -> Result<Vec<f64>> {
        let integ = integrators::by_name(name, tight)?;
        let mut ws = Workspace::new(&m, solver_for(&m))?;
        integ.prepare(&m, &mut ws)?;
        let mut s = s.clone();
        match integ.step(&m, &mut s, h, &mut ws) {
            // Not reaching a tolerance below round-off is expected: the history is what we want.
            Ok(_) | Err(PbmError::NewtonDidNotConverge { .. }) => Ok(ws.residual_history.clone()),
            Err(e) => Err(e),
        }
    };
    let mut best = (0, 0);
    for (j, s) in states.iter().enumerate() {
        let above = history("backward-euler", s)?.iter().filter(|&&r| r > ROUND_OFF_FLOOR).count();
        if above > best.1 {
            best = (j, above);
        }
    }
    names
        .iter()
        .map(|&name| {
            let residuals = history(name, &states[best.0])?;
            Ok(ResidualHistory {
                integrator: name.into(),
                step: best.0,
                rates: convergence_rates(&residuals),
                residuals,
            })
        })
        .collect()
}

/// Semi-implicit against converged backward Euler from one state.
#[derive(Debug, Clone, Serialize)]
pub struct DepartureRow {
    pub model: String,
    pub h: f64,
    /// ‖v_SI − v_BE‖/‖v_BE‖ after one step.
    pub one_step: f64,
    /// The same after `departure_run` seconds.
    pub run: f64,
}

fn departure(opts: &Options, model: &str) -> Result<Vec<DepartureRow>> {
    let m = build_model(model, &[])?;
    let settle_h = 1e-3;
    let settle_steps = (opts.departure_settle / settle_h).round() as usize;
    let be = integrators::by_name("backward-euler", NewtonSettings::default())?;
    let cfg = |h: f64, steps: usize| RunConfig { solver: solver_for(&m).into(), ..RunConfig::new(h, steps) };
    let start = driver::run(&m, be.as_ref(), &cfg(settle_h, settle_steps), &mut [])?.state;
    let converged = NewtonSettings { abs_tol: 1e-14, rel_tol: 1e-12, max_iterations: 60, ..NewtonSettings::default() };
    let run_v = |name: &str, h: f64, steps: usize| -> Result<Vec<f64>> {
        let integ = integrators::by_name(name, converged)?;
        Ok(driver::run_from(&m, integ.as_ref(), &cfg(h, steps), start.clone(), &mut [])?.state.v)
    };
    let rel = |a: &[f64], b: &[f64]| {
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        norm(&d) / norm(b)
    };
    Ok(opts
        .departure_hs
        .par_iter()
        .map(|&h| {
            let one = match (run_v("semi-implicit", h, 1), run_v("backward-euler", h, 1)) {
                (Ok(a), Ok(b)) => rel(&a, &b),
                _ => f64::NAN,
            };
            let steps = ((opts.departure_run / h).round() as usize).max(1);
            let run = match (run_v("semi-implicit", h, steps), run_v("backward-euler", h, steps)) {
                (Ok(a), Ok(b)) => rel(&a, &b),
                _ => f64::NAN,
            };
            DepartureRow { model: model.into(), h, one_step: one, run }
        })
        .collect())
}

/// Fitted slope of the one-step departure of a model over its `h` with departure above round-off.
fn departure_slope(rows: &[DepartureRow], run: bool) -> Option<f64> {
    let pts: Vec<(f64, f64)> =
        rows.iter().map(|r| (r.h, if run { r.run } else { r.one_step })).filter(|p| p.1 > 1e-12).collect();
    fitted_exponent(&pts)
}

#[derive(Serialize)]
struct Summary<'a> {
    experiment: &'static str,
    options: &'a Options,
    skipped: Vec<String>,
    iterations: &'a [IterationRow],
    residual_histories: &'a [ResidualHistory],
    /// Smallest asymptotic rate of the backward-Euler history (rates from residuals above the floor).
    min_asymptotic_rate: Option<f64>,
    departure: &'a [DepartureRow],
    departure_slopes: Vec<DepartureSlope>,
    /// The Jacobian-policy comparison (`policies.csv`).
    policies: &'a [PolicyRow],
}

#[derive(Serialize)]
struct DepartureSlope {
    model: String,
    one_step_slope: Option<f64>,
    run_slope: Option<f64>,
    min_one_step: f64,
    max_one_step: f64,
    min_run: f64,
    max_run: f64,
}

/// The rates of the asymptotic part: the last two computable ones.
pub fn asymptotic_rates(rates: &[Option<f64>]) -> Vec<f64> {
    let valid: Vec<f64> = rates.iter().flatten().copied().collect();
    valid[valid.len().saturating_sub(2)..].to_vec()
}

/// Run the experiment, writing into `reports_dir/newton/`.
pub fn run(opts: &Options, reports_dir: &Path) -> Result<Report> {
    let dir = reports_dir.join("newton");
    output::ensure_dir(&dir)?;
    let mut skipped = Vec::new();
    let mut figures = Vec::new();

    // 1. Iterations per step against h and k.
    let mut models = Vec::new();
    for name in &opts.models {
        match build_model(name, &[]) {
            Ok(_) => models.push(name.clone()),
            Err(e) => skipped.push(format!("model {name}: {e}")),
        }
    }
    let mut cases = Vec::new();
    for m in &models {
        for i in &opts.integrators {
            for &k in &opts.ks {
                for &h in &opts.hs {
                    cases.push((m.clone(), i.clone(), k, h));
                }
            }
        }
    }
    let bar = progress_bar(opts.progress, cases.len(), "newton: iteration sweep");
    let rows: Vec<IterationRow> = cases
        .par_iter()
        .map(|(m, i, k, h)| {
            let r = iteration_run(m, i, *k, *h, opts.duration);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    write_csv(
        &dir.join("iterations.csv"),
        &["model", "integrator", "k", "h", "steps", "mean_iterations", "max_iterations", "failed"],
        &rows
            .iter()
            .map(|r| {
                vec![
                    r.model.clone(),
                    r.integrator.clone(),
                    format!("{}", r.k),
                    format!("{}", r.h),
                    format!("{}", r.steps),
                    format!("{}", r.mean_iterations),
                    format!("{}", r.max_iterations),
                    format!("{}", u8::from(r.failure.is_some())),
                ]
            })
            .collect::<Vec<_>>(),
    )?;
    let lead = opts.integrators.first().cloned().unwrap_or_default();
    for m in &models {
        let mut fig = Figure::new(
            format!("Newton iterations per step, {lead}, {m}, {} s runs", opts.duration),
            "step h [s]",
            "Newton iterations per step [-]",
        );
        fig.x_log = true;
        for &k in &opts.ks {
            let sel: Vec<&IterationRow> =
                rows.iter().filter(|r| &r.model == m && r.integrator == lead && r.k == k).collect();
            fig.series.push(Series::line_and_points(
                format!("mean, k = {k} N/m"),
                sel.iter().map(|r| (r.h, r.mean_iterations)).collect(),
            ));
        }
        for &k in &opts.ks {
            let sel: Vec<&IterationRow> =
                rows.iter().filter(|r| &r.model == m && r.integrator == lead && r.k == k).collect();
            fig.series.push(Series::dashed(
                format!("max, k = {k} N/m"),
                sel.iter().filter(|r| r.failure.is_none()).map(|r| (r.h, r.max_iterations as f64)).collect(),
            ));
        }
        fig.save(&dir.join(format!("iterations_vs_h_{m}")))?;
        let sel: Vec<&IterationRow> = rows.iter().filter(|r| &r.model == m && r.integrator == lead).collect();
        let ok: Vec<&&IterationRow> = sel.iter().filter(|r| r.failure.is_none()).collect();
        let worst = ok.iter().max_by(|a, b| a.mean_iterations.total_cmp(&b.mean_iterations));
        let best = ok.iter().min_by(|a, b| a.mean_iterations.total_cmp(&b.mean_iterations));
        let failed = sel.len() - ok.len();
        let caption = match (best, worst) {
            (Some(b), Some(w)) => format!(
                "{lead} on the {m} needs {:.2} Newton iterations per step on average at h = {:.3} s, k = {} N/m, rising to {:.2} (max {}) at h = {:.3} s, k = {} N/m: the larger the step, the further the state moves within it and the more nonlinear the solve. {failed} of {} runs did not converge within 25 iterations.",
                b.mean_iterations, b.h, b.k, w.mean_iterations, w.max_iterations, w.h, w.k, sel.len()
            ),
            _ => format!("No {lead} run on the {m} converged."),
        };
        figures.push(FigureEntry { file: format!("newton/iterations_vs_h_{m}"), title: fig.title.clone(), caption });
    }
    // Against k at the step size nearest 1e-2.
    if let Some(&h_mid) =
        opts.hs.iter().min_by(|a, b| (a.ln() - 0.01f64.ln()).abs().total_cmp(&(b.ln() - 0.01f64.ln()).abs()))
    {
        let mut fig = Figure::new(
            format!("Newton iterations per step against stiffness, h = {h_mid:.3} s"),
            "spring stiffness k [N/m]",
            "mean Newton iterations per step [-]",
        );
        fig.x_log = true;
        let mut spread = Vec::new();
        for m in &models {
            for i in &opts.integrators {
                let pts: Vec<(f64, f64)> = rows
                    .iter()
                    .filter(|r| &r.model == m && &r.integrator == i && r.h == h_mid)
                    .map(|r| (r.k, r.mean_iterations))
                    .collect();
                if let (Some(first), Some(last)) = (pts.first(), pts.last()) {
                    spread.push((format!("{i} on the {m} {:.2} → {:.2}", first.1, last.1), last.1 - first.1));
                }
                fig.series.push(Series::line_and_points(format!("{i}, {m}"), pts));
            }
        }
        fig.save(&dir.join("iterations_vs_k"))?;
        let (k0, k1) = (opts.ks.first().copied().unwrap_or(0.0), opts.ks.last().copied().unwrap_or(0.0));
        figures.push(FigureEntry {
            file: "newton/iterations_vs_k".into(),
            title: fig.title.clone(),
            caption: format!(
                "Mean Newton iterations per step from k = {k0} to k = {k1} N/m at h = {h_mid:.3} s: {}. The count rises with k in {} of {} cases (a stiffer spring turns further within one step) and falls in the others (a stiff body deforms less, so the step is closer to linear).",
                spread.iter().map(|s| s.0.clone()).collect::<Vec<_>>().join("; "),
                spread.iter().filter(|s| s.1 > 0.0).count(),
                spread.len()
            ),
        });
    }

    // 2. Residual history of one step.
    let histories = residual_histories(opts, &["backward-euler", "implicit-midpoint"])?;
    let mut res_rows = Vec::new();
    for hist in &histories {
        for (i, r) in hist.residuals.iter().enumerate() {
            let rate = if i >= 2 { hist.rates[i - 2] } else { None };
            res_rows.push(vec![
                hist.integrator.clone(),
                format!("{}", hist.step),
                format!("{}", i + 1),
                format!("{r}"),
                rate.map_or("".to_string(), |v| format!("{v}")),
            ]);
        }
    }
    write_csv(
        &dir.join("residuals.csv"),
        &["integrator", "step", "newton_iteration", "residual_norm", "rate"],
        &res_rows,
    )?;
    let mut fig = Figure::new(
        format!("Newton residual within one step, chain k = {} N/m, h = {} s", opts.residual_k, opts.residual_h),
        "Newton iteration [-]",
        "residual ‖r‖₂ [N·s]",
    );
    fig.y_log = true;
    for hist in &histories {
        fig.series.push(Series::line_and_points(
            format!("{} (step {})", hist.integrator, hist.step),
            hist.residuals.iter().enumerate().map(|(i, &r)| ((i + 1) as f64, r)).collect(),
        ));
    }
    let n_max = histories.iter().map(|h| h.residuals.len()).max().unwrap_or(1) as f64;
    fig.series
        .push(Series::dashed("round-off floor 1e-13 N·s", vec![(1.0, ROUND_OFF_FLOOR), (n_max, ROUND_OFF_FLOOR)]));
    fig.save(&dir.join("residual_history"))?;
    let be_hist = &histories[0];
    let asym = asymptotic_rates(&be_hist.rates);
    let min_rate = asym.iter().copied().reduce(f64::min);
    let rate_list: Vec<String> = be_hist.rates.iter().flatten().map(|r| format!("{r:.2}")).collect();
    figures.push(FigureEntry {
        file: "newton/residual_history".into(),
        title: fig.title.clone(),
        caption: format!(
            "Backward Euler's residual at step {} falls from {:.2e} to {:.2e} N·s in {} iterations (relative tolerance {:e}). The measured rates log(r_{{k+1}}/r_k)/log(r_k/r_{{k−1}}) are [{}]: quadratic convergence (rate 2) once the iterate is close.",
            be_hist.step,
            be_hist.residuals.first().copied().unwrap_or(f64::NAN),
            be_hist.residuals.last().copied().unwrap_or(f64::NAN),
            be_hist.residuals.len(),
            opts.residual_rel_tol,
            rate_list.join(", ")
        ),
    });

    // 3. Semi-implicit against converged backward Euler.
    let mut dep = Vec::new();
    for name in &opts.departure_models {
        match departure(opts, name) {
            Ok(rows) => dep.extend(rows),
            Err(e) => skipped.push(format!("departure on {name}: {e}")),
        }
    }
    write_csv(
        &dir.join("departure.csv"),
        &["model", "h", "one_step_rel_diff", "run_rel_diff"],
        &dep.iter()
            .map(|r| vec![r.model.clone(), format!("{}", r.h), format!("{}", r.one_step), format!("{}", r.run)])
            .collect::<Vec<_>>(),
    )?;
    let mut fig =
        Figure::new("Semi-implicit against converged backward Euler", "step h [s]", "‖v_SI − v_BE‖ / ‖v_BE‖ [-]");
    fig.x_log = true;
    fig.y_log = true;
    let mut slopes = Vec::new();
    let dep_models: Vec<String> =
        opts.departure_models.iter().filter(|m| dep.iter().any(|r| &r.model == *m)).cloned().collect();
    for m in &dep_models {
        let sel: Vec<DepartureRow> = dep.iter().filter(|r| &r.model == m).cloned().collect();
        let s1 = departure_slope(&sel, false);
        let s2 = departure_slope(&sel, true);
        let max1 = sel.iter().map(|r| r.one_step).fold(0.0, f64::max);
        let label = |what: &str, s: Option<f64>| match s {
            Some(s) => format!("{m}, {what} (slope {s:.2})"),
            None if max1 == 0.0 => format!("{m}, {what} (exactly 0: not drawn)"),
            None => format!("{m}, {what} (round-off)"),
        };
        fig.series
            .push(Series::line_and_points(label("one step", s1), sel.iter().map(|r| (r.h, r.one_step)).collect()));
        fig.series.push(Series::dashed(
            label(&format!("{} s run", opts.departure_run), s2),
            sel.iter().map(|r| (r.h, r.run)).collect(),
        ));
        let min_of =
            |f: fn(&DepartureRow) -> f64| sel.iter().map(f).filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min);
        let max_of = |f: fn(&DepartureRow) -> f64| sel.iter().map(f).filter(|v| v.is_finite()).fold(0.0, f64::max);
        slopes.push(DepartureSlope {
            model: m.clone(),
            one_step_slope: s1,
            run_slope: s2,
            min_one_step: min_of(|r| r.one_step),
            max_one_step: max1,
            min_run: min_of(|r| r.run),
            max_run: max_of(|r| r.run),
        });
    }
    fig.save(&dir.join("departure"))?;
    let describe: Vec<String> =
        slopes
            .iter()
            .map(|s| match s.one_step_slope {
                Some(v) => format!(
                "{} {:.1e} to {:.1e} for one step (fitted slope {v:.2}) and {:.1e} to {:.1e} after the run (slope {})",
                s.model, s.min_one_step, s.max_one_step, s.min_run, s.max_run, fmt_opt(s.run_slope)
            ),
                None if s.max_one_step == 0.0 => {
                    format!("{} exactly 0 at every h (one Newton step solves a linear model exactly)", s.model)
                }
                None => format!(
                    "{} at most {:.1e} (round-off: one Newton step solves a linear model exactly)",
                    s.model, s.max_one_step
                ),
            })
            .collect();
    figures.push(FigureEntry {
        file: "newton/departure".into(),
        title: fig.title.clone(),
        caption: format!(
            "Relative velocity difference between the single-Newton-step semi-implicit result and converged backward Euler from the same state: {}. One step departs more as h grows on the nonlinear models, since only the first Newton iterate is kept; over a run with contact small differences are amplified to O(1).",
            describe.join("; ")
        ),
    });

    let policy_rows = match policies(opts) {
        Ok(rows) => rows,
        Err(e) => {
            skipped.push(format!("Jacobian policies: {e}"));
            Vec::new()
        }
    };
    write_csv(
        &dir.join("policies.csv"),
        &[
            "model",
            "h",
            "method",
            "steps",
            "iterations_per_step",
            "factorizations_per_step",
            "us_per_step",
            "max_rel_distance",
        ],
        &policy_rows
            .iter()
            .map(|r| {
                vec![
                    r.model.clone(),
                    format!("{}", r.h),
                    r.method.clone(),
                    r.steps.to_string(),
                    format!("{:.3}", r.iterations_per_step),
                    format!("{:.3}", r.factorizations_per_step),
                    format!("{:.1}", r.us_per_step),
                    format!("{:.3e}", r.max_rel_distance),
                ]
            })
            .collect::<Vec<_>>(),
    )?;

    let summary = Summary {
        experiment: "newton",
        options: opts,
        skipped: skipped.clone(),
        iterations: &rows,
        residual_histories: &histories,
        min_asymptotic_rate: min_rate,
        departure: &dep,
        departure_slopes: slopes,
        policies: &policy_rows,
    };
    output::write_json(&dir.join("summary.json"), &summary)?;
    for s in &skipped {
        eprintln!("newton: skipped {s}");
    }
    Ok(Report {
        experiment: "newton".into(),
        figures,
        data: ["iterations.csv", "residuals.csv", "departure.csv", "policies.csv", "summary.json"]
            .iter()
            .map(|f| format!("newton/{f}"))
            .collect(),
    })
}
