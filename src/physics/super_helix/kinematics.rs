//! Super-Helix kinematics (Bertails et al. 2006, §3): the centreline and material frame of a strand
//! of `N` elements of length `ℓ`, each with constant curvatures and twist `qᵢ = (τ, κ₁, κ₂)`.
//!
//! In the frame `Rᵢ = [n₀ n₁ n₂]` at the start of element `i` the Darboux vector is `qᵢ` itself
//! (`Ω = τ·n₀ + κ₁·n₁ + κ₂·n₂`, constant along the element), so at `u ∈ [0, ℓ]` into it
//!
//! ```text
//! R(u) = Rᵢ·exp(u·[q]×),   exp(u·[q]×) = I + u·f₁(x)·[q]× + u²·f₂(x)·[q]×²,
//! r(u) = rᵢ + Rᵢ·P(u),     P(u) = ∫₀ᵘ exp(t·[q]×)·e₀ dt = u·e₀ + u²·f₂(x)·q×e₀ + u³·f₃(x)·q×(q×e₀),
//! x = u²·|q|²,  f₁ = sin θ/θ,  f₂ = (1 − cos θ)/θ²,  f₃ = (θ − sin θ)/θ³  (θ = √x),
//! ```
//!
//! with power series for small `θ` (so `|Ω| → 0`, the straight strand, is exact). Elements are
//! chained from the clamped root `r₀ = 0`, `R₀ = I` (tangent `n₀ = +x`, `n₁ = +y`, `n₂ = +z`):
//! `rᵢ₊₁ = rᵢ + Rᵢ·P(ℓ)`, `Rᵢ₊₁ = Rᵢ·exp(ℓ·[qᵢ]×)`.
//!
//! **Generalised forces.** A point `x` downstream of element `j` moves rigidly with it, so
//! `∂x/∂q_{ja} = w_{ja} × x + c_{ja}` with `w_{ja} = Rⱼ·ω_a` (`[ω_a]× = ∂_aE·Eᵀ`, `E = exp(ℓ[qⱼ]×)`),
//! `c_{ja} = Rⱼ·∂_aP(ℓ) + rⱼ₊₁ × w_{ja}`; on element `j` itself `∂x/∂q_{ja} = Rⱼ·∂_aP(u)`. Hence
//! `Q_{ja} = Σₚ ∂xₚ/∂q_{ja}·fₚ = own_{ja} + w_{ja}·Σ_{down} xₚ×fₚ + c_{ja}·Σ_{down} fₚ`: one pass
//! with prefix sums ([`chain`]), `O(N)` for all `3N` components. Run on dual numbers it gives the
//! exact derivatives of `Q` (the local functions are differentiated by [`Dual`]`<S, 3>`).
//! Integrals over an element use `QUAD`-point Gauss–Legendre quadrature; with the cross-section's
//! rotary inertia each quadrature point is three material points off the centreline, `P(u) +
//! E(u)·d` in the element's frame ([`Geometry`], [`Geometry::sample`]).

use crate::linalg::dual::{Scalar, V3};
use crate::linalg::lanes::Lanes;
use crate::linalg::nested_dual::Dual;

/// Gauss–Legendre points per element (exact for polynomials of degree 7 in `u`).
pub const QUAD: usize = 4;
const GAUSS_X: [f64; QUAD] =
    [-0.861_136_311_594_052_6, -0.339_981_043_584_856_3, 0.339_981_043_584_856_3, 0.861_136_311_594_052_6];
const GAUSS_W: [f64; QUAD] =
    [0.347_854_845_137_453_9, 0.652_145_154_862_546_1, 0.652_145_154_862_546_1, 0.347_854_845_137_453_9];

/// A 3×3 matrix, row-major.
pub type M3<S> = [[S; 3]; 3];

/// Material points per cross-section when the section's rotary inertia is on ([`Geometry::section`]).
pub const SECTION_POINTS: usize = 3;
/// Most sample points per element (`QUAD·SECTION_POINTS`).
pub const MAX_POINTS: usize = QUAD * SECTION_POINTS;
/// `(cos φᵢ, sin φᵢ)`, `φᵢ = 2πi/3`: the three material points of a cross-section.
const SECTION_DIRS: [[f64; 2]; SECTION_POINTS] =
    [[1.0, 0.0], [-0.5, 0.866_025_403_784_438_6], [-0.5, -0.866_025_403_784_438_6]];

