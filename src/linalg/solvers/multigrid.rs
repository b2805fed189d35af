//! Conjugate gradients preconditioned by one geometric multigrid V-cycle, for systems on a
//! square `g×g` grid of nodes with 3 unknowns each, numbered row by row (the cloth).
//!
//! Levels `g → ⌈g/2⌉ → …` down to at most `coarsest` nodes a side; prolongation `P` is bilinear
//! interpolation per coordinate (`P = W ⊗ I₃`, coarse node `I` at fine coordinate
//! `I·(g−1)/(g_c−1)`), with the rows of pinned nodes zero; coarse operators are Galerkin,
//! `A_c = Pᵀ·A·P`, formed in `factor` through patterns fixed in `analyze`; smoothing is one
//! (or `sweeps`) 3×3-block Gauss–Seidel sweep, forward before the coarse correction and
//! backward after, so the V-cycle `M⁻¹` is symmetric positive definite; the coarsest level is
//! solved by sparse Cholesky. CG stops at `‖b − A·x‖ ≤ rel_tol·‖b‖` (true residual), warm-started.
//! (Briggs, Henson & McCormick, *A Multigrid Tutorial*, 2nd ed., SIAM 2000, ch. 3 and 8;
//! Tatebe, *The multigrid preconditioned conjugate gradient method*, 1993.)

use nalgebra::Matrix3;

use super::cg::{pcg, Buffers};
use super::sparse_cholesky::SparseCholesky;
use super::{LinearSolver, SolveInfo};
use crate::error::{PbmError, Result};
use crate::linalg::sparse::CscMatrix;

const NAME: &str = "pcg-multigrid";

/// A block-sparse matrix of 3×3 blocks (row-major), block rows compressed.
#[derive(Default)]
struct Bsr {
    row_ptr: Vec<usize>,
    col: Vec<usize>,
    val: Vec<[f64; 9]>,
    /// `val` in single precision, which the smoother reads (half the memory traffic; the
    /// preconditioner need not be exact, CG's products and residuals stay in double).
    val32: Vec<[f32; 9]>,
    diag: Vec<usize>,
}

impl Bsr {
    /// Pattern (values zero) with the given sorted, unique block columns per block row.
    fn from_rows(rows: &[Vec<usize>]) -> Bsr {
        let mut b = Bsr { row_ptr: vec![0], ..Bsr::default() };
        for (i, r) in rows.iter().enumerate() {
            b.diag.push(b.col.len() + r.binary_search(&i).unwrap_or(0));
            b.col.extend_from_slice(r);
            b.row_ptr.push(b.col.len());
        }
        b.val = vec![[0.0; 9]; b.col.len()];
        b.val32 = vec![[0.0; 9]; b.col.len()];
        b
    }

    fn rows(&self) -> usize {
        self.row_ptr.len() - 1
    }

    /// Position of block `(i, j)`.
    fn index_of(&self, i: usize, j: usize) -> usize {
        let s = self.row_ptr[i];
        s + self.col[s..self.row_ptr[i + 1]].binary_search(&j).expect("block in the analysed pattern")
    }

    /// `out = A·x`.
    fn mul(&self, x: &[f64], out: &mut [f64]) {
        for i in 0..self.rows() {
            let mut s = [0.0; 3];
            for k in self.row_ptr[i]..self.row_ptr[i + 1] {
                let y = block_mul(&self.val[k], x, 3 * self.col[k]);
                for r in 0..3 {
                    s[r] += y[r];
                }
            }
            out[3 * i..3 * i + 3].copy_from_slice(&s);
        }
    }

