//! Sparse LU with partial pivoting (faer simplicial LU, COLAMD column ordering), symbolic analysis
//! once in `analyze`, which also pre-grows faer's factor storage to a fill bound valid for every
//! pivot sequence so that `factor` never allocates.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuSymbolicParams, NumericLu, SymbolicLu};
use faer::sparse::linalg::{LuError, SupernodalThreshold};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par};

use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::sparse::CscMatrix;

const NAME: &str = "sparse-lu";

/// Sparse `P·A·Q = L·U` with partial pivoting (faer simplicial LU, COLAMD ordering `Q`);
/// `factor` reuses the symbolic analysis and the factor storage sized by `analyze`.
#[derive(Default)]
pub struct SparseLu {
    ws: Option<Workspace>,
    factored: bool,
    /// faer's supernodal numeric LU (`sparse-lu-supernodal`): dense kernels on the supernodes,
    /// far faster on the cloth's fill, but it allocates its update blocks on every `factor`.
    supernodal: bool,
}

impl SparseLu {
    /// `sparse-lu-supernodal`: faer picks simplicial or supernodal by its flop ratio (supernodal
    /// on the cloth), and `factor` allocates (listed in `tests/allocations.rs`).
    pub fn supernodal() -> SparseLu {
        SparseLu { supernodal: true, ..SparseLu::default() }
    }
}

/// Everything `analyze` builds.
struct Workspace {
    n: usize,
    nnz: usize,
    symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    mem: MemBuffer,
}

impl Workspace {
    /// Numeric LU of the CSC arrays given (the analysed pattern, or a warm-up matrix).
    fn factor_csc(&mut self, col_ptr: &[usize], row_idx: &[usize], values: &[f64]) -> Result<()> {
        let pattern = SymbolicSparseColMatRef::new_checked(self.n, self.n, col_ptr, None, row_idx);
        self.symbolic
            .factorize_numeric_lu(
                &mut self.numeric,
                SparseColMatRef::new(pattern, values),
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .map(|_| ())
            .map_err(|e| PbmError::LinearSolveFailed {
                solver: NAME,
                reason: match e {
                    LuError::SymbolicSingular { index } => {
                        format!("matrix is structurally singular (column {index} of the ordering)")
                    }
                    LuError::Generic(e) => format!("numeric factorisation failed: {e:?}"),
                },
            })
    }

    /// `x ← A⁻¹·x` with the current factor.
    fn solve_in_place(&mut self, x: &mut [f64]) {
        // The numeric part comes from `factorize_numeric_lu` with this symbolic part.
        faer::sparse::linalg::lu::LuRef::new_unchecked(&self.symbolic, &self.numeric).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(x, self.n, 1),
            Par::Seq,
            MemStack::new(&mut self.mem),
        );
    }
}

impl LinearSolver for SparseLu {
    fn name(&self) -> &'static str {
        if self.supernodal {
            "sparse-lu-supernodal"
        } else {
            NAME
        }
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        self.ws = None;
        self.factored = false;
        let n = a.n;
        let pattern = SymbolicSparseColMatRef::new_checked(n, n, &a.col_ptr, None, &a.row_idx);
        // faer's supernodal numeric LU allocates its update blocks on every call; the simplicial
        // one only grows its L/U arrays, which the warm-ups below pre-size.
        let params = LuSymbolicParams {
            supernodal_flop_ratio_threshold: if self.supernodal {
                SupernodalThreshold::AUTO
            } else {
                SupernodalThreshold::FORCE_SIMPLICIAL
            },
            ..Default::default()
        };
        let symbolic = factorize_symbolic_lu(pattern, params).map_err(|e| PbmError::LinearSolveFailed {
            solver: NAME,
            reason: format!("symbolic factorisation failed: {e:?}"),
        })?;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        let mem = MemBuffer::try_new(req).map_err(|_| PbmError::LinearSolveFailed {
            solver: NAME,
            reason: "out of memory for the workspace".into(),
        })?;
        let col_perm = symbolic.col_perm().arrays().0.to_vec();
        let mut ws = Workspace { n, nnz: a.nnz(), symbolic, numeric: NumericLu::new(), mem };
        // (the supernodal factorisation takes only the analysed pattern, and allocates anyway)
        if n > 0 && !self.supernodal {
            let (l_bound, u_bound) = fill_bounds(a, &col_perm);
            // L and U at their fill bounds: a value and a row index (16 bytes) per entry
            let fill = (l_bound + u_bound) as f64;
            crate::memory::ensure_memory(
                || format!("solver '{NAME}' ({n} unknowns, fill bound {fill:.3e} entries)"),
                16.0 * fill,
            )?;
            for (col_ptr, row_idx, values) in [warm_up_lower(&col_perm, l_bound), warm_up_upper(&col_perm, u_bound)] {
                ws.factor_csc(&col_ptr, &row_idx, &values)?;
            }
            let mut x = vec![1.0; n];
            ws.solve_in_place(&mut x);
        }
        self.ws = Some(ws);
        Ok(())
    }

    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        self.factored = false;
        let ws = self.ws.as_mut().ok_or_else(|| super::not_analyzed(NAME))?;
        super::check_dim("matrix size", ws.n, a.n)?;
        super::check_dim("matrix entries (the analysed pattern)", ws.nnz, a.nnz())?;
        ws.factor_csc(&a.col_ptr, &a.row_idx, &a.values)?;
        self.factored = true;
        Ok(())
    }

    fn solve(&mut self, _a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        let ws = self.ws.as_mut().ok_or_else(|| super::not_analyzed(NAME))?;
        super::check_solve(NAME, ws.n, self.factored, b, x)?;
        x.copy_from_slice(b);
        ws.solve_in_place(x);
        if !x.iter().all(|v| v.is_finite()) {
            // faer does not report zero pivots; they show up here as infinities or NaNs.
            return Err(PbmError::LinearSolveFailed {
                solver: NAME,
                reason: "matrix is numerically singular (non-finite solution)".into(),
            });
        }
        Ok(SolveInfo { iterations: 0 })
    }
}