/// One strand's discretisation: `elements` of length `ell`, line density `line_mass = ρ·π·r²`,
/// and the cross-section's rotary inertia through `section`.
///
/// **Rotary inertia as three material points per section.** With `section = b > 0` each
/// quadrature point of mass `m` is three points of mass `m/3` fixed in the material frame at
/// `x + b·(cos φᵢ·n₁ + sin φᵢ·n₂)`, `φᵢ = 2πi/3`. Their offsets `dᵢ` sum to zero, so
/// `Σᵢ (m/3)·|ẋ + ω × dᵢ|² = m·|ẋ|² + ωᵀ·Θ·ω` with `Θ = Σᵢ (m/3)·(|dᵢ|²·𝟙 − dᵢdᵢᵀ) =
/// m·b²·(n₀n₀ᵀ + ½·(n₁n₁ᵀ + n₂n₂ᵀ))`: with `b² = r²/2` (`b = r/√2`) that is exactly
/// `m/(ρA)·ρ·diag(J, I, I)` in the frame `[n₀ n₁ n₂]` (`I = πr⁴/4`, `J = πr⁴/2`), the disc's
/// rotary inertia (Rayleigh; e.g. Antman, *Nonlinear Problems of Elasticity*, 2nd ed. 2005, ch. 8), and
/// `½·q̇ᵀM(q)q̇ = ½∫(ρA·|ṙ|² + ρ·ωᵀdiag(J, I, I)ω) ds` by the same Gauss rule. Every path (the
/// mass, the point-force fields, the inertia force and their Jacobians) sums over these points,
/// so the rotary terms need no code of their own; the first moment `Σ dᵢ = 0` also leaves the
/// weight's generalised force that of the centreline (to round-off). `section = 0` keeps one point
/// on the centreline per quadrature point: no rotary inertia (a singular `M` on a straight strand).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    pub elements: usize,
    pub ell: f64,
    pub line_mass: f64,
    /// `b`, the distance of a section's material points from the centreline (m); `r/√2` for the
    /// rotary inertia of a disc of radius `r`, `0` for none.
    pub section: f64,
}

impl Geometry {
    /// The geometry of a disc-section strand of radius `r` and density `ρ`, with its rotary
    /// inertia (`section = r/√2`) if `rotary`.
    pub fn disc(elements: usize, ell: f64, rho: f64, radius: f64, rotary: bool) -> Self {
        let line_mass = rho * std::f64::consts::PI * radius * radius;
        Geometry {
            elements,
            ell,
            line_mass,
            section: if rotary { radius * std::f64::consts::FRAC_1_SQRT_2 } else { 0.0 },
        }
    }
    /// Number of reduced coordinates `3N`.
    pub fn ndof(&self) -> usize {
        3 * self.elements
    }
    /// Arc length into the element and mass weight `ρS·wₖ·ℓ/2` of quadrature point `k`.
    pub fn quadrature(&self, k: usize) -> (f64, f64) {
        (0.5 * self.ell * (1.0 + GAUSS_X[k]), 0.5 * self.ell * GAUSS_W[k] * self.line_mass)
    }
    /// Material points of a cross-section: [`SECTION_POINTS`] with rotary inertia, else 1.
    pub fn per_section(&self) -> usize {
        if self.section > 0.0 {
            SECTION_POINTS
        } else {
            1
        }
    }
    /// Sample points per element (`QUAD` sections of [`Geometry::per_section`] points).
    pub fn points_per_element(&self) -> usize {
        QUAD * self.per_section()
    }
    /// Sample point `i` of an element (section `i / per_section`): arc length `u` into it, mass,
    /// and offset `(d₁, d₂)` from the centreline along `(n₁, n₂)` at `u`.
    pub fn sample(&self, i: usize) -> (f64, f64, [f64; 2]) {
        let s = self.per_section();
        let (u, m) = self.quadrature(i / s);
        if s == 1 {
            return (u, m, [0.0, 0.0]);
        }
        let [c, sn] = SECTION_DIRS[i % s];
        (u, m / s as f64, [self.section * c, self.section * sn])
    }
}

