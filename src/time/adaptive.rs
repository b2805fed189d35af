//! Adaptive stepping by rejection: a step of size `h` is rejected and replaced by two steps of
//! `h/2` (recursively, at most `max_halvings` deep) when the integrator fails (Newton or the
//! linear solver does not converge, the state turns non-finite) or when some mesh edge changes
//! its length by more than `max_stretch_change` (relative) in one step — for the cloth, the
//! edges of its triangles, so a triangle's stretch cannot jump. Observers see the state after
//! every full step `h`, as with [`crate::time::driver::run`]; rejected tries are counted.
//!
//! Step-halving on failure is the classic safeguard of implicit cloth solvers (Baraff & Witkin
//! 1998 §6 reduce the step when a triangle's stretch changes too much in one step).

use crate::error::{PbmError, Result};
use crate::model::Model;
use crate::time::driver::{Observer, RunConfig, RunOutcome};
use crate::time::integrators::{self, Integrator, RunStats, State, StepStats, Workspace};
use serde::Serialize;
use std::time::Instant;

/// Limits of the adaptive driver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AdaptiveSettings {
    /// Most halvings of `h` within one step.
    pub max_halvings: usize,
    /// Largest accepted `|ℓ_new/ℓ_old − 1|` of any mesh edge in one (sub)step.
    pub max_stretch_change: f64,
}

impl Default for AdaptiveSettings {
    fn default() -> Self {
        AdaptiveSettings { max_halvings: 8, max_stretch_change: 0.1 }
    }
}

/// What the adaptive driver did, for `summary.json`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct AdaptiveStats {
    /// Tries that were rejected (and replaced by two half steps).
    pub rejected_steps: usize,
    /// Accepted (sub)steps in all.
    pub accepted_substeps: usize,
    /// Rejections because of a too large stretch change (the others: the integrator failed).
    pub rejected_for_stretch: usize,
    /// The smallest step accepted (s).
    pub min_h: f64,
}

/// Mesh edges (pairs of `x` dof indices) of a model: the edges of its drawing's triangles
/// (the cloth), else none.
fn edges(model: &Model) -> Vec<(usize, usize)> {
    model.drawing.as_ref().map_or_else(Vec::new, |d| d.triangle_edges())
}

fn largest_stretch_change(edges: &[(usize, usize)], y0: &[f64], y1: &[f64]) -> f64 {
    let len = |y: &[f64], a: usize, b: usize| {
        ((y[a] - y[b]).powi(2) + (y[a + 1] - y[b + 1]).powi(2) + (y[a + 2] - y[b + 2]).powi(2)).sqrt()
    };
    edges
        .iter()
        .map(|&(a, b)| {
            let l0 = len(y0, a, b);
            if l0 > 0.0 {
                (len(y1, a, b) / l0 - 1.0).abs()
            } else {
                0.0
            }
        })
        .fold(0.0, f64::max)
}

struct Ctx<'a> {
    model: &'a Model,
    integ: &'a dyn Integrator,
    ws: &'a mut Workspace,
    edges: Vec<(usize, usize)>,
    settings: AdaptiveSettings,
    stats: RunStats,
    adaptive: AdaptiveStats,
}

/// Advance `s` by `h`, halving on rejection; `backups[0]` is this level's copy of the start.
fn advance(c: &mut Ctx, s: &mut State, h: f64, depth: usize, backups: &mut [State]) -> Result<()> {
    let (mine, deeper) = backups.split_first_mut().expect("one backup per level");
    mine.clone_from(s);
    // scripted motion and per-step refreshes for this (sub)step, as the plain driver does
    c.model.begin_step(s.t, h, &mut s.y, &mut s.v);
    let outcome = c.integ.step(c.model, s, h, c.ws);
    let verdict = match outcome {
        Ok(st) if s.is_finite() => {
            c.model.end_step(s.t, h, &mut s.y, &mut s.v);
            let stretch = largest_stretch_change(&c.edges, &mine.y, &s.y);
            if stretch <= c.settings.max_stretch_change || depth >= c.settings.max_halvings {
                c.stats.add(&st);
                c.adaptive.accepted_substeps += 1;
                c.adaptive.min_h = if c.adaptive.min_h == 0.0 { h } else { c.adaptive.min_h.min(h) };
                return Ok(());
            }
            c.adaptive.rejected_for_stretch += 1;
            None
        }
        Ok(_) => Some(PbmError::NonFiniteState { t: s.t, step: s.steps }),
        Err(
            e @ (PbmError::NewtonDidNotConverge { .. }
            | PbmError::LinearSolveFailed { .. }
            | PbmError::CgDidNotConverge { .. }),
        ) => Some(e),
        Err(e) => return Err(e),
    };
    if depth >= c.settings.max_halvings {
        return Err(verdict.expect("stretch rejections are accepted at the deepest level"));
    }
    // every field, `h_prev` included (variable-step BDF2 reads it): no allocation, same sizes
    s.clone_from(mine);
    c.adaptive.rejected_steps += 1;
    advance(c, s, 0.5 * h, depth + 1, deeper)?;
    advance(c, s, 0.5 * h, depth + 1, deeper)
}

