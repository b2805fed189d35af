//! Banded Cholesky `A = L·Lᵀ` in the natural ordering, for symmetric positive definite matrices
//! of small bandwidth `b` (a chain of particles has `b = 5`): `O(n·b²)` work, no fill outside the
//! band, contiguous row storage. Golub & Van Loan, *Matrix Computations* (4th ed.), §4.3.5.

use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::sparse::CscMatrix;

/// Banded Cholesky; `analyze` measures the bandwidth and allocates the band.
#[derive(Debug, Clone, Default)]
pub struct BandedCholesky {
    n: usize,
    b: usize,
    /// Row `i` holds `L[i, i−b ..= i]` at `band[i·(b+1) ..]` (entries before column 0 unused).
    band: Vec<f64>,
    /// `1/L_ii` (multiplying is much cheaper than dividing in the inner loops).
    inv_diag: Vec<f64>,
    /// For each lower-triangle CSC slot, its index in `band` (`usize::MAX` for upper slots).
    map: Vec<usize>,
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
        self.band = vec![0.0; a.n * w];
        self.inv_diag = vec![0.0; a.n];
        self.map = vec![usize::MAX; a.nnz()];
        for j in 0..a.n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                let i = a.row_idx[k];
                if i >= j {
                    self.map[k] = i * w + (j + self.b - i);
                }
            }
        }
        Ok(())
    }

    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        let (n, b, w) = (self.n, self.b, self.b + 1);
        self.band.iter_mut().for_each(|x| *x = 0.0);
        for (&slot, &v) in self.map.iter().zip(&a.values) {
            if slot != usize::MAX {
                self.band[slot] += v;
            }
        }
        for i in 0..n {
            let first = i.saturating_sub(b);
            for j in first..=i {
                // s = A_ij − Σ_{k=max(first, j−b)}^{j−1} L_ik·L_jk, both rows contiguous in k
                let k0 = first.max(j.saturating_sub(b));
                let ri = i * w + b - i; // band index of L[i, k] is ri + k
                let rj = j * w + b - j;
                let li = &self.band[ri + k0..ri + j];
                let lj = &self.band[rj + k0..rj + j];
                let s = self.band[ri + j] - li.iter().zip(lj).map(|(p, q)| p * q).sum::<f64>();
                if j < i {
                    self.band[ri + j] = s * self.inv_diag[j];
                } else if s > 0.0 && s.is_finite() {
                    let d = s.sqrt();
                    self.band[ri + i] = d;
                    self.inv_diag[i] = 1.0 / d;
                } else {
                    return Err(PbmError::LinearSolveFailed {
                        solver: "banded-cholesky",
                        reason: format!("matrix is not positive definite (pivot {s:.3e} at row {i})"),
                    });
                }
            }
        }
        Ok(())
    }

    fn solve(&mut self, _a: &CscMatrix, rhs: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        let (n, b, w) = (self.n, self.b, self.b + 1);
        x.copy_from_slice(rhs);
        // L·z = rhs
        for i in 0..n {
            let ri = i * w + b - i;
            let k0 = i.saturating_sub(b);
            let dot: f64 = self.band[ri + k0..ri + i].iter().zip(&x[k0..i]).map(|(p, q)| p * q).sum();
            x[i] = (x[i] - dot) * self.inv_diag[i];
        }
        // Lᵀ·x = z, by columns of Lᵀ (rows of L)
        for i in (0..n).rev() {
            let ri = i * w + b - i;
            x[i] *= self.inv_diag[i];
            let xi = x[i];
            let k0 = i.saturating_sub(b);
            for (xk, l) in x[k0..i].iter_mut().zip(&self.band[ri + k0..ri + i]) {
                *xk -= l * xi;
            }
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
