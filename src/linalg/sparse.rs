//! Sparse storage: Jacobian triplets with a fixed pattern, and the square system matrix in
//! compressed sparse column (CSC) form whose pattern is analysed once per run and whose values
//! are refilled through precomputed scatter maps.

/// A square sparse matrix in CSC form with a fixed pattern.
///
/// Both triangles are stored, row indices are sorted and unique within each column, and every
/// diagonal entry is present (so pinned degrees of freedom can always be given a unit diagonal).
#[derive(Debug, Clone, PartialEq)]
pub struct CscMatrix {
    /// Number of rows and columns.
    pub n: usize,
    /// `col_ptr[j]..col_ptr[j + 1]` are the entries of column `j`.
    pub col_ptr: Vec<usize>,
    /// Row index of every stored entry.
    pub row_idx: Vec<usize>,
    /// Value of every stored entry.
    pub values: Vec<f64>,
    /// Position in `values` of each diagonal entry.
    pub diag_idx: Vec<usize>,
}

impl CscMatrix {
    /// Pattern (values zero) holding the union of `entries` and the diagonal. Duplicates merge.
    pub fn from_pattern(n: usize, entries: &[(usize, usize)]) -> CscMatrix {
        let mut cols: Vec<Vec<usize>> = (0..n).map(|j| vec![j]).collect();
        for &(r, c) in entries {
            assert!(r < n && c < n, "pattern entry ({r}, {c}) outside a {n}x{n} matrix");
            cols[c].push(r);
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        let mut diag_idx = Vec::with_capacity(n);
        col_ptr.push(0);
        for (j, col) in cols.iter_mut().enumerate() {
            col.sort_unstable();
            col.dedup();
            for &r in col.iter() {
                if r == j {
                    diag_idx.push(row_idx.len());
                }
                row_idx.push(r);
            }
            col_ptr.push(row_idx.len());
        }
        let nnz = row_idx.len();
        CscMatrix { n, col_ptr, row_idx, values: vec![0.0; nnz], diag_idx }
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Position in `values` of entry `(row, col)`, if it is in the pattern.
    pub fn index_of(&self, row: usize, col: usize) -> Option<usize> {
        let start = self.col_ptr[col];
        let rows = &self.row_idx[start..self.col_ptr[col + 1]];
        rows.binary_search(&row).ok().map(|k| start + k)
    }

    /// For each entry of `entries`, its position in `values` (every entry must be in the pattern).
    pub fn scatter_map(&self, entries: &[(usize, usize)]) -> Vec<usize> {
        entries.iter().map(|&(r, c)| self.index_of(r, c).expect("scatter entry outside the analysed pattern")).collect()
    }

    /// `out = A·x`.
    pub fn mul_vec(&self, x: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        for j in 0..self.n {
            let xj = x[j];
            for k in self.col_ptr[j]..self.col_ptr[j + 1] {
                out[self.row_idx[k]] += self.values[k] * xj;
            }
        }
    }

    /// Largest `|A_ij − A_ji|` over the pattern, relative to the largest `|A_ij|`.
    pub fn asymmetry(&self) -> f64 {
        let mut worst = 0.0f64;
        let mut scale = 0.0f64;
        for j in 0..self.n {
            for k in self.col_ptr[j]..self.col_ptr[j + 1] {
                let i = self.row_idx[k];
                scale = scale.max(self.values[k].abs());
                let t = self.index_of(j, i).map_or(0.0, |kk| self.values[kk]);
                worst = worst.max((self.values[k] - t).abs());
            }
        }
        if scale == 0.0 {
            0.0
        } else {
            worst / scale
        }
    }

    /// Dense copy (for small systems, tests and eigen-analysis).
    pub fn to_dense(&self) -> nalgebra::DMatrix<f64> {
        let mut d = nalgebra::DMatrix::zeros(self.n, self.n);
        for j in 0..self.n {
            for k in self.col_ptr[j]..self.col_ptr[j + 1] {
                d[(self.row_idx[k], j)] += self.values[k];
            }
        }
        d
    }
}

/// Sparse entries `(row, col, value)` in a fixed order: the layout a force fills its Jacobian in.
/// Duplicated positions are allowed; they add up.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Triplets {
    pub pattern: Vec<(usize, usize)>,
    pub values: Vec<f64>,
}

impl Triplets {
    /// Add `scale·(this matrix)·x` into `out`.
    pub fn mul_vec_add(&self, scale: f64, x: &[f64], out: &mut [f64]) {
        self.slice(0..self.values.len()).mul_vec_add(scale, x, out);
    }

    /// The entries `range` (one force's share of a model's Jacobian), borrowed.
    pub fn slice(&self, range: std::ops::Range<usize>) -> TripletsRef<'_> {
        TripletsRef { pattern: &self.pattern[range.clone()], values: &self.values[range] }
    }

    /// Dense `n×n` copy, duplicates summed.
    pub fn to_dense(&self, n: usize) -> nalgebra::DMatrix<f64> {
        let mut d = nalgebra::DMatrix::zeros(n, n);
        for (&(r, c), &v) in self.pattern.iter().zip(&self.values) {
            d[(r, c)] += v;
        }
        d
    }
}

/// A borrowed run of [`Triplets`]: positions and values of the same length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TripletsRef<'a> {
    pub pattern: &'a [(usize, usize)],
    pub values: &'a [f64],
}

impl TripletsRef<'_> {
    /// Add `scale·(this matrix)·x` into `out`.
    pub fn mul_vec_add(&self, scale: f64, x: &[f64], out: &mut [f64]) {
        for (&(r, c), &v) in self.pattern.iter().zip(self.values) {
            out[r] += scale * v * x[c];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_merges_duplicates_and_always_has_the_diagonal() {
        let a = CscMatrix::from_pattern(3, &[(0, 1), (0, 1), (2, 0)]);
        assert_eq!(a.nnz(), 5);
        for j in 0..3 {
            assert_eq!(a.row_idx[a.diag_idx[j]], j);
        }
        assert!(a.index_of(1, 0).is_none());
        assert!(a.index_of(2, 0).is_some());
    }

    #[test]
    fn mul_vec_matches_dense_product() {
        let mut a = CscMatrix::from_pattern(3, &[(0, 1), (2, 0), (1, 2)]);
        for (k, v) in a.values.iter_mut().enumerate() {
            *v = k as f64 + 1.0;
        }
        let x = [1.0, -2.0, 0.5];
        let mut y = [0.0; 3];
        a.mul_vec(&x, &mut y);
        let d = a.to_dense() * nalgebra::DVector::from_column_slice(&x);
        for i in 0..3 {
            assert!((y[i] - d[i]).abs() < 1e-14);
        }
    }
}
