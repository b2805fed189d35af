//! Exact Jacobians of the Super-Helix point-force fields by the chain's rigid structure, in
//! `O(N²)` plain arithmetic after one `O(N)` pass (instead of one nested-dual pass per column).
//!
//! **Geometry.** A point `x` of element `e` depends on `q_d` of element `i` as
//! `J_d(x) = w_d × x + c_d` if `i < e` (everything downstream of `i` moves rigidly), `g_d(x) =
//! Rᵢ·∂_dP(u)` if `i = e`, `0` if `i > e` ([`super::kinematics`]). Differentiating once more: for
//! `i < e_a` the perturbation `q_d` rotates the vector `J_a(x)` rigidly, so
//! `∂²x/∂q_d∂q_a = w_d × J_a(x)`; for `a, d` in the same element `j`, with `y = x − r_{j+1}`,
//! `∂²x/∂q_a∂q_d = Rⱼ·∂_a∂_dP(ℓ) + (Rⱼ·∂_dω_a) × y + w_a × (w_d × y)` downstream and
//! `Rⱼ·∂_a∂_dP(u)` on the element.
//!
//! **Fields.** For `Q_a = Σₚ J_a(xₚ)·fₚ` with point forces `fₚ(x, ẋ, ẍ_q)`:
//! `∂Q_a/∂q_d = H_ad + Σₚ J_a·∂fₚ/∂q_d`, `H_ad = Σₚ fₚ·∂²xₚ/∂q_a∂q_d`, and
//! `∂Q_a/∂q̇_d = Σₚ J_a·∂fₚ/∂q̇_d`. With `J⁽ᵏ⁾ = D^k_{q̇} J` (the `k`-th rate along `q̇`) the products
//! `Pᵏ_ad = Σₚ mₚ·J_a(xₚ)·J_d⁽ᵏ⁾(xₚ)` give every term: gravity and tip load `∂Q/∂q = H`; inertia
//! `fₚ = −mₚ·ẍ_q`: `∂Q/∂q = H − P²`, `∂Q/∂q̇ = −2P¹`; drag `fₚ = −c·mₚ·ẋ`: `∂Q/∂q = H − c·P¹`,
//! `∂Q/∂q̇ = −c·P⁰`; the mass matrix is `P⁰`. Each `H_ad`, `Pᵏ_ad` is a few dot products of
//! per-row sums (`T_a = Σ J_a × f`, `G_a = Σ m·J_a`, `L_a⁽ˡ⁾ = Σ m·x⁽ˡ⁾ × J_a`) or per-column sums
//! (`Σ m·J_d⁽ᵏ⁾`, `Σ m·x × J_d⁽ᵏ⁾`) with the twist `(w, c)` of the other index.
//! The positions, columns and their rates along `q̇`, and the local second derivatives
//! `∂_a∂_dP`, `∂_dω_a`, come from one plain pass ([`Frames::update`], element functions of
//! [`super::local`]); the same pass on nested dual numbers ([`Frames::update_by_duals`]: [`Tv`]
//! and [`Local`]`<Dual<f64, 3>>`) is the reference it is tested against. The row and column sums
//! are `O(N)` suffix moments (`Frames::sums`).
//!
//! **Bundles.** Every number is a [`Lanes`]`<W>`: `Frames<4>` runs four strands side by side
//! (each lane the operations of one strand in the same order, so the same bits as alone; tested),
//! `Frames<1>` one strand.

use super::field::{seed_tv, Tv};
use super::kinematics::{identity, mat_mul, mat_vec, Geometry, Local, M3, QUAD};
use super::local::{self, Partials};
use super::mass::{mass_from_twists, TwistSums};
use crate::linalg::dual::V3;
use crate::linalg::lanes::Lanes;
use crate::linalg::nested_dual::Dual;
use crate::model::assembly::DenseBlock;

type V<const W: usize> = [Lanes<W>; 3];
/// A vector and its first two rates along `q̇`.
type Jet<const W: usize> = [V<W>; 3];
type M<const W: usize> = M3<Lanes<W>>;

/// `[f(0), f(1), f(2)]` (written out: `[0, 1, 2].map(f)` is not always inlined in the hot loops).
#[inline(always)]
fn each3<T>(mut f: impl FnMut(usize) -> T) -> [T; 3] {
    [f(0), f(1), f(2)]
}

#[inline(always)]
fn cross<const W: usize>(a: &V<W>, b: &V<W>) -> V<W> {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
/// Length of a downstream row (15 values and a zero, for pairs of lanes).
const DOWN: usize = 16;
#[inline(always)]
fn six<const W: usize>(a: &V<W>, b: &V<W>) -> [Lanes<W>; 6] {
    [a[0], a[1], a[2], b[0], b[1], b[2]]
}
/// `a·b`, summed in two interleaved partial sums.
#[inline(always)]
fn dot_n<const K: usize, const W: usize>(a: &[Lanes<W>; K], b: &[Lanes<W>; K]) -> Lanes<W> {
    let mut acc = [Lanes::ZERO; 2];
    for (x, y) in a.chunks_exact(2).zip(b.chunks_exact(2)) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
    }
    acc[0] + acc[1]
}
#[inline(always)]
fn dot<const W: usize>(a: &V<W>, b: &V<W>) -> Lanes<W> {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline(always)]
fn axpy<const W: usize>(y: &mut V<W>, s: f64, x: &V<W>) {
    for i in 0..3 {
        y[i] += s * x[i];
    }
}
#[inline(always)]
fn add<const W: usize>(a: &V<W>, b: &V<W>) -> V<W> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn jet(v: &V3<Tv>) -> Jet<1> {
    [v.0.map(|c| Lanes([c.v.v])), v.0.map(|c| Lanes([c.d[0].v])), v.0.map(|c| Lanes([c.d[0].d[0]]))]
}
// (written out: `[0, 1, 2].map(..)` is not always inlined, and this runs in the inner loops)
#[inline(always)]
fn rot<const W: usize>(r: &M<W>, x: &V<W>) -> V<W> {
    let row = |i: usize| r[i][0] * x[0] + r[i][1] * x[1] + r[i][2] * x[2];
    [row(0), row(1), row(2)]
}
#[inline(always)]
fn sub<const W: usize>(a: &V<W>, b: &V<W>) -> V<W> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline(always)]
fn scale<const W: usize>(a: &V<W>, s: Lanes<W>) -> V<W> {
    [a[0] * s, a[1] * s, a[2] * s]
}
/// `A·x`, or `Aᵀ·x` if `transpose`.
#[inline(always)]
fn mat_t<const W: usize>(a: &M<W>, x: &V<W>, transpose: bool) -> V<W> {
    if transpose {
        each3(|i| a[0][i] * x[0] + a[1][i] * x[1] + a[2][i] * x[2])
    } else {
        rot(a, x)
    }
}
/// `D^k(u × x) = Σ coef·u⁽ᵃ⁾ × x⁽ᵇ⁾` (Leibniz): `(a, b, coef)` for `k = 0, 1, 2`.
const JET_TERMS: [&[(usize, usize, f64)]; 3] =
    [&[(0, 0, 1.0)], &[(1, 0, 1.0), (0, 1, 1.0)], &[(2, 0, 1.0), (1, 1, 2.0), (0, 2, 1.0)]];

/// Suffix moments of the points (see [`Frames::sums`]).
#[derive(Debug, Clone, Copy, Default)]
struct Moments<const W: usize> {
    /// `Σf`, `Σx×f`, `Σ x fᵀ`, `Σx·f` (all points, the free end included).
    f: V<W>,
    xf: V<W>,
    xft: M<W>,
    xdf: Lanes<W>,
    /// `Σm`, `Σm·x⁽ᵏ⁾`, `Σm·x⁽ᵏ⁾·x`, `Σm·x x⁽ᵏ⁾ᵀ`.
    m: f64,
    x: Jet<W>,
    s: V<W>,
    t: [M<W>; 3],
}

impl<const W: usize> Moments<W> {
    /// `Σ m·D^k(w × x + c)` over these points.
    #[inline(always)]
    fn rigid(&self, w: &Jet<W>, c: &Jet<W>, k: usize) -> V<W> {
        let mut out = scale(&c[k], Lanes::splat(self.m));
        for (a, bb, coef) in JET_TERMS[k] {
            axpy(&mut out, *coef, &cross(&w[*a], &self.x[*bb]));
        }
        out
    }

    /// `Σ m·x × D^k(w × x + c) = Σ_{a+b=k} coef·(w⁽ᵃ⁾·S_b − T_bᵀ·w⁽ᵃ⁾) + X × c⁽ᵏ⁾` over these points.
    #[inline(always)]
    fn moment(&self, w: &Jet<W>, c: &Jet<W>, k: usize) -> V<W> {
        let mut out = cross(&self.x[0], &c[k]);
        for (a, bb, coef) in JET_TERMS[k] {
            let term = sub(&scale(&w[*a], self.s[*bb]), &mat_t(&self.t[*bb], &w[*a], true));
            axpy(&mut out, *coef, &term);
        }
        out
    }