    /// One block Gauss–Seidel sweep on `A·x = b`, rows in order or reversed.
    fn gauss_seidel(&self, inv_diag: &[[f64; 9]], b: &[f64], x: &mut [f64], forward: bool) {
        let nb = self.rows();
        for ii in 0..nb {
            let i = if forward { ii } else { nb - 1 - ii };
            let mut s = [b[3 * i], b[3 * i + 1], b[3 * i + 2]];
            for k in self.row_ptr[i]..self.row_ptr[i + 1] {
                let j = self.col[k];
                if j != i {
                    let y = block_mul(&self.val32[k], x, 3 * j);
                    for r in 0..3 {
                        s[r] -= y[r];
                    }
                }
            }
            x[3 * i..3 * i + 3].copy_from_slice(&block_mul(&inv_diag[i], &s, 0));
        }
    }
}

impl Bsr {
    /// A forward block Gauss–Seidel sweep on `A·x = b` from `x = 0` (so only the strictly lower
    /// blocks are read), then the residual `r = b − A·x`, which is then `−U·x` (the strictly
    /// upper blocks): together one product's work instead of two.
    fn gauss_seidel_from_zero(&self, inv_diag: &[[f64; 9]], b: &[f64], x: &mut [f64], r: &mut [f64]) {
        let row = |ks: std::ops::Range<usize>, x: &[f64], s: &mut [f64; 3]| {
            for k in ks {
                let y = block_mul(&self.val32[k], x, 3 * self.col[k]);
                for r in 0..3 {
                    s[r] -= y[r];
                }
            }
        };
        for i in 0..self.rows() {
            let mut s = [b[3 * i], b[3 * i + 1], b[3 * i + 2]];
            row(self.row_ptr[i]..self.diag[i], x, &mut s);
            x[3 * i..3 * i + 3].copy_from_slice(&block_mul(&inv_diag[i], &s, 0));
        }
        for i in 0..self.rows() {
            let mut s = [0.0; 3];
            row(self.diag[i] + 1..self.row_ptr[i + 1], x, &mut s);
            r[3 * i..3 * i + 3].copy_from_slice(&s);
        }
    }
}

/// `V·x[j..j + 3]` for a row-major 3×3 block `V`.
#[inline(always)]
fn block_mul<T: Copy + Into<f64>>(v: &[T; 9], x: &[f64], j: usize) -> [f64; 3] {
    let x: &[f64; 3] = x[j..j + 3].try_into().expect("three unknowns a node");
    let v = v.map(Into::into);
    [
        v[0] * x[0] + v[1] * x[1] + v[2] * x[2],
        v[3] * x[0] + v[4] * x[1] + v[5] * x[2],
        v[6] * x[0] + v[7] * x[1] + v[8] * x[2],
    ]
}

/// Interpolation between one level and the next coarser: per fine node, its coarse nodes and
/// weights (compressed rows of `W`).
#[derive(Default)]
struct Prolongation {
    ptr: Vec<usize>,
    col: Vec<usize>,
    w: Vec<f64>,
}

impl Prolongation {
    /// Bilinear interpolation from `gc×gc` to `g×g` nodes; rows of `dead` fine nodes are empty.
    fn bilinear(g: usize, gc: usize, dead: &[bool]) -> Prolongation {
        let axis = |i: usize| -> Vec<(usize, f64)> {
            let t = (i * (gc - 1)) as f64 / (g - 1) as f64;
            let i0 = (t.floor() as usize).min(gc - 1);
            let f = t - i0 as f64;
            let mut v = vec![(i0, 1.0 - f)];
            if f > 1e-12 {
                v.push((i0 + 1, f));
            }
            v
        };
        let mut p = Prolongation { ptr: vec![0], ..Prolongation::default() };
        for a in 0..g {
            for b in 0..g {
                if !dead[a * g + b] {
                    for &(ia, wa) in &axis(a) {
                        for &(ib, wb) in &axis(b) {
                            p.col.push(ia * gc + ib);
                            p.w.push(wa * wb);
                        }
                    }
                }
                p.ptr.push(p.col.len());
            }
        }
        p
    }

    fn row(&self, i: usize) -> std::ops::Range<usize> {
        self.ptr[i]..self.ptr[i + 1]
    }
}

