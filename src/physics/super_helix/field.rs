//! Point-force fields on a Super-Helix as generalised forces `Q = Σₚ (∂xₚ/∂q)ᵀ·fₚ` (`Jᵀf`):
//! gravity `fₚ = mₚ·(0, 0, −g)` (potential `Σ mₚ·g·zₚ`), air drag `fₚ = −c·mₚ·ẋₚ` (with the mass
//! matrix of [`super::mass`], `Q = −c·M(q)·q̇`), a tip load `f = P` at `r(L)` (potential `−P·r(L)`),
//! and the velocity-quadratic terms of Lagrange's equations.
//!
//! **Inertia (Coriolis and centrifugal).** With `T = ½·Σₚ mₚ·|ẋₚ|²`, `ẋₚ = J(q)·q̇`,
//! `d/dt ∂T/∂q̇ − ∂T/∂q = M(q)·q̈ + Jᵀ·(Σ_bc ∂²x/∂q_b∂q_c·q̇_b·q̇_c)`, so the model's `F` contains
//! `Q = −Σₚ mₚ·Jₚᵀ·ẍ_q` with `ẍ_q = D²_{q̇}x`, and `M(q)·q̈ = F` is exactly Lagrange's equation
//! (the energy `T + U` is conserved by the continuous dynamics when undamped). The points are the
//! sections' material points ([`super::kinematics::Geometry::sample`]), so `T` includes the
//! rotary `½ρ∫ωᵀdiag(J, I, I)ω ds` and this force its gyroscopic part (`Θω̇_q + ω × Θω` of
//! each section, as `Σᵢ (m/3)·ẍ_q` of its three points), with the same exact Jacobians.
//!
//! **Forces.** [`Force::add_force`] sums `Jᵀf` over the points of the strand's [`Frames`] (plain
//! numbers, `O(N)` suffix sums); the frames are shared by the strand's fields and updated once
//! per state. [`SuperHelixField::force_by_duals`] (one [`chain`] pass on [`Tv`]) is the reference.
//!
//! **Exact Jacobians.** [`Force::jacobians`] uses the chain's rigid structure
//! ([`super::analytic`]: one pass on `Tv` numbers, then `O(N²)` dot products). The earlier
//! method is kept as the reference it is tested against, [`SuperHelixField::jacobians_by_duals`]:
//! [`chain`] on nested dual numbers, `Tv = Dual<Dual<f64,1>,1>`
//! seeded with `q̇` at both levels carries `x, ẋ, ẍ_q`; `K = Dual<Tv, 1>` adds the direction `e_d`,
//! so one pass per column `d` gives `∂Q/∂q_d` (the `s`-part, including `Σ ∂²x/∂q∂q_d·f`) and,
//! through the second field, `∂Q/∂q̇_d = Σ Jᵀ·∂f/∂q̇_d` with `∂ẍ_q/∂q̇_d = 2·D_{q̇}J_d`, `∂ẋ/∂q̇_d = J_d`
//! (3N passes of `O(N)` on 8-component numbers).

use super::analytic::{Frames, KeptMass, Terms};
use super::kinematics::{chain, for_each_point, tip, At, ChainBuf, Geometry, Local};
use crate::linalg::dual::{Scalar, V3};
use crate::linalg::lanes::{with_wide_registers, Lanes};
use crate::linalg::nested_dual::Dual;
use crate::linalg::sparse::TripletsRef;
use crate::model::assembly::SystemPart;
use crate::model::force::Force;
use std::sync::{Arc, Mutex};

/// `x, ẋ, ẍ_q` along `q̇`.
pub type Tv = Dual<Dual<f64, 1>, 1>;
/// `Tv` with one more direction `e_d`.
pub type Kd = Dual<Tv, 1>;

/// What a field needs from a point coordinate: its rates along `q̇` and, for `Kd`, the rates'
/// derivatives along `e_d` (as numbers of the same type), and `∂x/∂q_d`, `D_{q̇}∂x/∂q_d` (values).
pub trait Rates: Scalar {
    fn velocity(&self) -> Self;
    fn acceleration(&self) -> Self;
    fn direction(&self) -> Self;
    fn direction_rate(&self) -> Self;
}

impl Rates for Tv {
    fn velocity(&self) -> Self {
        Tv::cst(self.d[0].v)
    }
    fn acceleration(&self) -> Self {
        Tv::cst(self.d[0].d[0])
    }
    fn direction(&self) -> Self {
        Tv::cst(0.0)
    }
    fn direction_rate(&self) -> Self {
        Tv::cst(0.0)
    }
}

