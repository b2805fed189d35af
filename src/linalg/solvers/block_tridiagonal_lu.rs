//! Block-tridiagonal LU without pivoting across blocks for general (non-symmetric) matrices of
//! 3×3 blocks, each coupled only to its two neighbours: a chain of particles whose springs are
//! damped along their axis (the exact damping Jacobian is not symmetric).
//!
//! ```text
//! A = L·U:  P₀ = A₀₀,   Lₖ = Bₖ·Pₖ₋₁⁻¹,   Pₖ = Aₖₖ − Lₖ·Cₖ      (Bₖ = Aₖ,ₖ₋₁, Cₖ = Aₖ₋₁,ₖ)
//! solve:  zₖ = bₖ − Lₖ·zₖ₋₁,   xₖ = Pₖ⁻¹·zₖ − Uₖ·xₖ₊₁            (Uₖ = Pₖ⁻¹·Cₖ₊₁)
//! ```
//!
//! (Golub & Van Loan, *Matrix Computations*, 4th ed., §4.5.1, block tridiagonal LU.) Each pivot
//! block is inverted as `adj(P)/det(P)`, so the division runs beside the products
//! `Bₖ₊₁·adj(Pₖ)·Cₖ₊₁`, as in the symmetric [`block_tridiagonal`](super::block_tridiagonal).
//!
//! Without pivoting the factorisation is backward stable only while the pivot blocks stay
//! regular and the multipliers small (block diagonally dominant systems, such as `M + h·C + h²·K`
//! with a mass-dominated diagonal, have `‖Lₖ‖ < 1`). Every factorisation checks both, after the
//! loop (branch-free on the way):
//!
//! - **pivot**: `|det Pₖ| ≥ 1e-10·∏ᵢ ‖row i of Pₖ‖₂` (Hadamard's bound `|det P| ≤ ∏ ‖rowᵢ‖`
//!   makes the ratio scale-free; below `1e-10` the block is numerically singular for this
//!   purpose, its condition number above about `1e10`);
//! - **growth**: `maxₖ maxᵢⱼ |Lₖ|ᵢⱼ ≤ 1e4` (the rounding error of LU without pivoting grows
//!   with `‖L‖·‖U‖/‖A‖`; at `1e4` it stays near `1e-12` relative).
//!
//! A failed check is an error, and `auto` then switches to sparse LU with partial pivoting for
//! the rest of the run ([`CholeskyOrLu`](super::CholeskyOrLu)).

use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::pair::build;
use crate::linalg::sparse::CscMatrix;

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
/// Factor values per block row: `Pₖ⁻¹`, `Lₖ` (zero for `k = 0`) and `Uₖ` (zero for the last).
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
    /// `ROW` values per block row (the assembly writes here).
    values: Vec<f64>,
    /// Index in `values` of every entry of the analysed pattern.
    slots: Vec<usize>,
    /// `STEP` values per block row.
    factor: Vec<f64>,
    factored: bool,
}

type M3 = [f64; 9];

/// `m·n`, both column-major.
#[inline(always)]
fn mul(m: &[f64], n: &[f64]) -> M3 {
    build(|e| {
        let (r, c) = (e % 3, e / 3);
        m[r] * n[3 * c] + m[r + 3] * n[3 * c + 1] + m[r + 6] * n[3 * c + 2]
    })
}

/// `m·x`, `m` column-major.
#[inline(always)]
fn mul_vec(m: &[f64], x: &[f64; 3]) -> [f64; 3] {
    build(|r| m[r] * x[0] + m[r + 3] * x[1] + m[r + 6] * x[2])
}

/// The adjugate (column-major) and the determinant of `p` (column-major).
#[inline(always)]
fn adjugate(p: &M3) -> (M3, f64) {
    let at = |r: usize, c: usize| p[r + 3 * c];
    // adj(P)ᵢⱼ = cofactor(j, i)
    let cof = |r: usize, c: usize| {
        let (r0, r1) = ((r + 1) % 3, (r + 2) % 3);
        let (c0, c1) = ((c + 1) % 3, (c + 2) % 3);
        at(r0, c0) * at(r1, c1) - at(r0, c1) * at(r1, c0)
    };
    let adj: M3 = build(|e| cof(e / 3, e % 3));
    let det = at(0, 0) * adj[0] + at(0, 1) * adj[1] + at(0, 2) * adj[2];
    (adj, det)
}

/// `det² > PIVOT_RATIO_MIN²·∏ ‖rowᵢ‖²` and both finite (the pivot check, squared so that it
/// needs no square root; false for NaN and for a zero block).
#[inline(always)]
fn pivot_ok(p: &M3, det: f64) -> bool {
    let row = |r: usize| p[r] * p[r] + p[r + 3] * p[r + 3] + p[r + 6] * p[r + 6];
    let bound = row(0) * row(1) * row(2);
    det * det > PIVOT_RATIO_MIN * PIVOT_RATIO_MIN * bound && det.is_finite() && bound.is_finite()
}

