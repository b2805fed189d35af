//! Assembly of the Jacobians and of the implicit system matrix `A = α·M − β·∂F/∂ẏ − γ·∂F/∂y`.
//!
//! The pattern of every force (and of the mass) is collected once per run, the union is analysed
//! into one [`CscMatrix`], and scatter maps from each triplet to its value slot are precomputed,
//! so refilling the matrix each evaluation is a single pass with no search and no allocation.
//! Fixed degrees of freedom get identity rows and columns (elimination that keeps symmetry).

use crate::linalg::sparse::{CscMatrix, Triplets};
use crate::model::Model;
use std::ops::Range;

/// Jacobian and system-matrix storage for one model, built once per run.
pub struct Assembly {
    /// `∂F/∂y` of all forces, concatenated in force order.
    pub dfdy: Triplets,
    /// `∂F/∂ẏ` of all forces, concatenated in force order.
    pub dfdv: Triplets,
    /// The mass matrix entries.
    pub mass: Triplets,
    /// Each force's slice of `dfdy.values` and `dfdv.values`.
    pub force_ranges: Vec<(Range<usize>, Range<usize>)>,
    /// The system matrix (pattern = mass ∪ ∂F/∂y ∪ ∂F/∂ẏ ∪ diagonal).
    pub system: CscMatrix,
    map_y: Vec<usize>,
    map_v: Vec<usize>,
    map_m: Vec<usize>,
    /// Value slots of the system matrix in a fixed row or column: (slot, is diagonal).
    fixed_slots: Vec<(usize, bool)>,
    mass_filled: bool,
    /// The composed maps into a solver's own storage, once [`connect_direct`](Self::connect_direct).
    direct: Option<Direct>,
}

/// Scatter maps composed with a solver's `direct_slots`: `(entry, target slot)` pairs for each
/// source, the first contribution to each slot in `set` (written with `=`, so nothing needs
/// zeroing first) and the others in `add`. Entries the solver does not read are left out.
struct Direct {
    set: [Vec<(u32, u32)>; 3],
    add: [Vec<(u32, u32)>; 3],
    /// Target slots in a fixed row or column: (slot, is diagonal).
    fixed: Vec<(u32, bool)>,
    /// Target slot of every entry of `dfdy` and of `dfdv` ([`NO_ENTRY`] where the solver does
    /// not read it), for [`assemble_fused`](Assembly::assemble_fused).
    entry_y: Vec<u32>,
    entry_v: Vec<u32>,
    /// Each force's entries in groups of nine (its 3×3 blocks), described by slot structure.
    blocks_y: Vec<Vec<BlockSlots>>,
    blocks_v: Vec<Vec<BlockSlots>>,
    /// Per force: its `∂F/∂y` and `∂F/∂ẏ` entries land in the same slots (the same declared patterns).
    same_yv: Vec<bool>,
    /// Whether the solver reads only the lower triangle (a symmetric solver).
    lower_only: bool,
    /// Per force, [`dense_layouts`] of its `∂F/∂y` entries.
    dense: Vec<Vec<DenseLayout>>,
    /// The mass entries `set[0]` then `add[0]` as runs `(k, t, len)`: entries `k .. k + len`
    /// land in slots `t .. t + len` (a dense mass block column is one run).
    mass_runs: Vec<(u32, u32, u32)>,
}

impl Direct {
    /// `target[t] += α·mass[k]` for the mass entries, run by run (the same additions in the same
    /// order as entry by entry; a run is one slice operation).
    fn add_mass(&self, alpha: f64, mass: &[f64], target: &mut [f64]) {
        for &(k, t, len) in &self.mass_runs {
            let (k, t, len) = (k as usize, t as usize, len as usize);
            for (x, &m) in target[t..t + len].iter_mut().zip(&mass[k..k + len]) {
                *x += alpha * m;
            }
        }
    }
}

/// The pairs `(k, t)` grouped into runs of consecutive `k` and `t`.
fn runs(pairs: impl Iterator<Item = (u32, u32)>) -> Vec<(u32, u32, u32)> {
    let mut out: Vec<(u32, u32, u32)> = Vec::new();
    for (k, t) in pairs {
        match out.last_mut() {
            Some((k0, t0, len)) if *k0 as u64 + *len as u64 == k as u64 && *t0 as u64 + *len as u64 == t as u64 => {
                *len += 1
            }
            _ => out.push((k, t, 1)),
        }
    }
    out
}

/// `(base, stride)` if the slots `s` of `n²` entries `k = c·n + r` (a dense column-major
/// pattern) are all read and entry `(r, c)` lands at `base + c·stride + r`.
fn dense_layout(s: &[u32]) -> Option<(u32, u32)> {
    let n = s.len().isqrt();
    if n == 0 || n * n != s.len() {
        return None;
    }
    let base = s[0];
    let stride = if n > 1 { s[n].checked_sub(base)? } else { 0 };
    let fits = s.chunks_exact(n).enumerate().all(|(c, col)| {
        col.iter()
            .enumerate()
            .all(|(r, &t)| t != NO_ENTRY && t as u64 == base as u64 + c as u64 * stride as u64 + r as u64)
    });
    fits.then_some((base, stride))
}

/// A force's pattern read as `blocks.len()` dense `n × n` blocks: [`dense_layout`] of each.
#[derive(Debug, Clone, PartialEq)]
struct DenseLayout {
    n: usize,
    blocks: Vec<(u32, u32)>,
}

/// Every way the slots `s` split into `k ≤ 16` equal dense blocks (a bundle of strands declares
/// one block per strand; blocks stored one after another also read as fewer larger ones, so the
/// force asks for its own block size in [`SystemPart::dense_block`]).
fn dense_layouts(s: &[u32]) -> Vec<DenseLayout> {
    let mut out = Vec::new();
    for k in 1..=16.min(s.len()) {
        let m = s.len() / k;
        if m * k != s.len() || m.isqrt().pow(2) != m {
            continue;
        }
        if let Some(blocks) = s.chunks_exact(m).map(dense_layout).collect::<Option<Vec<_>>>() {
            out.push(DenseLayout { n: m.isqrt(), blocks });
        }
    }
    out
}

/// Where nine consecutive entries `k + 3c + r` (a 3×3 block, column-major) land in a solver's
/// storage: found once per run, so adding a block needs no per-entry slot lookups. Column `c`
/// of the block starts at `base + col[c]` (`col = [0, s₁, s₁ + s₂]`): in compressed-column
/// storage with a node's three unknowns consecutive (as the orderings keep them) the block's
/// three rows are consecutive in each column, and the columns lie one column length apart.
#[derive(Debug, Clone, Copy, PartialEq)]
enum BlockSlots {
    /// None is read (the upper triangle of a symmetric solver).
    Skip,
    /// All nine are read, entry `(r, c)` at `base + col[c] + r`.
    Full { base: u32, s1: u32, s2: u32 },
    /// All nine are read, transposed: entry `(r, c)` at `base + col[r] + c` (an off-diagonal
    /// block that the ordering moved to the other triangle).
    Transposed { base: u32, s1: u32, s2: u32 },
    /// The lower triangle `r ≥ c` is read (a diagonal block), entry `(r, c)` at `base + col[c] + r`.
    Lower { base: u32, s1: u32, s2: u32 },
    /// Anything else: the per-entry slots.
    Entries,
}

