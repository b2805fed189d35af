//! The local functions of one Super-Helix element in plain arithmetic, with exactly the derivatives
//! the frames need ([`super::analytic::Frames::update`]): in the element's own `q = (τ, κ₁, κ₂)`
//! up to the third order, the higher ones only along its velocity `v = q̇`.
//!
//! **One function gives them all.** With `K = [q]×`, `s = |q|²`, `x = u²·s` and the helix
//! functions `f₂, f₃` of [`super::kinematics`],
//!
//! ```text
//! V(u, e) = u·e + u²·f₂(x)·q×e + u³·f₃(x)·(q·(q·e) − s·e)   ( = u·J_l(u·q)·e )
//! ```
//!
//! is both the position `P(u) = V(u, e₀)` and the angular derivatives `ω_a = V(ℓ, e_a)` of the
//! rotation `E = exp(ℓK) = I + ℓ·f₁(x)·K + ℓ²·f₂(x)·(q qᵀ − s·I)`: `[ω_a]× = ∂_aE·Eᵀ` is the left
//! Jacobian of the exponential map of SO(3) applied to `ℓ·e_a` (so `P(ℓ) = ω₀`). Each is a sum
//! of scalar functions of `s` times polynomials of degree ≤ 2 in `q`; the scalar functions are
//! differentiated by the chain rule from `fₘ′ = (m·fₘ₊₂ − fₘ₊₁)/2` and the products by Leibniz's
//! rule ([`Partials`]). The nested-dual [`super::kinematics::Local`] is the tested reference.
//! Every number is [`Lanes`]`<W>`: the same functions of `W` strands' elements side by side.

use super::kinematics::{helix_values_lanes, M3};
use crate::linalg::lanes::Lanes;

type V<const W: usize> = [Lanes<W>; 3];

/// A scalar function of the element's `q` with the partials the frames need: value `v`,
/// gradient `g_b = ∂_b`, Hessian `h_ab = ∂_a∂_b`, and along the velocity `v`: `t = D_v`,
/// `tt = D_v²`, `gt_b = ∂_b D_v`, `gtt_b = ∂_b D_v²` (each for `W` strands side by side).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Partials<const W: usize> {
    pub v: Lanes<W>,
    pub g: V<W>,
    pub h: M3<Lanes<W>>,
    pub t: Lanes<W>,
    pub tt: Lanes<W>,
    pub gt: V<W>,
    pub gtt: V<W>,
}

impl<const W: usize> Partials<W> {
    /// The coordinate `q_b` (value `q`, moving at `v`).
    #[inline(always)]
    pub fn coordinate(q: Lanes<W>, b: usize, v: Lanes<W>) -> Self {
        let mut p = Partials { v: q, t: v, ..Partials::default() };
        p.g[b] = Lanes::splat(1.0);
        p
    }

    /// `s = |q|²` from the coordinates `q` and velocity `v`.
    #[inline(always)]
    pub fn norm2(q: &V<W>, v: &V<W>) -> Self {
        let dot = |a: &V<W>, b: &V<W>| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let mut h = [[Lanes::ZERO; 3]; 3];
        for (a, row) in h.iter_mut().enumerate() {
            row[a] = Lanes::splat(2.0);
        }
        Partials {
            v: dot(q, q),
            g: q.map(|x| 2.0 * x),
            h,
            t: 2.0 * dot(q, v),
            tt: 2.0 * dot(v, v),
            gt: v.map(|x| 2.0 * x),
            gtt: [Lanes::ZERO; 3],
        }
    }

    /// `out = φ(self)` from `φ, φ′, φ″, φ‴` at the value (chain rule; results are written into
    /// `out`, not returned: a `Partials` of four lanes is 672 bytes).
    #[inline(always)]
    pub fn compose(&self, phi: [Lanes<W>; 4], out: &mut Self) {
        let [p0, p1, p2, p3] = phi;
        let s = self;
        (out.v, out.t, out.tt) = (p0, p1 * s.t, p2 * s.t * s.t + p1 * s.tt);
        for a in 0..3 {
            out.g[a] = p1 * s.g[a];
            out.gt[a] = p2 * s.g[a] * s.t + p1 * s.gt[a];
            out.gtt[a] = p3 * s.g[a] * s.t * s.t + p2 * (2.0 * s.gt[a] * s.t + s.g[a] * s.tt) + p1 * s.gtt[a];
            for b in a..3 {
                out.h[a][b] = p2 * s.g[a] * s.g[b] + p1 * s.h[a][b];
                out.h[b][a] = out.h[a][b];
            }
        }
    }