/// `[f₁, f₂, f₃](x)` of the header (entire functions of `x = θ²`), for any [`Helix`] number:
/// plain values from [`helix_values`], derivatives by the closed form `fₘ′ = (m·fₘ₊₂ − fₘ₊₁)/2`.
pub fn helix_functions<S: Helix>(x: S) -> [S; 3] {
    let mut out = [S::cst(0.0); 3];
    x.helix_into(&mut out);
    out
}

/// The reference: the power series `fₘ(x) = Σₖ (−x)ᵏ/(2k + m)!` (nine terms below `x = 1/4`,
/// truncation below 1e-20) or the closed forms above, run through the arithmetic of `S` (on dual
/// numbers this differentiates the series term by term). Tests check [`helix_functions`] against it.
pub fn helix_functions_by_series<S: Scalar>(x: S) -> [S; 3] {
    if x.value() < 0.25 {
        let mut out = [S::cst(0.0); 3];
        for (m, o) in out.iter_mut().enumerate() {
            let mut acc = S::cst(0.0);
            for k in (0..9).rev() {
                let fact: f64 = (1..=(2 * k + m + 1)).map(|i| i as f64).product();
                acc = S::cst(1.0 / fact) - x * acc;
            }
            *o = acc;
        }
        out
    } else {
        let th = x.sqrt();
        let (s, c) = (th.sin(), th.cos());
        let inv = x.recip();
        [s * th.recip(), (S::cst(1.0) - c) * inv, (th - s) * inv * th.recip()]
    }
}

/// Most helix functions a [`Helix`] number asks of its innermost `f64` (`3 + 2·depth`).
const HELIX_MAX: usize = 16;
/// Horner terms of the series (`16ᵏ·m!/(2k + m)! < 1e-19` at `k = 18`, `m ≥ 2`).
const SERIES_TERMS: usize = 18;
/// Below this `x` the top two functions come from the series and the rest by the downward
/// recurrence `fₘ = 1/m! − x·fₘ₊₂` (stable while `x < (m+1)(m+2)`-ish; absolute errors grow by at most `x` per step);
/// above it `f₀ = cos θ`, `f₁ = sin θ/θ` and the upward recurrence `fₘ₊₂ = (1/m! − fₘ)/x`
/// (relative errors grow by `(m+1)(m+2)/x` per step: below 40ε up to `f₉` at `x = 16`).
const SERIES_BELOW: f64 = 16.0;

/// `1/m!` for `m < 64` (the product of integers is exact up to 22!, one rounding for the reciprocal).
const INV_FACTORIAL: [f64; 64] = {
    let mut out = [0.0; 64];
    let (mut fact, mut m) = (1.0f64, 0);
    while m < 64 {
        if m > 0 {
            fact *= m as f64;
        }
        out[m] = 1.0 / fact;
        m += 1;
    }
    out
};

fn inv_factorial(m: usize) -> f64 {
    INV_FACTORIAL[m]
}

/// `out[i] = f_{i+1}(x)` in plain `f64` (`out.len() ≤ 16`).
pub fn helix_values(x: f64, out: &mut [f64]) {
    let n = out.len();
    if n == 0 {
        return;
    }
    if x < SERIES_BELOW {
        let mut lanes = [Lanes::<1>::ZERO; HELIX_MAX];
        series(Lanes([x]), series_terms(x), &mut lanes[..n]);
        for (o, l) in out.iter_mut().zip(&lanes) {
            *o = l.0[0];
        }
    } else {
        let th = x.sqrt();
        let (f0, f1) = (th.cos(), th.sin() / th);
        out[0] = f1;
        if n >= 2 {
            out[1] = (1.0 - f0) / x;
        }
        for m in 3..=n {
            out[m - 1] = (inv_factorial(m - 2) - out[m - 3]) / x;
        }
    }
}

/// [`helix_values`] of `W` numbers side by side: one pass of lane arithmetic when all of them
/// take the series with the same number of terms (the operations of one at a time, so the same
/// bits), else one at a time.
#[inline(always)]
pub fn helix_values_lanes<const W: usize>(x: Lanes<W>, out: &mut [Lanes<W>]) {
    let n = out.len();
    let terms = series_terms(x.0[0]);
    if n > 0 && x.0.iter().all(|&v| v < SERIES_BELOW && series_terms(v) == terms) {
        series(x, terms, out);
        return;
    }
    for l in 0..W {
        let mut one = [0.0; HELIX_MAX];
        helix_values(x.0[l], &mut one[..n]);
        for (o, v) in out.iter_mut().zip(one) {
            o.0[l] = v;
        }
    }
}

