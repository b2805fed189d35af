//! Banded Cholesky in its square-root-free form `A = L·D·Lᵀ` (`L` unit lower triangular, `D`
//! diagonal and positive), natural ordering, for symmetric positive definite matrices of small
//! half-bandwidth `b` (a chain of particles has `b = 5`): `O(n·b²)` work, no fill outside the
//! band, contiguous storage. Golub & Van Loan, *Matrix Computations* (4th ed.), §4.1.2 and §4.3.5.
//!
//! Speed (the chain's 3,000 dofs): the elimination is one long dependency chain, pivot after
//! pivot, so its cost is the latency of one pivot times `n`. `LDLᵀ` takes the `sqrt` off that
//! chain (only `1/d` remains), and for `b < 16` a kernel specialised on the width keeps the
//! active `(b+1)×(b+1)` window of the matrix in registers while it slides down the band
//! (`factor_window`), so the next pivot waits on one division and one multiply-add only.

use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::pair::{build, Lane, Pair};
use crate::linalg::sparse::CscMatrix;

const NAME: &str = "banded-cholesky";

/// Banded `LDLᵀ`; `analyze` measures the bandwidth and allocates the band.
///
/// Storage is column-major with `w = b + 1` values per column: column `j` of the matrix holds
/// `A[j + p, j]` at `values[j·w + p]`, `p = 0..=b`, and column `j` of the factor holds `1/d_j` at
/// `factor[j·w]` and `L[j + p, j]` at `factor[j·w + p]`, `p ≥ 1`. Slots outside the matrix (rows
/// past `n`, and `w` columns of padding) are zero and stay zero, so the kernels never test for the
/// end of the matrix. The assembly can write `values` directly (`direct_slots`).
#[derive(Debug, Clone, Default)]
pub struct BandedCholesky {
    n: usize,
    b: usize,
    /// The lower band of `A`.
    values: Vec<f64>,
    /// `1/d_j` and the columns of `L`.
    factor: Vec<f64>,
    /// Band index of every entry of the analysed CSC pattern (`NO_SLOT` above the diagonal).
    slots: Vec<usize>,
    /// Padded work vector of the triangular solves (`n + w` entries).
    z: Vec<f64>,
    /// Two chains (see [`Split`]) or one.
    split: Option<Split>,
    /// The two chains' columns of `1/d` and `L`, side by side (`(m + w)·w` pairs).
    factor_pairs: Vec<Pair>,
    /// The separator's `L_S` and `1/d`, row-major `s×s`.
    sep: Vec<f64>,
    /// The two chains' work vector (`m + w` pairs).
    zp: Vec<Pair>,
    factored: bool,
}

/// The half-bandwidth `max |i − j|` over the stored pattern of `a`.
pub fn bandwidth(a: &CscMatrix) -> usize {
    let mut b = 0;
    for j in 0..a.n {
        for k in a.col_ptr[j]..a.col_ptr[j + 1] {
            b = b.max(a.row_idx[k].abs_diff(j));
        }
    }
    b
}

fn not_positive_definite(row: usize, pivot: f64) -> PbmError {
    PbmError::LinearSolveFailed {
        solver: NAME,
        reason: format!("matrix is not positive definite (pivot {pivot:.3e} at row {row})"),
    }
}