    /// `out = self·o` (Leibniz).
    #[inline(always)]
    pub fn mul(&self, o: &Self, out: &mut Self) {
        let (x, y) = (self, o);
        (out.v, out.t, out.tt) = (x.v * y.v, x.t * y.v + x.v * y.t, x.tt * y.v + 2.0 * x.t * y.t + x.v * y.tt);
        for b in 0..3 {
            out.g[b] = x.g[b] * y.v + x.v * y.g[b];
            out.gt[b] = x.gt[b] * y.v + x.t * y.g[b] + x.g[b] * y.t + x.v * y.gt[b];
            out.gtt[b] =
                x.gtt[b] * y.v + x.tt * y.g[b] + 2.0 * (x.gt[b] * y.t + x.t * y.gt[b]) + x.g[b] * y.tt + x.v * y.gtt[b];
        }
        // the Hessian is symmetric: the upper triangle, mirrored
        for a in 0..3 {
            for b in a..3 {
                let h = x.h[a][b] * y.v + x.g[a] * y.g[b] + x.g[b] * y.g[a] + x.v * y.h[a][b];
                out.h[a][b] = h;
                out.h[b][a] = h;
            }
        }
    }

    /// `self += s·o`, every partial.
    #[inline(always)]
    pub fn add_scaled(&mut self, s: f64, o: &Self) {
        self.v += s * o.v;
        self.t += s * o.t;
        self.tt += s * o.tt;
        for b in 0..3 {
            self.g[b] += s * o.g[b];
            self.gt[b] += s * o.gt[b];
            self.gtt[b] += s * o.gtt[b];
            for a in 0..3 {
                self.h[a][b] += s * o.h[a][b];
            }
        }
    }

    /// [`Partials::mul`] of the value, gradient and rates only (`v`, `g`, `t`, `tt`; the rest
    /// zero): what the angular derivatives `ω₁`, `ω₂` of an element are needed to.
    #[inline(always)]
    pub fn mul_first(&self, o: &Self, out: &mut Self) {
        let (x, y) = (self, o);
        (out.v, out.t, out.tt) = (x.v * y.v, x.t * y.v + x.v * y.t, x.tt * y.v + 2.0 * x.t * y.t + x.v * y.tt);
        for b in 0..3 {
            out.g[b] = x.g[b] * y.v + x.v * y.g[b];
        }
        (out.gt, out.gtt, out.h) = ([Lanes::ZERO; 3], [Lanes::ZERO; 3], [[Lanes::ZERO; 3]; 3]);
    }

    /// `out += s·self·q_m` for the coordinate `q_m` moving at `v_m` (Leibniz with its partials
    /// `∂_b q_m = δ_bm`, `D_v q_m = v_m`, the rest zero): `∂_a∂_b(C·q_m) = C_ab·q_m + C_a·δ_bm +
    /// C_b·δ_am`, `∂_b D_v²(C·q_m) = C_ttb·q_m + C_tt·δ_bm + 2C_tb·v_m`, and so on.
    #[inline(always)]
    pub fn add_times_coordinate(&self, s: f64, qm: Lanes<W>, vm: Lanes<W>, m: usize, out: &mut Self) {
        // v, t, tt, g (each field's terms in the same order as written out in full)
        self.add_times_coordinate_first(s, qm, vm, m, out);
        let (sq, sv) = (s * qm, s * vm);
        for b in 0..3 {
            out.gt[b] += sq * self.gt[b] + sv * self.g[b];
            out.gtt[b] += sq * self.gtt[b] + 2.0 * sv * self.gt[b];
            for a in 0..3 {
                out.h[a][b] += sq * self.h[a][b];
            }
            out.h[b][m] += s * self.g[b];
            out.h[m][b] += s * self.g[b];
        }
        out.gt[m] += s * self.t;
        out.gtt[m] += s * self.tt;
    }