/// Horner terms of the series at `x < SERIES_BELOW`: below `x = 1` ten terms do (truncation
/// `x¹⁰·m!/(20 + m)! ≤ 1/21! = 2e-20` relative).
fn series_terms(x: f64) -> usize {
    if x < 1.0 {
        10
    } else {
        SERIES_TERMS
    }
}

/// The series branch of [`helix_values`]: the top two functions by Horner's rule over `terms`
/// terms, the rest by the downward recurrence.
#[inline(always)]
fn series<const W: usize>(x: Lanes<W>, terms: usize, out: &mut [Lanes<W>]) {
    let n = out.len();
    let top = if n >= 2 { n - 1 } else { n };
    for m in top..=n {
        // Horner from the highest term.
        let mut acc = Lanes::ZERO;
        // 1/(2k + m)! for k = terms − 1 down to 0
        for &c in INV_FACTORIAL[m..=m + 2 * (terms - 1)].iter().rev().step_by(2) {
            acc = c - x * acc;
        }
        out[m - 1] = acc;
    }
    for m in (1..top).rev() {
        out[m - 1] = inv_factorial(m) - x * out[m + 1];
    }
}

/// Numbers whose helix functions are known in closed form: `f64` by [`helix_values`], a dual
/// number `a + Σₖ aₖεₖ` by `fₘ(a) + fₘ′(a)·Σₖ aₖεₖ` with `fₘ′ = (m·fₘ₊₂ − fₘ₊₁)/2`
/// (`gₘ(θ) = θᵐfₘ(θ²)` has `gₘ′ = gₘ₋₁`, so `2x·fₘ′ = fₘ₋₁ − m·fₘ`; eliminate `fₘ₋₁` by
/// `fₘ₋₁ = 1/(m−1)! − x·fₘ₊₁` and `fₘ = 1/m! − x·fₘ₊₂`).
pub trait Helix: Scalar {
    /// `out[i] = f_{i+1}(self)`.
    fn helix_into(self, out: &mut [Self]);
}

impl Helix for f64 {
    fn helix_into(self, out: &mut [f64]) {
        helix_values(self, out);
    }
}

impl<S: Helix, const K: usize> Helix for Dual<S, K> {
    fn helix_into(self, out: &mut [Self]) {
        let n = out.len();
        let mut inner = [S::cst(0.0); HELIX_MAX];
        self.v.helix_into(&mut inner[..n + 2]);
        for (m, o) in out.iter_mut().enumerate() {
            // o = f_{m+1}: f′ = ((m+1)·f_{m+3} − f_{m+2})/2.
            let d1 = (inner[m + 2].scale((m + 1) as f64) - inner[m + 1]).scale(0.5);
            *o = Dual::new(inner[m], self.d.map(|dk| d1 * dk));
        }
    }
}

fn cross_e0<S: Scalar>(q: &[S; 3]) -> V3<S> {
    // q × e₀ = (0, q₂, −q₁)
    V3([S::cst(0.0), q[2], -q[1]])
}

/// `exp(u·[q]×)` (Rodrigues).
pub fn local_rotation<S: Helix>(q: &[S; 3], u: f64) -> M3<S> {
    let x = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).scale(u * u);
    let [f1, f2, _] = helix_functions(x);
    let (a, b) = (f1.scale(u), f2.scale(u * u));
    let k = [[S::cst(0.0), -q[2], q[1]], [q[2], S::cst(0.0), -q[0]], [-q[1], q[0], S::cst(0.0)]];
    let mut out = [[S::cst(0.0); 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            let k2 = k[r][0] * k[0][c] + k[r][1] * k[1][c] + k[r][2] * k[2][c];
            out[r][c] = a * k[r][c] + b * k2 + S::cst(if r == c { 1.0 } else { 0.0 });
        }
    }
    out
}

/// `P(u) = ∫₀ᵘ exp(t·[q]×)·e₀ dt`.
pub fn local_position<S: Helix>(q: &[S; 3], u: f64) -> V3<S> {
    let x = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).scale(u * u);
    let [_, f2, f3] = helix_functions(x);
    let qe = cross_e0(q);
    let qqe = V3(*q).cross(&qe);
    V3([S::cst(u), S::cst(0.0), S::cst(0.0)]).add(&qe.mul(f2.scale(u * u))).add(&qqe.mul(f3.scale(u * u * u)))
}