impl BlockSlots {
    /// The structure of the slots `s` of nine entries.
    fn of(s: &[u32]) -> BlockSlots {
        let read = |e: usize| s[e] != NO_ENTRY;
        if s.iter().all(|&t| t == NO_ENTRY) {
            return BlockSlots::Skip;
        }
        let fits = |base: i64, col: [i64; 3], lower: bool, transposed: bool| {
            col[1] >= 0
                && col[2] >= col[1]
                && (0..9).all(|e| {
                    let (r, c) = if transposed { (e / 3, e % 3) } else { (e % 3, e / 3) };
                    if lower && r < c {
                        !read(e)
                    } else {
                        read(e) && s[e] as i64 == base + col[c] + r as i64
                    }
                })
        };
        let at = |e: usize| s[e] as i64;
        let base = at(0);
        let pack = |col: [i64; 3]| (base as u32, col[1] as u32, (col[2] - col[1]) as u32);
        if s.iter().all(|&t| t != NO_ENTRY) {
            let col = [0, at(3) - base, at(6) - base];
            if fits(base, col, false, false) {
                let (base, s1, s2) = pack(col);
                return BlockSlots::Full { base, s1, s2 };
            }
            let col = [0, at(1) - base, at(2) - base];
            if fits(base, col, false, true) {
                let (base, s1, s2) = pack(col);
                return BlockSlots::Transposed { base, s1, s2 };
            }
        } else if read(0) && read(4) && read(8) {
            // the diagonal entries (c, c) at base + col[c] + c
            let col = [0, at(4) - base - 1, at(8) - base - 2];
            if fits(base, col, true, false) {
                let (base, s1, s2) = pack(col);
                return BlockSlots::Lower { base, s1, s2 };
            }
        }
        BlockSlots::Entries
    }
}

/// The mark in a [`SystemPart`]'s slot maps of an entry the solver does not read.
pub const NO_ENTRY: u32 = u32::MAX;

/// The right-hand-side product `out += s·(∂F/∂y·xy + ∂F/∂ẏ·xv)` of an implicit stage.
pub struct Product<'a> {
    pub s: f64,
    pub xy: &'a [f64],
    pub xv: &'a [f64],
    pub out: &'a mut [f64],
}

impl Product<'_> {
    /// The same product, borrowed for one force.
    pub fn reborrow(&mut self) -> Product<'_> {
        Product { s: self.s, xy: self.xy, xv: self.xv, out: &mut *self.out }
    }
}

/// One force's view of the system `A = α·M − β·∂F/∂ẏ − γ·∂F/∂y` while it is assembled straight
/// into a solver's storage (see `Force::add_force_and_system`): entries are numbered as in the
/// force's declared patterns and land, scaled by `−γ` or `−β`, in the slots the assembly
/// composed once per run.
pub struct SystemPart<'a> {
    target: &'a mut [f64],
    slots_y: &'a [u32],
    slots_v: &'a [u32],
    blocks_y: &'a [BlockSlots],
    blocks_v: &'a [BlockSlots],
    scale_y: f64,
    scale_v: f64,
    /// `∂F/∂y` entry `k` and `∂F/∂ẏ` entry `k` land in the same slot.
    same_yv: bool,
    /// `(base, stride)` of each block if this force's `∂F/∂y` pattern is one dense column-major
    /// block or several equal ones, stored with consecutive rows (see [`SystemPart::dense_block`]).
    dense: &'a [DenseLayout],
    /// `α` for a force that adds its strands' `α·M` itself
    /// ([`Force::mass_block`](crate::model::force::Force::mass_block), when [`Assembly::assemble_fused_with_mass`] lets the forces add the mass; see
    /// [`DenseBlock::scale_m`]), else 0.
    scale_m: f64,
    /// For such a force: the mass is read again at this state after the pass (the later
    /// iterations' residuals), so it keeps it at hand. False for all other forces.
    pub keep_mass: bool,
    /// The right-hand-side product to add in the same pass, when the stage asks for one.
    pub product: Option<Product<'a>>,
    /// The solver reads only entries `(row, col)` with `row ≥ col`: a force whose blocks are
    /// symmetric (`∂Fₚ/∂x_q = (∂F_q/∂xₚ)ᵀ`) need only form those and use their transposes in
    /// the product.
    pub lower_only: bool,
}

impl SystemPart<'_> {
    /// Add `sign·m` (a 3×3 block, column-major) as block `b` of this force's `∂F/∂y` pattern
    /// (its entries `9b..9b + 9`).
    #[inline(always)]
    pub fn add_block_y(&mut self, b: usize, m: &[f64; 9], sign: f64) {
        add_block(self.target, self.blocks_y, self.slots_y, b, sign * self.scale_y, m);
    }

    /// Add `sign·m` (a 3×3 block, column-major) as block `b` of this force's `∂F/∂ẏ` pattern.
    #[inline(always)]
    pub fn add_block_v(&mut self, b: usize, m: &[f64; 9], sign: f64) {
        add_block(self.target, self.blocks_v, self.slots_v, b, sign * self.scale_v, m);
    }

    /// [`add_block_y`](Self::add_block_y) of `my` and [`add_block_v`](Self::add_block_v) of
    /// `mv` (sign 1): one pass over the slots when both patterns share them.
    #[inline(always)]
    pub fn add_block_yv(&mut self, b: usize, my: &[f64; 9], mv: &[f64; 9]) {
        if !self.same_yv {
            self.add_block_y(b, my, 1.0);
            self.add_block_v(b, mv, 1.0);
            return;
        }
        // a zero scale contributes nothing (as in `add_block`)
        let (sy, sv) = (self.scale_y, self.scale_v);
        let m: [f64; 9] = std::array::from_fn(|e| {
            (if sy == 0.0 { 0.0 } else { sy * my[e] }) + (if sv == 0.0 { 0.0 } else { sv * mv[e] })
        });
        add_block(self.target, self.blocks_y, self.slots_y, b, 1.0, &m);
    }

    /// The scales `(−γ, −β)` that [`add_block_y`](Self::add_block_y) and
    /// [`add_block_v`](Self::add_block_v) apply, and whether both patterns share their slots
    /// (then [`add_block_scaled`](Self::add_block_scaled) adds a block already combined as
    /// `−γ·∂Fₐ/∂x_b − β·∂Fₐ/∂ẋ_b`).
    #[inline(always)]
    pub fn scales(&self) -> (f64, f64, bool) {
        (self.scale_y, self.scale_v, self.same_yv)
    }

    /// Add `m`, a block already scaled (see [`scales`](Self::scales)), as block `b` of this
    /// force's shared `∂F/∂y`, `∂F/∂ẏ` pattern. Only when the patterns share their slots.
    #[inline(always)]
    pub fn add_block_scaled(&mut self, b: usize, m: &[f64; 9]) {
        debug_assert!(self.same_yv);
        add_block(self.target, self.blocks_y, self.slots_y, b, 1.0, m);
    }

    /// Add `sign·values` as the `∂F/∂y` entries `k, k + 1, ...` of this force.
    #[inline]
    pub fn add_y(&mut self, k: usize, values: &[f64], sign: f64) {
        add_entries(self.target, &self.slots_y[k..k + values.len()], sign * self.scale_y, values);
    }

    /// Add `sign·values` as the `∂F/∂ẏ` entries `k, k + 1, ...` of this force.
    #[inline]
    pub fn add_v(&mut self, k: usize, values: &[f64], sign: f64) {
        add_entries(self.target, &self.slots_v[k..k + values.len()], sign * self.scale_v, values);
    }
}

