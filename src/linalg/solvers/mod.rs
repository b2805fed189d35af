//! Linear solvers for the systems `A·x = b` that implicit integrators build, all behind one trait.
//!
//! A solver sees the matrix pattern once per run (`analyze`: orderings, symbolic factorisations,
//! buffers), then values many times (`factor`), then right-hand sides (`solve`). Nothing is
//! allocated after `analyze`.

pub mod banded_cholesky;
pub mod block_lu;
pub mod block_tridiagonal;
pub mod block_tridiagonal_lu;
pub mod cg;
pub mod dense_lu;
pub mod filtered_pcg;
pub mod gmres;
pub mod lagged_cholesky;
pub mod multigrid;
pub mod ordering;
pub(crate) mod separator;
pub mod sparse_cholesky;
pub mod sparse_lu;

use crate::error::{PbmError, Result};
use crate::linalg::sparse::CscMatrix;

/// What one `solve` call reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SolveInfo {
    /// Iterations of an iterative method (0 for direct solvers).
    pub iterations: usize,
}

/// A linear solver for square sparse systems with a pattern fixed for the whole run.
pub trait LinearSolver: Send {
    /// The name it is selected by (`dense-lu`, `sparse-cholesky`, ...).
    fn name(&self) -> &'static str;
    /// Why this solver runs, when it was chosen automatically ([`Auto`]); `None` when named.
    fn choice_reason(&self) -> Option<&'static str> {
        None
    }
    /// Analyse the pattern of `a` (its values may be anything). Called once per run.
    fn analyze(&mut self, a: &CscMatrix) -> Result<()>;
    /// Factorise (or set up the preconditioner for) the current values of `a`.
    fn factor(&mut self, a: &CscMatrix) -> Result<()>;
    /// Solve `a·x = b`. On entry `x` holds a starting guess (used by iterative solvers, ignored
    /// by direct ones); on exit it holds the solution.
    fn solve(&mut self, a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo>;

    /// Direct assembly, for solvers that keep the matrix in storage of their own (after
    /// `analyze`): the index in [`direct_values`](Self::direct_values) of every entry of the
    /// analysed pattern, in `CscMatrix::values` order, [`NO_SLOT`] for entries the solver does not
    /// read (the upper triangle of a symmetric one). The assembly then writes there and skips the
    /// CSC copy. `None` (the default): the solver reads the CSC values in `factor`.
    fn direct_slots(&self) -> Option<&[usize]> {
        None
    }
    /// The storage `direct_slots` indexes (empty unless `direct_slots` is given). Slots that no
    /// entry reaches hold zero and must stay valid as zero (the assembly may zero the whole storage).
    fn direct_values(&mut self) -> &mut [f64] {
        &mut []
    }
    /// Whether `factor_direct` would factorise now (false once a fallback that reads the CSC
    /// matrix took over), so the assembly can skip the direct path.
    fn direct_active(&self) -> bool {
        self.direct_slots().is_some()
    }
    /// Factorise the values the assembly wrote into `direct_values`. `Ok(false)`: this solver
    /// cannot right now (a fallback that reads the CSC matrix took over): call `factor` with the
    /// assembled matrix instead.
    fn factor_direct(&mut self) -> Result<bool> {
        Ok(false)
    }
    /// Hand over the model's constraints before `analyze`: its pinned dofs (already eliminated
    /// by the assembly for every solver) and its sliding particles, which only a filtering
    /// solver (`filtered-pcg`) can honour; the others refuse them.
    fn set_filter(&mut self, _fixed: &[bool], sliding: &[crate::linalg::constraint::SlidingConstraint]) -> Result<()> {
        if sliding.is_empty() {
            Ok(())
        } else {
            Err(PbmError::InvalidSetting {
                what: "solver for a model with sliding constraints",
                requirement: "filtered-pcg (pass --solver filtered-pcg)",
                value: self.name().to_string(),
            })
        }
    }
}

/// The mark in [`LinearSolver::direct_slots`] of an entry the solver does not read.
pub const NO_SLOT: usize = usize::MAX;

/// The linear solvers by name; `auto` picks one from the system's size and symmetry.
pub const NAMES: [&str; 15] = [
    "auto",
    "dense-lu",
    "block-tridiagonal",
    "block-tridiagonal-lu",
    "block-lu",
    "banded-cholesky",
    "sparse-cholesky",
    "sparse-lu",
    "sparse-lu-supernodal",
    "gmres-cholesky",
    "gmres-lagged-cholesky",
    "cg",
    "filtered-pcg",
    "pcg-multigrid",
    "lagged-cholesky",
];

