//! Dense LU with partial pivoting of each diagonal block of a block-diagonal system, `O(Σ b³)`:
//! the systems of independent Super-Helix strands (one dense `3N × 3N` block per strand,
//! not symmetric because of the inertia terms).
//!
//! `analyze` splits the unknowns into the smallest contiguous ranges that hold every entry of
//! the pattern (an entry `(r, c)` ties the range `min(r, c) ..= max(r, c)` together), so any
//! pattern works — one that is not block-diagonal becomes one dense block. Each block is stored
//! dense, column-major, and the assembly writes straight into it ([`LinearSolver::direct_slots`]).
//! Per block `P·A = L·U` by the right-looking algorithm (Golub & Van Loan, *Matrix
//! Computations*, Alg. 3.4.1), then `L·U·x = P·b` by forward and back substitution.

use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::sparse::CscMatrix;

const NAME: &str = "block-lu";

/// The blocks, their dense storage, pivots, and the slot of every pattern entry.
#[derive(Default)]
pub struct BlockLu {
    n: usize,
    /// Block `k` covers unknowns `starts[k] .. starts[k + 1]`; its matrix is at `offsets[k]`.
    starts: Vec<usize>,
    offsets: Vec<usize>,
    values: Vec<f64>,
    /// Row exchanged with row `i` at step `i` of the block holding unknown `i`.
    pivots: Vec<usize>,
    slots: Vec<usize>,
    factored: bool,
    analyzed: bool,
}

impl BlockLu {
    /// The block ranges of the pattern of `a`: `starts` (with `n` at the end).
    pub fn blocks(a: &CscMatrix) -> Vec<usize> {
        let n = a.n;
        // reach[i]: the farthest unknown tied to i by an entry whose smaller index is i
        let mut reach: Vec<usize> = (0..n).collect();
        for c in 0..n {
            for &r in &a.row_idx[a.col_ptr[c]..a.col_ptr[c + 1]] {
                let (lo, hi) = (r.min(c), r.max(c));
                reach[lo] = reach[lo].max(hi);
            }
        }
        let mut starts = vec![0];
        let mut far = 0;
        for (i, &r) in reach.iter().enumerate() {
            far = far.max(r);
            if far == i {
                starts.push(i + 1);
            }
        }
        starts
    }

    /// The largest block of the last `analyze` (0 before).
    pub fn largest_block(&self) -> usize {
        self.starts.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0)
    }

    fn factor_in_place(&mut self) -> Result<()> {
        self.factored = false;
        let wide = crate::linalg::lanes::wide_registers();
        for k in 0..self.starts.len() - 1 {
            let (s, b) = (self.starts[k], self.starts[k + 1] - self.starts[k]);
            let m = &mut self.values[self.offsets[k]..self.offsets[k] + b * b];
            let piv = &mut self.pivots[s..s + b];
            // Two elimination steps per pass over the trailing columns (a rank-2 update): step
            // j + 1 needs only column j + 1 updated by step j first, and the row exchange of
            // step j + 1 commutes with step j's pending update of the other columns (it permutes
            // their rows and the multipliers alike). Each entry then sees the same operations in
            // the same order as one step at a time, `(x − l₀·u₀) − l₁·u₁`, with one load and
            // store instead of two.
            let mut j = 0;
            while j < b {
                pivot_and_scale(m, b, j, s, piv)?;
                if j + 1 == b {
                    break;
                }
                {
                    let (left, right) = m.split_at_mut((j + 1) * b);
                    update1(&left[j * b + j + 1..(j + 1) * b], j, &mut right[..b]);
                }
                pivot_and_scale(m, b, j + 1, s, piv)?;
                let (left, right) = m.split_at_mut((j + 2) * b);
                let l10 = left[j * b + j + 1];
                let (l0, l1) = (&left[j * b + j + 2..(j + 1) * b], &left[(j + 1) * b + j + 2..(j + 2) * b]);
                let mut cols = right.chunks_exact_mut(b);
                while let Some(c0) = cols.next() {
                    match (cols.next(), cols.next(), cols.next()) {
                        (Some(c1), Some(c2), Some(c3)) => update4x2(wide, l0, l1, l10, j, c0, c1, c2, c3),
                        (c1, c2, _) => {
                            for col in [Some(c0), c1, c2].into_iter().flatten() {
                                update1x2(l0, l1, l10, j, col);
                            }
                        }
                    }
                }
                j += 2;
            }
        }
        self.factored = true;
        Ok(())
    }
}