    #[inline(always)]
    fn add(&mut self, pt: &Point<W>, f: &V<W>) {
        let x = &pt.x[0];
        self.f = add(&self.f, f);
        self.xf = add(&self.xf, &cross(x, f));
        self.xdf += dot(x, f);
        for p in 0..3 {
            for q in 0..3 {
                self.xft[p][q] += x[p] * f[q];
            }
        }
        let m = pt.mass;
        self.m += m;
        for k in 0..3 {
            axpy(&mut self.x[k], m, &pt.x[k]);
            self.s[k] += m * dot(&pt.x[k], x);
            for p in 0..3 {
                for q in 0..3 {
                    self.t[k][p][q] += m * x[p] * pt.x[k][q];
                }
            }
        }
    }
}

/// `∂_a∂_bP` of the three components `p` (in the element's frame).
#[inline(always)]
fn local_second<const W: usize>(p: &[Partials<W>; 3]) -> [[V<W>; 3]; 3] {
    let mut out = [[[Lanes::ZERO; 3]; 3]; 3];
    for (a, row) in out.iter_mut().enumerate() {
        for (b, x) in row.iter_mut().enumerate() {
            *x = [p[0].h[a][b], p[1].h[a][b], p[2].h[a][b]];
        }
    }
    out
}

/// The rates of `R·p` from those of a matrix `R` and a vector `p`.
#[inline(always)]
fn apply<const W: usize>(r: &[M<W>; 3], p: &Jet<W>) -> Jet<W> {
    let mut out = [rot(&r[0], &p[0]), add(&rot(&r[1], &p[0]), &rot(&r[0], &p[1])), rot(&r[0], &p[2])];
    axpy(&mut out[2], 1.0, &rot(&r[2], &p[0]));
    axpy(&mut out[2], 2.0, &rot(&r[1], &p[1]));
    out
}
#[inline(always)]
fn add_jet<const W: usize>(a: &Jet<W>, b: &Jet<W>) -> Jet<W> {
    [add(&a[0], &b[0]), add(&a[1], &b[1]), add(&a[2], &b[2])]
}
/// The rates of `a × b`.
#[inline(always)]
fn cross_jet<const W: usize>(a: &Jet<W>, b: &Jet<W>) -> Jet<W> {
    let mut out = [cross(&a[0], &b[0]), add(&cross(&a[1], &b[0]), &cross(&a[0], &b[1])), cross(&a[2], &b[0])];
    axpy(&mut out[2], 2.0, &cross(&a[1], &b[1]));
    axpy(&mut out[2], 1.0, &cross(&a[0], &b[2]));
    out
}
#[cfg(test)]
/// The rates `D^k(u × x + c)` of a rigid field from the jets of `u`, `x`, `c`.
fn rigid_jet<const W: usize>(u: &Jet<W>, x: &Jet<W>, c: &Jet<W>) -> Jet<W> {
    let mut out =
        [add(&cross(&u[0], &x[0]), &c[0]), add(&add(&cross(&u[1], &x[0]), &cross(&u[0], &x[1])), &c[1]), c[2]];
    axpy(&mut out[2], 1.0, &cross(&u[2], &x[0]));
    axpy(&mut out[2], 2.0, &cross(&u[1], &x[1]));
    axpy(&mut out[2], 1.0, &cross(&u[0], &x[2]));
    out
}

/// `a·b` of 3×3 matrices.
#[inline(always)]
fn mat3<const W: usize>(a: &M<W>, b: &M<W>) -> M<W> {
    let mut out = [[Lanes::ZERO; 3]; 3];
    for i in 0..3 {
        for c in 0..3 {
            out[i][c] = a[i][0] * b[0][c] + a[i][1] * b[1][c] + a[i][2] * b[2][c];
        }
    }
    out
}

/// `Σ s·m` of 3×3 matrices, in the order given.
#[inline(always)]
fn combination<const W: usize>(terms: &[(&M<W>, f64)]) -> M<W> {
    let mut out = [[Lanes::ZERO; 3]; 3];
    for (m, s) in terms {
        for i in 0..3 {
            for c in 0..3 {
                out[i][c] += *s * m[i][c];
            }
        }
    }
    out
}

/// `R·∂_a∂_bP` of the three components `p`.
#[inline(always)]
fn rotated_second<const W: usize>(r: &M<W>, p: &[Partials<W>; 3]) -> [[V<W>; 3]; 3] {
    let mut out = [[[Lanes::ZERO; 3]; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            out[a][b] = rot(r, &[p[0].h[a][b], p[1].h[a][b], p[2].h[a][b]]);
        }
    }
    out
}

/// The mass matrix's entry `P⁰_ad = w_d·L⁽⁰⁾_a + c_d·G_a` of the column `d` (its dof `col`) at a
/// row `a` downstream of `d`'s element (its product row `rows_down[a]`).
#[inline(always)]
fn mass_below<const W: usize>(col: &Dof<W>, row: &[Lanes<W>; DOWN]) -> Lanes<W> {
    let (wd, cd) = (&col.w[0], &col.c[0]);
    wd[0] * row[0] + wd[1] * row[1] + wd[2] * row[2] + cd[0] * row[9] + cd[1] * row[10] + cd[2] * row[11]
}

/// Lane `l` of a vector.
#[inline(always)]
fn lane<const W: usize>(x: &V<W>, l: usize) -> [f64; 3] {
    [x[0].0[l], x[1].0[l], x[2].0[l]]
}

/// Component `i` of the `W` strands' vectors `s[l]` (lanes past `s.len()` repeat strand 0's).
#[inline(always)]
fn gather<const W: usize>(s: &[&[f64]], i: usize) -> Lanes<W> {
    let mut o = Lanes::ZERO;
    for l in 0..W {
        o.0[l] = s[if l < s.len() { l } else { 0 }][i];
    }
    o
}

/// A sample point: quadrature points of every element, then the free end (mass 0).
#[derive(Debug, Clone, Copy, Default)]
pub struct Point<const W: usize> {
    pub element: usize,
    pub mass: f64,
    pub x: Jet<W>,
    /// `g_b = Rⱼ·∂_bP(u)` for the element's own coordinates, with rates.
    pub g: [Jet<W>; 3],
    /// `∂_a∂_bP(u)` (values) in the element's frame `Rⱼ`: the Hessian sums take `(Rⱼᵀf)·∂_a∂_bP`,
    /// one rotation per point instead of nine.
    pub ddp: [[V<W>; 3]; 3],
}

/// Per element: `r_{j+1}`, `Rⱼ·∂_bω_a`, `Rⱼ·∂_a∂_bP(ℓ)` (values), and `Rⱼ`.
#[derive(Debug, Clone, Copy, Default)]
struct Element<const W: usize> {
    r_end: V<W>,
    rot: M<W>,
    dw: [[V<W>; 3]; 3],
    ddp_end: [[V<W>; 3]; 3],
}

/// Per reduced coordinate: its twist `(w, c)` with rates, and the row/column sums.
#[derive(Debug, Clone, Copy, Default)]
struct Dof<const W: usize> {
    w: Jet<W>,
    c: Jet<W>,
    /// `T_a = Σ_{p ≥ e_a} J_a × fₚ`, `G_a = Σ m·J_a`, `L⁽ˡ⁾_a = Σ m·x⁽ˡ⁾ × J_a`.
    t: V<W>,
    g: V<W>,
    l: Jet<W>,
    /// Column sums over the points of later elements (`gt`) and all (`all`): `Σ m·J⁽ᵏ⁾`, `Σ m·x × J⁽ᵏ⁾`.
    w_gt: Jet<W>,
    u_gt: Jet<W>,
    w_all: Jet<W>,
    u_all: Jet<W>,
}

/// Suffix sums over the points of elements after `j` for the same-element Hessian block.
#[derive(Debug, Clone, Copy, Default)]
struct After<const W: usize> {
    f: V<W>,
    s: V<W>,
    y: M<W>,
}

/// A column's factors outside its own element (see [`Frames::column`]).
#[derive(Debug, Clone, Copy, Default)]
struct Column<const W: usize> {
    up: [Lanes<W>; 6],
    down: [Lanes<W>; DOWN],
}

/// Which products a field needs: `∂Q/∂q = H·hess + Σₖ dy[k]·Pᵏ`, `∂Q/∂q̇ = Σₖ dv[k]·Pᵏ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Terms {
    pub hess: bool,
    pub dy: [f64; 3],
    pub dv: [f64; 3],
}

