//! Counters: what each step cost, reported as output (force and Jacobian evaluations,
//! factorisations, linear and Newton iterations, the final Newton residual).

use serde::Serialize;

/// The work done by one step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StepStats {
    pub force_evals: usize,
    pub jacobian_evals: usize,
    pub factorizations: usize,
    pub linear_solves: usize,
    pub linear_iterations: usize,
    pub newton_iterations: usize,
    /// Final Newton residual `‖r‖₂` (N·s); `None` for steps that solve no nonlinear system.
    pub residual: Option<f64>,
}

/// Totals over a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct RunStats {
    pub steps: usize,
    pub force_evals: usize,
    pub jacobian_evals: usize,
    pub factorizations: usize,
    pub linear_solves: usize,
    pub linear_iterations: usize,
    pub newton_iterations: usize,
    pub max_newton_iterations: usize,
    /// Largest final Newton residual over the run.
    pub max_residual: Option<f64>,
}

impl RunStats {
    /// Add one step's counters.
    pub fn add(&mut self, s: &StepStats) {
        self.steps += 1;
        self.force_evals += s.force_evals;
        self.jacobian_evals += s.jacobian_evals;
        self.factorizations += s.factorizations;
        self.linear_solves += s.linear_solves;
        self.linear_iterations += s.linear_iterations;
        self.newton_iterations += s.newton_iterations;
        self.max_newton_iterations = self.max_newton_iterations.max(s.newton_iterations);
        if let Some(r) = s.residual {
            self.max_residual = Some(self.max_residual.map_or(r, |m: f64| m.max(r)));
        }
    }
}