    /// [`Partials::add_times_coordinate`] of `v`, `g`, `t`, `tt` only (see [`Partials::mul_first`]).
    #[inline(always)]
    pub fn add_times_coordinate_first(&self, s: f64, qm: Lanes<W>, vm: Lanes<W>, m: usize, out: &mut Self) {
        let (sq, sv) = (s * qm, s * vm);
        out.v += sq * self.v;
        out.t += sq * self.t + sv * self.v;
        out.tt += sq * self.tt + 2.0 * sv * self.t;
        for b in 0..3 {
            out.g[b] += sq * self.g[b];
        }
        out.g[m] += s * self.v;
    }
}

/// `Q_ia = q_i·q_a − s·δ_ia` (`s = |q|²`) with its partials, for `q` moving at `v`: degree 2,
/// so `∂_b Q = δ_bi·q_a + q_i·δ_ba − 2q_b·δ_ia`, `∂_b∂_c Q = δ_bi·δ_ca + δ_ci·δ_ba − 2δ_bc·δ_ia`,
/// `D_v Q = v_i·q_a + q_i·v_a − 2q·v·δ_ia`, `D_v² Q = 2v_i·v_a − 2v·v·δ_ia`, `∂_b D_v² Q = 0`.
#[inline(always)]
pub fn quadratic<const W: usize>(q: &V<W>, v: &V<W>, i: usize, a: usize) -> Partials<W> {
    let mut p = Partials { v: q[i] * q[a], t: v[i] * q[a] + q[i] * v[a], tt: 2.0 * v[i] * v[a], ..Partials::default() };
    p.g[i] += q[a];
    p.g[a] += q[i];
    p.gt[i] += v[a];
    p.gt[a] += v[i];
    p.h[i][a] += 1.0;
    p.h[a][i] += 1.0;
    if i == a {
        let dot = |x: &V<W>, y: &V<W>| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
        p.v -= dot(q, q);
        p.t -= 2.0 * dot(q, v);
        p.tt -= 2.0 * dot(v, v);
        for b in 0..3 {
            p.g[b] -= 2.0 * q[b];
            p.gt[b] -= 2.0 * v[b];
            p.h[b][b] -= 2.0;
        }
    }
    p
}

/// `[fₘ, fₘ′, fₘ″, fₘ‴](x)` for `m = 1, 2, 3` (derivatives in `x`), by `fₘ′ = (m·fₘ₊₂ − fₘ₊₁)/2`
/// applied three times to `f₁ … f₉` (of `W` numbers side by side).
#[inline(always)]
pub fn helix_derivatives<const W: usize>(x: Lanes<W>) -> [[Lanes<W>; 4]; 3] {
    // d[k][m−1] = fₘ⁽ᵏ⁾ for m = 1 ..= 9 − 2k
    let mut d = [[Lanes::ZERO; 9]; 4];
    helix_values_lanes(x, &mut d[0]);
    for k in 1..4 {
        for m in 1..=9 - 2 * k {
            d[k][m - 1] = 0.5 * (m as f64 * d[k - 1][m + 1] - d[k - 1][m]);
        }
    }
    [[d[0][0], d[1][0], d[2][0], d[3][0]], [d[0][1], d[1][1], d[2][1], d[3][1]], [d[0][2], d[1][2], d[2][2], d[3][2]]]
}

/// One element `q` moving at `v` (of `W` strands): the coordinates, `s = |q|²`, and what `V`
/// needs of them.
pub struct Element<const W: usize> {
    pub q: [Partials<W>; 3],
    pub s: Partials<W>,
    /// `quad[a][i]` = [`quadratic`]`(q, v, i, a)`: independent of `u`, so built once per element
    /// for all its quadrature points.
    quad: [[Partials<W>; 3]; 3],
    /// `u²·f₂(u²s)` and `u³·f₃(u²s)` at the last `u` ([`Element::v_fn`]'s scratch).
    c2: Partials<W>,
    c3: Partials<W>,
}