/// One elimination step of the window `win[p][q] = A[j + p, j + q]` (all updates from columns
/// `< j` applied): `d = win[0][0]`, `l_p = win[p][0]/d` into `col` (with `1/d` at `col[0]`), then
/// the shifted window `win[p][q] − l_p·win[q][0]` with `entering` as its last row.
/// `Err((lane, d))` if a pivot is not positive and finite.
#[inline(always)]
fn eliminate<T: Lane, const W: usize>(
    win: &mut [[T; W]; W],
    col: &mut [T],
    entering: [T; W],
) -> std::result::Result<(), (usize, f64)> {
    let d = win[0][0];
    if let Some(bad) = d.bad_pivot() {
        return Err(bad);
    }
    let inv = d.recip();
    let col = &mut col[..W];
    col[0] = inv;
    let mut next = [[T::ZERO; W]; W];
    for p in 1..W {
        let l = win[p][0] * inv;
        col[p] = l;
        for q in 1..=p {
            next[p - 1][q - 1] = win[p][q] - l * win[q][0];
        }
    }
    // the next pivot, A[j+1, j+1] − A[j+1, j]²/d: the square is off the division's path
    if W > 1 {
        next[0][0] = win[1][1] - (win[1][0] * win[1][0]) * inv;
    }
    next[W - 1] = entering;
    *win = next;
    Ok(())
}

/// Walking down the band: the window at column 0, and row `j + W` (entering after column `j`):
/// `A[j + W, j + 1 + q]` sits in column `j + 1 + q` at offset `W − 1 − q`.
#[inline(always)]
fn down_start<const W: usize>(a: &[f64]) -> [[f64; W]; W] {
    let mut win = [[0.0f64; W]; W];
    for (p, row) in win.iter_mut().enumerate() {
        for (q, x) in row.iter_mut().enumerate().take(p + 1) {
            *x = a[q * W + (p - q)];
        }
    }
    win
}

#[inline(always)]
fn down_row<const W: usize>(a: &[f64], j: usize) -> [f64; W] {
    let base = (j + 1) * W + (W - 1);
    let e = &a[base..=base + (W - 1) * (W - 1)];
    build(|q| e[q * (W - 1)])
}

/// Walking up the band = down the reversed matrix `R[i, k] = A[n−1−i, n−1−k]`: its window at
/// column 0, and its row `j + W`, which is column `n − 1 − j − W` of `A`'s lower band backwards.
#[inline(always)]
fn up_start<const W: usize>(a: &[f64], n: usize) -> [[f64; W]; W] {
    let mut win = [[0.0f64; W]; W];
    for (p, row) in win.iter_mut().enumerate() {
        for (q, x) in row.iter_mut().enumerate().take(p + 1) {
            *x = a[(n - 1 - p) * W + (p - q)];
        }
    }
    win
}

#[inline(always)]
fn up_row<const W: usize>(a: &[f64], n: usize, j: usize) -> [f64; W] {
    let r = n - 1 - j - W;
    let e = &a[r * W..r * W + W];
    build(|q| e[W - 1 - q])
}

/// `LDLᵀ` of the band `a` (width `W = b + 1`, layout of [`BandedCholesky`]) into `f`, one
/// window sliding down all `n` columns. `Err((row, pivot))` at the first bad pivot.
fn factor_window<const W: usize>(a: &[f64], f: &mut [f64], n: usize) -> std::result::Result<(), (usize, f64)> {
    let mut win = down_start::<W>(a);
    for (j, col) in f.chunks_exact_mut(W).take(n).enumerate() {
        eliminate(&mut win, col, down_row::<W>(a, j)).map_err(|(_, d)| (j, d))?;
    }
    Ok(())
}

/// The split of a two-chain factorisation: `m` top columns `0..m` eliminated downwards and as
/// many bottom columns `n−m..n` eliminated upwards, at the same time in the two lanes of a SIMD
/// register (two independent dependency chains for the price of one), and the `s = n − 2m`
/// separator columns between them (`s = b` or `b + 1`, enough to decouple the two) factorised
/// last as a dense block. A symmetric permutation of `A` (one level of nested dissection), so the
/// factor is as stable as the plain one.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Split {
    m: usize,
    s: usize,
}

