//! Sparse Cholesky `LLᵀ` (faer) for symmetric positive definite systems, with the fill-reducing
//! ordering (AMD or nested dissection, [`super::ordering`]) and the symbolic factorisation
//! computed once in `analyze`. The matrix is kept as the lower triangle of `P·A·Pᵀ` (the direct
//! assembly writes there), so faer factors it as given instead of permuting `A` on every call.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw,
    SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::sparse::CscMatrix;

const NAME: &str = "sparse-cholesky";

/// Sparse `A = P·L·Lᵀ·Pᵀ` (faer); `factor` refills the lower triangle and runs the numeric
/// factorisation into buffers allocated by `analyze`.
#[derive(Default)]
pub struct SparseCholesky {
    /// The fill-reducing ordering `P`.
    pub ordering: Ordering,
    /// Supernodal (dense blocks) or simplicial (column by column) numeric factorisation.
    pub variant: Variant,
    ws: Option<Workspace>,
    factored: bool,
}

/// Fill-reducing orderings.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Ordering {
    /// faer's approximate minimum degree.
    #[default]
    Amd,
    /// Graph nested dissection ([`super::ordering::nested_dissection`]).
    NestedDissection,
    /// Both analysed, the one whose factorisation needs less arithmetic kept
    /// ([`SparseCholesky::factor_flops`]): on the cloth, nested dissection with the two-ring
    /// Gauss–Newton bend pattern (5.3e8 against AMD's 6.8e8 at 64×64 nodes), AMD with the
    /// one-ring majorized one at 64×64 (1.20e8 against 1.32e8), nested dissection again at
    /// 128×128 (1.09e9 against 1.16e9).
    Cheaper,
}

/// faer's two numeric factorisations.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Variant {
    /// faer decides from the flop count of the symbolic factor (its rule picks simplicial for
    /// the one-ring 32×32 cloth, 9.0 ms against the supernodal 2.4 ms: not the default).
    Auto,
    /// Dense blocks for runs of columns with one pattern (the default: as fast or faster on
    /// every cloth size measured, `reports/cloth-perf/`).
    #[default]
    Supernodal,
    Simplicial,
}

impl SparseCholesky {
    /// A solver with the given ordering and variant.
    pub fn with(ordering: Ordering, variant: Variant) -> SparseCholesky {
        SparseCholesky { ordering, variant, ..SparseCholesky::default() }
    }

    /// Load the values of `a` (the analysed pattern) as [`LinearSolver::factor`] does, without
    /// factorising them: the matrix [`SparseCholesky::pcg_with_factor`] then multiplies by.
    pub(crate) fn load(&mut self, a: &CscMatrix) -> Result<()> {
        let ws = self.ws.as_mut().ok_or_else(|| super::not_analyzed(NAME))?;
        super::check_dim("matrix size", ws.n, a.n)?;
        super::check_dim("matrix entries (the analysed pattern)", ws.nnz, a.nnz())?;
        for (v, &k) in ws.lower_values.iter_mut().zip(&ws.lower_src) {
            *v = a.values[k];
        }
        Ok(())
    }

