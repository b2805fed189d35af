//! `head`: a head of hair. `guides` discrete-elastic-rod strands (see [`crate::physics::hair::guide`])
//! rooted on a sphere's scalp ([`crate::physics::hair::scalp`]), each clamped at its root along the scalp
//! normal, with natural curl, under gravity and air drag, touching the head and each other with
//! penalty contact and friction, while the head turns, nods or shakes.
//!
//! - **Roots**: a Fibonacci lattice on the scalp; guide `k` is dofs `k·(4N+7) ..` in the guide
//!   layout (with the clamp's ghost node and twist).
//! - **Start** (`start`): `rest` (the default, issue 17's contract) lays each guide in its natural
//!   shape (the curl's helix in its root frame, no elastic force), `straight` along its normal;
//!   neither is pulled apart, and wavy or curly rest helices start through their neighbours
//!   (measured in tests/head.rs). `combed` leaves along the normal and drapes the guides down and
//!   outwards around the head ([`crate::physics::hair::guide::drape`]), then pulls them apart where they
//!   overlap ([`crate::physics::hair::separate`]: no two guides start within the contact distance): the
//!   start for wavy and curly hair, and the one the head experiment takes. The head stays still
//!   for `t_start` seconds while the guides settle.
//! - **Curl** (`curl`): the natural helix of the strand, `straight` `κ = τ = 0`, `wavy`
//!   `κ = 20, τ = 10` (helix radius 4 cm, pitch 12.6 cm), `curly` `κ = 50, τ = 20` (radius 1.7 cm,
//!   pitch 4.3 cm) in 1/m.
//! - **Motion** (`motion`): the clamps (fixed dofs: the root `x₀`, the ghost node
//!   `x₋₁ = x₀ − Δl·t₀` and the ghost edge's twist `θ₋₁` of every guide, see
//!   [`crate::physics::hair::guide`]) follow the head's rigid motion through the model's [`Kinematics`]
//!   hook, which the driver applies at the start of each step (`y = p(t)`,
//!   `ẏ = (p(t+h) − p(t))/h`); `θ₋₁` is set so the root's material frame turns with the head
//!   (`x₁` and `θ₀` are free). The same hook refreshes the hair–hair contact candidates.
//! - **Contact**: nodes against the head sphere of radius `head_radius + wisp_radius`
//!   ([`HeadContact`], friction `mu_head` against the moving scalp); segments of different guides
//!   against each other at distance `2·wisp_radius` ([`StrandContact`], friction `mu_hair`, grid
//!   broad phase). A guide stands for a wisp of hairs, hence the wisp radius for contact.
//!
//! - **Bend–twist Jacobian** (`rod_hessian`): closed-form derivatives
//!   ([`crate::physics::forces::rod_analytic`]); `frame-projected` (default) makes each vertex's Hessian
//!   PSD in its material-frame coordinates (a 6×6 eigen-decomposition), `projected` clamps the
//!   11×11 Hessian to its PSD part, `gauss-newton` keeps only its Gauss–Newton part; all three also
//!   drop the transverse stiffness of compressed edges ([`crate::physics::forces::spring::Springs::definite`]),
//!   so every implicit step matrix is SPD. With `exact` the draped curly start (a saddle of the
//!   bend–twist energy) makes the linearised steps explode ([`crate::physics::forces::rod_bend_twist`]).
//! - **Contact Jacobians**: `friction_jacobian=viscous` (default) linearises friction as a viscous
//!   damping `μ·f_n/s` frozen at the current slip (stable at `h = 1/60`; symmetric, so Cholesky);
//!   `hair_jacobian=majorized` doubles each segment's own hair–hair blocks (for stiff `k_hair`);
//!   `hair_obstacle=midpoint` has each segment of a pair push from the pair's frozen midpoint
//!   ([`StrandContact::midpoint`]) instead of the frozen partner (the default).
//!
//! **Guides are discrete elastic rods** (`strand=rod`, the only choice). Super-Helix guides are
//! not built: in reduced coordinates a root carried by the head needs the frame's fictitious
//! forces (`−m·Rᵀ·(c̈ + Ω̇ × x + Ω × (Ω × x) + 2Ω × ẋ)`, with their Jacobians), and each contact
//! point's force and stiffness mapped through the strand's dense `3 × 3N` Jacobian (hair–hair
//! pairs then couple whole strands).