impl BlockTridiagonalLu {
    fn failed(&self, reason: String) -> PbmError {
        PbmError::LinearSolveFailed { solver: NAME, reason }
    }

    /// The error for the first pivot block or multiplier that fails its check.
    fn locate_failure(&self) -> PbmError {
        for k in 0..self.blocks {
            let f = &self.factor[k * STEP..(k + 1) * STEP];
            let l_max = f[9..18].iter().fold(0.0f64, |m, x| m.max(x.abs()));
            if !(l_max <= MULTIPLIER_MAX) {
                return self.failed(format!(
                    "multiplier growth without pivoting: |L| = {l_max:.3e} > {MULTIPLIER_MAX:.0e} at block row {k} (rows {}..{})",
                    3 * k,
                    3 * k + 3
                ));
            }
            let p = self.pivot(k);
            let (_, det) = adjugate(&p);
            if !pivot_ok(&p, det) {
                return self.failed(format!(
                    "pivot block {k} (rows {}..{}) is numerically singular: det = {det:.3e}, below {PIVOT_RATIO_MIN:.0e} of its rows' norms' product",
                    3 * k,
                    3 * k + 3
                ));
            }
        }
        self.failed("a pivot block or multiplier failed its check".into())
    }

    /// Pivot block `Pₖ` rebuilt from the stored factor: `Aₖₖ − Lₖ·Cₖ` (for error reports only).
    fn pivot(&self, k: usize) -> M3 {
        let v = &self.values[k * ROW..(k + 1) * ROW];
        let a: M3 = v[..9].try_into().expect("3×3");
        if k == 0 {
            return a;
        }
        let lc = mul(&self.factor[k * STEP + 9..k * STEP + 18], &v[SUP..SUP + 9]);
        build(|e| a[e] - lc[e])
    }

    fn factor_values(&mut self) -> Result<()> {
        self.factored = false;
        if self.blocks == 0 {
            return Err(super::not_analyzed(NAME));
        }
        let nb = self.blocks;
        let v = &self.values;
        let mut p: M3 = v[..9].try_into().expect("3×3");
        let (mut ok, mut l_max) = (true, 0.0f64);
        for k in 0..nb {
            let (adj, det) = adjugate(&p);
            ok &= pivot_ok(&p, det);
            let inv = 1.0 / det;
            let (f, rest) = self.factor[k * STEP..].split_at_mut(STEP);
            for (o, &x) in f[..9].iter_mut().zip(&adj) {
                *o = x * inv;
            }
            if k + 1 == nb {
                f[18..].fill(0.0);
                break;
            }
            let next = &v[(k + 1) * ROW..(k + 2) * ROW];
            let (b, c) = (&next[SUB..SUB + 9], &next[SUP..SUP + 9]);
            // g = B·adj(P), t = g·C: independent of the division; P' = A' − t/det
            let g = mul(b, &adj);
            let t = mul(&g, c);
            let ac = mul(&adj, c);
            p = build(|e| next[e] - t[e] * inv);
            let l = &mut rest[9..18];
            for (o, &x) in l.iter_mut().zip(&g) {
                *o = x * inv;
                l_max = l_max.max(o.abs());
            }
            for (o, &x) in f[18..].iter_mut().zip(&ac) {
                *o = x * inv;
            }
        }
        // (NaN multipliers fail here too)
        if !ok || !(l_max <= MULTIPLIER_MAX) {
            return Err(self.locate_failure());
        }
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
        *self = BlockTridiagonalLu { n: a.n, blocks: nb, ..BlockTridiagonalLu::default() };
        self.values = vec![0.0; nb * ROW];
        self.factor = vec![0.0; nb * STEP];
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
        let nb = self.blocks;
        // forward: z_k = b_k − L_k·z_{k−1}, kept in x
        let mut z = [rhs[0], rhs[1], rhs[2]];
        x[..3].copy_from_slice(&z);
        for k in 1..nb {
            let l = &self.factor[k * STEP + 9..k * STEP + 18];
            let lz = mul_vec(l, &z);
            z = build(|r| rhs[3 * k + r] - lz[r]);
            x[3 * k..3 * k + 3].copy_from_slice(&z);
        }
        // backward: x_k = P_k⁻¹·z_k − U_k·x_{k+1}
        let mut after = [0.0f64; 3];
        for k in (0..nb).rev() {
            let f = &self.factor[k * STEP..(k + 1) * STEP];
            let zk = [x[3 * k], x[3 * k + 1], x[3 * k + 2]];
            let pz = mul_vec(&f[..9], &zk);
            let ux = mul_vec(&f[18..], &after);
            after = build(|r| pz[r] - ux[r]);
            x[3 * k..3 * k + 3].copy_from_slice(&after);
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
        for blocks in [1, 2, 3, 4, 17, 40] {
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