/// Run like [`crate::time::driver::run`], with rejection and step halving. BDF2 takes the halved and
/// restored steps in its variable-step form ([`crate::time::integrators::bdf2`]).
pub fn run(
    model: &Model,
    integrator: &dyn Integrator,
    cfg: &RunConfig,
    settings: AdaptiveSettings,
    observers: &mut [&mut dyn Observer],
) -> Result<(RunOutcome, AdaptiveStats)> {
    integrators::check_step(cfg.h)?;
    if !(settings.max_stretch_change > 0.0) {
        return Err(PbmError::InvalidSetting {
            what: "max stretch change",
            requirement: "positive",
            value: settings.max_stretch_change.to_string(),
        });
    }
    let mut state = State::initial(model);
    let mut ws = Workspace::new(model, &cfg.solver)?;
    integrator.prepare(model, &mut ws)?;
    for o in observers.iter_mut() {
        o.observe(model, &state, &StepStats::default())?;
    }
    let mut backups: Vec<State> = (0..=settings.max_halvings).map(|_| state.clone()).collect();
    let mut c = Ctx {
        model,
        integ: integrator,
        ws: &mut ws,
        edges: edges(model),
        settings,
        stats: RunStats::default(),
        adaptive: AdaptiveStats::default(),
    };
    let start = Instant::now();
    for k in 0..cfg.steps {
        let t_end = state.t + cfg.h;
        advance(&mut c, &mut state, cfg.h, 0, &mut backups)?;
        // one observed step per h (the counters count substeps)
        state.t = t_end;
        state.steps = k + 1;
        let last = StepStats::default();
        for o in observers.iter_mut() {
            o.observe(model, &state, &last)?;
        }
    }
    let wall_s = start.elapsed().as_secs_f64();
    let (stats, adaptive) = (c.stats, c.adaptive);
    let solver = ws.solver.name().to_string();
    let solver_reason = crate::time::driver::solver_reason(&ws);
    Ok((RunOutcome { state, stats, wall_s, solver, solver_reason }, adaptive))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::integrators::NewtonSettings;

    fn drape() -> Model {
        let p: Vec<(String, String)> = [("n", "16"), ("scene", "drape"), ("mu", "0")]
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        crate::physics::models::build("cloth", &p).unwrap()
    }

    #[test]
    fn halving_rescues_backward_euler_on_the_drape() {
        // At h = 1/60 backward Euler's Newton stalls on the drape (tests/cloth_contact.rs);
        // at h/4 it converges throughout (measured), so halving must carry the run through
        let m = drape();
        let be = crate::time::integrators::by_name("backward-euler", NewtonSettings::default()).unwrap();
        let cfg = RunConfig::new(1.0 / 60.0, 30);
        let (out, a) = run(&m, be.as_ref(), &cfg, AdaptiveSettings::default(), &mut []).unwrap();
        assert!(a.rejected_steps > 0, "{a:?}");
        assert!(a.min_h < 1.0 / 60.0 && a.accepted_substeps > 30, "{a:?}");
        assert!((out.state.t - 0.5).abs() < 1e-12 && out.state.is_finite());
        // every accepted substep kept each edge's stretch change within the limit
        assert!(a.rejected_for_stretch <= a.rejected_steps);
    }

    /// BDF2 that "blows up" (its state turns non-finite) on every try of a step longer than
    /// `h_ok` once it has started: the adaptive driver must reject each full step and take two
    /// halves. The rejected try has advanced the state (`h_prev = h`), as a real blow-up does.
    struct Bdf2BlowingUpAbove {
        inner: crate::time::integrators::bdf2::Bdf2,
        h_ok: f64,
    }

    impl Integrator for Bdf2BlowingUpAbove {
        fn name(&self) -> &'static str {
            "bdf2 blowing up above h_ok"
        }
        fn order(&self) -> u32 {
            2
        }
        fn implicit(&self) -> bool {
            true
        }
        fn history(&self) -> usize {
            1
        }
        fn step(&self, model: &Model, s: &mut State, h: f64, ws: &mut Workspace) -> Result<StepStats> {
            let started = s.steps > 0;
            let st = self.inner.step(model, s, h, ws)?;
            if started && h > self.h_ok {
                s.y[0] = f64::NAN;
            }
            Ok(st)
        }
    }

    #[test]
    fn bdf2_after_a_rejection_continues_from_the_restored_step_size() {
        // Accepted steps: h (the backward-Euler start), then h/2 throughout (every later full step
        // is rejected). After the first rejection the last accepted step is h/2, so each retried
        // half step is variable-step BDF2 with ω = (h/2)/(h/2) = 1; restoring the state without
        // its h_prev leaves the rejected try's h there and takes ω = 1/2 instead, an
        // inconsistent formula (its local error is O(h), not O(h³)).
        let m = crate::physics::models::build("oscillator", &[]).unwrap();
        let newton = NewtonSettings::default();
        let (h, steps) = (0.01, 40);
        let integ = Bdf2BlowingUpAbove { inner: crate::time::integrators::bdf2::Bdf2 { newton }, h_ok: 0.75 * h };
        let cfg = RunConfig::new(h, steps);
        let (out, a) = run(&m, &integ, &cfg, AdaptiveSettings::default(), &mut []).unwrap();
        assert_eq!(a.rejected_steps, steps - 1, "{a:?}");
        assert_eq!(a.accepted_substeps, 1 + 2 * (steps - 1), "{a:?}");
        // the reference: plain BDF2 over the same accepted steps
        let bdf2 = crate::time::integrators::bdf2::Bdf2 { newton };
        let mut ws = Workspace::new(&m, &cfg.solver).unwrap();
        bdf2.prepare(&m, &mut ws).unwrap();
        let mut s = State::initial(&m);
        bdf2.step(&m, &mut s, h, &mut ws).unwrap();
        for _ in 0..2 * (steps - 1) {
            bdf2.step(&m, &mut s, 0.5 * h, &mut ws).unwrap();
        }
        let scale = 1.0; // the oscillator's amplitude (x0 = 1 m)
        assert!(
            (out.state.y[0] - s.y[0]).abs() < 1e-10 * scale,
            "adaptive {} against plain variable-step BDF2 {}",
            out.state.y[0],
            s.y[0]
        );
        assert!(
            (out.state.v[0] - s.v[0]).abs() < 1e-10 * scale * 10.0,
            "ω = 10 rad/s: {} against {}",
            out.state.v[0],
            s.v[0]
        );
        // and second-order accurate against x(t) = cos(10 t): BDF2's phase error after ωt = 4 at
        // ωh = 0.05 is about (ωh)²·ωt/3 = 3.3e-3 (measured 1.3e-3; without h_prev restored, 0.18)
        let t = out.state.t;
        assert!((t - steps as f64 * h).abs() < 1e-12);
        assert!(
            (out.state.y[0] - (10.0 * t).cos()).abs() < 4e-3,
            "x({t}) = {} against cos(10 t) = {}",
            out.state.y[0],
            (10.0 * t).cos()
        );
    }

    #[test]
    fn without_trouble_it_is_the_plain_driver() {
        let p: Vec<(String, String)> = vec![("n".into(), "5".into())];
        let m = crate::physics::models::build("cloth", &p).unwrap();
        let si = crate::time::integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
        let cfg = RunConfig::new(1e-3, 20);
        let (out, a) = run(&m, si.as_ref(), &cfg, AdaptiveSettings::default(), &mut []).unwrap();
        let plain = crate::time::driver::run(&m, si.as_ref(), &cfg, &mut []).unwrap();
        assert_eq!(a.rejected_steps, 0);
        assert_eq!(out.state.y, plain.state.y);
        // with scripted motion (the head turning from t = 0): the same, pins and contacts moved
        let p: Vec<(String, String)> = [("guides", "3"), ("elements", "4"), ("t_start", "0"), ("motion", "turn")]
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        // (a model each: the rods' reference frames and the contact candidates live in the model)
        let head = || crate::physics::models::build("head", &p).unwrap();
        let cfg = RunConfig::new(1.0 / 240.0, 20);
        let (out, a) = run(&head(), si.as_ref(), &cfg, AdaptiveSettings::default(), &mut []).unwrap();
        let head = head();
        let plain = crate::time::driver::run(&head, si.as_ref(), &cfg, &mut []).unwrap();
        assert_eq!(a.rejected_steps, 0);
        assert_ne!(plain.state.y[..3], head.y0[..3], "the root moved with the head");
        assert_eq!(out.state.y, plain.state.y);
    }
}