use crate::error::{PbmError, Result};
use crate::linalg::dual::V3;
use crate::model::drawing::Drawing;
use crate::model::mass::LumpedMass;
use crate::model::params::{ParamSpec, Params};
use crate::model::{Kinematics, Model};
use crate::physics::forces::rod_bend_twist::{RodBendTwist, RodHessian};
use crate::physics::forces::rod_elastic::transport;
use crate::physics::hair::guide::{drape, GuideDofs, RodMaterial, RodParts};
use crate::physics::hair::head::{Head, Motion};
use crate::physics::hair::head_contact::HeadContact;
use crate::physics::hair::impacts::ImpactFilter;
use crate::physics::hair::scalp::fibonacci_roots;
pub use crate::physics::hair::scene::HeadScene;
use crate::physics::hair::separate::{separate, Separation};
use crate::physics::hair::strand_contact::StrandContact;

pub const SUMMARY: &str =
    "a head of hair: guide rod strands on a moving sphere with hair–head and hair–hair contact and friction";

pub const SPECS: [ParamSpec; 27] = [
    ParamSpec::count("guides", "100", 1, "guide strands on the scalp"),
    ParamSpec::choice("strand", "rod", &["rod"], "guide strand model: discrete elastic rods (see the model docs for Super-Helix guides)"),
    ParamSpec::choice("curl", "straight", &["straight", "wavy", "curly"], "natural curl of the strands"),
    ParamSpec::choice("motion", "turn", &["turn", "nod", "shake", "none"], "scripted head motion"),
    ParamSpec::count("elements", "10", 2, "elements (edges) per guide strand"),
    ParamSpec::positive("length", "0.2", "strand length (m)"),
    ParamSpec::positive("radius", "1e-4", "strand cross-section radius for its mechanics (m)"),
    ParamSpec::positive("E", "3e9", "Young's modulus (Pa)"),
    ParamSpec::real("nu", "0.48", "Poisson's ratio (−1 < ν < 0.5)"),
    ParamSpec::positive("rho", "1300", "density (kg/m³)"),
    ParamSpec::nonneg("g", "9.81", "gravity (m/s²), along −z"),
    ParamSpec::nonneg("damping", "2", "air drag rate c (1/s): F = −c·M·ẏ"),
    ParamSpec::positive("head_radius", "0.1", "head sphere radius (m)"),
    ParamSpec::positive("wisp_radius", "0.003", "contact radius of a guide (the wisp it stands for) (m)"),
    ParamSpec::nonneg("k_head", "10", "hair–head penalty stiffness (N/m)"),
    ParamSpec::nonneg("mu_head", "0.3", "hair–head friction coefficient"),
    ParamSpec::nonneg("k_hair", "5", "hair–hair penalty stiffness (N/m)"),
    ParamSpec::nonneg("mu_hair", "0.2", "hair–hair friction coefficient"),
    ParamSpec::positive("friction_eps", "1e-3", "friction regularisation speed ε (m/s)"),
    ParamSpec::nonneg("t_start", "0.5", "time the head starts moving (s)"),
    ParamSpec::choice("head_jacobian", "definite", &["definite", "exact"], "hair–head contact Jacobian: drop the indefinite f_n·P/r term, or exact"),
    ParamSpec::choice("friction_jacobian", "viscous", &["viscous", "exact"], "friction Jacobian (head and hair): a viscous damping μ·f_n/s frozen at the current slip (stable at h = 1/60), or exact"),
    ParamSpec::choice("hair_obstacle", "partner", &["partner", "midpoint"], "what each segment of a touching pair is pushed from within a step: the frozen partner, each side taking all of the overlap (a resting pair overshoots and chatters, a pressed one acts as 2k), or the pair's frozen midpoint, each side taking its share (half; all against a driven root segment) at stiffness k/share"),
    ParamSpec::choice("hair_jacobian", "lagged", &["lagged", "majorized"], "hair–hair contact Jacobian: exact for the lagged force, or each segment’s own blocks doubled (bounds the lagged cross-strand coupling; for stiff k_hair)"),
    ParamSpec::choice("hair_impacts", "true", &["false", "true"], "after each step, inelastic impulses stop guide segments that passed through each other within it, and nodes that ended inside the head are put back on its surface (crate::hair::impacts)"),
    ParamSpec::choice("start", "rest", &["rest", "straight", "combed"], START_HELP),
    ParamSpec::choice("rod_hessian", "gauss-newton", &["gauss-newton", "frame-projected", "projected", "exact"], "bend–twist Jacobian (definite ones also drop compressed edges' transverse stiffness): Gauss–Newton part, PSD in the material-frame coordinates (6×6), per-vertex 11×11 PSD projection, or exact"),
];