impl Rates for Kd {
    fn velocity(&self) -> Self {
        Kd::new(Tv::cst(self.v.d[0].v), [Tv::cst(self.d[0].d[0].v)])
    }
    fn acceleration(&self) -> Self {
        Kd::new(Tv::cst(self.v.d[0].d[0]), [Tv::cst(self.d[0].d[0].d[0])])
    }
    fn direction(&self) -> Self {
        Kd::cst(self.d[0].v.v)
    }
    fn direction_rate(&self) -> Self {
        Kd::cst(self.d[0].d[0].v)
    }
}

/// `q` along `q̇` (value `q`, both levels seeded by `v`).
pub fn seed_tv(q: f64, v: f64) -> Tv {
    Tv::new(Dual::new(q, [v]), [Dual::new(v, [0.0])])
}

/// Which field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FieldKind {
    /// Gravity `(0, 0, −g)` on the line mass.
    Gravity { g: f64 },
    /// The velocity-quadratic (Coriolis, centrifugal) terms of Lagrange's equations.
    Inertia,
    /// Air drag `−c·ρS·ẋ` per unit length (`c` in 1/s).
    Drag { c: f64 },
    /// A force `P` (N) on the free end.
    TipLoad { force: [f64; 3] },
}

/// One field on one strand whose coordinates start at dof `offset`, with its own [`Frames`]
/// (the model sums its fields as one force instead, [`StrandFields`]).
pub struct SuperHelixField {
    pub kind: FieldKind,
    pub geom: Geometry,
    pub offset: usize,
    frames: Mutex<Frames<1>>,
}

impl SuperHelixField {
    pub fn new(kind: FieldKind, geom: Geometry, offset: usize) -> Self {
        SuperHelixField { kind, geom, offset, frames: Mutex::new(Frames::new(&geom)) }
    }

    /// Write this field's point forces into `fr.f` (at the state of `fr`) and say which
    /// products its Jacobians need.
    fn fill(kind: FieldKind, fr: &mut Frames<1>) -> Terms {
        fr.f.iter_mut().for_each(|f| *f = [Lanes::ZERO; 3]);
        Self::add_fill(kind, fr)
    }

    /// [`Self::fill`], adding to the point forces already in `fr.f`.
    #[inline(always)]
    fn add_fill<const W: usize>(kind: FieldKind, fr: &mut Frames<W>) -> Terms {
        let addv = |f: &mut [Lanes<W>; 3], x: [Lanes<W>; 3]| *f = [f[0] + x[0], f[1] + x[1], f[2] + x[2]];
        match kind {
            FieldKind::Gravity { g } => {
                for (f, p) in fr.f.iter_mut().zip(&fr.points) {
                    addv(f, [0.0, 0.0, -g * p.mass].map(Lanes::splat));
                }
                Terms { hess: true, dy: [0.0; 3], dv: [0.0; 3] }
            }
            FieldKind::TipLoad { force } => {
                if let Some(f) = fr.f.last_mut() {
                    addv(f, force.map(Lanes::splat));
                }
                Terms { hess: true, dy: [0.0; 3], dv: [0.0; 3] }
            }
            FieldKind::Inertia => {
                for (f, p) in fr.f.iter_mut().zip(&fr.points) {
                    addv(f, p.x[2].map(|c| -p.mass * c));
                }
                Terms { hess: true, dy: [0.0, 0.0, -1.0], dv: [0.0, -2.0, 0.0] }
            }
            FieldKind::Drag { c } => {
                for (f, p) in fr.f.iter_mut().zip(&fr.points) {
                    addv(f, p.x[1].map(|x| -c * p.mass * x));
                }
                Terms { hess: true, dy: [0.0, -c, 0.0], dv: [-c, 0.0, 0.0] }
            }
        }
    }

    /// The generalised force by one [`chain`] pass on [`Tv`] numbers: the reference the
    /// plain [`Force::add_force`] (through [`Frames`]) is tested against; adds into `f` (`3N`).
    pub fn force_by_duals(&self, y: &[f64], v: &[f64], f: &mut [f64]) {
        let (o, n, kind) = (self.offset, self.geom.ndof(), self.kind);
        let loc: Vec<Local<Tv>> = (0..self.geom.elements)
            .map(|j| Local::new([0, 1, 2].map(|a| seed_tv(y[o + 3 * j + a], v[o + 3 * j + a])), &self.geom))
            .collect();
        let mut buf = ChainBuf::new(&self.geom);
        let tipload = matches!(kind, FieldKind::TipLoad { .. });
        chain(&self.geom, &loc, None, tipload, &mut buf, |at, x| Self::at(kind, at, x));
        for i in 0..n {
            f[i] += buf.out[i][0].v.v;
        }
    }

