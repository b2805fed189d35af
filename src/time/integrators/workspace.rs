//! The state being integrated and the workspace of buffers every integrator steps in.
//! Everything is allocated by [`Workspace::new`]; a step allocates nothing.

use crate::error::{PbmError, Result};
use crate::linalg::solvers::{self, LinearSolver};
use crate::model::assembly::Assembly;
use crate::model::convergence::ForceScale;
use crate::model::Model;

/// The state `(t, y, ẏ)`, with the previous step kept for multistep methods (BDF2).
#[derive(Debug, PartialEq)]
pub struct State {
    pub t: f64,
    pub y: Vec<f64>,
    pub v: Vec<f64>,
    /// `y` one step back (valid when `steps > 0`).
    pub y_prev: Vec<f64>,
    /// `ẏ` one step back (valid when `steps > 0`).
    pub v_prev: Vec<f64>,
    /// Steps taken since the start (a multistep method starts itself while this is 0).
    pub steps: usize,
    /// Size of the last step taken (0 before the first); variable-step BDF2 reads it.
    pub h_prev: f64,
}

impl Clone for State {
    fn clone(&self) -> State {
        State {
            t: self.t,
            y: self.y.clone(),
            v: self.v.clone(),
            y_prev: self.y_prev.clone(),
            v_prev: self.v_prev.clone(),
            steps: self.steps,
            h_prev: self.h_prev,
        }
    }
    /// Copy into the existing buffers (no allocation when the sizes match: a retried step, a reset).
    fn clone_from(&mut self, o: &State) {
        self.t = o.t;
        self.y.clone_from(&o.y);
        self.v.clone_from(&o.v);
        self.y_prev.clone_from(&o.y_prev);
        self.v_prev.clone_from(&o.v_prev);
        self.steps = o.steps;
        self.h_prev = o.h_prev;
    }
}

impl State {
    /// The model's initial state at `t = 0`.
    pub fn initial(model: &Model) -> State {
        State::new(0.0, model.y0.clone(), model.v0.clone())
    }

    /// A state with no history.
    pub fn new(t: f64, y: Vec<f64>, v: Vec<f64>) -> State {
        let n = y.len();
        State { t, y, v, y_prev: vec![0.0; n], v_prev: vec![0.0; n], steps: 0, h_prev: 0.0 }
    }

    /// Remember the current state as the previous one (call at the start of a step).
    pub fn push_history(&mut self) {
        self.y_prev.copy_from_slice(&self.y);
        self.v_prev.copy_from_slice(&self.v);
    }

    /// Finish a step of size `h`: advance the clock and the step count.
    pub fn advance(&mut self, h: f64) {
        self.t += h;
        self.steps += 1;
        self.h_prev = h;
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.y.iter().chain(&self.v).all(|x| x.is_finite())
    }
}

/// Buffers, Jacobian storage and the linear solver for one run of one model.
pub struct Workspace {
    pub asm: Assembly,
    pub solver: Box<dyn LinearSolver>,
    /// Force vector `F`.
    pub f: Vec<f64>,
    /// Newton residual.
    pub r: Vec<f64>,
    /// Right-hand side of a linear solve.
    pub rhs: Vec<f64>,
    /// Solution of a linear solve (kept between steps as a warm start for iterative solvers).
    pub dx: Vec<f64>,
    /// Velocity unknown of the implicit stage.
    pub vn: Vec<f64>,
    /// Scratch vectors.
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub c: Vec<f64>,
    pub d: Vec<f64>,
    pub e: Vec<f64>,
    /// Trial velocity of the line search.
    pub vt: Vec<f64>,
    /// The `2n×2n` first-order system, built by `prepare` of the first-order integrator only.
    pub first_order: Option<super::first_order::FirstOrderSystem>,
    /// `‖r‖₂` after each Newton iteration of the last implicit step (capacity reserved up front).
    pub residual_history: Vec<f64>,
    /// Whether the system matrix currently holds just `M` (factorised), for explicit steps with
    /// a non-diagonal constant mass.
    pub mass_factored: bool,
    /// The force scale and round-off floor of Newton's stopping test ([`crate::model::convergence`]).
    pub scales: ForceScale,
    /// Which stage Jacobian the solver's factor is of, for `--newton-jacobian` ([`super::jacobian_policy`]).
    pub kept: super::jacobian_policy::KeptFactor,
}

