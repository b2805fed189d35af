//! Energy-drift experiment: total energy over long runs of the undamped models for every
//! integrator at several steps `h`.
//!
//! Energy is measured above the rest state, `ε(t) = (E(t) − E_rest)/(E(0) − E_rest)` with
//! `E_rest` the static equilibrium's energy ([`crate::analysis::stability::rest_energy`]); the drift rate
//! of a run to `T` is the mean exponential rate `r = ln ε(T) / T` (1/s): `r > 0` energy grows,
//! `r < 0` it decays. Also reported: the largest deviation `δ = max_t |ε(t) − 1|`.
//!
//! Output: `reports/energy-drift/{energy_<model>.csv, drift.csv, summary.json, *.png, *.svg}`.

use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use super::stability::{
    check_integrators, csv_text, fit_loglog, num, params_cell, progress_bar, sci, with_param, LogLogFit,
};
use super::{FigureEntry, Report};
use crate::error::{PbmError, Result};
use crate::io::output;
use crate::io::plot::{Figure, LegendPosition, Series};
use crate::physics::models;
use crate::time::driver::{self, EnergyRecorder, RunConfig};
use crate::time::integrators::{self, NewtonSettings};

/// What the energy-drift experiment runs.
#[derive(Debug, Clone, Serialize)]
pub struct Options {
    /// Models with overrides; damping (`c`) and friction (`mu`) are switched off where the model has them.
    pub models: Vec<(String, Vec<(String, String)>)>,
    pub integrators: Vec<String>,
    /// Steps `h` (s).
    pub h_values: Vec<f64>,
    /// Run length (s) for models with at most `large_dofs` dofs.
    pub t_end: f64,
    /// Run length (s) for larger models and for models with a configuration-dependent dense mass
    /// (the Super-Helix strand: a few swings).
    pub t_end_large: f64,
    pub large_dofs: usize,
    /// At most this many rows of `ε(t)` per run in the CSV.
    pub max_rows: usize,
    /// Index into `h_values` of the step shown in the energy-over-time figures.
    pub show_h: usize,
    pub progress: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            models: super::default_models().into_iter().chain([swinging_strand(5)]).collect(),
            integrators: integrators::NAMES.iter().map(|s| s.to_string()).collect(),
            h_values: vec![1e-3, 2e-3, 4e-3, 8e-3],
            t_end: 20.0,
            t_end_large: 2.0,
            large_dofs: 100,
            max_rows: 1000,
            show_h: 1,
            progress: true,
        }
    }
}

impl Options {
    /// A few-second version for the tests: the undamped oscillator, four integrators.
    pub fn tiny() -> Options {
        Options {
            models: vec![("oscillator".into(), vec![])],
            integrators: ["explicit-euler", "symplectic-euler", "backward-euler", "implicit-midpoint"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            h_values: vec![1e-3, 2e-3, 4e-3],
            t_end: 5.0,
            max_rows: 200,
            progress: false,
            ..Options::default()
        }
    }
}

/// The undamped swinging strand: a Super-Helix of `elements` clamped horizontally at the root and
/// released straight under gravity (it swings down and back, period ≈ 0.5 s for the default hair).
/// Explicit and symplectic Euler fail on it with a typed singular-matrix error: at the straight
/// start the twists move no mass (`M(0)` is singular), so `M·a = F` has no solution.
pub fn swinging_strand(elements: usize) -> (String, Vec<(String, String)>) {
    ("strand".into(), vec![("kind".into(), "super-helix".into()), ("elements".into(), elements.to_string())])
}

/// One run: model × integrator × h.
#[derive(Debug, Clone, Serialize)]
pub struct DriftRow {
    pub model: String,
    pub params: String,
    pub integrator: String,
    pub h: f64,
    pub t_end: f64,
    /// `completed`, `blow-up` (non-finite state) or `failed: <error>`.
    pub outcome: String,
    /// Time reached (s): `t_end`, or where the run blew up or failed.
    pub t_reached: f64,
    pub e_rest: f64,
    pub e0: f64,
    /// `ε(T)` at the end of a completed run.
    pub eps_final: Option<f64>,
    /// `ln ε(T) / T` (1/s), completed runs only.
    pub drift_rate: Option<f64>,
    /// `max_t |ε(t) − 1|` over the recorded run.
    pub max_rel_dev: f64,
    /// The same over the first and the second half of the run (equal sizes: bounded oscillation).
    pub max_rel_dev_first_half: f64,
    pub max_rel_dev_second_half: f64,
    pub wall_s: f64,
}

/// Fitted slopes per model and integrator.
#[derive(Debug, Clone, Serialize)]
pub struct SlopeRow {
    pub model: String,
    pub integrator: String,
    /// log-log fit of `|drift_rate|` against `h` over the completed runs.
    pub drift_rate_fit: Option<LogLogFit>,
    /// log-log fit of `max_rel_dev` against `h` over the completed runs.
    pub max_dev_fit: Option<LogLogFit>,
    /// Sign of the drift rate at every completed `h`: +1, −1, or 0 if mixed.
    pub sign: i32,
    pub blow_ups: usize,
    /// `blow-up at every h`, `growth`, `decay`, `bounded oscillation` (max|ε − 1| < 0.5 and no larger in the second
    /// half of every run than 1.5× the first), `no drift` (|r| < 1e-10) or `mixed sign`.
    pub behaviour: String,
}

#[derive(Serialize)]
struct Summary<'a> {
    experiment: &'static str,
    definitions: Definitions,
    options: &'a Options,
    notes: &'a [String],
    runs: &'a [DriftRow],
    slopes: &'a [SlopeRow],
    wall_s: f64,
}