    fn has_dfdv(&self) -> bool {
        matches!(self.kind, FieldKind::Inertia | FieldKind::Drag { .. })
    }

    /// The two point forces (the field, and its `q̇_d`-derivative for `∂Q/∂q̇`) at a point.
    fn at<S: Rates>(kind: FieldKind, at: At, x: &V3<S>) -> [V3<S>; 2] {
        let zero = V3([S::cst(0.0); 3]);
        match (kind, at) {
            (FieldKind::Gravity { g }, At::Quadrature { mass, .. }) => [V3::cst([0.0, 0.0, -g * mass]), zero],
            (FieldKind::Inertia, At::Quadrature { mass, .. }) => {
                [V3(x.0.map(|c| c.acceleration().scale(-mass))), V3(x.0.map(|c| c.direction_rate().scale(-2.0 * mass)))]
            }
            (FieldKind::Drag { c }, At::Quadrature { mass, .. }) => {
                [V3(x.0.map(|v| v.velocity().scale(-c * mass))), V3(x.0.map(|v| v.direction().scale(-c * mass)))]
            }
            (FieldKind::TipLoad { force }, At::Tip) => [V3::cst(force), zero],
            _ => [zero, zero],
        }
    }

    /// The Jacobians by one nested-dual [`chain`] pass per column (`O(N²)` with a large constant):
    /// the reference the analytic [`Frames::jacobians`] is tested against (same layout as
    /// [`Force::jacobians`]; `dfdv` may be empty for fields without a velocity dependence).
    pub fn jacobians_by_duals(&self, y: &[f64], v: &[f64], dfdy: &mut [f64], dfdv: &mut [f64]) {
        let (o, n, kind) = (self.offset, self.geom.ndof(), self.kind);
        let lk = Local::new([Kd::cst(0.0); 3], &self.geom);
        let (mut loc_k, mut seeded_k, mut buf_k) =
            (vec![lk; self.geom.elements], vec![lk; n], ChainBuf::<Kd>::new(&self.geom));
        for j in 0..self.geom.elements {
            let tv = [0, 1, 2].map(|a| seed_tv(y[o + 3 * j + a], v[o + 3 * j + a]));
            loc_k[j] = Local::new(tv.map(Kd::lift), &self.geom);
            for a in 0..3 {
                seeded_k[3 * j + a] =
                    Local::new([0, 1, 2].map(|b| if a == b { Kd::var(tv[b], 0) } else { Kd::lift(tv[b]) }), &self.geom);
            }
        }
        let tipload = matches!(kind, FieldKind::TipLoad { .. });
        let with_v = self.has_dfdv();
        for d in 0..n {
            let seeded = Some((d / 3, &seeded_k[d]));
            chain(&self.geom, &loc_k, seeded, tipload, &mut buf_k, |at, x| Self::at(kind, at, x));
            for i in 0..n {
                let out = buf_k.out[i];
                dfdy[d * n + i] = out[0].d[0].v.v;
                if with_v {
                    dfdv[d * n + i] = out[1].v.v.v;
                }
            }
        }
    }
}

/// A bundle of `W` strands (their first dofs at `offsets`): the [`Frames`] its fields
/// ([`StrandFields`]) and mass matrices ([`super::mass::SuperHelixMass`]) share, updated once
/// per state, and the mass matrix its last implicit-system pass kept ([`KeptMass`]).
///
/// **Frames shared across bundles.** The frames are scratch of about 240 kB for four strands of
/// ten elements: a model's bundles share one ([`Bundle::sharing`]), which stays in the core's L2
/// cache, instead of 25 of them (6 MB for 100 strands) streaming through the shared L3 every
/// step. The frames' key (the states' bits) says whose states they hold; a pass that must be
/// read again later at the same states keeps its mass matrix (`SystemPart::keep_mass`).
pub struct Bundle<const W: usize> {
    pub geom: Geometry,
    pub offsets: Vec<usize>,
    frames: Arc<Mutex<Frames<W>>>,
    kept: Mutex<KeptMass<W>>,
}

