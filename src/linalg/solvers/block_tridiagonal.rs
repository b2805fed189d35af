//! Block-tridiagonal `LDLᵀ` (the block Thomas algorithm) for symmetric positive definite matrices
//! whose unknowns come in 3×3 blocks, each coupled only to its two neighbours: a chain of
//! particles, whose implicit system `M − h·∂F/∂ẏ − h²·∂F/∂y` has exactly this pattern.
//!
//! ```text
//! A = L·D·Lᵀ:  P₀ = A₀₀,   Pₖ = Aₖₖ − Bₖ·Pₖ₋₁⁻¹·Bₖᵀ,   Lₖ = Bₖ·Pₖ₋₁⁻¹   (Bₖ = Aₖ,ₖ₋₁, D = diag Pₖ)
//! solve:  zₖ = bₖ − Lₖ·zₖ₋₁,   xₖ = Pₖ⁻¹·zₖ − Lₖ₊₁ᵀ·xₖ₊₁
//! ```
//!
//! (Golub & Van Loan, *Matrix Computations*, 4th ed., §4.5.1.) Like the scalar band
//! ([`banded_cholesky`](super::banded_cholesky)) it is one long chain of dependent pivots, but a
//! 3×3 pivot block is inverted as `adj(P)/det(P)`, so the one division of a block runs beside
//! the products `Bₖ₊₁·adj(Pₖ)·Bₖ₊₁ᵀ` instead of three divisions one after the other. Two chains
//! run in the two SIMD lanes (`Pair`): blocks `0..m` top-down, blocks `N−1` down to `N−m`
//! bottom-up (the same recursion on the reversed matrix), and the `s = N − 2m ∈ {1, 2}` blocks
//! between them are factorised last as one dense separator (one level of nested dissection).
//! Positive definiteness is checked on every pivot block by Sylvester's criterion.

use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::pair::{build, Lane, Pair};
use crate::linalg::sparse::CscMatrix;

const NAME: &str = "block-tridiagonal";

/// Values stored per block row: the lower triangle of the diagonal block, entry `(r, c)` at
/// `r + 2c` (slot 5 unused), then the sub-diagonal block `Bₖ = Aₖ,ₖ₋₁` column-major from `SUB`.
/// (Column-major with a column step of 2 keeps the assembly's affine block writes.)
const ROW: usize = 16;
const SUB: usize = 7;
/// Slot of diagonal-block entry `(r, c)`, `r ≥ c`.
#[inline(always)]
const fn diag_slot(r: usize, c: usize) -> usize {
    r + 2 * c
}
/// Factor values per chain step: `P⁻¹` (symmetric, 6) and the next `L` (9).
const STEP: usize = 15;

/// Whether the lower triangle of `a`'s pattern is block tridiagonal with 3×3 blocks.
pub fn fits(a: &CscMatrix) -> bool {
    a.n > 0
        && a.n.is_multiple_of(3)
        && (0..a.n).all(|j| (a.col_ptr[j]..a.col_ptr[j + 1]).all(|k| a.row_idx[k] < j || a.row_idx[k] / 3 <= j / 3 + 1))
}

/// Block-tridiagonal `LDLᵀ`; `analyze` checks the pattern and allocates everything.
#[derive(Debug, Clone, Default)]
pub struct BlockTridiagonal {
    n: usize,
    /// Block rows `N = n/3`.
    blocks: usize,
    /// Chain steps `m` per lane.
    m: usize,
    /// `ROW` values per block row.
    values: Vec<f64>,
    /// Index in `values` of every entry of the analysed pattern (`NO_SLOT` above the diagonal).
    slots: Vec<usize>,
    /// `STEP` pairs per chain step (lane 0 the top chain, lane 1 the bottom chain).
    factor: Vec<Pair>,
    /// The separator's dense `LDLᵀ`, row-major `3s×3s`: `L` below the diagonal, `1/d` on it.
    sep: Vec<f64>,
    /// Forward-solve values per chain step (3 pairs each).
    z: Vec<Pair>,
    factored: bool,
}