    /// Solve `A·x = b` for the values now loaded (assembled in place or by
    /// [`SparseCholesky::load`]) by conjugate gradients preconditioned by the factor held, which
    /// may be of earlier values ([`super::lagged_cholesky`]); `x` is the starting guess.
    pub(crate) fn pcg_with_factor(
        &mut self,
        b: &[f64],
        x: &mut [f64],
        rel_tol: f64,
        max_iterations: usize,
        bufs: super::cg::Buffers<'_>,
    ) -> Result<SolveInfo> {
        let ws = self.ws.as_mut().ok_or_else(|| super::not_analyzed(NAME))?;
        super::check_solve(NAME, ws.n, self.factored, b, x)?;
        let Workspace { n, lower_col_ptr, lower_row_idx, lower_values, fwd, px, symbolic, l_values, mem, .. } = ws;
        let n = *n;
        // out = A·v from the lower triangle of P·A·Pᵀ: entry (p, q) is A[fwd[p], fwd[q]]
        let mul = |v: &[f64], out: &mut [f64]| {
            out.fill(0.0);
            for q in 0..n {
                let (jq, vq) = (fwd[q], v[fwd[q]]);
                for k in lower_col_ptr[q]..lower_col_ptr[q + 1] {
                    let (p, a) = (lower_row_idx[k], lower_values[k]);
                    let ip = fwd[p];
                    out[ip] += a * vq;
                    if p != q {
                        out[jq] += a * v[ip];
                    }
                }
            }
        };
        let precondition = |r: &[f64], z: &mut [f64]| -> Result<()> {
            z.copy_from_slice(r);
            solve_with_factor(symbolic, l_values, fwd, px, mem, z);
            Ok(())
        };
        super::cg::pcg(super::lagged_cholesky::NAME, b, x, rel_tol, max_iterations, bufs, mul, precondition)
    }

    /// Stored entries of the factor `L` (after `analyze`): the fill the ordering left.
    pub fn factor_entries(&self) -> Option<usize> {
        self.ws.as_ref().map(|w| w.symbolic.len_val())
    }

    /// The factorisation's arithmetic `Σⱼ cⱼ²` over the factor's columns (`cⱼ` the stored
    /// entries of column `j`, diagonal included; relaxed supernodes count their explicit zeros),
    /// after `analyze`: about the flops (multiplications and additions) of the numeric factorisation.
    pub fn factor_flops(&self) -> Option<f64> {
        let ws = self.ws.as_ref()?;
        Some(match ws.symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => s.col_ptr().windows(2).map(|w| ((w[1] - w[0]) as f64).powi(2)).sum(),
            SymbolicCholeskyRaw::Supernodal(s) => (0..s.n_supernodes())
                .map(|k| {
                    let cols = s.supernode_end()[k] - s.supernode_begin()[k];
                    let below = s.supernode(k).pattern().len();
                    (0..cols).map(|j| ((cols - j + below) as f64).powi(2)).sum::<f64>()
                })
                .sum(),
        })
    }
}

/// Everything `analyze` builds.
struct Workspace {
    n: usize,
    /// Stored entries of the analysed full matrix (a pattern check for `factor`).
    nnz: usize,
    /// The lower triangle of `P·A·Pᵀ` in CSC form, as faer is given it (already permuted, so
    /// faer's numeric factorisation does not permute `A` again each time).
    lower_col_ptr: Vec<usize>,
    lower_row_idx: Vec<usize>,
    lower_values: Vec<f64>,
    /// Position in `CscMatrix::values` of each entry of `lower_values`.
    lower_src: Vec<usize>,
    /// For each entry of the analysed full matrix, its index in `lower_values` (`NO_SLOT` above
    /// the diagonal of `A`): the direct-assembly map.
    slots: Vec<usize>,
    /// The ordering: `P·A·Pᵀ` has `A[fwd[p], fwd[q]]` at `(p, q)`.
    fwd: Vec<usize>,
    /// A permuted right-hand side (`solve`).
    px: Vec<f64>,
    symbolic: SymbolicCholesky<usize>,
    /// Values of `L`, laid out by `symbolic`.
    l_values: Vec<f64>,
    mem: MemBuffer,
}

impl Workspace {
    /// Numeric `LLᵀ` of the values now in `lower_values`.
    fn factor_lower(&mut self) -> Result<()> {
        let lower =
            SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.lower_col_ptr, None, &self.lower_row_idx);
        self.symbolic
            .factorize_numeric_llt(
                &mut self.l_values,
                SparseColMatRef::new(lower, &self.lower_values),
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .map(|_| ())
            .map_err(|_| PbmError::LinearSolveFailed { solver: NAME, reason: "matrix is not positive definite".into() })
    }