/// One line per solver for `pbm list`.
pub fn descriptions() -> Vec<(&'static str, &'static str)> {
    vec![
        ("auto", "symmetric: block-tridiagonal when the pattern is (a chain), else banded-cholesky when the band is narrow (n·b² < 50·nnz), else sparse-cholesky (nested dissection from 5000 unknowns), either falling back to sparse-lu if not positive definite; otherwise block-tridiagonal-lu when the pattern is (a damped chain), falling back to sparse-lu if a check fails, else block-lu when block-diagonal with dense blocks (≤ 128 unknowns each, Σb² ≤ 2·nnz), else gmres-lagged-cholesky from 1000 unknowns on a structurally symmetric pattern (the default cloth), else sparse-lu; dense-lu up to 8 unknowns"),
        ("dense-lu", "dense LU with partial pivoting (faer); for small systems"),
        ("block-tridiagonal", "block Thomas algorithm LDLᵀ for SPD systems of 3×3 blocks each coupled to its two neighbours (chains), O(n), two chains in SIMD lanes"),
        ("block-tridiagonal-lu", "block LU without pivoting across blocks for non-symmetric systems of 3×3 blocks each coupled to its two neighbours (damped chains), O(n), two eliminations (top-down, bottom-up) meeting at a dense separator; each factorisation checks its pivot blocks (|det| ≥ 1e-10·∏ row norms) and multipliers (≤ 1e4)"),
        ("block-lu", "dense LU with partial pivoting of each diagonal block of a block-diagonal system (independent Super-Helix strands), assembled in place"),
        ("banded-cholesky", "square-root-free Cholesky LDLᵀ of the band in the natural ordering, O(n·b²); chains and other narrow-band SPD systems"),
        ("sparse-cholesky", "faer sparse Cholesky LLᵀ, symbolic analysis reused across steps; symmetric positive definite systems"),
        ("sparse-lu", "faer sparse LU with partial pivoting, symbolic analysis reused across steps"),
        ("sparse-lu-supernodal", "faer sparse LU with partial pivoting, supernodal when faer's flop ratio says so (the cloth); allocates in each factorisation"),
        ("gmres-cholesky", "GMRES(20) right-preconditioned by the sparse Cholesky factor of the symmetric part (A + Aᵀ)/2, to a true residual of 1e-10·‖b‖; sparse LU if that part is not positive definite or GMRES misses"),
        ("gmres-lagged-cholesky", "gmres-cholesky with the factor of (A + Aᵀ)/2 kept over steps (renewed after a solve of more than 6 iterations, after 30 steps, or at once if GMRES misses in 100)"),
        ("cg", "Jacobi-preconditioned conjugate gradients, warm-started; symmetric positive definite systems"),
        ("filtered-pcg", "Baraff–Witkin filtered PCG (3×3 block-Jacobi), warm-started; pins and sliding constraints through the filter"),
        ("lagged-cholesky", "sparse Cholesky whose factor is kept over steps as the preconditioner of CG (refactorised when CG needs more than 4 iterations, after 30 steps, or if CG misses 1e-10 in 25), assembled in place; SPD systems that change slowly from step to step (the cloth)"),
        ("pcg-multigrid", "CG preconditioned by a geometric multigrid V-cycle (bilinear prolongation, Galerkin coarse operators, block Gauss–Seidel, Cholesky on ≤ 16² nodes), warm-started; systems on a square node grid with 3 unknowns a node (the cloth)"),
    ]
}

/// The solvers that read only the lower triangle of `A` (Cholesky, LDLᵀ; the lagged Cholesky's
/// CG multiplies by it too): on a model whose Jacobians are not symmetric they would solve another
/// system without a word, so [`check_symmetry`] refuses them there. (CG and the other Krylov
/// solvers multiply by the whole `A` and stop on its true residual: a converged answer is right,
/// though convergence is not promised.)
pub const SYMMETRIC_ONLY: [&str; 4] = ["block-tridiagonal", "banded-cholesky", "sparse-cholesky", "lagged-cholesky"];

/// An error if the solver called `name` needs a symmetric system and the model's is not.
pub fn check_symmetry(name: &str, symmetric: bool) -> Result<()> {
    if symmetric || !SYMMETRIC_ONLY.contains(&name) {
        return Ok(());
    }
    Err(PbmError::InvalidSetting {
        what: "solver for a model whose force Jacobians are not symmetric (friction, exact damping)",
        requirement: "one that takes a non-symmetric system: pass --solver auto, sparse-lu or dense-lu (this solver reads only the lower triangle, so it would solve another system; the CG family needs a symmetric positive definite one)",
        value: name.to_string(),
    })
}