/// Buffers and the frames of `W` strands (a bundle, side by side in [`Lanes`]) at one `(q, q̇)`
/// each (allocated once). The methods take the strands' states as slices, one per lane (at most
/// `W`; missing lanes compute strand 0 again, and are not written out).
#[derive(Debug, Clone)]
pub struct Frames<const W: usize = 1> {
    geom: Geometry,
    pub points: Vec<Point<W>>,
    elements: Vec<Element<W>>,
    dofs: Vec<Dof<W>>,
    after: Vec<After<W>>,
    /// The point forces `fₚ` (values), and `Rⱼᵀfₚ` in the frame of the point's element.
    pub f: Vec<V<W>>,
    f_local: Vec<V<W>>,
    /// The `(q, q̇)` of the last [`Frames::update`] (bits) and its number of strands, so fields
    /// sharing these frames at the same states skip the pass.
    key: Vec<u64>,
    key_lanes: usize,
    valid: bool,
    twist_sums: TwistSums,
    /// Per dof `a`, the rows of the Jacobians' products: `(w_a, c_a)` for columns downstream of
    /// `a`'s element, `(L⁽⁰⁾_a, L⁽¹⁾_a, L⁽²⁾_a, G_a, T_a, 0)` for columns upstream.
    rows_up: Vec<[Lanes<W>; 6]>,
    rows_down: Vec<[Lanes<W>; DOWN]>,
    /// `M(q)` (column-major, below the diagonal) as the product `P⁰` of the last
    /// [`Frames::jacobians`] at this state, if `mass_ready`: [`Frames::mass_matrix`] then copies
    /// it instead of its own pass.
    mass: Vec<Lanes<W>>,
    mass_ready: bool,
    /// Per element, `Σ_d xy_d·up_y_d + xv_d·up_v_d` over its columns ([`Frames::system`]'s product; zero between calls).
    ups: Vec<[Lanes<W>; 6]>,
    /// The three columns of one element of [`Frames::system`]'s combined values, before they
    /// are added lane by lane.
    column_buf: Vec<Lanes<W>>,
    /// The element functions at one `u` ([`local::Element::v_fn`]'s output).
    scratch: Box<[[Partials<W>; 3]; 3]>,
    /// The columns `E(u)·e₁`, `E(u)·e₂` at one `u` ([`local::Element::e_fn`]'s output).
    columns: Box<[[Partials<W>; 3]; 2]>,
}

/// Whether `key` (bits of `q` then `q̇`, of `lanes` strands) holds these states.
#[inline(always)]
fn same_state(key: &[u64], lanes: usize, q: &[&[f64]], v: &[&[f64]]) -> bool {
    lanes == q.len() && q.iter().chain(v).flat_map(|s| s.iter()).zip(key).all(|(a, k)| a.to_bits() == *k)
}

/// Lane `l` of a mass matrix stored below the diagonal (column-major `n × n`), with the upper
/// triangle by symmetry.
fn copy_lane<const W: usize>(mass: &[Lanes<W>], n: usize, l: usize, m: &mut [f64]) {
    for (d, col) in m.chunks_exact_mut(n).enumerate() {
        for (a, x) in col.iter_mut().enumerate() {
            *x = if a >= d { mass[d * n + a] } else { mass[a * n + d] }.0[l];
        }
    }
}

/// A bundle's mass matrix handed over by a frames pass ([`Frames::keep_mass`]) with the states
/// it belongs to, for frames shared by several bundles (allocated once).
#[derive(Debug, Clone)]
pub struct KeptMass<const W: usize = 1> {
    n: usize,
    mass: Vec<Lanes<W>>,
    key: Vec<u64>,
    key_lanes: usize,
    valid: bool,
}

impl<const W: usize> KeptMass<W> {
    pub fn new(geom: &Geometry) -> Self {
        let n = geom.ndof();
        KeptMass { n, mass: vec![Lanes::ZERO; n * n], key: vec![0; 2 * n * W], key_lanes: 0, valid: false }
    }

    /// Strand `l`'s `M(q)` (column-major) into `m` if kept at these states; false otherwise.
    pub fn read(&self, q: &[&[f64]], v: &[&[f64]], l: usize, m: &mut [f64]) -> bool {
        if !(self.valid && same_state(&self.key, self.key_lanes, q, v)) {
            return false;
        }
        copy_lane(&self.mass, self.n, l, m);
        true
    }
}

impl<const W: usize> Frames<W> {
    pub fn new(geom: &Geometry) -> Self {
        let n = geom.elements;
        let pe = geom.points_per_element();
        Frames {
            geom: *geom,
            points: vec![Point::default(); n * pe + 1],
            elements: vec![Element::default(); n],
            dofs: vec![Dof::default(); 3 * n],
            after: vec![After::default(); n],
            f: vec![[Lanes::ZERO; 3]; n * pe + 1],
            f_local: vec![[Lanes::ZERO; 3]; n * pe + 1],
            key: vec![0; 6 * n * W],
            key_lanes: 0,
            valid: false,
            twist_sums: TwistSums::new(geom),
            rows_up: vec![[Lanes::ZERO; 6]; 3 * n],
            rows_down: vec![[Lanes::ZERO; DOWN]; 3 * n],
            mass: vec![Lanes::ZERO; 9 * n * n],
            mass_ready: false,
            ups: vec![[Lanes::ZERO; 6]; n],
            column_buf: vec![Lanes::ZERO; 9 * n],
            scratch: Box::default(),
            columns: Box::default(),
        }
    }

    /// [`Frames::update`] unless the frames already hold these `(q, q̇)` (same bits).
    #[inline(always)]
    pub fn ensure(&mut self, q: &[&[f64]], v: &[&[f64]]) {
        let n = self.geom.ndof();
        let same = self.valid && same_state(&self.key, self.key_lanes, q, v);
        if !same {
            self.update(q, v);
            for (k, a) in self.key.iter_mut().zip(q.iter().chain(v).flat_map(|s| s.iter())) {
                *k = a.to_bits();
            }
            self.key_lanes = q.len();
            self.valid = (1..=W).contains(&q.len()) && q.len() == v.len() && q.iter().chain(v).all(|s| s.len() == n);
        }
    }

    /// Hand the mass matrix of the last [`Frames::jacobians`] or [`Frames::system`] (if one ran at
    /// the current states) to `kept`, with those states (the buffers are exchanged, not copied):
    /// frames shared by several bundles are overwritten by the next bundle's pass.
    pub fn keep_mass(&mut self, kept: &mut KeptMass<W>) {
        if !(self.mass_ready && self.valid) {
            return;
        }
        std::mem::swap(&mut self.mass, &mut kept.mass);
        kept.key.copy_from_slice(&self.key);
        (kept.key_lanes, kept.valid) = (self.key_lanes, true);
        self.mass_ready = false;
    }

    /// Add the generalised forces `Q_a = Σₚ J_a(xₚ)·fₚ` of `self.f` to `out`, strand `l` at
    /// `out[at[l]..at[l] + 3N]`, in `O(N)`: own points `Σ g_a·f`, later points
    /// `w_a·Σ x×f + c_a·Σ f` (suffix sums).
    #[inline(always)]
    pub fn add_generalized(&self, at: &[usize], out: &mut [f64]) {
        let ne = self.geom.elements;
        let pe = self.geom.points_per_element();
        let (mut fs, mut xf) = ([Lanes::ZERO; 3], [Lanes::ZERO; 3]);
        for j in (0..ne).rev() {
            let end = if j + 1 == ne { self.points.len() } else { (j + 1) * pe };
            let mut own = [Lanes::ZERO; 3];
            for (pt, f) in self.points[j * pe..end].iter().zip(&self.f[j * pe..end]) {
                for (b, o) in own.iter_mut().enumerate() {
                    *o += dot(&pt.g[b][0], f);
                }
            }
            for (b, o) in own.iter().enumerate() {
                let dof = &self.dofs[3 * j + b];
                let q = *o + dot(&dof.w[0], &xf) + dot(&dof.c[0], &fs);
                for (l, &o) in at.iter().enumerate() {
                    out[o + 3 * j + b] += q.0[l];
                }
            }
            for (pt, f) in self.points[j * pe..end].iter().zip(&self.f[j * pe..end]) {
                fs = add(&fs, f);
                xf = add(&xf, &cross(&pt.x[0], f));
            }
        }
    }

