//! Block-tridiagonal LU without pivoting across blocks for general (non-symmetric) matrices of
//! 3×3 blocks, each coupled only to its two neighbours: a chain of particles whose springs are
//! damped along their axis (the exact damping Jacobian is not symmetric).
//!
//! ```text
//! A = L·U:  P₀ = A₀₀,   Lₖ = Bₖ·Pₖ₋₁⁻¹,   Pₖ = Aₖₖ − Lₖ·Cₖ      (Bₖ = Aₖ,ₖ₋₁, Cₖ = Aₖ₋₁,ₖ)
//! solve:  zₖ = bₖ − Lₖ·zₖ₋₁,   xₖ = Pₖ⁻¹·(zₖ − Cₖ₊₁·xₖ₊₁)
//! ```
//!
//! (Golub & Van Loan, *Matrix Computations*, 4th ed., §4.5.1, block tridiagonal LU.) Each pivot
//! block is inverted as `adj(P)/det(P)`, so the division runs beside the products
//! `Bₖ₊₁·adj(Pₖ)·Cₖ₊₁`. As in the symmetric [`block_tridiagonal`](super::block_tridiagonal), two
//! chains run in the two SIMD lanes (`Pair`): blocks `0..m` top-down, blocks `N−1` down to
//! `N−m` bottom-up (the same recursion on the reversed matrix, where `Aₖ,ₖ₊₁` and `Aₖ₊₁,ₖ` trade
//! places), and the `s = N − 2m ∈ {1, 2}` blocks between them are solved last as one dense
//! separator by LU with partial pivoting: for `s = 1` its matrix is `P_top + P_bot − Aₘₘ` (both
//! chains' Schur updates of block `m`), for `s = 2` `[[P_top, Aₘ,ₘ₊₁], [Aₘ₊₁,ₘ, P_bot]]`. So the
//! factorisation and both substitutions are chains of `N/2` dependent blocks, not `N`.
//!
//! Without pivoting the factorisation is backward stable only while the pivot blocks stay
//! regular and the multipliers small (block diagonally dominant systems, such as `M + h·C + h²·K`
//! with a mass-dominated diagonal, have `‖Lₖ‖ < 1`). Every factorisation checks both, after the
//! loop (branch-free on the way):
//!
//! - **pivot**: `|det Pₖ| ≥ 1e-10·∏ᵢ ‖row i of Pₖ‖₂` (Hadamard's bound `|det P| ≤ ∏ ‖rowᵢ‖`
//!   makes the ratio scale-free; below `1e-10` the block is numerically singular for this
//!   purpose, its condition number above about `1e10`);
//! - **growth**: `maxₖ maxᵢⱼ |Lₖ|ᵢⱼ ≤ 1e4` (both chains' multipliers) (the rounding error of LU without pivoting grows
//!   with `‖L‖·‖U‖/‖A‖`; at `1e4` it stays near `1e-12` relative).
//!
//! The separator passes the same pivot check on its `3s×3s` determinant. A failed check is an error, and `auto` then switches to sparse LU with partial pivoting for
//! the rest of the run ([`CholeskyOrLu`](super::CholeskyOrLu)).

use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::pair::{build, Lane, Pair};
use crate::linalg::sparse::CscMatrix;
use nalgebra::{linalg::LU, Matrix6, Vector6, U6};

const NAME: &str = "block-tridiagonal-lu";

/// Smallest `|det P| / ∏ ‖rowᵢ(P)‖₂` of a pivot block (see the module docs).
pub const PIVOT_RATIO_MIN: f64 = 1e-10;
/// Largest multiplier `|Lₖ|ᵢⱼ` (see the module docs).
pub const MULTIPLIER_MAX: f64 = 1e4;