/// Check a solver name without building anything.
pub fn validate_name(name: &str) -> Result<()> {
    if NAMES.contains(&name) {
        Ok(())
    } else {
        Err(PbmError::UnknownName { kind: "solver", name: name.to_string(), known: NAMES.join(", ") })
    }
}

/// Build the solver called `name` for a system whose matrix is symmetric or not.
pub fn by_name(name: &str, symmetric: bool) -> Result<Box<dyn LinearSolver>> {
    validate_name(name)?;
    Ok(match name {
        "dense-lu" => Box::new(dense_lu::DenseLu::default()),
        "block-tridiagonal" => Box::new(block_tridiagonal::BlockTridiagonal::default()),
        "block-tridiagonal-lu" => Box::new(block_tridiagonal_lu::BlockTridiagonalLu::default()),
        "block-lu" => Box::new(block_lu::BlockLu::default()),
        "banded-cholesky" => Box::new(banded_cholesky::BandedCholesky::default()),
        "sparse-cholesky" => Box::new(sparse_cholesky::SparseCholesky::default()),
        "sparse-lu" => Box::new(sparse_lu::SparseLu::default()),
        "sparse-lu-supernodal" => Box::new(sparse_lu::SparseLu::supernodal()),
        "gmres-cholesky" => Box::new(gmres::Gmres::new(false)),
        "gmres-lagged-cholesky" => Box::new(gmres::Gmres::new(true)),
        "cg" => Box::new(cg::JacobiCg::default()),
        "filtered-pcg" => Box::new(filtered_pcg::FilteredPcg::default()),
        "pcg-multigrid" => Box::new(multigrid::MultigridPcg::default()),
        "lagged-cholesky" => Box::new(lagged_cholesky::LaggedCholesky::default()),
        _ => Box::new(Auto { symmetric, ..Auto::default() }),
    })
}

/// From this many unknowns on, `auto`'s sparse Cholesky also analyses nested dissection and
/// keeps whichever ordering needs less arithmetic ([`sparse_cholesky::Ordering::Cheaper`]): on
/// the cloth with the two-ring bend pattern nested dissection's factor costs 5.3e8 flops at
/// 64×64 nodes against AMD's 6.8e8 and 5.2e9 at 128×128 against 8.2e9 (30 against 32 ms and 191
/// against 329 ms), while below (32×32) AMD's is the smaller (5.1e7 against 6.2e7), the times
/// even and the second analysis not worth its time.
pub const ND_MIN_UNKNOWNS: usize = 5000;

/// The automatic choice, made in `analyze` from the pattern: dense LU for tiny systems; for
/// symmetric ones the block-tridiagonal solver when the pattern is (a chain), else banded
/// Cholesky when the band is narrow (`n·b² < 50·nnz`), else sparse Cholesky, either with a
/// fallback to sparse LU; otherwise the block-tridiagonal LU when the pattern is (a damped chain,
/// with the same fallback), else block LU when the matrix is block-diagonal with small dense
/// blocks ([`dense_blocks`]: independent Super-Helix strands), else GMRES preconditioned by a
/// Cholesky factor of the symmetric part kept over steps from [`GMRES_MIN_UNKNOWNS`] unknowns on a
/// structurally symmetric pattern (the default cloth), sparse LU for the rest.
#[derive(Default)]
pub struct Auto {
    symmetric: bool,
    inner: Option<Box<dyn LinearSolver>>,
    reason: Option<&'static str>,
}