impl<const W: usize> Bundle<W> {
    /// The bundle of the strands starting at `offsets` (1 to `W` of them), frames of its own.
    pub fn new(geom: Geometry, offsets: Vec<usize>) -> Arc<Self> {
        Self::sharing(geom, offsets, &Arc::new(Mutex::new(Frames::new(&geom))))
    }

    /// The bundle of the strands starting at `offsets`, with `frames` shared with other bundles
    /// of the same geometry.
    pub fn sharing(geom: Geometry, offsets: Vec<usize>, frames: &Arc<Mutex<Frames<W>>>) -> Arc<Self> {
        assert!((1..=W).contains(&offsets.len()), "a bundle holds 1 to {W} strands");
        Arc::new(Bundle { geom, frames: frames.clone(), kept: Mutex::new(KeptMass::new(&geom)), offsets })
    }

    /// The strands' `(q, q̇)` in `(y, v)`, one slice per lane (the first `offsets.len()` of them).
    fn states<'a>(&self, y: &'a [f64], v: &'a [f64]) -> ([&'a [f64]; W], [&'a [f64]; W]) {
        let n = self.geom.ndof();
        let (mut qs, mut vs) = ([&y[..0]; W], [&v[..0]; W]);
        for (l, &o) in self.offsets.iter().enumerate() {
            (qs[l], vs[l]) = (&y[o..o + n], &v[o..o + n]);
        }
        (qs, vs)
    }

    /// Hand the mass matrix of the frames' last pass to this bundle's [`KeptMass`].
    fn keep_mass(&self, fr: &mut Frames<W>) {
        fr.keep_mass(&mut self.kept.lock().unwrap_or_else(|e| e.into_inner()));
    }

    /// `run(frames)` with the frames at the strands' states in `(y, v)`, in the wide registers
    /// ([`with_wide_registers`]; `run` is inlined there) for more than one lane.
    #[inline(always)]
    fn with_frames<R>(&self, y: &[f64], v: &[f64], run: impl FnOnce(&mut Frames<W>) -> R) -> R {
        let mut fr = self.frames.lock().unwrap_or_else(|e| e.into_inner());
        let (qs, vs) = self.states(y, v);
        let k = self.offsets.len();
        if W == 1 {
            // (one lane gains nothing from the wide registers)
            fr.ensure(&qs[..k], &vs[..k]);
            return run(&mut fr);
        }
        with_wide_registers(
            #[inline(always)]
            || {
                fr.ensure(&qs[..k], &vs[..k]);
                run(&mut fr)
            },
        )
    }
}

/// What a strand's mass matrix needs of the bundle it belongs to.
pub trait BundleMass: Send + Sync {
    /// `M(q)` of strand `lane` of the bundle at the states `(y, v)` of the whole model
    /// (column-major `3N × 3N`), off the bundle's frames pass at those states.
    fn mass_at(&self, y: &[f64], v: &[f64], lane: usize, m: &mut [f64]);
}

impl<const W: usize> BundleMass for Bundle<W> {
    fn mass_at(&self, y: &[f64], v: &[f64], lane: usize, m: &mut [f64]) {
        let (qs, vs) = self.states(y, v);
        let k = self.offsets.len();
        // (the kept matrix's lock released before the frames' one is taken)
        if self.kept.lock().unwrap_or_else(|e| e.into_inner()).read(&qs[..k], &vs[..k], lane, m) {
            return;
        }
        self.with_frames(y, v, |fr| fr.mass_matrix(lane, m));
    }
}

/// All the point-force fields of a bundle of `W` strands summed as one force: one [`Frames`]
/// pass (the strands side by side in [`Lanes`]) and one Jacobian fill for all of them (the
/// Hessian part `H` is linear in the point forces and the products `Pᵏ` do not depend on them,
/// so the sum of the fields' Jacobians is one fill with the summed forces and coefficients).
/// Equal to the sum of the separate [`SuperHelixField`]s to round-off, and each strand to the
/// same strand alone bit for bit (tested); the model uses it, with `W = BUNDLE` and `W = 1` for
/// strands left over.
pub struct StrandFields<const W: usize = 1> {
    pub kinds: Vec<FieldKind>,
    pub bundle: Arc<Bundle<W>>,
    /// The strands' mass shares the bundle's frames ([`super::mass::SuperHelixMass::sharing`]) and this force
    /// adds it into the system ([`Force::mass_block`]).
    pub mass: bool,
}

