//! Damped springs between particles (or between a particle and a fixed anchor point).
//!
//! For a spring from end `a` to end `b` with `d = x_a − x_b`, `ℓ = |d|`, `d̂ = d/ℓ`, `u = ẋ_a − ẋ_b`:
//!
//! ```text
//! F_a = −k·(ℓ − L)·d̂ − c·(u·d̂)·d̂ ,   F_b = −F_a ,   U = ½·k·(ℓ − L)²
//! ∂F_a/∂x_a = −k·[d̂d̂ᵀ + (1 − L/ℓ)·(I − d̂d̂ᵀ)] − (c/ℓ)·[d̂·uᵀ·P + (u·d̂)·P],   P = I − d̂d̂ᵀ
//! ∂F_a/∂ẋ_a = −c·d̂d̂ᵀ
//! ```
//! and the other blocks follow from `F_b = −F_a` and `∂/∂x_b = −∂/∂x_a`. The damping term of
//! `∂F/∂x` is exact (it is not symmetric, so a damped spring set reports `symmetric() == false`;
//! Baraff & Witkin 1998 §5 drop it to keep the system symmetric).

use crate::linalg::sparse::TripletsRef;
use crate::model::assembly::SystemPart;
use crate::model::force::{Exactness, Force, Inexact, JacobianExactness};
use nalgebra::{Matrix3, Vector3};

/// One end of a spring: a particle (index of its `x` degree of freedom) or a fixed point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum End {
    /// A particle whose position is `y[dof..dof + 3]`.
    Particle(usize),
    /// A point that never moves.
    Fixed([f64; 3]),
}

/// One spring: its ends, stiffness `k` (N/m), rest length `L` (m) and damping `c` (N·s/m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spring {
    pub a: End,
    pub b: End,
    pub k: f64,
    pub rest: f64,
    pub damping: f64,
}

/// A set of damped springs: one force term of a model.
#[derive(Debug, Clone, PartialEq)]
pub struct Springs {
    name: String,
    springs: Vec<Spring>,
    /// Whether any spring is damped (otherwise `∂F/∂ẏ = 0` and no entries are declared for it).
    damped: bool,
    /// Drop the negative transverse stiffness of compressed springs, see [`Springs::definite`].
    definite: bool,
}

impl Springs {
    /// A named set of springs ("structural springs", ...).
    pub fn new(name: &str, springs: Vec<Spring>) -> Springs {
        let damped = springs.iter().any(|s| s.damping != 0.0);
        Springs { name: name.to_string(), springs, damped, definite: false }
    }

    /// The same springs with a definite `∂F/∂x` (`definite = true`): the transverse term
    /// `−k·(1 − L/ℓ)·(I − d̂d̂ᵀ)` is dropped while a spring is compressed (`ℓ < L`), which is the
    /// PSD projection of the spring's stiffness (its transverse eigenvalues are `k·(1 − L/ℓ)`).
    /// For a stiff, nearly inextensible spring (a rod edge) that term reaches `k·ε` at compressive
    /// strain `ε`, far above a light node's `m/h²`; kept, it makes `M − h²·∂F/∂x` indefinite.
    /// The force is unchanged; the Jacobian is then not exact under compression. A damped spring's
    /// `∂F/∂x` also holds `−(c/ℓ)·[(u·d̂)·P + d̂·(Pu)ᵀ]` (`u` the ends' relative velocity, `P = I − d̂d̂ᵀ`),
    /// which a fast-closing spring (`u·d̂ < 0`) makes indefinite as well: `definite` clamps the
    /// whole transverse coefficient `k·(1 − L/ℓ) + c·(u·d̂)/ℓ` at 0 and drops the rotation term
    /// `d̂·(Pu)ᵀ`, so `∂F/∂x = −k·d̂d̂ᵀ − max(0, ·)·P` and the set's Jacobians are symmetric.
    pub fn definite(mut self, definite: bool) -> Springs {
        self.definite = definite;
        self
    }

    /// The springs in the set.
    pub fn springs(&self) -> &[Spring] {
        &self.springs
    }
}

fn position(end: End, y: &[f64]) -> Vector3<f64> {
    match end {
        End::Particle(i) => Vector3::new(y[i], y[i + 1], y[i + 2]),
        End::Fixed(p) => Vector3::from(p),
    }
}

fn velocity(end: End, v: &[f64]) -> Vector3<f64> {
    match end {
        End::Particle(i) => Vector3::new(v[i], v[i + 1], v[i + 2]),
        End::Fixed(_) => Vector3::zeros(),
    }
}

fn add3(f: &mut [f64], end: End, x: Vector3<f64>) {
    if let End::Particle(i) = end {
        f[i] += x.x;
        f[i + 1] += x.y;
        f[i + 2] += x.z;
    }
}

