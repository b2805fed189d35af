//! Restarted GMRES for non-symmetric systems, right-preconditioned by the sparse Cholesky factor
//! of the symmetric part `S = (A + Aᵀ)/2` (`gmres-cholesky`), or by one such factor kept over
//! steps (`gmres-lagged-cholesky`).
//!
//! ```text
//! A·S⁻¹·u = b,  x = S⁻¹·u:   GMRES(m) (Saad & Schultz 1986; Saad, Iterative Methods for Sparse
//! Linear Systems, 2nd ed., Alg. 6.9 and §9.3.2), modified Gram–Schmidt, Givens rotations
//! ```
//!
//! The systems `M − h·∂F/∂ẋ − h²·∂F/∂x` of the cloth with its exact damping Jacobian are not
//! symmetric, but their non-symmetric part (the damping's rotation terms, and the stretch's
//! under compression) is small beside `M + h²K`: with `S⁻¹` as preconditioner GMRES converges in
//! a few iterations, each one product with `A` and one Cholesky solve pair, against a sparse LU
//! with partial pivoting, whose fill is far larger than Cholesky's. Right preconditioning makes
//! GMRES minimise the true residual: the solve stops when `‖b − A·x‖₂ ≤ 10⁻¹⁰·‖b‖₂`, checked on
//! the residual recomputed from `x` (not only on the recurrence's estimate).
//!
//! Fallbacks, analysed up front so that none allocates mid-run: if `S` is not positive definite
//! (stiff compression) the run switches to sparse LU for good; if GMRES misses the tolerance in
//! [`Gmres::max_iterations`] the lagged variant refactors `S` at once and tries again, and then (as
//! the fresh one does at once) factorises `A` by sparse LU for this solve. The lagged factor is
//! renewed when a solve took more than [`Gmres::refactor_after`] iterations (at the next
//! `factor`) and after [`Gmres::max_age`] factorisations' worth of steps.

use super::sparse_cholesky::{Ordering, SparseCholesky, Variant};
use super::sparse_lu::SparseLu;
use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::sparse::CscMatrix;

/// What the solver did over a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct GmresStats {
    /// Cholesky factorisations of the symmetric part.
    pub factorizations: usize,
    pub solves: usize,
    pub iterations: usize,
    /// Solves redone by sparse LU (GMRES missed the tolerance, or `S` was not positive definite).
    pub lu_solves: usize,
}

/// GMRES(m) preconditioned by the Cholesky factor of `(A + Aᵀ)/2` (see the module docs).
pub struct Gmres {
    /// Keep the factor over steps (`gmres-lagged-cholesky`).
    pub lagged: bool,
    /// Relative tolerance on the true residual (default `1e-10`).
    pub rel_tol: f64,
    /// Krylov vectors before a restart (default 20).
    pub restart: usize,
    /// Most iterations of one solve before the fallback (default 100).
    pub max_iterations: usize,
    /// A lagged solve taking more iterations than this has the next `factor` refactorise (default 6).
    pub refactor_after: usize,
    /// Most `factor` calls a lagged factor serves (default 30).
    pub max_age: usize,
    chol: SparseCholesky,
    lu: SparseLu,
    /// The symmetric part `S` on the pattern of `A` (a structurally symmetric pattern).
    sym: CscMatrix,
    /// Index of entry `(j, i)` for each entry `(i, j)` of the pattern.
    transpose: Vec<usize>,
    /// Whether `S` was found not positive definite: sparse LU for the rest of the run.
    use_lu: bool,
    have_factor: bool,
    age: usize,
    refactor_next: bool,
    /// `A` was LU-factorised for the current values.
    lu_current: bool,
    /// Krylov basis `V` (`(m + 1)·n`), Hessenberg `H` (`(m + 1)·m`, column-major), rotations, `g`.
    v: Vec<f64>,
    h: Vec<f64>,
    cs: Vec<f64>,
    sn: Vec<f64>,
    g: Vec<f64>,
    y: Vec<f64>,
    r: Vec<f64>,
    z: Vec<f64>,
    w: Vec<f64>,
    pub stats: GmresStats,
}

