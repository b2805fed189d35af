//! The Super-Helix mass matrix `M(q)_ab = ∫ρS (∂r/∂q_a)·(∂r/∂q_b) ds` (Bertails et al. 2006,
//! eq. 9) plus the cross-section's rotary inertia `ρ∫[J·c⁰_a c⁰_b + I·(c¹_a c¹_b + c²_a c²_b)] ds`
//! (`cᵏ_a = ω_a·nₖ`, the material frame's angular velocity along `q_a`: `c⁰ = ∂n₁·n₂`,
//! `c¹ = ∂n₂·n₀`, `c² = ∂n₀·n₁`), both as `Σₚ mₚ·(∂xₚ/∂q_a)·(∂xₚ/∂q_b)` over the sample points of
//! [`Geometry::sample`] (three material points per section, whose kinetic energy is exactly the
//! centreline's plus the section's rotary one): dense per strand, block-diagonal over independent
//! strands, configuration dependent, and positive definite at every `q` when `section > 0`.
//! The last evaluation is cached by the exact bits of `q`, so the implicit stage's repeated
//! `M(y_lin)·x` products (backward Euler: M frozen at the step's start state) cost one build per
//! step. Implicit midpoint and BDF2 take `M` at their stage's configuration and need the tangent
//! of the momentum, `∂(M(q)·u)/∂q` ([`Mass::add_momentum_jacobian`]): it is minus the exact
//! Jacobian `∂Q/∂q = H − P¹` of the unit drag field `fₚ = −mₚ·ẋₚ` at `q̇ = u`, whose generalised
//! force is `Q = −M(q)·u` ([`super::analytic`]; tested against central differences). Shared
//! with the strands' fields ([`SuperHelixMass::sharing`]), `M` at the stage's linearisation state
//! is the product `P⁰` of their Jacobian pass: the fields add it into the implicit system
//! themselves ([`Mass::added_by_forces`]; the one-step method never copies it out), and keep it
//! for [`Mass::fill_at`] at that state when the stage reads it again (backward Euler's residuals).
//!
//! **`O(N²)` by twists** ([`mass_matrix_by_twists`]). With the columns of the chain
//! ([`super::kinematics`]: `J_d(x) = w_d × x + c_d` downstream of `d`'s element, `g_d = Rᵢ·∂_dP(u)`
//! on it), `M_ad = Σₚ mₚ·J_a(xₚ)·J_d(xₚ)` for `d` upstream of `a`'s element is
//! `w_d·L_a + c_d·G_a` with the row sums `G_a = Σ_{p ≥ e_a} m·J_a`, `L_a = Σ m·x × J_a`; for both in
//! one element it is the own points' `Σ m·g_a·g_d` plus `w_a·U_d + c_a·W_d` over the later points
//! (`W_d = Σ m·J_d = w_d × X + c_d·Σm`, `U_d = Σ m·x × J_d = w_d·S − T·w_d + X × c_d` from the
//! suffix moments `X = Σm·x`, `S = Σm·|x|²`, `T = Σm·x xᵀ`): [`mass_from_twists`], from the
//! twists' own pass or from the frames' ([`super::analytic::Frames::mass_matrix`]). The per-point quadrature
//! [`super::kinematics::mass_matrix`] (`O(N³)`) is the reference it is tested against.

use super::analytic::{Frames, Terms};
use super::field::BundleMass;
use super::kinematics::{helix_values, Geometry, M3};
#[cfg(test)]
use super::kinematics::{mass_matrix, MassBuf};
use crate::model::mass::Mass;
use std::sync::{Arc, Mutex};

type V = [f64; 3];