/// A force's dense `n × n` pattern blocks (block `b`'s entries `k = b·n² + c·n + r`,
/// column-major, the same for `∂F/∂y` and `∂F/∂ẏ`) as they lie in a solver's storage: entry
/// `(r, c)` of block `b` at `target[base + c·stride + r]` with `(base, stride) = layout[b]` (see
/// [`SystemPart::dense_block`]).
pub struct DenseBlock<'b> {
    pub target: &'b mut [f64],
    pub layout: &'b [(u32, u32)],
    /// `−γ` and `−β`: `A += scale_y·∂F/∂y + scale_v·∂F/∂ẏ`.
    pub scale_y: f64,
    pub scale_v: f64,
    /// `α`: a force that adds its strands' mass ([`Force::mass_block`](crate::model::force::Force::mass_block))
    /// adds `scale_m·M` too (0: the assembly adds the mass).
    pub scale_m: f64,
    pub product: Option<Product<'b>>,
}

impl SystemPart<'_> {
    /// The solver's storage of this force's pattern when it is dense `n × n` blocks (one, or
    /// one per strand of a bundle), each stored column by column with consecutive rows (a dense
    /// LU block: every entry read, entry `(r, c)` at `base + c·stride + r`), and `∂F/∂ẏ` is
    /// either declared on the same entries (`with_v`) or not at all; `None` otherwise (the force
    /// then takes the general path). (The layout is found once per run, in `connect_direct`.)
    pub fn dense_block(&mut self, n: usize, with_v: bool) -> Option<DenseBlock<'_>> {
        let layout = dense_fit(self.dense, self.same_yv, !self.slots_v.is_empty(), n, with_v)?;
        Some(DenseBlock {
            target: &mut *self.target,
            layout: &layout.blocks,
            scale_y: self.scale_y,
            scale_v: self.scale_v,
            scale_m: self.scale_m,
            product: self.product.as_mut().map(|p| p.reborrow()),
        })
    }
}

/// The layout of a force's pattern as dense `n × n` blocks, if it has one and `∂F/∂ẏ` is either
/// on the same entries (`with_v`) or absent (see [`SystemPart::dense_block`]).
fn dense_fit(dense: &[DenseLayout], same_yv: bool, has_v: bool, n: usize, with_v: bool) -> Option<&DenseLayout> {
    let layout = dense.iter().find(|d| d.n == n)?;
    if (with_v && !same_yv) || (!with_v && has_v) {
        return None;
    }
    Some(layout)
}

/// `add_entries` for block `b` (entries `9b..9b + 9`), through the block's slot structure.
#[inline(always)]
fn add_block(target: &mut [f64], blocks: &[BlockSlots], slots: &[u32], b: usize, scale: f64, m: &[f64; 9]) {
    if scale == 0.0 {
        return;
    }
    let k = 9 * b;
    match blocks.get(b).copied().unwrap_or(BlockSlots::Entries) {
        BlockSlots::Skip => {}
        BlockSlots::Full { base, s1, s2 } => {
            let at = column_starts(base, s1, s2);
            for c in 0..3 {
                let t = &mut target[at[c]..at[c] + 3];
                t[0] += scale * m[3 * c];
                t[1] += scale * m[3 * c + 1];
                t[2] += scale * m[3 * c + 2];
            }
        }
        BlockSlots::Transposed { base, s1, s2 } => {
            let at = column_starts(base, s1, s2);
            for r in 0..3 {
                let t = &mut target[at[r]..at[r] + 3];
                t[0] += scale * m[r];
                t[1] += scale * m[3 + r];
                t[2] += scale * m[6 + r];
            }
        }
        BlockSlots::Lower { base, s1, s2 } => {
            let at = column_starts(base, s1, s2);
            let t = &mut target[at[0]..at[0] + 3];
            t[0] += scale * m[0];
            t[1] += scale * m[1];
            t[2] += scale * m[2];
            let t = &mut target[at[1] + 1..at[1] + 3];
            t[0] += scale * m[4];
            t[1] += scale * m[5];
            target[at[2] + 2] += scale * m[8];
        }
        BlockSlots::Entries => add_entries(target, &slots[k..k + 9], scale, m),
    }
}

/// Where the three columns of a block start: `base + [0, s₁, s₁ + s₂]`.
#[inline(always)]
fn column_starts(base: u32, s1: u32, s2: u32) -> [usize; 3] {
    let (b, s1, s2) = (base as usize, s1 as usize, s2 as usize);
    [b, b + s1, b + s1 + s2]
}

/// `target[slot] += scale·value` for the read slots; nothing for a zero scale (as `assemble`
/// skips a source whose scale is zero, so a non-finite Jacobian there leaves no trace).
#[inline]
fn add_entries(target: &mut [f64], slots: &[u32], scale: f64, values: &[f64]) {
    if scale == 0.0 {
        return;
    }
    for (&t, &x) in slots.iter().zip(values) {
        if t != NO_ENTRY {
            target[t as usize] += scale * x;
        }
    }
}

impl Assembly {
    /// Analyse the model's patterns (once per run).
    pub fn new(model: &Model) -> Assembly {
        let n = model.ndof();
        let (mut py, mut pv) = (Vec::new(), Vec::new());
        let mut force_ranges = Vec::with_capacity(model.forces.len());
        for f in &model.forces {
            let (y0, v0) = (py.len(), pv.len());
            f.jacobian_pattern(&mut py, &mut pv);
            force_ranges.push((y0..py.len(), v0..pv.len()));
        }
        let mut pm = Vec::new();
        model.mass.pattern(&mut pm);
        let all: Vec<(usize, usize)> = pm.iter().chain(&py).chain(&pv).copied().collect();
        let system = CscMatrix::from_pattern(n, &all);
        let map_y = system.scatter_map(&py);
        let map_v = system.scatter_map(&pv);
        let map_m = system.scatter_map(&pm);
        let mut fixed_slots = Vec::new();
        if model.has_fixed() {
            for j in 0..n {
                for k in system.col_ptr[j]..system.col_ptr[j + 1] {
                    let i = system.row_idx[k];
                    if model.fixed[i] || model.fixed[j] {
                        fixed_slots.push((k, i == j));
                    }
                }
            }
        }
        let tri = |p: Vec<(usize, usize)>| {
            let len = p.len();
            Triplets { pattern: p, values: vec![0.0; len] }
        };
        Assembly {
            dfdy: tri(py),
            dfdv: tri(pv),
            mass: tri(pm),
            force_ranges,
            system,
            map_y,
            map_v,
            map_m,
            fixed_slots,
            mass_filled: false,
            direct: None,
        }
    }

