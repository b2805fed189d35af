//! A sparse Cholesky factor kept over several steps as the preconditioner of conjugate gradients.
//!
//! Between consecutive steps of a cloth the system `A = M − h·∂F/∂ẋ − h²·∂F/∂x` changes little,
//! so the factor `L·Lᵀ` of an earlier step's `A₀` is a close preconditioner for the current one:
//! CG on `A·x = b` with `M⁻¹ = A₀⁻¹` converges in a few iterations, each one triangular solve
//! pair and one product with `A`, against a fresh factorisation (at 64×64 nodes about five
//! solves' worth). The factor is renewed when a step asks for it: the first one, after a lagged
//! solve took more than [`LaggedCholesky::refactor_after`] iterations (the next step refactors),
//! when it is [`LaggedCholesky::max_age`] steps old, or at once when CG misses the tolerance in
//! [`LaggedCholesky::max_iterations`] (then the current values are factorised and solved
//! directly). A fresh factor solves directly. The values are assembled in place, as for
//! [`super::sparse_cholesky`] (same ordering: the cheaper of AMD and nested dissection).
//! Answers agree with the direct solve to CG's tolerance `‖b − A·x‖ ≤ 10⁻¹⁰·‖b‖`.
//! (Reusing a factorisation as the preconditioner across Newton or time steps: e.g. Knoll &
//! Keyes, *Jacobian-free Newton–Krylov methods*, J. Comput. Phys. 2004, §3.)

use super::cg::Buffers;
use super::sparse_cholesky::{Ordering, SparseCholesky, Variant};
use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::sparse::CscMatrix;

pub(crate) const NAME: &str = "lagged-cholesky";

/// What the solver did over a run (factorisations against lagged solves).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct LaggedStats {
    /// Numeric factorisations (fresh factors).
    pub factorizations: usize,
    /// Solves by CG with a factor of earlier values, and their CG iterations in all.
    pub lagged_solves: usize,
    pub cg_iterations: usize,
    /// Lagged solves that missed the tolerance within the cap and were redone directly.
    pub fallbacks: usize,
}

/// Sparse Cholesky reused as a CG preconditioner (see the module docs).
pub struct LaggedCholesky {
    /// CG's relative tolerance on the true residual (default `1e-10`).
    pub rel_tol: f64,
    /// CG iterations with a lagged factor before the solve falls back to a fresh one (default 25).
    pub max_iterations: usize,
    /// A lagged solve taking more iterations than this has the next step refactorise (default 4).
    pub refactor_after: usize,
    /// Most steps a factor serves (default 30).
    pub max_age: usize,
    chol: SparseCholesky,
    have_factor: bool,
    /// The factor is of the values now loaded.
    fresh: bool,
    age: usize,
    refactor_next: bool,
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    pub stats: LaggedStats,
}

impl Default for LaggedCholesky {
    fn default() -> Self {
        LaggedCholesky {
            rel_tol: 1e-10,
            max_iterations: 25,
            refactor_after: 4,
            max_age: 30,
            chol: SparseCholesky::with(Ordering::Cheaper, Variant::Supernodal),
            have_factor: false,
            fresh: false,
            age: 0,
            refactor_next: false,
            r: Vec::new(),
            z: Vec::new(),
            p: Vec::new(),
            q: Vec::new(),
            stats: LaggedStats::default(),
        }
    }
}

impl LaggedCholesky {
    /// Whether the values about to be loaded get a fresh factor.
    fn refactor_now(&self) -> bool {
        !self.have_factor || self.refactor_next || self.age >= self.max_age
    }

    /// Bookkeeping after the values of a step were loaded: factorised (`fresh`) or not.
    fn loaded(&mut self, fresh: bool) {
        self.fresh = fresh;
        if fresh {
            self.have_factor = true;
            self.age = 0;
            self.refactor_next = false;
            self.stats.factorizations += 1;
        } else {
            self.age += 1;
        }
    }
}