/// The particle ends of a spring with the sign of their block: `∂F_p/∂x_q = s_p·s_q·∂F_a/∂x_a`.
fn signed_ends(s: &Spring) -> impl Iterator<Item = (usize, f64)> {
    let a = match s.a {
        End::Particle(i) => Some((i, 1.0)),
        End::Fixed(_) => None,
    };
    let b = match s.b {
        End::Particle(i) => Some((i, -1.0)),
        End::Fixed(_) => None,
    };
    a.into_iter().chain(b)
}

/// Force on end `a` alone: the readable reference of `Springs::batched_force` (tested equal).
#[cfg(test)]
fn spring_force(s: &Spring, y: &[f64], v: &[f64]) -> Option<Vector3<f64>> {
    let d = position(s.a, y) - position(s.b, y);
    let l = d.norm();
    if l <= f64::MIN_POSITIVE {
        return None;
    }
    let n = d / l;
    let mut f = -s.k * (l - s.rest) * n;
    if s.damping != 0.0 {
        f -= s.damping * (velocity(s.a, v) - velocity(s.b, v)).dot(&n) * n;
    }
    Some(f)
}

/// Force on end `a` and the blocks `∂F_a/∂x_a`, `∂F_a/∂ẋ_a`.
#[inline(always)]
fn spring_terms(
    s: &Spring,
    y: &[f64],
    v: &[f64],
    definite: bool,
) -> Option<(Vector3<f64>, Matrix3<f64>, Matrix3<f64>)> {
    let d = position(s.a, y) - position(s.b, y);
    let l = d.norm();
    if l <= f64::MIN_POSITIVE {
        return None; // coincident ends: direction undefined, no force
    }
    // one division per spring (the loop's latency is sqrt → division → blocks)
    let inv_l = 1.0 / l;
    let n = d * inv_l;
    let nn = n * n.transpose();
    // −k·[d̂d̂ᵀ + (1 − L/ℓ)·(I − d̂d̂ᵀ)] = −k·(1 − L/ℓ)·I − k·(L/ℓ)·d̂d̂ᵀ
    let ratio = if definite { (s.rest * inv_l).min(1.0) } else { s.rest * inv_l };
    let mut kx = Matrix3::from_diagonal_element(-s.k * (1.0 - ratio)) - (s.k * ratio) * nn;
    let mut f = -s.k * (l - s.rest) * n;
    let mut kv = Matrix3::zeros();
    if s.damping != 0.0 {
        let u = velocity(s.a, v) - velocity(s.b, v);
        let un = u.dot(&n);
        let p = Matrix3::identity() - nn;
        f -= s.damping * un * n;
        if definite {
            // the whole transverse coefficient k·(1 − L/ℓ) + c·(u·n)/ℓ clamped at 0, the
            // rotation term c/ℓ·d̂·(Pu)ᵀ (non-symmetric, indefinite) dropped
            let coef = s.k * (1.0 - s.rest * inv_l) + s.damping * un * inv_l;
            kx = -s.k * nn - coef.max(0.0) * p;
        } else {
            kx -= (s.damping * inv_l) * (n * (u.transpose() * p) + un * p);
        }
        kv = -s.damping * nn;
    }
    Some((f, kx, kv))
}

/// Number of 3×3 blocks a spring declares: 4 between two particles, 1 to a fixed point.
fn block_count(s: &Spring) -> usize {
    match (s.a, s.b) {
        (End::Particle(_), End::Particle(_)) => 4,
        (End::Particle(_), End::Fixed(_)) | (End::Fixed(_), End::Particle(_)) => 1,
        (End::Fixed(_), End::Fixed(_)) => 0,
    }
}

/// Write a spring's blocks `s_p·s_q·m` (column-major, in the order of `signed_ends`) into the
/// front of `out`: `[m]` for one particle end, `[m, −m, −m, m]` for two.
fn write_blocks(m: &Matrix3<f64>, blocks: usize, out: &mut [f64]) {
    let m = m.as_slice();
    for (b, chunk) in out[..9 * blocks].chunks_exact_mut(9).enumerate() {
        if b == 1 || b == 2 {
            for (o, &x) in chunk.iter_mut().zip(m) {
                *o = -x;
            }
        } else {
            chunk.copy_from_slice(m);
        }
    }
}

/// `x_a − x_b` of a spring's ends in a global vector (fixed ends count as 0).
fn difference(s: &Spring, x: &[f64]) -> Vector3<f64> {
    velocity(s.a, x) - velocity(s.b, x)
}