    /// `x ← A⁻¹·x` with the current factor: `Pᵀ·(P·A·Pᵀ)⁻¹·P·x`.
    fn solve_in_place(&mut self, x: &mut [f64]) {
        solve_with_factor(&self.symbolic, &self.l_values, &self.fwd, &mut self.px, &mut self.mem, x);
    }
}

/// `x ← A⁻¹·x` by the factor `l_values` of `P·A·Pᵀ` (`fwd` the ordering, `px` and `mem` scratch):
/// [`Workspace::solve_in_place`] on the workspace's fields, so the lagged CG can multiply by `A`
/// from the other fields while it preconditions.
fn solve_with_factor(
    symbolic: &SymbolicCholesky<usize>,
    l_values: &[f64],
    fwd: &[usize],
    px: &mut [f64],
    mem: &mut MemBuffer,
    x: &mut [f64],
) {
    for (p, &i) in px.iter_mut().zip(fwd) {
        *p = x[i];
    }
    let n = px.len();
    LltRef::new(symbolic, l_values).solve_in_place_with_conj(
        Conj::No,
        MatMut::from_column_major_slice_mut(px, n, 1),
        Par::Seq,
        MemStack::new(mem),
    );
    for (&p, &i) in px.iter().zip(fwd) {
        x[i] = p;
    }
}