impl<const W: usize> Element<W> {
    #[inline(always)]
    pub fn new(q: &V<W>, v: &V<W>) -> Self {
        let quad = [
            [quadratic(q, v, 0, 0), quadratic(q, v, 1, 0), quadratic(q, v, 2, 0)],
            [quadratic(q, v, 0, 1), quadratic(q, v, 1, 1), quadratic(q, v, 2, 1)],
            [quadratic(q, v, 0, 2), quadratic(q, v, 1, 2), quadratic(q, v, 2, 2)],
        ];
        let coordinates = [
            Partials::coordinate(q[0], 0, v[0]),
            Partials::coordinate(q[1], 1, v[1]),
            Partials::coordinate(q[2], 2, v[2]),
        ];
        Element { q: coordinates, s: Partials::norm2(q, v), quad, c2: Partials::default(), c3: Partials::default() }
    }

    /// `u²·f₂(u²s)` and `u³·f₃(u²s)` as functions of `q`, into `c2`, `c3`.
    #[inline(always)]
    fn coefficients(&mut self, u: f64) {
        let f = helix_derivatives(u * u * self.s.v);
        let u2 = u * u;
        let scaled = |m: usize, k: i32| {
            let p = u.powi(k);
            [f[m][0] * p, f[m][1] * p * u2, f[m][2] * p * u2 * u2, f[m][3] * p * u2 * u2 * u2]
        };
        self.s.compose(scaled(1, 2), &mut self.c2);
        self.s.compose(scaled(2, 3), &mut self.c3);
    }

    /// `V(u, e_a)` for `a = 0 .. A` (same `u`, one evaluation of the helix functions), into `out`:
    /// per component `D·Q_ia ± C·q_m + u·δ_ia` with the quadratic `Q_ia = q_i·q_a − s·δ_ia` built
    /// directly ([`quadratic`], once per element) and the products by a coordinate in closed form
    /// ([`Partials::add_times_coordinate`]), so one general product per component. The
    /// directions `a ≥ full` get their value, gradient and rates only ([`Partials::mul_first`]:
    /// the frames need no more of `ω₁`, `ω₂`).
    #[inline(always)]
    pub fn v_fn(&mut self, u: f64, out: &mut [[Partials<W>; 3]], full: usize) {
        self.coefficients(u);
        let (c2, c3) = (&self.c2, &self.c3);
        let (q, v) = (self.q.map(|c| c.v), self.q.map(|c| c.t));
        for (a, va) in out.iter_mut().enumerate() {
            // (q × e_a)_i = q_j·δ_ka − q_k·δ_ja (i, j, k cyclic)
            for (i, o) in va.iter_mut().enumerate() {
                if a < full {
                    c3.mul(&self.quad[a][i], o);
                } else {
                    c3.mul_first(&self.quad[a][i], o);
                }
                let (j, k) = ((i + 1) % 3, (i + 2) % 3);
                if a < full {
                    if k == a {
                        c2.add_times_coordinate(1.0, q[j], v[j], j, o);
                    }
                    if j == a {
                        c2.add_times_coordinate(-1.0, q[k], v[k], k, o);
                    }
                } else {
                    if k == a {
                        c2.add_times_coordinate_first(1.0, q[j], v[j], j, o);
                    }
                    if j == a {
                        c2.add_times_coordinate_first(-1.0, q[k], v[k], k, o);
                    }
                }
                if i == a {
                    o.v += u;
                }
            }
        }
    }