impl Springs {
    /// Write every spring's Jacobian blocks into `dfdy` (and `dfdv` when damped), and add the
    /// forces into `f` when given.
    fn terms(&self, y: &[f64], v: &[f64], mut f: Option<&mut [f64]>, dfdy: &mut [f64], dfdv: &mut [f64]) {
        let mut k = 0;
        for s in &self.springs {
            let blocks = block_count(s);
            let (fa, kx, kv) =
                spring_terms(s, y, v, self.definite).unwrap_or((Vector3::zeros(), Matrix3::zeros(), Matrix3::zeros()));
            if let Some(f) = f.as_deref_mut() {
                add3(f, s.a, fa);
                add3(f, s.b, -fa);
            }
            write_blocks(&kx, blocks, &mut dfdy[k..]);
            if self.damped {
                write_blocks(&kv, blocks, &mut dfdv[k..]);
            }
            k += 9 * blocks;
        }
    }
}

/// `1/ℓ` for the batched passes, `0` for coincident ends (no force, no blocks, as
/// `spring_terms`) and NaN for a non-finite `ℓ` (a non-finite state gives non-finite forces, as
/// the per-spring reference does, so a blow-up is seen as one).
#[inline(always)]
fn inverse_length(l: f64) -> f64 {
    // three selects, no branch, so that the batch's loop stays vectorised (1/NaN is NaN)
    let inv = 1.0 / l;
    let inv = if l == f64::INFINITY { f64::NAN } else { inv };
    if l <= f64::MIN_POSITIVE {
        0.0
    } else {
        inv
    }
}

