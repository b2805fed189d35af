//! Baraff & Witkin's filtered (modified) preconditioned conjugate gradients: constraints on
//! particles enforced inside CG by a per-particle filter instead of by elimination.
//!
//! Each particle has a filter `S` on its 3 velocity components: `I` (free), `I − ppᵀ` (on a
//! plane with normal `p`), `I − ppᵀ − qqᵀ` (on a line), `0` (pinned). With `z` the prescribed
//! change along the constrained directions, the solve finds `x` with
//!
//! ```text
//! S·(A·x − b) = 0 ,   (I − S)·x = (I − S)·z
//! ```
//! by CG started from `x₀ = S·y + (I − S)·z` (`y` the warm start), filtering the residual and
//! every search direction (Baraff & Witkin, *Large Steps in Cloth Simulation*, SIGGRAPH 1998,
//! §5.3). Stops at `‖S·(b − A·x)‖ ≤ rel_tol·‖S·(b − A·(I − S)·z)‖`, checked on the true residual.
//! Pinned dofs (the model's `fixed` mask) get `S = 0`, `z = 0` per dof; sliding particles come
//! from [`crate::linalg::constraint::SlidingConstraint`]. Preconditioner `P⁻¹`: the inverse of each
//! particle's 3×3 diagonal block (default) or of the diagonal; `S·P⁻¹·S` stays symmetric.

use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::constraint::SlidingConstraint;
use crate::linalg::sparse::CscMatrix;
use nalgebra::Matrix3;

const NAME: &str = "filtered-pcg";

/// The preconditioner of [`FilteredPcg`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Preconditioner {
    /// `diag(A)⁻¹`.
    Jacobi,
    /// The inverse of each 3×3 diagonal block (`x, y, z` of one particle).
    #[default]
    BlockJacobi,
}

/// Filtered PCG (see the module docs).
pub struct FilteredPcg {
    /// Relative tolerance (default `1e-10`).
    pub rel_tol: f64,
    /// Iteration cap; `0` means `max(10·n, 1000)`.
    pub max_iterations: usize,
    pub preconditioner: Preconditioner,
    /// Prescribed `z` (length `n` after `analyze`, zero by default): only its constrained
    /// components `(I − S)·z` are used.
    pub prescribed: Vec<f64>,
    fixed: Vec<bool>,
    sliding: Vec<SlidingConstraint>,
    /// Inverse 3×3 diagonal blocks (column-major), one per block of 3 unknowns.
    inv_blocks: Vec<[f64; 9]>,
    r: Vec<f64>,
    c: Vec<f64>,
    q: Vec<f64>,
    s: Vec<f64>,
    factored: bool,
}