impl Workspace {
    /// Analyse the model's patterns and build the solver called `solver` (see `solvers::NAMES`).
    pub fn new(model: &Model, solver: &str) -> Result<Workspace> {
        let n = model.ndof();
        let mut asm = Assembly::new(model);
        let mut solver = solvers::by_name(solver, model.symmetric())?;
        // refused on symmetry before the pattern is analysed, so that a solver refused for both
        // reasons gets the message whose suggestions run this model
        solvers::check_symmetry(solver.name(), model.symmetric())?;
        solver.set_filter(&model.fixed, &model.sliding)?;
        solver.analyze(&asm.system)?;
        solvers::check_symmetry(solver.name(), model.symmetric())?;
        if let Some(slots) = solver.direct_slots() {
            asm.connect_direct(slots);
        }
        let z = || vec![0.0; n];
        Ok(Workspace {
            asm,
            solver,
            f: z(),
            r: z(),
            rhs: z(),
            dx: z(),
            vn: z(),
            a: z(),
            b: z(),
            c: z(),
            d: z(),
            e: z(),
            vt: z(),
            first_order: None,
            residual_history: Vec::with_capacity(256),
            mass_factored: false,
            scales: ForceScale::new(model),
            kept: Default::default(),
        })
    }

    /// Use `solver` from now on: hand it the constraints, analyse the pattern and connect (or
    /// disconnect) the direct assembly to its storage.
    pub fn replace_solver(&mut self, model: &Model, mut solver: Box<dyn LinearSolver>) -> Result<()> {
        solver.set_filter(&model.fixed, &model.sliding)?;
        solver.analyze(&self.asm.system)?;
        solvers::check_symmetry(solver.name(), model.symmetric())?;
        match solver.direct_slots() {
            Some(slots) => {
                self.asm.connect_direct(slots);
            }
            None => self.asm.disconnect_direct(),
        }
        self.solver = solver;
        self.kept.clear();
        Ok(())
    }

    /// Assemble `A = α·M − β·∂F/∂ẏ − γ·∂F/∂y` from the last evaluations and factorise it:
    /// straight into the solver's own storage when it offers one (`asm.system` then keeps old
    /// values), through `asm.system` otherwise.
    pub fn factor_system(&mut self, alpha: f64, beta: f64, gamma: f64) -> Result<()> {
        self.kept.clear();
        if self.asm.has_direct() {
            self.asm.assemble_direct(alpha, beta, gamma, self.solver.direct_values());
            if self.solver.factor_direct()? {
                return Ok(());
            }
        }
        self.asm.assemble(alpha, beta, gamma);
        self.solver.factor(&self.asm.system)
    }

    /// `a = M(y)⁻¹·f` (both workspace buffers), zero on fixed dofs: a division for lumped
    /// masses, a linear solve otherwise. Returns the number of factorisations done.
    pub fn acceleration_from_force(&mut self, model: &Model, y: &[f64]) -> Result<usize> {
        if let Some(m) = model.mass.lumped() {
            for ((a, &fi), &mi) in self.a.iter_mut().zip(&self.f).zip(m) {
                *a = fi / mi;
            }
            model.zero_fixed(&mut self.a);
            return Ok(0);
        }
        // A failed factorisation or solve of M alone means M(y) is singular here.
        let singular = |e: PbmError| match e {
            PbmError::LinearSolveFailed { reason, .. } => PbmError::SingularMass { model: model.name.clone(), reason },
            other => other,
        };
        let mut factorizations = 0;
        if !self.mass_factored || model.mass.depends_on_state() {
            self.asm.eval_mass(model, y);
            self.factor_system(1.0, 0.0, 0.0).map_err(singular)?;
            self.mass_factored = true;
            factorizations = 1;
        }
        self.rhs.copy_from_slice(&self.f);
        model.zero_fixed(&mut self.rhs);
        self.a.iter_mut().for_each(|x| *x = 0.0);
        self.solver.solve(&self.asm.system, &self.rhs, &mut self.a).map_err(singular)?;
        Ok(factorizations)
    }
}