/// Values stored per block row `k`: `Aₖₖ`, then `Bₖ = Aₖ,ₖ₋₁`, then `Cₖ = Aₖ₋₁,ₖ`, each 3×3
/// column-major (`B₀` and `C₀` unused, zero).
const ROW: usize = 27;
const SUB: usize = 9;
const SUP: usize = 18;
/// Factor values per chain step (pairs: lane 0 the top chain's block `k`, lane 1 the bottom
/// chain's block `N−1−k`): `P⁻¹`, the multiplier `L = B·P⁻¹` of the next block toward the
/// separator (`B` the next block's coupling to this one) and the coupling `C` of this block to
/// the next (the back substitution is `x = P⁻¹·(z − C·x_next)`: no `U = P⁻¹·C` is formed).
const STEP: usize = 27;

/// Whether the whole pattern of `a` is block tridiagonal with 3×3 blocks.
pub fn fits(a: &CscMatrix) -> bool {
    a.n > 0
        && a.n.is_multiple_of(3)
        && (0..a.n).all(|j| (a.col_ptr[j]..a.col_ptr[j + 1]).all(|k| (a.row_idx[k] / 3).abs_diff(j / 3) <= 1))
}

/// Block-tridiagonal LU; `analyze` checks the pattern and allocates everything.
#[derive(Debug, Clone, Default)]
pub struct BlockTridiagonalLu {
    n: usize,
    /// Block rows `N = n/3`.
    blocks: usize,
    /// Chain steps `m` per lane.
    m: usize,
    /// `ROW` values per block row (the assembly writes here).
    values: Vec<f64>,
    /// Index in `values` of every entry of the analysed pattern.
    slots: Vec<usize>,
    /// `STEP` pairs per chain step.
    factor: Vec<Pair>,
    /// The separator's LU (`s = 1` padded with the identity to 6×6).
    sep: Option<LU<f64, U6, U6>>,
    factored: bool,
}

type M3 = [f64; 9];

/// `m·n`, both column-major.
#[inline(always)]
fn mul<T: Lane>(m: &[T; 9], n: &[T; 9]) -> [T; 9] {
    build(|e| {
        let (r, c) = (e % 3, e / 3);
        m[r] * n[3 * c] + m[r + 3] * n[3 * c + 1] + m[r + 6] * n[3 * c + 2]
    })
}

/// `m·x`, `m` column-major.
#[inline(always)]
fn mul_vec<T: Lane>(m: &[T], x: &[T; 3]) -> [T; 3] {
    build(|r| m[r] * x[0] + m[r + 3] * x[1] + m[r + 6] * x[2])
}

/// The adjugate (column-major) and the determinant of `p` (column-major).
#[inline(always)]
fn adjugate<T: Lane>(p: &[T; 9]) -> ([T; 9], T) {
    let at = |r: usize, c: usize| p[r + 3 * c];
    // adj(P)ᵢⱼ = cofactor(j, i)
    let cof = |r: usize, c: usize| {
        let (r0, r1) = ((r + 1) % 3, (r + 2) % 3);
        let (c0, c1) = ((c + 1) % 3, (c + 2) % 3);
        at(r0, c0) * at(r1, c1) - at(r0, c1) * at(r1, c0)
    };
    let adj: [T; 9] = build(|e| cof(e / 3, e % 3));
    let det = at(0, 0) * adj[0] + at(0, 1) * adj[1] + at(0, 2) * adj[2];
    (adj, det)
}

/// `det² > PIVOT_RATIO_MIN²·∏ ‖rowᵢ‖²` over the rows of `p` (`k×k`, column-major) and both
/// finite: the pivot check, squared so that it needs no square root; false for NaN and for a
/// zero block.
#[inline(always)]
fn pivot_ok(p: &[f64], k: usize, det: f64) -> bool {
    let bound: f64 = (0..k).map(|r| (0..k).map(|c| p[r + k * c] * p[r + k * c]).sum::<f64>()).product();
    det * det > PIVOT_RATIO_MIN * PIVOT_RATIO_MIN * bound && det.is_finite() && bound.is_finite()
}

/// Lane `l` of a 3×3 block of pairs.
#[inline(always)]
fn lane(p: &[Pair; 9], l: usize) -> M3 {
    std::array::from_fn(|e| p[e].0[l])
}

impl BlockTridiagonalLu {
    fn failed(&self, reason: String) -> PbmError {
        PbmError::LinearSolveFailed { solver: NAME, reason }
    }