fn dot(a: &V, b: &V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: &V, b: &V) -> V {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn rot(r: &M3<f64>, x: &V) -> V {
    let row = |i: usize| r[i][0] * x[0] + r[i][1] * x[1] + r[i][2] * x[2];
    [row(0), row(1), row(2)]
}

/// `V(u, e_a) = u·e_a + C·q×e_a + D·(q·q_a − s·e_a)` (`C = u²f₂(u²s)`, `D = u³f₃(u²s)`, see
/// [`super::local`]) and its gradient `∂_bV = 2q_b·(C′·q×e_a + D′·(q·q_a − s·e_a)) + C·e_b×e_a +
/// D·(e_b·q_a + q·δ_ab − 2q_b·e_a)` (`′ = d/ds`): the position `P(u) = V(u, e₀)` and the angular
/// derivatives `ω_a = V(ℓ, e_a)` with the first derivatives the mass matrix needs.
fn v_first(u: f64, q: &V, a: usize) -> (V, [V; 3]) {
    v_first_axes(u, q, [a])[0]
}

/// [`v_first`] for several axes at one `u` (one evaluation of the helix functions).
fn v_first_axes<const A: usize>(u: f64, q: &V, axes: [usize; A]) -> [(V, [V; 3]); A] {
    let s = dot(q, q);
    let x = u * u * s;
    let mut f = [0.0; 5];
    helix_values(x, &mut f);
    // f₂′ = (2f₄ − f₃)/2, f₃′ = (3f₅ − f₄)/2
    let (u2, u3) = (u * u, u * u * u);
    let (c, d) = (u2 * f[1], u3 * f[2]);
    let (c1, d1) = (u2 * u2 * 0.5 * (2.0 * f[3] - f[2]), u3 * u2 * 0.5 * (3.0 * f[4] - f[3]));
    let mut out = [([0.0; 3], [[0.0; 3]; 3]); A];
    for (o, &a) in out.iter_mut().zip(&axes) {
        *o = v_axis(u, q, s, (c, d, c1, d1), a);
    }
    out
}

fn v_axis(u: f64, q: &V, s: f64, (c, d, c1, d1): (f64, f64, f64, f64), a: usize) -> (V, [V; 3]) {
    let mut e = [0.0; 3];
    e[a] = 1.0;
    let l = cross(q, &e);
    let qq = [q[0] * q[a] - s * e[0], q[1] * q[a] - s * e[1], q[2] * q[a] - s * e[2]];
    // (loops, not `[0, 1, 2].map`: that is not always inlined, and this runs per point)
    let (mut value, mut grad) = ([0.0; 3], [[0.0; 3]; 3]);
    for i in 0..3 {
        value[i] = u * e[i] + c * l[i] + d * qq[i];
    }
    for (b, gb) in grad.iter_mut().enumerate() {
        let mut eb = [0.0; 3];
        eb[b] = 1.0;
        let lb = cross(&eb, &e);
        let dab = if a == b { 1.0 } else { 0.0 };
        for i in 0..3 {
            gb[i] =
                2.0 * q[b] * (c1 * l[i] + d1 * qq[i]) + c * lb[i] + d * (eb[i] * q[a] + q[i] * dab - 2.0 * q[b] * e[i]);
        }
    }
    (value, grad)
}

/// `E(u) = exp(u·[q]×) = I + u·f₁·[q]× + u²·f₂·(q qᵀ − s·I)` (`s = |q|²`, helix functions at `u²s`).
fn rotation(u: f64, q: &V) -> M3<f64> {
    let s = dot(q, q);
    let mut f = [0.0; 2];
    helix_values(u * u * s, &mut f);
    let (a1, b1) = (u * f[0], u * u * f[1]);
    let kq = [[0.0, -q[2], q[1]], [q[2], 0.0, -q[0]], [-q[1], q[0], 0.0]];
    let mut e = [[0.0; 3]; 3];
    for (i, row) in e.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = a1 * kq[i][c] + b1 * (q[i] * q[c] - if i == c { s } else { 0.0 }) + if i == c { 1.0 } else { 0.0 };
        }
    }
    e
}