/// One level below the finest: how its operator is formed and its vectors.
struct Coarse {
    p: Prolongation,
    /// `B = A_fine·P` (fine block rows, coarse block columns).
    ap: Bsr,
    /// For each block of `A_fine` and each entry of `P`'s row of its column, the block of `B`.
    ap_slots: Vec<usize>,
    /// For each block of `B` and each entry of `P`'s row of its row, the block of `A_c`.
    a_slots: Vec<usize>,
    /// Coarse nodes no fine node interpolates from (given an identity block).
    dead: Vec<bool>,
}

/// What `solve` reads: each level's operator, inverse diagonal blocks, and the coarse links.
struct Level {
    a: Bsr,
    inv_diag: Vec<[f64; 9]>,
    /// How this level is formed from the one above (`None` on the finest).
    coarse: Option<Coarse>,
}

/// Each level's right-hand side, solution and residual.
struct Vectors {
    b: Vec<f64>,
    x: Vec<f64>,
    r: Vec<f64>,
}

/// The coarsest level's direct solver with its CSC copy.
struct Direct {
    csc: CscMatrix,
    /// For each coarsest block entry (block-major, 9 each), its position in `csc.values`.
    slots: Vec<usize>,
    chol: SparseCholesky,
}

/// Multigrid-preconditioned CG (see the module docs).
pub struct MultigridPcg {
    /// Relative tolerance on `‖b − A·x‖ / ‖b‖` (default `1e-10`, as `cg` and `filtered-pcg`).
    pub rel_tol: f64,
    /// Iteration cap; `0` means `max(10·n, 1000)`.
    pub max_iterations: usize,
    /// Levels are halved until at most this many nodes a side (default 16).
    pub coarsest: usize,
    /// Gauss–Seidel sweeps before and after each coarse correction (default 1).
    pub sweeps: usize,
    fixed: Vec<bool>,
    /// For each CSC entry of the analysed matrix, its place in the finest level's blocks (9 per block).
    fine_slots: Vec<usize>,
    levels: Vec<Level>,
    vectors: Vec<Vectors>,
    direct: Option<Direct>,
    cg: [Vec<f64>; 4],
    factored: bool,
}

impl Default for MultigridPcg {
    fn default() -> Self {
        MultigridPcg {
            rel_tol: 1e-10,
            max_iterations: 0,
            coarsest: 16,
            sweeps: 1,
            fixed: Vec::new(),
            fine_slots: Vec::new(),
            levels: Vec::new(),
            vectors: Vec::new(),
            direct: None,
            cg: Default::default(),
            factored: false,
        }
    }
}

/// Nodes per side of a system of `3·g²` unknowns, or the error for any other size.
pub fn grid_side(n: usize) -> Result<usize> {
    let g = (n / 3).isqrt();
    if n % 3 == 0 && g * g == n / 3 && g >= 2 {
        Ok(g)
    } else {
        Err(PbmError::InvalidSetting {
            what: "pcg-multigrid system",
            requirement: "a square grid of g×g nodes with 3 unknowns each, g ≥ 2 (the cloth)",
            value: format!("{n} unknowns"),
        })
    }
}

/// The inverse of each diagonal block (symmetric part), or an error if one is not positive definite.
fn invert_diagonal(a: &Bsr, inv: &mut [[f64; 9]]) -> Result<()> {
    for (i, out) in inv.iter_mut().enumerate() {
        let m = Matrix3::from_row_slice(&a.val[a.diag[i]]);
        let Some(chol) = (0.5 * (m + m.transpose())).cholesky() else {
            return Err(PbmError::LinearSolveFailed {
                solver: NAME,
                reason: format!("diagonal block of node {i} is not positive definite"),
            });
        };
        out.copy_from_slice(chol.inverse().as_slice()); // symmetric: column- = row-major
    }
    Ok(())
}

