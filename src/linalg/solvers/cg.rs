//! Jacobi-preconditioned conjugate gradients on the CSC matrix, warm-started from the `x`
//! passed in, for symmetric positive definite systems.

use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::sparse::CscMatrix;

const NAME: &str = "cg";

/// Preconditioned CG with `M = diag(A)`, stopping at `‖b − A·x‖ ≤ rel_tol·‖b‖` (checked on the
/// true residual, not only the recursively updated one).
pub struct JacobiCg {
    /// Relative tolerance on `‖b − A·x‖ / ‖b‖` (default `1e-10`).
    pub rel_tol: f64,
    /// Iteration cap; `0` means `max(10·n, 1000)`.
    pub max_iterations: usize,
    inv_diag: Vec<f64>,
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    factored: bool,
}

impl Default for JacobiCg {
    fn default() -> Self {
        JacobiCg {
            rel_tol: 1e-10,
            max_iterations: 0,
            inv_diag: Vec::new(),
            r: Vec::new(),
            z: Vec::new(),
            p: Vec::new(),
            q: Vec::new(),
            factored: false,
        }
    }
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl LinearSolver for JacobiCg {
    fn name(&self) -> &'static str {
        NAME
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        let n = a.n;
        for v in [&mut self.inv_diag, &mut self.r, &mut self.z, &mut self.p, &mut self.q] {
            *v = vec![0.0; n];
        }
        self.factored = false;
        Ok(())
    }

    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        self.factored = false;
        super::check_dim("matrix size", self.inv_diag.len(), a.n)?;
        for (i, inv) in self.inv_diag.iter_mut().enumerate() {
            let d = a.values[a.diag_idx[i]];
            if !(d > 0.0 && d.is_finite()) {
                return Err(PbmError::LinearSolveFailed {
                    solver: NAME,
                    reason: format!("diagonal entry {i} is {d}; Jacobi preconditioning needs positive diagonals"),
                });
            }
            *inv = 1.0 / d;
        }
        self.factored = true;
        Ok(())
    }

    fn solve(&mut self, a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        let n = self.inv_diag.len();
        super::check_dim("matrix size", n, a.n)?;
        super::check_solve(NAME, n, self.factored, b, x)?;
        let Self { inv_diag, r, z, p, q, rel_tol, max_iterations, .. } = self;
        let jacobi = |r: &[f64], z: &mut [f64]| {
            for i in 0..r.len() {
                z[i] = inv_diag[i] * r[i];
            }
            Ok(())
        };
        let bufs = Buffers { r, z, p, q };
        pcg(NAME, b, x, *rel_tol, *max_iterations, bufs, |v, out| a.mul_vec(v, out), jacobi)
    }
}

/// The work vectors of [`pcg`], each of the system's length.
pub(crate) struct Buffers<'a> {
    pub r: &'a mut [f64],
    pub z: &'a mut [f64],
    pub p: &'a mut [f64],
    pub q: &'a mut [f64],
}

/// Preconditioned CG for `A·x = b` from the guess in `x`, `A` given by `mul` (`out = A·v`) and
/// `M⁻¹` by `precondition` (`z = M⁻¹·r`, symmetric positive definite), stopping at
/// `‖b − A·x‖ ≤ rel_tol·‖b‖` on the true residual; `max_iterations = 0` means `max(10·n, 1000)`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn pcg(
    solver: &'static str,
    b: &[f64],
    x: &mut [f64],
    rel_tol: f64,
    max_iterations: usize,
    bufs: Buffers<'_>,
    mul: impl Fn(&[f64], &mut [f64]),
    mut precondition: impl FnMut(&[f64], &mut [f64]) -> Result<()>,
) -> Result<SolveInfo> {
    let n = b.len();
    if !(rel_tol > 0.0 && rel_tol.is_finite()) {
        return Err(PbmError::InvalidSetting {
            what: "conjugate-gradient relative tolerance",
            requirement: "positive and finite",
            value: rel_tol.to_string(),
        });
    }
    let max_iterations = if max_iterations == 0 { (10 * n).max(1000) } else { max_iterations };
    let norm_b = dot(b, b).sqrt();
    if norm_b == 0.0 {
        x.fill(0.0);
        return Ok(SolveInfo { iterations: 0 });
    }
    if !norm_b.is_finite() || !x.iter().all(|v| v.is_finite()) {
        return Err(PbmError::LinearSolveFailed {
            solver,
            reason: "right-hand side or starting guess is not finite".into(),
        });
    }
    let target = rel_tol * norm_b;
    let Buffers { r, z, p, q } = bufs;
    let residual = |x: &[f64], r: &mut [f64]| {
        mul(x, r);
        for (ri, bi) in r.iter_mut().zip(b) {
            *ri = bi - *ri;
        }
        dot(r, r).sqrt()
    };
    let mut norm_r = residual(x, r);
    if norm_r <= target {
        return Ok(SolveInfo { iterations: 0 });
    }
    // z = M⁻¹·r, p = z; rᵀz
    let restart = |precondition: &mut dyn FnMut(&[f64], &mut [f64]) -> Result<()>,
                   r: &[f64],
                   z: &mut [f64],
                   p: &mut [f64]|
     -> Result<f64> {
        precondition(r, z)?;
        p.copy_from_slice(z);
        Ok(dot(r, z))
    };
    let mut rz = restart(&mut precondition, r, z, p)?;
    for it in 1..=max_iterations {
        mul(p, q);
        let pq = dot(p, q);
        if !(pq > 0.0 && pq.is_finite()) {
            // pᵀA·p ≤ 0: A is not positive definite (or the iteration broke down).
            return Err(PbmError::CgDidNotConverge { iterations: it, residual: norm_r / norm_b });
        }
        let alpha = rz / pq;
        for i in 0..n {
            x[i] += alpha * p[i];
            r[i] -= alpha * q[i];
        }
        norm_r = dot(r, r).sqrt();
        if norm_r <= target {
            // Confirm on the true residual; the recursive one drifts in floating point.
            norm_r = residual(x, r);
            if norm_r <= target {
                return Ok(SolveInfo { iterations: it });
            }
            rz = restart(&mut precondition, r, z, p)?;
            continue;
        }
        precondition(r, z)?;
        let rz_new = dot(r, z);
        let beta = rz_new / rz;
        rz = rz_new;
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
    }
    Err(PbmError::CgDidNotConverge { iterations: max_iterations, residual: norm_r / norm_b })
}