/// Sample point `k` of an element `q` in its frame ([`Geometry::sample`]: `y = P(u) + E(u)·d`,
/// `d = (0, d₁, d₂)`) and its gradient `∂_b y = ∂_bP(u) + V(u, e_b) × E(u)·d` (`[V(u, e_b)]× =
/// ∂_bE(u)·E(u)ᵀ`, see [`super::local`]).
fn sample_first(geom: &Geometry, q: &V, k: usize) -> (V, [V; 3]) {
    let (u, _, d) = geom.sample(k);
    if d == [0.0, 0.0] {
        return v_first(u, q, 0);
    }
    let [(p, dp), (o1, _), (o2, _)] = v_first_axes(u, q, [0, 1, 2]);
    let e = rotation(u, q);
    let ed = [e[0][1] * d[0] + e[0][2] * d[1], e[1][1] * d[0] + e[1][2] * d[1], e[2][1] * d[0] + e[2][2] * d[1]];
    let mut g = dp;
    for (gb, om) in g.iter_mut().zip([p, o1, o2]) {
        let c = cross(&om, &ed);
        for i in 0..3 {
            gb[i] += c[i];
        }
    }
    ([p[0] + ed[0], p[1] + ed[1], p[2] + ed[2]], g)
}

/// Per dof: the row sums `(L, G)` and the later points' `(U, W)` of [`mass_from_twists`]; per
/// element the own points' `Σ m·g_a·g_b` (allocated once).
#[derive(Debug, Clone)]
pub struct TwistSums {
    lg: Vec<[f64; 6]>,
    uw: Vec<[f64; 6]>,
    gram: Vec<M3<f64>>,
}

impl TwistSums {
    pub fn new(geom: &Geometry) -> Self {
        let n = geom.ndof();
        TwistSums { lg: vec![[0.0; 6]; n], uw: vec![[0.0; 6]; n], gram: vec![[[0.0; 3]; 3]; geom.elements] }
    }
}

/// Buffers of [`mass_matrix_by_twists`] (allocated once).
#[derive(Debug, Clone)]
pub struct TwistBuf {
    /// Per point: position, own columns `g_b`.
    x: Vec<V>,
    g: Vec<[V; 3]>,
    /// Per dof: the twist `(w, c)`.
    w: Vec<V>,
    c: Vec<V>,
    sums: TwistSums,
}

impl TwistBuf {
    pub fn new(geom: &Geometry) -> Self {
        let (p, n) = (geom.elements * geom.points_per_element(), geom.ndof());
        TwistBuf {
            x: vec![[0.0; 3]; p],
            g: vec![[[0.0; 3]; 3]; p],
            w: vec![[0.0; 3]; n],
            c: vec![[0.0; 3]; n],
            sums: TwistSums::new(geom),
        }
    }
}

/// `M(q)` (column-major `3N × 3N`) in `O(N²)` from the chain's twists (module docs); equal to
/// [`super::kinematics::mass_matrix`] to round-off.
pub fn mass_matrix_by_twists(geom: &Geometry, q: &[f64], buf: &mut TwistBuf, m: &mut [f64]) {
    let ne = geom.elements;
    let mut rm: M3<f64> = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut r = [0.0; 3];
    for j in 0..ne {
        let qj = [q[3 * j], q[3 * j + 1], q[3 * j + 2]];
        let pe = geom.points_per_element();
        for k in 0..pe {
            let (p, dp) = sample_first(geom, &qj, k);
            let rp = rot(&rm, &p);
            buf.x[j * pe + k] = [r[0] + rp[0], r[1] + rp[1], r[2] + rp[2]];
            buf.g[j * pe + k] = [rot(&rm, &dp[0]), rot(&rm, &dp[1]), rot(&rm, &dp[2])];
        }
        let ell = geom.ell;
        let [(p_end, dp_end), (om1, _), (om2, _)] = v_first_axes(ell, &qj, [0, 1, 2]);
        let rp = rot(&rm, &p_end);
        let o = [r[0] + rp[0], r[1] + rp[1], r[2] + rp[2]];
        for a in 0..3 {
            let omega = [p_end, om1, om2][a];
            let w = rot(&rm, &omega);
            let dpa = rot(&rm, &dp_end[a]);
            let ow = cross(&o, &w);
            buf.w[3 * j + a] = w;
            buf.c[3 * j + a] = [dpa[0] + ow[0], dpa[1] + ow[1], dpa[2] + ow[2]];
        }
        let e = rotation(ell, &qj);
        let mut next = [[0.0; 3]; 3];
        for i in 0..3 {
            for c in 0..3 {
                next[i][c] = rm[i][0] * e[0][c] + rm[i][1] * e[1][c] + rm[i][2] * e[2][c];
            }
        }
        rm = next;
        r = o;
    }
    let (x, g, w, c) = (&buf.x, &buf.g, &buf.w, &buf.c);
    mass_from_twists(geom, |p| (x[p], g[p]), |d| (w[d], c[d]), &mut buf.sums, m);
}

