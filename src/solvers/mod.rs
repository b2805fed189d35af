//! Linear solvers for the systems `A·x = b` that implicit integrators build, all behind one trait.
//!
//! A solver sees the matrix pattern once per run (`analyze`: orderings, symbolic factorisations,
//! buffers), then values many times (`factor`), then right-hand sides (`solve`). Nothing is
//! allocated after `analyze`.

pub mod cg;
pub mod dense_lu;
pub mod sparse_cholesky;
pub mod sparse_lu;

use crate::error::{PbmError, Result};
use crate::sparse::CscMatrix;

/// What one `solve` call reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SolveInfo {
    /// Iterations of an iterative method (0 for direct solvers).
    pub iterations: usize,
}

/// A linear solver for square sparse systems with a pattern fixed for the whole run.
pub trait LinearSolver: Send {
    /// The name it is selected by (`dense-lu`, `sparse-cholesky`, ...).
    fn name(&self) -> &'static str;
    /// Analyse the pattern of `a` (its values may be anything). Called once per run.
    fn analyze(&mut self, a: &CscMatrix) -> Result<()>;
    /// Factorise (or set up the preconditioner for) the current values of `a`.
    fn factor(&mut self, a: &CscMatrix) -> Result<()>;
    /// Solve `a·x = b`. On entry `x` holds a starting guess (used by iterative solvers, ignored
    /// by direct ones); on exit it holds the solution.
    fn solve(&mut self, a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo>;
}

/// The linear solvers by name; `auto` picks one from the system's size and symmetry.
pub const NAMES: [&str; 5] = ["auto", "dense-lu", "sparse-cholesky", "sparse-lu", "cg"];

/// One line per solver for `pbm list`.
pub fn descriptions() -> Vec<(&'static str, &'static str)> {
    vec![
        ("auto", "dense-lu up to 64 unknowns, else sparse-cholesky for symmetric systems (falling back to sparse-lu if not positive definite), else sparse-lu"),
        ("dense-lu", "dense LU with partial pivoting (faer); for small systems"),
        ("sparse-cholesky", "faer sparse Cholesky LLᵀ, symbolic analysis reused across steps; symmetric positive definite systems"),
        ("sparse-lu", "faer sparse LU with partial pivoting, symbolic analysis reused across steps"),
        ("cg", "Jacobi-preconditioned conjugate gradients, warm-started; symmetric positive definite systems"),
    ]
}

/// Check a solver name without building anything.
pub fn validate_name(name: &str) -> Result<()> {
    if NAMES.contains(&name) {
        Ok(())
    } else {
        Err(PbmError::UnknownName { kind: "solver", name: name.to_string(), known: NAMES.join(", ") })
    }
}

/// Build the solver called `name` for a system of `n` unknowns whose matrix is symmetric or not.
pub fn by_name(name: &str, n: usize, symmetric: bool) -> Result<Box<dyn LinearSolver>> {
    validate_name(name)?;
    Ok(match name {
        "dense-lu" => Box::new(dense_lu::DenseLu::default()),
        "sparse-cholesky" => Box::new(sparse_cholesky::SparseCholesky::default()),
        "sparse-lu" => Box::new(sparse_lu::SparseLu::default()),
        "cg" => Box::new(cg::JacobiCg::default()),
        _ => auto(n, symmetric),
    })
}

/// The automatic choice: dense LU for tiny systems; sparse Cholesky (with an LU fallback) for
/// symmetric ones; sparse LU otherwise.
pub fn auto(n: usize, symmetric: bool) -> Box<dyn LinearSolver> {
    if n <= 64 {
        Box::new(dense_lu::DenseLu::default())
    } else if symmetric {
        Box::new(CholeskyOrLu::default())
    } else {
        Box::new(sparse_lu::SparseLu::default())
    }
}

/// Sparse Cholesky that switches to sparse LU for the rest of the run the first time a
/// factorisation finds the matrix not positive definite (stiff springs under compression).
#[derive(Default)]
pub struct CholeskyOrLu {
    chol: sparse_cholesky::SparseCholesky,
    lu: Option<sparse_lu::SparseLu>,
}

impl LinearSolver for CholeskyOrLu {
    fn name(&self) -> &'static str {
        if self.lu.is_some() {
            "sparse-lu"
        } else {
            "sparse-cholesky"
        }
    }
    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        self.chol.analyze(a)
    }
    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        if let Some(lu) = &mut self.lu {
            return lu.factor(a);
        }
        if self.chol.factor(a).is_err() {
            let mut lu = sparse_lu::SparseLu::default();
            lu.analyze(a)?;
            lu.factor(a)?;
            self.lu = Some(lu);
        }
        Ok(())
    }
    fn solve(&mut self, a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        match &mut self.lu {
            Some(lu) => lu.solve(a, b, x),
            None => self.chol.solve(a, b, x),
        }
    }
}