/// Upper bounds `(nnz(L), nnz(U))` for `P·A·Q = L·U` over every row pivoting `P`, by symbolic
/// row merging (George & Ng 1985).
///
/// Rows are kept in groups sharing a pattern bound (in ordered column indices). At step `j`
/// every unpivoted row with a structural entry in column `j` lies in a group whose bound starts
/// at `j`; the pivot is one of them and each of them becomes its own pattern merged with the
/// pivot's. So all those groups merge: `L` column `j` has at most the summed multiplicity, `U`
/// row `j` at most the size of the merged pattern, and the merged group (minus the pivot, minus
/// column `j`) goes on.
fn fill_bounds(a: &CscMatrix, col_perm: &[usize]) -> (usize, usize) {
    let n = a.n;
    let mut patterns: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (j, &pj) in col_perm.iter().enumerate() {
        for &i in &a.row_idx[a.col_ptr[pj]..a.col_ptr[pj + 1]] {
            patterns[i].push(j); // increasing j: each pattern comes out sorted
        }
    }
    let mut groups: Vec<(Vec<usize>, usize)> = patterns.into_iter().map(|p| (p, 1)).collect();
    let mut starting_at: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (g, (p, _)) in groups.iter().enumerate() {
        if let Some(&first) = p.first() {
            starting_at[first].push(g);
        }
    }
    let (mut l_bound, mut u_bound) = (0usize, 0usize);
    let mut merged = Vec::new();
    for j in 0..n {
        let members = std::mem::take(&mut starting_at[j]);
        if members.is_empty() {
            continue; // structurally singular: faer reports it
        }
        merged.clear();
        let mut multiplicity = 0;
        for g in members {
            let (p, m) = std::mem::take(&mut groups[g]);
            multiplicity += m;
            merged.extend_from_slice(&p);
        }
        merged.sort_unstable();
        merged.dedup();
        l_bound += multiplicity;
        u_bound += merged.len();
        if multiplicity > 1 && merged.len() > 1 {
            starting_at[merged[1]].push(groups.len());
            groups.push((merged[1..].to_vec(), multiplicity - 1));
        }
    }
    (l_bound, u_bound)
}

// The warm-up matrices. faer's simplicial LU grows its `L` arrays, at ordered column `j`, to
// `l_pos + reach + 1` (entries of `L` so far, plus the reach of column `j`, at most `n`), and its
// `U` arrays likewise. Hence lengths `l_bound + n + 1` and `u_bound + n + 1` cover every
// factorisation of the pattern (and so do the dense maxima, `Σ_{k<n−1}(n − k) + n + 1` and
// `Σ_{k<n−1}(k + 1) + n + 1`, when the bounds are larger). Each warm-up matrix, with columns in
// the analysed order, is triangular with a dominant diagonal (so pivot `j` is row `j` and nothing
// fills in) except for a full last column, whose reach is all `n` rows; its earlier columns hold
// enough entries to reach the target.

/// Lower-triangular warm-up (in the ordered columns) growing the `L` arrays: CSC arrays.
fn warm_up_lower(col_perm: &[usize], l_bound: usize) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let n = col_perm.len();
    let max: usize = (0..n - 1).map(|k| n - k).sum();
    let mut extra = l_bound.min(max).saturating_sub(n - 1);
    let mut cols: Vec<Vec<usize>> = Vec::with_capacity(n);
    for j in 0..n - 1 {
        let e = extra.min(n - 1 - j);
        extra -= e;
        cols.push((j..=j + e).collect());
    }
    cols.push((0..n).collect());
    warm_up(col_perm, cols)
}

