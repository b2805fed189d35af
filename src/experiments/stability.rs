//! Stability experiment: the largest stable step `h_max` of every integrator on every model,
//! measured by bisection ([`crate::analysis::stability::search`]) and predicted by the spectral radius of
//! the integrator's own one-step map on the linearised model, swept over the stiffness `k` of
//! the oscillator and the chain; plus each integrator's stability region `{z = hλ : ρ(z) ≤ 1}`
//! for `ẏ = λy`, computed from the real integrator's `step_matrix` on a 1-dof linear model with
//! eigenvalues `λ, λ̄` (`m = 1`, `k = |λ|²`, `c = −2·Re λ`), with the measured limits marked.
//!
//! Output: `reports/stability/{limits.csv, regions.csv, summary.json, *.png, *.svg}`.

use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use super::{FigureEntry, Report};
use crate::analysis::stability::{self, StabilityOptions};
use crate::error::{PbmError, Result};
use crate::io::output;
use crate::io::plot::{Figure, LegendPosition, RegionPlot, Series};
use crate::model::mass::LumpedMass;
use crate::model::Model;
use crate::physics::forces::linear::LinearSpring;
use crate::physics::models;
use crate::time::integrators::{self, NewtonSettings};

/// What the stability experiment sweeps.
#[derive(Debug, Clone, Serialize)]
pub struct Options {
    /// Models with parameter overrides; `oscillator` and `chain` are swept over `k_values`.
    pub models: Vec<(String, Vec<(String, String)>)>,
    pub integrators: Vec<String>,
    /// Stiffnesses `k` (N/m) for the oscillator and the chain.
    pub k_values: Vec<f64>,
    /// Oscillator damping `c` (N·s/m), so that explicit Euler has a finite limit `h = c/k`.
    pub oscillator_c: f64,
    /// Chain spring damping `c` (N·s/m).
    pub chain_c: f64,
    /// Horizon of each trial run (s) for models with at most `large_dofs` dofs.
    pub t_end: f64,
    /// Shorter horizon (s) for larger models.
    pub t_end_large: f64,
    pub large_dofs: usize,
    /// Search range of `h` (s) and relative bisection width.
    pub h_min: f64,
    pub h_max: f64,
    pub rel_tol: f64,
    /// Largest first-order dimension for the dense predicted-limit analysis.
    pub max_dense: usize,
    /// Cells per axis of the stability-region pictures.
    pub region_resolution: usize,
    /// Most steps per trial run (stiff models: the horizon shrinks to `max_steps·h`).
    pub max_steps: usize,
    /// Progress bar on stderr.
    pub progress: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            models: super::default_models(),
            integrators: integrators::NAMES.iter().map(|s| s.to_string()).collect(),
            k_values: logspace(10.0, 1000.0, 5),
            oscillator_c: 4.0,
            chain_c: 0.5,
            t_end: 20.0,
            t_end_large: 2.0,
            large_dofs: 100,
            h_min: 1e-6,
            h_max: 1.0,
            rel_tol: 1e-3,
            max_dense: 200,
            region_resolution: 240,
            max_steps: 200_000,
            progress: true,
        }
    }
}