/// What `start` does, and when to take `combed` instead of the default `rest`.
pub const START_HELP: &str = "initial shape, at rest: rest (the default: each guide's natural helix in its root frame, no elastic force; wavy and curly neighbours start through each other), straight (along the scalp normal) or combed (draped around the head and pulled apart: the only start without crossed guides for every curl, taken by the head experiment)";

/// The advice for full Newton on the head (measured in the README's head section): the default
/// rod and friction Jacobians keep the semi-implicit step stable but make Newton's tail linear.
pub const NEWTON_HINT: &str = "on the head, full Newton needs the exact Jacobians: add --param rod_hessian=exact --param friction_jacobian=exact, and beyond 30 straight guides --adaptive (it retries a failing step as two halves); or use --integrator semi-implicit (implicit midpoint cannot run the guides' stiff rods at h = 1/60 whatever the Jacobians: use backward-euler or bdf2)";

/// Most sweeps of [`separate`] on the draped guides.
pub const SEPARATION_SWEEPS: usize = 100;

/// Natural curvature and torsion (1/m) of a curl name.
pub fn curl(name: &str) -> (f64, f64) {
    match name {
        "wavy" => (20.0, 10.0),
        "curly" => (50.0, 20.0),
        _ => (0.0, 0.0),
    }
}

/// Drives the clamps (root and ghost nodes, ghost twist) with the head and refreshes the
/// contact candidates.
struct HeadScript {
    head: Head,
    /// Per guide: dofs, rest positions of the root node `x₀` and the ghost node `x₋₁`.
    roots: Vec<(GuideDofs, [f64; 3], [f64; 3])>,
    contact: StrandContact,
    rods: RodBendTwist,
    /// Index of each guide's first vertex (vertex 0, whose edge slot 0 is the ghost edge).
    first_vertex: Vec<usize>,
    impacts: Option<ImpactFilter>,
}

impl HeadScript {
    /// Positions of `x₀`, `x₋₁` and the ghost twist `θ₋₁` of guide `k` at time `t`
    /// (`θ₋₁` against the ghost edge's current anchor, see [`RodBendTwist::update_anchors`]).
    fn root_pose(&self, k: usize, t: f64) -> ([f64; 3], [f64; 3], f64) {
        let (g, x0, x1) = &self.roots[k];
        let rot = self.head.rotation(t);
        let (p0, p1) = (self.head.transform(&rot, *x0), self.head.transform(&rot, *x1));
        let tan = crate::physics::hair::head::mat_vec(&rot, g.root_tangent);
        let m1 = crate::physics::hair::head::mat_vec(&rot, g.root_director);
        let (at, ad) = self.rods.edge_anchor(self.first_vertex[k], 0);
        let u = transport(&V3(ad), &V3(at), &V3(tan));
        let theta = u.cross(&V3(m1)).dot(&V3(tan)).atan2(u.dot(&V3(m1)));
        (p0, p1, theta)
    }
}