/// A symmetric 3×3 matrix as its lower triangle `(00, 10, 20, 11, 21, 22)`.
type Sym<T> = [T; 6];
/// Lower-triangle index of `(r, c)`.
const SYM: [[usize; 3]; 3] = [[0, 1, 2], [1, 3, 4], [2, 4, 5]];

/// The lower triangle of the diagonal block of block row `k` (two block rows side by side).
#[inline(always)]
fn diag_pair(v: &[f64], top: usize, bot: usize) -> Sym<Pair> {
    let at = |k: usize, r: usize, c: usize| v[k * ROW + diag_slot(r, c)];
    build(|e| {
        let (r, c) = [(0, 0), (1, 0), (2, 0), (1, 1), (2, 1), (2, 2)][e];
        Pair([at(top, r, c), at(bot, r, c)])
    })
}

/// One step of the recursion on both lanes: from the pivot block `p`, the coupling `c` of the
/// next block to this one (column-major) and the next diagonal block `a_next`, store `P⁻¹` and
/// `L = C·P⁻¹` in `out` and return the next pivot block `a_next − C·P⁻¹·Cᵀ` and the leading
/// minors of `p` (`p₀₀`, the 2×2 minor, `det p`: all positive iff `p` is positive definite).
#[inline(always)]
fn eliminate(p: &Sym<Pair>, c: &[Pair; 9], a_next: &Sym<Pair>, out: &mut [Pair]) -> (Sym<Pair>, [Pair; 3]) {
    let [a, b, cc, d, e, f] = *p;
    // adjugate (symmetric) and determinant
    let adj: Sym<Pair> =
        [d * f - e * e, cc * e - b * f, b * e - cc * d, a * f - cc * cc, b * cc - a * e, a * d - b * b];
    let det = a * adj[0] + b * adj[1] + cc * adj[2];
    // g = C·adj(P), t = g·Cᵀ (symmetric), independent of the division below (plain loops over
    // constant indices: fully unrolled, no closures left for the optimiser to keep out of line)
    let mut g = [Pair::ZERO; 9];
    for col in 0..3 {
        for r in 0..3 {
            g[r + 3 * col] = c[r] * adj[SYM[0][col]] + c[r + 3] * adj[SYM[1][col]] + c[r + 6] * adj[SYM[2][col]];
        }
    }
    const PAIRS: [(usize, usize); 6] = [(0, 0), (1, 0), (2, 0), (1, 1), (2, 1), (2, 2)];
    let mut next = [Pair::ZERO; 6];
    let inv = det.recip();
    for (e, &(r, s)) in PAIRS.iter().enumerate() {
        let t = g[r] * c[s] + g[r + 3] * c[s + 3] + g[r + 6] * c[s + 6];
        next[e] = a_next[e] - t * inv;
    }
    let out = &mut out[..STEP];
    for (o, &x) in out[..6].iter_mut().zip(&adj) {
        *o = x * inv;
    }
    for (o, &x) in out[6..].iter_mut().zip(&g) {
        *o = x * inv;
    }
    (next, [a, adj[5], det])
}

/// Whether all leading minors are positive and finite (Sylvester's criterion), without branches.
#[inline(always)]
fn positive(minors: &[Pair; 3]) -> bool {
    minors
        .iter()
        .fold(true, |ok, m| ok & (m.0[0] > 0.0) & (m.0[1] > 0.0) & (m.0[0] < f64::INFINITY) & (m.0[1] < f64::INFINITY))
}

/// The first bad leading minor of `minors` as `(lane, minor, value)`.
fn first_bad(minors: &[Pair; 3]) -> Option<(usize, usize, f64)> {
    minors.iter().enumerate().find_map(|(i, m)| m.bad_pivot().map(|(lane, v)| (lane, i, v)))
}

/// `P⁻¹·z` for `P⁻¹` stored as a [`Sym`].
#[inline(always)]
fn sym_mul(p: &[Pair], z: &[Pair; 3]) -> [Pair; 3] {
    build(|r| p[SYM[r][0]] * z[0] + p[SYM[r][1]] * z[1] + p[SYM[r][2]] * z[2])
}