/// The V-cycle from level `l`: `vectors[l].x ≈ A_l⁻¹·vectors[l].b`.
fn v_cycle(levels: &[Level], vectors: &mut [Vectors], direct: &mut Direct, sweeps: usize, l: usize) -> Result<()> {
    if l + 1 == levels.len() {
        let v = &mut vectors[l];
        return direct.chol.solve(&direct.csc, &v.b, &mut v.x).map(|_| ());
    }
    let (a, inv) = (&levels[l].a, &levels[l].inv_diag);
    let (fine, rest) = vectors.split_at_mut(l + 1);
    let (f, c) = (&mut fine[l], &mut rest[0]);
    a.gauss_seidel_from_zero(inv, &f.b, &mut f.x, &mut f.r);
    if sweeps > 1 {
        for _ in 1..sweeps {
            a.gauss_seidel(inv, &f.b, &mut f.x, true);
        }
        a.mul(&f.x, &mut f.r);
        for (r, b) in f.r.iter_mut().zip(&f.b) {
            *r = b - *r;
        }
    }
    let p = &levels[l + 1].coarse.as_ref().expect("coarse level").p;
    c.b.fill(0.0);
    for (i, r) in f.r.chunks_exact(3).enumerate() {
        for k in p.row(i) {
            let (out, w) = (&mut c.b[3 * p.col[k]..3 * p.col[k] + 3], p.w[k]);
            for d in 0..3 {
                out[d] += w * r[d];
            }
        }
    }
    v_cycle(levels, vectors, direct, sweeps, l + 1)?;
    let (fine, rest) = vectors.split_at_mut(l + 1);
    let (f, c) = (&mut fine[l], &rest[0]);
    for (i, x) in f.x.chunks_exact_mut(3).enumerate() {
        for k in p.row(i) {
            let (e, w) = (&c.x[3 * p.col[k]..3 * p.col[k] + 3], p.w[k]);
            for d in 0..3 {
                x[d] += w * e[d];
            }
        }
    }
    for _ in 0..sweeps {
        a.gauss_seidel(inv, &f.b, &mut f.x, false);
    }
    Ok(())
}

impl MultigridPcg {
    /// The Galerkin level below `fine` (its pattern and the slot maps), for `gc×gc` nodes.
    fn coarse_level(fine: &Bsr, g: usize, gc: usize, dead_fine: &[bool]) -> Level {
        let p = Prolongation::bilinear(g, gc, dead_fine);
        let nf = fine.rows();
        let ncb = gc * gc;
        // B = A·P: row i's columns are P's columns of the rows of A's row i
        let mut rows: Vec<Vec<usize>> = (0..nf)
            .map(|i| {
                let mut r: Vec<usize> =
                    (fine.row_ptr[i]..fine.row_ptr[i + 1]).flat_map(|k| p.row(fine.col[k]).map(|t| p.col[t])).collect();
                r.sort_unstable();
                r.dedup();
                r
            })
            .collect();
        let ap = Bsr::from_rows(&rows);
        let mut ap_slots = Vec::new();
        for i in 0..nf {
            for k in fine.row_ptr[i]..fine.row_ptr[i + 1] {
                for t in p.row(fine.col[k]) {
                    ap_slots.push(ap.index_of(i, p.col[t]));
                }
            }
        }
        // A_c = Pᵀ·B: coarse row I gathers B's rows i with I in P's row i
        let mut crows: Vec<Vec<usize>> = vec![Vec::new(); ncb];
        for i in 0..nf {
            for t in p.row(i) {
                crows[p.col[t]].extend_from_slice(&rows[i]);
            }
        }
        let mut dead = vec![false; ncb];
        for (ic, r) in crows.iter_mut().enumerate() {
            r.push(ic);
            r.sort_unstable();
            r.dedup();
            dead[ic] = r.len() == 1;
        }
        let a = Bsr::from_rows(&crows);
        let mut a_slots = Vec::new();
        for (i, row) in rows.iter_mut().enumerate() {
            for t in p.row(i) {
                for &jc in row.iter() {
                    a_slots.push(a.index_of(p.col[t], jc));
                }
            }
        }
        let inv_diag = vec![[0.0; 9]; ncb];
        Level { a, inv_diag, coarse: Some(Coarse { p, ap, ap_slots, a_slots, dead }) }
    }