impl LinearSolver for Auto {
    fn name(&self) -> &'static str {
        self.inner.as_ref().map_or("auto", |s| s.name())
    }
    fn choice_reason(&self) -> Option<&'static str> {
        self.reason
    }
    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        let b = banded_cholesky::bandwidth(a);
        let (mut inner, reason): (Box<dyn LinearSolver>, &'static str) = if a.n <= 8 {
            (Box::new(dense_lu::DenseLu::default()), "auto: at most 8 unknowns, dense LU")
        } else if self.symmetric && block_tridiagonal::fits(a) {
            (
                Box::new(CholeskyOrLu::new(Box::new(block_tridiagonal::BlockTridiagonal::default()))),
                "auto: symmetric and block-tridiagonal (a chain), sparse LU if not positive definite",
            )
        } else if self.symmetric && a.n * b * b < 50 * a.nnz() {
            (
                Box::new(CholeskyOrLu::new(Box::new(banded_cholesky::BandedCholesky::default()))),
                "auto: symmetric with a narrow band (n·b² < 50·nnz), sparse LU if not positive definite",
            )
        } else if self.symmetric && a.n >= ND_MIN_UNKNOWNS {
            use sparse_cholesky::{Ordering, SparseCholesky, Variant};
            (Box::new(CholeskyOrLu::new(Box::new(SparseCholesky::with(Ordering::Cheaper, Variant::Supernodal)))), "auto: symmetric, at least 5000 unknowns (nested dissection considered), sparse LU if not positive definite")
        } else if self.symmetric {
            (
                Box::new(CholeskyOrLu::new(Box::new(sparse_cholesky::SparseCholesky::default()))),
                "auto: symmetric, wide band, sparse LU if not positive definite",
            )
        } else if block_tridiagonal_lu::fits(a) {
            (Box::new(CholeskyOrLu::new(Box::new(block_tridiagonal_lu::BlockTridiagonalLu::default()))), "auto: not symmetric and block-tridiagonal (a damped chain): block LU, O(n), sparse LU if a pivot block or multiplier fails its check")
        } else if dense_blocks(a) {
            (Box::new(block_lu::BlockLu::default()), "auto: not symmetric, block-diagonal with dense blocks")
        } else if a.n >= GMRES_MIN_UNKNOWNS && structurally_symmetric(a) {
            (Box::new(gmres::Gmres::new(true)), GMRES_REASON)
        } else {
            (Box::new(sparse_lu::SparseLu::default()), "auto: not symmetric (friction or exact damping Jacobians)")
        };
        self.reason = Some(reason);
        inner.analyze(a)?;
        self.inner = Some(inner);
        Ok(())
    }
    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        self.inner.as_mut().expect("analyze before factor").factor(a)
    }
    fn solve(&mut self, a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        self.inner.as_mut().expect("analyze before solve").solve(a, b, x)
    }
    fn direct_slots(&self) -> Option<&[usize]> {
        self.inner.as_ref().and_then(|s| s.direct_slots())
    }
    fn direct_values(&mut self) -> &mut [f64] {
        self.inner.as_mut().map_or(&mut [], |s| s.direct_values())
    }
    fn direct_active(&self) -> bool {
        self.inner.as_ref().is_some_and(|s| s.direct_active())
    }
    fn factor_direct(&mut self) -> Result<bool> {
        self.inner.as_mut().expect("analyze before factor").factor_direct()
    }
}

/// From this many unknowns on, `auto` solves a non-symmetric system with a structurally
/// symmetric pattern (the default cloth) by GMRES preconditioned with the Cholesky factor of its
/// symmetric part, instead of sparse LU with partial pivoting (`benches/cloth.rs`, `cloth-default-step`).
pub const GMRES_MIN_UNKNOWNS: usize = 1000;

/// (`cargo bench --bench cloth -- cloth-default-step`, one semi-implicit step at h = 1/60 of a
/// running simulation: 32² lagged 4.5 ms, fresh factor 6.6 ms, supernodal LU 11.2 ms, simplicial
/// LU 70 ms; 64² lagged 27 ms, fresh 46 ms, supernodal LU 93 ms. `pbm simulate` from rest, 20
/// steps of 32²: lagged 7.3 ms a step with 5.2 GMRES iterations, fresh 9.0 ms with 3.3. The
/// lagged factor only preconditions: every solve still reaches the true residual 1e-10·‖b‖.)
const GMRES_REASON: &str = "auto: not symmetric, structurally symmetric, at least 1000 unknowns (the default cloth): GMRES preconditioned by a Cholesky factor of (A + Aᵀ)/2 kept over steps (to the same 1e-10 true residual), measured 2.5x faster than supernodal LU and 1.5x faster than a fresh factor each step on the 32² cloth; sparse LU if that part is not positive definite";

/// Whether every entry `(i, j)` of the pattern of `a` has its `(j, i)`.
pub fn structurally_symmetric(a: &CscMatrix) -> bool {
    (0..a.n).all(|j| a.row_idx[a.col_ptr[j]..a.col_ptr[j + 1]].iter().all(|&i| a.index_of(j, i).is_some()))
}

/// Whether `a` is block-diagonal with dense blocks of at most 128 unknowns (their dense storage
/// `Σ b²` at most twice the entries: at least half full): [`block_lu::BlockLu`] then beats sparse LU (on one
/// Super-Helix strand of 10 elements, a dense 30 × 30 block: see `benches/strands.rs`).
pub fn dense_blocks(a: &CscMatrix) -> bool {
    let starts = block_lu::BlockLu::blocks(a);
    let sizes = || starts.windows(2).map(|w| w[1] - w[0]);
    sizes().max().unwrap_or(0) <= 128 && sizes().map(|b| b * b).sum::<usize>() <= 2 * a.nnz()
}