impl Default for FilteredPcg {
    fn default() -> Self {
        FilteredPcg {
            rel_tol: 1e-10,
            max_iterations: 0,
            preconditioner: Preconditioner::default(),
            prescribed: Vec::new(),
            fixed: Vec::new(),
            sliding: Vec::new(),
            inv_blocks: Vec::new(),
            r: Vec::new(),
            c: Vec::new(),
            q: Vec::new(),
            s: Vec::new(),
            factored: false,
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl FilteredPcg {
    /// Filtered PCG with the given preconditioner and default settings.
    pub fn with(preconditioner: Preconditioner) -> FilteredPcg {
        FilteredPcg { preconditioner, ..FilteredPcg::default() }
    }

    /// `x ← S·x`.
    fn filter(fixed: &[bool], sliding: &[SlidingConstraint], x: &mut [f64]) {
        for c in sliding {
            c.project(x);
        }
        for (xi, &f) in x.iter_mut().zip(fixed) {
            if f {
                *xi = 0.0;
            }
        }
    }

    /// `out = P⁻¹·r`.
    fn precondition(inv_blocks: &[[f64; 9]], r: &[f64], out: &mut [f64]) {
        for (k, b) in inv_blocks.iter().enumerate() {
            let i = 3 * k;
            let w = (r.len() - i).min(3);
            for row in 0..w {
                out[i + row] = (0..w).map(|col| b[3 * col + row] * r[i + col]).sum();
            }
        }
    }
}

impl LinearSolver for FilteredPcg {
    fn name(&self) -> &'static str {
        NAME
    }

    fn set_filter(&mut self, fixed: &[bool], sliding: &[SlidingConstraint]) -> Result<()> {
        for c in sliding {
            c.check(fixed.len())?;
        }
        self.fixed = fixed.to_vec();
        self.sliding = sliding.to_vec();
        Ok(())
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        let n = a.n;
        if self.fixed.len() != n {
            if !self.sliding.is_empty() {
                // e.g. the first-order integrator's 2n×2n system: the filter would miss the
                // velocity half, so the constraints would silently not hold
                return Err(PbmError::InvalidSetting {
                    what: "filtered-pcg with sliding constraints",
                    requirement:
                        "a system of the model's size (use a velocity-form integrator, not semi-implicit-first-order)",
                    value: format!("{n} unknowns for a model of {}", self.fixed.len()),
                });
            }
            self.fixed = vec![false; n];
        }
        if self.sliding.iter().any(|c| c.node + 3 > n) {
            return Err(PbmError::DimensionMismatch { what: "sliding constraint node", expected: n, got: n + 3 });
        }
        for v in [&mut self.r, &mut self.c, &mut self.q, &mut self.s, &mut self.prescribed] {
            *v = vec![0.0; n];
        }
        self.inv_blocks = vec![[0.0; 9]; n.div_ceil(3)];
        self.factored = false;
        Ok(())
    }

    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        self.factored = false;
        super::check_dim("matrix size", self.r.len(), a.n)?;
        for (k, inv) in self.inv_blocks.iter_mut().enumerate() {
            let i = 3 * k;
            let w = (a.n - i).min(3);
            let mut m = Matrix3::identity();
            for col in 0..w {
                for idx in a.col_ptr[i + col]..a.col_ptr[i + col + 1] {
                    let row = a.row_idx[idx];
                    if row >= i && row < i + w {
                        let keep = self.preconditioner == Preconditioner::BlockJacobi || row == i + col;
                        m[(row - i, col)] = if keep { a.values[idx] } else { 0.0 };
                    }
                }
            }
            // symmetric part; SPD blocks have a Cholesky factor (the test for definiteness)
            let m = 0.5 * (m + m.transpose());
            let Some(chol) = m.cholesky() else {
                return Err(PbmError::LinearSolveFailed {
                    solver: NAME,
                    reason: format!("diagonal block at unknown {i} is not positive definite"),
                });
            };
            inv.copy_from_slice(chol.inverse().as_slice());
        }
        self.factored = true;
        Ok(())
    }

    fn solve(&mut self, a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        let n = self.r.len();
        super::check_dim("matrix size", n, a.n)?;
        super::check_solve(NAME, n, self.factored, b, x)?;
        if !(self.rel_tol > 0.0 && self.rel_tol.is_finite()) {
            return Err(PbmError::InvalidSetting {
                what: "filtered-pcg relative tolerance",
                requirement: "positive and finite",
                value: self.rel_tol.to_string(),
            });
        }
        if !b.iter().chain(x.iter()).chain(&self.prescribed).all(|v| v.is_finite()) {
            return Err(PbmError::LinearSolveFailed {
                solver: NAME,
                reason: "right-hand side, starting guess or prescribed z is not finite".into(),
            });
        }
        let max_iterations = if self.max_iterations == 0 { (10 * n).max(1000) } else { self.max_iterations };
        let Self { fixed, sliding, inv_blocks, r, c, q, s, prescribed, .. } = self;
        // (I − S)·z into c, then x₀ = S·y + (I − S)·z
        c.copy_from_slice(prescribed);
        s.copy_from_slice(prescribed);
        Self::filter(fixed, sliding, s);
        for i in 0..n {
            c[i] -= s[i];
        }
        Self::filter(fixed, sliding, x);
        // reference norm ‖S·(b − A·(I − S)·z)‖
        a.mul_vec(c, q);
        for i in 0..n {
            r[i] = b[i] - q[i];
            x[i] += c[i];
        }
        Self::filter(fixed, sliding, r);
        let norm_ref = dot(r, r).sqrt();
        if norm_ref == 0.0 {
            // the free part of the solution is zero: x = (I − S)·z
            x.copy_from_slice(c);
            return Ok(SolveInfo { iterations: 0 });
        }
        let target = self.rel_tol * norm_ref;
        let true_residual = |x: &[f64], r: &mut [f64]| {
            a.mul_vec(x, r);
            for i in 0..n {
                r[i] = b[i] - r[i];
            }
            Self::filter(fixed, sliding, r);
            dot(r, r).sqrt()
        };
        let mut norm_r = true_residual(x, r);
        if norm_r <= target {
            return Ok(SolveInfo { iterations: 0 });
        }
        Self::precondition(inv_blocks, r, c);
        Self::filter(fixed, sliding, c);
        let mut delta = dot(r, c);
        for it in 1..=max_iterations {
            a.mul_vec(c, q);
            Self::filter(fixed, sliding, q);
            let cq = dot(c, q);
            if !(cq > 0.0 && cq.is_finite()) {
                // cᵀA·c ≤ 0 on the free subspace: A is not positive definite there
                return Err(PbmError::CgDidNotConverge { iterations: it, residual: norm_r / norm_ref });
            }
            let alpha = delta / cq;
            for i in 0..n {
                x[i] += alpha * c[i];
                r[i] -= alpha * q[i];
            }
            norm_r = dot(r, r).sqrt();
            if norm_r <= target {
                // confirm on the true residual; the recursive one drifts in floating point
                norm_r = true_residual(x, r);
                if norm_r <= target {
                    return Ok(SolveInfo { iterations: it });
                }
                Self::precondition(inv_blocks, r, c); // restart from the true residual
                Self::filter(fixed, sliding, c);
                delta = dot(r, c);
                continue;
            }
            Self::precondition(inv_blocks, r, s);
            let delta_new = dot(r, s);
            let beta = delta_new / delta;
            delta = delta_new;
            for i in 0..n {
                c[i] = s[i] + beta * c[i];
            }
            Self::filter(fixed, sliding, c);
        }
        Err(PbmError::CgDidNotConverge { iterations: max_iterations, residual: norm_r / norm_ref })
    }
}

#[cfg(test)]
mod tests {
    use super::super::dense_lu::testing::*;
    use super::super::sparse_cholesky::SparseCholesky;
    use super::*;