/// Sample point `k` of an element in its frame: `P(u) + E(u)·(0, d₁, d₂)` at `(u, _, d) =`
/// [`Geometry::sample`]`(k)` (the centreline point when `d = 0`).
pub fn sample_position<S: Helix>(q: &[S; 3], geom: &Geometry, k: usize) -> V3<S> {
    let (u, _, d) = geom.sample(k);
    let p = local_position(q, u);
    if d == [0.0, 0.0] {
        return p;
    }
    let e = local_rotation(q, u);
    p.add(&V3([0, 1, 2].map(|i| e[i][1].scale(d[0]) + e[i][2].scale(d[1]))))
}

/// `A·b`.
pub fn mat_vec<S: Scalar>(a: &M3<S>, b: &V3<S>) -> V3<S> {
    V3([0, 1, 2].map(|r| a[r][0] * b.0[0] + a[r][1] * b.0[1] + a[r][2] * b.0[2]))
}

/// `A·B`.
pub fn mat_mul<S: Scalar>(a: &M3<S>, b: &M3<S>) -> M3<S> {
    [0, 1, 2].map(|r| [0, 1, 2].map(|c| a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c]))
}

/// The identity.
pub fn identity<S: Scalar>() -> M3<S> {
    [0, 1, 2].map(|r| [0, 1, 2].map(|c| S::cst(if r == c { 1.0 } else { 0.0 })))
}

/// What one element contributes to the chain, with first derivatives in its own `qⱼ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Local<S> {
    /// `E = exp(ℓ·[q]×)`.
    pub rot: M3<S>,
    /// `ω_a` with `[ω_a]× = ∂E/∂q_a·Eᵀ` (local frame).
    pub omega: [V3<S>; 3],
    /// `P(ℓ)` and `∂P(ℓ)/∂q_a`.
    pub p_end: V3<S>,
    pub dp_end: [V3<S>; 3],
    /// `P(uₖ) + E(uₖ)·dₖ` and its `∂/∂q_a` at the element's sample points
    /// ([`Geometry::sample`]; the first [`Geometry::points_per_element`] entries).
    pub p: [V3<S>; MAX_POINTS],
    pub dp: [[V3<S>; 3]; MAX_POINTS],
}

fn split<S: Scalar>(p: V3<Dual<S, 3>>) -> (V3<S>, [V3<S>; 3]) {
    (V3(p.0.map(|c| c.v)), [0, 1, 2].map(|a| V3(p.0.map(|c| c.d[a]))))
}

impl<S: Helix> Local<S> {
    /// Evaluate element `q` of length `geom.ell`.
    pub fn new(q: [S; 3], geom: &Geometry) -> Local<S> {
        let qd: [Dual<S, 3>; 3] = [Dual::var(q[0], 0), Dual::var(q[1], 1), Dual::var(q[2], 2)];
        let e = local_rotation(&qd, geom.ell);
        let rot = e.map(|row| row.map(|x| x.v));
        let omega = [0, 1, 2].map(|a| {
            // [ω]× = ∂E·Eᵀ: ω = (m₂₁, m₀₂, m₁₀)
            let m = |r: usize, c: usize| e[r][0].d[a] * rot[c][0] + e[r][1].d[a] * rot[c][1] + e[r][2].d[a] * rot[c][2];
            V3([m(2, 1), m(0, 2), m(1, 0)])
        });
        let (p_end, dp_end) = split(local_position(&qd, geom.ell));
        let mut p = [V3([S::cst(0.0); 3]); MAX_POINTS];
        let mut dp = [[V3([S::cst(0.0); 3]); 3]; MAX_POINTS];
        for k in 0..geom.points_per_element() {
            (p[k], dp[k]) = split(sample_position(&qd, geom, k));
        }
        Local { rot, omega, p_end, dp_end, p, dp }
    }
}

/// Buffers of one [`chain`] pass (allocated once).
#[derive(Debug, Clone)]
pub struct ChainBuf<S> {
    w: Vec<V3<S>>,
    c: Vec<V3<S>>,
    own: Vec<[S; 2]>,
    /// Σf₁, Σx×f₁, Σf₂, Σx×f₂ over the points of elements `0..=j`.
    pre: Vec<[V3<S>; 4]>,
    /// `Q` for the two fields, per reduced coordinate.
    pub out: Vec<[S; 2]>,
}