impl LinearSolver for SparseCholesky {
    fn name(&self) -> &'static str {
        NAME
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        self.ws = None;
        self.factored = false;
        if self.ordering == Ordering::Cheaper {
            let mut best: Option<SparseCholesky> = None;
            for ordering in [Ordering::Amd, Ordering::NestedDissection] {
                let mut s = SparseCholesky::with(ordering, self.variant);
                s.analyze(a)?;
                if best.as_ref().is_none_or(|b| s.factor_flops() < b.factor_flops()) {
                    best = Some(s);
                }
            }
            self.ws = best.and_then(|b| b.ws);
            return Ok(());
        }
        let n = a.n;
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: match self.variant {
                Variant::Auto => SupernodalThreshold::AUTO,
                Variant::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
                Variant::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
            },
            ..CholeskySymbolicParams::default()
        };
        let symbolic_failed =
            |e| PbmError::LinearSolveFailed { solver: NAME, reason: format!("symbolic factorisation failed: {e:?}") };
        let fwd = match self.ordering {
            Ordering::Amd => super::ordering::minimum_degree(a)?,
            Ordering::NestedDissection => super::ordering::nested_dissection(a),
            Ordering::Cheaper => unreachable!("analysed above"),
        };
        let mut inv = vec![0; n];
        for (p, &i) in fwd.iter().enumerate() {
            inv[i] = p;
        }
        // the lower triangle of P·A·Pᵀ: entry k = (i, j), i ≥ j, of A goes to (max, min) of
        // (inv[i], inv[j]), columns in order, rows sorted in each
        let mut entries: Vec<(usize, usize, usize)> = Vec::with_capacity(a.nnz());
        for j in 0..n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                let i = a.row_idx[k];
                if i >= j {
                    let (p, q) = (inv[i], inv[j]);
                    entries.push((p.min(q), p.max(q), k));
                }
            }
        }
        entries.sort_unstable();
        let mut lower_col_ptr = vec![0; n + 1];
        for &(c, _, _) in &entries {
            lower_col_ptr[c + 1] += 1;
        }
        for c in 0..n {
            lower_col_ptr[c + 1] += lower_col_ptr[c];
        }
        let lower_row_idx: Vec<usize> = entries.iter().map(|e| e.1).collect();
        let lower_src: Vec<usize> = entries.iter().map(|e| e.2).collect();
        // faer's symbolic factorisation reads an unpermuted matrix as its upper triangle: the
        // transpose of the same pattern
        let mut upper: Vec<(usize, usize)> = entries.iter().map(|&(c, r, _)| (r, c)).collect();
        upper.sort_unstable();
        let (mut upper_col_ptr, upper_row_idx) = (vec![0; n + 1], upper.iter().map(|e| e.1).collect::<Vec<_>>());
        for &(c, _) in &upper {
            upper_col_ptr[c + 1] += 1;
        }
        for c in 0..n {
            upper_col_ptr[c + 1] += upper_col_ptr[c];
        }
        let upper = SymbolicSparseColMatRef::new_checked(n, n, &upper_col_ptr, None, &upper_row_idx);
        let symbolic = factorize_symbolic_cholesky(upper, Side::Upper, SymmetricOrdering::Identity, params)
            .map_err(symbolic_failed)?;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        // the factor's values (8 bytes per entry of its exact symbolic pattern) and faer's scratch
        let factor = symbolic.len_val() as f64;
        crate::memory::ensure_memory(
            || format!("solver '{NAME}' ({n} unknowns, a factor of {factor:.3e} entries)"),
            8.0 * factor + req.size_bytes() as f64,
        )?;
        let mem = MemBuffer::try_new(req).map_err(|_| PbmError::LinearSolveFailed {
            solver: NAME,
            reason: "out of memory for the workspace".into(),
        })?;
        let mut slots = vec![super::NO_SLOT; a.nnz()];
        for (i, &k) in lower_src.iter().enumerate() {
            slots[k] = i;
        }
        let mut ws = Workspace {
            slots,
            n,
            nnz: a.nnz(),
            l_values: vec![0.0; symbolic.len_val()],
            lower_values: vec![0.0; lower_row_idx.len()],
            lower_col_ptr,
            lower_row_idx,
            lower_src,
            symbolic,
            mem,
            fwd,
            px: vec![0.0; n],
        };
        // Warm-up on the identity: faer's dense kernels (supernodal blocks) allocate a per-thread
        // packing buffer on their first large product; doing it here keeps `factor` and `solve`
        // allocation-free.
        ws.lower_values.fill(0.0);
        for j in 0..n {
            ws.lower_values[ws.lower_col_ptr[j]] = 1.0; // rows sorted: the diagonal comes first
        }
        ws.factor_lower()?;
        let mut x = vec![1.0; n];
        ws.solve_in_place(&mut x);
        self.ws = Some(ws);
        Ok(())
    }

    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        self.factored = false;
        self.load(a)?;
        self.ws.as_mut().ok_or_else(|| super::not_analyzed(NAME))?.factor_lower()?;
        self.factored = true;
        Ok(())
    }

    /// The lower triangle is assembled straight into faer's value array (in its column order).
    fn direct_slots(&self) -> Option<&[usize]> {
        self.ws.as_ref().map(|w| w.slots.as_slice())
    }

    fn direct_values(&mut self) -> &mut [f64] {
        self.ws.as_mut().map_or(&mut [], |w| w.lower_values.as_mut_slice())
    }

    fn factor_direct(&mut self) -> Result<bool> {
        self.factored = false;
        let ws = self.ws.as_mut().ok_or_else(|| super::not_analyzed(NAME))?;
        ws.factor_lower()?;
        self.factored = true;
        Ok(true)
    }

    fn solve(&mut self, _a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        let ws = self.ws.as_mut().ok_or_else(|| super::not_analyzed(NAME))?;
        super::check_solve(NAME, ws.n, self.factored, b, x)?;
        x.copy_from_slice(b);
        ws.solve_in_place(x);
        if !x.iter().all(|v| v.is_finite()) {
            return Err(PbmError::LinearSolveFailed { solver: NAME, reason: "solution is not finite".into() });
        }
        Ok(SolveInfo { iterations: 0 })
    }
}

#[cfg(test)]
mod tests {
    use super::super::dense_lu::testing::*;
    use super::*;

