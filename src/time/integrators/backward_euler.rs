//! Backward Euler: solve `M(v₁ − v₀) = h·F(y₀ + h·v₁, v₁)` by full Newton, then `y₁ = y₀ + h·v₁`
//! (Baraff & Witkin 1998, §3). The first Newton iterate is the semi-implicit step.

use super::newton::{solve_stage, NewtonSettings, Stage};
use super::{Integrator, State, StepStats, Workspace};
use crate::error::Result;
use crate::model::Model;

/// Backward Euler with its Newton settings.
#[derive(Debug, Clone, Copy, Default)]
pub struct BackwardEuler {
    pub newton: NewtonSettings,
}

/// Load the backward-Euler stage `ŷ = y₀, c_y = h, ŵ = 0, c_w = 1, v̂ = v₀, a = h` into `ws`.
pub(crate) fn load_stage(s: &State, h: f64, ws: &mut Workspace) -> Stage {
    ws.b.copy_from_slice(&s.y);
    ws.c.iter_mut().for_each(|x| *x = 0.0);
    ws.d.copy_from_slice(&s.v);
    ws.vn.copy_from_slice(&s.v);
    start_stage(s, h)
}

/// The backward-Euler stage `M(v − v₀) = h·F(y₀ + h·v, v, t + h)` linearised at its start `(y₀, v₀)`.
pub(crate) fn start_stage(s: &State, h: f64) -> Stage {
    Stage { c_y: h, c_w: 1.0, a: h, t: s.t + h, t_lin: s.t, at_start: true, mass_at_stage: false }
}

/// Write the solved velocity `ws.vn` and `y₁ = y₀ + h·v₁` into the state.
pub(crate) fn finish(s: &mut State, h: f64, ws: &Workspace) {
    for ((y, v), &vn) in s.y.iter_mut().zip(s.v.iter_mut()).zip(&ws.vn) {
        *v = vn;
        *y += h * vn;
    }
    s.advance(h);
}

impl Integrator for BackwardEuler {
    fn name(&self) -> &'static str {
        "backward-euler"
    }
    fn order(&self) -> u32 {
        1
    }
    fn implicit(&self) -> bool {
        true
    }
    fn step(&self, model: &Model, s: &mut State, h: f64, ws: &mut Workspace) -> Result<StepStats> {
        let st = load_stage(s, h, ws);
        let stats = solve_stage(model, ws, &st, &s.y, &s.v, &self.newton, false)?;
        finish(s, h, ws);
        Ok(stats)
    }
}

/// `|R(z)| = |1/(1 − z)|` on `ẏ = λy`, `z = hλ`: stable outside the unit disc centred at +1
/// (A-stable, L-stable). The semi-implicit step has the same function: on a linear problem it is
/// backward Euler.
pub fn amplification(z: super::Complex) -> f64 {
    (1.0 / (1.0 - z)).norm()
}
