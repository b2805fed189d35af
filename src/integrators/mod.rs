//! Time integrators: each a struct holding only its settings, all behind one trait, all runnable
//! over every model. Buffers live in the [`Workspace`]; counters come back as [`StepStats`].

pub mod backward_euler;
pub mod bdf2;
pub mod explicit_euler;
pub mod first_order;
pub mod implicit_midpoint;
pub mod jacobian_policy;
pub mod merit;
pub mod newton;
pub mod semi_implicit;
pub mod stats;
pub mod symplectic_euler;
pub mod workspace;

pub use jacobian_policy::JacobianPolicy;
pub use merit::Merit;
pub use newton::NewtonSettings;
pub use stats::{RunStats, StepStats};
pub use workspace::{State, Workspace};

use crate::error::{PbmError, Result};
use crate::model::Model;

/// A one-step (or multistep, with history in [`State`]) method for `M·ÿ = F(y, ẏ, t)`.
pub trait Integrator: Send + Sync {
    /// The name it is selected by.
    fn name(&self) -> &'static str;
    /// Order of accuracy.
    fn order(&self) -> u32;
    /// Whether a step solves a linear or nonlinear system.
    fn implicit(&self) -> bool;
    /// Past steps it uses besides the current state (BDF2: 1).
    fn history(&self) -> usize {
        0
    }
    /// Build integrator-specific buffers in the workspace (called once before a run).
    fn prepare(&self, _model: &Model, _ws: &mut Workspace) -> Result<()> {
        Ok(())
    }
    /// Advance `state` by `h`. On error `state` is left as it was.
    fn step(&self, model: &Model, state: &mut State, h: f64, ws: &mut Workspace) -> Result<StepStats>;
}

/// The integrators by name.
pub const NAMES: [&str; 7] = [
    "explicit-euler",
    "symplectic-euler",
    "backward-euler",
    "semi-implicit",
    "semi-implicit-first-order",
    "implicit-midpoint",
    "bdf2",
];

/// One line per integrator for `pbm list`.
pub fn descriptions() -> Vec<(&'static str, &'static str)> {
    vec![
        ("explicit-euler", "y₁ = y₀ + h·ẏ₀, ẏ₁ = ẏ₀ + h·M⁻¹F(y₀, ẏ₀); order 1"),
        ("symplectic-euler", "ẏ₁ = ẏ₀ + h·M⁻¹F(y₀, ẏ₀), then y₁ = y₀ + h·ẏ₁; order 1, symplectic"),
        ("backward-euler", "M(v₁ − v₀) = h·F(y₀ + h·v₁, v₁) solved by full Newton with line search; order 1"),
        ("semi-implicit", "one Newton step of backward Euler (Baraff & Witkin 1998); order 1"),
        ("semi-implicit-first-order", "the same step in first-order form (I − h·∂G/∂x)·Δx = h·G(xₙ), 2n unknowns (verification)"),
        ("implicit-midpoint", "x₁ = x₀ + h·G((x₀ + x₁)/2) solved by Newton; order 2, symplectic"),
        ("bdf2", "x₂ − 4/3·x₁ + 1/3·x₀ = 2/3·h·G(x₂) solved by Newton, backward-Euler start; order 2"),
    ]
}

/// Build the integrator called `name` with the given Newton settings.
pub fn by_name(name: &str, newton: NewtonSettings) -> Result<Box<dyn Integrator>> {
    Ok(match name {
        "explicit-euler" => Box::new(explicit_euler::ExplicitEuler),
        "symplectic-euler" => Box::new(symplectic_euler::SymplecticEuler),
        "backward-euler" => Box::new(backward_euler::BackwardEuler { newton }),
        "semi-implicit" => Box::new(semi_implicit::SemiImplicit),
        "semi-implicit-first-order" => Box::new(first_order::SemiImplicitFirstOrder),
        "implicit-midpoint" => Box::new(implicit_midpoint::ImplicitMidpoint { newton }),
        "bdf2" => Box::new(bdf2::Bdf2 { newton }),
        _ => {
            return Err(PbmError::UnknownName { kind: "integrator", name: name.to_string(), known: NAMES.join(", ") })
        }
    })
}

/// Check a step size: positive and finite.
pub fn check_step(h: f64) -> Result<()> {
    if h > 0.0 && h.is_finite() {
        Ok(())
    } else {
        Err(PbmError::NonPositiveStep { h })
    }
}