/// Sparse Cholesky that switches to sparse LU for the rest of the run the first time a
/// factorisation finds the matrix not positive definite (stiff springs under compression).
/// Both are analysed up front so the switch allocates nothing mid-run. (Any checked direct
/// solver can be wrapped: the block-tridiagonal LU switches when a pivot or multiplier check fails.)
pub struct CholeskyOrLu {
    chol: Box<dyn LinearSolver>,
    lu: sparse_lu::SparseLu,
    use_lu: bool,
}

impl CholeskyOrLu {
    /// Wrap a Cholesky-type solver with an LU fallback.
    pub fn new(chol: Box<dyn LinearSolver>) -> CholeskyOrLu {
        CholeskyOrLu { chol, lu: sparse_lu::SparseLu::default(), use_lu: false }
    }
}

impl LinearSolver for CholeskyOrLu {
    fn name(&self) -> &'static str {
        if self.use_lu {
            "sparse-lu"
        } else {
            self.chol.name()
        }
    }
    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        self.chol.analyze(a)?;
        self.lu.analyze(a)
    }
    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        if !self.use_lu && self.chol.factor(a).is_ok() {
            return Ok(());
        }
        self.use_lu = true;
        self.lu.factor(a)
    }
    fn solve(&mut self, a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        if self.use_lu {
            self.lu.solve(a, b, x)
        } else {
            self.chol.solve(a, b, x)
        }
    }
    fn direct_slots(&self) -> Option<&[usize]> {
        self.chol.direct_slots()
    }
    fn direct_values(&mut self) -> &mut [f64] {
        self.chol.direct_values()
    }
    fn direct_active(&self) -> bool {
        !self.use_lu && self.chol.direct_active()
    }
    /// `Ok(false)` once on LU (the caller then factors the assembled CSC matrix), and the first
    /// time the Cholesky factorisation fails (switching to LU for the rest of the run).
    fn factor_direct(&mut self) -> Result<bool> {
        if self.use_lu {
            return Ok(false);
        }
        match self.chol.factor_direct() {
            Ok(done) => Ok(done),
            Err(_) => {
                self.use_lu = true;
                Ok(false)
            }
        }
    }
}

/// An error unless a vector or matrix has the size the solver was analysed for.
pub(crate) fn check_dim(what: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(PbmError::DimensionMismatch { what, expected, got })
    }
}

/// `factor` of a solver with storage of its own: copy the values of `a` (the analysed pattern)
/// into `values` through its [`LinearSolver::direct_slots`] (`NO_SLOT` entries skipped). Slots no
/// entry reaches keep the zeros `analyze` gave them.
pub(crate) fn load_slots(slots: &[usize], a: &CscMatrix, values: &mut [f64]) -> Result<()> {
    check_dim("matrix entries (the analysed pattern)", slots.len(), a.nnz())?;
    for (&at, &v) in slots.iter().zip(&a.values) {
        if at != NO_SLOT {
            values[at] = v;
        }
    }
    Ok(())
}

/// The [`LinearSolver::direct_slots`] of a solver with storage of its own, from where it keeps
/// entry `(row, col)` of the pattern of `a` (`None`: not read, [`NO_SLOT`]), in `a.values` order.
pub(crate) fn pattern_slots(a: &CscMatrix, slot: impl Fn(usize, usize) -> Option<usize>) -> Vec<usize> {
    (0..a.n)
        .flat_map(|j| a.row_idx[a.col_ptr[j]..a.col_ptr[j + 1]].iter().map(move |&i| (i, j)))
        .map(|(i, j)| slot(i, j).unwrap_or(NO_SLOT))
        .collect()
}

/// The error for `factor` or `solve` called before `analyze`.
pub(crate) fn not_analyzed(solver: &'static str) -> PbmError {
    PbmError::LinearSolveFailed { solver, reason: "factor or solve called before analyze".into() }
}

/// The checks before a solve: right-hand side and solution of length `n`, and a successful
/// factorisation since the last values.
pub(crate) fn check_solve(solver: &'static str, n: usize, factored: bool, b: &[f64], x: &[f64]) -> Result<()> {
    check_dim("right-hand side", n, b.len())?;
    check_dim("solution vector", n, x.len())?;
    if factored {
        Ok(())
    } else {
        Err(PbmError::LinearSolveFailed { solver, reason: "solve called without a successful factor".into() })
    }
}
