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

/// An integrator's entry in the catalogue: what the CLI lists, the tests and the experiments
/// iterate over. Adding an integrator is its own file and one line here.
pub struct IntegratorInfo {
    /// The name it is selected by.
    pub name: &'static str,
    /// One line for `pbm list`: the update and its order.
    pub summary: &'static str,
    /// Build it with the given Newton settings (methods without a nonlinear solve ignore them).
    pub build: fn(NewtonSettings) -> Box<dyn Integrator>,
    /// `|R(z)|` on the test equation `ẏ = λy`, `z = hλ` (for multistep methods the largest root
    /// of the characteristic polynomial), from the textbook closed form; `None` for a
    /// partitioned method, which has no single stability function.
    pub amplification: Option<fn(Complex) -> f64>,
}

/// A complex number, the argument of the stability functions.
pub type Complex = nalgebra::Complex<f64>;

/// Every integrator the testbed knows.
pub const CATALOGUE: &[IntegratorInfo] = &[
    IntegratorInfo {
        name: "explicit-euler",
        summary: "y₁ = y₀ + h·ẏ₀, ẏ₁ = ẏ₀ + h·M⁻¹F(y₀, ẏ₀); order 1",
        build: |_| Box::new(explicit_euler::ExplicitEuler),
        amplification: Some(explicit_euler::amplification),
    },
    IntegratorInfo {
        name: "symplectic-euler",
        summary: "ẏ₁ = ẏ₀ + h·M⁻¹F(y₀, ẏ₀), then y₁ = y₀ + h·ẏ₁; order 1, symplectic",
        build: |_| Box::new(symplectic_euler::SymplecticEuler),
        amplification: None,
    },
    IntegratorInfo {
        name: "backward-euler",
        summary: "M(v₁ − v₀) = h·F(y₀ + h·v₁, v₁) solved by full Newton with line search; order 1",
        build: |newton| Box::new(backward_euler::BackwardEuler { newton }),
        amplification: Some(backward_euler::amplification),
    },
    IntegratorInfo {
        name: "semi-implicit",
        summary: "one Newton step of backward Euler (Baraff & Witkin 1998); order 1",
        build: |_| Box::new(semi_implicit::SemiImplicit),
        amplification: Some(backward_euler::amplification),
    },
    IntegratorInfo {
        name: "semi-implicit-first-order",
        summary: "the same step in first-order form (I − h·∂G/∂x)·Δx = h·G(xₙ), 2n unknowns (verification)",
        build: |_| Box::new(first_order::SemiImplicitFirstOrder),
        amplification: Some(backward_euler::amplification),
    },
    IntegratorInfo {
        name: "implicit-midpoint",
        summary: "x₁ = x₀ + h·G((x₀ + x₁)/2) solved by Newton; order 2, symplectic",
        build: |newton| Box::new(implicit_midpoint::ImplicitMidpoint { newton }),
        amplification: Some(implicit_midpoint::amplification),
    },
    IntegratorInfo {
        name: "bdf2",
        summary: "x₂ − 4/3·x₁ + 1/3·x₀ = 2/3·h·G(x₂) solved by Newton, backward-Euler start; order 2",
        build: |newton| Box::new(bdf2::Bdf2 { newton }),
        amplification: Some(bdf2::amplification),
    },
];

/// The integrators by name, in catalogue order.
pub const NAMES: [&str; CATALOGUE.len()] = {
    let mut names = [""; CATALOGUE.len()];
    let mut i = 0;
    while i < CATALOGUE.len() {
        names[i] = CATALOGUE[i].name;
        i += 1;
    }
    names
};

/// One line per integrator for `pbm list`.
pub fn descriptions() -> Vec<(&'static str, &'static str)> {
    CATALOGUE.iter().map(|i| (i.name, i.summary)).collect()
}

/// The catalogue entry called `name`.
pub fn info(name: &str) -> Result<&'static IntegratorInfo> {
    CATALOGUE.iter().find(|i| i.name == name).ok_or_else(|| PbmError::UnknownName {
        kind: "integrator",
        name: name.to_string(),
        known: NAMES.join(", "),
    })
}

/// Build the integrator called `name` with the given Newton settings.
pub fn by_name(name: &str, newton: NewtonSettings) -> Result<Box<dyn Integrator>> {
    Ok((info(name)?.build)(newton))
}

/// Check a step size: positive and finite.
pub fn check_step(h: f64) -> Result<()> {
    if h > 0.0 && h.is_finite() {
        Ok(())
    } else {
        Err(PbmError::NonPositiveStep { h })
    }
}