/// Two-chain `LDLᵀ`: column `k` of both chains into `fp[k·W ..]` (lane 0: column `k` of `A`,
/// lane 1: column `k` of the reversed matrix), the separator's dense `L_S` (below the diagonal)
/// and `1/d` (on it) row-major `s×s` into `sep`.
fn factor_split<const W: usize>(
    a: &[f64],
    fp: &mut [Pair],
    sep: &mut [f64],
    n: usize,
    Split { m, s }: Split,
) -> std::result::Result<(), (usize, f64)> {
    let (top, bot) = (down_start::<W>(a), up_start::<W>(a, n));
    let mut win: [[Pair; W]; W] = std::array::from_fn(|p| std::array::from_fn(|q| Pair([top[p][q], bot[p][q]])));
    for (k, col) in fp.chunks_exact_mut(W).take(m).enumerate() {
        let (t, b) = (down_row::<W>(a, k), up_row::<W>(a, n, k));
        eliminate(&mut win, col, build(|q| Pair([t[q], b[q]])))
            .map_err(|(lane, d)| (if lane == 0 { k } else { n - 1 - k }, d))?;
    }
    // S = A_SS − (top Schur complement) − (bottom Schur complement); both windows started from
    // A_SS. Separator row i is row m + i of A, top window row i, bottom window row s − 1 − i.
    let sep = &mut sep[..s * s];
    for i in 0..s {
        for k in 0..=i {
            let a_ss = a[(m + k) * W + (i - k)];
            sep[i * s + k] = win[i][k].0[0] - (a_ss - win[s - 1 - k][s - 1 - i].0[1]);
        }
    }
    // dense LDLᵀ of S in place, lower triangle
    super::separator::ldlt(sep, s).map_err(|(k, d)| (m + k, d))?;
    Ok(())
}

/// One forward step `L·y = z` by columns: `pending[p] = z[j + p]` with the updates from columns
/// `< j` applied; returns `y_j` and shifts in `entering = z[j + W]`.
#[inline(always)]
fn forward_step<T: Lane, const W: usize>(pending: &mut [T; W], col: &[T], entering: T) -> T {
    let col = &col[..W];
    let yj = pending[0];
    let mut next = [T::ZERO; W];
    for p in 1..W {
        next[p - 1] = pending[p] - col[p] * yj;
    }
    next[W - 1] = entering;
    *pending = next;
    yj
}

/// One backward step `Lᵀ·x = D⁻¹·y` by rows of `Lᵀ`: `recent[p] = x[j + 1 + p]`; returns `x_j`
/// and shifts it in.
#[inline(always)]
fn backward_step<T: Lane, const W: usize>(recent: &mut [T; W], col: &[T], yj: T) -> T {
    let col = &col[..W];
    // the far terms first: only the x[j+1] term waits on the previous row
    let mut far = T::ZERO;
    for p in 2..W {
        far = far + col[p] * recent[p - 1];
    }
    let xj = if W > 1 { yj * col[0] - far - col[1] * recent[0] } else { yj * col[0] };
    for p in (1..W).rev() {
        recent[p] = recent[p - 1];
    }
    recent[0] = xj;
    xj
}

/// `z ← A⁻¹·z` with the single-chain factor `f` of width `W` (`z` has `W` padding zeros).
fn solve_window<const W: usize>(f: &[f64], z: &mut [f64], n: usize) {
    let mut pending: [f64; W] = std::array::from_fn(|p| z[p]);
    for j in 0..n {
        z[j] = forward_step(&mut pending, &f[j * W..], z[j + W]);
    }
    let mut recent = [0.0f64; W];
    for j in (0..n).rev() {
        z[j] = backward_step(&mut recent, &f[j * W..], z[j]);
    }
}