    /// `A_c = Pᵀ·A·P` into `coarse` from the values of `fine`.
    fn galerkin(fine: &Bsr, coarse: &mut Level) {
        let c = coarse.coarse.as_mut().expect("coarse level");
        let (p, ap) = (&c.p, &mut c.ap);
        ap.val.iter_mut().for_each(|v| *v = [0.0; 9]);
        let mut slot = c.ap_slots.iter();
        for k in 0..fine.col.len() {
            let v = &fine.val[k];
            for t in p.row(fine.col[k]) {
                let (out, w) = (&mut ap.val[*slot.next().expect("slot")], p.w[t]);
                for e in 0..9 {
                    out[e] += w * v[e];
                }
            }
        }
        let a = &mut coarse.a;
        a.val.iter_mut().for_each(|v| *v = [0.0; 9]);
        let mut slot = c.a_slots.iter();
        for i in 0..ap.rows() {
            for t in p.row(i) {
                let w = p.w[t];
                for k in ap.row_ptr[i]..ap.row_ptr[i + 1] {
                    let (out, v) = (&mut a.val[*slot.next().expect("slot")], &ap.val[k]);
                    for e in 0..9 {
                        out[e] += w * v[e];
                    }
                }
            }
        }
        for (i, &d) in c.dead.iter().enumerate() {
            if d {
                a.val[a.diag[i]] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
            }
        }
    }

    /// Blocks stored per level, finest first.
    pub fn blocks(&self) -> Vec<usize> {
        self.levels.iter().map(|l| l.a.col.len()).collect()
    }

    /// Levels including the finest (`coarsest` bounds the last).
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// With the finest level's values in place: the Galerkin levels, the diagonal blocks'
    /// inverses and the coarsest factorisation.
    fn setup(&mut self) -> Result<()> {
        let direct = self.direct.as_mut().ok_or_else(|| super::not_analyzed(NAME))?;
        for l in 1..self.levels.len() {
            let (above, below) = self.levels.split_at_mut(l);
            Self::galerkin(&above[l - 1].a, &mut below[0]);
        }
        for level in &mut self.levels {
            invert_diagonal(&level.a, &mut level.inv_diag)?;
            for (lo, v) in level.a.val32.iter_mut().zip(&level.a.val) {
                *lo = v.map(|e| e as f32);
            }
        }
        let last = self.levels.last().expect("a level").a.val.as_flattened();
        for (&at, &v) in direct.slots.iter().zip(last) {
            direct.csc.values[at] = v;
        }
        direct.chol.factor(&direct.csc)?;
        self.factored = true;
        Ok(())
    }
}