/// The `O(N²)` part of the module docs' `M(q)` (column-major `3N × 3N`) from the quadrature
/// sample points `p = j·P + k` (`P` = [`Geometry::points_per_element`]; `point(p)`: position and
/// own columns `g_b`, weight `geom.sample(k).1`) and the twists `(w_d, c_d)` (`twist(d)`): shared by
/// [`mass_matrix_by_twists`] and [`super::analytic::Frames::mass_matrix`].
pub fn mass_from_twists(
    geom: &Geometry,
    point: impl Fn(usize) -> (V, [V; 3]),
    twist: impl Fn(usize) -> (V, V),
    buf: &mut TwistSums,
    m: &mut [f64],
) {
    let (ne, n) = (geom.elements, geom.ndof());
    let six = |a: &V, b: &V| [a[0], a[1], a[2], b[0], b[1], b[2]];
    let dot6 =
        |a: &[f64; 6], b: &[f64; 6]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5];
    // suffix moments over the points of later elements: Σm, Σm·x, Σm·|x|², Σm·x xᵀ
    let (mut sm, mut sx, mut ss, mut st) = (0.0, [0.0; 3], 0.0, [[0.0; 3]; 3]);
    for j in (0..ne).rev() {
        let pe = geom.points_per_element();
        let all: [((V, [V; 3]), f64); super::kinematics::MAX_POINTS] = std::array::from_fn(|k| {
            if k < pe {
                (point(j * pe + k), geom.sample(k).1)
            } else {
                (([0.0; 3], [[0.0; 3]; 3]), 0.0)
            }
        });
        let pts = &all[..pe];
        for b in 0..3 {
            let d = 3 * j + b;
            let (w, c) = twist(d);
            let wx = cross(&w, &sx);
            let wl = [wx[0] + sm * c[0], wx[1] + sm * c[1], wx[2] + sm * c[2]];
            let tw = rot(&st, &w);
            let xc = cross(&sx, &c);
            let ul = [w[0] * ss - tw[0] + xc[0], w[1] * ss - tw[1] + xc[1], w[2] * ss - tw[2] + xc[2]];
            let (mut gs, mut ls) = (wl, ul);
            for ((x, g), mass) in pts {
                let g = &g[b];
                let xg = cross(x, g);
                for i in 0..3 {
                    gs[i] += mass * g[i];
                    ls[i] += mass * xg[i];
                }
            }
            (buf.uw[d], buf.lg[d]) = (six(&ul, &wl), six(&ls, &gs));
        }
        let mut gram = [[0.0; 3]; 3];
        for ((x, g), mass) in pts {
            for (a, row) in gram.iter_mut().enumerate() {
                for (b, e) in row.iter_mut().enumerate() {
                    *e += mass * dot(&g[a], &g[b]);
                }
            }
            sm += mass;
            for i in 0..3 {
                sx[i] += mass * x[i];
                for c in 0..3 {
                    st[i][c] += mass * x[i] * x[c];
                }
            }
            ss += mass * dot(x, x);
        }
        buf.gram[j] = gram;
    }
    // the lower triangle (row a ≥ column d) by columns, then mirrored
    for d in 0..n {
        let i = d / 3;
        let (wd, cd) = twist(d);
        let twd = six(&wd, &cd);
        let col = &mut m[d * n..(d + 1) * n];
        for (a, x) in col.iter_mut().enumerate().take(3 * i + 3).skip(d) {
            let (wa, ca) = twist(a);
            *x = dot6(&six(&wa, &ca), &buf.uw[d]) + buf.gram[i][a % 3][d % 3];
        }
        for (x, lg) in col[3 * i + 3..].iter_mut().zip(&buf.lg[3 * i + 3..]) {
            *x = dot6(&twd, lg);
        }
    }
    for d in 0..n {
        for a in d + 1..n {
            m[a * n + d] = m[d * n + a];
        }
    }
}