    /// The one `O(N)` pass: positions, twists and own columns with their rates along `q̇`, and the
    /// local second derivatives, in plain arithmetic from the element functions of [`super::local`]
    /// (tested equal to [`Frames::update_by_duals`]); strand `l`'s `(q, q̇)` is `(q[l], v[l])`.
    #[inline(always)]
    pub fn update(&mut self, q: &[&[f64]], v: &[&[f64]]) {
        self.valid = false;
        self.mass_ready = false;
        let geom = self.geom;
        let (one, zero) = (Lanes::splat(1.0), Lanes::ZERO);
        let eye = [[one, zero, zero], [zero, one, zero], [zero, zero, one]];
        let mut rm: [M<W>; 3] = [eye, [[zero; 3]; 3], [[zero; 3]; 3]];
        let mut r: Jet<W> = [[zero; 3]; 3];
        // (by index: `p.map` would copy the whole numbers)
        let parts = |p: &[Partials<W>; 3]| -> Jet<W> {
            [[p[0].v, p[1].v, p[2].v], [p[0].t, p[1].t, p[2].t], [p[0].tt, p[1].tt, p[2].tt]]
        };
        let grad = |p: &[Partials<W>; 3], b: usize| -> Jet<W> {
            [
                [p[0].g[b], p[1].g[b], p[2].g[b]],
                [p[0].gt[b], p[1].gt[b], p[2].gt[b]],
                [p[0].gtt[b], p[1].gtt[b], p[2].gtt[b]],
            ]
        };
        for j in 0..geom.elements {
            let qj = [gather(q, 3 * j), gather(q, 3 * j + 1), gather(q, 3 * j + 2)];
            let vj = [gather(v, 3 * j), gather(v, 3 * j + 1), gather(v, 3 * j + 2)];
            let mut el = local::Element::new(&qj, &vj);
            let rv = rm[0];
            let (sp, pe) = (geom.per_section(), geom.points_per_element());
            for k in 0..QUAD {
                let u = geom.quadrature(k).0;
                el.v_fn(u, &mut self.scratch[..1], 1);
                if sp > 1 {
                    el.e_fn(u, &mut self.columns);
                }
                for i in 0..sp {
                    let (_, mass, d) = geom.sample(k * sp + i);
                    let mut y = self.scratch[0];
                    if sp > 1 {
                        // the material point P(u) + E(u)·(0, d₁, d₂) off the centreline
                        for (c, yc) in y.iter_mut().enumerate() {
                            yc.add_scaled(d[0], &self.columns[0][c]);
                            yc.add_scaled(d[1], &self.columns[1][c]);
                        }
                    }
                    let p = &y;
                    let pt = &mut self.points[j * pe + k * sp + i];
                    (pt.element, pt.mass) = (j, mass);
                    pt.x = add_jet(&r, &apply(&rm, &parts(p)));
                    for b in 0..3 {
                        pt.g[b] = apply(&rm, &grad(p, b));
                    }
                    pt.ddp = local_second(p);
                }
            }
            // ω_a = V(ℓ, e_a), and P(ℓ) = ω₀
            el.v_fn(geom.ell, &mut self.scratch[..], 1);
            let omega = &self.scratch;
            let p_end = &omega[0];
            let o = add_jet(&r, &apply(&rm, &parts(p_end)));
            let dp_end = [apply(&rm, &grad(p_end, 0)), apply(&rm, &grad(p_end, 1)), apply(&rm, &grad(p_end, 2))];
            let ddp_end = rotated_second(&rv, p_end);
            if j + 1 == geom.elements {
                self.points[geom.elements * pe] =
                    Point { element: j, mass: 0.0, x: o, g: dp_end, ddp: local_second(p_end) };
            }
            for a in 0..3 {
                let w = apply(&rm, &parts(&omega[a]));
                let c = add_jet(&dp_end[a], &cross_jet(&o, &w));
                self.dofs[3 * j + a].w = w;
                self.dofs[3 * j + a].c = c;
            }
            let mut dw = [[[zero; 3]; 3]; 3];
            for a in 0..3 {
                for b in 0..3 {
                    dw[a][b] = rot(&rv, &[omega[a][0].g[b], omega[a][1].g[b], omega[a][2].g[b]]);
                }
            }
            self.elements[j] = Element { r_end: o[0], rot: rv, dw, ddp_end };
            let e = el.rotation(geom.ell, omega);
            let mm = mat3::<W>;
            let (r0e0, r1e0, r0e1, r2e0, r1e1, r0e2) = (
                mm(&rm[0], &e[0]),
                mm(&rm[1], &e[0]),
                mm(&rm[0], &e[1]),
                mm(&rm[2], &e[0]),
                mm(&rm[1], &e[1]),
                mm(&rm[0], &e[2]),
            );
            rm = [
                r0e0,
                combination(&[(&r1e0, 1.0), (&r0e1, 1.0)]),
                combination(&[(&r2e0, 1.0), (&r1e1, 2.0), (&r0e2, 1.0)]),
            ];
            r = o;
        }
    }

    /// Column `d`'s factors of `hess·H + Σₖ coₖ·Pᵏ` outside its own element: the entry of a row
    /// `a` upstream is `up·rows_up[a]`, of a row downstream `down·rows_down[a]` (see
    /// [`Frames::jacobians`]).
    #[inline(always)]
    fn column(&self, co: &[f64; 3], hess: f64, d: usize, out: &mut Column<W>) {
        let col = &self.dofs[d];
        let comb = |x: &Jet<W>| -> V<W> {
            [
                co[0] * x[0][0] + co[1] * x[1][0] + co[2] * x[2][0],
                co[0] * x[0][1] + co[1] * x[1][1] + co[2] * x[2][1],
                co[0] * x[0][2] + co[1] * x[1][2] + co[2] * x[2][2],
            ]
        };
        // Rows a upstream of d's element: Σₖ coₖ·Pᵏ_ad = w_a·(Σₖ coₖ·U⁽ᵏ⁾_d) + c_a·(Σₖ coₖ·W⁽ᵏ⁾_d),
        // with the Hessian's c_a·… w_a·T_d.
        out.up = six(&add(&scale(&col.t, Lanes::splat(hess)), &comb(&col.u_all)), &comb(&col.w_all));
        // Rows a downstream: Pᵏ_ad = Σ_{a'+b'=k} coef·w_d⁽ᵃ'⁾·L⁽ᵇ'⁾_a + c_d⁽ᵏ⁾·G_a, so
        // Σₖ coₖ·Pᵏ = A₀·L⁽⁰⁾ + A₁·L⁽¹⁾ + A₂·L⁽²⁾ + C·G with per-column A_b, C; with the
        // Hessian's `w_d·T_a`, one dot product with the row `(L⁽⁰⁾, L⁽¹⁾, L⁽²⁾, G, T)` of `a`.
        let (w, c) = (&col.w, &col.c);
        let mut a0 = [Lanes::ZERO; 3];
        let mut a1 = [Lanes::ZERO; 3];
        for k in 0..3 {
            axpy(&mut a0, co[k], &w[k]);
        }
        axpy(&mut a1, co[1], &w[0]);
        axpy(&mut a1, 2.0 * co[2], &w[1]);
        let (a2, cc, t) = (scale(&w[0], Lanes::splat(co[2])), comb(c), scale(&w[0], Lanes::splat(hess)));
        out.down = [
            a0[0],
            a0[1],
            a0[2],
            a1[0],
            a1[1],
            a1[2],
            a2[0],
            a2[1],
            a2[2],
            cc[0],
            cc[1],
            cc[2],
            t[0],
            t[1],
            t[2],
            Lanes::ZERO,
        ];
    }

    /// `Rⱼᵀfₚ` of every point (after the fields wrote `f`), for the Hessian sums.
    #[inline(always)]
    fn local_forces(&mut self) {
        for ((fl, f), pt) in self.f_local.iter_mut().zip(&self.f).zip(&self.points) {
            *fl = mat_t(&self.elements[pt.element].rot, f, true);
        }
    }

    /// The 3×3 block of element `j` on the diagonal, indexed `[aa][b]` for the row `a = 3j + aa`
    /// and the column `d = 3j + b`: `(P⁰, P¹, P²)_ad` and, if `hess`, `H_ad`. All nine entries
    /// in one pass over the element's points (after [`Frames::local_forces`]).
    #[inline(always)]
    fn element_block(&self, hess: bool, j: usize, out: &mut ([[V<W>; 3]; 3], M<W>)) {
        let (el, af, dofs) = (&self.elements[j], &self.after[j], &self.dofs[3 * j..3 * j + 3]);
        let (p, h) = out;
        *h = [[Lanes::ZERO; 3]; 3];
        for (aa, (pa, ha)) in p.iter_mut().zip(h.iter_mut()).enumerate() {
            let (w, c) = (&dofs[aa].w[0], &dofs[aa].c[0]);
            for (b, pab) in pa.iter_mut().enumerate() {
                let col = &dofs[b];
                for k in 0..3 {
                    pab[k] = dot(w, &col.u_gt[k]) + dot(c, &col.w_gt[k]);
                }
                if hess {
                    let wd = &col.w[0];
                    let yw = rot(&af.y, wd);
                    let tr = af.y[0][0] + af.y[1][1] + af.y[2][2];
                    let z = [yw[0] - tr * wd[0], yw[1] - tr * wd[1], yw[2] - tr * wd[2]];
                    ha[b] = dot(&af.f, &el.ddp_end[aa][b]) + dot(&el.dw[aa][b], &af.s) + dot(w, &z);
                }
            }
        }
        let last = usize::from(j + 1 == self.geom.elements);
        let pe = self.geom.points_per_element();
        let range = j * pe..(j + 1) * pe + last;
        for (pt, fl) in self.points[range.clone()].iter().zip(&self.f_local[range]) {
            for aa in 0..3 {
                for b in 0..3 {
                    if hess {
                        h[aa][b] += dot(fl, &pt.ddp[aa][b]);
                    }
                    for k in 0..3 {
                        p[aa][b][k] += pt.mass * dot(&pt.g[aa][0], &pt.g[b][k]);
                    }
                }
            }
        }
    }

