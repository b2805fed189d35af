//! BDF2: `x₂ − 4/3·x₁ + 1/3·x₀ = 2/3·h·G(x₂)` for `x = [y; ẏ]`, i.e. `y₂ = (4y₁ − y₀)/3 + 2/3·h·v₂`
//! and `M(v₂ − (4v₁ − v₀)/3) = 2/3·h·F(y₂, v₂)`, solved by Newton in `v₂`. Second order, L-stable.
//! Constant step only; the first step is backward Euler (its O(h²) local error keeps order 2).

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
        for i in 0..s.y.len() {
            ws.b[i] = (4.0 * s.y[i] - s.y_prev[i]) / 3.0;
            ws.d[i] = (4.0 * s.v[i] - s.v_prev[i]) / 3.0;
            ws.c[i] = 0.0;
        }
        ws.vn.copy_from_slice(&s.v);
        let st = Stage { c_y: 2.0 * h / 3.0, c_w: 1.0, a: 2.0 * h / 3.0, t: s.t + h, t_lin: s.t, at_start: false };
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