/// `os = m·xs` for one strand's column-major `n × n` block.
fn block_times(n: usize, m: &[f64], xs: &[f64], os: &mut [f64]) {
    os.iter_mut().for_each(|o| *o = 0.0);
    for (c, &xc) in xs.iter().enumerate() {
        for (o, &mrc) in os.iter_mut().zip(&m[c * n..(c + 1) * n]) {
            *o += mrc * xc;
        }
    }
}

struct Cache {
    buf: TwistBuf,
    q: Vec<f64>,
    m: Vec<f64>,
    valid: bool,
}

/// Identical strands, strand `s` on the dofs `s·3N .. (s+1)·3N`. Built [`SuperHelixMass::sharing`]
/// the strands' [`super::analytic::Frames`] with their fields (strand `s` as a lane of a
/// [`super::field::Bundle`]), `M` at a state `(q, q̇)` ([`Mass::fill_at`]) is the one the fields'
/// pass at that state kept, or read off the frames at that state
/// ([`super::analytic::Frames::mass_matrix`]), so the pass runs once for mass, forces and
/// Jacobians; otherwise it is [`mass_matrix_by_twists`].
pub struct SuperHelixMass {
    pub geom: Geometry,
    pub strands: usize,
    cache: Mutex<Vec<Cache>>,
    frames: Vec<(Arc<dyn BundleMass>, usize)>,
    /// Scratch of [`Mass::add_momentum_jacobian`]: one strand's frames and its `3N × 3N` block.
    momentum: Mutex<(Frames<1>, Vec<f64>)>,
}

/// The drag field `fₚ = −mₚ·ẋₚ` (rate 1/s) of the frames' points, whose generalised force is
/// `Q = −M(q)·q̇` ([`super::field`]) and whose Jacobian `∂Q/∂q = H − P¹` ([`super::analytic`])
/// is minus the momentum's tangent `∂(M(q)·u)/∂q` at `q̇ = u`.
fn unit_drag(fr: &mut Frames<1>) -> Terms {
    for (f, p) in fr.f.iter_mut().zip(&fr.points) {
        *f = p.x[1].map(|x| -p.mass * x);
    }
    Terms { hess: true, dy: [0.0, -1.0, 0.0], dv: [0.0; 3] }
}

impl SuperHelixMass {
    pub fn new(geom: Geometry, strands: usize) -> Self {
        Self::sharing(geom, strands, Vec::new())
    }

    /// The mass of `strands` strands sharing their frames with their fields: per strand its
    /// bundle and lane in it (or none at all).
    pub fn sharing(geom: Geometry, strands: usize, frames: Vec<(Arc<dyn BundleMass>, usize)>) -> Self {
        let n = geom.ndof();
        let cache = (0..strands)
            .map(|_| Cache { buf: TwistBuf::new(&geom), q: vec![0.0; n], m: vec![0.0; n * n], valid: false })
            .collect();
        let momentum = Mutex::new((Frames::new(&geom), vec![0.0; n * n]));
        SuperHelixMass { geom, strands, cache: Mutex::new(cache), frames, momentum }
    }