/// `inverse_length(|d|)` of every spring of a batch, in one tight loop (vectorised: the batch's
/// square roots and divisions run two or four at a time).
#[inline(always)]
fn inverse_lengths(d: &[[f64; 3]; BATCH], inv_l: &mut [f64; BATCH]) {
    for (d, inv) in d.iter().zip(inv_l.iter_mut()) {
        *inv = inverse_length((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
    }
}

/// Springs per batch of [`Springs::undamped_system`]: the geometry of a batch (its square roots
/// and divisions) is computed in one tight loop over stack arrays, which the compiler runs two
/// springs per SIMD instruction and the processor overlaps; the scatter loop follows.
const BATCH: usize = 64;

impl Springs {
    /// `add_force_and_system` without damping: `∂F_a/∂x_a = −k·(1 − L/ℓ)·I − k·(L/ℓ)·d̂d̂ᵀ` is
    /// symmetric, written out from `d̂` entry by entry (no temporaries), `∂F/∂ẏ = 0`.
    fn undamped_system(&self, y: &[f64], mut f: Option<&mut [f64]>, part: &mut SystemPart<'_>) {
        // the spring's first 3×3 block in the declared pattern
        let mut first = 0;
        for batch in self.springs.chunks(BATCH) {
            // pass 1: d = x_a − x_b and 1/|d| for the whole batch
            let mut d = [[0.0f64; 3]; BATCH];
            let mut inv_l = [0.0f64; BATCH];
            for (s, d) in batch.iter().zip(d.iter_mut()) {
                let x = position(s.a, y) - position(s.b, y);
                *d = [x.x, x.y, x.z];
            }
            inverse_lengths(&d, &mut inv_l);
            // pass 2: each spring's force, product and blocks
            for ((s, d), &inv_l) in batch.iter().zip(&d).zip(&inv_l) {
                let blocks = block_count(s);
                if blocks == 0 {
                    continue;
                }
                if inv_l != 0.0 {
                    let n = [d[0] * inv_l, d[1] * inv_l, d[2] * inv_l];
                    let exact = s.rest * inv_l;
                    // `definite`: no negative transverse stiffness while compressed (ℓ < L)
                    let ratio = if self.definite { exact.min(1.0) } else { exact };
                    let (diag, off) = (-s.k * (1.0 - ratio), s.k * ratio);
                    let (n01, n02, n12) = (off * (n[0] * n[1]), off * (n[0] * n[2]), off * (n[1] * n[2]));
                    #[rustfmt::skip]
                    let m = [
                        diag - off * (n[0] * n[0]), -n01, -n02,
                        -n01, diag - off * (n[1] * n[1]), -n12,
                        -n02, -n12, diag - off * (n[2] * n[2]),
                    ];
                    // −k·(ℓ − L)·d̂ = −k·(1 − L/ℓ)·d (the exact force, `definite` or not)
                    let fk = -s.k * (1.0 - exact);
                    let fa = Vector3::new(fk * d[0], fk * d[1], fk * d[2]);
                    if let Some(f) = f.as_deref_mut() {
                        add3(f, s.a, fa);
                        add3(f, s.b, -fa);
                    }
                    if let Some(p) = part.product.as_mut() {
                        let x = difference(s, p.xy);
                        let w = Vector3::new(
                            m[0] * x.x + m[3] * x.y + m[6] * x.z,
                            m[1] * x.x + m[4] * x.y + m[7] * x.z,
                            m[2] * x.x + m[5] * x.y + m[8] * x.z,
                        );
                        add3(p.out, s.a, p.s * w);
                        add3(p.out, s.b, -p.s * w);
                    }
                    for b in 0..blocks {
                        part.add_block_y(first + b, &m, if b == 1 || b == 2 { -1.0 } else { 1.0 });
                    }
                }
                first += blocks;
            }
        }
    }
}

impl Springs {
    /// `add_force_and_system` with damping, batched as [`Springs::undamped_system`]. Expanding
    /// the module's formulas, `∂F_a/∂x_a = α·I + β·d̂d̂ᵀ + γ·d̂uᵀ` and `∂F_a/∂ẋ_a = −c·d̂d̂ᵀ` with
    /// `α = −k·(1 − L/ℓ) − (c/ℓ)·(u·d̂)`, `β = −k·L/ℓ + 2·(c/ℓ)·(u·d̂)`, `γ = −c/ℓ`, or with
    /// `definite` `α = −max(0, k·(1 − L/ℓ) + (c/ℓ)·(u·d̂))`, `β = −α − k`, `γ = 0`; the blocks
    /// are written entry by entry and the product `∂F_a/∂x_a·x + ∂F_a/∂ẋ_a·w` is
    /// `α·x + d̂·(β·(d̂·x) + γ·(u·x) − c·(d̂·w))`. Equal to [`spring_terms`] (tested).
    fn damped_system(&self, y: &[f64], v: &[f64], mut f: Option<&mut [f64]>, part: &mut SystemPart<'_>) {
        let (sy, sv, same) = part.scales();
        let mut first = 0;
        for batch in self.springs.chunks(BATCH) {
            let mut d = [[0.0f64; 3]; BATCH];
            let mut u = [[0.0f64; 3]; BATCH];
            let mut inv_l = [0.0f64; BATCH];
            for ((s, d), u) in batch.iter().zip(d.iter_mut()).zip(u.iter_mut()) {
                let x = position(s.a, y) - position(s.b, y);
                let w = velocity(s.a, v) - velocity(s.b, v);
                *d = [x.x, x.y, x.z];
                *u = [w.x, w.y, w.z];
            }
            inverse_lengths(&d, &mut inv_l);
            for (((s, d), u), &inv_l) in batch.iter().zip(&d).zip(&u).zip(&inv_l) {
                let blocks = block_count(s);
                if blocks == 0 {
                    continue;
                }
                if inv_l != 0.0 {
                    let n = [d[0] * inv_l, d[1] * inv_l, d[2] * inv_l];
                    let un = u[0] * n[0] + u[1] * n[1] + u[2] * n[2];
                    let (ratio, cl) = (s.rest * inv_l, s.damping * inv_l);
                    let (alpha, beta, gamma) = if self.definite {
                        let coef = (s.k * (1.0 - ratio) + cl * un).max(0.0);
                        (-coef, coef - s.k, 0.0)
                    } else {
                        (-s.k * (1.0 - ratio) - cl * un, -s.k * ratio + 2.0 * cl * un, -cl)
                    };
                    let delta = -s.damping;
                    // F_a = −k·(ℓ − L)·d̂ − c·(u·d̂)·d̂ = [−k·(1 − L/ℓ) − (c/ℓ)·(u·d̂)]·d
                    let fk = -s.k * (1.0 - ratio) - cl * un;
                    let fa = Vector3::new(fk * d[0], fk * d[1], fk * d[2]);
                    if let Some(f) = f.as_deref_mut() {
                        add3(f, s.a, fa);
                        add3(f, s.b, -fa);
                    }
                    if let Some(p) = part.product.as_mut() {
                        let (x, w) = (difference(s, p.xy), difference(s, p.xv));
                        let nx = n[0] * x.x + n[1] * x.y + n[2] * x.z;
                        let ux = u[0] * x.x + u[1] * x.y + u[2] * x.z;
                        let nw = n[0] * w.x + n[1] * w.y + n[2] * w.z;
                        let c = beta * nx + gamma * ux + delta * nw;
                        let out = Vector3::new(alpha * x.x + c * n[0], alpha * x.y + c * n[1], alpha * x.z + c * n[2]);
                        add3(p.out, s.a, p.s * out);
                        add3(p.out, s.b, -p.s * out);
                    }
                    if same {
                        // one scatter of `−γ·∂F/∂x − β·∂F/∂ẋ = a₀·I + a₁·d̂d̂ᵀ + a₂·d̂uᵀ` per block
                        // (column-major, entry r + 3·c; a zero scale adds nothing)
                        let (ay, av) = (if sy == 0.0 { 0.0 } else { sy }, if sv == 0.0 { 0.0 } else { sv });
                        let (a0, a1, a2) = (ay * alpha, ay * beta + av * delta, ay * gamma);
                        let m: [f64; 9] = std::array::from_fn(|e| {
                            let (r, c) = (e % 3, e / 3);
                            (if r == c { a0 } else { 0.0 }) + n[r] * (a1 * n[c] + a2 * u[c])
                        });
                        let neg: [f64; 9] = std::array::from_fn(|e| -m[e]);
                        for b in 0..blocks {
                            part.add_block_scaled(first + b, if b == 1 || b == 2 { &neg } else { &m });
                        }
                    } else {
                        let kx: [f64; 9] = std::array::from_fn(|e| {
                            let (r, c) = (e % 3, e / 3);
                            (if r == c { alpha } else { 0.0 }) + n[r] * (beta * n[c] + gamma * u[c])
                        });
                        let kv: [f64; 9] = std::array::from_fn(|e| delta * (n[e % 3] * n[e / 3]));
                        for b in 0..blocks {
                            let sign = if b == 1 || b == 2 { -1.0 } else { 1.0 };
                            part.add_block_y(first + b, &kx, sign);
                            part.add_block_v(first + b, &kv, sign);
                        }
                    }
                }
                first += blocks;
            }
        }
    }

    /// The forces alone, batched as [`Springs::undamped_system`]: `F_a = [−k·(1 − L/ℓ) −
    /// c·(u·d)/ℓ²]·d`. Equal to the per-spring `spring_force` (tested).
    fn batched_force(&self, y: &[f64], v: &[f64], f: &mut [f64]) {
        for batch in self.springs.chunks(BATCH) {
            let mut d = [[0.0f64; 3]; BATCH];
            let mut ud = [0.0f64; BATCH];
            let mut inv_l = [0.0f64; BATCH];
            for ((s, d), ud) in batch.iter().zip(d.iter_mut()).zip(ud.iter_mut()) {
                let x = position(s.a, y) - position(s.b, y);
                *d = [x.x, x.y, x.z];
                if self.damped {
                    *ud = (velocity(s.a, v) - velocity(s.b, v)).dot(&x);
                }
            }
            inverse_lengths(&d, &mut inv_l);
            for (((s, d), &ud), &inv_l) in batch.iter().zip(&d).zip(&ud).zip(&inv_l) {
                if inv_l != 0.0 {
                    let fk = -s.k * (1.0 - s.rest * inv_l) - s.damping * ud * (inv_l * inv_l);
                    let fa = Vector3::new(fk * d[0], fk * d[1], fk * d[2]);
                    add3(f, s.a, fa);
                    add3(f, s.b, -fa);
                }
            }
        }
    }
}

impl Force for Springs {
    fn name(&self) -> &str {
        &self.name
    }

    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        let damped = self.damped;
        for s in &self.springs {
            for (p, _) in signed_ends(s) {
                for (q, _) in signed_ends(s) {
                    for c in 0..3 {
                        for r in 0..3 {
                            dfdy.push((p + r, q + c));
                            if damped {
                                dfdv.push((p + r, q + c));
                            }
                        }
                    }
                }
            }
        }
    }

    fn add_force(&self, y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        self.batched_force(y, v, f);
    }

    fn jacobians(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        self.terms(y, v, None, dfdy, dfdv);
    }

    fn add_force_and_jacobians(
        &self,
        y: &[f64],
        v: &[f64],
        _t: f64,
        f: &mut [f64],
        dfdy: &mut [f64],
        dfdv: &mut [f64],
    ) {
        self.terms(y, v, Some(f), dfdy, dfdv);
    }

    /// Per spring: `w = ∂F_a/∂x_a·(xy_a − xy_b) + ∂F_a/∂ẋ_a·(xv_a − xv_b)` from its first
    /// block, then `out_a += s·w`, `out_b −= s·w` (the other blocks are its ± copies).
    fn add_jacobian_product(
        &self,
        dfdy: TripletsRef<'_>,
        dfdv: TripletsRef<'_>,
        s: f64,
        xy: &[f64],
        xv: &[f64],
        out: &mut [f64],
    ) {
        let mut k = 0;
        for sp in &self.springs {
            let blocks = block_count(sp);
            if blocks == 0 {
                continue;
            }
            let mut w = Matrix3::from_column_slice(&dfdy.values[k..k + 9]) * difference(sp, xy);
            if self.damped {
                w += Matrix3::from_column_slice(&dfdv.values[k..k + 9]) * difference(sp, xv);
            }
            add3(out, sp.a, s * w);
            add3(out, sp.b, -s * w);
            k += 9 * blocks;
        }
    }

    /// One pass per spring: its force, its blocks straight into the system, and its share of
    /// the right-hand-side product from its first block (as `add_jacobian_product`).
    fn add_force_and_system(
        &self,
        y: &[f64],
        v: &[f64],
        _t: f64,
        f: Option<&mut [f64]>,
        part: &mut SystemPart<'_>,
    ) -> bool {
        if self.damped {
            self.damped_system(y, v, f, part);
        } else {
            self.undamped_system(y, f, part);
        }
        true
    }

    fn potential(&self, y: &[f64]) -> Option<f64> {
        Some(
            self.springs
                .iter()
                .map(|s| {
                    let stretch = (position(s.a, y) - position(s.b, y)).norm() - s.rest;
                    0.5 * s.k * stretch * stretch
                })
                .sum(),
        )
    }

    fn symmetric(&self) -> bool {
        self.definite || self.springs.iter().all(|s| s.damping == 0.0)
    }

    /// With `definite`, `∂F/∂x` is the PSD clamp of the exact one (see [`Springs::definite`]).
    fn jacobian_exactness(&self) -> JacobianExactness {
        let dfdy = match (self.definite, self.damped) {
            (false, _) => Exactness::Exact,
            (true, false) => Inexact::exactness(
                "definite: the negative transverse stiffness −k·(1 − L/ℓ)·(I − d̂d̂ᵀ) of compressed springs (ℓ < L) dropped",
                true,
                "springs in tension (ℓ ≥ L)",
            ),
            (true, true) => Inexact::exactness(
                "definite: the transverse coefficient k·(1 − L/ℓ) + c·(u·d̂)/ℓ clamped at 0 and the rotation term −(c/ℓ)·d̂·(Pu)ᵀ dropped",
                true,
                "springs with a non-negative transverse coefficient whose ends move only along the spring (Pu = 0)",
            ),
        };
        JacobianExactness { dfdy, dfdv: Exactness::Exact }
    }

    fn exact_slots(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [bool], _dfdv: &mut [bool]) {
        let mut k = 0;
        for s in &self.springs {
            let slots = 9 * block_count(s);
            let d = position(s.a, y) - position(s.b, y);
            let l = d.norm();
            let inexact = if l <= f64::MIN_POSITIVE {
                true
            } else if s.damping == 0.0 {
                l < s.rest
            } else {
                let n = d / l;
                let u = velocity(s.a, v) - velocity(s.b, v);
                let un = u.dot(&n);
                s.k * (1.0 - s.rest / l) + s.damping * un / l < 0.0 || (u - un * n).norm() > 0.0
            };
            if inexact {
                dfdy[k..k + slots].fill(false);
            }
            k += slots;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::sparse::Triplets;

    /// Three particles and two anchors, springs of every kind (particle–particle both ways,
    /// particle–anchor, anchor–particle), stretched, compressed and moving.
    fn springs(damping: f64) -> (Springs, Vec<f64>, Vec<f64>) {
        let anchor = End::Fixed([0.1, -0.2, 0.3]);
        let s = |a, b, k, rest| Spring { a, b, k, rest, damping };
        let set = Springs::new(
            "test springs",
            vec![
                s(End::Particle(0), End::Particle(3), 100.0, 0.5),
                s(End::Particle(6), End::Particle(3), 40.0, 2.0),
                s(End::Particle(6), anchor, 70.0, 0.7),
                s(anchor, End::Particle(0), 10.0, 0.2),
            ],
        );
        let y: Vec<f64> = (0..9).map(|i| (i as f64 * 1.3).sin() + 0.1 * i as f64).collect();
        let v: Vec<f64> = (0..9).map(|i| (i as f64 * 0.7).cos()).collect();
        (set, y, v)
    }

    fn triplets(f: &Springs, y: &[f64], v: &[f64]) -> (Triplets, Triplets) {
        let (mut py, mut pv) = (Vec::new(), Vec::new());
        f.jacobian_pattern(&mut py, &mut pv);
        let mut ty = Triplets { values: vec![0.0; py.len()], pattern: py };
        let mut tv = Triplets { values: vec![0.0; pv.len()], pattern: pv };
        f.jacobians(y, v, 0.0, &mut ty.values, &mut tv.values);
        (ty, tv)
    }

    /// The batched force pass equals the per-spring reference on springs of every kind, and on
    /// a damped set longer than a batch with coincident ends in it (particles 1 and 8 of spring 1: no force).
    #[test]
    fn batched_forces_equal_the_per_spring_reference() {
        let (short, y, v) = springs(3.0);
        let long: Vec<Spring> = (0..150)
            .map(|i| Spring {
                a: End::Particle(3 * (i % 50)),
                b: if i % 9 == 0 { End::Fixed([0.1, 0.0, -0.3]) } else { End::Particle(3 * ((i * 7 + 1) % 50)) },
                k: 5.0 + i as f64,
                rest: 0.3 + 0.01 * i as f64,
                damping: 0.1 * (i % 4) as f64,
            })
            .collect();
        let yl: Vec<f64> =
            (0..150).map(|i| if i / 3 == 8 || i / 3 == 1 { 0.25 } else { (i as f64 * 0.91).sin() }).collect();
        let vl: Vec<f64> = (0..150).map(|i| (i as f64 * 0.37).cos()).collect();
        for (set, y, v) in [(short, y, v), (Springs::new("long", long), yl, vl)] {
            let n = y.len();
            let mut fast = vec![0.5; n];
            set.add_force(&y, &v, 0.0, &mut fast);
            let mut slow = vec![0.5; n];
            for s in set.springs() {
                if let Some(fa) = spring_force(s, &y, &v) {
                    add3(&mut slow, s.a, fa);
                    add3(&mut slow, s.b, -fa);
                }
            }
            let scale = slow.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            // the same terms in another order (u·d/ℓ² instead of u·d̂ then ·d̂): a few round-offs
            for i in 0..n {
                assert!(
                    (fast[i] - slow[i]).abs() <= 1e-14 * scale,
                    "{}: dof {i}: {} vs {}",
                    set.name,
                    fast[i],
                    slow[i]
                );
            }
        }
    }

    /// A non-finite state gives non-finite forces on the same dofs as the reference (a blow-up
    /// must be seen, not hidden behind a skipped spring).
    #[test]
    fn batched_forces_of_a_non_finite_state_are_non_finite_where_the_reference_is() {
        let (set, mut y, v) = springs(3.0);
        for bad in [f64::NAN, f64::INFINITY] {
            y[4] = bad;
            let mut fast = vec![0.0; 9];
            set.add_force(&y, &v, 0.0, &mut fast);
            let mut slow = vec![0.0; 9];
            for s in set.springs() {
                if let Some(fa) = spring_force(s, &y, &v) {
                    add3(&mut slow, s.a, fa);
                    add3(&mut slow, s.b, -fa);
                }
            }
            let finite = |f: &[f64]| f.iter().map(|x| x.is_finite()).collect::<Vec<_>>();
            assert_eq!(finite(&fast), finite(&slow), "y[4] = {bad}: {fast:?} vs {slow:?}");
            assert!(fast.iter().any(|x| !x.is_finite()));
        }
    }

    #[test]
    fn block_product_equals_the_triplet_product() {
        for c in [0.0, 3.0] {
            let (f, y, v) = springs(c);
            let (ty, tv) = triplets(&f, &y, &v);
            let xy: Vec<f64> = (0..9).map(|i| 1.0 - 0.3 * i as f64).collect();
            let xv: Vec<f64> = (0..9).map(|i| (i as f64).sqrt()).collect();
            let mut fast = vec![0.5; 9];
            f.add_jacobian_product(
                ty.slice(0..ty.values.len()),
                tv.slice(0..tv.values.len()),
                0.7,
                &xy,
                &xv,
                &mut fast,
            );
            let mut slow = vec![0.5; 9];
            ty.mul_vec_add(0.7, &xy, &mut slow);
            tv.mul_vec_add(0.7, &xv, &mut slow);
            // the same sums in another order: round-off of entries of size ~1e2
            for i in 0..9 {
                assert!((fast[i] - slow[i]).abs() < 1e-12, "c = {c}, dof {i}: {} vs {}", fast[i], slow[i]);
            }
        }
    }

    #[test]
    fn one_pass_force_and_jacobians_equal_the_separate_calls() {
        for c in [0.0, 3.0] {
            let (f, y, v) = springs(c);
            let (ty, tv) = triplets(&f, &y, &v);
            let mut force = vec![0.0; 9];
            f.add_force(&y, &v, 0.0, &mut force);
            let mut force1 = vec![0.0; 9];
            let (mut jy, mut jv) = (vec![f64::NAN; ty.values.len()], vec![f64::NAN; tv.values.len()]);
            f.add_force_and_jacobians(&y, &v, 0.0, &mut force1, &mut jy, &mut jv);
            assert_eq!(jy, ty.values);
            assert_eq!(jv, tv.values);
            for i in 0..9 {
                assert!((force[i] - force1[i]).abs() < 1e-13, "c = {c}, dof {i}");
            }
        }
    }

    #[test]
    fn definite_springs_drop_only_the_compressed_transverse_stiffness() {
        // spring 0 stretched (length 1.22 > 0.5), spring 1 compressed (length 1.22 < 2.0)
        let sp = |a, b, rest| Spring { a: End::Particle(a), b: End::Particle(b), k: 50.0, rest, damping: 0.0 };
        let f = Springs::new("two", vec![sp(3, 0, 0.5), sp(6, 3, 2.0)]);
        let y = vec![0.0, 0.0, 0.0, 1.0, 0.7, 0.1, 1.9, 1.6, -0.3];
        let v = vec![0.0; 9];
        let d = f.springs()[1];
        let len = |s: &Spring| (position(s.a, &y) - position(s.b, &y)).norm();
        assert!(len(&d) < d.rest && len(&f.springs()[0]) > f.springs()[0].rest);
        let g = f.clone().definite(true);
        let (ty, _) = triplets(&f, &y, &v);
        let (tg, _) = triplets(&g, &y, &v);
        let (mut fe, mut fg) = (vec![0.0; 9], vec![0.0; 9]);
        f.add_force(&y, &v, 0.0, &mut fe);
        g.add_force(&y, &v, 0.0, &mut fg);
        assert_eq!(fe, fg, "the force is unchanged");
        // blocks: spring 0 has 4 (36 values), spring 1 the next 4
        assert_eq!(ty.values[..36], tg.values[..36], "a stretched spring keeps its exact Jacobian");
        let block = |t: &Triplets| Matrix3::from_column_slice(&t.values[36..45]);
        let (exact, definite) = (block(&ty), block(&tg));
        let n = (position(d.a, &y) - position(d.b, &y)).normalize();
        // exact: −k·nnᵀ plus a positive transverse part k·(L/ℓ − 1)·P (a negative stiffness);
        // definite: exactly −k·nnᵀ, whose negative is PSD
        assert!((definite + d.k * n * n.transpose()).norm() < 1e-12 * d.k);
        let eig = (-exact).symmetric_eigenvalues();
        assert!(eig.min() < -1e-3 * d.k, "the exact compressed block is indefinite: {eig:?}");
        assert!((-definite).symmetric_eigenvalues().min() > -1e-12 * d.k);
        // the fused system path gives the same (tested for every model in tests/), and the
        // compressed spring's exact Jacobian still matches finite differences
        let rep = crate::analysis::verify::check_force(
            &f,
            9,
            &y,
            &v,
            0.0,
            &crate::analysis::verify::JacobianCheckOptions::default(),
        );
        assert!(rep.pass, "{rep:#?}");
    }
    /// A stretched damped spring whose ends close fast: its exact `−∂F/∂x` is indefinite (the
    /// damping's `(c/ℓ)·(u·d̂)·P` with `u·d̂ < 0` outweighs `k·(1 − L/ℓ)·P`, and the rotation term
    /// `d̂·(Pu)ᵀ` is not symmetric); `definite` makes it `k·d̂d̂ᵀ + max(0, ·)·P`, symmetric PSD,
    /// with the force unchanged, and the set then declares symmetric Jacobians.
    #[test]
    fn definite_damped_springs_clamp_the_damping_transverse_term_of_a_fast_closing_spring() {
        let s0 = Spring { a: End::Particle(3), b: End::Particle(0), k: 50.0, rest: 1.0, damping: 4.0 };
        let f = Springs::new("one", vec![s0]);
        let y = vec![0.0, 0.0, 0.0, 1.1, 0.2, 0.0];
        // the ends close at 3 m/s along the spring and slide 1 m/s across it
        let d: Vector3<f64> = Vector3::new(1.1, 0.2, 0.0).normalize();
        let across: Vector3<f64> = Vector3::new(-d.y, d.x, 0.0);
        let u: Vector3<f64> = d * -3.0 + across;
        let v = vec![0.0, 0.0, 0.0, u.x, u.y, u.z];
        let g = f.clone().definite(true);
        assert!(!f.symmetric() && g.symmetric());
        let (mut fe, mut fg) = (vec![0.0; 6], vec![0.0; 6]);
        f.add_force(&y, &v, 0.0, &mut fe);
        g.add_force(&y, &v, 0.0, &mut fg);
        assert_eq!(fe, fg, "the force is unchanged");
        let block = |t: &Triplets| Matrix3::from_column_slice(&t.values[..9]);
        let (exact, definite) = (block(&triplets(&f, &y, &v).0), block(&triplets(&g, &y, &v).0));
        let sym = -(exact + exact.transpose()) * 0.5;
        assert!(
            sym.symmetric_eigenvalues().min() < -1.0,
            "the exact block is indefinite: {:?}",
            sym.symmetric_eigenvalues()
        );
        assert!((definite - definite.transpose()).norm() < 1e-12 * s0.k);
        assert!((-definite).symmetric_eigenvalues().min() > -1e-12 * s0.k);
        // here k·(1 − L/ℓ) + c·(u·d̂)/ℓ < 0: exactly −k·d̂d̂ᵀ
        assert!((definite + s0.k * d * d.transpose()).norm() < 1e-12 * s0.k);
        let rep = crate::analysis::verify::check_force(
            &f,
            6,
            &y,
            &v,
            0.0,
            &crate::analysis::verify::JacobianCheckOptions::default(),
        );
        assert!(rep.pass, "{rep:#?}");
    }
}