    /// Overwrite `dfdy`, `dfdv` (column-major `3N × 3N`, strand `l` at `l·9N²`; as many strands as
    /// `dfdy` holds blocks) with the field's Jacobians; `self.f` holds the point forces at the
    /// state of the last [`Frames::update`].
    #[inline(always)]
    pub fn jacobians(&mut self, terms: Terms, dfdy: &mut [f64], dfdv: &mut [f64]) {
        let n = self.geom.ndof();
        let nn = n * n;
        let strands = (dfdy.len() / nn).min(W);
        self.sums();
        self.local_forces();
        let with_v = terms.dv.iter().any(|&c| c != 0.0);
        let hs = if terms.hess { 1.0 } else { 0.0 };
        let put = |buf: &mut [f64], at: usize, x: Lanes<W>| {
            for l in 0..strands {
                buf[l * nn + at] = x.0[l];
            }
        };
        let mut block: ([[V<W>; 3]; 3], M<W>) = Default::default();
        let (mut cy, mut cv) = (Column::default(), Column::default());
        for d in 0..n {
            let i = d / 3;
            if d % 3 == 0 {
                self.element_block(terms.hess, i, &mut block);
            }
            self.column(&terms.dy, hs, d, &mut cy);
            if with_v {
                self.column(&terms.dv, 0.0, d, &mut cv);
            }
            for (a, row) in self.rows_up[..3 * i].iter().enumerate() {
                put(dfdy, d * n + a, dot_n(&cy.up, row));
                if with_v {
                    put(dfdv, d * n + a, dot_n(&cv.up, row));
                }
            }
            // and the mass matrix below the diagonal
            let col = &self.dofs[d];
            let mcol = &mut self.mass[d * n..(d + 1) * n];
            for (a, (m, row)) in mcol.iter_mut().zip(&self.rows_down).enumerate().skip(3 * i + 3) {
                put(dfdy, d * n + a, dot_n(&cy.down, row));
                *m = mass_below(col, row);
                if with_v {
                    put(dfdv, d * n + a, dot_n(&cv.down, row));
                }
            }
            for a in 3 * i..3 * i + 3 {
                let (p, h) = (block.0[a % 3][d % 3], block.1[a % 3][d % 3]);
                put(dfdy, d * n + a, hs * h + terms.dy[0] * p[0] + terms.dy[1] * p[1] + terms.dy[2] * p[2]);
                if with_v {
                    put(dfdv, d * n + a, terms.dv[0] * p[0] + terms.dv[1] * p[1] + terms.dv[2] * p[2]);
                }
                if a >= d {
                    self.mass[d * n + a] = p[0];
                }
            }
        }
        // (below the diagonal: `mass_matrix` reads the rest by symmetry)
        self.mass_ready = true;
    }

    /// For [`Frames::system`]: the three columns `d = 3i + b` of element `i` (their factors
    /// into `cys`, `cvs`), their combined values off the element's diagonal block into
    /// `buf[b·3N..]` (rows upstream `up·rows_up[a]`, downstream `down·rows_down[a]`, each row
    /// read once for the three columns) and their mass below it.
    #[inline(always)]
    fn element_columns(
        &mut self,
        terms: &Terms,
        hs: f64,
        mix: &impl Fn(Lanes<W>, Lanes<W>) -> Lanes<W>,
        i: usize,
        (cys, cvs): (&mut [Column<W>; 3], &mut [Column<W>; 3]),
        buf: &mut [Lanes<W>],
    ) {
        let n = self.geom.ndof();
        let (mut up, mut down) = ([[Lanes::ZERO; 6]; 3], [[Lanes::ZERO; DOWN]; 3]);
        for b in 0..3 {
            let (mut cy, mut cv) = (Column::default(), Column::default());
            self.column(&terms.dy, hs, 3 * i + b, &mut cy);
            self.column(&terms.dv, 0.0, 3 * i + b, &mut cv);
            up[b] = std::array::from_fn(|k| mix(cy.up[k], cv.up[k]));
            down[b] = std::array::from_fn(|k| mix(cy.down[k], cv.down[k]));
            (cys[b], cvs[b]) = (cy, cv);
        }
        let (t0, rest) = buf.split_at_mut(n);
        let (t1, t2) = rest.split_at_mut(n);
        for (a, row) in self.rows_up[..3 * i].iter().enumerate() {
            (t0[a], t1[a], t2[a]) = (dot_n(&up[0], row), dot_n(&up[1], row), dot_n(&up[2], row));
        }
        // and the mass matrix below the diagonal
        let dofs = &self.dofs[3 * i..3 * i + 3];
        for (a, row) in self.rows_down.iter().enumerate().skip(3 * i + 3) {
            (t0[a], t1[a], t2[a]) = (dot_n(&down[0], row), dot_n(&down[1], row), dot_n(&down[2], row));
            for (b, col) in dofs.iter().enumerate() {
                self.mass[(3 * i + b) * n + a] = mass_below(col, row);
            }
        }
    }

    /// [`Frames::jacobians`] straight into the implicit system: `A += scale_y·∂F/∂y +
    /// scale_v·∂F/∂ẏ + scale_m·M` in each strand's dense block of a solver's storage (`block.layout[l]`), and
    /// the product `out += s·(∂F/∂y·xy + ∂F/∂ẏ·xv)` (strand `l`'s dofs at `at[l]` of the
    /// vectors) when asked for.
    ///
    /// **Why it is cheaper.** Outside a column's own element both Jacobians are one dot product
    /// of a per-row vector with a per-column one (`rows_up[a]·up_d`, `rows_down[a]·down_d`), so
    /// their combination in `A` is one dot product with the combined column
    /// `scale_y·up_y + scale_v·up_v` (and so for `down`) instead of two, and `∂F/∂y`, `∂F/∂ẏ`
    /// are never stored nor scattered. The product needs no entries either: for the rows
    /// downstream of the columns of elements `< e`, `Σ_d (∂F/∂y)_ad·xy_d = rows_down[a]·Σ_d
    /// xy_d·down_d` is a prefix sum over the columns, for the rows upstream a suffix sum of
    /// `xy_d·up_d`; only the 3×3 blocks on the diagonal are multiplied entry by entry. The mass
    /// matrix is left as [`Frames::jacobians`] leaves it. Same sums as the triplet path up to
    /// round-off (tested).
    #[inline(always)]
    pub fn system(&mut self, terms: Terms, at: &[usize], block: DenseBlock<'_>) {
        let (ne, n) = (self.geom.elements, self.geom.ndof());
        self.sums();
        self.local_forces();
        let hs = if terms.hess { 1.0 } else { 0.0 };
        let DenseBlock { target, layout, scale_y: sy, scale_v: sv, scale_m: sm, mut product } = block;
        let strands = at.len().min(layout.len()).min(W);
        // a zero scale contributes nothing (as in the triplet path)
        let mix = |y: Lanes<W>, v: Lanes<W>| {
            (if sy == 0.0 { Lanes::ZERO } else { sy * y }) + (if sv == 0.0 { Lanes::ZERO } else { sv * v })
        };
        let (mut acc_down, mut acc_up) = ([Lanes::ZERO; DOWN], [Lanes::ZERO; 6]);
        let mut eblock: ([[V<W>; 3]; 3], M<W>) = Default::default();
        let mut buf = std::mem::take(&mut self.column_buf);
        let (mut cys, mut cvs) = ([Column::default(); 3], [Column::default(); 3]);
        for d in 0..n {
            let (i, bb) = (d / 3, d % 3);
            if bb == 0 {
                self.element_block(terms.hess, i, &mut eblock);
                self.element_columns(&terms, hs, &mix, i, (&mut cys, &mut cvs), &mut buf);
            }
            let (cy, cv) = (&cys[bb], &cvs[bb]);
            let tcol = &mut buf[bb * n..(bb + 1) * n];
            // the product's inputs of this column, strand by strand
            let (mut xy, mut xv) = (Lanes::<W>::ZERO, Lanes::<W>::ZERO);
            if let Some(p) = product.as_ref() {
                for l in 0..W {
                    let o = at[if l < strands { l } else { 0 }];
                    (xy.0[l], xv.0[l]) = (p.xy[o + d], p.xv[o + d]);
                }
            }
            if let Some(p) = product.as_mut() {
                if d % 3 == 0 {
                    // rows of element i: the columns of the elements before it are all summed
                    for a in 3 * i..3 * i + 3 {
                        let x = p.s * dot_n(&acc_down, &self.rows_down[a]);
                        for (l, &o) in at[..strands].iter().enumerate() {
                            p.out[o + a] += x.0[l];
                        }
                    }
                }
                for k in 0..DOWN {
                    acc_down[k] += xy * cy.down[k] + xv * cv.down[k];
                }
                let ups = &mut self.ups[i];
                for k in 0..6 {
                    ups[k] += xy * cy.up[k] + xv * cv.up[k];
                }
            }
            for a in 3 * i..3 * i + 3 {
                let (p, h) = (eblock.0[a % 3][d % 3], eblock.1[a % 3][d % 3]);
                let ry = hs * h + terms.dy[0] * p[0] + terms.dy[1] * p[1] + terms.dy[2] * p[2];
                let rv = terms.dv[0] * p[0] + terms.dv[1] * p[1] + terms.dv[2] * p[2];
                tcol[a] = mix(ry, rv);
                if let Some(pr) = product.as_mut() {
                    let x = pr.s * (ry * xy + rv * xv);
                    for (l, &o) in at[..strands].iter().enumerate() {
                        pr.out[o + a] += x.0[l];
                    }
                }
                if a >= d {
                    self.mass[d * n + a] = p[0];
                }
            }
            if sm != 0.0 {
                // column d of M: below the diagonal as just written, above it by symmetry (the
                // rows a < d of earlier columns)
                for (a, t) in tcol.iter_mut().enumerate() {
                    let m = if a >= d { self.mass[d * n + a] } else { self.mass[a * n + d] };
                    *t += sm * m;
                }
            }
            for (l, &(base, stride)) in layout[..strands].iter().enumerate() {
                let start = base as usize + d * stride as usize;
                for (t, x) in target[start..start + n].iter_mut().zip(tcol.iter()) {
                    *t += x.0[l];
                }
            }
        }
        self.column_buf = buf;
        if let Some(p) = product.as_mut() {
            // rows of element e: the columns of the elements after it (suffix sums)
            for e in (0..ne).rev() {
                for a in 3 * e..3 * e + 3 {
                    let x = p.s * dot_n(&acc_up, &self.rows_up[a]);
                    for (l, &o) in at[..strands].iter().enumerate() {
                        p.out[o + a] += x.0[l];
                    }
                }
                for k in 0..6 {
                    acc_up[k] += self.ups[e][k];
                }
                self.ups[e] = [Lanes::ZERO; 6];
            }
        }
        // (below the diagonal: `mass_matrix` reads the rest by symmetry)
        self.mass_ready = true;
    }

