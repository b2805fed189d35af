//! The driver: runs steps of an integrator over a model and hands each step to observers
//! (energy recorders, CSV writers, frame grabbers). It knows neither physics nor linear algebra.

use crate::error::{PbmError, Result};
use crate::model::Model;
use crate::time::integrators::{self, Integrator, NewtonSettings, RunStats, State, StepStats, Workspace};
use std::time::Instant;

/// Something that watches a run: called once at `t = 0` (with empty stats) and after every step.
pub trait Observer {
    fn observe(&mut self, model: &Model, state: &State, stats: &StepStats) -> Result<()>;
}

/// How to run: step size, number of steps, linear solver, Newton settings, progress bar.
#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    pub h: f64,
    pub steps: usize,
    pub solver: String,
    pub newton: NewtonSettings,
    /// Show a progress bar on stderr (only drawn when stderr is a terminal).
    pub progress: bool,
}

impl RunConfig {
    /// `steps` steps of size `h` with the automatic solver and default Newton settings.
    pub fn new(h: f64, steps: usize) -> RunConfig {
        RunConfig { h, steps, solver: "auto".into(), newton: NewtonSettings::default(), progress: false }
    }
}

/// The result of a run.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub state: State,
    pub stats: RunStats,
    /// Wall-clock time of the stepping loop (s).
    pub wall_s: f64,
    /// The linear solver actually used (after `auto` and any fallback).
    pub solver: String,
    /// Why that solver: `auto`'s reason, or "given by --solver".
    pub solver_reason: String,
}

/// Records `t, kinetic, potential, total` at every observation.
#[derive(Debug, Clone, Default)]
pub struct EnergyRecorder {
    pub rows: Vec<[f64; 4]>,
}

impl EnergyRecorder {
    /// A recorder with room for `steps + 1` rows (so recording never reallocates).
    pub fn with_capacity(steps: usize) -> EnergyRecorder {
        EnergyRecorder { rows: Vec::with_capacity(steps + 1) }
    }
}

impl Observer for EnergyRecorder {
    fn observe(&mut self, model: &Model, s: &State, _stats: &StepStats) -> Result<()> {
        let k = model.kinetic_energy(&s.y, &s.v);
        let u = model.potential_energy(&s.y);
        self.rows.push([s.t, k, u, k + u]);
        Ok(())
    }
}

/// Runs predicted to take longer than this (s) get a progress bar (when stderr is a terminal).
pub const PROGRESS_MIN_S: f64 = 2.0;

fn progress_bar(steps: usize, msg: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::with_draw_target(Some(steps as u64), indicatif::ProgressDrawTarget::stderr());
    b.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} steps ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    b.set_message(msg.to_string());
    b
}

/// Run `integrator` over `model` from `state`, calling every observer at the start and after each step.
pub fn run_from(
    model: &Model,
    integrator: &dyn Integrator,
    cfg: &RunConfig,
    mut state: State,
    observers: &mut [&mut dyn Observer],
) -> Result<RunOutcome> {
    integrators::check_step(cfg.h)?;
    if !state.is_finite() {
        return Err(PbmError::NonFiniteState { t: state.t, step: 0 });
    }
    let mut ws = Workspace::new(model, &cfg.solver)?;
    integrator.prepare(model, &mut ws)?;
    for o in observers.iter_mut() {
        o.observe(model, &state, &StepStats::default())?;
    }
    // the bar is drawn once the first steps' pace predicts a run longer than PROGRESS_MIN_S
    let mut bar: Option<indicatif::ProgressBar> = None;
    let mut bar_decided = !cfg.progress;
    let mut stats = RunStats::default();
    let start = Instant::now();
    for k in 0..cfg.steps {
        model.begin_step(state.t, cfg.h, &mut state.y, &mut state.v);
        let s = integrator.step(model, &mut state, cfg.h, &mut ws)?;
        if !state.is_finite() {
            return Err(PbmError::NonFiniteState { t: state.t, step: k + 1 });
        }
        model.end_step(state.t, cfg.h, &mut state.y, &mut state.v);
        stats.add(&s);
        for o in observers.iter_mut() {
            o.observe(model, &state, &s)?;
        }
        if !bar_decided {
            let elapsed = start.elapsed().as_secs_f64();
            if elapsed >= 0.1 || k + 1 >= 64 {
                bar_decided = true;
                if elapsed / (k + 1) as f64 * cfg.steps as f64 > PROGRESS_MIN_S {
                    bar = Some(progress_bar(cfg.steps, &format!("{} / {}", model.name, integrator.name())));
                }
            }
        }
        if let Some(b) = &bar {
            if k % 64 == 0 {
                b.set_position(k as u64);
            }
        }
    }
    let wall_s = start.elapsed().as_secs_f64();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(RunOutcome { state, stats, wall_s, solver: ws.solver.name().to_string(), solver_reason: solver_reason(&ws) })
}

/// Why the workspace's solver runs: `auto`'s reason, or "given by --solver".
pub fn solver_reason(ws: &Workspace) -> String {
    ws.solver.choice_reason().unwrap_or("given by --solver").to_string()
}

/// Run from the model's initial state.
pub fn run(
    model: &Model,
    integrator: &dyn Integrator,
    cfg: &RunConfig,
    observers: &mut [&mut dyn Observer],
) -> Result<RunOutcome> {
    run_from(model, integrator, cfg, State::initial(model), observers)
}