    /// Run `visit(strand, M_strand)` with each strand's mass matrix at `y` (column-major), from
    /// the shared frames at `(y, v)` when `v` is given and the frames are shared.
    fn with_blocks_at(&self, y: &[f64], v: Option<&[f64]>, mut visit: impl FnMut(usize, &[f64])) {
        let n = self.geom.ndof();
        let mut guard = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        for (s, c) in guard.iter_mut().enumerate() {
            let q = &y[s * n..(s + 1) * n];
            if !c.valid || c.q.iter().zip(q).any(|(a, b)| a.to_bits() != b.to_bits()) {
                match (v, self.frames.get(s)) {
                    (Some(v), Some((bundle, lane))) => bundle.mass_at(y, v, *lane, &mut c.m),
                    _ => mass_matrix_by_twists(&self.geom, q, &mut c.buf, &mut c.m),
                }
                c.q.copy_from_slice(q);
                c.valid = true;
            }
            visit(s, &c.m);
        }
    }

    fn with_blocks(&self, y: &[f64], visit: impl FnMut(usize, &[f64])) {
        self.with_blocks_at(y, None, visit);
    }
}

impl Mass for SuperHelixMass {
    fn pattern(&self, out: &mut Vec<(usize, usize)>) {
        let n = self.geom.ndof();
        for s in 0..self.strands {
            for c in 0..n {
                for r in 0..n {
                    out.push((s * n + r, s * n + c));
                }
            }
        }
    }
    fn fill(&self, y: &[f64], values: &mut [f64]) {
        let nn = self.geom.ndof().pow(2);
        self.with_blocks(y, |s, m| values[s * nn..(s + 1) * nn].copy_from_slice(m));
    }
    fn fill_at(&self, y: &[f64], v: &[f64], values: &mut [f64]) {
        let nn = self.geom.ndof().pow(2);
        self.with_blocks_at(y, Some(v), |s, m| values[s * nn..(s + 1) * nn].copy_from_slice(m));
    }
    fn apply(&self, y: &[f64], x: &[f64], out: &mut [f64]) {
        let n = self.geom.ndof();
        self.with_blocks(y, |s, m| block_times(n, m, &x[s * n..(s + 1) * n], &mut out[s * n..(s + 1) * n]));
    }
    fn apply_at(&self, y: &[f64], v: &[f64], x: &[f64], out: &mut [f64]) {
        let n = self.geom.ndof();
        self.with_blocks_at(y, Some(v), |s, m| block_times(n, m, &x[s * n..(s + 1) * n], &mut out[s * n..(s + 1) * n]));
    }
    /// Per strand, the Jacobian of the unit drag field at `(q, u)` (`unit_drag`): one frames
    /// pass and one Jacobian fill (`O(N²)`).
    fn add_momentum_jacobian(&self, y: &[f64], u: &[f64], s: f64, values: &mut [f64]) {
        let n = self.geom.ndof();
        let nn = n * n;
        let mut guard = self.momentum.lock().unwrap_or_else(|e| e.into_inner());
        let (fr, k) = &mut *guard;
        for st in 0..self.strands {
            let r = st * n..(st + 1) * n;
            fr.ensure(&[&y[r.clone()]], &[&u[r]]);
            let terms = unit_drag(fr);
            fr.jacobians(terms, k, &mut []);
            for (x, &d) in values[st * nn..(st + 1) * nn].iter_mut().zip(k.iter()) {
                *x -= s * d;
            }
        }
    }
    fn kinetic_energy(&self, y: &[f64], v: &[f64]) -> f64 {
        let n = self.geom.ndof();
        let mut t = 0.0;
        self.with_blocks(y, |s, m| {
            let vs = &v[s * n..(s + 1) * n];
            for (c, &vc) in vs.iter().enumerate() {
                t += 0.5 * vc * m[c * n..(c + 1) * n].iter().zip(vs).map(|(a, b)| a * b).sum::<f64>();
            }
        });
        t
    }
    fn lumped(&self) -> Option<&[f64]> {
        None
    }
    fn depends_on_state(&self) -> bool {
        true
    }
    /// Every strand shares its frames with its fields' force ([`super::field::StrandFields::with_mass`]).
    fn added_by_forces(&self) -> bool {
        self.strands > 0 && self.frames.len() == self.strands
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::super_helix::analytic::Frames;
    use crate::physics::super_helix::field::Bundle;

    #[test]
    fn mass_by_twists_equals_the_quadrature_reference() {
        // The same quadrature sums regrouped (moments of absolute positions, |x| ≤ L): round-off
        // of the largest entry (1e-13 of it); straight (q = 0: the series branch; regular only by the sections' rotary inertia),
        // barely curved and curved up to 300/m (both helix-function branches).
        let geom = Geometry { elements: 6, ell: 0.02, line_mass: 1.3e-5, section: 2e-3 };
        let n = geom.ndof();
        let mut seed = 7u64;
        let mut worst = 0.0f64;
        for scale in [0.0, 1e-6, 1.0, 30.0, 80.0, 300.0] {
            let q: Vec<f64> = (0..n)
                .map(|_| {
                    seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    scale * (((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0)
                })
                .collect();
            let (mut a, mut b) = (vec![0.0; n * n], vec![0.0; n * n]);
            mass_matrix_by_twists(&geom, &q, &mut TwistBuf::new(&geom), &mut a);
            mass_matrix(&geom, &q, &mut MassBuf::new(&geom), &mut b);
            let top = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let err = a.iter().zip(&b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            worst = worst.max(err / top);
            assert!(err <= 1e-13 * top, "scale {scale}: {err:.2e} of {top:.2e}");
        }
        println!("mass by twists vs quadrature: worst relative difference {worst:.1e}");
    }

    #[test]
    fn mass_off_the_shared_frames_equals_the_twists_pass() {
        // Two evaluations of the same sums (the frames' plain pass with rates, the twists' pass of
        // values only): round-off of the largest entry (1e-13 of it), curvatures from 0 to 300/m;
        // and the model's mass at a state (q, q̇) is the frames' one, bit for bit (the pass shared).
        let geom = Geometry { elements: 7, ell: 0.015, line_mass: 1.3e-5, section: 2e-3 };
        let n = geom.ndof();
        let mut seed = 11u64;
        let mut random = |scale: f64, len: usize| -> Vec<f64> {
            (0..len)
                .map(|_| {
                    seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    scale * (((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0)
                })
                .collect()
        };
        let mut worst = 0.0f64;
        for scale in [0.0, 1e-6, 1.0, 30.0, 80.0, 300.0] {
            let (y, v) = (random(scale, 2 * n), random(40.0, 2 * n));
            let bundle = Bundle::<4>::new(geom, vec![0, n]);
            let model =
                SuperHelixMass::sharing(geom, 2, (0..2).map(|l| (bundle.clone() as Arc<dyn BundleMass>, l)).collect());
            let mut values = vec![0.0; 2 * n * n];
            model.fill_at(&y, &v, &mut values);
            for s in 0..2 {
                let (mut a, mut b) = (vec![0.0; n * n], vec![0.0; n * n]);
                let mut fr = Frames::<1>::new(&geom);
                fr.update(&[&y[s * n..(s + 1) * n]], &[&v[s * n..(s + 1) * n]]);
                fr.mass_matrix(0, &mut a);
                mass_matrix_by_twists(&geom, &y[s * n..(s + 1) * n], &mut TwistBuf::new(&geom), &mut b);
                assert!(
                    a.iter().zip(&values[s * n * n..(s + 1) * n * n]).all(|(x, y)| x.to_bits() == y.to_bits()),
                    "scale {scale}: not the frames' mass"
                );
                let top = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                let err = a.iter().zip(&b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
                worst = worst.max(err / top);
                assert!(err <= 1e-13 * top, "scale {scale}: {err:.2e} of {top:.2e}");
            }
        }
        println!("mass off the frames vs by twists: worst relative difference {worst:.1e}");
    }
}