/// `x = A⁻¹·rhs` with the two-chain factor; `zp` (`m + W` pairs) is scratch: lane 0 the top
/// chain's unknowns, lane 1 the bottom chain's (reversed).
fn solve_split<const W: usize>(
    fp: &[Pair],
    sep: &[f64],
    zp: &mut [Pair],
    rhs: &[f64],
    x: &mut [f64],
    Split { m, s }: Split,
) {
    let n = rhs.len();
    for (k, z) in zp[..m].iter_mut().enumerate() {
        *z = Pair([rhs[k], rhs[n - 1 - k]]);
    }
    // rows past the chains: the separator's right-hand side in the top lane only (each chain
    // adds its own updates), zero beyond it
    for (k, z) in zp[m..].iter_mut().enumerate() {
        *z = Pair([if k < s { rhs[m + k] } else { 0.0 }, 0.0]);
    }
    let mut pending: [Pair; W] = std::array::from_fn(|p| zp[p]);
    for k in 0..m {
        zp[k] = forward_step(&mut pending, &fp[k * W..], zp[k + W]);
    }
    // separator: L_S·D_S·L_Sᵀ·x_S = rhs_S minus both chains' updates
    let mut xs = [0.0f64; W];
    for (i, x) in xs[..s].iter_mut().enumerate() {
        *x = pending[i].0[0] + pending[s - 1 - i].0[1];
    }
    super::separator::ldlt_solve(sep, s, &mut xs[..s]);
    x[m..m + s].copy_from_slice(&xs[..s]);
    let mut recent: [Pair; W] = std::array::from_fn(|p| if p < s { Pair([xs[p], xs[s - 1 - p]]) } else { Pair::ZERO });
    for k in (0..m).rev() {
        let Pair([top, bot]) = backward_step(&mut recent, &fp[k * W..], zp[k]);
        x[k] = top;
        x[n - 1 - k] = bot;
    }
}

/// The same factorisation for any width (right-looking, in place in `f`), for wide bands.
fn factor_any(a: &[f64], f: &mut [f64], n: usize, w: usize) -> std::result::Result<(), (usize, f64)> {
    f.copy_from_slice(a);
    for j in 0..n {
        let d = f[j * w];
        if !(d > 0.0 && d.is_finite()) {
            return Err((j, d));
        }
        let inv = 1.0 / d;
        f[j * w] = inv;
        let (col, rest) = f[j * w..].split_at_mut(w);
        // A[j+p, j+q] −= A[j+p, j]·A[j+q, j]/d, in column j+q at offset p−q; then scale column j
        for q in 1..w {
            let aq = col[q] * inv;
            let target = &mut rest[(q - 1) * w..(q - 1) * w + (w - q)];
            for (t, &ap) in target.iter_mut().zip(&col[q..]) {
                *t -= ap * aq;
            }
        }
        for l in &mut col[1..] {
            *l *= inv;
        }
    }
    Ok(())
}

/// [`solve_window`] for any width.
fn solve_any(f: &[f64], z: &mut [f64], n: usize, w: usize) {
    for j in 0..n {
        let zj = z[j];
        for (zi, l) in z[j + 1..j + w].iter_mut().zip(&f[j * w + 1..j * w + w]) {
            *zi -= l * zj;
        }
    }
    for j in (0..n).rev() {
        let col = &f[j * w..j * w + w];
        let far: f64 = z[j + 1..j + w].iter().zip(&col[1..]).map(|(p, q)| p * q).sum();
        z[j] = z[j] * col[0] - far;
    }
}

/// `$f::<W>(args)` for the band width `W = $w` when it is below 16, else `$other`.
macro_rules! by_width {
    ($w:expr, $f:ident ($($arg:expr),*), $other:expr) => {
        match $w {
            1 => $f::<1>($($arg),*), 2 => $f::<2>($($arg),*), 3 => $f::<3>($($arg),*),
            4 => $f::<4>($($arg),*), 5 => $f::<5>($($arg),*), 6 => $f::<6>($($arg),*),
            7 => $f::<7>($($arg),*), 8 => $f::<8>($($arg),*), 9 => $f::<9>($($arg),*),
            10 => $f::<10>($($arg),*), 11 => $f::<11>($($arg),*), 12 => $f::<12>($($arg),*),
            13 => $f::<13>($($arg),*), 14 => $f::<14>($($arg),*), 15 => $f::<15>($($arg),*),
            _ => $other,
        }
    };
}