    /// 3×3 block at `off` of block row `k`'s values.
    #[inline(always)]
    fn block(&self, k: usize, off: usize) -> M3 {
        self.values[k * ROW + off..k * ROW + off + 9].try_into().expect("3×3")
    }

    /// Chain step `k`'s couplings on both lanes: `(B, C, A_next)` with `B` the next block's
    /// coupling to this one and `C` this one's to the next: `(Aₖ₊₁,ₖ, Aₖ,ₖ₊₁, Aₖ₊₁,ₖ₊₁)` on
    /// the top chain, `(Aⱼ₋₁,ⱼ, Aⱼ,ⱼ₋₁, Aⱼ₋₁,ⱼ₋₁)` with `j = N−1−k` on the bottom one.
    #[inline(always)]
    fn couplings(&self, k: usize) -> ([Pair; 9], [Pair; 9], [Pair; 9]) {
        let j = self.blocks - 1 - k;
        let v = &self.values;
        let (top, bot) = ((k + 1) * ROW, j * ROW);
        let next_bot = (j - 1) * ROW;
        (
            build(|e| Pair([v[top + SUB + e], v[bot + SUP + e]])),
            build(|e| Pair([v[top + SUP + e], v[bot + SUB + e]])),
            build(|e| Pair([v[top + e], v[next_bot + e]])),
        )
    }

    /// One step of both chains from their pivot blocks `p`: stores `P⁻¹`, `L`, `U` of step
    /// `k` and returns the next pivot blocks, the determinants of `p` and the largest `|L|`.
    #[inline(always)]
    fn eliminate(&mut self, k: usize, p: &[Pair; 9]) -> ([Pair; 9], Pair, f64) {
        let (b, c, a_next) = self.couplings(k);
        let (adj, det) = adjugate(p);
        let inv = det.recip();
        // g = B·adj(P), t = g·C: independent of the division; P' = A' − t/det
        let g = mul(&b, &adj);
        let t = mul(&g, &c);
        let next: [Pair; 9] = build(|e| a_next[e] - t[e] * inv);
        let f = &mut self.factor[k * STEP..(k + 1) * STEP];
        let mut l_max = Pair::ZERO;
        for e in 0..9 {
            f[e] = adj[e] * inv;
            f[9 + e] = g[e] * inv;
            f[18 + e] = c[e];
            let a = f[9 + e];
            l_max = Pair([l_max.0[0].max(a.0[0].abs()), l_max.0[1].max(a.0[1].abs())]);
        }
        (next, det, l_max.0[0].max(l_max.0[1]))
    }

    /// Block row of lane `l` at chain step `k`.
    fn row_of(&self, lane: usize, k: usize) -> usize {
        if lane == 0 {
            k
        } else {
            self.blocks - 1 - k
        }
    }

    fn singular(&self, what: String, det: f64) -> PbmError {
        self.failed(format!(
            "{what} is numerically singular: det = {det:.3e}, below {PIVOT_RATIO_MIN:.0e} of its rows' norms' product"
        ))
    }

    /// The pivot blocks after `m` steps and the separator matrix (6×6, column-major) with its size `3s`.
    fn separator(&self, p: &[Pair; 9]) -> ([f64; 36], usize) {
        let (nb, m) = (self.blocks, self.m);
        let s = nb - 2 * m;
        let mut sep = [0.0f64; 36];
        let (top, bot) = (lane(p, 0), lane(p, 1));
        if s == 1 {
            let a = self.block(m, 0);
            for c in 0..3 {
                for r in 0..3 {
                    sep[r + 6 * c] = top[r + 3 * c] + bot[r + 3 * c] - a[r + 3 * c];
                }
                sep[3 + c + 6 * (3 + c)] = 1.0;
            }
        } else {
            let (sub, sup) = (self.block(m + 1, SUB), self.block(m + 1, SUP));
            for c in 0..3 {
                for r in 0..3 {
                    sep[r + 6 * c] = top[r + 3 * c];
                    sep[3 + r + 6 * (3 + c)] = bot[r + 3 * c];
                    sep[r + 6 * (3 + c)] = sup[r + 3 * c];
                    sep[3 + r + 6 * c] = sub[r + 3 * c];
                }
            }
        }
        (sep, 3 * s)
    }