/// Step `j` of the factorisation of the `b × b` block `m` (unknowns from `s`): the pivot (the
/// largest |entry| of column `j` at or below the diagonal, the first of equal magnitudes), the
/// exchange of rows `j` and `p` in every column, and the multipliers `l = col_j[j+1..]/pivot`.
fn pivot_and_scale(m: &mut [f64], b: usize, j: usize, s: usize, piv: &mut [usize]) -> Result<()> {
    let (p, pivot) = pivot(&m[j * b + j..(j + 1) * b]);
    let p = j + p;
    if pivot == 0.0 || !pivot.is_finite() {
        return Err(PbmError::LinearSolveFailed {
            solver: NAME,
            reason: format!("matrix is singular (pivot {} is {pivot})", s + j),
        });
    }
    piv[j] = p;
    if p != j {
        for col in m.chunks_exact_mut(b) {
            col.swap(j, p);
        }
    }
    let inv = 1.0 / pivot;
    for x in &mut m[j * b + j + 1..(j + 1) * b] {
        *x *= inv;
    }
    Ok(())
}

/// The entry of largest magnitude of `col` and its index, the first of equal magnitudes, NaNs
/// passed over (a NaN in `col[0]` is the pivot, so the factorisation stops there). In two passes
/// without a branch on the data in the first: the largest magnitude in four running maxima (the
/// maximum of any grouping is the same number), then the first entry of that magnitude.
#[inline(always)]
fn pivot(col: &[f64]) -> (usize, f64) {
    let first = col[0];
    if first.is_nan() {
        return (0, first);
    }
    // (`if y > a { y } else { a }` keeps `a` for a NaN `y`)
    let big = |a: f64, x: f64| {
        let y = x.abs();
        if y > a {
            y
        } else {
            a
        }
    };
    let mut acc = [first.abs(); 4];
    let mut quads = col[1..].chunks_exact(4);
    for q in quads.by_ref() {
        for (a, &x) in acc.iter_mut().zip(q) {
            *a = big(*a, x);
        }
    }
    let top = quads.remainder().iter().fold(big(big(acc[0], acc[1]), big(acc[2], acc[3])), |a, &x| big(a, x));
    let p = col.iter().position(|x| x.abs() == top).unwrap_or(0);
    (p, col[p])
}

/// `col[j + 1 + r] −= l[r]·col[j]` (step `j` on one column; nothing if `col[j] = 0`).
#[inline(never)]
fn update1(l: &[f64], j: usize, col: &mut [f64]) {
    let u = col[j];
    if u != 0.0 {
        for (x, &li) in col[j + 1..].iter_mut().zip(l) {
            *x -= li * u;
        }
    }
}

/// Steps `j` and `j + 1` on one column: `col[j+1] −= l₁₀·col[j]`, then with `u₀ = col[j]`,
/// `u₁ = col[j+1]`, `col[j + 2 + r] = (col[j + 2 + r] − l₀[r]·u₀) − l₁[r]·u₁` (nothing for a
/// zero `u`, as step by step).
#[inline(never)]
fn update1x2(l0: &[f64], l1: &[f64], l10: f64, j: usize, col: &mut [f64]) {
    let u0 = col[j];
    if u0 != 0.0 {
        col[j + 1] -= l10 * u0;
    }
    let u1 = col[j + 1];
    let m = l0.len();
    let x = &mut col[j + 2..j + 2 + m];
    match (u0 != 0.0, u1 != 0.0) {
        (true, true) => {
            for r in 0..m {
                x[r] = (x[r] - l0[r] * u0) - l1[r] * u1;
            }
        }
        (true, false) => (0..m).for_each(|r| x[r] -= l0[r] * u0),
        (false, true) => (0..m).for_each(|r| x[r] -= l1[r] * u1),
        (false, false) => {}
    }
}

/// [`update1x2`] of four columns in one pass over the rows (each pair of multipliers loaded once
/// for four columns). Not inlined: as separate `&mut` arguments the columns are known not to
/// overlap, so the compiler vectorises the pass over the rows.
///
/// With `wide` the pass runs in the 256-bit registers (AVX; the same operations on each entry,
/// so the same bits, see [`crate::linalg::lanes`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn update4x2(
    wide: bool,
    l0: &[f64],
    l1: &[f64],
    l10: f64,
    j: usize,
    c0: &mut [f64],
    c1: &mut [f64],
    c2: &mut [f64],
    c3: &mut [f64],
) {
    #[cfg(target_arch = "x86_64")]
    if wide {
        // SAFETY: `wide` is only true when the processor has AVX (`lanes::wide_registers`).
        return unsafe { update4x2_avx(l0, l1, l10, j, c0, c1, c2, c3) };
    }
    let _ = wide;
    update4x2_base(l0, l1, l10, j, c0, c1, c2, c3)
}

