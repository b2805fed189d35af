//! `strand kind=super-helix`: the Super-Helix strand of [`crate::physics::super_helix`] built from the
//! `strand` parameters.
//!
//! **State layout (`N = elements`, `S = strands`):** `y = [q⁽⁰⁾, …, q⁽ˢ⁻¹⁾]`, per strand the `3N`
//! reduced coordinates `(τ, κ₁, κ₂)` of each element (1/m); no fixed dofs (the root clamp is
//! built into the kinematics: `r(0) = 0`, tangent `+x`). Strands are identical, independent and
//! share the root. Natural shape `q̄ = (torsion, 0, curvature)` on every element: a helix whose
//! principal normal is `n₁`. It starts at rest in its natural shape (`start=rest`, `q = q̄`) or
//! straight (`start=straight`, `q = 0`).
//!
//! Mass: `½·q̇ᵀM(q)q̇ = ½∫(ρA·|ṙ|² + ρ·ωᵀdiag(J, I, I)ω) ds`, the centreline's and the
//! cross-section's rotary kinetic energy (`ω` the material frame's angular velocity in its own
//! axes `n₀, n₁, n₂`; [`Geometry::disc`], [`crate::physics::super_helix::kinematics::Geometry`]), so
//! `M(q)` is positive definite at every `q`, the straight strand included.
//!
//! Forces: elastic `−K·(q − q̄)` with `K = ℓ·diag(GJ, EI, EI)` (`EI = E·π·r⁴/4`, `GJ = G·π·r⁴/2`,
//! `G = E/(2(1+ν))`) and Kelvin–Voigt internal damping `−η·K·q̇` (`damping_time = η`, s);
//! gravity; air drag `−c·ρS·ẋ` per unit length (`damping = c`, so `Q = −c·M(q)·q̇`, the
//! contract's `F = −c·M·ẏ`); the velocity-quadratic inertia terms. The fields of four strands
//! at a time are one force computed side by side (`StrandFields<4>`, see
//! [`crate::linalg::lanes`]); each strand's numbers are those it gets alone.

use super::strand::constants;
use crate::error::Result;
use crate::linalg::lanes::BUNDLE;
use crate::model::drawing::{Drawing, Points};
use crate::model::force::Force;
use crate::model::params::Params;
use crate::model::Model;
use crate::physics::forces::linear::LinearSprings;
use crate::physics::super_helix::analytic::Frames;
use crate::physics::super_helix::field::{Bundle, BundleMass, FieldKind, StrandFields};
use crate::physics::super_helix::kinematics::Geometry;
use crate::physics::super_helix::mass::SuperHelixMass;
use std::sync::{Arc, Mutex};

/// The geometry of one strand from the parameters, with the cross-section's rotary inertia
/// ([`Geometry::disc`]).
pub fn geometry(p: &Params) -> Geometry {
    let n = p.count("elements");
    Geometry::disc(n, p.real("length") / n as f64, p.real("rho"), p.real("radius"), true)
}

/// Build the Super-Helix strand(s).
pub fn build(p: &Params) -> Result<Model> {
    let c = constants(p)?;
    let geom = geometry(p);
    let strands = p.count("strands");
    let n = geom.ndof();
    let (g, damping, eta) = (p.real("g"), p.real("damping"), p.real("damping_time"));
    let rest = [p.real("torsion"), 0.0, p.real("curvature")];
    let stiffness = [c.twist * geom.ell, c.bend * geom.ell, c.bend * geom.ell];
    let mut forces: Vec<Box<dyn Force>> = Vec::new();
    let mut frames: Vec<(Arc<dyn BundleMass>, usize)> = Vec::new();
    let mut kinds = vec![FieldKind::Gravity { g }, FieldKind::Inertia];
    if damping > 0.0 {
        kinds.push(FieldKind::Drag { c: damping });
    }
    // Bundles of `BUNDLE` strands computed side by side ([`crate::linalg::lanes`]), the
    // strands left over one by one. Per bundle its springs (one force per strand), then its
    // fields as one force (one
    // O(N) frames pass and one Jacobian fill per state, shared with the strands' mass), so
    // each entry of a strand's system sums its mass, springs and fields in the same order as
    // for a strand alone.
    // one frames scratch for all the bundles of four, one for the strands left over (see
    // `field::Bundle`: it stays in the core's cache)
    let (four, one) =
        (Arc::new(Mutex::new(Frames::<BUNDLE>::new(&geom))), Arc::new(Mutex::new(Frames::<1>::new(&geom))));
    let mut first = 0;
    while first < strands {
        let size = if strands - first >= BUNDLE { BUNDLE } else { 1 };
        let offsets: Vec<usize> = (first..first + size).map(|s| s * n).collect();
        for &o in &offsets {
            let k: Vec<f64> = (0..n).map(|i| stiffness[i % 3]).collect();
            let (c, rest) = (k.iter().map(|&k| eta * k).collect(), (0..n).map(|i| rest[i % 3]).collect());
            forces.push(Box::new(LinearSprings { first: o, k, c, rest }));
        }
        if size == BUNDLE {
            push_bundle::<BUNDLE>(&kinds, geom, offsets, &four, &mut forces, &mut frames);
        } else {
            push_bundle::<1>(&kinds, geom, offsets, &one, &mut forces, &mut frames);
        }
        first += size;
    }
    let ndof = n * strands;
    let mass = Box::new(SuperHelixMass::sharing(geom, strands, frames));
    let y0 = if p.choice("start") == "rest" { (0..ndof).map(|i| rest[i % 3]).collect() } else { vec![0.0; ndof] };
    Model::new("strand", p.pairs(), y0, vec![0.0; ndof], mass, forces, vec![false; ndof], 3)
        .map(|m| m.with_drawing(drawing(geom, strands)))
}