/// Widths with a register-window kernel.
const MAX_WINDOW: usize = 15;

impl BandedCholesky {
    /// Factorise the band now in `values`.
    fn factor_values(&mut self) -> Result<()> {
        self.factored = false;
        if self.z.is_empty() {
            return Err(super::not_analyzed(NAME));
        }
        let (n, w) = (self.n, self.b + 1);
        let (a, f) = (&self.values, &mut self.factor);
        match self.split {
            Some(split) => {
                let (fp, sep) = (&mut self.factor_pairs, &mut self.sep);
                by_width!(w, factor_split(a, fp, sep, n, split), unreachable!("split only for narrow bands"))
            }
            None => by_width!(w, factor_window(a, f, n), factor_any(a, f, n, w)),
        }
        .map_err(|(row, pivot)| not_positive_definite(row, pivot))?;
        self.factored = true;
        Ok(())
    }
}

impl LinearSolver for BandedCholesky {
    fn name(&self) -> &'static str {
        NAME
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        self.n = a.n;
        self.b = bandwidth(a);
        self.factored = false;
        let w = self.b + 1;
        // the band and its factor, 8 bytes per entry each (and a third for the two-chain split)
        crate::memory::ensure_memory(
            || format!("solver 'banded-cholesky' ({} unknowns, bandwidth {})", a.n, self.b),
            24.0 * ((a.n + w) * w) as f64,
        )?;
        // w columns of padding: the window kernels read up to row n + b
        self.values = vec![0.0; (a.n + w) * w];
        self.factor = vec![0.0; (a.n + w) * w];
        self.z = vec![0.0; a.n + w];
        // two chains when each gets at least a few windows' worth of columns
        self.split = (w <= MAX_WINDOW && a.n >= 4 * w).then(|| {
            let m = (a.n - self.b) / 2;
            Split { m, s: a.n - 2 * m }
        });
        let m = self.split.map_or(0, |s| s.m);
        self.factor_pairs = vec![Pair::ZERO; (m + w) * w];
        self.zp = vec![Pair::ZERO; m + w];
        self.sep = vec![0.0; w * w];
        self.slots = super::pattern_slots(a, |i, j| (i >= j).then(|| j * w + (i - j)));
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
        let (n, w) = (self.n, self.b + 1);
        let (f, z) = (&self.factor, &mut self.z);
        match self.split {
            Some(split) => {
                let (fp, sep, zp) = (&self.factor_pairs, &self.sep, &mut self.zp);
                by_width!(w, solve_split(fp, sep, zp, rhs, x, split), unreachable!("split only for narrow bands"));
            }
            None => {
                z[..n].copy_from_slice(rhs);
                z[n..].iter_mut().for_each(|v| *v = 0.0);
                by_width!(w, solve_window(f, z, n), solve_any(f, z, n, w));
                x.copy_from_slice(&z[..n]);
            }
        }
        Ok(SolveInfo { iterations: 0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Symmetric matrix of half-bandwidth `b` like a chain's `M + h²K`: a dominant diagonal
    /// `diag`, off-diagonal entries decaying with the distance, one entry per pair of the band.
    fn banded(n: usize, b: usize, diag: f64) -> CscMatrix {
        let mut entries = Vec::new();
        for i in 0..n {
            for j in i.saturating_sub(b)..(i + b + 1).min(n) {
                entries.push((i, j));
            }
        }
        let mut a = CscMatrix::from_pattern(n, &entries);
        for j in 0..n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                let i = a.row_idx[k];
                let s = ((i + j) as f64 * 0.7).sin();
                a.values[k] = if i == j { diag + s } else { -(1.0 + 0.3 * s) / (1.0 + (i as f64 - j as f64).abs()) };
            }
        }
        a
    }