impl Kinematics for HeadScript {
    fn begin_step(&self, t: f64, h: f64, y: &mut [f64], v: &mut [f64]) {
        self.rods.update_anchors(y);
        for k in 0..self.roots.len() {
            let g = self.roots[k].0;
            let (a0, a1, ta) = self.root_pose(k, t);
            let (b0, b1, tb) = self.root_pose(k, t + h);
            for r in 0..3 {
                y[g.node(0) + r] = a0[r];
                v[g.node(0) + r] = (b0[r] - a0[r]) / h;
                y[g.ghost_node() + r] = a1[r];
                v[g.ghost_node() + r] = (b1[r] - a1[r]) / h;
            }
            y[g.ghost_twist()] = ta;
            v[g.ghost_twist()] = (tb - ta) / h;
        }
        self.contact.refresh_for_step(y, v, h);
        if let Some(f) = &self.impacts {
            f.begin(y);
        }
    }

    fn end_step(&self, t: f64, h: f64, y: &mut [f64], v: &mut [f64]) {
        if let Some(f) = &self.impacts {
            f.apply(t, h, y, v);
        }
    }

    fn counters(&self) -> Option<serde_json::Value> {
        self.impacts.as_ref().map(|f| serde_json::json!({ "impacts": f.stats() }))
    }
}

fn invalid(key: &str, value: &str, reason: &str) -> PbmError {
    PbmError::InvalidParameter { model: "head".into(), key: key.into(), value: value.into(), reason: reason.into() }
}

/// The draped start (`start=combed`): each guide leaves its root along the scalp normal and is
/// combed down and outwards around the head ([`drape`]), then the guides are pulled apart where
/// they overlap ([`separate`]).
fn combed(roots: &[[f64; 3]], head: &Head, wisp: f64, elements: usize, dl: f64) -> (Vec<Vec<[f64; 3]>>, Separation) {
    let mut polylines = Vec::with_capacity(roots.len());
    for u in roots {
        let root = [head.radius * u[0], head.radius * u[1], head.radius * u[2]];
        let horiz = (u[0] * u[0] + u[1] * u[1]).sqrt();
        let out = if horiz > 0.2 { [u[0] / horiz, u[1] / horiz, 0.0] } else { [-1.0, 0.0, 0.0] };
        let comb = {
            let d = [0.6 * out[0], 0.6 * out[1], -1.0];
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            [d[0] / n, d[1] / n, d[2] / n]
        };
        polylines.push(drape(root, *u, comb, head.radius, 2.0 * wisp, elements, dl));
    }
    let separation = separate(&mut polylines, head.radius, 2.0 * wisp, 2.0 * wisp, dl, SEPARATION_SWEEPS);
    (polylines, separation)
}