impl LinearSolver for MultigridPcg {
    fn name(&self) -> &'static str {
        NAME
    }

    fn set_filter(&mut self, fixed: &[bool], sliding: &[crate::linalg::constraint::SlidingConstraint]) -> Result<()> {
        if !sliding.is_empty() {
            return Err(PbmError::InvalidSetting {
                what: "solver for a model with sliding constraints",
                requirement: "filtered-pcg (pass --solver filtered-pcg)",
                value: NAME.to_string(),
            });
        }
        self.fixed = fixed.to_vec();
        Ok(())
    }

    fn analyze(&mut self, a: &CscMatrix) -> Result<()> {
        self.factored = false;
        let g = grid_side(a.n)?;
        if self.coarsest < 2 {
            return Err(PbmError::InvalidSetting {
                what: "pcg-multigrid coarsest side",
                requirement: "at least 2",
                value: self.coarsest.to_string(),
            });
        }
        // the finest level's block pattern from the CSC pattern
        let nb = g * g;
        let mut rows: Vec<Vec<usize>> = (0..nb).map(|i| vec![i]).collect();
        for j in 0..a.n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                rows[a.row_idx[k] / 3].push(j / 3);
            }
        }
        for r in &mut rows {
            r.sort_unstable();
            r.dedup();
        }
        let fine = Bsr::from_rows(&rows);
        self.fine_slots = Vec::with_capacity(a.nnz());
        for j in 0..a.n {
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                let i = a.row_idx[k];
                self.fine_slots.push(9 * fine.index_of(i / 3, j / 3) + 3 * (i % 3) + j % 3);
            }
        }
        // a node is dead (not interpolated to) when any of its dofs is pinned
        let mut dead: Vec<bool> =
            (0..nb).map(|i| self.fixed.len() == a.n && self.fixed[3 * i..3 * i + 3].iter().any(|&f| f)).collect();
        self.levels = vec![Level { inv_diag: vec![[0.0; 9]; nb], a: fine, coarse: None }];
        let mut side = g;
        while side > self.coarsest {
            let gc = side.div_ceil(2);
            let level = Self::coarse_level(&self.levels.last().expect("finest").a, side, gc, &dead);
            dead = level.coarse.as_ref().expect("coarse").dead.clone();
            self.levels.push(level);
            side = gc;
        }
        self.vectors = self
            .levels
            .iter()
            .map(|l| {
                let n = 3 * l.a.rows();
                Vectors { b: vec![0.0; n], x: vec![0.0; n], r: vec![0.0; n] }
            })
            .collect();
        // the coarsest level as CSC for sparse Cholesky
        let last = &self.levels.last().expect("a level").a;
        let mut entries = Vec::new();
        for i in 0..last.rows() {
            for k in last.row_ptr[i]..last.row_ptr[i + 1] {
                for e in 0..9 {
                    entries.push((3 * i + e / 3, 3 * last.col[k] + e % 3));
                }
            }
        }
        let csc = CscMatrix::from_pattern(3 * last.rows(), &entries);
        let slots = csc.scatter_map(&entries);
        let mut chol = SparseCholesky::default();
        chol.analyze(&csc)?;
        self.direct = Some(Direct { csc, slots, chol });
        self.cg = std::array::from_fn(|_| vec![0.0; a.n]);
        Ok(())
    }

    fn factor(&mut self, a: &CscMatrix) -> Result<()> {
        self.factored = false;
        if self.direct.is_none() {
            return Err(super::not_analyzed(NAME));
        }
        super::check_dim("matrix entries (the analysed pattern)", self.fine_slots.len(), a.nnz())?;
        super::load_slots(&self.fine_slots, a, self.levels[0].a.val.as_flattened_mut())?;
        self.setup()
    }

    fn direct_slots(&self) -> Option<&[usize]> {
        self.direct.as_ref().map(|_| self.fine_slots.as_slice())
    }

    fn direct_values(&mut self) -> &mut [f64] {
        match self.levels.first_mut() {
            Some(l) => l.a.val.as_flattened_mut(),
            None => &mut [],
        }
    }

    fn factor_direct(&mut self) -> Result<bool> {
        self.factored = false;
        if self.direct.is_none() {
            return Err(super::not_analyzed(NAME));
        }
        self.setup()?;
        Ok(true)
    }

    fn solve(&mut self, a: &CscMatrix, b: &[f64], x: &mut [f64]) -> Result<SolveInfo> {
        let n = self.cg[0].len();
        super::check_dim("matrix size", n, a.n)?;
        super::check_solve(NAME, n, self.factored, b, x)?;
        let Self { levels, vectors, direct, cg, sweeps, rel_tol, max_iterations, .. } = self;
        let direct = direct.as_mut().expect("analysed");
        let [r, z, p, q] = cg;
        let bufs = Buffers { r, z, p, q };
        let levels: &[Level] = levels;
        let fine = &levels[0].a;
        let precondition = |r: &[f64], z: &mut [f64]| {
            vectors[0].b.copy_from_slice(r);
            v_cycle(levels, vectors, direct, *sweeps, 0)?;
            z.copy_from_slice(&vectors[0].x);
            Ok(())
        };
        pcg(NAME, b, x, *rel_tol, *max_iterations, bufs, |v, out| fine.mul(v, out), precondition)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::integrators::semi_implicit::SemiImplicit;
    use crate::time::integrators::{Integrator, State, Workspace};

    #[test]
    fn hanging_cloth_steps_agree_with_sparse_cholesky() {
        // 17×17 nodes pinned along the top edge, three levels (17 → 9 → 5, Cholesky on 5²)
        let (m, lambda_min) = crate::linalg::solvers::dense_lu::testing::hanging_cloth();
        let h = 1.0 / 60.0;
        let mut mg = MultigridPcg { coarsest: 5, ..MultigridPcg::default() };
        let mut reference = Workspace::new(&m, "sparse-cholesky").unwrap();
        let mut ws = Workspace::new(&m, "sparse-lu").unwrap();
        mg.set_filter(&m.fixed, &[]).unwrap();
        mg.analyze(&ws.asm.system).unwrap();
        assert_eq!(mg.levels(), 3);
        ws.replace_solver(&m, Box::new(mg)).unwrap();
        // the error bound 1e-10·‖b‖/λ_min of CG's stopping rule (see `hanging_cloth`)
        let mut s = State::initial(&m);
        for step in 0..6 {
            let mut sr = s.clone();
            SemiImplicit.step(&m, &mut sr, h, &mut reference).unwrap();
            let st = SemiImplicit.step(&m, &mut s, h, &mut ws).unwrap();
            assert!(st.linear_iterations > 0);
            let norm_b = reference.rhs.iter().map(|v| v * v).sum::<f64>().sqrt();
            let err = s.v.iter().zip(&sr.v).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt();
            let bound = 1e-10 * norm_b / lambda_min;
            let scale = sr.v.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!(err <= bound, "step {step}: ‖Δv − Δv_chol‖ = {err:e} > {bound:e} (‖v‖ = {scale:e})");
            assert!(bound < 1e-6 * scale, "the bound must be tight: {bound:e} against ‖v‖ = {scale:e}");
            s = sr; // continue both from the reference state
        }
    }

    #[test]
    fn sizes_that_are_not_a_node_grid_are_errors() {
        for n in [0, 3, 10, 12 * 3 + 3, 3 * 15] {
            assert!(matches!(grid_side(n), Err(PbmError::InvalidSetting { .. })), "n = {n}");
        }
        assert_eq!(grid_side(3 * 64 * 64).unwrap(), 64);
        let a = CscMatrix::from_pattern(30, &[]);
        let mut s = MultigridPcg::default();
        assert!(matches!(s.analyze(&a), Err(PbmError::InvalidSetting { .. })));
        // factor and solve before analyze are errors too
        assert!(s.factor(&a).is_err());
        assert!(s.solve(&a, &[0.0; 30], &mut [0.0; 30]).is_err());
    }

    #[test]
    fn bilinear_weights_sum_to_one_and_hit_coarse_nodes() {
        for (g, gc) in [(16, 8), (17, 9), (5, 3)] {
            let p = Prolongation::bilinear(g, gc, &vec![false; g * g]);
            for i in 0..g * g {
                let s: f64 = p.row(i).map(|k| p.w[k]).sum();
                assert!((s - 1.0).abs() < 1e-14, "row {i} of {g}→{gc}: {s}");
            }
            // corners coincide with coarse corners
            assert_eq!(p.row(0).map(|k| (p.col[k], p.w[k])).collect::<Vec<_>>(), vec![(0, 1.0)]);
            let last = g * g - 1;
            assert_eq!(p.row(last).map(|k| (p.col[k], p.w[k])).collect::<Vec<_>>(), vec![(gc * gc - 1, 1.0)]);
        }
    }
}