    /// Strand `l`'s `M(q)` (column-major `3N × 3N`) from the last [`Frames::update`] (the
    /// product `P⁰`): the one [`Frames::jacobians`] made at this state if it ran (copied), else
    /// the frames' positions, own columns and twists through [`super::mass::mass_from_twists`]
    /// (tested equal).
    pub fn mass_matrix(&mut self, l: usize, m: &mut [f64]) {
        if self.mass_ready {
            copy_lane(&self.mass, self.geom.ndof(), l, m);
            return;
        }
        self.mass_matrix_by_twists(l, m);
    }

    /// [`Frames::mass_matrix`] by [`super::mass::mass_from_twists`] (the reference of the product
    /// the Jacobians leave).
    pub fn mass_matrix_by_twists(&mut self, l: usize, m: &mut [f64]) {
        let (points, dofs) = (&self.points, &self.dofs);
        let point = |p: usize| {
            let pt = &points[p];
            (lane(&pt.x[0], l), [lane(&pt.g[0][0], l), lane(&pt.g[1][0], l), lane(&pt.g[2][0], l)])
        };
        mass_from_twists(
            &self.geom,
            point,
            |d| (lane(&dofs[d].w[0], l), lane(&dofs[d].c[0], l)),
            &mut self.twist_sums,
            m,
        );
    }

    /// The row and column sums of the module docs in `O(N)`: a point downstream of dof `d`
    /// contributes `J_d = w_d × x + c_d`, so its sums over those points are the twist `(w_d, c_d)`
    /// applied to the suffix moments of the points ([`Moments`]: `Σf, Σx×f, Σx fᵀ, Σx·f, Σm,
    /// Σm·x⁽ᵏ⁾, Σm·x⁽ᵏ⁾·x, Σm·x x⁽ᵏ⁾ᵀ`) by `a × (w × b) = w·(a·b) − b·(a·w)`; the points of
    /// the dof's own element are summed directly. Tested equal to [`Frames::sums_by_points`].
    /// Each dof's rows of the products (`rows_up`, `rows_down`) are written as its sums are done.
    #[inline(always)]
    fn sums(&mut self) {
        let ne = self.geom.elements;
        let pe = self.geom.points_per_element();
        let mut mo = Moments::<W>::default();
        for j in (0..ne).rev() {
            let end = if j + 1 == ne { self.points.len() } else { (j + 1) * pe };
            for b in 0..3 {
                let (w, c) = (&self.dofs[3 * j + b].w, &self.dofs[3 * j + b].c);
                // downstream of element j
                let t = add(&sub(&mat_t(&mo.xft, &w[0], false), &scale(&w[0], mo.xdf)), &cross(&c[0], &mo.f));
                let g = mo.rigid(w, c, 0);
                // Σ m·x⁽ᵏ⁾ × (w × x + c) = w·S_k − T_k·w + X⁽ᵏ⁾ × c
                let mut l = [[Lanes::ZERO; 3]; 3];
                for (k, lk) in l.iter_mut().enumerate() {
                    *lk = add(&sub(&scale(&w[0], mo.s[k]), &mat_t(&mo.t[k], &w[0], false)), &cross(&mo.x[k], &c[0]));
                }
                let w_gt = [g, mo.rigid(w, c, 1), mo.rigid(w, c, 2)];
                let u_gt = [mo.moment(w, c, 0), mo.moment(w, c, 1), mo.moment(w, c, 2)];
                let dof = &mut self.dofs[3 * j + b];
                (dof.t, dof.g, dof.l, dof.w_gt, dof.u_gt) = (t, g, l, w_gt, u_gt);
            }
            // the element's own points, added to the three dofs' sums point by point (each
            // point's x and f read once for the three)
            let (mut w_own, mut u_own) = ([[[Lanes::ZERO; 3]; 3]; 3], [[[Lanes::ZERO; 3]; 3]; 3]);
            let dofs = &mut self.dofs[3 * j..3 * j + 3];
            for (pt, f) in self.points[j * pe..end].iter().zip(&self.f[j * pe..end]) {
                for (b, dof) in dofs.iter_mut().enumerate() {
                    let jd = &pt.g[b];
                    dof.t = add(&dof.t, &cross(&jd[0], f));
                    if pt.mass == 0.0 {
                        continue;
                    }
                    let m = pt.mass;
                    axpy(&mut dof.g, m, &jd[0]);
                    // (x⁽⁰⁾ × J⁽⁰⁾ serves both L⁽⁰⁾ and the own moment U⁽⁰⁾)
                    let x0j0 = cross(&pt.x[0], &jd[0]);
                    axpy(&mut dof.l[0], m, &x0j0);
                    axpy(&mut w_own[b][0], m, &jd[0]);
                    axpy(&mut u_own[b][0], m, &x0j0);
                    for k in 1..3 {
                        axpy(&mut dof.l[k], m, &cross(&pt.x[k], &jd[0]));
                        axpy(&mut w_own[b][k], m, &jd[k]);
                        axpy(&mut u_own[b][k], m, &cross(&pt.x[0], &jd[k]));
                    }
                }
            }
            for (b, dof) in dofs.iter_mut().enumerate() {
                for k in 0..3 {
                    dof.w_all[k] = add(&dof.w_gt[k], &w_own[b][k]);
                    dof.u_all[k] = add(&dof.u_gt[k], &u_own[b][k]);
                }
                // the dof's rows of the products (see `rows_up`, `rows_down`)
                self.rows_up[3 * j + b] = six(&dof.w[0], &dof.c[0]);
                let (l, g, t) = (&dof.l, &dof.g, &dof.t);
                self.rows_down[3 * j + b] = [
                    l[0][0],
                    l[0][1],
                    l[0][2],
                    l[1][0],
                    l[1][1],
                    l[1][2],
                    l[2][0],
                    l[2][1],
                    l[2][2],
                    g[0],
                    g[1],
                    g[2],
                    t[0],
                    t[1],
                    t[2],
                    Lanes::ZERO,
                ];
            }
            // the same-element Hessian's suffix sums (y = x − r_{j+1})
            let r = self.elements[j].r_end;
            let rf = cross(&r, &mo.f);
            let s = sub(&mo.xf, &rf);
            let mut y = [[Lanes::ZERO; 3]; 3];
            for p in 0..3 {
                for q in 0..3 {
                    y[p][q] = mo.xft[p][q] - r[p] * mo.f[q];
                }
            }
            self.after[j] = After { f: mo.f, s, y };
            for (pt, f) in self.points[j * pe..end].iter().zip(&self.f[j * pe..end]) {
                mo.add(pt, f);
            }
        }
    }