#[derive(Serialize)]
struct Definitions {
    relative_energy: &'static str,
    drift_rate: &'static str,
    max_rel_dev: &'static str,
    fits: &'static str,
}

/// Overrides that make a model conservative: `c`, `mu`, `damping`, `damping_time`, `drag` set to 0
/// where it has them.
fn undamped(name: &str, overrides: &[(String, String)]) -> Result<Vec<(String, String)>> {
    let info = models::info(name)?;
    let mut p = overrides.to_vec();
    for key in ["c", "mu", "damping", "damping_time", "drag"] {
        if info.params.iter().any(|s| s.name == key) {
            p = with_param(&p, key, "0".into());
        }
    }
    Ok(p)
}

struct RunResult {
    row: DriftRow,
    /// Subsampled `(t, ε)`.
    series: Vec<(f64, f64)>,
}

fn run_one(
    model_name: &str,
    params: &[(String, String)],
    integrator: &str,
    h: f64,
    opts: &Options,
) -> Result<RunResult> {
    let model = models::build(model_name, params)?;
    let integ = integrators::by_name(integrator, NewtonSettings::default())?;
    let t_end =
        if model.ndof() > opts.large_dofs || model.mass.depends_on_state() { opts.t_end_large } else { opts.t_end };
    let steps = (t_end / h).round().max(1.0) as usize;
    let e_rest = crate::analysis::stability::rest_energy(&model);
    let mut rec = EnergyRecorder::with_capacity(steps);
    let t0 = std::time::Instant::now();
    let outcome = driver::run(&model, integ.as_ref(), &RunConfig::new(h, steps), &mut [&mut rec]);
    let wall_s = t0.elapsed().as_secs_f64();
    let e0 = rec.rows.first().map(|r| r[3]).unwrap_or(f64::NAN);
    let scale = e0 - e_rest;
    if scale.is_nan() || scale <= 0.0 {
        return Err(PbmError::InvalidSetting {
            what: "initial energy above rest",
            requirement: "positive",
            value: format!("{scale}"),
        });
    }
    let eps = |r: &[f64; 4]| (r[3] - e_rest) / scale;
    let outcome_s = match &outcome {
        Ok(_) => "completed".to_string(),
        Err(PbmError::NonFiniteState { .. }) => "blow-up".to_string(),
        Err(e) => format!("failed: {e}"),
    };
    let max_rel_dev = rec.rows.iter().map(|r| (eps(r) - 1.0).abs()).filter(|d| d.is_finite()).fold(0.0, f64::max);
    let half = |second: bool| {
        rec.rows
            .iter()
            .filter(|r| (r[0] > 0.5 * t_end) == second)
            .map(|r| (eps(r) - 1.0).abs())
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max)
    };
    let (max_rel_dev_first_half, max_rel_dev_second_half) = (half(false), half(true));
    let last = rec.rows.last().copied();
    let (eps_final, drift_rate) = match (&outcome, last) {
        // ε(T) ≤ 0: decayed to (or through, by round-off) the rest state; no finite rate
        (Ok(_), Some(r)) => (Some(eps(&r)), Some(eps(&r).ln() / r[0]).filter(|x| x.is_finite())),
        _ => (None, None),
    };
    let stride = rec.rows.len().div_ceil(opts.max_rows.max(2)).max(1);
    let mut series: Vec<(f64, f64)> = rec.rows.iter().step_by(stride).map(|r| (r[0], eps(r))).collect();
    if let Some(r) = last {
        if series.last().map(|p| p.0) != Some(r[0]) && series.len() < opts.max_rows.max(2) {
            series.push((r[0], eps(&r)));
        }
    }
    Ok(RunResult {
        row: DriftRow {
            model: model_name.to_string(),
            params: params_cell(params),
            integrator: integrator.to_string(),
            h,
            t_end,
            outcome: outcome_s,
            t_reached: last.map(|r| r[0]).unwrap_or(0.0),
            e_rest,
            e0,
            eps_final,
            drift_rate,
            max_rel_dev,
            max_rel_dev_first_half,
            max_rel_dev_second_half,
            wall_s,
        },
        series,
    })
}