impl BlockTridiagonal {
    fn not_positive_definite(&self, block: usize, minor: usize, value: f64) -> PbmError {
        PbmError::LinearSolveFailed {
            solver: NAME,
            reason: format!(
                "matrix is not positive definite (leading minor {} of pivot block {block} (rows {}..{}) is {value:.3e})",
                minor + 1,
                3 * block,
                3 * block + 3
            ),
        }
    }

    /// The coupling of chain step `k`'s next block to its current one, both lanes: `B_{k+1}`
    /// for the top chain, `B_{N−1−k}ᵀ` for the bottom chain (the reversed matrix).
    #[inline(always)]
    fn coupling(&self, k: usize) -> [Pair; 9] {
        let n = self.blocks;
        let (top, bot) = (&self.values[(k + 1) * ROW + SUB..], &self.values[(n - 1 - k) * ROW + SUB..]);
        build(|i| {
            let (r, c) = (i % 3, i / 3);
            Pair([top[i], bot[c + 3 * r]])
        })
    }

    /// The error for the first pivot block (in either chain's order) that is not positive definite.
    fn locate_failure(&mut self) -> PbmError {
        let n = self.blocks;
        let mut p = diag_pair(&self.values, 0, n - 1);
        for k in 0..self.m {
            let c = self.coupling(k);
            let a_next = diag_pair(&self.values, k + 1, n - 2 - k);
            let (next, minors) = eliminate(&p, &c, &a_next, &mut self.factor[k * STEP..]);
            if let Some((lane, minor, v)) = first_bad(&minors) {
                return self.not_positive_definite(if lane == 0 { k } else { n - 1 - k }, minor, v);
            }
            p = next;
        }
        PbmError::LinearSolveFailed { solver: NAME, reason: "matrix is not positive definite".into() }
    }

    fn factor_values(&mut self) -> Result<()> {
        self.factored = false;
        if self.blocks == 0 {
            return Err(super::not_analyzed(NAME));
        }
        let (n, m) = (self.blocks, self.m);
        // the pivots are checked after the loop (branch-free on the way), then located if one failed
        let mut p = diag_pair(&self.values, 0, n - 1);
        let mut ok = true;
        for k in 0..m {
            let c = self.coupling(k);
            let a_next = diag_pair(&self.values, k + 1, n - 2 - k);
            let (next, minors) = eliminate(&p, &c, &a_next, &mut self.factor[k * STEP..]);
            ok &= positive(&minors);
            p = next;
        }
        if !ok {
            return Err(self.locate_failure());
        }
        // separator: s = 1, both chains ended on block m: S = P_top + P_bot − A_mm;
        // s = 2: [[P_top, B_{m+1}ᵀ], [B_{m+1}, P_bot]]
        let s = n - 2 * m;
        let k = 3 * s;
        let sep = &mut self.sep[..k * k];
        let a_mm = diag_pair(&self.values, m, m);
        for r in 0..3 {
            for c in 0..=r {
                let e = SYM[r][c];
                if s == 1 {
                    sep[r * k + c] = p[e].0[0] + p[e].0[1] - a_mm[e].0[0];
                } else {
                    sep[r * k + c] = p[e].0[0];
                    sep[(r + 3) * k + c + 3] = p[e].0[1];
                }
            }
        }
        if s == 2 {
            let b = &self.values[(m + 1) * ROW + SUB..(m + 1) * ROW + SUB + 9];
            for r in 0..3 {
                for c in 0..3 {
                    sep[(r + 3) * k + c] = b[r + 3 * c];
                }
            }
        }
        super::separator::ldlt(sep, k).map_err(|(i, d)| self.not_positive_definite(m + i / 3, i % 3, d))?;
        self.factored = true;
        Ok(())
    }
}