impl LinearSolver for LaggedCholesky {
    fn name(&self) -> &'static str {
        NAME
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        self.chol.analyze(a)?;
        for v in [&mut self.r, &mut self.z, &mut self.p, &mut self.q] {
            *v = vec![0.0; a.n];
        }
        (self.have_factor, self.fresh, self.age, self.refactor_next) = (false, false, 0, false);
        Ok(())
    }

    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        if self.refactor_now() {
            self.chol.factor(a)?;
            self.loaded(true);
        } else {
            self.chol.load(a)?;
            self.loaded(false);
        }
        Ok(())
    }

    fn direct_slots(&self) -> Option<&[usize]> {
        self.chol.direct_slots()
    }

    fn direct_values(&mut self) -> &mut [f64] {
        self.chol.direct_values()
    }

    fn factor_direct(&mut self) -> Result<bool> {
        if self.refactor_now() {
            self.chol.factor_direct()?;
            self.loaded(true);
        } else {
            self.loaded(false);
        }
        Ok(true)
    }

    fn solve(&mut self, a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        if self.fresh {
            return self.chol.solve(a, b, x);
        }
        let bufs = Buffers { r: &mut self.r, z: &mut self.z, p: &mut self.p, q: &mut self.q };
        match self.chol.pcg_with_factor(b, x, self.rel_tol, self.max_iterations, bufs) {
            Ok(info) => {
                self.stats.lagged_solves += 1;
                self.stats.cg_iterations += info.iterations;
                if info.iterations > self.refactor_after {
                    self.refactor_next = true;
                }
                Ok(info)
            }
            Err(PbmError::CgDidNotConverge { iterations, .. }) => {
                // the lagged factor no longer serves: factorise the values loaded and solve
                self.stats.fallbacks += 1;
                self.stats.cg_iterations += iterations;
                self.chol.factor_direct()?;
                self.loaded(true);
                let info = self.chol.solve(a, b, x)?;
                Ok(SolveInfo { iterations: iterations + info.iterations })
            }
            Err(e) => Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::dense_lu::testing::*;
    use super::*;
    use crate::time::integrators::semi_implicit::SemiImplicit;
    use crate::time::integrators::{Integrator, State, Workspace};

    /// The hanging cloth (17×17, top edge pinned, definite) under semi-implicit steps: each step
    /// with the lagged factor agrees with sparse Cholesky's within CG's bound `1e-10·‖b‖/λ_min`
    /// (see `hanging_cloth`), and the factor is reused.
    #[test]
    fn hanging_cloth_steps_agree_with_sparse_cholesky_and_reuse_the_factor() {
        let (m, lambda_min) = hanging_cloth();
        let h = 1.0 / 60.0;
        let mut reference = Workspace::new(&m, "sparse-cholesky").unwrap();
        let mut ws = Workspace::new(&m, "lagged-cholesky").unwrap();
        let mut s = State::initial(&m);
        let mut lagged_steps = 0;
        for step in 0..40 {
            let mut sr = s.clone();
            SemiImplicit.step(&m, &mut sr, h, &mut reference).unwrap();
            let st = SemiImplicit.step(&m, &mut s, h, &mut ws).unwrap();
            lagged_steps += usize::from(st.linear_iterations > 0);
            let norm_b = reference.rhs.iter().map(|v| v * v).sum::<f64>().sqrt();
            let err = s.v.iter().zip(&sr.v).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt();
            let bound = 1e-10 * norm_b / lambda_min;
            assert!(err <= bound, "step {step}: ‖Δv − Δv_chol‖ = {err:e} > {bound:e}");
            s = sr; // continue both from the reference state
        }
        // most steps reuse an earlier factor (the first and those after a slow CG do not)
        assert!(lagged_steps >= 20, "only {lagged_steps} of 40 steps reused the factor");
    }

    /// A factor of unrelated values makes a poor preconditioner: with a cap of 2 CG iterations the
    /// solve falls back to factorising the current values, and is then exact; and after a lagged
    /// solve that took more than `refactor_after` iterations the next `factor` refactorises.
    #[test]
    fn a_stale_factor_falls_back_to_a_fresh_one_and_slow_solves_refactor_next() {
        let g = 12;
        let mut a = grid_pattern(g);
        let mut s = LaggedCholesky { max_iterations: 2, ..LaggedCholesky::default() };
        s.analyze(&a).unwrap();
        fill_grid(&mut a, g, 0.5, 0.0, 1);
        s.factor(&a).unwrap();
        assert_eq!(s.stats.factorizations, 1);
        fill_grid(&mut a, g, 0.01, 0.0, 7);
        s.factor(&a).unwrap();
        assert_eq!(s.stats.factorizations, 1, "the second step reuses the factor");
        let b = rhs(a.n, 3);
        let mut x = vec![0.0; a.n];
        s.solve(&a, &b, &mut x).unwrap();
        assert_eq!((s.stats.fallbacks, s.stats.factorizations), (1, 2), "{:?}", s.stats);
        let mut ax = vec![0.0; a.n];
        a.mul_vec(&x, &mut ax);
        let res = ax.iter().zip(&b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt();
        assert!(res < 1e-10, "residual {res:e} after the fallback");
        // a slow (but converging) lagged solve schedules a refactorisation
        let mut s = LaggedCholesky { refactor_after: 0, ..LaggedCholesky::default() };
        s.analyze(&a).unwrap();
        fill_grid(&mut a, g, 0.5, 0.0, 1);
        s.factor(&a).unwrap();
        fill_grid(&mut a, g, 0.5, 0.0, 2);
        s.factor(&a).unwrap();
        s.solve(&a, &b, &mut x).unwrap();
        assert!(s.stats.lagged_solves == 1 && s.stats.cg_iterations > 0);
        s.factor(&a).unwrap();
        assert_eq!(s.stats.factorizations, 2, "refactorised after a solve above refactor_after");
    }
}
