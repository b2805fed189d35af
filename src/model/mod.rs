//! Layer 3, the model: `M(y)·ÿ = F(y, ẏ, t)` as a mass matrix, a sum of forces, fixed degrees
//! of freedom and an initial state ([`Model`]), with what every model and integrator
//! shares: the force trait ([`force`]), the mass matrices ([`mass`]), the assembly of the
//! implicit system ([`assembly`]), the convergence scales ([`convergence`]), how a model is drawn
//! ([`drawing`]) and its parameters ([`params`]). Models know physics only; integrators and
//! solvers never look inside them. Imports only `error`, `memory` and `linalg`.

pub mod assembly;
pub mod convergence;
pub mod drawing;
pub mod force;
pub mod mass;
pub mod params;

use crate::error::{PbmError, Result};
pub use crate::linalg::constraint::SlidingConstraint;
use crate::model::force::Force;
use crate::model::mass::Mass;

/// A mechanical system ready to be integrated.
pub struct Model {
    /// The registry name it was built from (`chain`, `oscillator`, ...).
    pub name: String,
    /// The resolved parameters (defaults filled in), for summaries.
    pub params: Vec<(String, String)>,
    /// Initial configuration `y(0)`.
    pub y0: Vec<f64>,
    /// Initial velocity `ẏ(0)`.
    pub v0: Vec<f64>,
    /// The mass matrix.
    pub mass: Box<dyn Mass>,
    /// The force terms; `F` is their sum.
    pub forces: Vec<Box<dyn Force>>,
    /// `fixed[i]`: degree of freedom `i` keeps its initial value and velocity (a pin).
    pub fixed: Vec<bool>,
    /// Degrees of freedom per node for output and rendering (3 for particles, 1 for scalars).
    pub dofs_per_node: usize,
    /// Particles kept on a plane or a line (empty unless set after `new`); only the
    /// `filtered-pcg` solver can honour them (Baraff & Witkin 1998 §5).
    pub sliding: Vec<SlidingConstraint>,
    /// Scripted motion of fixed dofs (and per-step refreshes), applied by the driver at the start
    /// of every step; `None` for models whose pins stay where they start.
    pub kinematics: Option<Box<dyn Kinematics>>,
    /// What to change when full Newton does not converge on this model, if the generic advice
    /// (a smaller step, a larger iteration cap) is not the best (the CLI adds it to the error).
    pub newton_hint: Option<&'static str>,
    /// How to draw a state (points, anchors, polylines, triangles) for OBJ frames and mesh
    /// checks; every catalogue model sets one ([`Model::with_drawing`]).
    pub drawing: Option<crate::model::drawing::Drawing>,
}

/// Prescribed motion of fixed degrees of freedom, `y_fixed = p(t)`, applied by the driver
/// ([`Model::begin_step`]) before every step, and an optional correction after it
/// ([`Model::end_step`]).
///
/// Every integrator keeps `Δẏ = 0` on fixed dofs and moves them by its own position update, which
/// for the Euler family, semi-implicit and implicit midpoint is `y₁ = y₀ + h·ẏ₀` on fixed dofs. So
/// setting `y = p(t)` and `ẏ = (p(t+h) − p(t))/h` at the start of a step lands them exactly on
/// `p(t+h)`; BDF2 (`y₂ = (4y₁ − y₀)/3 + ⅔h·ẏ`) lands within `O(h²·p̈)`, which does not accumulate
/// since the next step starts from `p(t+h)` again. Free dofs see the moving pins through
/// `∂F/∂y·h·ẏ` in the linearised right-hand side (the fixed columns are eliminated, their `Δẏ` is 0).
pub trait Kinematics: Send + Sync {
    /// Write `y = p(t)` and `ẏ = (p(t+h) − p(t))/h` into the fixed dofs this script drives, then
    /// refresh any data the forces read from the start-of-step state (contact candidates).
    /// Called once per step, outside the step's solve; must not allocate.
    fn begin_step(&self, t: f64, h: f64, y: &mut [f64], v: &mut [f64]);

    /// Correct the state a step of size `h` ended in (at time `t`), before observers see it:
    /// e.g. impulses that stop strands passing through each other within the step
    /// ([`crate::physics::hair::impacts`]). Called once per accepted integrator step; must not allocate.
    /// Default: nothing.
    fn end_step(&self, _t: f64, _h: f64, _y: &mut [f64], _v: &mut [f64]) {}

    /// Counts of what the hooks did so far (e.g. impulses applied), for a run's `summary.json`
    /// (`model_counters`). Default: none.
    fn counters(&self) -> Option<serde_json::Value> {
        None
    }
}