impl Gmres {
    /// `gmres-cholesky` (`lagged = false`) or `gmres-lagged-cholesky`.
    pub fn new(lagged: bool) -> Gmres {
        Gmres {
            lagged,
            rel_tol: 1e-10,
            restart: 20,
            max_iterations: 100,
            refactor_after: 6,
            max_age: 30,
            chol: SparseCholesky::with(Ordering::Cheaper, Variant::Supernodal),
            lu: SparseLu::default(),
            sym: CscMatrix::from_pattern(0, &[]),
            transpose: Vec::new(),
            use_lu: false,
            have_factor: false,
            age: 0,
            refactor_next: false,
            lu_current: false,
            v: Vec::new(),
            h: Vec::new(),
            cs: Vec::new(),
            sn: Vec::new(),
            g: Vec::new(),
            y: Vec::new(),
            r: Vec::new(),
            z: Vec::new(),
            w: Vec::new(),
            stats: GmresStats::default(),
        }
    }

    fn name_of(lagged: bool) -> &'static str {
        if lagged {
            "gmres-lagged-cholesky"
        } else {
            "gmres-cholesky"
        }
    }

    /// `S = (A + Aᵀ)/2` into `self.sym`.
    fn load_symmetric_part(&mut self, a: &CscMatrix) {
        for (k, &t) in self.transpose.iter().enumerate() {
            self.sym.values[k] = 0.5 * (a.values[k] + a.values[t]);
        }
    }

    /// Factorise `S` now; `false` (and sparse LU for the rest of the run) if it is not positive
    /// definite.
    fn refactor(&mut self) -> bool {
        self.stats.factorizations += 1;
        (self.have_factor, self.age, self.refactor_next) = (false, 0, false);
        if self.chol.factor(&self.sym).is_ok() {
            self.have_factor = true;
            true
        } else {
            self.use_lu = true;
            false
        }
    }

    /// GMRES(m) from the guess in `x`; the iterations, or `None` if it missed the tolerance.
    fn gmres(&mut self, a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<Option<usize>> {
        let n = a.n;
        let m = self.restart;
        let bnorm = norm(b);
        if bnorm == 0.0 {
            x.fill(0.0);
            return Ok(Some(0));
        }
        let tol = self.rel_tol * bnorm;
        let mut its = 0;
        loop {
            // true residual r = b − A·x
            a.mul_vec(x, &mut self.r);
            for (r, &b) in self.r.iter_mut().zip(b) {
                *r = b - *r;
            }
            let beta = norm(&self.r);
            if beta <= tol {
                return Ok(Some(its));
            }
            if its >= self.max_iterations || !beta.is_finite() {
                return Ok(None);
            }
            for (v, &r) in self.v[..n].iter_mut().zip(&self.r) {
                *v = r / beta;
            }
            self.g.fill(0.0);
            self.g[0] = beta;
            let mut k = 0;
            while k < m && its < self.max_iterations {
                // w = A·S⁻¹·v_k
                let (basis, next) = self.v.split_at_mut((k + 1) * n);
                self.chol.solve(&self.sym, &basis[k * n..], &mut self.z)?;
                a.mul_vec(&self.z, &mut self.w);
                let col = &mut self.h[k * (m + 1)..(k + 1) * (m + 1)];
                for i in 0..=k {
                    let vi = &basis[i * n..(i + 1) * n];
                    let hik = dot(&self.w, vi);
                    col[i] = hik;
                    for (w, &v) in self.w.iter_mut().zip(vi) {
                        *w -= hik * v;
                    }
                }
                let hk = norm(&self.w);
                col[k + 1] = hk;
                if hk > 0.0 {
                    for (v, &w) in next[..n].iter_mut().zip(&self.w) {
                        *v = w / hk;
                    }
                }
                // the earlier rotations on the new column, then one to zero its subdiagonal
                for i in 0..k {
                    let (c, s) = (self.cs[i], self.sn[i]);
                    let (p, q) = (col[i], col[i + 1]);
                    col[i] = c * p + s * q;
                    col[i + 1] = -s * p + c * q;
                }
                let (p, q) = (col[k], col[k + 1]);
                let d = p.hypot(q);
                let (c, s) = if d == 0.0 { (1.0, 0.0) } else { (p / d, q / d) };
                (self.cs[k], self.sn[k]) = (c, s);
                col[k] = d;
                col[k + 1] = 0.0;
                self.g[k + 1] = -s * self.g[k];
                self.g[k] *= c;
                its += 1;
                k += 1;
                if self.g[k].abs() <= tol || hk == 0.0 {
                    break;
                }
            }
            // y = H⁻¹·g (upper triangular k×k), x += S⁻¹·(V·y)
            for i in (0..k).rev() {
                let mut s = self.g[i];
                for j in i + 1..k {
                    s -= self.h[j * (m + 1) + i] * self.y[j];
                }
                self.y[i] = s / self.h[i * (m + 1) + i];
            }
            self.w.fill(0.0);
            for (j, &yj) in self.y[..k].iter().enumerate() {
                for (w, &v) in self.w.iter_mut().zip(&self.v[j * n..(j + 1) * n]) {
                    *w += yj * v;
                }
            }
            self.chol.solve(&self.sym, &self.w, &mut self.z)?;
            for (x, &z) in x.iter_mut().zip(&self.z) {
                *x += z;
            }
        }
    }

    /// Solve by sparse LU of the current `A` (factorised once per set of values).
    fn lu_solve(&mut self, a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        if !self.lu_current {
            self.lu.factor(a)?;
            self.lu_current = true;
        }
        self.stats.lu_solves += 1;
        self.lu.solve(a, b, x)
    }
}