impl Options {
    /// A few-second version for the tests: the damped oscillator at k = 100 only.
    pub fn tiny() -> Options {
        Options {
            models: vec![("oscillator".into(), vec![])],
            integrators: ["explicit-euler", "symplectic-euler", "backward-euler", "implicit-midpoint", "bdf2"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            k_values: vec![100.0],
            region_resolution: 40,
            progress: false,
            ..Options::default()
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Helpers shared by this module's siblings (energy_drift, convergence)
// ---------------------------------------------------------------------------------------------

/// `n` values log-spaced from `a` to `b` inclusive.
pub fn logspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    if n <= 1 {
        return vec![a];
    }
    (0..n).map(|i| a * (b / a).powf(i as f64 / (n - 1) as f64)).collect()
}

/// A least-squares line `log10 y = intercept + slope·log10 x`, with the slope's standard error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LogLogFit {
    pub slope: f64,
    /// Standard error of the slope, `sqrt(Σr²/(n−2) / Σ(x−x̄)²)` (0 when n = 2).
    pub slope_stderr: f64,
    pub intercept: f64,
    pub points: usize,
}

/// Fit `log10 y` against `log10 x` over the points with both positive and finite.
pub fn fit_loglog(points: &[(f64, f64)]) -> Option<LogLogFit> {
    let p: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.log10(), y.log10()))
        .collect();
    if p.len() < 2 {
        return None;
    }
    let n = p.len() as f64;
    let mx = p.iter().map(|q| q.0).sum::<f64>() / n;
    let my = p.iter().map(|q| q.1).sum::<f64>() / n;
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let ssr: f64 = p.iter().map(|q| (q.1 - intercept - slope * q.0).powi(2)).sum();
    let slope_stderr = if p.len() > 2 { (ssr / (n - 2.0) / sxx).sqrt() } else { 0.0 };
    Some(LogLogFit { slope, slope_stderr, intercept, points: p.len() })
}

/// A CSV table with text cells (no quoting needed: cells never hold commas).
pub fn csv_text(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = header.join(",");
    s.push('\n');
    for r in rows {
        s.push_str(&r.join(","));
        s.push('\n');
    }
    s
}

/// A number in CSV: shortest round-trip form, empty when absent.
pub fn num(x: Option<f64>) -> String {
    x.map(|v| format!("{v}")).unwrap_or_default()
}

/// A number in a caption, three significant digits: `4.04e-2`.
pub fn sci(x: f64) -> String {
    format!("{x:.2e}")
}