    /// The row and column sums of the module docs by direct loops over the points (`O(N²)`):
    /// the reference [`Frames::sums`] is tested against.
    #[cfg(test)]
    fn sums_by_points(&mut self) {
        let ne = self.geom.elements;
        let pe = self.geom.points_per_element();
        let z = [Lanes::ZERO; 3];
        for (d, dof) in self.dofs.iter_mut().enumerate() {
            let (i, b) = (d / 3, d % 3);
            let (mut t, mut g, mut l) = (z, z, [z; 3]);
            let (mut w_gt, mut u_gt, mut w_own, mut u_own) = ([z; 3], [z; 3], [z; 3], [z; 3]);
            for (pt, f) in self.points.iter().zip(&self.f).skip(i * pe) {
                let own = pt.element == i;
                let jd = if own { pt.g[b] } else { rigid_jet(&dof.w, &pt.x, &dof.c) };
                t = add(&t, &cross(&jd[0], f));
                if pt.mass == 0.0 {
                    continue;
                }
                let m = pt.mass;
                axpy(&mut g, m, &jd[0]);
                for k in 0..3 {
                    axpy(&mut l[k], m, &cross(&pt.x[k], &jd[0]));
                    let (ws, us) = if own { (&mut w_own, &mut u_own) } else { (&mut w_gt, &mut u_gt) };
                    axpy(&mut ws[k], m, &jd[k]);
                    axpy(&mut us[k], m, &cross(&pt.x[0], &jd[k]));
                }
            }
            dof.t = t;
            dof.g = g;
            dof.l = l;
            dof.w_gt = w_gt;
            dof.u_gt = u_gt;
            dof.w_all = [0, 1, 2].map(|k| add(&w_gt[k], &w_own[k]));
            dof.u_all = [0, 1, 2].map(|k| add(&u_gt[k], &u_own[k]));
        }
        // Suffix sums of f, y × f, y fᵀ over the points after element j (y = x − r_{j+1}).
        let (mut fs, mut xf, mut xx) = (z, z, [z; 3]);
        for j in (0..ne).rev() {
            let r = self.elements[j].r_end;
            let rfs = cross(&r, &fs);
            let s = [xf[0] - rfs[0], xf[1] - rfs[1], xf[2] - rfs[2]];
            let y = [0, 1, 2].map(|p| [0, 1, 2].map(|q| xx[p][q] - r[p] * fs[q]));
            self.after[j] = After { f: fs, s, y };
            let end = if j + 1 == ne { self.points.len() } else { (j + 1) * pe };
            for (pt, f) in self.points[j * pe..end].iter().zip(&self.f[j * pe..end]) {
                let x = pt.x[0];
                fs = add(&fs, f);
                xf = add(&xf, &cross(&x, f));
                for p in 0..3 {
                    for q in 0..3 {
                        xx[p][q] += x[p] * f[q];
                    }
                }
            }
        }
    }
}

impl Frames<1> {
    /// [`Frames::update`] of one strand by nested dual numbers ([`Local`] on [`Tv`] and
    /// `Dual<f64, 3>`): the reference the plain pass is tested against.
    pub fn update_by_duals(&mut self, q: &[f64], v: &[f64]) {
        self.valid = false;
        self.mass_ready = false;
        let geom = self.geom;
        let mut rm: M3<Tv> = identity();
        let mut r = V3([Tv::cst0(); 3]);
        let one = |x: [f64; 3]| x.map(|c| Lanes([c]));
        for j in 0..geom.elements {
            let qj = [0, 1, 2].map(|a| q[3 * j + a]);
            let l = Local::new([0, 1, 2].map(|a| seed_tv(qj[a], v[3 * j + a])), &geom);
            let l2 = Local::new([0, 1, 2].map(|a| Dual::<f64, 3>::var(qj[a], a)), &geom);
            let rv: M<1> = rm.map(|row| row.map(|x| Lanes([x.v.v])));
            let second = |p: &[V3<Dual<f64, 3>>; 3]| -> [[V<1>; 3]; 3] {
                [0, 1, 2].map(|a| [0, 1, 2].map(|b| rot(&rv, &one(p[a].0.map(|c| c.d[b])))))
            };
            let pe = geom.points_per_element();
            for k in 0..pe {
                let x = r.add(&mat_vec(&rm, &l.p[k]));
                self.points[j * pe + k] = Point {
                    element: j,
                    mass: geom.sample(k).1,
                    x: jet(&x),
                    g: [0, 1, 2].map(|b| jet(&mat_vec(&rm, &l.dp[k][b]))),
                    ddp: [0, 1, 2].map(|a| [0, 1, 2].map(|b| one(l2.dp[k][a].0.map(|c| c.d[b])))),
                };
            }
            let o = r.add(&mat_vec(&rm, &l.p_end));
            let ddp_end = second(&l2.dp_end);
            if j + 1 == geom.elements {
                self.points[geom.elements * pe] = Point {
                    element: j,
                    mass: 0.0,
                    x: jet(&o),
                    g: [0, 1, 2].map(|b| jet(&mat_vec(&rm, &l.dp_end[b]))),
                    ddp: [0, 1, 2].map(|a| [0, 1, 2].map(|b| one(l2.dp_end[a].0.map(|c| c.d[b])))),
                };
            }
            for a in 0..3 {
                let w = mat_vec(&rm, &l.omega[a]);
                let c = mat_vec(&rm, &l.dp_end[a]).add(&o.cross(&w));
                self.dofs[3 * j + a].w = jet(&w);
                self.dofs[3 * j + a].c = jet(&c);
            }
            let dw = [0, 1, 2].map(|a| [0, 1, 2].map(|b| rot(&rv, &one(l2.omega[a].0.map(|c| c.d[b])))));
            self.elements[j] = Element { r_end: one(o.0.map(|c| c.v.v)), rot: rv, dw, ddp_end };
            rm = mat_mul(&rm, &l.rot);
            r = o;
        }
    }
}