    /// The columns `E(u)·e_a`, `a = 1, 2`, of `E(u) = exp(u·K)` with all their partials, into
    /// `out[a − 1]`: per component `E_ia = δ_ia + u·f₁(x)·(q × e_a)_i + u²·f₂(x)·Q_ia` (the
    /// structure of [`Element::v_fn`] with `(u²f₂, u³f₃, u)` replaced by `(u·f₁, u²f₂, 1)`), for
    /// the material points off the centreline (`P(u) + E(u)·d`, [`super::kinematics::Geometry::sample`]).
    #[inline(always)]
    pub fn e_fn(&mut self, u: f64, out: &mut [[Partials<W>; 3]; 2]) {
        let f = helix_derivatives(u * u * self.s.v);
        let u2 = u * u;
        let scaled =
            |m: usize, p: f64| [f[m][0] * p, f[m][1] * p * u2, f[m][2] * p * u2 * u2, f[m][3] * p * u2 * u2 * u2];
        let (mut c1, mut c2) = (Partials::default(), Partials::default());
        self.s.compose(scaled(0, u), &mut c1);
        self.s.compose(scaled(1, u2), &mut c2);
        let (q, v) = (self.q.map(|c| c.v), self.q.map(|c| c.t));
        for (ax, va) in out.iter_mut().enumerate() {
            let a = ax + 1;
            for (i, o) in va.iter_mut().enumerate() {
                c2.mul(&self.quad[a][i], o);
                let (j, k) = ((i + 1) % 3, (i + 2) % 3);
                if k == a {
                    c1.add_times_coordinate(1.0, q[j], v[j], j, o);
                }
                if j == a {
                    c1.add_times_coordinate(-1.0, q[k], v[k], k, o);
                }
                if i == a {
                    o.v += 1.0;
                }
            }
        }
    }

    /// `E = exp(ℓ·K)` with its first two rates along `v`, `[E, D_vE, D_v²E]`, from the
    /// angular derivatives `omega` (`V(ℓ, e_a)` of this element): `∂_aE = [ω_a]×·E` gives
    /// `D_vE = [W]×·E` and `D_v²E = [Ẇ]×·E + [W]×·D_vE` with `W = Σ_a v_a·ω_a`, `Ẇ = Σ_a v_a·D_vω_a`.
    #[inline(always)]
    pub fn rotation(&self, ell: f64, omega: &[[Partials<W>; 3]; 3]) -> [M3<Lanes<W>>; 3] {
        let s = self.s.v;
        let mut f = [Lanes::ZERO; 2];
        helix_values_lanes(ell * ell * s, &mut f);
        let (a, b) = (ell * f[0], ell * ell * f[1]);
        let q = self.q.map(|c| c.v);
        let v = self.q.map(|c| c.t);
        let k = skew(&q);
        let mut e = [[Lanes::ZERO; 3]; 3];
        for r in 0..3 {
            for c in 0..3 {
                let k2 = q[r] * q[c] - if r == c { s } else { Lanes::ZERO };
                e[r][c] = a * k[r][c] + b * k2 + if r == c { 1.0 } else { 0.0 };
            }
        }
        let (mut w, mut wd) = ([Lanes::ZERO; 3], [Lanes::ZERO; 3]);
        for (ax, om) in omega.iter().enumerate() {
            for i in 0..3 {
                w[i] += v[ax] * om[i].v;
                wd[i] += v[ax] * om[i].t;
            }
        }
        let e1 = mat_mul(&skew(&w), &e);
        let mut e2 = mat_mul(&skew(&wd), &e);
        let we1 = mat_mul(&skew(&w), &e1);
        for r in 0..3 {
            for c in 0..3 {
                e2[r][c] += we1[r][c];
            }
        }
        [e, e1, e2]
    }
}

/// `[x]×`.
#[inline(always)]
fn skew<const W: usize>(x: &V<W>) -> M3<Lanes<W>> {
    let z = Lanes::ZERO;
    [[z, -x[2], x[1]], [x[2], z, -x[0]], [-x[1], x[0], z]]
}

#[inline(always)]
fn mat_mul<const W: usize>(a: &M3<Lanes<W>>, b: &M3<Lanes<W>>) -> M3<Lanes<W>> {
    let mut out = [[Lanes::ZERO; 3]; 3];
    for i in 0..3 {
        for c in 0..3 {
            out[i][c] = a[i][0] * b[0][c] + a[i][1] * b[1][c] + a[i][2] * b[2][c];
        }
    }
    out
}