/// A progress bar on stderr (hidden when `enabled` is false or stderr is not a terminal).
pub fn progress_bar(len: usize, msg: &str, enabled: bool) -> indicatif::ProgressBar {
    if !enabled {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::with_draw_target(Some(len as u64), indicatif::ProgressDrawTarget::stderr());
    b.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({elapsed}, eta {eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    b.set_message(msg.to_string());
    b
}

/// `overrides` with `key=value` set (replacing an existing `key`).
pub fn with_param(overrides: &[(String, String)], key: &str, value: String) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = overrides.iter().filter(|(k, _)| k != key).cloned().collect();
    out.push((key.to_string(), value));
    out
}

/// `overrides` with `key=value` added only if `key` is not set already.
pub fn default_param(overrides: &[(String, String)], key: &str, value: String) -> Vec<(String, String)> {
    if overrides.iter().any(|(k, _)| k == key) {
        overrides.to_vec()
    } else {
        with_param(overrides, key, value)
    }
}

/// `key=value` pairs as one CSV-safe cell: `k=100;c=4`.
pub fn params_cell(p: &[(String, String)]) -> String {
    p.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(";")
}

/// Reject unknown integrator names early (before any work is done).
pub fn check_integrators(names: &[String]) -> Result<()> {
    for n in names {
        integrators::by_name(n, NewtonSettings::default())?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The experiment
// ---------------------------------------------------------------------------------------------

/// One model instance of the sweep (a model with its overrides).
#[derive(Debug, Clone, Serialize)]
struct Case {
    model: String,
    params: Vec<(String, String)>,
    /// The swept stiffness, if this model is swept.
    k: Option<f64>,
}

/// One measured point (model instance × integrator).
#[derive(Debug, Clone, Serialize)]
pub struct LimitRow {
    pub model: String,
    pub params: String,
    pub k: Option<f64>,
    pub integrator: String,
    pub t_end: f64,
    pub measured_h_max: f64,
    pub bounded: bool,
    pub predicted_h_max: Option<f64>,
    pub predicted_status: String,
    pub relative_difference: Option<f64>,
    /// Dominant eigenvalue (largest modulus) of the linearised model, `Re, Im` (1/s).
    pub lambda_re: Option<f64>,
    pub lambda_im: Option<f64>,
    pub trial_runs: usize,
    pub wall_s: f64,
}

#[derive(Serialize)]
struct Summary<'a> {
    experiment: &'static str,
    description: &'static str,
    options: &'a Options,
    skipped_models: &'a [String],
    limits: &'a [LimitRow],
    /// Max over the grid of |ρ(step_matrix) − |R_closed(z)|| for the methods with a closed form.
    region_closed_form_check: Vec<(String, f64)>,
    wall_s: f64,
}

/// The eigenvalue of largest modulus of the linearised first-order system `ẋ = G·x`,
/// with `G = step_matrix(explicit Euler, h = 1) − I`.
fn dominant_eigenvalue(model: &Model) -> Result<(f64, f64)> {
    let lin = stability::linearize(model)?;
    let ee = integrators::by_name("explicit-euler", NewtonSettings::default())?;
    let mut g = stability::step_matrix(&lin, ee.as_ref(), 1.0, "auto")?;
    for i in 0..g.nrows() {
        g[(i, i)] -= 1.0;
    }
    let m = faer::Mat::<f64>::from_fn(g.nrows(), g.ncols(), |i, j| g[(i, j)]);
    let ev = m.eigenvalues().map_err(|e| PbmError::InvalidSetting {
        what: "eigenvalues",
        requirement: "computable",
        value: format!("{e:?}"),
    })?;
    let best =
        ev.iter().fold((0.0f64, 0.0f64), |b, z| if z.re.hypot(z.im) > b.0.hypot(b.1) { (z.re, z.im) } else { b });
    Ok((best.0, best.1.abs()))
}

/// The 1-dof linear model `ẍ = −k·x − c·ẋ` whose eigenvalues are `z, z̄` (`k = |z|²`, `c = −2·Re z`).
fn test_model(re: f64, im: f64) -> Result<Model> {
    Model::new(
        "test-equation",
        vec![],
        vec![0.0],
        vec![0.0],
        Box::new(LumpedMass { diagonal: vec![1.0] }),
        vec![Box::new(LinearSpring { dof: 0, k: re * re + im * im, c: -2.0 * re, rest: 0.0 })],
        vec![false],
        1,
    )
}

/// Spectral radius of the integrator's one-step map at `h = 1` on the test model of `z`
/// (∞ when the step fails, e.g. a singular implicit system).
fn amplification(name: &str, re: f64, im: f64) -> f64 {
    let Ok(m) = test_model(re, im) else { return f64::INFINITY };
    let Ok(integ) = integrators::by_name(name, NewtonSettings::default()) else { return f64::INFINITY };
    let Ok(map) = stability::step_matrix(&m, integ.as_ref(), 1.0, "dense-lu") else { return f64::INFINITY };
    if map.iter().any(|x| !x.is_finite()) {
        return f64::INFINITY;
    }
    map.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max)
}

/// `|R(z)|` (or the largest root modulus for BDF2) from the catalogue's closed form.
fn closed_form(name: &str, re: f64, im: f64) -> Option<f64> {
    let f = integrators::info(name).ok()?.amplification?;
    Some(f(integrators::Complex::new(re, im)))
}

/// Run the stability experiment, writing into `reports_dir/stability/`.
pub fn run(opts: &Options, reports_dir: &Path) -> Result<Report> {
    let start = std::time::Instant::now();
    check_integrators(&opts.integrators)?;
    if opts.k_values.iter().any(|k| !(*k > 0.0 && k.is_finite())) {
        return Err(PbmError::InvalidSetting {
            what: "k values",
            requirement: "positive and finite",
            value: format!("{:?}", opts.k_values),
        });
    }
    let dir = reports_dir.join("stability");
    output::ensure_dir(&dir)?;

    // Model instances: the oscillator and the chain swept over k, the others as given.
    let mut cases = Vec::new();
    let mut skipped = Vec::new();
    for (name, overrides) in &opts.models {
        let base = match name.as_str() {
            "oscillator" => default_param(overrides, "c", opts.oscillator_c.to_string()),
            "chain" => default_param(overrides, "c", opts.chain_c.to_string()),
            _ => overrides.clone(),
        };
        let swept = matches!(name.as_str(), "oscillator" | "chain");
        let instances: Vec<Case> = if swept {
            opts.k_values
                .iter()
                .map(|&k| Case { model: name.clone(), params: with_param(&base, "k", k.to_string()), k: Some(k) })
                .collect()
        } else {
            vec![Case { model: name.clone(), params: base, k: None }]
        };
        match models::build(name, &instances[0].params) {
            Ok(_) => cases.extend(instances),
            Err(e) => skipped.push(format!("{name}: {e}")),
        }
    }

    // Jobs: case × integrator, in a fixed order; rayon runs them and collects in order.
    let jobs: Vec<(usize, String)> =
        (0..cases.len()).flat_map(|c| opts.integrators.iter().map(move |i| (c, i.clone()))).collect();
    let bar = progress_bar(jobs.len(), "stability: h_max searches", opts.progress);
    let eigen: Vec<Option<(f64, f64)>> = cases
        .par_iter()
        .map(|c| models::build(&c.model, &c.params).ok().and_then(|m| dominant_eigenvalue(&m).ok()))
        .collect();
    let results: Vec<std::result::Result<LimitRow, String>> = jobs
        .par_iter()
        .map(|(ci, name)| {
            let case = &cases[*ci];
            let t0 = std::time::Instant::now();
            let out = (|| -> Result<LimitRow> {
                let model = models::build(&case.model, &case.params)?;
                let integ = integrators::by_name(name, NewtonSettings::default())?;
                let t_end = if model.ndof() > opts.large_dofs { opts.t_end_large } else { opts.t_end };
                let so = StabilityOptions {
                    t_end,
                    h_min: opts.h_min,
                    h_max: opts.h_max,
                    rel_tol: opts.rel_tol,
                    max_dense: opts.max_dense,
                    max_steps: Some(opts.max_steps),
                    ..StabilityOptions::default()
                };
                let r = stability::search(&model, integ.as_ref(), &so)?;
                let (predicted_h_max, predicted_status, relative_difference) =
                    (r.predicted_h_max, r.predicted_status.clone(), r.relative_difference);
                let ev = eigen[*ci];
                Ok(LimitRow {
                    model: case.model.clone(),
                    params: params_cell(&case.params),
                    k: case.k,
                    integrator: name.clone(),
                    t_end,
                    measured_h_max: r.h_max,
                    bounded: r.bounded,
                    predicted_h_max,
                    predicted_status,
                    relative_difference,
                    lambda_re: ev.map(|e| e.0),
                    lambda_im: ev.map(|e| e.1),
                    trial_runs: r.trial_runs,
                    wall_s: t0.elapsed().as_secs_f64(),
                })
            })();
            bar.inc(1);
            out.map_err(|e| format!("{} ({}) / {name}: {e}", case.model, params_cell(&case.params)))
        })
        .collect();
    bar.finish_and_clear();
    let mut rows = Vec::new();
    for r in results {
        match r {
            Ok(row) => rows.push(row),
            Err(e) => skipped.push(e),
        }
    }

    // limits.csv
    let header = [
        "model",
        "params",
        "k",
        "integrator",
        "t_end",
        "measured_h_max",
        "bounded",
        "predicted_h_max",
        "predicted_status",
        "relative_difference",
        "lambda_re",
        "lambda_im",
        "trial_runs",
        "wall_s",
    ];
    let csv_rows: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                r.model.clone(),
                r.params.clone(),
                num(r.k),
                r.integrator.clone(),
                format!("{}", r.t_end),
                format!("{}", r.measured_h_max),
                r.bounded.to_string(),
                num(r.predicted_h_max),
                r.predicted_status.split(':').next().unwrap_or("").to_string(),
                num(r.relative_difference),
                num(r.lambda_re),
                num(r.lambda_im),
                r.trial_runs.to_string(),
                format!("{:.4}", r.wall_s),
            ]
        })
        .collect();
    output::write_atomic(&dir.join("limits.csv"), csv_text(&header, &csv_rows).as_bytes())?;

    let mut figures = Vec::new();
    let unbounded: Vec<String> = opts
        .integrators
        .iter()
        .filter(|i| {
            let mine: Vec<&LimitRow> = rows.iter().filter(|r| &r.integrator == *i).collect();
            !mine.is_empty() && mine.iter().all(|r| !r.bounded)
        })
        .cloned()
        .collect();

    // Figure 1: measured against predicted, log-log, with y = x.
    {
        let mut fig = Figure::new(
            "Stability limit: measured against predicted",
            "predicted h_max (spectral radius of the step map = 1) [s]",
            "measured h_max (energy bisection) [s]",
        );
        fig.x_log = true;
        fig.y_log = true;
        fig.legend = LegendPosition::UpperLeft;
        let pairs: Vec<(f64, f64)> =
            rows.iter().filter_map(|r| Some((r.predicted_h_max?, r.measured_h_max)).filter(|_| r.bounded)).collect();
        if let (Some(lo), Some(hi)) = (
            pairs.iter().flat_map(|p| [p.0, p.1]).filter(|v| *v > 0.0).reduce(f64::min),
            pairs.iter().flat_map(|p| [p.0, p.1]).reduce(f64::max),
        ) {
            fig.series.push(Series::dashed("measured = predicted", vec![(lo / 1.5, lo / 1.5), (hi * 1.5, hi * 1.5)]));
        }
        for name in &opts.integrators {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| &r.integrator == name && r.bounded)
                .filter_map(|r| Some((r.predicted_h_max?, r.measured_h_max)))
                .collect();
            if !pts.is_empty() {
                fig.series.push(Series::points(name.clone(), pts));
            }
        }
        fig.save(&dir.join("measured_vs_predicted"))?;
        let finite: Vec<&LimitRow> = rows.iter().filter(|r| r.relative_difference.is_some()).collect();
        let worst = finite.iter().max_by(|a, b| {
            a.relative_difference.unwrap().abs().partial_cmp(&b.relative_difference.unwrap().abs()).unwrap()
        });
        let median = {
            let mut d: Vec<f64> = finite.iter().map(|r| r.relative_difference.unwrap().abs()).collect();
            d.sort_by(|a, b| a.partial_cmp(b).unwrap());
            d.get(d.len() / 2).copied()
        };
        // the headline: explicit Euler on the oscillator at the k closest to the default 100 N/m
        let ee = rows
            .iter()
            .filter(|r| r.integrator == "explicit-euler" && r.model == "oscillator" && r.k.is_some())
            .min_by(|a, b| (a.k.unwrap() / 100.0).ln().abs().partial_cmp(&(b.k.unwrap() / 100.0).ln().abs()).unwrap());
        let mut caption = String::new();
        if let Some(r) = ee {
            if let (Some(p), Some(d)) = (r.predicted_h_max, r.relative_difference) {
                caption += &format!(
                    "Explicit Euler's measured limit on the damped oscillator (k = {}, c = {}) is {} s, {:.1} % {} the predicted {} s. ",
                    r.k.map(|k| format!("{k:.3}")).unwrap_or_default(),
                    opts.oscillator_c,
                    sci(r.measured_h_max),
                    100.0 * d.abs(),
                    if d >= 0.0 { "above" } else { "below" },
                    sci(p)
                );
            }
        }
        let mut model_names: Vec<String> = Vec::new();
        for r in &finite {
            if !model_names.contains(&r.model) {
                model_names.push(r.model.clone());
            }
        }
        let mut parts = Vec::new();
        for m in &model_names {
            let mut d: Vec<&&LimitRow> = finite.iter().filter(|r| &r.model == m).collect();
            d.sort_by(|a, b| {
                a.relative_difference.unwrap().abs().partial_cmp(&b.relative_difference.unwrap().abs()).unwrap()
            });
            let med = d[d.len() / 2].relative_difference.unwrap().abs();
            let w = d[d.len() - 1];
            parts.push(format!(
                "{m}: median |measured/predicted − 1| {:.1} % over {} pairs, largest {:+.1} % ({}, {})",
                100.0 * med,
                d.len(),
                100.0 * w.relative_difference.unwrap(),
                w.integrator,
                w.params
            ));
        }
        let _ = (worst, median);
        let mut unpredicted = Vec::new();
        for r in &rows {
            if r.predicted_status.starts_with("not-computed") && !unpredicted.contains(&r.model) {
                unpredicted.push(r.model.clone());
            }
        }
        for m in &unpredicted {
            let measured: Vec<String> = rows
                .iter()
                .filter(|r| &r.model == m && r.bounded)
                .map(|r| format!("{} {}", r.integrator, sci(r.measured_h_max)))
                .collect();
            caption += &format!(
                "{m}: no prediction (step map larger than max_dense = {} unknowns); measured h_max [s]: {}. ",
                opts.max_dense,
                if measured.is_empty() { "none finite".to_string() } else { measured.join(", ") }
            );
        }
        if !parts.is_empty() {
            caption += &format!(
                "{}. Large differences come from dynamics the linearisation at the initial state misses (the chain's undamped pendulum modes and growing tension, ground contact) and from transient energy growth of non-normal step maps at large h|λ|.",
                parts.join("; ")
            );
        }
        if !unbounded.is_empty() {
            caption += &format!(
                " Not shown, stable over the whole range h ≤ {} s on every model: {}.",
                opts.h_max,
                unbounded.join(", ")
            );
        }
        figures.push(FigureEntry {
            file: "stability/measured_vs_predicted".into(),
            title: "Stability limit: measured against predicted".into(),
            caption,
        });
    }

    // Figures 2–3: h_max against k for each swept model.
    for model in ["oscillator", "chain"] {
        let mine: Vec<&LimitRow> = rows.iter().filter(|r| r.model == model && r.k.is_some()).collect();
        if mine.is_empty() {
            continue;
        }
        let title = format!("Stability limit against stiffness: {model}");
        let mut fig = Figure::new(title.clone(), "spring stiffness k [N/m]", "largest stable step h_max [s]");
        fig.x_log = true;
        fig.y_log = true;
        let mut stable_names = Vec::new();
        let mut slopes = Vec::new();
        for name in &opts.integrators {
            let pts: Vec<(f64, f64)> = mine
                .iter()
                .filter(|r| &r.integrator == name && r.bounded)
                .map(|r| (r.k.unwrap(), r.measured_h_max))
                .collect();
            let pred: Vec<(f64, f64)> = mine
                .iter()
                .filter(|r| &r.integrator == name)
                .filter_map(|r| Some((r.k.unwrap(), r.predicted_h_max?)))
                .collect();
            if pts.is_empty() {
                if mine.iter().any(|r| &r.integrator == name) {
                    stable_names.push(name.clone());
                }
                continue;
            }
            if let Some(f) = fit_loglog(&pts) {
                slopes.push(format!("{name} {:.2}", f.slope));
            }
            fig.series.push(Series::line_and_points(format!("{name} measured"), pts));
            if !pred.is_empty() {
                fig.series.push(Series::dashed(format!("{name} predicted"), pred));
            }
        }
        let file = format!("hmax_vs_k_{model}");
        fig.save(&dir.join(&file))?;
        let c = if model == "oscillator" { opts.oscillator_c } else { opts.chain_c };
        let mut caption = format!(
            "Measured (solid) and predicted (dashed) largest stable step of the {model} (damping c = {c} N·s/m) for k from {} to {} N/m. Fitted log-log slopes of h_max against k: {}.",
            sci(opts.k_values.iter().cloned().fold(f64::INFINITY, f64::min)),
            sci(opts.k_values.iter().cloned().fold(0.0, f64::max)),
            if slopes.is_empty() { "none".to_string() } else { slopes.join(", ") }
        );
        if !stable_names.is_empty() {
            caption +=
                &format!(" Stable over the whole range h ≤ {} s at every k: {}.", opts.h_max, stable_names.join(", "));
        }
        let nonlinear: Vec<String> = mine
            .iter()
            .filter(|r| r.bounded && r.predicted_status == "unbounded-in-range")
            .fold(Vec::<(String, f64, f64)>::new(), |mut acc, r| {
                if !acc.iter().any(|a| a.0 == r.integrator) {
                    acc.push((r.integrator.clone(), r.k.unwrap(), r.measured_h_max));
                }
                acc
            })
            .into_iter()
            .map(|(i, k, h)| format!("{i} ({} s at k = {:.3})", sci(h), k))
            .collect();
        if !nonlinear.is_empty() {
            caption += &format!(
                " Finite measured limits although the linearised map is stable at every h (nonlinear instability or Newton failure): {}.",
                nonlinear.join(", ")
            );
        }
        figures.push(FigureEntry { file: format!("stability/{file}"), title, caption });
    }

    // Stability regions from the integrators' own step maps.
    let res = opts.region_resolution.clamp(2, 2000);
    let (xr, yr) = ((-4.5, 4.5), (-4.0, 4.0));
    let (dx, dy) = ((xr.1 - xr.0) / res as f64, (yr.1 - yr.0) / res as f64);
    let mut region_rows = Vec::new();
    let mut closed_check = Vec::new();
    for name in &opts.integrators {
        let grid: Vec<f64> = (0..res * res)
            .into_par_iter()
            .map(|idx| {
                let (i, j) = (idx % res, idx / res);
                amplification(name, xr.0 + (i as f64 + 0.5) * dx, yr.0 + (j as f64 + 0.5) * dy)
            })
            .collect();
        // closed-form check over the grid (where both are finite)
        let mut max_dev: Option<f64> = None;
        for (idx, &g) in grid.iter().enumerate() {
            let (i, j) = (idx % res, idx / res);
            let (x, y) = (xr.0 + (i as f64 + 0.5) * dx, yr.0 + (j as f64 + 0.5) * dy);
            if let Some(c) = closed_form(name, x, y) {
                if c.is_finite() && g.is_finite() && c < 1e6 {
                    let d = (c - g).abs() / c.max(1.0);
                    max_dev = Some(max_dev.map_or(d, |m: f64| m.max(d)));
                }
            }
        }
        if let Some(d) = max_dev {
            closed_check.push((name.clone(), d));
        }
        let stable_fraction = grid.iter().filter(|r| **r <= 1.0 + 1e-9).count() as f64 / grid.len() as f64;
        // measured limits: z = h_max·λ_dom (and its conjugate)
        let mut overlays = Vec::new();
        let mut marked = 0;
        let mut radii = Vec::new();
        let mut model_names: Vec<String> = Vec::new();
        for r in &rows {
            if !model_names.contains(&r.model) {
                model_names.push(r.model.clone());
            }
        }
        for model in model_names {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| &r.integrator == name && r.model == model && r.bounded)
                .filter_map(|r| Some((r.lambda_re? * r.measured_h_max, r.lambda_im? * r.measured_h_max)))
                .flat_map(|(a, b)| [(a, b), (a, -b)])
                .collect();
            if pts.is_empty() {
                continue;
            }
            for &(a, b) in &pts {
                let r = amplification(name, a, b);
                if r.is_finite() {
                    radii.push(r);
                }
            }
            marked += pts.len() / 2;
            overlays.push(Series::points(format!("{model}: h_max·λ_dominant"), pts));
        }
        for (i, j) in (0..res * res).map(|idx| (idx % res, idx / res)) {
            if i % (res / 40).max(1) == 0 && j % (res / 40).max(1) == 0 {
                let idx = i + res * j;
                region_rows.push(vec![
                    name.clone(),
                    format!("{}", xr.0 + (i as f64 + 0.5) * dx),
                    format!("{}", yr.0 + (j as f64 + 0.5) * dy),
                    format!("{}", grid[idx]),
                ]);
            }
        }
        let partitioned = name == "symplectic-euler";
        let title = format!("Stability region of {name}");
        let plot = RegionPlot {
            title: title.clone(),
            x_label: "Re(hλ) [-]".into(),
            y_label: "Im(hλ) [-]".into(),
            x_range: xr,
            y_range: yr,
            resolution: res,
            region_label: if partitioned {
                "ρ ≤ 1 (oscillator family ẍ = −kx − cẋ)".into()
            } else {
                "ρ(step map) ≤ 1".into()
            },
            overlays,
            legend: LegendPosition::Auto,
        };
        let file = format!("region_{name}");
        plot.save(&dir.join(&file), |x, y| {
            let i = (((x - xr.0) / dx).floor() as isize).clamp(0, res as isize - 1) as usize;
            let j = (((y - yr.0) / dy).floor() as isize).clamp(0, res as isize - 1) as usize;
            grid[i + res * j] <= 1.0 + 1e-9
        })?;
        let mut caption = format!(
            "Shaded: the z = hλ where the spectral radius of {name}'s own one-step map on ẍ = −|z|²x + 2Re(z)ẋ (eigenvalues z, z̄) is at most 1; {:.1} % of the window [{}, {}]×[{}, {}] is stable.",
            100.0 * stable_fraction, xr.0, xr.1, yr.0, yr.1
        );
        if partitioned {
            caption += " Symplectic Euler is a partitioned method, so this is its region on the oscillator family, not for a general ẏ = λy.";
        }
        if let Some((_, d)) = closed_check.iter().find(|(n, _)| n == name) {
            caption += &format!(" It matches the closed form to {:.1e} (relative).", d);
        }
        if marked > 0 {
            let (lo, hi) = radii.iter().fold((f64::INFINITY, 0.0f64), |(a, b), r| (a.min(*r), b.max(*r)));
            caption += &format!(
                " Dots: h_max·λ for the dominant eigenvalue of {marked} measured model limits; ρ there ranges from {lo:.3} to {hi:.3}."
            );
        } else {
            caption += " No finite measured limit to mark (stable over the whole searched range).";
        }
        figures.push(FigureEntry { file: format!("stability/{file}"), title, caption });
    }
    output::write_atomic(
        &dir.join("regions.csv"),
        csv_text(&["integrator", "re_z", "im_z", "spectral_radius"], &region_rows).as_bytes(),
    )?;

    let summary = Summary {
        experiment: "stability",
        description: "measured_h_max: largest h (bisection in log h, relative width rel_tol) whose run to t_end keeps the energy above the rest state below 2× its initial value; predicted_h_max: first h where the spectral radius of the integrator's one-step map (stability::step_matrix) on the model linearised at y0 exceeds 1 + 1e-8, eigenvalues by faer, eigenvalues within 1e-4 of 1 counted as neutral (zero-stiffness directions), not computed when the map's dimension exceeds max_dense; relative_difference = measured/predicted − 1; bounded = false means stable over the whole range [h_min, h_max].",
        options: opts,
        skipped_models: &skipped,
        limits: &rows,
        region_closed_form_check: closed_check,
        wall_s: start.elapsed().as_secs_f64(),
    };
    output::write_json(&dir.join("summary.json"), &summary)?;
    Ok(Report {
        experiment: "stability".into(),
        figures,
        data: vec!["stability/limits.csv".into(), "stability/regions.csv".into(), "stability/summary.json".into()],
    })
}