    fn solve_and_check(a: &CscMatrix, tol: f64) {
        let mut s = BandedCholesky::default();
        s.analyze(a).unwrap();
        s.factor(a).unwrap();
        let xe: Vec<f64> = (0..a.n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut b = vec![0.0; a.n];
        a.mul_vec(&xe, &mut b);
        let mut x = vec![0.0; a.n];
        s.solve(a, &b, &mut x).unwrap();
        let err = x.iter().zip(&xe).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(err < tol, "n = {}, b = {}: {err:e}", a.n, s.b);
    }

    #[test]
    fn solves_a_chain_like_system_to_round_off() {
        // diagonally dominant (κ < 10): error ≲ κ·n·ε
        let a = banded(120, 5, 12.0);
        solve_and_check(&a, 1e-12);
    }

    #[test]
    fn every_width_kernel_and_the_wide_fallback_agree_with_dense_lu() {
        // widths 1..=15 take the register-window kernels, 20 the general loop; n < 4w is one
        // chain (short ones exercise the padding at the end), n ≥ 4w two chains and a
        // separator, with an even and an odd number of columns around the separator.
        // Diagonal 4b + 4 > the sum of |off-diagonals| (< 2·1.3·Σ 1/(1+d) < 1.3·b + 1.3): κ < 10,
        // error ≲ κ·n·ε ≈ 1e-13.
        for b in (0..=15).chain([19]) {
            for n in [1, b + 1, 2 * b + 3, 4 * b + 4, 4 * b + 5, 61] {
                let a = banded(n, b, 4.0 * b as f64 + 4.0);
                let xe: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).cos()).collect();
                let mut rhs = vec![0.0; n];
                a.mul_vec(&xe, &mut rhs);
                let dense = a.to_dense().lu().solve(&nalgebra::DVector::from_column_slice(&rhs)).unwrap();
                let mut s = BandedCholesky::default();
                s.analyze(&a).unwrap();
                assert_eq!(s.split.is_some(), b < MAX_WINDOW && n >= 4 * (b + 1), "b = {b}, n = {n}");
                s.factor(&a).unwrap();
                let mut x = vec![0.0; n];
                s.solve(&a, &rhs, &mut x).unwrap();
                for i in 0..n {
                    assert!((x[i] - dense[i]).abs() < 1e-12, "b = {b}, n = {n}, row {i}: {} vs {}", x[i], dense[i]);
                }
            }
        }
    }

    #[test]
    fn refactoring_new_values_gives_the_new_solution() {
        let mut a = banded(30, 5, 12.0);
        let mut s = BandedCholesky::default();
        s.analyze(&a).unwrap();
        s.factor(&a).unwrap();
        for v in &mut a.values {
            *v *= 2.0;
        }
        s.factor(&a).unwrap();
        let rhs: Vec<f64> = (0..30).map(|i| i as f64).collect();
        let mut x = vec![0.0; 30];
        s.solve(&a, &rhs, &mut x).unwrap();
        let mut back = vec![0.0; 30];
        a.mul_vec(&x, &mut back);
        let err = back.iter().zip(&rhs).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(err < 1e-11, "{err:e}");
    }

    #[test]
    fn an_indefinite_matrix_is_an_error() {
        // n = 40, b = 5: top chain rows 0..17, separator 17..23, bottom chain 23..40; b = 20: one chain
        for (b, row) in [(5, 7), (5, 20), (5, 35), (20, 7), (20, 35)] {
            let mut a = banded(40, b, 12.0);
            let d = a.diag_idx[row];
            a.values[d] = -3.0;
            let mut s = BandedCholesky::default();
            s.analyze(&a).unwrap();
            assert!(matches!(s.factor(&a), Err(PbmError::LinearSolveFailed { .. })), "b = {b}, row {row}");
            assert!(s.solve(&a, &[0.0; 40], &mut [0.0; 40]).is_err(), "solve after a failed factor");
        }
    }
}