impl Model {
    /// Assemble a model and check that its parts agree in size.
    pub fn new(
        name: &str,
        params: Vec<(String, String)>,
        y0: Vec<f64>,
        v0: Vec<f64>,
        mass: Box<dyn Mass>,
        forces: Vec<Box<dyn Force>>,
        fixed: Vec<bool>,
        dofs_per_node: usize,
    ) -> Result<Model> {
        let n = y0.len();
        for (what, got) in [("initial velocity", v0.len()), ("fixed-dof mask", fixed.len())] {
            if got != n {
                return Err(PbmError::DimensionMismatch { what, expected: n, got });
            }
        }
        let mut p = Vec::new();
        mass.pattern(&mut p);
        if p.iter().any(|&(r, c)| r >= n || c >= n) {
            return Err(PbmError::DimensionMismatch { what: "mass matrix pattern", expected: n, got: p.len() });
        }
        Ok(Model {
            name: name.to_string(),
            params,
            y0,
            v0,
            mass,
            forces,
            fixed,
            dofs_per_node,
            sliding: Vec::new(),
            kinematics: None,
            newton_hint: None,
            drawing: None,
        })
    }

    /// Attach the advice for a Newton solve that does not converge (see [`Model::newton_hint`]).
    pub fn with_newton_hint(mut self, hint: &'static str) -> Model {
        self.newton_hint = Some(hint);
        self
    }

    /// Attach how the model is drawn (see [`crate::model::drawing`]).
    pub fn with_drawing(mut self, d: crate::model::drawing::Drawing) -> Model {
        self.drawing = Some(d);
        self
    }

    /// Attach scripted motion of fixed dofs (see [`Kinematics`]).
    pub fn with_kinematics(mut self, k: Box<dyn Kinematics>) -> Model {
        self.kinematics = Some(k);
        self
    }

    /// Apply the scripted motion (if any) at the start of a step of size `h` from time `t`.
    pub fn begin_step(&self, t: f64, h: f64, y: &mut [f64], v: &mut [f64]) {
        if let Some(k) = &self.kinematics {
            k.begin_step(t, h, y, v);
        }
    }

    /// Apply the model's end-of-step correction (if any) after a step of size `h` ending at `t`.
    pub fn end_step(&self, t: f64, h: f64, y: &mut [f64], v: &mut [f64]) {
        if let Some(k) = &self.kinematics {
            k.end_step(t, h, y, v);
        }
    }

    /// Number of degrees of freedom (length of `y`).
    pub fn ndof(&self) -> usize {
        self.y0.len()
    }

    /// `f = F(y, ẏ, t)`, the sum of all forces.
    pub fn force(&self, y: &[f64], v: &[f64], t: f64, f: &mut [f64]) {
        f.iter_mut().for_each(|x| *x = 0.0);
        for force in &self.forces {
            force.add_force(y, v, t, f);
        }
    }

    /// Sum of the potentials of the forces that have one.
    pub fn potential_energy(&self, y: &[f64]) -> f64 {
        self.forces.iter().filter_map(|f| f.potential(y)).sum()
    }

    /// `½·ẏᵀ·M(y)·ẏ`.
    pub fn kinetic_energy(&self, y: &[f64], v: &[f64]) -> f64 {
        self.mass.kinetic_energy(y, v)
    }

    /// Kinetic plus potential energy.
    pub fn total_energy(&self, y: &[f64], v: &[f64]) -> f64 {
        self.kinetic_energy(y, v) + self.potential_energy(y)
    }

    /// Whether every force declares symmetric Jacobians (and the mass is symmetric, as always).
    pub fn symmetric(&self) -> bool {
        self.forces.iter().all(|f| f.symmetric())
    }

    /// Whether every force allows the energy merit ([`Force::energy_merit`]).
    pub fn energy_merit(&self) -> bool {
        self.forces.iter().all(|f| f.energy_merit())
    }

    /// Whether any degree of freedom is pinned.
    pub fn has_fixed(&self) -> bool {
        self.fixed.iter().any(|&b| b)
    }

    /// Zero the entries of `x` that belong to fixed degrees of freedom, and remove the
    /// constrained components of sliding particles (`x ← S·x` per particle).
    pub fn zero_fixed(&self, x: &mut [f64]) {
        for c in &self.sliding {
            c.project(x);
        }
        if self.has_fixed() {
            for (xi, &fx) in x.iter_mut().zip(&self.fixed) {
                if fx {
                    *xi = 0.0;
                }
            }
        }
    }
}