#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx")]
#[inline(never)]
unsafe fn update4x2_avx(
    l0: &[f64],
    l1: &[f64],
    l10: f64,
    j: usize,
    c0: &mut [f64],
    c1: &mut [f64],
    c2: &mut [f64],
    c3: &mut [f64],
) {
    update4x2_body(l0, l1, l10, j, c0, c1, c2, c3)
}

#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn update4x2_base(
    l0: &[f64],
    l1: &[f64],
    l10: f64,
    j: usize,
    c0: &mut [f64],
    c1: &mut [f64],
    c2: &mut [f64],
    c3: &mut [f64],
) {
    update4x2_body(l0, l1, l10, j, c0, c1, c2, c3)
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn update4x2_body(
    l0: &[f64],
    l1: &[f64],
    l10: f64,
    j: usize,
    c0: &mut [f64],
    c1: &mut [f64],
    c2: &mut [f64],
    c3: &mut [f64],
) {
    if [c0[j], c1[j], c2[j], c3[j]].iter().any(|&x| x == 0.0) {
        // keep the skips of zero multipliers exactly as step by step
        for col in [c0, c1, c2, c3] {
            update1x2(l0, l1, l10, j, col);
        }
        return;
    }
    for c in [&mut *c0, &mut *c1, &mut *c2, &mut *c3] {
        c[j + 1] -= l10 * c[j];
    }
    let (u0, u1) = ([c0[j], c1[j], c2[j], c3[j]], [c0[j + 1], c1[j + 1], c2[j + 1], c3[j + 1]]);
    if u1.iter().any(|&x| x == 0.0) {
        for col in [c0, c1, c2, c3] {
            let m = l0.len();
            let (u0, u1) = (col[j], col[j + 1]);
            let x = &mut col[j + 2..j + 2 + m];
            for r in 0..m {
                x[r] -= l0[r] * u0;
                if u1 != 0.0 {
                    x[r] -= l1[r] * u1;
                }
            }
        }
        return;
    }
    let m = l0.len();
    let (x0, x1, x2, x3) =
        (&mut c0[j + 2..j + 2 + m], &mut c1[j + 2..j + 2 + m], &mut c2[j + 2..j + 2 + m], &mut c3[j + 2..j + 2 + m]);
    let l1 = &l1[..m];
    for r in 0..m {
        let (a, b) = (l0[r], l1[r]);
        x0[r] = (x0[r] - a * u0[0]) - b * u1[0];
        x1[r] = (x1[r] - a * u0[1]) - b * u1[1];
        x2[r] = (x2[r] - a * u0[2]) - b * u1[2];
        x3[r] = (x3[r] - a * u0[3]) - b * u1[3];
    }
}

impl LinearSolver for BlockLu {
    fn name(&self) -> &'static str {
        NAME
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        let starts = Self::blocks(a);
        let mut offsets = Vec::with_capacity(starts.len());
        let mut total = 0;
        for w in starts.windows(2) {
            offsets.push(total);
            total += (w[1] - w[0]).pow(2);
        }
        // block of each unknown
        let mut block = vec![0; a.n];
        for (k, w) in starts.windows(2).enumerate() {
            block[w[0]..w[1]].iter_mut().for_each(|x| *x = k);
        }
        let mut slots = Vec::with_capacity(a.nnz());
        for c in 0..a.n {
            let k = block[c];
            let (s, b) = (starts[k], starts[k + 1] - starts[k]);
            for &r in &a.row_idx[a.col_ptr[c]..a.col_ptr[c + 1]] {
                slots.push(offsets[k] + (c - s) * b + (r - s));
            }
        }
        *self = BlockLu {
            n: a.n,
            starts,
            offsets,
            values: vec![0.0; total],
            pivots: vec![0; a.n],
            slots,
            factored: false,
            analyzed: true,
        };
        Ok(())
    }

    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        if !self.analyzed {
            return Err(super::not_analyzed(NAME));
        }
        super::check_dim("matrix size", self.n, a.n)?;
        self.values.iter_mut().for_each(|x| *x = 0.0);
        for (&slot, &v) in self.slots.iter().zip(&a.values) {
            self.values[slot] += v;
        }
        self.factor_in_place()
    }

    fn solve(&mut self, _a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        super::check_solve(NAME, self.n, self.factored, b, x)?;
        x.copy_from_slice(b);
        for k in 0..self.starts.len() - 1 {
            let (s, n) = (self.starts[k], self.starts[k + 1] - self.starts[k]);
            let m = &self.values[self.offsets[k]..self.offsets[k] + n * n];
            let xs = &mut x[s..s + n];
            for (j, &p) in self.pivots[s..s + n].iter().enumerate() {
                xs.swap(j, p);
            }
            // L·y = P·b (unit lower), column oriented
            for j in 0..n {
                let yj = xs[j];
                if yj != 0.0 {
                    for (xi, &l) in xs[j + 1..].iter_mut().zip(&m[j * n + j + 1..(j + 1) * n]) {
                        *xi -= l * yj;
                    }
                }
            }
            // U·x = y
            for j in (0..n).rev() {
                xs[j] /= m[j * n + j];
                let xj = xs[j];
                for (xi, &u) in xs[..j].iter_mut().zip(&m[j * n..j * n + j]) {
                    *xi -= u * xj;
                }
            }
        }
        if x.iter().all(|v| v.is_finite()) {
            Ok(SolveInfo { iterations: 0 })
        } else {
            Err(PbmError::LinearSolveFailed { solver: NAME, reason: "solution is not finite".into() })
        }
    }

    fn direct_slots(&self) -> Option<&[usize]> {
        Some(&self.slots)
    }

    fn direct_values(&mut self) -> &mut [f64] {
        &mut self.values
    }

    fn factor_direct(&mut self) -> Result<bool> {
        self.factor_in_place().map(|()| true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A block-diagonal matrix of dense blocks of sizes 3, 1, 4 (not symmetric, needs pivoting:
    /// zero diagonal entries), as CSC, and its dense copy.
    fn example() -> (CscMatrix, Vec<Vec<f64>>) {
        let n = 8;
        let mut dense = vec![vec![0.0; n]; n];
        let blocks = [(0usize, 3usize), (3, 1), (4, 4)];
        for &(s, b) in &blocks {
            for r in 0..b {
                for c in 0..b {
                    dense[s + r][s + c] = if r == c { 0.0 } else { ((r * 7 + c * 3 + s) % 5) as f64 - 1.5 };
                }
            }
        }
        dense[3][3] = 2.5;
        let mut pattern = Vec::new();
        for c in 0..n {
            for r in 0..n {
                if blocks.iter().any(|&(s, b)| (s..s + b).contains(&r) && (s..s + b).contains(&c)) {
                    pattern.push((r, c));
                }
            }
        }
        let mut a = CscMatrix::from_pattern(n, &pattern);
        for c in 0..n {
            for k in a.col_ptr[c]..a.col_ptr[c + 1] {
                a.values[k] = dense[a.row_idx[k]][c];
            }
        }
        (a, dense)
    }

    #[test]
    fn finds_the_blocks_and_solves_with_pivoting() {
        let (a, dense) = example();
        assert_eq!(BlockLu::blocks(&a), vec![0, 3, 4, 8]);
        let mut s = BlockLu::default();
        s.analyze(&a).unwrap();
        s.factor(&a).unwrap();
        let b: Vec<f64> = (0..8).map(|i| (i as f64 * 0.9).sin() + 0.2).collect();
        let mut x = vec![0.0; 8];
        s.solve(&a, &b, &mut x).unwrap();
        for r in 0..8 {
            let ax: f64 = (0..8).map(|c| dense[r][c] * x[c]).sum();
            assert!((ax - b[r]).abs() < 1e-13, "row {r}: {ax} vs {}", b[r]);
        }
        // the direct path: values written into the slots give the same factors
        let mut d = BlockLu::default();
        d.analyze(&a).unwrap();
        let slots = d.direct_slots().unwrap().to_vec();
        for (k, &t) in slots.iter().enumerate() {
            d.direct_values()[t] = a.values[k];
        }
        assert!(d.factor_direct().unwrap());
        let mut y = vec![0.0; 8];
        d.solve(&a, &b, &mut y).unwrap();
        assert_eq!(x, y);
    }

    #[test]
    fn two_steps_per_pass_give_the_factors_of_one_step_at_a_time_bit_for_bit() {
        // The rank-2 pass does each entry's operations in the same order as the textbook
        // right-looking LU (Golub & Van Loan Alg. 3.4.1, one step at a time, skipping zero
        // multipliers), so the factors and pivots are equal bit for bit: dense blocks of even and
        // odd sizes (four-column passes and their tails), rows that need exchanges, and a block
        // with zero entries (the skips).
        for (b, zeros) in [(2usize, false), (7, false), (23, false), (30, false), (13, true)] {
            let mut seed = 1234567u64 + b as u64;
            let mut dense = vec![0.0; b * b];
            for (k, x) in dense.iter_mut().enumerate() {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let r = ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0;
                *x = if zeros && (k % 5 == 1 || k % 7 == 3) { 0.0 } else { r };
            }
            // the reference, step by step (column-major, `m[c·b + r]`)
            let (mut m, mut piv) = (dense.clone(), vec![0; b]);
            for j in 0..b {
                let mut p = j;
                for i in j + 1..b {
                    if m[j * b + i].abs() > m[j * b + p].abs() {
                        p = i;
                    }
                }
                piv[j] = p;
                for c in 0..b {
                    m.swap(c * b + j, c * b + p);
                }
                let inv = 1.0 / m[j * b + j];
                for i in j + 1..b {
                    m[j * b + i] *= inv;
                }
                for c in j + 1..b {
                    let u = m[c * b + j];
                    if u != 0.0 {
                        for i in j + 1..b {
                            m[c * b + i] -= m[j * b + i] * u;
                        }
                    }
                }
            }
            let pattern: Vec<(usize, usize)> = (0..b).flat_map(|c| (0..b).map(move |r| (r, c))).collect();
            let mut a = CscMatrix::from_pattern(b, &pattern);
            for c in 0..b {
                for k in a.col_ptr[c]..a.col_ptr[c + 1] {
                    a.values[k] = dense[c * b + a.row_idx[k]];
                }
            }
            let mut lu = BlockLu::default();
            lu.analyze(&a).unwrap();
            lu.factor(&a).unwrap();
            assert_eq!(lu.pivots, piv, "b = {b}");
            assert!(lu.values.iter().zip(&m).all(|(x, y)| x.to_bits() == y.to_bits()), "b = {b}: factors differ");
            assert!(b < 7 || piv.iter().enumerate().any(|(j, &p)| p != j), "b = {b}: no row exchange tested");
        }
    }

    #[test]
    fn a_singular_block_is_a_typed_error() {
        let (mut a, _) = example();
        // zero the 1×1 block
        for k in a.col_ptr[3]..a.col_ptr[4] {
            a.values[k] = 0.0;
        }
        let mut s = BlockLu::default();
        s.analyze(&a).unwrap();
        let err = s.factor(&a).unwrap_err();
        assert!(err.to_string().contains("singular"), "{err}");
        // a chain-like pattern (every unknown tied to the next) is one block
        let chain: Vec<(usize, usize)> =
            (0..5).flat_map(|i| [(i, i), (i + 1, i), (i, i + 1)]).filter(|&(r, c)| r < 6 && c < 6).collect();
        assert_eq!(BlockLu::blocks(&CscMatrix::from_pattern(6, &chain)), vec![0, 6]);
    }

    #[test]
    fn the_pivot_is_the_first_entry_of_largest_magnitude_passing_over_nans() {
        // the rule of the one-pass search it replaced: `i == 0 || |x| > |best|`
        let reference = |col: &[f64]| {
            col.iter()
                .enumerate()
                .fold((0, 0.0f64), |(p, best), (i, &x)| if i == 0 || x.abs() > best.abs() { (i, x) } else { (p, best) })
        };
        let nan = f64::NAN;
        let cases: [&[f64]; 9] = [
            &[1.0],
            &[-2.0, 2.0, 1.0],
            &[0.5, -3.0, 3.0, 2.0, -3.0, 1.0, 0.0],
            &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            &[1.0, nan, 4.0, nan, -4.0, 0.5, 2.0, 3.0, 1.0, -0.25],
            &[nan, 5.0, 1.0],
            &[1.0, f64::INFINITY, 2.0, 3.0, 4.0, 5.0],
            &[-0.0, 0.0, -1e-300, 1e-300, 7.0, 6.0, 7.0, -7.0, 1.0, 2.0, 3.0, 7.5, -7.5],
            &[3.0, 1.0, 2.0, 3.0, 2.0, 1.0, 3.0, 2.0, 1.0],
        ];
        for col in cases {
            let ((p, x), (q, y)) = (pivot(col), reference(col));
            assert!(p == q && x.to_bits() == y.to_bits(), "{col:?}: ({p}, {x}) against ({q}, {y})");
        }
    }
}