    /// Compose the scatter maps with a solver's [`direct_slots`](crate::linalg::solvers::LinearSolver::direct_slots)
    /// (one target index per entry of `system`, `NO_SLOT` for entries it does not read), so that
    /// [`assemble_direct`](Self::assemble_direct) writes `A` straight into the solver's storage.
    /// Returns false (and stays on the CSC path) if the slots do not fit the pattern or `u32`.
    pub fn connect_direct(&mut self, slots: &[usize]) -> bool {
        use crate::linalg::solvers::NO_SLOT;
        self.direct = None;
        if slots.len() != self.system.nnz() || self.system.nnz() > u32::MAX as usize {
            return false;
        }
        let top = slots.iter().filter(|&&t| t != NO_SLOT).max().map_or(0, |&t| t + 1);
        if top > u32::MAX as usize || self.dfdy.values.len().max(self.dfdv.values.len()) > u32::MAX as usize {
            return false;
        }
        let mut seen = vec![false; top];
        let entries = |map: &[usize]| -> Vec<u32> {
            map.iter().map(|&slot| if slots[slot] == NO_SLOT { NO_ENTRY } else { slots[slot] as u32 }).collect()
        };
        let (entry_y, entry_v) = (entries(&self.map_y), entries(&self.map_v));
        let blocks = |entry: &[u32], ranges: &mut dyn Iterator<Item = Range<usize>>| -> Vec<Vec<BlockSlots>> {
            ranges.map(|r| entry[r].chunks_exact(9).map(BlockSlots::of).collect()).collect()
        };
        let blocks_y = blocks(&entry_y, &mut self.force_ranges.iter().map(|(ry, _)| ry.clone()));
        let blocks_v = blocks(&entry_v, &mut self.force_ranges.iter().map(|(_, rv)| rv.clone()));
        let same_yv = self.force_ranges.iter().map(|(ry, rv)| entry_y[ry.clone()] == entry_v[rv.clone()]).collect();
        let dense = self.force_ranges.iter().map(|(ry, _)| dense_layouts(&entry_y[ry.clone()])).collect();
        let lower_only = (0..self.system.n).all(|j| {
            (self.system.col_ptr[j]..self.system.col_ptr[j + 1])
                .all(|k| self.system.row_idx[k] >= j || slots[k] == NO_SLOT)
        });
        let mut d = Direct {
            set: Default::default(),
            add: Default::default(),
            fixed: Vec::new(),
            entry_y,
            entry_v,
            blocks_y,
            blocks_v,
            same_yv,
            lower_only,
            dense,
            mass_runs: Vec::new(),
        };
        for (src, map) in [&self.map_m, &self.map_v, &self.map_y].into_iter().enumerate() {
            for (k, &slot) in map.iter().enumerate() {
                let t = slots[slot];
                if t == NO_SLOT {
                    continue;
                }
                let list = if seen[t] { &mut d.add[src] } else { &mut d.set[src] };
                seen[t] = true;
                list.push((k as u32, t as u32));
            }
        }
        for &(slot, diag) in &self.fixed_slots {
            if slots[slot] != NO_SLOT {
                d.fixed.push((slots[slot] as u32, diag));
            }
        }
        d.mass_runs = runs(d.set[0].iter().chain(&d.add[0]).copied());
        self.direct = Some(d);
        true
    }

    /// Back to the CSC path (for a solver without storage of its own).
    pub fn disconnect_direct(&mut self) {
        self.direct = None;
    }

    /// Whether [`connect_direct`](Self::connect_direct) succeeded.
    pub fn has_direct(&self) -> bool {
        self.direct.is_some()
    }

    /// [`assemble`](Self::assemble) into the connected solver's storage `target` instead of
    /// `system` (which is left as it was). Slots of `target` that no entry reaches are not
    /// touched. Does nothing unless connected.
    pub fn assemble_direct(&self, alpha: f64, beta: f64, gamma: f64, target: &mut [f64]) {
        let Some(d) = &self.direct else { return };
        let sources = [(&self.mass.values, alpha), (&self.dfdv.values, -beta), (&self.dfdy.values, -gamma)];
        for (src, &(values, scale)) in sources.iter().enumerate() {
            // a zero scale contributes exact zeros (as `assemble` skips the source)
            let (values, scale): (&[f64], f64) = if scale == 0.0 { (&[], 0.0) } else { (values, scale) };
            for &(k, t) in &d.set[src] {
                target[t as usize] = values.get(k as usize).map_or(0.0, |&x| scale * x);
            }
            if !values.is_empty() {
                for &(k, t) in &d.add[src] {
                    target[t as usize] += scale * values[k as usize];
                }
            }
        }
        for &(t, diag) in &d.fixed {
            target[t as usize] = if diag { 1.0 } else { 0.0 };
        }
    }

    /// [`assemble_direct`](Self::assemble_direct) with the forces evaluated on the way, one pass
    /// per force: `target = α·M − β·∂F/∂ẏ − γ·∂F/∂y` at `(y, ẏ, t)`, `f = F(y, ẏ, t)` when given,
    /// and `product.out += s·(∂F/∂y·xy + ∂F/∂ẏ·xv)` when given. Forces with a fast path
    /// (`Force::add_force_and_system`) skip the triplet buffers, whose values are then stale until
    /// the next [`eval_jacobians`](Self::eval_jacobians); the others go through them. `target` is
    /// zeroed first (the solver keeps zeros in the slots no entry reaches). The mass must have
    /// been evaluated. Does nothing unless connected.
    pub fn assemble_fused(
        &mut self,
        model: &Model,
        state: (&[f64], &[f64], f64),
        f: Option<&mut [f64]>,
        coeffs: (f64, f64, f64),
        product: Option<Product<'_>>,
        target: &mut [f64],
    ) {
        self.fused(model, state, f, coeffs, (0.0, false), product, target);
    }

    /// [`assemble_fused`](Self::assemble_fused) with `α·M` at the state `(y, ẏ)` itself,
    /// not evaluated before: added by the forces that share their pass with the mass
    /// ([`Mass::added_by_forces`](crate::model::mass::Mass::added_by_forces)) when each of them reaches
    /// the solver's storage as dense blocks, so the mass matrix is neither copied out nor added
    /// again; otherwise evaluated after the forces ([`eval_mass_at`](Self::eval_mass_at), which
    /// then reads a shared pass) and added. With `evaluate`, `M` is evaluated into the
    /// assembly's mass values in either case (the forces keep it at hand for that); returns
    /// whether it was (else those values are not this state's). Does nothing unless connected.
    #[allow(clippy::too_many_arguments)]
    pub fn assemble_fused_with_mass(
        &mut self,
        model: &Model,
        state: (&[f64], &[f64], f64),
        f: Option<&mut [f64]>,
        (alpha, beta, gamma): (f64, f64, f64),
        product: Option<Product<'_>>,
        target: &mut [f64],
        evaluate: bool,
    ) -> bool {
        let Some(d) = &self.direct else { return false };
        let by_forces = alpha != 0.0
            && model.mass.added_by_forces()
            && model.forces.iter().enumerate().all(|(i, force)| match force.mass_block() {
                None => true,
                Some((n, with_v)) => {
                    dense_fit(&d.dense[i], d.same_yv[i], !self.force_ranges[i].1.is_empty(), n, with_v).is_some()
                }
            });
        if by_forces {
            self.fused(model, state, f, (0.0, beta, gamma), (alpha, evaluate), product, target);
            if evaluate {
                self.eval_mass_at(model, state.0, state.1);
            }
            return evaluate;
        }
        self.fused(model, state, f, (0.0, beta, gamma), (0.0, false), product, target);
        self.eval_mass_at(model, state.0, state.1);
        self.add_mass_direct(alpha, target);
        true
    }

