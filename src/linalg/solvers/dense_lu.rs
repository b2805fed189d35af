//! Dense LU with partial pivoting (faer), for small systems.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::lu::partial_pivoting::{factor as lu_factor, solve as lu_solve};
use faer::perm::PermRef;
use faer::{Mat, MatMut, Par};

use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::sparse::CscMatrix;

const NAME: &str = "dense-lu";

/// Dense `P·A = L·U` with partial pivoting, factored in place in a matrix allocated by `analyze`.
#[derive(Default)]
pub struct DenseLu {
    ws: Option<Workspace>,
    factored: bool,
}

/// Buffers sized by `analyze`.
struct Workspace {
    n: usize,
    lu: Mat<f64>,
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
    mem: MemBuffer,
}

impl DenseLu {
    /// Copy the CSC values of `a` into the dense buffer and factor it in place.
    fn factor_values(&mut self, a: &CscMatrix) -> Result<()> {
        self.factored = false;
        let ws = self.ws.as_mut().ok_or_else(|| super::not_analyzed(NAME))?;
        super::check_dim("matrix size", ws.n, a.n)?;
        ws.lu.fill(0.0);
        for j in 0..a.n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                ws.lu[(a.row_idx[k], j)] = a.values[k];
            }
        }
        lu_factor::lu_in_place(
            ws.lu.as_mut(),
            &mut ws.perm,
            &mut ws.perm_inv,
            Par::Seq,
            MemStack::new(&mut ws.mem),
            Default::default(),
        );
        for i in 0..ws.n {
            let u = ws.lu[(i, i)];
            if u == 0.0 || !u.is_finite() {
                return Err(PbmError::LinearSolveFailed {
                    solver: NAME,
                    reason: format!("matrix is singular (pivot {i} is {u})"),
                });
            }
        }
        self.factored = true;
        Ok(())
    }
}

impl LinearSolver for DenseLu {
    fn name(&self) -> &'static str {
        NAME
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        let n = a.n;
        ensure_fits(n as f64)?;
        let req = StackReq::any_of(&[
            lu_factor::lu_in_place_scratch::<usize, f64>(n, n, Par::Seq, Default::default()),
            lu_solve::solve_in_place_scratch::<usize, f64>(n, 1, Par::Seq),
        ]);
        let mem = MemBuffer::try_new(req).map_err(|_| out_of_memory())?;
        self.ws = Some(Workspace { n, lu: Mat::zeros(n, n), perm: vec![0; n], perm_inv: vec![0; n], mem });
        // Warm-up on the identity: faer's matrix kernels allocate a per-thread packing buffer on
        // their first large product; doing it here keeps `factor` and `solve` allocation-free.
        let mut identity = CscMatrix::from_pattern(n, &[]);
        identity.values.fill(1.0);
        self.factor_values(&identity)?;
        let mut x = vec![0.0; n];
        self.solve(&identity, &vec![1.0; n], &mut x)?;
        self.factored = false;
        Ok(())
    }

    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        self.factor_values(a)
    }

    fn solve(&mut self, _a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        let ws = self.ws.as_mut().ok_or_else(|| super::not_analyzed(NAME))?;
        super::check_dim("right-hand side", ws.n, b.len())?;
        super::check_dim("solution vector", ws.n, x.len())?;
        if !self.factored {
            return Err(not_factored());
        }
        x.copy_from_slice(b);
        let perm = PermRef::new_checked(&ws.perm, &ws.perm_inv, ws.n);
        lu_solve::solve_in_place(
            ws.lu.as_ref(),
            ws.lu.as_ref(),
            perm,
            MatMut::from_column_major_slice_mut(x, ws.n, 1),
            Par::Seq,
            MemStack::new(&mut ws.mem),
        );
        check_finite(x)?;
        Ok(SolveInfo { iterations: 0 })
    }
}

fn check_finite(x: &[f64]) -> Result<()> {
    if x.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(PbmError::LinearSolveFailed { solver: NAME, reason: "solution is not finite".into() })
    }
}

fn not_factored() -> PbmError {
    PbmError::LinearSolveFailed { solver: NAME, reason: "solve called without a successful factor".into() }
}

