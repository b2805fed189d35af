//! Symplectic Euler (velocity first): `ẏ₁ = ẏ₀ + h·M⁻¹F(y₀, ẏ₀)`, then `y₁ = y₀ + h·ẏ₁`.
//! Stable on `ẍ = −ω²x` for `hω < 2`, with bounded energy error (Hairer, Lubich & Wanner, GNI §I.1).

use super::{Integrator, State, StepStats, Workspace};
use crate::error::Result;
use crate::model::Model;

/// Symplectic Euler (no settings).
#[derive(Debug, Clone, Copy, Default)]
pub struct SymplecticEuler;

impl Integrator for SymplecticEuler {
    fn name(&self) -> &'static str {
        "symplectic-euler"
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
            s.v[i] += h * ws.a[i];
            s.y[i] += h * s.v[i];
        }
        s.advance(h);
        Ok(StepStats { force_evals: 1, factorizations, ..StepStats::default() })
    }
}
