//! BDF2: `x₂ − 4/3·x₁ + 1/3·x₀ = 2/3·h·G(x₂)` for `x = [y; ẏ]`, i.e. `y₂ = (4y₁ − y₀)/3 + 2/3·h·v₂`
//! and `M(v₂ − (4v₁ − v₀)/3) = 2/3·h·F(y₂, v₂)`, solved by Newton in `v₂`. Second order, L-stable.
//! The first step is backward Euler (its O(h²) local error keeps order 2).
//!
//! A step `h` after a step `h_prev` uses the variable-step form with `ω = h/h_prev`
//! (Hairer, Nørsett & Wanner, *Solving ODEs I*, §III.5):
//! `x₂ − (1+ω)²/(1+2ω)·x₁ + ω²/(1+2ω)·x₀ = (1+ω)/(1+2ω)·h·G(x₂)`, which is the formula above at
//! `ω = 1` (the same operations, so constant steps give the same numbers) and zero-stable for
//! `ω < 1 + √2`: the halved and doubled steps of `--adaptive` (`ω = ½, 2`) qualify.

use super::backward_euler::BackwardEuler;
use super::newton::{solve_stage, NewtonSettings, Stage};
use super::{Integrator, State, StepStats, Workspace};
use crate::error::Result;
use crate::model::Model;

/// BDF2 with its Newton settings.
#[derive(Debug, Clone, Copy, Default)]
pub struct Bdf2 {
    pub newton: NewtonSettings,
}

impl Integrator for Bdf2 {
    fn name(&self) -> &'static str {
        "bdf2"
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
        if s.steps == 0 {
            s.push_history();
            return BackwardEuler { newton: self.newton }.step(model, s, h, ws);
        }
        let omega = if s.h_prev > 0.0 { h / s.h_prev } else { 1.0 };
        let (a1, a0, den) = ((1.0 + omega) * (1.0 + omega), omega * omega, 1.0 + 2.0 * omega);
        for i in 0..s.y.len() {
            ws.b[i] = (a1 * s.y[i] - a0 * s.y_prev[i]) / den;
            ws.d[i] = (a1 * s.v[i] - a0 * s.v_prev[i]) / den;
            ws.c[i] = 0.0;
        }
        ws.vn.copy_from_slice(&s.v);
        let c = (1.0 + omega) * h / den;
        let st = Stage { c_y: c, c_w: 1.0, a: c, t: s.t + h, t_lin: s.t, at_start: false, mass_at_stage: true };
        let stats = solve_stage(model, ws, &st, &s.y, &s.v, &self.newton, false)?;
        s.push_history();
        for i in 0..s.y.len() {
            s.v[i] = ws.vn[i];
            s.y[i] = ws.b[i] + st.c_y * ws.vn[i];
        }
        s.advance(h);
        Ok(stats)
    }
}

/// The largest root modulus of `(3/2 − z)·ξ² − 2ξ + 1/2 = 0`, BDF2's characteristic
/// polynomial on `ẏ = λy`, `z = hλ` (A-stable: below 1 in the whole left half-plane).
pub fn amplification(z: super::Complex) -> f64 {
    let a = 1.5 - z;
    let disc = (super::Complex::new(4.0, 0.0) - 2.0 * a).sqrt();
    let r1 = (2.0 + disc) / (2.0 * a);
    let r2 = (2.0 - disc) / (2.0 * a);
    r1.norm().max(r2.norm())
}