/// Upper-triangular warm-up (in the ordered columns) growing the `U` arrays: CSC arrays.
fn warm_up_upper(col_perm: &[usize], u_bound: usize) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let n = col_perm.len();
    let max: usize = (0..n - 1).map(|k| k + 1).sum();
    let mut extra = u_bound.min(max).saturating_sub(n - 1);
    let mut cols: Vec<Vec<usize>> = Vec::with_capacity(n);
    for j in 0..n - 1 {
        let e = extra.min(j);
        extra -= e;
        cols.push((j - e..=j).collect());
    }
    cols.push((0..n).collect());
    warm_up(col_perm, cols)
}

/// CSC arrays of the matrix whose ordered column `j` (original column `col_perm[j]`) has the
/// sorted rows `cols[j]`, with 2 on row `j` and 1 elsewhere.
fn warm_up(col_perm: &[usize], cols: Vec<Vec<usize>>) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let n = col_perm.len();
    let mut ordered_index = vec![0; n];
    for (j, &pj) in col_perm.iter().enumerate() {
        ordered_index[pj] = j;
    }
    let (mut col_ptr, mut row_idx, mut values) = (vec![0], Vec::new(), Vec::new());
    for &j in &ordered_index {
        for &i in &cols[j] {
            row_idx.push(i);
            values.push(if i == j { 2.0 } else { 1.0 });
        }
        col_ptr.push(row_idx.len());
    }
    (col_ptr, row_idx, values)
}

#[cfg(test)]
mod tests {
    use super::super::dense_lu::testing::*;
    use super::*;

    // Residual bound: LU with partial pivoting is backward stable up to its (here small) growth
    // factor, so ‖A·x − b‖/‖b‖ ≲ c·κ(A)·ε with ε = 2.2e-16 and κ(A) ≈ 130 for these grid
    // matrices (see `fill_grid`; row swaps do not change κ): ~3e-14 ≪ 1e-10.
    const TOL: f64 = 1e-10;

    #[test]
    fn solves_spd_nonsymmetric_and_pivoted_systems() {
        for g in [8, 12, 17] {
            let mut a = grid_pattern(g);
            let b = rhs(a.n, 7);
            let mut x = vec![0.0; a.n];
            for skew in [0.0, 0.3] {
                fill_grid(&mut a, g, 0.1, skew, g as u64);
                for m in [a.clone(), swap_row_pairs(&a)] {
                    let mut s = SparseLu::default();
                    s.analyze(&m).unwrap();
                    s.factor(&m).unwrap();
                    assert_eq!(s.solve(&m, &b, &mut x).unwrap().iterations, 0);
                    assert!(rel_residual(&m, &x, &b) < TOL, "g = {g}, skew = {skew}");
                }
            }
        }
    }

    #[test]
    fn refactor_with_new_values() {
        let g = 15;
        let mut a = grid_pattern(g);
        fill_grid(&mut a, g, 0.1, 0.0, 1);
        let mut p = swap_row_pairs(&a);
        let mut s = SparseLu::default();
        s.analyze(&p).unwrap();
        let b = rhs(a.n, 3);
        let mut x = vec![0.0; a.n];
        for (seed, skew) in [(1, 0.3), (2, -0.2)] {
            fill_grid(&mut a, g, 0.1, skew, seed);
            p = swap_row_pairs(&a);
            s.factor(&p).unwrap();
            s.solve(&p, &b, &mut x).unwrap();
            assert!(rel_residual(&p, &x, &b) < TOL);
        }
    }

    #[test]
    fn fill_bounds_cover_a_dense_matrix() {
        // Dense n×n: L and U are full triangles whatever the pivots.
        let n = 6;
        let entries: Vec<_> = (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).collect();
        let a = CscMatrix::from_pattern(n, &entries);
        let perm: Vec<usize> = (0..n).collect();
        assert_eq!(fill_bounds(&a, &perm), (n * (n + 1) / 2, n * (n + 1) / 2));
        // Diagonal: no fill.
        let d = CscMatrix::from_pattern(n, &[]);
        assert_eq!(fill_bounds(&d, &perm), (n, n));
    }

    #[test]
    fn singular_matrix_is_an_error() {
        let a = CscMatrix::from_pattern(5, &[(0, 1), (1, 0)]); // all values zero
        let mut s = SparseLu::default();
        s.analyze(&a).unwrap();
        let mut x = vec![0.0; 5];
        let failed = s.factor(&a).is_err() || s.solve(&a, &[1.0; 5], &mut x).is_err();
        assert!(failed);
    }
}