/// The centreline of every strand at its element ends `r(0), r(ℓ), …, r(Nℓ)`, chained from the
/// root as in [`crate::physics::super_helix::kinematics`] (`rⱼ₊₁ = rⱼ + Rⱼ·P(ℓ)`, `Rⱼ₊₁ = Rⱼ·exp(ℓ[qⱼ]×)`),
/// one polyline per strand.
pub fn drawing(geom: Geometry, strands: usize) -> Drawing {
    use crate::linalg::dual::V3;
    use crate::physics::super_helix::kinematics::{identity, local_position, local_rotation, mat_mul, mat_vec};
    let (ne, n) = (geom.elements, geom.ndof());
    let fill = move |y: &[f64], out: &mut [[f64; 3]]| {
        for (q, pts) in y.chunks_exact(n).zip(out.chunks_exact_mut(ne + 1)) {
            let mut rm = identity::<f64>();
            let mut r = V3([0.0; 3]);
            pts[0] = r.0;
            for j in 0..ne {
                let qj = [q[3 * j], q[3 * j + 1], q[3 * j + 2]];
                r = r.add(&mat_vec(&rm, &local_position(&qj, geom.ell)));
                rm = mat_mul(&rm, &local_rotation(&qj, geom.ell));
                pts[j + 1] = r.0;
            }
        }
    };
    Drawing {
        anchors: Vec::new(),
        points: Points::Computed { count: strands * (ne + 1), fill: Box::new(fill) },
        polylines: (0..strands).map(|s| (s * (ne + 1)..(s + 1) * (ne + 1)).collect()).collect(),
        triangles: Vec::new(),
    }
}

/// The fields of the strands at `offsets` as one force over a bundle of `W` lanes (its frames
/// `shared` with the model's other bundles of `W`), and each strand's lane for the mass.
fn push_bundle<const W: usize>(
    kinds: &[FieldKind],
    geom: Geometry,
    offsets: Vec<usize>,
    shared: &Arc<Mutex<Frames<W>>>,
    forces: &mut Vec<Box<dyn Force>>,
    frames: &mut Vec<(Arc<dyn BundleMass>, usize)>,
) {
    let bundle = Bundle::<W>::sharing(geom, offsets, shared);
    frames.extend((0..bundle.offsets.len()).map(|l| (bundle.clone() as Arc<dyn BundleMass>, l)));
    forces.push(Box::new(StrandFields::with_mass(kinds.to_vec(), bundle)));
}

/// The geometry of a built strand model of kind `super-helix` (`None` otherwise).
pub fn geometry_of(model: &Model) -> Option<Geometry> {
    let get = |k: &str| model.params.iter().find(|(kk, _)| kk == k).map(|(_, v)| v.as_str());
    if model.name != "strand" || get("kind") != Some("super-helix") {
        return None;
    }
    let num = |k: &str| get(k).and_then(|v| v.parse::<f64>().ok());
    let (n, l, r, rho) = (num("elements")?, num("length")?, num("radius")?, num("rho")?);
    Some(Geometry::disc(n as usize, l / n, rho, r, true))
}
