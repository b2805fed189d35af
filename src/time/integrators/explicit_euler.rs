//! Explicit (forward) Euler: `y₁ = y₀ + h·ẏ₀`, `ẏ₁ = ẏ₀ + h·M⁻¹F(y₀, ẏ₀)`.
//! On `ẍ = −ω²x` it multiplies `ω²x² + ẋ²` by exactly `1 + h²ω²` per step.

use super::{Integrator, State, StepStats, Workspace};
use crate::error::Result;
use crate::model::Model;

/// Explicit Euler (no settings).
#[derive(Debug, Clone, Copy, Default)]
pub struct ExplicitEuler;

impl Integrator for ExplicitEuler {
    fn name(&self) -> &'static str {
        "explicit-euler"
    }
    fn order(&self) -> u32 {
        1
    }
    fn implicit(&self) -> bool {
        false
    }
    fn step(&self, model: &Model, s: &mut State, h: f64, ws: &mut Workspace) -> Result<StepStats> {
        model.force(&s.y, &s.v, s.t, &mut ws.f);
        let factorizations = ws.acceleration_from_force(model, &s.y)?;
        for i in 0..s.y.len() {
            s.y[i] += h * s.v[i];
            s.v[i] += h * ws.a[i];
        }
        s.advance(h);
        Ok(StepStats { force_evals: 1, factorizations, ..StepStats::default() })
    }
}

/// `|R(z)| = |1 + z|` on `ẏ = λy`, `z = hλ`: stable inside the unit disc centred at −1.
pub fn amplification(z: super::Complex) -> f64 {
    (1.0 + z).norm()
}
