//! Banded Cholesky `A = L·Lᵀ` in the natural ordering, for symmetric positive definite matrices
//! of small bandwidth `b` (a chain of particles has `b = 5`): `O(n·b²)` work, no fill outside the
//! band, contiguous row storage. Golub & Van Loan, *Matrix Computations* (4th ed.), §4.3.5.

use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::sparse::CscMatrix;

/// Banded Cholesky; `analyze` measures the bandwidth and allocates the band.
///
/// Right-looking (outer-product) form over column-major band storage: column `j` holds
/// `L[j ..= j+b, j]` at `band[j·(b+1) ..]`. Eliminating a column is a short `sqrt`, a scaling and
/// a `b×b` triangle of independent updates, so the work pipelines instead of waiting on the long
/// dot-product chains of the row-wise form (factorisation 117 → 72 µs on the 3,000-dof chain).
#[derive(Debug, Clone, Default)]
pub struct BandedCholesky {
    n: usize,
    b: usize,
    /// Column `j` holds `L[j + p, j]` at `band[j·(b+1) + p]`, `p = 0..=b` (zero past row `n`).
    band: Vec<f64>,
    /// `1/L_jj` (multiplying is much cheaper than dividing in the inner loops).
    inv_diag: Vec<f64>,
    /// `(CSC slot, band index)` of every lower-triangle entry.
    map: Vec<(usize, usize)>,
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

impl LinearSolver for BandedCholesky {
    fn name(&self) -> &'static str {
        "banded-cholesky"
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        self.n = a.n;
        self.b = bandwidth(a);
        let w = self.b + 1;
        // one spare column of padding so the trailing updates never index past the end
        self.band = vec![0.0; (a.n + 1) * w + w];
        self.inv_diag = vec![0.0; a.n];
        self.map.clear();
        for j in 0..a.n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                let i = a.row_idx[k];
                if i >= j {
                    self.map.push((k, j * w + (i - j)));
                }
            }
        }
        Ok(())
    }

    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        let (n, b, w) = (self.n, self.b, self.b + 1);
        let band = &mut self.band;
        band.iter_mut().for_each(|x| *x = 0.0);
        for &(slot, at) in &self.map {
            band[at] += a.values[slot];
        }
        for j in 0..n {
            let d = band[j * w];
            if !(d > 0.0 && d.is_finite()) {
                return Err(PbmError::LinearSolveFailed {
                    solver: "banded-cholesky",
                    reason: format!("matrix is not positive definite (pivot {d:.3e} at row {j})"),
                });
            }
            let ljj = d.sqrt();
            let inv = 1.0 / ljj;
            band[j * w] = ljj;
            self.inv_diag[j] = inv;
            let rows = b.min(n - 1 - j); // entries below the diagonal in column j
            let (col, rest) = band[j * w..].split_at_mut(w);
            for l in &mut col[1..=rows] {
                *l *= inv;
            }
            // trailing update: A[j+p, j+q] −= L[j+p, j]·L[j+q, j] for 1 ≤ q ≤ p ≤ rows,
            // where A[j+p, j+q] sits in column j+q at offset p−q
            for q in 1..=rows {
                let lq = col[q];
                let target = &mut rest[(q - 1) * w..(q - 1) * w + (rows - q + 1)];
                for (t, &lp) in target.iter_mut().zip(&col[q..=rows]) {
                    *t -= lp * lq;
                }
            }
        }
        Ok(())
    }

    fn solve(&mut self, _a: &CscMatrix, rhs: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        let (n, b, w) = (self.n, self.b, self.b + 1);
        x.copy_from_slice(rhs);
        // L·z = rhs, by columns
        for j in 0..n {
            let xj = x[j] * self.inv_diag[j];
            x[j] = xj;
            let rows = b.min(n - 1 - j);
            for (xi, l) in x[j + 1..=j + rows].iter_mut().zip(&self.band[j * w + 1..=j * w + rows]) {
                *xi -= l * xj;
            }
        }
        // Lᵀ·x = z, by rows of Lᵀ (columns of L)
        for j in (0..n).rev() {
            let rows = b.min(n - 1 - j);
            if rows == 0 {
                x[j] *= self.inv_diag[j];
                continue;
            }
            let col = &self.band[j * w + 1..=j * w + rows];
            let (head, tail) = x[j + 1..=j + rows].split_at(1);
            // the terms of x[j+2..] first: only the x[j+1] term waits on the previous row
            let far: f64 = tail.iter().zip(&col[1..]).map(|(p, q)| p * q).sum();
            x[j] = (x[j] - far - col[0] * head[0]) * self.inv_diag[j];
        }
        Ok(SolveInfo { iterations: 0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Block-tridiagonal SPD matrix like a chain's `M + h²K` (3×3 blocks), plus a wide entry.
    fn chain_like(nb: usize) -> CscMatrix {
        let n = 3 * nb;
        let mut entries = Vec::new();
        for i in 0..n {
            for j in i.saturating_sub(5)..(i + 6).min(n) {
                entries.push((i, j));
            }
        }
        let mut a = CscMatrix::from_pattern(n, &entries);
        for j in 0..n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                let i = a.row_idx[k];
                a.values[k] = if i == j { 12.0 } else { -1.0 / (1.0 + (i as f64 - j as f64).abs()) };
            }
        }
        a
    }

    #[test]
    fn solves_a_chain_like_system_to_round_off() {
        let a = chain_like(40);
        let mut s = BandedCholesky::default();
        s.analyze(&a).unwrap();
        assert_eq!(s.b, 5);
        s.factor(&a).unwrap();
        let xe: Vec<f64> = (0..a.n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut b = vec![0.0; a.n];
        a.mul_vec(&xe, &mut b);
        let mut x = vec![0.0; a.n];
        s.solve(&a, &b, &mut x).unwrap();
        // diagonally dominant (κ < 10): error ≲ κ·n·ε
        let err = x.iter().zip(&xe).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(err < 1e-12, "{err:e}");
    }

    #[test]
    fn an_indefinite_matrix_is_an_error() {
        let mut a = chain_like(5);
        let d = a.diag_idx[7];
        a.values[d] = -3.0;
        let mut s = BandedCholesky::default();
        s.analyze(&a).unwrap();
        assert!(s.factor(&a).is_err());
    }
}