/// An error unless `n` unknowns fit in the available memory: the `n×n` factor (`8·n²` bytes) and
/// faer's blocked-LU scratch and packing copies, bounded by as much again (`16·n²` in all).
pub fn ensure_fits(n: f64) -> Result<()> {
    crate::memory::ensure_memory(|| format!("solver '{NAME}' ({n} unknowns, a dense n×n factor)"), 16.0 * n * n)
}

fn out_of_memory() -> PbmError {
    PbmError::LinearSolveFailed { solver: NAME, reason: "out of memory for the workspace".into() }
}

/// Test systems shared by the solver tests.
#[cfg(test)]
pub(crate) mod testing {
    use crate::linalg::sparse::CscMatrix;

    /// The iterative solvers' cloth: 17×17 nodes pinned along the top edge, `definite=true`,
    /// `damping_jacobian=bw`, and a lower bound on the smallest eigenvalue of its step matrices:
    /// `A = M − h·∂F/∂ẏ − h²·∂F/∂y ⪰ M` (definite stiffness, symmetric damping) with pinned rows
    /// unit, so `λ_min(A) ≥ min(m_min, 1)`, and a CG stop at `‖A·Δv − b‖ ≤ 1e-10·‖b‖` bounds the
    /// error by `1e-10·‖b‖/λ_min` (a Cholesky solve's own is far below that).
    pub fn hanging_cloth() -> (crate::Model, f64) {
        let p: Vec<(String, String)> =
            [("n", "17"), ("definite", "true"), ("damping_jacobian", "bw"), ("pins", "top-edge")]
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
        let m = crate::physics::models::build("cloth", &p).unwrap();
        let mut asm = crate::model::assembly::Assembly::new(&m);
        asm.eval_mass(&m, &m.y0);
        asm.assemble(1.0, 0.0, 0.0);
        let a = &asm.system;
        let lambda_min = (0..a.n).map(|i| a.values[a.diag_idx[i]]).fold(1.0, f64::min);
        (m, lambda_min)
    }

    /// Deterministic pseudo-random numbers in `[0, 1)` (64-bit LCG, top 53 bits).
    pub struct Lcg(pub u64);

    impl Lcg {
        pub fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Edges of a `g×g` grid graph (4-neighbour), unknowns numbered row by row.
    pub fn grid_edges(g: usize) -> Vec<(usize, usize)> {
        let mut e = Vec::new();
        for r in 0..g {
            for c in 0..g {
                let i = r * g + c;
                if c + 1 < g {
                    e.push((i, i + 1));
                }
                if r + 1 < g {
                    e.push((i, i + g));
                }
            }
        }
        e
    }

    /// Pattern of a grid matrix (both triangles).
    pub fn grid_pattern(g: usize) -> CscMatrix {
        let mut entries = Vec::new();
        for (i, j) in grid_edges(g) {
            entries.push((i, j));
            entries.push((j, i));
        }
        CscMatrix::from_pattern(g * g, &entries)
    }

    fn add(a: &mut CscMatrix, i: usize, j: usize, v: f64) {
        let k = a.index_of(i, j).expect("entry in pattern");
        a.values[k] += v;
    }

    /// Weighted grid Laplacian `Σ w_e (e_i − e_j)(e_i − e_j)ᵀ + diag(σ)` with `w_e ∈ [0.5, 1.5)`,
    /// `σ_i ∈ [shift, shift + 1)`, plus a skew part `s·w'_e (e_i e_jᵀ − e_j e_iᵀ)` when `skew ≠ 0`.
    ///
    /// Its symmetric part has eigenvalues in `[shift, 8·1.5 + shift + 1]`, so for `shift = 0.1` and
    /// a skew part of norm ≤ `4·|skew|·1.5`, `κ(A) ≲ 13 / 0.1 + 60·|skew| ≈ 130` at `skew ≤ 0.3`.
    pub fn fill_grid(a: &mut CscMatrix, g: usize, shift: f64, skew: f64, seed: u64) {
        let mut rng = Lcg(seed);
        a.values.fill(0.0);
        for (i, j) in grid_edges(g) {
            let w = 0.5 + rng.next();
            add(a, i, i, w);
            add(a, j, j, w);
            add(a, i, j, -w);
            add(a, j, i, -w);
            if skew != 0.0 {
                let s = skew * (0.5 + rng.next());
                add(a, i, j, s);
                add(a, j, i, -s);
            }
        }
        for i in 0..g * g {
            add(a, i, i, shift + rng.next());
        }
    }