impl StrandFields<1> {
    /// The fields of the one strand whose coordinates start at dof `offset`.
    pub fn new(kinds: Vec<FieldKind>, geom: Geometry, offset: usize) -> Self {
        StrandFields { kinds, bundle: Bundle::new(geom, vec![offset]), mass: false }
    }
}

impl<const W: usize> StrandFields<W> {
    /// The fields of the strands of `bundle` (its frames shared with their mass).
    pub fn bundle(kinds: Vec<FieldKind>, bundle: Arc<Bundle<W>>) -> Self {
        StrandFields { kinds, bundle, mass: false }
    }

    /// [`StrandFields::bundle`] that also adds the strands' mass into the implicit system, for a
    /// model whose [`super::mass::SuperHelixMass::sharing`] shares every strand's frames with such a force.
    pub fn with_mass(kinds: Vec<FieldKind>, bundle: Arc<Bundle<W>>) -> Self {
        StrandFields { kinds, bundle, mass: true }
    }

    /// The summed point forces into `fr.f` and the summed coefficients of the products.
    #[inline(always)]
    fn fill(kinds: &[FieldKind], fr: &mut Frames<W>) -> Terms {
        let mut total = Terms { hess: false, dy: [0.0; 3], dv: [0.0; 3] };
        fr.f.iter_mut().for_each(|f| *f = [Lanes::ZERO; 3]);
        for &kind in kinds {
            let t = SuperHelixField::add_fill(kind, fr);
            total.hess |= t.hess;
            for k in 0..3 {
                total.dy[k] += t.dy[k];
                total.dv[k] += t.dv[k];
            }
        }
        total
    }

    fn has_dfdv(&self) -> bool {
        self.kinds.iter().any(|k| matches!(k, FieldKind::Inertia | FieldKind::Drag { .. }))
    }

    /// `run(frames, terms)` with the bundle's frames at `(y, v)` and their point forces filled.
    #[inline(always)]
    fn with_frames<R>(&self, y: &[f64], v: &[f64], run: impl FnOnce(&mut Frames<W>, Terms) -> R) -> R {
        self.bundle.with_frames(
            y,
            v,
            #[inline(always)]
            |fr| {
                let terms = Self::fill(&self.kinds, fr);
                run(fr, terms)
            },
        )
    }
}

/// Declare a strand's dense `n×n` block at `offset` (column-major) in `∂F/∂y`, and in `∂F/∂ẏ`
/// when `with_dfdv`: every generalised force of a strand couples all its coordinates.
fn push_dense_pattern(
    offset: usize,
    n: usize,
    with_dfdv: bool,
    dfdy: &mut Vec<(usize, usize)>,
    dfdv: &mut Vec<(usize, usize)>,
) {
    for c in 0..n {
        for r in 0..n {
            dfdy.push((offset + r, offset + c));
            if with_dfdv {
                dfdv.push((offset + r, offset + c));
            }
        }
    }
}