    /// The error for the first pivot block or multiplier (in chain order) that fails its check.
    fn locate_failure(&mut self) -> PbmError {
        let nb = self.blocks;
        let mut p: [Pair; 9] = build(|e| Pair([self.values[e], self.values[(nb - 1) * ROW + e]]));
        for k in 0..self.m {
            let (next, det, _) = self.eliminate(k, &p);
            for l in 0..2 {
                let row = self.row_of(l, k);
                if !pivot_ok(&lane(&p, l), 3, det.0[l]) {
                    return self.singular(format!("pivot block {row} (rows {}..{})", 3 * row, 3 * row + 3), det.0[l]);
                }
                let f = &self.factor[k * STEP..(k + 1) * STEP];
                let l_max = f[9..18].iter().fold(0.0f64, |m, x| m.max(x.0[l].abs()));
                if !(l_max <= MULTIPLIER_MAX) {
                    return self.failed(format!(
                        "multiplier growth without pivoting: |L| = {l_max:.3e} > {MULTIPLIER_MAX:.0e} at block row {row} (rows {}..{})",
                        3 * row,
                        3 * row + 3
                    ));
                }
            }
            p = next;
        }
        let (sep, k) = self.separator(&p);
        let det = Matrix6::from_column_slice(&sep).determinant();
        let first = self.m;
        self.singular(
            format!("the separator, block rows {first}..{} (rows {}..{})", first + k / 3, 3 * first, 3 * first + k),
            det,
        )
    }

    fn factor_values(&mut self) -> Result<()> {
        self.factored = false;
        if self.blocks == 0 {
            return Err(super::not_analyzed(NAME));
        }
        let nb = self.blocks;
        let mut p: [Pair; 9] = build(|e| Pair([self.values[e], self.values[(nb - 1) * ROW + e]]));
        let (mut ok, mut l_max) = (true, 0.0f64);
        for k in 0..self.m {
            let (next, det, lm) = self.eliminate(k, &p);
            ok &= pivot_ok(&lane(&p, 0), 3, det.0[0]) & pivot_ok(&lane(&p, 1), 3, det.0[1]);
            l_max = l_max.max(lm);
            p = next;
        }
        // (NaN multipliers fail here too)
        if !ok || !(l_max <= MULTIPLIER_MAX) {
            return Err(self.locate_failure());
        }
        let (sep, _) = self.separator(&p);
        let lu = Matrix6::from_column_slice(&sep).lu();
        // the pivot check on the separator's rows (the identity padding leaves the ratio as is)
        let det = lu.determinant();
        if !pivot_ok(&sep, 6, det) {
            return Err(self.locate_failure());
        }
        self.sep = Some(lu);
        self.factored = true;
        Ok(())
    }
}