fn dot(x: &[f64], y: &[f64]) -> f64 {
    x.iter().zip(y).map(|(a, b)| a * b).sum()
}

fn norm(x: &[f64]) -> f64 {
    dot(x, x).sqrt()
}

impl LinearSolver for Gmres {
    fn name(&self) -> &'static str {
        Gmres::name_of(self.lagged)
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        let n = a.n;
        let mut transpose = Vec::with_capacity(a.nnz());
        for j in 0..n {
            for &i in &a.row_idx[a.col_ptr[j]..a.col_ptr[j + 1]] {
                let t = a.index_of(j, i).ok_or_else(|| PbmError::InvalidSetting {
                    what: "the system matrix for --solver gmres-cholesky",
                    requirement: "a structurally symmetric pattern (every entry (i, j) with its (j, i)); pass --solver auto or sparse-lu",
                    value: format!("entry ({i}, {j}) without ({j}, {i})"),
                })?;
                transpose.push(t);
            }
        }
        // a fresh run with the same settings
        let (lagged, rel_tol, restart, max_iterations, refactor_after, max_age) =
            (self.lagged, self.rel_tol, self.restart.max(1), self.max_iterations, self.refactor_after, self.max_age);
        *self = Gmres { rel_tol, restart, max_iterations, refactor_after, max_age, ..Gmres::new(lagged) };
        self.transpose = transpose;
        self.sym = a.clone();
        self.chol.analyze(&self.sym)?;
        self.lu.analyze(a)?;
        let m = self.restart;
        self.v = vec![0.0; (m + 1) * n];
        self.h = vec![0.0; (m + 1) * m];
        (self.cs, self.sn, self.y) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        self.g = vec![0.0; m + 1];
        (self.r, self.z, self.w) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        Ok(())
    }

    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        super::check_dim("matrix entries (the analysed pattern)", self.transpose.len(), a.nnz())?;
        self.lu_current = false;
        if self.use_lu {
            self.lu.factor(a)?;
            self.lu_current = true;
            return Ok(());
        }
        self.load_symmetric_part(a);
        let renew = !self.lagged || !self.have_factor || self.refactor_next || self.age >= self.max_age;
        if renew {
            if !self.refactor() {
                self.lu.factor(a)?;
                self.lu_current = true;
            }
        } else {
            self.age += 1;
        }
        Ok(())
    }

    fn solve(&mut self, a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        super::check_solve(self.name(), a.n, self.use_lu || self.have_factor, b, x)?;
        if self.use_lu {
            return self.lu_solve(a, b, x);
        }
        self.stats.solves += 1;
        let first = self.gmres(a, b, x)?;
        let done = match first {
            Some(its) => Some(its),
            None if self.lagged && self.age > 0 => {
                // the lagged factor is too far off: factorise the current S and try again
                if self.refactor() {
                    x.fill(0.0);
                    self.gmres(a, b, x)?.map(|its| its + self.max_iterations)
                } else {
                    None
                }
            }
            None => None,
        };
        match done {
            Some(its) => {
                self.stats.iterations += its;
                if its > self.refactor_after {
                    self.refactor_next = true;
                }
                Ok(SolveInfo { iterations: its })
            }
            None => {
                self.refactor_next = true;
                self.lu_solve(a, b, x)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::solvers::dense_lu::DenseLu;

    /// A structurally symmetric, numerically non-symmetric system like the cloth's: an SPD grid
    /// Laplacian plus a skew part of relative size `skew`.
    fn system(side: usize, skew: f64) -> CscMatrix {
        let n = side * side;
        let mut entries = Vec::new();
        for i in 0..n {
            entries.push((i, i));
            let (r, c) = (i / side, i % side);
            for j in [(r + 1 < side).then(|| i + side), (c + 1 < side).then(|| i + 1)].into_iter().flatten() {
                entries.push((i, j));
                entries.push((j, i));
            }
        }
        let mut a = CscMatrix::from_pattern(n, &entries);
        for j in 0..n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                let i = a.row_idx[k];
                a.values[k] = if i == j {
                    4.5
                } else {
                    -1.0 + skew * if i > j { 1.0 } else { -1.0 } * (1.0 + 0.1 * ((i + j) as f64).sin())
                };
            }
        }
        a
    }

    fn dense(a: &CscMatrix, b: &[f64]) -> Vec<f64> {
        let mut d = DenseLu::default();
        d.analyze(a).unwrap();
        d.factor(a).unwrap();
        let mut x = vec![0.0; a.n];
        d.solve(a, b, &mut x).unwrap();
        x
    }

    #[test]
    fn both_variants_agree_with_dense_lu_to_the_residual_tolerance() {
        for lagged in [false, true] {
            let mut a = system(12, 0.3);
            let b: Vec<f64> = (0..a.n).map(|i| (i as f64 * 0.37).sin() + 0.2).collect();
            let mut s = Gmres::new(lagged);
            s.analyze(&a).unwrap();
            // (not renewed for taking many iterations: the test is of the kept factor)
            s.refactor_after = usize::MAX;
            // three "steps" with drifting values: the lagged variant keeps its first factor
            for step in 0..3 {
                s.factor(&a).unwrap();
                let mut x = vec![0.0; a.n];
                let info = s.solve(&a, &b, &mut x).unwrap();
                let mut r = vec![0.0; a.n];
                a.mul_vec(&x, &mut r);
                let res = r.iter().zip(&b).map(|(p, q)| (p - q).powi(2)).sum::<f64>().sqrt();
                assert!(res <= 1e-10 * norm(&b), "lagged {lagged}, step {step}: residual {res:e}");
                // κ(A) < 10 here: the solution is within κ·1e-10 of dense LU's
                let xe = dense(&a, &b);
                let err = x.iter().zip(&xe).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
                let scale = xe.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                assert!(err <= 1e-9 * scale, "lagged {lagged}, step {step}: {err:e}");
                assert!(info.iterations > 0 && info.iterations < 40, "{}", info.iterations);
                a.values.iter_mut().for_each(|v| *v *= 1.01);
            }
            assert_eq!(s.stats.lu_solves, 0);
            assert_eq!(s.stats.factorizations, if lagged { 1 } else { 3 });
        }
    }

    #[test]
    fn an_indefinite_symmetric_part_switches_to_sparse_lu_and_still_solves() {
        let mut a = system(6, 0.3);
        // a negative diagonal entry: S is indefinite (A stays regular)
        let k = a.index_of(7, 7).unwrap();
        a.values[k] = -3.0;
        let b: Vec<f64> = (0..a.n).map(|i| (i as f64).cos()).collect();
        let mut s = Gmres::new(true);
        s.analyze(&a).unwrap();
        s.factor(&a).unwrap();
        let mut x = vec![0.0; a.n];
        s.solve(&a, &b, &mut x).unwrap();
        let xe = dense(&a, &b);
        let err = x.iter().zip(&xe).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(err <= 1e-12 * xe.iter().fold(0.0f64, |m, v| m.max(v.abs())), "{err:e}");
        assert!(s.stats.lu_solves == 1);
    }

    #[test]
    fn a_structurally_non_symmetric_pattern_is_refused() {
        let a = CscMatrix::from_pattern(2, &[(0, 0), (1, 1), (1, 0)]);
        let e = Gmres::new(false).analyze(&a).unwrap_err().to_string();
        assert!(e.contains("structurally symmetric"), "{e}");
    }
}