    /// An SPD matrix on a g×g grid of particles with 3 unknowns each (3×3 blocks coupled).
    fn system(g: usize, seed: u64) -> CscMatrix {
        // the scalar grid Laplacian-like matrix (SPD, κ ≈ 130) Kronecker I₃ plus a coupling
        // inside each block: still SPD (a sum of SPD parts)
        let s = {
            let mut s = grid_pattern(g);
            fill_grid(&mut s, g, 0.1, 0.0, seed);
            s
        };
        let mut entries = Vec::new();
        for j in 0..s.n {
            for k in s.col_ptr[j]..s.col_ptr[j + 1] {
                for r in 0..3 {
                    entries.push((3 * s.row_idx[k] + r, 3 * j + r));
                }
            }
            for r in 0..3 {
                for c in 0..3 {
                    entries.push((3 * j + r, 3 * j + c));
                }
            }
        }
        let mut a = CscMatrix::from_pattern(3 * s.n, &entries);
        for j in 0..s.n {
            for k in s.col_ptr[j]..s.col_ptr[j + 1] {
                for r in 0..3 {
                    let idx = a.index_of(3 * s.row_idx[k] + r, 3 * j + r).unwrap();
                    a.values[idx] += s.values[k];
                }
            }
            for r in 0..3 {
                for c in 0..3 {
                    let idx = a.index_of(3 * j + r, 3 * j + c).unwrap();
                    a.values[idx] += 0.05; // rank-one 0.05·11ᵀ: PSD
                }
            }
        }
        a
    }

    fn solve_with(a: &CscMatrix, b: &[f64], fixed: &[bool], sliding: &[SlidingConstraint], z: &[f64]) -> Vec<f64> {
        let mut s = FilteredPcg { rel_tol: 1e-12, ..Default::default() };
        s.set_filter(fixed, sliding).unwrap();
        s.analyze(a).unwrap();
        s.prescribed.copy_from_slice(z);
        s.factor(a).unwrap();
        let mut x = rhs(a.n, 99); // an arbitrary warm start: only its free part may survive
        s.solve(a, b, &mut x).unwrap();
        x
    }

    // Tolerance: the solve stops at ‖S(b − Ax)‖ ≤ 1e-12·‖S b‖ and κ(A) ≲ 300, so the error is
    // ≲ 3e-10 relative; the direct solve is exact to ~1e-14. We compare to 1e-8 of ‖x‖∞ ≈ 10.
    const TOL: f64 = 1e-8;

    #[test]
    fn unconstrained_it_is_plain_pcg() {
        let a = system(9, 1);
        let b = rhs(a.n, 2);
        for pc in [Preconditioner::Jacobi, Preconditioner::BlockJacobi] {
            let mut s = FilteredPcg { rel_tol: 1e-12, preconditioner: pc, ..Default::default() };
            s.analyze(&a).unwrap();
            s.factor(&a).unwrap();
            let mut x = vec![0.0; a.n];
            s.solve(&a, &b, &mut x).unwrap();
            assert!(rel_residual(&a, &x, &b) < 1e-11, "{pc:?}");
        }
    }