    // Residual bound: Cholesky is backward stable, so ‖A·x − b‖/‖b‖ ≤ c·κ(A)·ε with
    // ε = 2.2e-16 and κ(A) ≈ 130 for these grid matrices (see `fill_grid`): ~3e-14 ≪ 1e-10.
    const TOL: f64 = 1e-10;

    #[test]
    fn solves_spd_grid_systems() {
        for g in [8, 12, 17] {
            let mut a = grid_pattern(g);
            fill_grid(&mut a, g, 0.1, 0.0, g as u64);
            let b = rhs(a.n, 7);
            let mut s = SparseCholesky::default();
            s.analyze(&a).unwrap();
            s.factor(&a).unwrap();
            let mut x = vec![0.0; a.n];
            assert_eq!(s.solve(&a, &b, &mut x).unwrap().iterations, 0);
            assert!(rel_residual(&a, &x, &b) < TOL, "g = {g}");
        }
    }

    #[test]
    fn every_ordering_and_variant_solves_and_nested_dissection_beats_the_band() {
        let g = 40;
        let mut a = grid_pattern(g);
        fill_grid(&mut a, g, 0.1, 0.0, 9);
        let b = rhs(a.n, 2);
        let mut entries = Vec::new();
        for ordering in [Ordering::Amd, Ordering::NestedDissection] {
            for variant in [Variant::Auto, Variant::Supernodal, Variant::Simplicial] {
                let mut s = SparseCholesky::with(ordering, variant);
                s.analyze(&a).unwrap();
                s.factor(&a).unwrap();
                let mut x = vec![0.0; a.n];
                s.solve(&a, &b, &mut x).unwrap();
                assert!(rel_residual(&a, &x, &b) < TOL, "{ordering:?} {variant:?}");
                if variant == Variant::Simplicial {
                    entries.push(s.factor_entries().unwrap());
                }
            }
        }
        // The natural (band) ordering of a g×g 5-point grid fills the whole band: about g³
        // entries (64,000 here); nested dissection needs O(g²·log g) (≈ 31/8·g²·log₂g ≈ 33,000
        // for a perfect one). Require at least a 1.5× saving against the band: a reversed or
        // random permutation would fill far more than the band.
        let band = g * g * g;
        assert!(entries[1] * 3 < band * 2, "nested dissection fill {} vs band {band}", entries[1]);
    }

    #[test]
    fn flop_count_of_a_dense_and_a_path_matrix() {
        // dense 12×12: one supernode, Σⱼ (12 − j)² = 12·13·25/6 = 650 whatever the ordering
        let n = 12;
        let all: Vec<(usize, usize)> = (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).collect();
        let dense = CscMatrix::from_pattern(n, &all);
        for ordering in [Ordering::Amd, Ordering::NestedDissection] {
            for variant in [Variant::Supernodal, Variant::Simplicial] {
                let mut s = SparseCholesky::with(ordering, variant);
                s.analyze(&dense).unwrap();
                assert_eq!(s.factor_flops(), Some(650.0), "{ordering:?} {variant:?}");
            }
        }
        // a path of 40: AMD eliminates it from its ends without fill, so the simplicial factor
        // has one entry below each diagonal but the last: 39·2² + 1; any other ordering (nested
        // dissection starts its parts next to their separator) and supernodes' zeros only add
        let n = 40;
        let path: Vec<(usize, usize)> = (1..n).flat_map(|i| [(i, i - 1), (i - 1, i)]).collect();
        let path = CscMatrix::from_pattern(n, &path);
        let mut s = SparseCholesky::with(Ordering::Amd, Variant::Simplicial);
        s.analyze(&path).unwrap();
        assert_eq!(s.factor_flops(), Some(39.0 * 4.0 + 1.0));
        for (ordering, variant) in
            [(Ordering::Amd, Variant::Supernodal), (Ordering::NestedDissection, Variant::Simplicial)]
        {
            let mut other = SparseCholesky::with(ordering, variant);
            other.analyze(&path).unwrap();
            assert!(other.factor_flops().unwrap() >= 157.0, "{ordering:?} {variant:?}");
        }
    }