impl<S: Scalar> ChainBuf<S> {
    pub fn new(geom: &Geometry) -> Self {
        let z = V3([S::cst(0.0); 3]);
        let n = geom.ndof();
        ChainBuf {
            w: vec![z; n],
            c: vec![z; n],
            own: vec![[S::cst(0.0); 2]; n],
            pre: vec![[z; 4]; geom.elements],
            out: vec![[S::cst(0.0); 2]; n],
        }
    }
}

/// Where a field is sampled: quadrature point `k` of `element`, or the free end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum At {
    Quadrature { element: usize, k: usize, mass: f64 },
    Tip,
}

/// Generalised forces `Q_a = Σₚ (∂xₚ/∂q_a)·fₚ` of two point-force fields at once (`buf.out`), over
/// the quadrature points and, if `tip`, the free end. `locals[j]` is element `j`, except
/// `seeded = Some((k, l))` replaces element `k` by `l`.
pub fn chain<S: Scalar>(
    geom: &Geometry,
    locals: &[Local<S>],
    seeded: Option<(usize, &Local<S>)>,
    tip: bool,
    buf: &mut ChainBuf<S>,
    mut field: impl FnMut(At, &V3<S>) -> [V3<S>; 2],
) {
    let zero = V3([S::cst(0.0); 3]);
    let mut rm = identity::<S>();
    let mut r = zero;
    let mut acc = [zero; 4];
    let n = geom.elements;
    for j in 0..n {
        let l = match seeded {
            Some((k, l)) if k == j => l,
            _ => &locals[j],
        };
        let mut own = [[S::cst(0.0); 2]; 3];
        let mut visit = |x: V3<S>, g: [V3<S>; 3], f: [V3<S>; 2], acc: &mut [V3<S>; 4]| {
            for b in 0..3 {
                own[b][0] = own[b][0] + g[b].dot(&f[0]);
                own[b][1] = own[b][1] + g[b].dot(&f[1]);
            }
            acc[0] = acc[0].add(&f[0]);
            acc[1] = acc[1].add(&x.cross(&f[0]));
            acc[2] = acc[2].add(&f[1]);
            acc[3] = acc[3].add(&x.cross(&f[1]));
        };
        for k in 0..geom.points_per_element() {
            let x = r.add(&mat_vec(&rm, &l.p[k]));
            let f = field(At::Quadrature { element: j, k, mass: geom.sample(k).1 }, &x);
            let g = [0, 1, 2].map(|b| mat_vec(&rm, &l.dp[k][b]));
            visit(x, g, f, &mut acc);
        }
        let o = r.add(&mat_vec(&rm, &l.p_end));
        if tip && j + 1 == n {
            let f = field(At::Tip, &o);
            let g = [0, 1, 2].map(|b| mat_vec(&rm, &l.dp_end[b]));
            visit(o, g, f, &mut acc);
        }
        for a in 0..3 {
            let w = mat_vec(&rm, &l.omega[a]);
            buf.c[3 * j + a] = mat_vec(&rm, &l.dp_end[a]).add(&o.cross(&w));
            buf.w[3 * j + a] = w;
            buf.own[3 * j + a] = own[a];
        }
        buf.pre[j] = acc;
        rm = mat_mul(&rm, &l.rot);
        r = o;
    }
    for j in 0..n {
        let pre = buf.pre[j];
        let down = [0, 1, 2, 3].map(|i| acc[i].sub(&pre[i]));
        for d in 3 * j..3 * j + 3 {
            let (w, c, own) = (buf.w[d], buf.c[d], buf.own[d]);
            buf.out[d] = [own[0] + w.dot(&down[1]) + c.dot(&down[0]), own[1] + w.dot(&down[3]) + c.dot(&down[2])];
        }
    }
}