    #[test]
    fn pins_by_filter_equal_pins_by_elimination() {
        let a = system(8, 3);
        let b = rhs(a.n, 4);
        let mut fixed = vec![false; a.n];
        for i in [0, 1, 2, 30, 31, 32, 99, 100, 101] {
            fixed[i] = true;
        }
        let x = solve_with(&a, &b, &fixed, &[], &vec![0.0; a.n]);
        // elimination: identity rows and columns, zero right-hand side on the pins
        let mut e = a.clone();
        for j in 0..e.n {
            for k in e.col_ptr[j]..e.col_ptr[j + 1] {
                let i = e.row_idx[k];
                if fixed[i] || fixed[j] {
                    e.values[k] = if i == j { 1.0 } else { 0.0 };
                }
            }
        }
        let be: Vec<f64> = b.iter().zip(&fixed).map(|(&v, &f)| if f { 0.0 } else { v }).collect();
        let mut d = SparseCholesky::default();
        d.analyze(&e).unwrap();
        d.factor(&e).unwrap();
        let mut xd = vec![0.0; e.n];
        d.solve(&e, &be, &mut xd).unwrap();
        let err = x.iter().zip(&xd).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(err < TOL, "max difference {err:e}");
        assert!(fixed.iter().zip(&x).all(|(&f, &v)| !f || v == 0.0));
    }

    #[test]
    fn plane_and_line_constraints_and_prescribed_change_are_honoured() {
        let a = system(7, 5);
        let b = rhs(a.n, 6);
        let k = 1.0 / 3f64.sqrt();
        let s2 = 1.0 / 2f64.sqrt();
        let plane = SlidingConstraint { node: 3 * 10, normals: vec![[k, k, k]] };
        let line = SlidingConstraint { node: 3 * 20, normals: vec![[s2, -s2, 0.0], [0.0, 0.0, 1.0]] };
        let mut z = vec![0.0; a.n];
        z[30..33].copy_from_slice(&[0.3, 0.6, 0.9]); // along the normal: 0.6·√3
        z[60..63].copy_from_slice(&[1.0, -1.0, 0.5]);
        let sliding = [plane.clone(), line.clone()];
        let x = solve_with(&a, &b, &vec![false; a.n], &sliding, &z);
        let d = |n: &[f64; 3], v: &[f64]| n[0] * v[0] + n[1] * v[1] + n[2] * v[2];
        // (I − S)·x = (I − S)·z: each constrained component exactly as prescribed
        for c in &sliding {
            for nrm in &c.normals {
                let (got, want) = (d(nrm, &x[c.node..]), d(nrm, &z[c.node..]));
                assert!((got - want).abs() < 1e-12, "node {}: {got} vs {want}", c.node);
            }
        }
        // S·(A·x − b) = 0: the filtered residual vanishes (relative to ‖b‖)
        let mut r = vec![0.0; a.n];
        a.mul_vec(&x, &mut r);
        for i in 0..a.n {
            r[i] -= b[i];
        }
        for c in &sliding {
            c.project(&mut r);
        }
        let rel = dot(&r, &r).sqrt() / dot(&b, &b).sqrt();
        assert!(rel < 1e-11, "filtered residual {rel:e}");
        // and the unfiltered residual does not (the constraint takes a reaction): the test
        // would pass vacuously if the constraints were ignored
        let mut x_free = vec![0.0; a.n];
        let mut s = FilteredPcg::default();
        s.analyze(&a).unwrap();
        s.factor(&a).unwrap();
        s.solve(&a, &b, &mut x_free).unwrap();
        assert!((d(&plane.normals[0], &x_free[30..]) - d(&plane.normals[0], &z[30..])).abs() > 1e-3);
    }

    #[test]
    fn bad_constraints_are_errors() {
        let mut s = FilteredPcg::default();
        let c = SlidingConstraint { node: 0, normals: vec![[1.0, 1.0, 0.0]] };
        assert!(matches!(s.set_filter(&[false; 6], &[c]), Err(PbmError::InvalidSetting { .. })));
        let c = SlidingConstraint { node: 6, normals: vec![[1.0, 0.0, 0.0]] };
        assert!(s.set_filter(&[false; 6], &[c]).is_err());
    }
}