    #[allow(clippy::too_many_arguments)]
    fn fused(
        &mut self,
        model: &Model,
        (y, v, t): (&[f64], &[f64], f64),
        mut f: Option<&mut [f64]>,
        (alpha, beta, gamma): (f64, f64, f64),
        (scale_m, keep_mass): (f64, bool),
        mut product: Option<Product<'_>>,
        target: &mut [f64],
    ) {
        let Some(d) = &self.direct else { return };
        target.iter_mut().for_each(|x| *x = 0.0);
        if let Some(f) = f.as_deref_mut() {
            f.iter_mut().for_each(|x| *x = 0.0);
        }
        if alpha != 0.0 {
            d.add_mass(alpha, &self.mass.values, target);
        }
        for (i, (force, (ry, rv))) in model.forces.iter().zip(&self.force_ranges).enumerate() {
            // (the mass's scale only for the forces that add it)
            let adds_mass = scale_m != 0.0 && force.mass_block().is_some();
            let mut part = SystemPart {
                target: &mut *target,
                slots_y: &d.entry_y[ry.clone()],
                slots_v: &d.entry_v[rv.clone()],
                blocks_y: &d.blocks_y[i],
                blocks_v: &d.blocks_v[i],
                scale_y: -gamma,
                scale_v: -beta,
                scale_m: if adds_mass { scale_m } else { 0.0 },
                keep_mass: adds_mass && keep_mass,
                same_yv: d.same_yv[i],
                dense: &d.dense[i],
                product: product.as_mut().map(|p| p.reborrow()),
                lower_only: d.lower_only,
            };
            if force.add_force_and_system(y, v, t, f.as_deref_mut(), &mut part) {
                continue;
            }
            let (dy, dv) = (&mut self.dfdy.values[ry.clone()], &mut self.dfdv.values[rv.clone()]);
            match f.as_deref_mut() {
                Some(f) => force.add_force_and_jacobians(y, v, t, f, dy, dv),
                None => force.jacobians(y, v, t, dy, dv),
            }
            if let Some(p) = part.product.as_mut() {
                force.add_jacobian_product(
                    self.dfdy.slice(ry.clone()),
                    self.dfdv.slice(rv.clone()),
                    p.s,
                    p.xy,
                    p.xv,
                    p.out,
                );
            }
            part.add_y(0, &self.dfdy.values[ry.clone()], 1.0);
            part.add_v(0, &self.dfdv.values[rv.clone()], 1.0);
        }
        for &(t, diag) in &d.fixed {
            target[t as usize] = if diag { 1.0 } else { 0.0 };
        }
    }

    /// Add `α·M` (the last [`eval_mass`](Self::eval_mass)) into the connected solver's storage
    /// `target`, after an [`assemble_fused`](Self::assemble_fused) with `α = 0` (fixed rows and
    /// columns stay identity). Does nothing unless connected.
    pub fn add_mass_direct(&self, alpha: f64, target: &mut [f64]) {
        let Some(d) = &self.direct else { return };
        d.add_mass(alpha, &self.mass.values, target);
        for &(t, diag) in &d.fixed {
            target[t as usize] = if diag { 1.0 } else { 0.0 };
        }
    }

    /// `f = F(y, ẏ, t)` and every force's `∂F/∂y`, `∂F/∂ẏ` at the same state, one pass per force
    /// (`Force::add_force_and_jacobians`).
    pub fn eval_force_and_jacobians(&mut self, model: &Model, y: &[f64], v: &[f64], t: f64, f: &mut [f64]) {
        f.iter_mut().for_each(|x| *x = 0.0);
        for (force, (ry, rv)) in model.forces.iter().zip(&self.force_ranges) {
            force.add_force_and_jacobians(
                y,
                v,
                t,
                f,
                &mut self.dfdy.values[ry.clone()],
                &mut self.dfdv.values[rv.clone()],
            );
        }
    }

    /// Add `s·(∂F/∂y·xy + ∂F/∂ẏ·xv)` into `out` from the last Jacobian evaluation, force by force
    /// (`Force::add_jacobian_product`).
    pub fn add_jacobian_product(&self, model: &Model, s: f64, xy: &[f64], xv: &[f64], out: &mut [f64]) {
        for (force, (ry, rv)) in model.forces.iter().zip(&self.force_ranges) {
            force.add_jacobian_product(self.dfdy.slice(ry.clone()), self.dfdv.slice(rv.clone()), s, xy, xv, out);
        }
    }

    /// Evaluate every force's `∂F/∂y` and `∂F/∂ẏ` at `(y, ẏ, t)` into `dfdy`, `dfdv`.
    pub fn eval_jacobians(&mut self, model: &Model, y: &[f64], v: &[f64], t: f64) {
        for (f, (ry, rv)) in model.forces.iter().zip(&self.force_ranges) {
            f.jacobians(y, v, t, &mut self.dfdy.values[ry.clone()], &mut self.dfdv.values[rv.clone()]);
        }
    }

    /// Evaluate `M(y)` (only once if the mass does not depend on the state).
    pub fn eval_mass(&mut self, model: &Model, y: &[f64]) {
        if !self.mass_filled || model.mass.depends_on_state() {
            model.mass.fill(y, &mut self.mass.values);
            self.mass_filled = true;
        }
    }

    /// [`eval_mass`](Self::eval_mass) at the state `(y, ẏ)` whose forces are evaluated next
    /// (`Mass::fill_at`).
    pub fn eval_mass_at(&mut self, model: &Model, y: &[f64], v: &[f64]) {
        if !self.mass_filled || model.mass.depends_on_state() {
            model.mass.fill_at(y, v, &mut self.mass.values);
            self.mass_filled = true;
        }
    }