/// The natural shape of every guide (`start=rest`, or `start=straight` with `κ = τ = 0`): the
/// strand's discrete helix ([`crate::physics::models::strand::rod_rest_state`], built in the frame `+x`
/// tangent, `+y` material normal) placed in each guide's root frame, tangent `u` (the scalp
/// normal), material normal `d = perpendicular(u)` (the ghost edge's reference director in
/// [`RodParts::append_shaped`]), binormal `u × d`: `x = R·u + X·u + Y·d + Z·(u × d)`. The
/// twists against the parallel-transported reference directors are `θ₀ = τΔl/2`,
/// `θⱼ = θⱼ₋₁ + τΔl` (the helix's material frame is the previous one transported across the
/// vertex and turned by the natural twist `m̄`, half at the clamp's vertex 0).
fn natural(
    roots: &[[f64; 3]],
    head_r: f64,
    elements: usize,
    dl: f64,
    (kappa, tau): (f64, f64),
) -> (Vec<Vec<[f64; 3]>>, Vec<f64>) {
    let local = crate::physics::models::strand::rod_rest_state(elements, dl, kappa, tau);
    let twists: Vec<f64> = (0..elements).map(|j| tau * dl * (j as f64 + 0.5)).collect();
    let polylines = roots
        .iter()
        .map(|&u| {
            let d = crate::physics::hair::guide::perpendicular(u);
            let b = [u[1] * d[2] - u[2] * d[1], u[2] * d[0] - u[0] * d[2], u[0] * d[1] - u[1] * d[0]];
            (0..=elements)
                .map(|j| {
                    let x = &local[3 * j..3 * j + 3];
                    std::array::from_fn(|r| head_r * u[r] + x[0] * u[r] + x[1] * d[r] + x[2] * b[r])
                })
                .collect()
        })
        .collect();
    (polylines, twists)
}

/// Build the model and its scene description.
pub fn build_scene(p: &Params) -> Result<(Model, HeadScene)> {
    let c = crate::physics::rod::constants(p).map_err(|e| match e {
        PbmError::InvalidParameter { key, value, reason, .. } => invalid(&key, &value, &reason),
        other => other,
    })?;
    let (kappa, tau) = curl(p.choice("curl"));
    let m = RodMaterial {
        c,
        radius: p.real("radius"),
        rho: p.real("rho"),
        g: p.real("g"),
        damping: p.real("damping"),
        kappa,
        tau,
    };
    let head =
        Head { radius: p.real("head_radius"), motion: Motion::parse(p.choice("motion"))?, t_start: p.real("t_start") };
    let wisp = p.real("wisp_radius");
    if wisp >= c.dl {
        return Err(invalid(
            "wisp_radius",
            p.choice("wisp_radius"),
            "must be smaller than a segment (length/elements)",
        ));
    }
    let roots = fibonacci_roots(p.count("guides"));
    let start = p.choice("start");
    let (polylines, shapes, separation) = if start == "combed" {
        let (polylines, separation) = combed(&roots, &head, wisp, c.elements, c.dl);
        (polylines, None, separation)
    } else {
        let (polylines, shapes) =
            natural(&roots, head.radius, c.elements, c.dl, if start == "rest" { (kappa, tau) } else { (0.0, 0.0) });
        // measured, not moved (a moved guide would no longer be at rest): max_sweeps = 0
        let mut copy = polylines.clone();
        let separation = separate(&mut copy, head.radius, 2.0 * wisp, 2.0 * wisp, c.dl, 0);
        (polylines, Some(shapes), separation)
    };
    let mut parts = RodParts::default();
    let mut script_roots = Vec::new();
    let mut first_vertex = Vec::with_capacity(polylines.len());
    for (k, nodes) in polylines.iter().enumerate() {
        first_vertex.push(parts.vertices.len());
        let g = match &shapes {
            None => parts.append(nodes, &m, true),
            Some(s) => parts.append_shaped(nodes, Some((roots[k], &s[..])), &m, true),
        };
        let ghost = std::array::from_fn(|d| parts.y0[g.ghost_node() + d]);
        script_roots.push((g, nodes[0], ghost));
    }
    let hessian = match p.choice("rod_hessian") {
        "exact" => RodHessian::Exact,
        "frame-projected" => RodHessian::FrameProjected,
        "projected" => RodHessian::Projected,
        _ => RodHessian::GaussNewton,
    };
    let (mut forces, rods) = parts.forces(&m, hessian);
    let free_nodes: Vec<usize> = parts.guides.iter().flat_map(|g| (1..=g.elements).map(move |j| g.node(j))).collect();
    forces.push(Box::new(HeadContact {
        particles: free_nodes.clone(),
        head,
        radius: head.radius + wisp,
        stiffness: p.real("k_head"),
        friction: p.real("mu_head"),
        epsilon: p.real("friction_eps"),
        definite: p.choice("head_jacobian") == "definite",
        viscous_friction: p.choice("friction_jacobian") == "viscous",
    }));
    let mut segments = Vec::new();
    let mut strand = Vec::new();
    let mut mobility = Vec::new();
    for (k, g) in parts.guides.iter().enumerate() {
        for j in 0..g.elements {
            segments.push([g.node(j), g.node(j + 1)]);
            strand.push(k);
            // node 0 is driven with the head
            mobility.push(if j == 0 { 0.5 } else { 1.0 });
        }
    }
    let impacts = (p.choice("hair_impacts") == "true").then(|| {
        let inv_mass =
            parts.diagonal.iter().zip(&parts.fixed).map(|(&m, &f)| if f || m <= 0.0 { 0.0 } else { 1.0 / m }).collect();
        ImpactFilter::new(segments.clone(), strand.clone(), inv_mass, 0.2 * wisp, parts.y0.len())
            .with_head(head, free_nodes)
    });
    let contact = StrandContact::new(
        segments,
        strand,
        2.0 * wisp,
        wisp,
        p.real("k_hair"),
        p.real("mu_hair"),
        p.real("friction_eps"),
        8,
    )
    .majorized(p.choice("hair_jacobian") == "majorized")
    .midpoint(p.choice("hair_obstacle") == "midpoint")
    .mobility(mobility)
    .viscous_friction(p.choice("friction_jacobian") == "viscous");
    contact.refresh(&parts.y0, &vec![0.0; parts.y0.len()]);
    forces.push(Box::new(contact.clone()));
    let n = parts.y0.len();
    let script = HeadScript {
        head,
        roots: script_roots,
        contact: contact.clone(),
        rods,
        first_vertex,
        impacts: impacts.clone(),
    };
    let model = Model::new(
        "head",
        p.pairs(),
        parts.y0.clone(),
        vec![0.0; n],
        Box::new(LumpedMass { diagonal: parts.diagonal.clone() }),
        forces,
        parts.fixed.clone(),
        3,
    )?
    .with_kinematics(Box::new(script))
    .with_newton_hint(NEWTON_HINT)
    .with_drawing(drawing(&parts.guides));
    let scene = HeadScene {
        head,
        guides: parts.guides,
        roots,
        wisp_radius: wisp,
        length: c.length,
        contact,
        separation,
        impacts,
    };
    Ok((model, scene))
}

