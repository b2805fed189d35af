//! Implicit midpoint: `x₁ = x₀ + h·G((x₀ + x₁)/2)` for `x = [y; ẏ]`, i.e. `y₁ = y₀ + h·(v₀ + v₁)/2`
//! and `M(v₁ − v₀) = h·F(y₀ + h·(v₀ + v₁)/4, (v₀ + v₁)/2, t + h/2)`, solved by Newton in `v₁`.
//! Second order, symplectic; conserves quadratic invariants (the energy of linear models).

use super::newton::{solve_stage, NewtonSettings, Stage};
use super::{Integrator, State, StepStats, Workspace};
use crate::error::Result;
use crate::model::Model;

/// Implicit midpoint with its Newton settings.
#[derive(Debug, Clone, Copy, Default)]
pub struct ImplicitMidpoint {
    pub newton: NewtonSettings,
}

impl Integrator for ImplicitMidpoint {
    fn name(&self) -> &'static str {
        "implicit-midpoint"
    }
    fn order(&self) -> u32 {
        2
    }
    fn implicit(&self) -> bool {
        true
    }
    fn step(&self, model: &Model, s: &mut State, h: f64, ws: &mut Workspace) -> Result<StepStats> {
        for i in 0..s.y.len() {
            ws.b[i] = s.y[i] + 0.25 * h * s.v[i];
            ws.c[i] = 0.5 * s.v[i];
        }
        ws.d.copy_from_slice(&s.v);
        ws.vn.copy_from_slice(&s.v);
        let st =
            Stage { c_y: 0.25 * h, c_w: 0.5, a: h, t: s.t + 0.5 * h, t_lin: s.t, at_start: false, mass_at_stage: true };
        let stats = solve_stage(model, ws, &st, &s.y, &s.v, &self.newton, false)?;
        for i in 0..s.y.len() {
            s.y[i] += 0.5 * h * (s.v[i] + ws.vn[i]);
            s.v[i] = ws.vn[i];
        }
        s.advance(h);
        Ok(stats)
    }
}

/// `|R(z)| = |(1 + z/2)/(1 − z/2)|` on `ẏ = λy`, `z = hλ`: exactly the left half-plane
/// (A-stable, `|R| = 1` on the imaginary axis: no numerical damping).
pub fn amplification(z: super::Complex) -> f64 {
    ((1.0 + z / 2.0) / (1.0 - z / 2.0)).norm()
}