impl LinearSolver for BlockTridiagonalLu {
    fn name(&self) -> &'static str {
        NAME
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        if !fits(a) {
            return Err(PbmError::InvalidSetting {
                what: "the system matrix for --solver block-tridiagonal-lu",
                requirement:
                    "3×3 blocks each coupled only to its two neighbours (a chain); pass --solver auto or sparse-lu",
                value: format!("{} unknowns in another pattern", a.n),
            });
        }
        let nb = a.n / 3;
        let m = (nb - 1) / 2;
        *self = BlockTridiagonalLu { n: a.n, blocks: nb, m, ..BlockTridiagonalLu::default() };
        self.values = vec![0.0; nb * ROW];
        self.factor = vec![Pair::ZERO; m * STEP];
        self.slots = super::pattern_slots(a, |i, j| {
            let (bi, bj, e) = (i / 3, j / 3, i % 3 + 3 * (j % 3));
            Some(match bi as isize - bj as isize {
                0 => bi * ROW + e,
                1 => bi * ROW + SUB + e,
                _ => bj * ROW + SUP + e,
            })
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
        let (nb, m) = (self.blocks, self.m);
        let load = |k: usize| -> [Pair; 3] { build(|r| Pair([rhs[3 * k + r], rhs[3 * (nb - 1 - k) + r]])) };
        let store = |x: &mut [f64], k: usize, z: &[Pair; 3]| {
            for r in 0..3 {
                x[3 * k + r] = z[r].0[0];
                x[3 * (nb - 1 - k) + r] = z[r].0[1];
            }
        };
        // forward, toward the separator: z_next = b_next − L·z (z kept in x)
        let mut pending = load(0);
        for k in 0..m {
            let l = &self.factor[k * STEP + 9..k * STEP + 18];
            let z = pending;
            let next = load(k + 1);
            let lz = mul_vec(l, &z);
            pending = build(|r| next[r] - lz[r]);
            store(x, k, &z);
        }
        // separator
        let s = nb - 2 * m;
        let mut b6 = Vector6::zeros();
        for r in 0..3 {
            if s == 1 {
                b6[r] = pending[r].0[0] + pending[r].0[1] - rhs[3 * m + r];
            } else {
                b6[r] = pending[r].0[0];
                b6[3 + r] = pending[r].0[1];
            }
        }
        let lu = self.sep.as_ref().ok_or_else(|| super::not_analyzed(NAME))?;
        if !lu.solve_mut(&mut b6) {
            return Err(self.failed("the separator is singular".into()));
        }
        x[3 * m..3 * m + 3 * s].copy_from_slice(&b6.as_slice()[..3 * s]);
        // backward, away from it: x = P⁻¹·(z − C·x_next)
        let last = nb - 1 - m;
        let mut after: [Pair; 3] = build(|r| Pair([x[3 * m + r], x[3 * last + r]]));
        for k in (0..m).rev() {
            let f = &self.factor[k * STEP..(k + 1) * STEP];
            let zk: [Pair; 3] = build(|r| Pair([x[3 * k + r], x[3 * (nb - 1 - k) + r]]));
            let cx = mul_vec(&f[18..], &after);
            let d: [Pair; 3] = build(|r| zk[r] - cx[r]);
            after = mul_vec(&f[..9], &d);
            store(x, k, &after);
        }
        Ok(SolveInfo { iterations: 0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::solvers::dense_lu::DenseLu;

    /// A non-symmetric block-tridiagonal matrix of `blocks` 3×3 blocks with dominant diagonal
    /// `diag`, every entry different (the upper blocks are not the lower ones transposed).
    fn matrix(blocks: usize, diag: f64) -> CscMatrix {
        let n = 3 * blocks;
        let entries: Vec<(usize, usize)> =
            (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).filter(|&(i, j)| (i / 3).abs_diff(j / 3) <= 1).collect();
        let mut a = CscMatrix::from_pattern(n, &entries);
        for j in 0..n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                let i = a.row_idx[k];
                let s = ((i + 2 * j) as f64 * 0.7).sin() + 0.3 * ((i * j) as f64 * 0.13).cos();
                a.values[k] = if i == j { diag + s } else { (0.4 * s - 0.6) / (1.0 + (i as f64 - j as f64).abs()) };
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
    fn agrees_with_dense_lu_on_non_symmetric_block_tridiagonal_matrices() {
        // κ < 20 here: the two factorisations agree to κ·n·ε ≈ 1e-12 relative to the solution
        for blocks in [1, 2, 3, 4, 5, 6, 17, 40] {
            let a = matrix(blocks, 9.0);
            assert!(a.asymmetry() > 1e-3, "the test matrix must not be symmetric: {:e}", a.asymmetry());
            let b: Vec<f64> = (0..a.n).map(|i| (i as f64 * 0.37).sin() + 0.5).collect();
            let x = solve(&mut BlockTridiagonalLu::default(), &a, &b);
            let xe = solve(&mut DenseLu::default(), &a, &b);
            let scale = xe.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for i in 0..a.n {
                assert!((x[i] - xe[i]).abs() < 1e-12 * scale, "N = {blocks}, unknown {i}: {} vs {}", x[i], xe[i]);
            }
        }
    }

    #[test]
    fn equals_dense_lu_on_damped_chains_to_round_off() {
        use crate::model::assembly::Assembly;
        use crate::physics::models;
        // M − h·∂F/∂ẏ − h²·∂F/∂y of a moving damped chain, from soft (h²k/m = 1e-3) to stiff
        // (h²k/m = 1e3: the mass no longer dominates); κ ≤ 4e6 there, so the two LUs agree to
        // κ·ε ≈ 1e-9 relative to the solution at worst, 1e-12 on the soft systems
        for (k, h, c, tol) in [(100.0, 1e-3, 0.1, 1e-12), (100.0, 1e-2, 1.0, 1e-12), (1e5, 1e-1, 10.0, 1e-9)] {
            let p = [("n", "40".to_string()), ("k", format!("{k}")), ("c", format!("{c}"))];
            let model = models::build("chain", &p.map(|(a, b)| (a.to_string(), b))).unwrap();
            assert!(!model.symmetric());
            let n = model.ndof();
            let y: Vec<f64> = model.y0.iter().enumerate().map(|(i, &y)| y + 0.02 * (i as f64 * 0.7).sin()).collect();
            let v: Vec<f64> = (0..n).map(|i| (i as f64 * 0.31).cos()).collect();
            let mut asm = Assembly::new(&model);
            asm.eval_mass(&model, &y);
            asm.eval_jacobians(&model, &y, &v, 0.0);
            asm.assemble(1.0, h, h * h);
            let a = asm.system.clone();
            assert!(a.asymmetry() > 0.0 && fits(&a));
            let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin() + 0.5).collect();
            let x = solve(&mut BlockTridiagonalLu::default(), &a, &b);
            let xe = solve(&mut DenseLu::default(), &a, &b);
            let scale = xe.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let err = x.iter().zip(&xe).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
            assert!(err <= tol * scale, "k = {k}, h = {h}: {err:e} against {scale:e}");
        }
    }

    #[test]
    fn a_singular_pivot_block_is_an_error_naming_its_rows() {
        // zero the leading block: P₀ singular
        let mut a = matrix(5, 9.0);
        for j in 0..3 {
            for i in 0..3 {
                let k = a.index_of(i, j).unwrap();
                a.values[k] = 0.0;
            }
        }
        let mut s = BlockTridiagonalLu::default();
        s.analyze(&a).unwrap();
        let err = s.factor(&a).unwrap_err().to_string();
        assert!(err.contains("pivot block 0 (rows 0..3)"), "{err}");
        let b = vec![1.0; a.n];
        assert!(s.solve(&a, &b, &mut b.clone()).is_err(), "solve after a failed factor must fail");
    }

    #[test]
    fn large_multipliers_are_refused_though_the_pivots_are_regular() {
        // a weak diagonal block 0 and a strong coupling below it: L₁ = B₁·P₀⁻¹ ≈ 1e5
        let mut a = matrix(4, 9.0);
        for i in 0..3 {
            let k = a.index_of(i, i).unwrap();
            a.values[k] = 1e-3;
            for j in 0..3 {
                if i != j {
                    let k = a.index_of(i, j).unwrap();
                    a.values[k] = 0.0;
                }
            }
            let k = a.index_of(3 + i, i).unwrap();
            a.values[k] = 100.0;
        }
        let mut s = BlockTridiagonalLu::default();
        s.analyze(&a).unwrap();
        let err = s.factor(&a).unwrap_err().to_string();
        assert!(err.contains("multiplier growth"), "{err}");
    }

    #[test]
    fn a_pattern_that_is_not_block_tridiagonal_is_refused() {
        let a = matrix(5, 9.0);
        assert!(fits(&a));
        let mut entries: Vec<(usize, usize)> = (0..a.n)
            .flat_map(|j| (a.col_ptr[j]..a.col_ptr[j + 1]).map(move |k| (k, j)))
            .map(|(k, j)| (a.row_idx[k], j))
            .collect();
        // one entry above the band only: the symmetric check would not see it
        entries.push((1, 7));
        let wide = CscMatrix::from_pattern(a.n, &entries);
        assert!(!fits(&wide));
        assert!(BlockTridiagonalLu::default().analyze(&wide).is_err());
    }
}