/// One polyline per guide through its centreline nodes, root `x₀` to tip `x_N` (no twists, no
/// ghost node).
fn drawing(guides: &[GuideDofs]) -> Drawing {
    let mut d = Drawing::particles(guides.iter().flat_map(|g| (0..=g.elements).map(move |j| g.node(j))).collect());
    let mut first = 0;
    for g in guides {
        d.polylines.push((first..=first + g.elements).collect());
        first += g.elements + 1;
    }
    d
}

/// `guides·(4N + 7)` dofs; per guide the rod's stretch blocks (6×6), its bend–twist stencil
/// (11×11 per vertex), its mass and drag diagonals, a 3×3 head-contact block per free node and a
/// 6×6 hair-contact block per segment in `∂F/∂y` and `∂F/∂ẏ`.
pub fn footprint(p: &Params) -> super::Footprint {
    let (g, n) = (p.count("guides") as f64, p.count("elements") as f64);
    let dofs = 4.0 * n + 7.0;
    let per_guide = 36.0 * n + 121.0 * n + 2.0 * dofs + 18.0 * n + 72.0 * n;
    super::Footprint { dofs: g * dofs, pattern: g * per_guide }
}

/// Build the model (catalogue entry).
pub fn build(p: &Params) -> Result<Model> {
    build_scene(p).map(|(m, _)| m)
}