    /// `system = α·M − β·∂F/∂ẏ − γ·∂F/∂y` from the last evaluations, with identity rows and
    /// columns for fixed degrees of freedom.
    pub fn assemble(&mut self, alpha: f64, beta: f64, gamma: f64) {
        let vals = &mut self.system.values;
        vals.iter_mut().for_each(|x| *x = 0.0);
        for (&slot, &m) in self.map_m.iter().zip(&self.mass.values) {
            vals[slot] += alpha * m;
        }
        if beta != 0.0 {
            for (&slot, &d) in self.map_v.iter().zip(&self.dfdv.values) {
                vals[slot] -= beta * d;
            }
        }
        if gamma != 0.0 {
            for (&slot, &k) in self.map_y.iter().zip(&self.dfdy.values) {
                vals[slot] -= gamma * k;
            }
        }
        for &(slot, diag) in &self.fixed_slots {
            vals[slot] = if diag { 1.0 } else { 0.0 };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::solvers::sparse_cholesky::{Ordering, SparseCholesky, Variant};
    use crate::linalg::solvers::{banded_cholesky::BandedCholesky, LinearSolver, NO_SLOT};
    use crate::time::integrators::Workspace;

    /// A perturbed initial state of `model` (stretched, moving springs).
    fn perturbed(model: &Model) -> (Vec<f64>, Vec<f64>) {
        let y: Vec<f64> = model.y0.iter().enumerate().map(|(i, &x)| x + 0.01 * (i as f64 * 1.7).sin()).collect();
        let v: Vec<f64> = (0..model.ndof()).map(|i| (i as f64 * 0.3).cos()).collect();
        (y, v)
    }

    /// The Jacobians of `model` at the perturbed state.
    fn evaluated(model: &Model) -> Assembly {
        let mut asm = Assembly::new(model);
        let (y, v) = perturbed(model);
        asm.eval_jacobians(model, &y, &v, 0.0);
        asm.eval_mass(model, &y);
        asm
    }

    #[test]
    fn direct_band_and_sparse_cholesky_assembly_equal_the_csc_assembly_on_every_model() {
        // pinned dofs (cloth, strand), damped and undamped springs, bending and contact terms
        let cases = crate::physics::models::CATALOGUE
            .iter()
            .flat_map(|i| [(i, "block-tridiagonal"), (i, "banded-cholesky"), (i, "sparse-cholesky")]);
        let mut block_tridiagonal_models = 0;
        for (info, solver) in cases {
            let model = crate::physics::models::build_small(info).unwrap();
            let mut asm = evaluated(&model);
            let mut band: Box<dyn LinearSolver> = match solver {
                "block-tridiagonal" if !crate::linalg::solvers::block_tridiagonal::fits(&asm.system) => continue,
                "block-tridiagonal" => {
                    block_tridiagonal_models += 1;
                    Box::new(crate::linalg::solvers::block_tridiagonal::BlockTridiagonal::default())
                }
                "banded-cholesky" => Box::new(BandedCholesky::default()),
                _ => Box::new(crate::linalg::solvers::sparse_cholesky::SparseCholesky::default()),
            };
            band.analyze(&asm.system).unwrap();
            let slots = band.direct_slots().unwrap().to_vec();
            assert!(asm.connect_direct(&slots), "{} {solver}", info.name);
            // stale values everywhere: the direct path must overwrite every slot it owns
            let target = band.direct_values();
            target.iter_mut().for_each(|x| *x = f64::NAN);
            for (alpha, beta, gamma) in [(1.0, 0.01, 1e-4), (1.0, 0.0, 2.5e-3), (1.0, 0.0, 0.0)] {
                asm.assemble(alpha, beta, gamma);
                asm.assemble_direct(alpha, beta, gamma, target);
                let scale = asm.system.values.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                for (k, &t) in slots.iter().enumerate() {
                    if t != NO_SLOT {
                        // the same sums in the same order: equal up to round-off of the largest entry
                        let (csc, direct) = (asm.system.values[k], target[t]);
                        assert!(
                            (csc - direct).abs() <= 1e-14 * scale,
                            "{} {solver}: slot {k}: {csc} vs {direct}",
                            info.name
                        );
                    }
                }
            }
        }
        // the chain (and the oscillator-free particle models that are chains) reach it
        assert!(block_tridiagonal_models >= 1);
    }

    /// 40 particles, 90 damped springs between them and 10 to anchors (either end), rest lengths
    /// from 0.5 to 1.5 of the initial distances.
    fn spring_network(definite: bool) -> Model {
        use crate::physics::forces::spring::{End, Spring, Springs};
        let n = 40;
        let y0: Vec<f64> = (0..3 * n).map(|i| (i as f64 * 1.37).sin() + 0.05 * i as f64).collect();
        let dist = |a: &[f64], b: &[f64]| (0..3).map(|d| (a[d] - b[d]).powi(2)).sum::<f64>().sqrt();
        let mut springs = Vec::new();
        for s in 0..100 {
            let (i, j) = (s % n, (7 * s + 3) % n);
            let a = End::Particle(3 * i);
            let (b, l) = if s % 10 == 9 || i == j {
                let p = [0.3 * s as f64, -0.2, 0.1];
                (End::Fixed(p), dist(&y0[3 * i..], &p))
            } else {
                (End::Particle(3 * j), dist(&y0[3 * i..], &y0[3 * j..]))
            };
            let (a, b) = if s % 4 == 1 { (b, a) } else { (a, b) };
            let k = 10.0 + 3.0 * (s % 7) as f64;
            springs.push(Spring { a, b, k, rest: l * (0.5 + 0.01 * s as f64), damping: 0.2 * (s % 5) as f64 });
        }
        Model::new(
            "spring network",
            vec![],
            y0,
            vec![0.0; 3 * n],
            Box::new(crate::model::mass::LumpedMass::particles3(&vec![0.1; n])),
            vec![Box::new(Springs::new("network", springs).definite(definite))],
            vec![false; 3 * n],
            3,
        )
        .unwrap()
    }

    #[test]
    fn fused_assembly_equals_evaluating_then_assembling_on_every_model() {
        // forces with the one-pass fast path (springs: the undamped kernel on the default chain,
        // the damped one on a damped chain) and without it (the rest)
        let max = |x: &[f64]| x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut models: Vec<Model> =
            crate::physics::models::CATALOGUE.iter().map(|i| crate::physics::models::build_small(i).unwrap()).collect();
        models.push(
            crate::physics::models::build("chain", &[("n".into(), "7".into()), ("c".into(), "0.3".into())]).unwrap(),
        );
        // more springs than one batch of the undamped kernel (64)
        models.push(crate::physics::models::build("chain", &[("n".into(), "150".into())]).unwrap());
        // and of the damped one, read whole (both triangles) by the block-tridiagonal LU below
        models.push(
            crate::physics::models::build("chain", &[("n".into(), "150".into()), ("c".into(), "0.3".into())]).unwrap(),
        );
        // a damped spring network with anchors at either end, springs stretched and compressed,
        // exact and definite, read whole by the block LU (one dense block)
        models.push(spring_network(false));
        models.push(spring_network(true));
        // symmetric cloth blocks (Baraff–Witkin damping Jacobian): only the read half is formed
        let bw =
            [("n", "5"), ("damping_jacobian", "bw"), ("definite", "true")].map(|(k, v)| (k.to_string(), v.to_string()));
        models.push(crate::physics::models::build("cloth", &bw).unwrap());
        // and the other definite bend Jacobian (the default one above is majorized)
        let gn = [("n", "5"), ("damping_jacobian", "bw"), ("definite", "true"), ("bend_jacobian", "gauss-newton")]
            .map(|(k, v)| (k.to_string(), v.to_string()));
        models.push(crate::physics::models::build("cloth", &gn).unwrap());
        // and the sparse Cholesky's permuted lower triangle, with both orderings
        let mut cases: Vec<(&Model, Box<dyn LinearSolver>)> =
            models.iter().map(|m| (m, Box::new(BandedCholesky::default()) as Box<dyn LinearSolver>)).collect();
        for m in models.iter().filter(|m| m.name == "cloth") {
            for ordering in [Ordering::Amd, Ordering::NestedDissection] {
                cases.push((m, Box::new(SparseCholesky::with(ordering, Variant::Auto))));
            }
        }
        for m in &models {
            if m.name == "chain" && m.ndof() == 450 && !m.symmetric() {
                cases.push((m, Box::new(crate::linalg::solvers::block_tridiagonal_lu::BlockTridiagonalLu::default())));
            }
            if m.name == "spring network" {
                cases.push((m, Box::new(crate::linalg::solvers::block_lu::BlockLu::default())));
            }
        }
        assert_eq!(cases.iter().filter(|(m, _)| m.name == "spring network").count(), 4);
        for (model, mut solver) in cases {
            let info = model;
            let mut asm = evaluated(&model);
            let (y, v) = perturbed(&model);
            let n = model.ndof();
            solver.analyze(&asm.system).unwrap();
            let slots = solver.direct_slots().unwrap().to_vec();
            assert!(asm.connect_direct(&slots), "{}", info.name);
            if model.name == "cloth" {
                // every block of the cloth forces lands as runs of three (no per-entry slots)
                let d = asm.direct.as_ref().unwrap();
                let entries = d.blocks_y.iter().flatten().filter(|b| **b == BlockSlots::Entries).count();
                assert_eq!(entries, 0, "{}: {entries} blocks through per-entry slots", info.name);
            }
            let xy: Vec<f64> = (0..n).map(|i| 1.0 - 0.01 * i as f64).collect();
            let xv: Vec<f64> = (0..n).map(|i| (i as f64 * 0.9).sin()).collect();
            let mut f_ref = vec![0.0; n];
            model.force(&y, &v, 0.0, &mut f_ref);
            let mut p_ref = vec![0.25; n];
            asm.add_jacobian_product(&model, 0.7, &xy, &xv, &mut p_ref);
            for (alpha, beta, gamma) in [(1.0, 0.01, 1e-4), (1.0, 0.0, 2.5e-3), (1.0, 0.0, 0.0)] {
                asm.assemble(alpha, beta, gamma);
                // stale values everywhere: the fused pass must overwrite the band and the force
                let target = solver.direct_values();
                target.iter_mut().for_each(|x| *x = f64::NAN);
                let mut f = vec![f64::NAN; n];
                let mut p = vec![0.25; n];
                let product = Product { s: 0.7, xy: &xy, xv: &xv, out: &mut p };
                asm.assemble_fused(&model, (&y, &v, 0.0), Some(&mut f), (alpha, beta, gamma), Some(product), target);
                // the same terms summed in another order (force by force, blocks instead of
                // entries): equal up to a few round-offs of the largest term
                let scale = max(&asm.system.values);
                for (k, &t) in slots.iter().enumerate() {
                    if t != NO_SLOT {
                        let (csc, fused) = (asm.system.values[k], target[t]);
                        assert!((csc - fused).abs() <= 1e-14 * scale, "{}: slot {k}: {csc} vs {fused}", info.name);
                    }
                }
                let (fs, ps) = (max(&f_ref), max(&p_ref));
                for i in 0..n {
                    assert!(
                        (f[i] - f_ref[i]).abs() <= 1e-14 * fs,
                        "{}: force dof {i}: {} vs {}",
                        info.name,
                        f[i],
                        f_ref[i]
                    );
                    assert!(
                        (p[i] - p_ref[i]).abs() <= 1e-14 * ps,
                        "{}: product dof {i}: {} vs {}",
                        info.name,
                        p[i],
                        p_ref[i]
                    );
                }
                // and with the mass of the state itself (evaluated after the forces here: no
                // model adds it through these solvers' storage), the same matrix
                target.iter_mut().for_each(|x| *x = f64::NAN);
                let mut p = vec![0.25; n];
                let product = Product { s: 0.7, xy: &xy, xv: &xv, out: &mut p };
                asm.assemble_fused_with_mass(
                    &model,
                    (&y, &v, 0.0),
                    None,
                    (alpha, beta, gamma),
                    Some(product),
                    target,
                    true,
                );
                for (k, &t) in slots.iter().enumerate() {
                    if t != NO_SLOT {
                        let (csc, fused) = (asm.system.values[k], target[t]);
                        assert!(
                            (csc - fused).abs() <= 1e-14 * scale,
                            "{}: with its mass: slot {k}: {csc} vs {fused}",
                            info.name
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn super_helix_strands_write_block_lu_storage_directly_with_the_triplet_sums() {
        // Block LU stores each strand's block densely, so the strands' fields take the fast path
        // (`Frames::system`: combined columns, O(N) product); it must give the triplet path's
        // matrix, force and product. Curved, moving strands (κ ≈ 30/m, q̇ ≈ 3/m/s), with and
        // without air drag, two strands so the offsets matter.
        use crate::linalg::solvers::block_lu::BlockLu;
        for damping in ["0", "0.4"] {
            let set = [("kind", "super-helix"), ("elements", "5"), ("strands", "2"), ("damping", damping)]
                .map(|(k, v)| (k.to_string(), v.to_string()));
            let model = crate::physics::models::build("strand", &set).unwrap();
            let n = model.ndof();
            let y: Vec<f64> = (0..n).map(|i| [10.0, 0.0, 30.0][i % 3] + 5.0 * (i as f64 * 1.7).sin()).collect();
            let v: Vec<f64> = (0..n).map(|i| 3.0 * (i as f64 * 0.3).cos()).collect();
            let mut asm = Assembly::new(&model);
            // (the mass off the fields' frames pass at (y, ẏ): the one they add themselves below)
            asm.eval_mass_at(&model, &y, &v);
            asm.eval_jacobians(&model, &y, &v, 0.0);
            let mut lu = BlockLu::default();
            lu.analyze(&asm.system).unwrap();
            let slots = lu.direct_slots().unwrap().to_vec();
            assert!(asm.connect_direct(&slots));
            let xy: Vec<f64> = (0..n).map(|i| 1.0 - 0.03 * i as f64).collect();
            let xv: Vec<f64> = (0..n).map(|i| (i as f64 * 0.9).sin()).collect();
            let mut f_ref = vec![0.0; n];
            model.force(&y, &v, 0.0, &mut f_ref);
            // the product's terms: J_ad·x_d, whose absolute sums bound the round-off of any order
            let mut p_ref = vec![0.0; n];
            asm.add_jacobian_product(&model, 0.7, &xy, &xv, &mut p_ref);
            let mut p_abs = vec![0.0; n];
            let (ay, av): (Vec<f64>, Vec<f64>) =
                (xy.iter().map(|x| x.abs()).collect(), xv.iter().map(|x| x.abs()).collect());
            let abs = |t: &Triplets| Triplets {
                pattern: t.pattern.clone(),
                values: t.values.iter().map(|x| x.abs()).collect(),
            };
            abs(&asm.dfdy).mul_vec_add(0.7, &ay, &mut p_abs);
            abs(&asm.dfdv).mul_vec_add(0.7, &av, &mut p_abs);
            for (alpha, beta, gamma) in [(1.0, 1e-3, 1e-6), (0.0, 0.01, 2.5e-3), (1.0, 0.0, 1e-4)] {
                asm.assemble(alpha, beta, gamma);
                // the fields' triplets poisoned: the fast path neither reads nor needs them
                asm.dfdy.values.iter_mut().for_each(|x| *x = f64::NAN);
                asm.dfdv.values.iter_mut().for_each(|x| *x = f64::NAN);
                let target = lu.direct_values();
                target.iter_mut().for_each(|x| *x = f64::NAN);
                let (mut f, mut p) = (vec![f64::NAN; n], vec![0.0; n]);
                let product = Product { s: 0.7, xy: &xy, xv: &xv, out: &mut p };
                asm.assemble_fused(&model, (&y, &v, 0.0), Some(&mut f), (alpha, beta, gamma), Some(product), target);
                // the same terms grouped otherwise (scales inside the dot products, the product
                // by prefix sums): a few round-offs (1e-14) of the largest entry / term
                let scale = asm.system.values.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                for (k, &t) in slots.iter().enumerate() {
                    let (csc, fused) = (asm.system.values[k], target[t]);
                    assert!((csc - fused).abs() <= 1e-14 * scale, "damping {damping}: slot {k}: {csc} vs {fused}");
                }
                let fs = f_ref.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                for i in 0..n {
                    assert!(
                        (f[i] - f_ref[i]).abs() <= 1e-14 * fs,
                        "damping {damping}: force dof {i}: {} vs {}",
                        f[i],
                        f_ref[i]
                    );
                    assert!(
                        (p[i] - p_ref[i]).abs() <= 1e-14 * p_abs[i],
                        "damping {damping}: product dof {i}: {} vs {} (terms {:.2e})",
                        p[i],
                        p_ref[i],
                        p_abs[i]
                    );
                }
                // the strands' triplets (fields and springs) are still poisoned: the fast paths ran
                assert!(asm.dfdy.values.iter().filter(|x| x.is_nan()).count() == 2 * 15 * 15 + 2 * 15);
                if alpha != 0.0 {
                    // the fields add α·M at their own state: the assembly's mass values poisoned
                    // too, neither read nor evaluated; the same matrix (the same M, bit for bit,
                    // added in another order)
                    let mass = std::mem::replace(&mut asm.mass.values, vec![f64::NAN; 2 * 15 * 15]);
                    let target = lu.direct_values();
                    target.iter_mut().for_each(|x| *x = f64::NAN);
                    let evaluated = asm.assemble_fused_with_mass(
                        &model,
                        (&y, &v, 0.0),
                        None,
                        (alpha, beta, gamma),
                        None,
                        target,
                        false,
                    );
                    assert!(!evaluated, "damping {damping}: the mass was evaluated, not added by the fields");
                    for (k, &t) in slots.iter().enumerate() {
                        let (csc, fused) = (asm.system.values[k], target[t]);
                        assert!(
                            (csc - fused).abs() <= 1e-14 * scale,
                            "damping {damping}: with the fields' mass: slot {k}: {csc} vs {fused}"
                        );
                    }
                    assert!(asm.mass.values.iter().all(|x| x.is_nan()));
                    asm.mass.values = mass;
                    // and asked to evaluate it too (backward Euler's later residuals): a fresh
                    // model's mass (no cached matrix) is the one the fields' pass kept, the
                    // product P⁰ bit for bit (as the frames' Jacobian fill leaves it), not a
                    // second pass by twists; equal to that one to round-off
                    let fresh = crate::physics::models::build("strand", &set).unwrap();
                    let mut asm2 = Assembly::new(&fresh);
                    assert!(asm2.connect_direct(&slots));
                    let target = lu.direct_values();
                    assert!(asm2.assemble_fused_with_mass(
                        &fresh,
                        (&y, &v, 0.0),
                        None,
                        (alpha, beta, gamma),
                        None,
                        target,
                        true
                    ));
                    let geom = crate::physics::models::strand_super_helix::geometry_of(&fresh).unwrap();
                    let m = geom.ndof();
                    let top = asm.mass.values.iter().fold(0.0f64, |t, x| t.max(x.abs()));
                    for s in 0..2 {
                        let mut fr = crate::physics::super_helix::analytic::Frames::<1>::new(&geom);
                        fr.update(&[&y[s * m..(s + 1) * m]], &[&v[s * m..(s + 1) * m]]);
                        let terms =
                            crate::physics::super_helix::analytic::Terms { hess: false, dy: [0.0; 3], dv: [0.0; 3] };
                        fr.jacobians(terms, &mut vec![0.0; m * m], &mut vec![0.0; m * m]);
                        let mut p0 = vec![0.0; m * m];
                        fr.mass_matrix(0, &mut p0);
                        let block = &asm2.mass.values[s * m * m..(s + 1) * m * m];
                        assert!(
                            block.iter().zip(&p0).all(|(a, b)| a.to_bits() == b.to_bits()),
                            "damping {damping}: strand {s}: not the kept P⁰"
                        );
                        let by_twists = &asm.mass.values[s * m * m..(s + 1) * m * m];
                        assert!(
                            block.iter().zip(by_twists).all(|(a, b)| (a - b).abs() <= 1e-13 * top),
                            "damping {damping}: strand {s}"
                        );
                    }
                }
                asm.eval_jacobians(&model, &y, &v, 0.0);
            }
        }
    }

    #[test]
    fn an_indefinite_system_falls_back_from_the_band_to_lu_and_still_solves() {
        // A = M + 10⁴·∂F/∂y on the chain: ∂F/∂y is negative semidefinite, so γ < 0 makes A
        // indefinite; the automatic solver's block-tridiagonal LDLᵀ fails and sparse LU takes over
        let model = crate::physics::models::build("chain", &[("n".into(), "30".into())]).unwrap();
        let mut ws = Workspace::new(&model, "auto").unwrap();
        assert_eq!(ws.solver.name(), "block-tridiagonal");
        let asm = evaluated(&model);
        ws.asm.dfdy.values.copy_from_slice(&asm.dfdy.values);
        ws.asm.eval_mass(&model, &model.y0);
        ws.factor_system(1.0, 0.0, -1e4).unwrap();
        assert_eq!(ws.solver.name(), "sparse-lu");
        let rhs: Vec<f64> = (0..model.ndof()).map(|i| (i as f64).sin()).collect();
        let mut x = vec![0.0; model.ndof()];
        ws.solver.solve(&ws.asm.system, &rhs, &mut x).unwrap();
        let mut back = vec![0.0; model.ndof()];
        ws.asm.system.mul_vec(&x, &mut back);
        // LU with partial pivoting, entries ~1e4·k/L: relative residual ~κ·ε, far below 1e-8
        let err = back.iter().zip(&rhs).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(err < 1e-8, "{err:e}");
        // and back to a positive definite matrix: LU stays (the switch is for the whole run)
        ws.factor_system(1.0, 0.0, 1e-4).unwrap();
        assert_eq!(ws.solver.name(), "sparse-lu");
    }
}