impl LinearSolver for BlockTridiagonal {
    fn name(&self) -> &'static str {
        NAME
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        if !fits(a) {
            return Err(PbmError::InvalidSetting {
                what: "the system matrix for --solver block-tridiagonal",
                requirement: "3×3 blocks each coupled only to its two neighbours (a chain); pass --solver auto, banded-cholesky or sparse-cholesky",
                value: format!("{} unknowns in another pattern", a.n),
            });
        }
        let n = a.n / 3;
        *self = BlockTridiagonal { n: a.n, blocks: n, m: (n - 1) / 2, ..BlockTridiagonal::default() };
        self.values = vec![0.0; n * ROW];
        self.sep = vec![0.0; 36];
        self.factor = vec![Pair::ZERO; self.m * STEP];
        self.z = vec![Pair::ZERO; 3 * self.m];
        self.slots = super::pattern_slots(a, |i, j| {
            let (bi, bj, r, c) = (i / 3, j / 3, i % 3, j % 3);
            (i >= j).then(|| bi * ROW + if bi == bj { diag_slot(r, c) } else { SUB + r + 3 * c })
        });
        Ok(())
    }

    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        super::load_slots(&self.slots, a, &mut self.values)?;
        self.factor_values()
    }

    fn direct_slots(&self) -> Option<&[usize]> {
        Some(&self.slots)
    }

    fn direct_values(&mut self) -> &mut [f64] {
        &mut self.values
    }

    fn factor_direct(&mut self) -> Result<bool> {
        self.factor_values().map(|()| true)
    }

    fn solve(&mut self, _a: &CscMatrix, rhs: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        super::check_solve(NAME, self.n, self.factored, rhs, x)?;
        let (n, m) = (self.blocks, self.m);
        let load = |k: usize| -> [Pair; 3] { build(|r| Pair([rhs[3 * k + r], rhs[3 * (n - 1 - k) + r]])) };
        // forward: the pending right-hand side of the next block, z_k kept for the way back
        let mut pending = load(0);
        for k in 0..m {
            let f = &self.factor[k * STEP..(k + 1) * STEP];
            let next = load(k + 1);
            let l = &f[6..];
            let z = pending;
            // grouped so that only two dependent operations follow the products of z
            pending = build(|r| (next[r] - l[r] * z[0]) - (l[r + 3] * z[1] + l[r + 6] * z[2]));
            self.z[3 * k..3 * k + 3].copy_from_slice(&z);
        }
        // separator
        let s = n - 2 * m;
        let dim = 3 * s;
        let sep = &self.sep[..dim * dim];
        let mut xs = [0.0f64; 6];
        for r in 0..3 {
            if s == 1 {
                xs[r] = pending[r].0[0] + pending[r].0[1] - rhs[3 * m + r];
            } else {
                xs[r] = pending[r].0[0];
                xs[r + 3] = pending[r].0[1];
            }
        }
        super::separator::ldlt_solve(sep, dim, &mut xs[..dim]);
        x[3 * m..3 * (m + s)].copy_from_slice(&xs[..dim]);
        // backward: x_k = P_k⁻¹·z_k − L_{k+1}ᵀ·x_{k+1}; both chains' next block is the separator's
        // first (top) or last (bottom) block at k = m − 1
        let mut after: [Pair; 3] = build(|r| Pair([xs[r], xs[dim - 3 + r]]));
        for k in (0..m).rev() {
            let f = &self.factor[k * STEP..(k + 1) * STEP];
            let z = [self.z[3 * k], self.z[3 * k + 1], self.z[3 * k + 2]];
            let pz = sym_mul(&f[..6], &z);
            let l = &f[6..];
            let xk: [Pair; 3] =
                build(|c| (pz[c] - l[3 * c] * after[0]) - (l[3 * c + 1] * after[1] + l[3 * c + 2] * after[2]));
            for r in 0..3 {
                x[3 * k + r] = xk[r].0[0];
                x[3 * (n - 1 - k) + r] = xk[r].0[1];
            }
            after = xk;
        }
        Ok(SolveInfo { iterations: 0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::solvers::dense_lu::DenseLu;

    /// A symmetric block-tridiagonal matrix of `blocks` 3×3 blocks like a chain's `M + h²K`:
    /// dominant diagonal `diag`, every entry of the blocks filled with a different value.
    fn block_tridiagonal(blocks: usize, diag: f64) -> CscMatrix {
        let n = 3 * blocks;
        let mut entries = Vec::new();
        for i in 0..n {
            for j in 0..n {
                if (i / 3).abs_diff(j / 3) <= 1 {
                    entries.push((i, j));
                }
            }
        }
        let mut a = CscMatrix::from_pattern(n, &entries);
        for j in 0..n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                let i = a.row_idx[k];
                let s = ((i + j) as f64 * 0.7).sin() + 0.3 * ((i * j) as f64 * 0.13).cos();
                a.values[k] = if i == j { diag + s } else { -(1.0 + 0.3 * s) / (1.0 + (i as f64 - j as f64).abs()) };
            }
        }
        a
    }

    fn solve(s: &mut dyn LinearSolver, a: &CscMatrix, b: &[f64]) -> Vec<f64> {
        s.analyze(a).unwrap();
        s.factor(a).unwrap();
        let mut x = vec![0.0; a.n];
        s.solve(a, b, &mut x).unwrap();
        x
    }

    #[test]
    fn agrees_with_dense_lu_for_every_split_of_the_chains() {
        // N = 1, 2 (separator only), 3, 4 (s = 1, 2 with one step per chain), up to 41 blocks;
        // κ < 20 here, so the two factorisations agree to κ·n·ε ≈ 1e-12 relative
        for blocks in [1, 2, 3, 4, 5, 6, 17, 40, 41] {
            let a = block_tridiagonal(blocks, 9.0);
            let b: Vec<f64> = (0..a.n).map(|i| (i as f64 * 0.37).sin() + 0.5).collect();
            let x = solve(&mut BlockTridiagonal::default(), &a, &b);
            let xe = solve(&mut DenseLu::default(), &a, &b);
            let scale = xe.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for i in 0..a.n {
                assert!((x[i] - xe[i]).abs() < 1e-12 * scale, "N = {blocks}, unknown {i}: {} vs {}", x[i], xe[i]);
            }
        }
    }

    #[test]
    fn refactoring_new_values_gives_the_new_solution() {
        let mut a = block_tridiagonal(30, 9.0);
        let mut s = BlockTridiagonal::default();
        s.analyze(&a).unwrap();
        s.factor(&a).unwrap();
        a.values.iter_mut().for_each(|v| *v *= 2.0);
        s.factor(&a).unwrap();
        let xe: Vec<f64> = (0..a.n).map(|i| (i as f64).cos()).collect();
        let mut b = vec![0.0; a.n];
        a.mul_vec(&xe, &mut b);
        let mut x = vec![0.0; a.n];
        s.solve(&a, &b, &mut x).unwrap();
        let err = x.iter().zip(&xe).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(err < 1e-12, "{err:e}");
    }

    #[test]
    fn an_indefinite_block_is_an_error_naming_its_rows() {
        for blocks in [1, 2, 7, 8] {
            let mut a = block_tridiagonal(blocks, 9.0);
            // make the last diagonal entry very negative: the bottom chain's first block (or the separator) fails
            let last = a.n - 1;
            let k = a.index_of(last, last).unwrap();
            a.values[k] = -50.0;
            let mut s = BlockTridiagonal::default();
            s.analyze(&a).unwrap();
            let err = s.factor(&a).unwrap_err().to_string();
            assert!(err.contains("not positive definite"), "{err}");
            let x = vec![0.0; a.n];
            assert!(s.solve(&a, &x, &mut x.clone()).is_err(), "solve after a failed factor must fail");
        }
    }

    #[test]
    fn a_pattern_that_is_not_block_tridiagonal_is_refused() {
        let a = block_tridiagonal(5, 9.0);
        assert!(fits(&a));
        // an entry between blocks 0 and 2
        let mut entries: Vec<(usize, usize)> = Vec::new();
        for j in 0..a.n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                entries.push((a.row_idx[k], j));
            }
        }
        entries.push((7, 1));
        entries.push((1, 7));
        let wide = CscMatrix::from_pattern(a.n, &entries);
        assert!(!fits(&wide));
        assert!(BlockTridiagonal::default().analyze(&wide).is_err());
        let odd = CscMatrix::from_pattern(4, &[(0, 0), (1, 1), (2, 2), (3, 3)]);
        assert!(BlockTridiagonal::default().analyze(&odd).is_err());
    }
}