/// Run the energy-drift experiment, writing into `reports_dir/energy-drift/`.
pub fn run(opts: &Options, reports_dir: &Path) -> Result<Report> {
    let start = std::time::Instant::now();
    check_integrators(&opts.integrators)?;
    for &h in &opts.h_values {
        integrators::check_step(h)?;
    }
    let dir = reports_dir.join("energy-drift");
    output::ensure_dir(&dir)?;
    let mut notes = Vec::new();
    let mut cases = Vec::new();
    for (name, overrides) in &opts.models {
        match undamped(name, overrides).and_then(|p| models::build(name, &p).map(|_| p)) {
            Ok(p) => cases.push((name.clone(), p)),
            Err(e) => notes.push(format!("skipped model {name}: {e}")),
        }
    }
    let jobs: Vec<(usize, String, f64)> = (0..cases.len())
        .flat_map(|c| opts.integrators.iter().flat_map(move |i| opts.h_values.iter().map(move |&h| (c, i.clone(), h))))
        .collect();
    let bar = progress_bar(jobs.len(), "energy-drift: runs", opts.progress);
    let results: Vec<std::result::Result<RunResult, String>> = jobs
        .par_iter()
        .map(|(c, integ, h)| {
            let r = run_one(&cases[*c].0, &cases[*c].1, integ, *h, opts)
                .map_err(|e| format!("{} / {integ} / h={h}: {e}", cases[*c].0));
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let mut runs: Vec<RunResult> = Vec::new();
    for r in results {
        match r {
            Ok(r) => runs.push(r),
            Err(e) => notes.push(e),
        }
    }

    // CSVs
    let mut data = Vec::new();
    for (name, _) in &cases {
        let rows: Vec<Vec<String>> = runs
            .iter()
            .filter(|r| &r.row.model == name)
            .flat_map(|r| {
                r.series.iter().map(move |(t, e)| {
                    vec![r.row.integrator.clone(), format!("{}", r.row.h), format!("{t}"), format!("{e}")]
                })
            })
            .collect();
        let file = format!("energy_{name}.csv");
        output::write_atomic(&dir.join(&file), csv_text(&["integrator", "h", "t", "energy_rel"], &rows).as_bytes())?;
        data.push(format!("energy-drift/{file}"));
    }
    let header = [
        "model",
        "params",
        "integrator",
        "h",
        "t_end",
        "outcome",
        "t_reached",
        "e_rest",
        "e0",
        "eps_final",
        "drift_rate",
        "max_rel_dev",
        "max_rel_dev_first_half",
        "max_rel_dev_second_half",
        "wall_s",
    ];
    let drift_rows: Vec<Vec<String>> = runs
        .iter()
        .map(|r| {
            let d = &r.row;
            vec![
                d.model.clone(),
                d.params.clone(),
                d.integrator.clone(),
                format!("{}", d.h),
                format!("{}", d.t_end),
                d.outcome.split(':').next().unwrap_or("").to_string(),
                format!("{}", d.t_reached),
                format!("{}", d.e_rest),
                format!("{}", d.e0),
                num(d.eps_final),
                num(d.drift_rate),
                format!("{:e}", d.max_rel_dev),
                format!("{:e}", d.max_rel_dev_first_half),
                format!("{:e}", d.max_rel_dev_second_half),
                format!("{:.4}", d.wall_s),
            ]
        })
        .collect();
    output::write_atomic(&dir.join("drift.csv"), csv_text(&header, &drift_rows).as_bytes())?;
    data.push("energy-drift/drift.csv".into());

    // Slopes
    let mut slopes = Vec::new();
    for (name, _) in &cases {
        for integ in &opts.integrators {
            let mine: Vec<&DriftRow> =
                runs.iter().map(|r| &r.row).filter(|r| &r.model == name && &r.integrator == integ).collect();
            if mine.is_empty() {
                continue;
            }
            let done: Vec<&&DriftRow> = mine.iter().filter(|r| r.drift_rate.is_some()).collect();
            let rate_pts: Vec<(f64, f64)> = done.iter().map(|r| (r.h, r.drift_rate.unwrap().abs())).collect();
            let dev_pts: Vec<(f64, f64)> = done.iter().map(|r| (r.h, r.max_rel_dev)).collect();
            let pos = done.iter().all(|r| r.drift_rate.unwrap() > 0.0);
            let neg = done.iter().all(|r| r.drift_rate.unwrap() < 0.0);
            let sign = if done.is_empty() {
                0
            } else if pos {
                1
            } else if neg {
                -1
            } else {
                0
            };
            let blow_ups = mine.iter().filter(|r| r.outcome == "blow-up").count();
            let max_rate = rate_pts.iter().map(|p| p.1).fold(0.0, f64::max);
            let oscillating =
                done.iter().all(|r| r.max_rel_dev < 0.5 && r.max_rel_dev_second_half <= 1.5 * r.max_rel_dev_first_half);
            let behaviour = if done.is_empty() && blow_ups > 0 {
                "blow-up at every h"
            } else if !done.is_empty() && max_rate < 1e-10 {
                "no drift"
            } else if !done.is_empty() && oscillating && blow_ups == 0 {
                "bounded oscillation"
            } else {
                match sign {
                    1 => "growth",
                    -1 => "decay",
                    _ => "mixed sign",
                }
            };
            slopes.push(SlopeRow {
                behaviour: behaviour.to_string(),
                model: name.clone(),
                integrator: integ.clone(),
                drift_rate_fit: fit_loglog(&rate_pts),
                max_dev_fit: fit_loglog(&dev_pts),
                sign,
                blow_ups,
            });
        }
    }

    // Figures
    let mut figures = Vec::new();
    let h_show = opts.h_values.get(opts.show_h).or(opts.h_values.first()).copied();
    for (name, _) in &cases {
        let mine: Vec<&RunResult> = runs.iter().filter(|r| &r.row.model == name).collect();
        if let Some(hs) = h_show {
            let title = format!("Energy over time: {name}, h = {hs} s");
            let mut fig =
                Figure::new(title.clone(), "time t [s]", "energy above rest ε(t) = (E − E_rest)/(E₀ − E_rest) [-]");
            fig.y_log = true;
            let mut parts = Vec::new();
            for integ in &opts.integrators {
                if let Some(r) = mine.iter().find(|r| &r.row.integrator == integ && r.row.h == hs) {
                    let label = if r.row.outcome == "blow-up" {
                        format!("{integ} (blew up at t = {:.3} s)", r.row.t_reached)
                    } else {
                        integ.clone()
                    };
                    fig.series.push(Series::line(label, r.series.clone()));
                    match r.row.eps_final {
                        Some(e) => parts.push(format!("{integ} {}", sci(e))),
                        None => parts.push(format!("{integ} {} at t = {:.3} s", r.row.outcome, r.row.t_reached)),
                    }
                }
            }
            let file = format!("energy_{name}");
            fig.save(&dir.join(&file))?;
            let t_end = mine.first().map(|r| r.row.t_end).unwrap_or(opts.t_end);
            let caption = format!(
                "Energy above rest of the undamped {name} over {t_end} s at h = {hs} s, relative to its initial value (log scale). Final ε(T): {}.",
                parts.join(", ")
            );
            figures.push(FigureEntry { file: format!("energy-drift/{file}"), title, caption });

            // the same on a linear axis, for the runs that stay within a factor 2 of E₀
            let bounded: Vec<&&RunResult> = opts
                .integrators
                .iter()
                .filter_map(|integ| mine.iter().find(|r| &r.row.integrator == integ && r.row.h == hs))
                .filter(|r| r.row.outcome == "completed" && r.series.iter().all(|p| p.1 > 0.0 && p.1 < 2.0))
                .collect();
            if !bounded.is_empty() {
                let title = format!("Energy over time, bounded runs: {name}, h = {hs} s");
                let mut fig = Figure::new(title.clone(), "time t [s]", "energy above rest ε(t) [-]");
                let mut parts = Vec::new();
                for r in &bounded {
                    fig.series.push(Series::line(r.row.integrator.clone(), r.series.clone()));
                    parts.push(format!("{} {}", r.row.integrator, sci(r.row.max_rel_dev)));
                }
                let file = format!("energy_bounded_{name}");
                fig.save(&dir.join(&file))?;
                let caption = format!(
                    "The runs of the previous figure whose ε(t) stays in (0, 2), on a linear axis. Largest deviation max|ε − 1|: {}.",
                    parts.join(", ")
                );
                figures.push(FigureEntry { file: format!("energy-drift/{file}"), title, caption });
            }
        }
        // drift rate against h
        let title = format!("Energy drift rate against step: {name}");
        let mut fig = Figure::new(title.clone(), "step h [s]", "|drift rate| |ln ε(T)|/T [1/s]");
        fig.x_log = true;
        fig.y_log = true;
        fig.legend = LegendPosition::Auto;
        let mut parts = Vec::new();
        for integ in &opts.integrators {
            let pts: Vec<(f64, f64)> = mine
                .iter()
                .filter(|r| &r.row.integrator == integ)
                .filter_map(|r| Some((r.row.h, r.row.drift_rate?.abs())))
                .collect();
            let s = slopes.iter().find(|s| &s.model == name && &s.integrator == integ);
            let label = match s.and_then(|s| s.drift_rate_fit) {
                Some(f) => format!("{integ} (slope {:.2})", f.slope),
                None => integ.clone(),
            };
            if let Some(s) = s {
                let max_rate = pts.iter().map(|p| p.1).fold(0.0, f64::max);
                let slope = match s.drift_rate_fit {
                    _ if s.behaviour == "no drift" => format!("conserved to round-off, |r| ≤ {}", sci(max_rate)),
                    Some(f) => format!("slope {:.2} ± {:.2}", f.slope, f.slope_stderr),
                    None => "no fit".into(),
                };
                let sign = &s.behaviour;
                let blow = if s.blow_ups > 0 { format!(", {} blow-up(s)", s.blow_ups) } else { String::new() };
                parts.push(format!("{integ} {sign}, {slope}{blow}"));
            }
            if !pts.is_empty() {
                fig.series.push(Series::line_and_points(label, pts));
            }
        }
        let file = format!("drift_{name}");
        fig.save(&dir.join(&file))?;
        let im = mine
            .iter()
            .filter(|r| r.row.integrator == "implicit-midpoint" && r.row.outcome == "completed")
            .map(|r| r.row.max_rel_dev)
            .fold(None, |a: Option<f64>, d| Some(a.map_or(d, |a| a.max(d))));
        let se = slopes.iter().find(|s| &s.model == name && s.integrator == "symplectic-euler");
        let mut caption = format!(
            "Drift rate r = ln ε(T)/T of the undamped {name} against h, with least-squares log-log slopes: {}.",
            parts.join("; ")
        );
        if let Some((s, f)) = se.and_then(|s| Some((s, s.max_dev_fit?))) {
            let bounded =
                if s.behaviour == "bounded oscillation" { "stays bounded, and its" } else { "is not bounded here;" };
            caption += &format!(
                " Symplectic Euler's energy error {bounded} largest deviation max|ε − 1| scales with slope {:.2}.",
                f.slope
            );
        }
        if let Some(d) = im {
            caption += &format!(" Implicit midpoint's largest deviation is {} over all h.", sci(d));
        }
        figures.push(FigureEntry { file: format!("energy-drift/{file}"), title, caption });
    }

    let summary = Summary {
        experiment: "energy-drift",
        definitions: Definitions {
            relative_energy: "ε(t) = (E(t) − E_rest)/(E(0) − E_rest), E = kinetic + potential, E_rest = energy of the static equilibrium (stability::rest_energy)",
            drift_rate: "r = ln ε(T) / T in 1/s over a completed run of length T (positive: growth, negative: decay); blow-ups (non-finite state) have none",
            max_rel_dev: "max over the run of |ε(t) − 1|",
            fits: "least-squares line of log10 |r| (or log10 max_rel_dev) against log10 h over the completed runs; slope_stderr is the slope's standard error",
        },
        options: opts,
        notes: &notes,
        runs: &runs.iter().map(|r| r.row.clone()).collect::<Vec<_>>(),
        slopes: &slopes,
        wall_s: start.elapsed().as_secs_f64(),
    };
    output::write_json(&dir.join("summary.json"), &summary)?;
    data.push("energy-drift/summary.json".into());
    Ok(Report { experiment: "energy-drift".into(), figures, data })
}