    /// `A` with rows `2k` and `2k + 1` swapped, pattern and values: forces row pivoting.
    pub fn swap_row_pairs(a: &CscMatrix) -> CscMatrix {
        let n = a.n;
        let swap = |i: usize| if i.is_multiple_of(2) { (i + 1).min(n - 1) } else { i - 1 };
        let mut entries = Vec::new();
        for j in 0..n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                entries.push((swap(a.row_idx[k]), j));
            }
        }
        let mut p = CscMatrix::from_pattern(n, &entries);
        for j in 0..n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                let kk = p.index_of(swap(a.row_idx[k]), j).unwrap();
                p.values[kk] = a.values[k];
            }
        }
        p
    }

    /// Off-diagonal entries of `a` times 3: for a grid matrix, `1ᵀA·1 = Σσ − 4·Σw < 0` then, so
    /// it is indefinite though its diagonal stays positive.
    pub fn triple_off_diagonal(a: &mut CscMatrix) {
        for j in 0..a.n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                if a.row_idx[k] != j {
                    a.values[k] *= 3.0;
                }
            }
        }
    }

    /// A right-hand side with entries in `[-1, 1)`.
    pub fn rhs(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = Lcg(seed);
        (0..n).map(|_| 2.0 * rng.next() - 1.0).collect()
    }

    /// `‖A·x − b‖ / ‖b‖`.
    pub fn rel_residual(a: &CscMatrix, x: &[f64], b: &[f64]) -> f64 {
        let mut ax = vec![0.0; a.n];
        a.mul_vec(x, &mut ax);
        let r: f64 = ax.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt();
        let nb: f64 = b.iter().map(|v| v * v).sum::<f64>().sqrt();
        r / nb
    }
}

#[cfg(test)]
mod tests {
    use super::testing::*;
    use super::*;

    // Residual bound for every test here: a backward-stable solve gives
    // ‖A·x − b‖/‖b‖ ≤ c·κ(A)·ε with ε = 2.2e-16 and κ(A) ≈ 130 for these matrices (see
    // `fill_grid`), i.e. about 3e-14 times a modest growth constant, far below 1e-10.
    const TOL: f64 = 1e-10;

    #[test]
    fn solves_spd_and_pivoted_nonsymmetric_systems() {
        let g = 8; // n = 64, the largest size `auto` gives to dense LU
        let mut a = grid_pattern(g);
        fill_grid(&mut a, g, 0.1, 0.0, 1);
        let b = rhs(a.n, 2);
        let mut s = DenseLu::default();
        s.analyze(&a).unwrap();
        s.factor(&a).unwrap();
        let mut x = vec![0.0; a.n];
        assert_eq!(s.solve(&a, &b, &mut x).unwrap().iterations, 0);
        assert!(rel_residual(&a, &x, &b) < TOL);

        fill_grid(&mut a, g, 0.1, 0.3, 3);
        let p = swap_row_pairs(&a);
        let mut s = DenseLu::default();
        s.analyze(&p).unwrap();
        s.factor(&p).unwrap();
        s.solve(&p, &b, &mut x).unwrap();
        assert!(rel_residual(&p, &x, &b) < TOL);
    }

    #[test]
    fn refactor_with_new_values() {
        let g = 7;
        let mut a = grid_pattern(g);
        let mut s = DenseLu::default();
        s.analyze(&a).unwrap();
        let b = rhs(a.n, 5);
        let mut x = vec![0.0; a.n];
        for (seed, skew) in [(10, 0.0), (11, 0.25)] {
            fill_grid(&mut a, g, 0.1, skew, seed);
            s.factor(&a).unwrap();
            s.solve(&a, &b, &mut x).unwrap();
            assert!(rel_residual(&a, &x, &b) < TOL);
        }
    }

    #[test]
    fn singular_matrix_is_an_error() {
        let a = CscMatrix::from_pattern(4, &[(0, 1), (1, 0)]); // all values zero
        let mut s = DenseLu::default();
        s.analyze(&a).unwrap();
        assert!(matches!(s.factor(&a), Err(PbmError::LinearSolveFailed { .. })));
        let mut x = vec![0.0; 4];
        assert!(s.solve(&a, &[1.0; 4], &mut x).is_err());
    }
}