/// Visit the quadrature points `(x, mass)` of the strand `q` (plain values, no buffers).
pub fn for_each_point(geom: &Geometry, q: &[f64], mut visit: impl FnMut(usize, [f64; 3], f64)) -> [f64; 3] {
    let mut rm = identity::<f64>();
    let mut r = V3([0.0; 3]);
    for j in 0..geom.elements {
        let qj = [q[3 * j], q[3 * j + 1], q[3 * j + 2]];
        for k in 0..geom.points_per_element() {
            let m = geom.sample(k).1;
            visit(j, r.add(&mat_vec(&rm, &sample_position(&qj, geom, k))).0, m);
        }
        r = r.add(&mat_vec(&rm, &local_position(&qj, geom.ell)));
        rm = mat_mul(&rm, &local_rotation(&qj, geom.ell));
    }
    r.0
}

/// The free end `r(L)` of the strand `q`.
pub fn tip(geom: &Geometry, q: &[f64]) -> [f64; 3] {
    for_each_point(geom, q, |_, _, _| {})
}

/// Centreline points and material frames `(r, [n₀, n₁, n₂])` at `per_element` equal steps
/// inside every element (and the root), for figures and tests.
pub fn centreline(geom: &Geometry, q: &[f64], per_element: usize) -> Vec<([f64; 3], M3<f64>)> {
    let mut out = Vec::with_capacity(geom.elements * per_element + 1);
    let mut rm = identity::<f64>();
    let mut r = V3([0.0; 3]);
    out.push((r.0, rm));
    for j in 0..geom.elements {
        let qj = [q[3 * j], q[3 * j + 1], q[3 * j + 2]];
        for i in 1..=per_element {
            let u = geom.ell * i as f64 / per_element as f64;
            let x = r.add(&mat_vec(&rm, &local_position(&qj, u)));
            out.push((x.0, mat_mul(&rm, &local_rotation(&qj, u))));
        }
        r = r.add(&mat_vec(&rm, &local_position(&qj, geom.ell)));
        rm = mat_mul(&rm, &local_rotation(&qj, geom.ell));
    }
    out
}

/// Buffers of [`mass_matrix`].
#[derive(Debug, Clone)]
pub struct MassBuf {
    w: Vec<V3<f64>>,
    c: Vec<V3<f64>>,
    jac: Vec<V3<f64>>,
}

impl MassBuf {
    pub fn new(geom: &Geometry) -> Self {
        let n = geom.ndof();
        MassBuf { w: vec![V3([0.0; 3]); n], c: vec![V3([0.0; 3]); n], jac: vec![V3([0.0; 3]); n] }
    }
}

/// `M(q)_ab = Σₚ mₚ·(∂xₚ/∂q_a)·(∂xₚ/∂q_b)` over the sample points ([`Geometry::sample`]: `∫ρS
/// (∂r/∂q_a)·(∂r/∂q_b) ds` by quadrature, plus the rotary inertia when `section > 0`), into `m`
/// (`3N × 3N`, column-major).
pub fn mass_matrix(geom: &Geometry, q: &[f64], buf: &mut MassBuf, m: &mut [f64]) {
    let n = geom.ndof();
    m.iter_mut().for_each(|x| *x = 0.0);
    let mut rm = identity::<f64>();
    let mut r = V3([0.0; 3]);
    for j in 0..geom.elements {
        let l = Local::new([q[3 * j], q[3 * j + 1], q[3 * j + 2]], geom);
        let active = 3 * j + 3;
        for k in 0..geom.points_per_element() {
            let x = r.add(&mat_vec(&rm, &l.p[k]));
            let mass = geom.sample(k).1;
            for d in 0..3 * j {
                buf.jac[d] = buf.w[d].cross(&x).add(&buf.c[d]);
            }
            for b in 0..3 {
                buf.jac[3 * j + b] = mat_vec(&rm, &l.dp[k][b]);
            }
            for col in 0..active {
                let jc = buf.jac[col].mul(mass);
                for row in 0..=col {
                    m[col * n + row] += buf.jac[row].dot(&jc);
                }
            }
        }
        let o = r.add(&mat_vec(&rm, &l.p_end));
        for a in 0..3 {
            let w = mat_vec(&rm, &l.omega[a]);
            buf.c[3 * j + a] = mat_vec(&rm, &l.dp_end[a]).add(&o.cross(&w));
            buf.w[3 * j + a] = w;
        }
        rm = mat_mul(&rm, &l.rot);
        r = o;
    }
    for col in 0..n {
        for row in col + 1..n {
            m[col * n + row] = m[row * n + col];
        }
    }
}