#[cfg(test)]
mod tests {
    use super::super::dense_lu::testing::*;
    use super::*;

    // Residual bound: the solve stops on the true residual ‖b − A·x‖/‖b‖ ≤ rel_tol = 1e-12,
    // itself attainable since the residual's floating-point floor is about κ(A)·ε ≈ 130·2.2e-16
    // ≈ 3e-14 for these grid matrices (see `fill_grid`); we check < 1e-10.
    const TOL: f64 = 1e-10;

    fn system(g: usize, seed: u64) -> CscMatrix {
        let mut a = grid_pattern(g);
        fill_grid(&mut a, g, 0.1, 0.0, seed);
        a
    }

    #[test]
    fn solves_spd_grid_systems() {
        for g in [8, 12, 17] {
            let a = system(g, g as u64);
            let b = rhs(a.n, 9);
            let mut s = JacobiCg { rel_tol: 1e-12, ..Default::default() };
            s.analyze(&a).unwrap();
            s.factor(&a).unwrap();
            let mut x = vec![0.0; a.n];
            let info = s.solve(&a, &b, &mut x).unwrap();
            assert!(info.iterations > 0 && info.iterations < a.n);
            assert!(rel_residual(&a, &x, &b) < TOL, "g = {g}");
        }
    }

    #[test]
    fn refactor_with_new_values() {
        let g = 15;
        let mut s = JacobiCg { rel_tol: 1e-12, ..Default::default() };
        s.analyze(&system(g, 1)).unwrap();
        let b = rhs(g * g, 3);
        let mut x = vec![0.0; g * g];
        for seed in [1, 2] {
            let a = system(g, seed);
            s.factor(&a).unwrap();
            s.solve(&a, &b, &mut x).unwrap(); // second solve warm-starts from the first
            assert!(rel_residual(&a, &x, &b) < TOL);
        }
    }

    #[test]
    fn warm_start_from_the_solution_takes_no_iterations() {
        let a = system(10, 5);
        let x_exact = rhs(a.n, 11);
        let mut b = vec![0.0; a.n];
        a.mul_vec(&x_exact, &mut b);
        let mut s = JacobiCg::default();
        s.analyze(&a).unwrap();
        s.factor(&a).unwrap();
        let mut x = x_exact.clone();
        assert_eq!(s.solve(&a, &b, &mut x).unwrap().iterations, 0);
        assert_eq!(x, x_exact);
    }

    #[test]
    fn zero_rhs_gives_zero_at_once() {
        let a = system(6, 2);
        let mut s = JacobiCg::default();
        s.analyze(&a).unwrap();
        s.factor(&a).unwrap();
        let mut x = vec![1.0; a.n];
        assert_eq!(s.solve(&a, &vec![0.0; a.n], &mut x).unwrap().iterations, 0);
        assert!(x.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn bad_diagonal_and_indefinite_matrices_are_errors() {
        let g = 10;
        let mut a = system(g, 3);
        let mut s = JacobiCg::default();
        s.analyze(&a).unwrap();
        a.values[a.diag_idx[7]] = -1.0;
        assert!(matches!(s.factor(&a), Err(PbmError::LinearSolveFailed { .. })));
        fill_grid(&mut a, g, 0.1, 0.0, 3);
        triple_off_diagonal(&mut a); // indefinite, positive diagonal
        s.factor(&a).unwrap();
        let mut x = vec![0.0; a.n];
        let err = s.solve(&a, &rhs(a.n, 1), &mut x).unwrap_err();
        assert!(matches!(err, PbmError::CgDidNotConverge { .. }), "{err:?}");
    }

    #[test]
    fn iteration_cap_is_reported() {
        let a = system(12, 4);
        let mut s = JacobiCg { max_iterations: 3, ..Default::default() };
        s.analyze(&a).unwrap();
        s.factor(&a).unwrap();
        let mut x = vec![0.0; a.n];
        match s.solve(&a, &rhs(a.n, 2), &mut x) {
            Err(PbmError::CgDidNotConverge { iterations, residual }) => {
                assert_eq!(iterations, 3);
                assert!(residual > 1e-10);
            }
            other => panic!("expected non-convergence, got {other:?}"),
        }
    }
}