    #[test]
    fn nested_dissection_saves_arithmetic_on_the_64x64_cloth_with_the_two_ring_bend_pattern() {
        // the Gauss–Newton bend couples nodes two apart: AMD needs 6.8e8, nested dissection
        // 5.3e8 (5.6e8 with the median level as separator instead of the smallest balanced
        // one); require a 15 % saving. With the one-ring (majorized) pattern AMD's 1.20e8 beats
        // nested dissection's 1.32e8, and `Cheaper` keeps whichever is smaller.
        let flops = |bend: &str, ordering| {
            let extra = [("bend_jacobian".to_string(), bend.to_string())];
            let m = crate::experiments::cloth_perf::perf_cloth_with(64, &extra).unwrap();
            let a = crate::model::assembly::Assembly::new(&m).system;
            let mut s = SparseCholesky::with(ordering, Variant::Supernodal);
            s.analyze(&a).unwrap();
            s.factor_flops().unwrap()
        };
        let (amd, nd) = (flops("gauss-newton", Ordering::Amd), flops("gauss-newton", Ordering::NestedDissection));
        assert!(nd < 0.85 * amd, "nested dissection {nd:e} vs AMD {amd:e}");
        assert_eq!(flops("gauss-newton", Ordering::Cheaper), nd);
        let (amd1, nd1) = (flops("majorized", Ordering::Amd), flops("majorized", Ordering::NestedDissection));
        assert!(nd1 < 0.4 * nd, "the one-ring pattern needs far less: {nd1:e} vs {nd:e}");
        assert_eq!(flops("majorized", Ordering::Cheaper), amd1.min(nd1));
    }

    #[test]
    fn refactor_with_new_values() {
        let g = 15;
        let mut a = grid_pattern(g);
        let mut s = SparseCholesky::default();
        s.analyze(&a).unwrap();
        let b = rhs(a.n, 3);
        let mut x = vec![0.0; a.n];
        for (seed, shift) in [(1, 0.1), (2, 5.0)] {
            fill_grid(&mut a, g, shift, 0.0, seed);
            s.factor(&a).unwrap();
            s.solve(&a, &b, &mut x).unwrap();
            assert!(rel_residual(&a, &x, &b) < TOL);
        }
    }

    #[test]
    fn indefinite_matrix_is_an_error_and_recovery_works() {
        let g = 10;
        let mut a = grid_pattern(g);
        fill_grid(&mut a, g, 0.1, 0.0, 4);
        triple_off_diagonal(&mut a); // indefinite, positive diagonal
        let mut s = SparseCholesky::default();
        s.analyze(&a).unwrap();
        match s.factor(&a) {
            Err(PbmError::LinearSolveFailed { solver, reason }) => {
                assert_eq!(solver, "sparse-cholesky");
                assert_eq!(reason, "matrix is not positive definite");
            }
            other => panic!("expected a positive-definiteness failure, got {other:?}"),
        }
        let mut x = vec![0.0; a.n];
        assert!(s.solve(&a, &rhs(a.n, 1), &mut x).is_err());
        fill_grid(&mut a, g, 0.1, 0.0, 4);
        s.factor(&a).unwrap();
        let b = rhs(a.n, 1);
        s.solve(&a, &b, &mut x).unwrap();
        assert!(rel_residual(&a, &x, &b) < TOL);
    }

    #[test]
    fn changed_pattern_is_rejected() {
        let mut a = grid_pattern(5);
        fill_grid(&mut a, 5, 0.1, 0.0, 1);
        let mut s = SparseCholesky::default();
        s.analyze(&a).unwrap();
        let other = grid_pattern(6);
        assert!(matches!(s.factor(&other), Err(PbmError::DimensionMismatch { .. })));
    }
}