trait Zero {
    fn cst0() -> Self;
}
impl Zero for Tv {
    fn cst0() -> Tv {
        <Tv as crate::linalg::dual::Scalar>::cst(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random(seed: u64, n: usize, scale: f64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                scale * (((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0)
            })
            .collect()
    }

    /// Every vector the frames hold, each with its kind (which field of which record).
    fn flatten(fr: &Frames<1>) -> Vec<(usize, [f64; 3])> {
        flatten_lane(fr, 0)
    }

    #[test]
    fn plain_frames_equal_the_nested_dual_frames() {
        // Two exact evaluations of the same derivatives (closed-form chain rule and Leibniz against
        // nested dual numbers): they differ by round-off only. Each kind of vector (positions,
        // columns, their rates, second derivatives) has its own scale, so the tolerance is relative
        // to the largest vector of the same kind over the strand (a few tens of ε: 1e-13);
        // curvatures from 0 (|Ω| → 0: the series branch) and 1e-6 to 300/m (x = ℓ²|q|² up to ~40:
        // the closed-form branch), velocities up to 50/m/s.
        let geom = Geometry { elements: 6, ell: 0.02, line_mass: 1.3e-5, section: 2e-3 };
        let n = geom.ndof();
        let mut worst = 0.0f64;
        for (seed, scale) in [(1u64, 0.0), (2, 1e-6), (3, 1.0), (4, 30.0), (5, 80.0), (6, 300.0)] {
            let q = random(seed, n, scale);
            let v = random(seed + 100, n, 50.0);
            let (mut a, mut b) = (Frames::<1>::new(&geom), Frames::<1>::new(&geom));
            a.update(&[&q], &[&v]);
            b.update_by_duals(&q, &v);
            let (fa, fb) = (flatten(&a), flatten(&b));
            let norm = |v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let scale_of =
                |kind: usize| fb.iter().filter(|(k, _)| *k == kind).map(|(_, v)| norm(v)).fold(0.0, f64::max);
            for ((kind, x), (_, y)) in fa.iter().zip(&fb) {
                let s = scale_of(*kind);
                let err = norm(&[x[0] - y[0], x[1] - y[1], x[2] - y[2]]);
                if s == 0.0 {
                    assert!(err == 0.0, "scale {scale}, kind {kind}: {x:?} vs {y:?}");
                    continue;
                }
                worst = worst.max(err / s);
                assert!(err <= 1e-13 * s, "scale {scale}, kind {kind}: {x:?} vs {y:?} (of {s:.3e})");
            }
        }
        println!("plain vs nested-dual frames: worst relative difference {worst:.1e}");
    }

    #[test]
    fn a_strand_in_a_bundle_of_four_gets_the_bits_it_gets_alone() {
        // Each lane runs one strand's operations in the same order as the scalar pass, so four
        // different strands side by side get exactly the numbers each gets alone: the frames,
        // the generalised forces, the Jacobians, the implicit system's blocks with the product,
        // and the mass matrix, compared bit for bit. Curvatures from 0 to 300/m put the lanes in
        // different branches of the helix functions (series with 10 or 18 terms, closed form).
        use crate::model::assembly::{DenseBlock, Product};
        let geom = Geometry { elements: 6, ell: 0.02, line_mass: 1.3e-5, section: 2e-3 };
        let (n, nn) = (geom.ndof(), geom.ndof() * geom.ndof());
        let scales = [0.0, 1.0, 80.0, 300.0];
        let qs: Vec<Vec<f64>> = (0..4).map(|l| random(l as u64 + 1, n, scales[l])).collect();
        let vs: Vec<Vec<f64>> = (0..4).map(|l| random(l as u64 + 20, n, 40.0)).collect();
        let (xy, xv) = (random(60, 4 * n, 1.0), random(61, 4 * n, 1.0));
        let terms = Terms { hess: true, dy: [0.0, -0.7, -1.0], dv: [-0.7, -2.0, 0.0] };
        let at = [0, n, 2 * n, 3 * n];
        let forces = |fr: &mut Frames<4>, lanes: &[usize]| {
            for (l, &lane) in lanes.iter().enumerate() {
                let f = random(lane as u64 + 40, 3 * fr.f.len(), 1e-4);
                for (i, p) in fr.f.iter_mut().enumerate() {
                    for c in 0..3 {
                        p[c].0[l] = f[3 * i + c];
                    }
                }
            }
        };
        let system = |fr: &mut Frames<4>, at: &[usize], target: &mut [f64], out: &mut [f64]| {
            let layout: Vec<(u32, u32)> = (0..at.len()).map(|l| ((l * nn) as u32, n as u32)).collect();
            let product = Some(Product { s: 0.3, xy: &xy, xv: &xv, out });
            fr.system(
                terms,
                at,
                DenseBlock { target, layout: &layout, scale_y: -1e-6, scale_v: -1e-3, scale_m: 0.9, product },
            );
        };
        let mut four = Frames::<4>::new(&geom);
        let (qr, vr): (Vec<&[f64]>, Vec<&[f64]>) =
            (qs.iter().map(|v| v.as_slice()).collect(), vs.iter().map(|v| v.as_slice()).collect());
        four.update(&qr, &vr);
        forces(&mut four, &[0, 1, 2, 3]);
        let (mut dy4, mut dv4, mut q4) = (vec![0.0; 4 * nn], vec![0.0; 4 * nn], vec![0.0; 4 * n]);
        four.add_generalized(&at, &mut q4);
        four.jacobians(terms, &mut dy4, &mut dv4);
        let (mut a4, mut p4) = (vec![1.0; 4 * nn], vec![0.5; 4 * n]);
        system(&mut four, &at, &mut a4, &mut p4);
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        for l in 0..4 {
            // the same strand alone: lane 0 of a bundle of one strand (the other lanes idle)
            let mut one = Frames::<4>::new(&geom);
            one.update(&[&qs[l]], &[&vs[l]]);
            forces(&mut one, &[l]);
            let lane_of = |fr: &Frames<4>, k: usize| flatten_lane(fr, k);
            assert_eq!(bits_of(&lane_of(&four, l)), bits_of(&lane_of(&one, 0)), "strand {l}: frames");
            let (mut dy, mut dv, mut q1) = (vec![0.0; nn], vec![0.0; nn], vec![0.0; 4 * n]);
            one.add_generalized(&[at[l]], &mut q1);
            one.jacobians(terms, &mut dy, &mut dv);
            assert_eq!(bits(&q4[at[l]..at[l] + n]), bits(&q1[at[l]..at[l] + n]), "strand {l}: forces");
            assert_eq!(bits(&dy4[l * nn..(l + 1) * nn]), bits(&dy), "strand {l}: dF/dy");
            assert_eq!(bits(&dv4[l * nn..(l + 1) * nn]), bits(&dv), "strand {l}: dF/dv");
            let (mut a1, mut p1) = (vec![1.0; nn], vec![0.5; 4 * n]);
            system(&mut one, &[at[l]], &mut a1, &mut p1);
            assert_eq!(bits(&a4[l * nn..(l + 1) * nn]), bits(&a1), "strand {l}: system");
            assert_eq!(bits(&p4[at[l]..at[l] + n]), bits(&p1[at[l]..at[l] + n]), "strand {l}: product");
            let (mut m4, mut m1) = (vec![0.0; nn], vec![0.0; nn]);
            four.mass_matrix(l, &mut m4);
            one.mass_matrix(0, &mut m1);
            assert_eq!(bits(&m4), bits(&m1), "strand {l}: mass");
            // and the scalar pass (W = 1) agrees too
            let mut scalar = Frames::<1>::new(&geom);
            scalar.update(&[&qs[l]], &[&vs[l]]);
            assert_eq!(bits_of(&flatten(&scalar)), bits_of(&lane_of(&one, 0)), "strand {l}: scalar frames");
        }
    }

    /// [`flatten`] of lane `l` of a bundle's frames.
    fn flatten_lane<const W: usize>(fr: &Frames<W>, l: usize) -> Vec<(usize, [f64; 3])> {
        let mut out = Vec::new();
        let mut push = |kind: &mut usize, v: &V<W>| {
            out.push((*kind, lane(v, l)));
            *kind += 1;
        };
        for p in &fr.points {
            let mut k = 0;
            p.x.iter().chain(p.g.iter().flatten()).chain(p.ddp.iter().flatten()).for_each(|v| push(&mut k, v));
        }
        for e in &fr.elements {
            let mut k = 100;
            std::iter::once(&e.r_end)
                .chain(e.dw.iter().flatten())
                .chain(e.ddp_end.iter().flatten())
                .for_each(|v| push(&mut k, v));
        }
        for d in &fr.dofs {
            let mut k = 200;
            d.w.iter().chain(&d.c).for_each(|v| push(&mut k, v));
        }
        out
    }

    fn bits_of(x: &[(usize, [f64; 3])]) -> Vec<(usize, [u64; 3])> {
        x.iter().map(|(k, v)| (*k, v.map(f64::to_bits))).collect()
    }

    #[test]
    fn mass_left_by_the_jacobians_equals_the_twists_pass() {
        // The product P⁰ the Jacobians leave against `mass_from_twists` off the same frames: the
        // same sums grouped differently (row sums against column sums above the own element), so
        // round-off of the largest entry (1e-13 of it), curvatures from 0 to 300/m; symmetric bit
        // for bit, and not reused after the frames move to another state.
        let geom = Geometry { elements: 7, ell: 0.015, line_mass: 1.3e-5, section: 2e-3 };
        let n = geom.ndof();
        let terms = Terms { hess: true, dy: [0.0, -0.7, -1.0], dv: [-0.7, -2.0, 0.0] };
        let mut worst = 0.0f64;
        for (seed, scale) in [(1u64, 0.0), (2, 1e-6), (3, 1.0), (4, 30.0), (5, 80.0), (6, 300.0)] {
            let (q, v) = (random(seed, n, scale), random(seed + 50, n, 40.0));
            let mut fr = Frames::<1>::new(&geom);
            fr.update(&[&q], &[&v]);
            let (mut dy, mut dv) = (vec![0.0; n * n], vec![0.0; n * n]);
            fr.jacobians(terms, &mut dy, &mut dv);
            let (mut a, mut b) = (vec![0.0; n * n], vec![0.0; n * n]);
            fr.mass_matrix(0, &mut a);
            fr.mass_matrix_by_twists(0, &mut b);
            let top = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let err = a.iter().zip(&b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            worst = worst.max(err / top);
            assert!(err <= 1e-13 * top, "scale {scale}: {err:.2e} of {top:.2e}");
            assert!(
                (0..n).all(|d| (0..n).all(|r| a[d * n + r].to_bits() == a[r * n + d].to_bits())),
                "scale {scale}: not symmetric"
            );
            // another state: the product of the old one is not reused
            let q2 = random(seed + 9, n, 30.0);
            fr.update(&[&q2], &[&v]);
            fr.mass_matrix(0, &mut a);
            fr.mass_matrix_by_twists(0, &mut b);
            assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "scale {scale}: stale mass");
        }
        println!("mass left by the Jacobians vs the twists pass: worst relative difference {worst:.1e}");
    }

    #[test]
    fn suffix_moment_sums_equal_the_sums_over_points() {
        // The O(N) sums against the direct O(N²) loops: the same sums regrouped (moments of
        // absolute positions, |x| ≤ L), so round-off of the largest term of each kind (1e-13 of
        // it); random point forces, the free end loaded, curvatures up to 80/m.
        let geom = Geometry { elements: 7, ell: 0.015, line_mass: 1.3e-5, section: 2e-3 };
        let n = geom.ndof();
        let mut worst = 0.0f64;
        for seed in 0..4u64 {
            let (q, v) = (random(seed, n, 80.0), random(seed + 50, n, 40.0));
            let mut a = Frames::<1>::new(&geom);
            a.update(&[&q], &[&v]);
            let fr = random(seed + 7, 3 * a.f.len(), 1e-4);
            for (i, f) in a.f.iter_mut().enumerate() {
                *f = [fr[3 * i], fr[3 * i + 1], fr[3 * i + 2]].map(|x| Lanes([x]));
            }
            let mut b = a.clone();
            a.sums();
            b.sums_by_points();
            let rec = |d: &Dof<1>| -> Vec<V<1>> {
                [d.t, d.g].into_iter().chain(d.l).chain(d.w_gt).chain(d.u_gt).chain(d.w_all).chain(d.u_all).collect()
            };
            let norm = |v: &V<1>| dot(v, v).sqrt().0[0];
            let (ra, rb): (Vec<Vec<V<1>>>, Vec<Vec<V<1>>>) =
                (a.dofs.iter().map(rec).collect(), b.dofs.iter().map(rec).collect());
            for kind in 0..ra[0].len() {
                let s = rb.iter().map(|r| norm(&r[kind])).fold(0.0, f64::max);
                for (x, y) in ra.iter().zip(&rb) {
                    let err = norm(&sub(&x[kind], &y[kind]));
                    worst = worst.max(err / s);
                    assert!(err <= 1e-13 * s, "seed {seed}, kind {kind}: {:?} vs {:?}", x[kind], y[kind]);
                }
            }
            for (x, y) in a.after.iter().zip(&b.after) {
                assert!(
                    norm(&sub(&x.f, &y.f)) <= 1e-13 * norm(&y.f).max(1e-300)
                        && norm(&sub(&x.s, &y.s)) <= 1e-13 * norm(&y.s).max(1e-300)
                );
            }
        }
        println!("suffix-moment vs per-point sums: worst relative difference {worst:.1e}");
    }
}
