//! Semi-implicit Euler: one Newton step of backward Euler (Baraff & Witkin 1998, eq. 6–7):
//! `(M − h·∂F/∂ẏ − h²·∂F/∂y)·Δv = h·(F₀ + h·∂F/∂y·v₀)`, `v₁ = v₀ + Δv`, `y₁ = y₀ + h·v₁`.

use super::backward_euler::{finish, start_stage};
use super::newton::{solve_stage, NewtonSettings};
use super::{Integrator, State, StepStats, Workspace};
use crate::error::Result;
use crate::model::Model;

/// The Baraff–Witkin step (no settings: it never iterates).
#[derive(Debug, Clone, Copy, Default)]
pub struct SemiImplicit;

impl Integrator for SemiImplicit {
    fn name(&self) -> &'static str {
        "semi-implicit"
    }
    fn order(&self) -> u32 {
        1
    }
    fn implicit(&self) -> bool {
        true
    }
    fn step(&self, model: &Model, s: &mut State, h: f64, ws: &mut Workspace) -> Result<StepStats> {
        // one Newton iteration from v₀ reads only (y₀, v₀): no stage vectors to load
        let st = start_stage(s, h);
        let stats = solve_stage(model, ws, &st, &s.y, &s.v, &NewtonSettings::default(), true)?;
        finish(s, h, ws);
        Ok(stats)
    }
}