impl<const W: usize> Force for StrandFields<W> {
    fn name(&self) -> &str {
        "super-helix fields"
    }

    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        for &o in &self.bundle.offsets {
            push_dense_pattern(o, self.bundle.geom.ndof(), self.has_dfdv(), dfdy, dfdv);
        }
    }

    fn add_force(&self, y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        self.with_frames(
            y,
            v,
            #[inline(always)]
            |fr, _| fr.add_generalized(&self.bundle.offsets, f),
        );
    }

    fn jacobians(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        self.with_frames(
            y,
            v,
            #[inline(always)]
            |fr, terms| fr.jacobians(terms, dfdy, dfdv),
        );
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
        self.with_frames(
            y,
            v,
            #[inline(always)]
            |fr, terms| {
                fr.add_generalized(&self.bundle.offsets, f);
                fr.jacobians(terms, dfdy, dfdv);
            },
        );
    }

    /// (block LU): [`Frames::system`] adds `A`'s part and the product without the triplets.
    fn add_force_and_system(
        &self,
        y: &[f64],
        v: &[f64],
        _t: f64,
        f: Option<&mut [f64]>,
        part: &mut SystemPart<'_>,
    ) -> bool {
        let n = self.bundle.geom.ndof();
        // (the mass, when this force adds it, kept for later reads at this state if asked)
        let keep = part.keep_mass;
        let Some(block) = part.dense_block(n, self.has_dfdv()) else { return false };
        self.with_frames(
            y,
            v,
            #[inline(always)]
            |fr, terms| {
                if let Some(f) = f {
                    fr.add_generalized(&self.bundle.offsets, f);
                }
                fr.system(terms, &self.bundle.offsets, block);
                if keep {
                    self.bundle.keep_mass(fr);
                }
            },
        );
        true
    }

    fn mass_block(&self) -> Option<(usize, bool)> {
        self.mass.then(|| (self.bundle.geom.ndof(), self.has_dfdv()))
    }

    /// The dense column-major blocks times `xy`, `xv` (one pass per column).
    fn add_jacobian_product(
        &self,
        dfdy: TripletsRef<'_>,
        dfdv: TripletsRef<'_>,
        s: f64,
        xy: &[f64],
        xv: &[f64],
        out: &mut [f64],
    ) {
        let n = self.bundle.geom.ndof();
        for (l, &o) in self.bundle.offsets.iter().enumerate() {
            let out = &mut out[o..o + n];
            let blocks =
                [&dfdy.values[l * n * n..(l + 1) * n * n], dfdv.values.get(l * n * n..(l + 1) * n * n).unwrap_or(&[])];
            for (values, x) in blocks.into_iter().zip([xy, xv]) {
                for (d, col) in values.chunks_exact(n).enumerate() {
                    let x = s * x[o + d];
                    for (r, &a) in out.iter_mut().zip(col) {
                        *r += a * x;
                    }
                }
            }
        }
    }

    fn potential(&self, y: &[f64]) -> Option<f64> {
        // at rest the fields without a potential (drag) exert no force
        let (geom, n) = (&self.bundle.geom, self.bundle.geom.ndof());
        Some(
            self.bundle
                .offsets
                .iter()
                .map(|&o| self.kinds.iter().filter_map(|&k| potential(k, geom, &y[o..o + n])).sum::<f64>())
                .sum(),
        )
    }

    fn symmetric(&self) -> bool {
        self.kinds.iter().all(|k| matches!(k, FieldKind::Gravity { .. } | FieldKind::TipLoad { .. }))
    }
}

/// The potential of a field on one strand at `q` (`None` for drag, which has none).
fn potential(kind: FieldKind, geom: &Geometry, q: &[f64]) -> Option<f64> {
    match kind {
        FieldKind::Gravity { g } => {
            let mut u = 0.0;
            for_each_point(geom, q, |_, x, m| u += m * g * x[2]);
            Some(u)
        }
        FieldKind::TipLoad { force } => {
            let x = tip(geom, q);
            Some(-(force[0] * x[0] + force[1] * x[1] + force[2] * x[2]))
        }
        // Quadratic in q̇: zero at rest, so F(q, 0) = −∇0 (lets statics use the energy merit).
        FieldKind::Inertia => Some(0.0),
        FieldKind::Drag { .. } => None,
    }
}

impl Force for SuperHelixField {
    fn name(&self) -> &str {
        match self.kind {
            FieldKind::Gravity { .. } => "super-helix gravity",
            FieldKind::Inertia => "super-helix inertia",
            FieldKind::Drag { .. } => "super-helix drag",
            FieldKind::TipLoad { .. } => "super-helix tip load",
        }
    }

    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        push_dense_pattern(self.offset, self.geom.ndof(), self.has_dfdv(), dfdy, dfdv);
    }

    fn add_force(&self, y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        let (o, n) = (self.offset, self.geom.ndof());
        let mut fr = self.frames.lock().unwrap_or_else(|e| e.into_inner());
        fr.ensure(&[&y[o..o + n]], &[&v[o..o + n]]);
        Self::fill(self.kind, &mut fr);
        fr.add_generalized(&[o], f);
    }

    fn jacobians(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        let (o, n) = (self.offset, self.geom.ndof());
        let mut fr = self.frames.lock().unwrap_or_else(|e| e.into_inner());
        fr.ensure(&[&y[o..o + n]], &[&v[o..o + n]]);
        let terms = Self::fill(self.kind, &mut fr);
        fr.jacobians(terms, dfdy, dfdv);
    }

    fn potential(&self, y: &[f64]) -> Option<f64> {
        potential(self.kind, &self.geom, &y[self.offset..self.offset + self.geom.ndof()])
    }

    fn symmetric(&self) -> bool {
        matches!(self.kind, FieldKind::Gravity { .. } | FieldKind::TipLoad { .. })
    }
}
