//! `cloth`: a square patch of `n×n` nodes, triangulated, with Baraff–Witkin stretch, shear and
//! bend forces (or a mass-spring variant), gravity `(0, 0, −g)`, air drag, pins and contact.
//!
//! Node `(r, c)` (row `r` from the top, column `c`) has index `r·n + c`; the state lists all
//! `n²` nodes in that order, pinned ones included (their dofs are fixed), each as `x, y, z`.
//! Rest coordinates `(u, v) = (c·l, r·l)`, `l = size/(n − 1)`; each grid square is split along
//! the diagonal from its top-left to its bottom-right node. Lumped masses: `density·A/3` per
//! triangle and node.
//!
//! Scenes: `hang` — in the x–z plane at the rest shape, `x = u − size/2`, `y = 0`, `z = −v`
//! (top edge at `z = 0`), at rest. `drape` — horizontal, `x = u − size/2`, `y = size/2 − v`,
//! `z = 2·sphere_radius + 0.05·size`, above a sphere of `sphere_radius` centred at `(0, 0, sphere_radius)` on the
//! ground `z = 0`; contact with both (per node stiffness `k_contact·l²`, friction `mu`).
//!
//! `definite=true` clamps the indefinite parts of the stiffness (stretch under compression or
//! fast-closing damping, shear, the sphere's turning normal force; the bend gets, by default,
//! the one-ring majorizer of its Gauss–Newton part, `bend_jacobian=majorized`; see the forces)
//! so `M − h²·∂F/∂x` stays definite:
//! what the semi-implicit step and CG want, but no longer the exact Jacobian (Newton of the
//! implicit integrators then converges only linearly; exact checks use `definite=false`).
//!
//! Energies are per unit rest area (Baraff & Witkin 1998 with `C = √A·(…)`): stretch
//! `½·k_stretch·((|w_u|−1)² + (|w_v|−1)²)·A`, shear `½·k_shear·(w_u·w_v)²·A`, bend
//! `½·k_bend·θ²·3|ē|²/(Ā₀+Ā₁)` per interior edge. Damping is stiffness-proportional: each
//! condition's `k_d = β·k` (`damping_time = β`, in s). Drag `−drag·Aᵢ·ẋᵢ` per node (`Aᵢ` its lumped
//! area). `forces=springs`: structural springs `k_stretch` (rest `l`), shear springs on both
//! diagonals `k_shear` (rest `l√2`) and bend springs two nodes apart `k_bend/l²` (rest `2l`),
//! each damped by `β·k`; the spring constants give the same small-strain stretch and shear
//! energy densities as the continuum forces.
//!
//! Closed form ([`hanging_heights`]): pinned along the top edge, hanging under its weight with
//! stretch only, the vertical stretch at depth `v` is `|w_v| = 1 + ρ·g·(size − v)/k_stretch`.

use crate::error::Result;
use crate::model::drawing::Drawing;
use crate::model::force::Force;
use crate::model::mass::LumpedMass;
use crate::model::params::{ParamSpec, Params};
use crate::model::{Model, SlidingConstraint};
use crate::physics::forces::cloth_bend::{BendJacobian, BwBend, ClothHinge};
use crate::physics::forces::cloth_shear::BwShear;
use crate::physics::forces::cloth_stretch::BwStretch;
use crate::physics::forces::cloth_triangle::{ClothTriangle, DampingJacobian};
use crate::physics::forces::contact::GroundContact;
use crate::physics::forces::drag::LinearDrag;
use crate::physics::forces::gravity::Gravity;
use crate::physics::forces::sphere_contact::SphereContact;
use crate::physics::forces::spring::{End, Spring, Springs};
use std::collections::BTreeMap;

pub const SUMMARY: &str =
    "n×n cloth patch: Baraff–Witkin stretch/shear/bend (or springs), pins, sphere and ground contact";

pub const SPECS: [ParamSpec; 19] = [
    ParamSpec::count("n", "32", 2, "nodes per side"),
    ParamSpec::positive("size", "1", "side length of the square at rest (m)"),
    ParamSpec::positive("density", "0.1", "mass per unit area (kg/m²)"),
    ParamSpec::nonneg("g", "9.81", "gravity (m/s²)"),
    ParamSpec::nonneg("k_stretch", "500", "stretch stiffness per unit area (N/m)"),
    ParamSpec::nonneg("k_shear", "50", "shear stiffness per unit area (N/m)"),
    ParamSpec::nonneg("k_bend", "1e-4", "bending stiffness (N·m)"),
    ParamSpec::nonneg("damping_time", "1e-3", "stiffness-proportional damping time β: k_d = β·k (s)"),
    ParamSpec::choice("forces", "bw", &["bw", "springs"], "Baraff–Witkin continuum forces or mass-spring cloth"),
    ParamSpec::choice("pins", "two-corners", &["two-corners", "top-edge", "four-corners", "none", "top-edge-sliding"], "pinned nodes (top-edge-sliding: top corners pinned, the other top nodes slide along x; needs --solver filtered-pcg)"),
    ParamSpec::choice("scene", "hang", &["hang", "drape"], "hang: vertical at rest; drape: falls onto a sphere and the ground"),
    ParamSpec::choice("definite", "false", &["false", "true"], "clamp the indefinite stretch/shear (damping terms included) and sphere-contact stiffness, a positive semi-definite bend stiffness (see bend_jacobian; inexact Jacobian)"),
    ParamSpec::choice("damping_jacobian", "exact", &["exact", "bw"], "exact ∂d/∂x, or Baraff–Witkin's symmetric approximation"),
    ParamSpec::choice("bend_jacobian", "auto", &["auto", "exact", "gauss-newton", "majorized"], "bend stiffness in the Jacobian: auto (exact, or majorized with definite=true), exact, Gauss–Newton ∇θ∇θᵀ, or majorized (Gauss–Newton plus (g₀ − g₃)(g₀ − g₃)ᵀ: one-ring pattern, less fill)"),
    ParamSpec::nonneg("drag", "0.05", "air drag per unit area (N·s/m³)"),
    ParamSpec::positive("k_contact", "1e6", "contact penalty per unit area (N/m³): k_contact·l² per node"),
    ParamSpec::nonneg("mu", "0.3", "friction coefficient (sphere and ground)"),
    // 1e-2, not 1e-3: with ε = 1e-3 m/s the semi-implicit drape never settles at h = 1/60 (kinetic
    // energy stalls near 3e-5 J: the friction's slope μ·f_n/ε changes by orders of magnitude within
    // one step, and the linearised step overshoots it); see tests/cloth_contact.rs
    ParamSpec::positive("friction_eps", "1e-2", "friction regularisation speed ε (m/s)"),
    ParamSpec::positive("sphere_radius", "0.25", "sphere radius in the drape scene (m)"),
];

/// Index of node `(r, c)`.
pub fn node_index(n: usize, r: usize, c: usize) -> usize {
    r * n + c
}

/// The triangles `(node indices)` of the grid, consistently oriented in `(u, v)`.
pub fn triangle_nodes(n: usize) -> Vec<[usize; 3]> {
    let mut out = Vec::with_capacity(2 * (n - 1) * (n - 1));
    for r in 0..n - 1 {
        for c in 0..n - 1 {
            let (tl, tr, bl, br) =
                (node_index(n, r, c), node_index(n, r, c + 1), node_index(n, r + 1, c), node_index(n, r + 1, c + 1));
            out.push([tl, tr, br]);
            out.push([tl, br, bl]);
        }
    }
    out
}

/// Interior edges as hinges `[o₀, a, b, o₁]` (node indices): triangle `(a, b, o₀)` and
/// `(b, a, o₁)` in the orientation of [`triangle_nodes`].
pub fn hinge_nodes(n: usize) -> Vec<[usize; 4]> {
    // directed edge (a → b) of a triangle → its opposite node
    let mut directed: BTreeMap<(usize, usize), usize> = BTreeMap::new();
    for t in triangle_nodes(n) {
        for k in 0..3 {
            directed.insert((t[k], t[(k + 1) % 3]), t[(k + 2) % 3]);
        }
    }
    let mut out = Vec::new();
    for (&(a, b), &o0) in &directed {
        if a < b {
            if let Some(&o1) = directed.get(&(b, a)) {
                out.push([o0, a, b, o1]);
            }
        }
    }
    out
}

/// Rest coordinates `(u, v)` of node `i`.
fn rest_uv(n: usize, l: f64, i: usize) -> [f64; 2] {
    [(i % n) as f64 * l, (i / n) as f64 * l]
}

/// Lumped node masses `density·Σ A_t/3`.
pub fn node_masses(n: usize, size: f64, density: f64) -> Vec<f64> {
    let l = size / (n - 1) as f64;
    let mut m = vec![0.0; n * n];
    for t in triangle_nodes(n) {
        for &i in &t {
            m[i] += density * 0.5 * l * l / 3.0;
        }
    }
    m
}

/// `z` of the rows (top first) of the cloth pinned along its top edge and hanging in equilibrium
/// under its weight with stretch only: `z(v) = −v − (ρ·g/k)·(size·v − v²/2)` from
/// `k·(|w_v| − 1)·width = ρ·g·width·(size − v)` (the weight below depth `v`). The discrete
/// solution with uniform rows is the same at the nodes: gap `j` (from the bottom, `j ≥ 1`)
/// carries `ρ·g·width·l·(j − ½)` (half of its own strip's lumped mass hangs below it).
pub fn hanging_heights(n: usize, size: f64, density: f64, g: f64, k_stretch: f64) -> Vec<f64> {
    let l = size / (n - 1) as f64;
    (0..n)
        .map(|r| {
            let v = r as f64 * l;
            -v - density * g / k_stretch * (size * v - 0.5 * v * v)
        })
        .collect()
}

fn pinned(n: usize, pins: &str) -> Vec<usize> {
    let last = n - 1;
    match pins {
        "two-corners" => vec![node_index(n, 0, 0), node_index(n, 0, last)],
        "top-edge" => (0..n).map(|c| node_index(n, 0, c)).collect(),
        "four-corners" => {
            vec![node_index(n, 0, 0), node_index(n, 0, last), node_index(n, last, 0), node_index(n, last, last)]
        }
        "top-edge-sliding" => vec![node_index(n, 0, 0), node_index(n, 0, last)],
        _ => vec![],
    }
}

fn grid_springs(name: &str, n: usize, offsets: &[(i64, i64)], rest: f64, k: f64, c: f64) -> Springs {
    let ni = n as i64;
    let mut list = Vec::new();
    for r in 0..ni {
        for col in 0..ni {
            for &(dr, dc) in offsets {
                let (r2, c2) = (r + dr, col + dc);
                if (0..ni).contains(&r2) && (0..ni).contains(&c2) {
                    list.push(Spring {
                        a: End::Particle(3 * (r * ni + col) as usize),
                        b: End::Particle(3 * (r2 * ni + c2) as usize),
                        k,
                        rest,
                        damping: c,
                    });
                }
            }
        }
    }
    Springs::new(name, list)
}

/// `3n²` dofs; Baraff–Witkin: a 9×9 block in `∂F/∂y` and `∂F/∂ẏ` per triangle for stretch and
/// for shear, a 12×12 per interior edge for the bend (two 9×9 when majorized); springs: a 6×6
/// per spring in both; the mass and drag diagonals; 3×3 blocks per node for each contact.
pub fn footprint(p: &Params) -> super::Footprint {
    let n = p.count("n") as f64;
    let np = n * n;
    let m = n - 1.0;
    let pattern = if p.choice("forces") == "bw" {
        let (triangles, hinges) = (2.0 * m * m, 3.0 * m * m - 2.0 * m);
        let majorized = p.choice("bend_jacobian") == "majorized"
            || (p.choice("bend_jacobian") == "auto" && p.choice("definite") == "true");
        2.0 * 162.0 * triangles + hinges * if majorized { 324.0 } else { 288.0 }
    } else {
        let springs = 2.0 * n * m + 2.0 * m * m + 2.0 * n * (n - 2.0).max(0.0);
        72.0 * springs
    };
    let contact = 36.0 * np * super::one_if(p.choice("scene") == "drape");
    super::Footprint {
        dofs: 3.0 * np,
        pattern: pattern + 3.0 * np * (1.0 + super::one_if(p.real("drag") > 0.0)) + contact,
    }
}

/// Build the cloth.
pub fn build(p: &Params) -> Result<Model> {
    let (n, size, density, g) = (p.count("n"), p.real("size"), p.real("density"), p.real("g"));
    let (ks, ksh, kb, beta) = (p.real("k_stretch"), p.real("k_shear"), p.real("k_bend"), p.real("damping_time"));
    let l = size / (n - 1) as f64;
    let np = n * n;
    let drape = p.choice("scene") == "drape";
    let radius = p.real("sphere_radius");
    let mut y0 = Vec::with_capacity(3 * np);
    for i in 0..np {
        let [u, v] = rest_uv(n, l, i);
        if drape {
            y0.extend_from_slice(&[u - 0.5 * size, 0.5 * size - v, 2.0 * radius + 0.05 * size]);
        } else {
            y0.extend_from_slice(&[u - 0.5 * size, 0.0, -v]);
        }
    }
    let masses = node_masses(n, size, density);
    let dofs: Vec<usize> = (0..np).map(|i| 3 * i).collect();
    let damping_jacobian =
        if p.choice("damping_jacobian") == "bw" { DampingJacobian::BaraffWitkin } else { DampingJacobian::Exact };
    let bend_jacobian = match p.choice("bend_jacobian") {
        "exact" => BendJacobian::Exact,
        "gauss-newton" => BendJacobian::GaussNewton,
        "majorized" => BendJacobian::Majorized,
        _ if p.choice("definite") == "true" => BendJacobian::Majorized,
        _ => BendJacobian::Exact,
    };
    let definite = p.choice("definite") == "true";
    let mut forces: Vec<Box<dyn Force>> = Vec::new();
    if p.choice("forces") == "bw" {
        let triangles: Vec<ClothTriangle> = triangle_nodes(n)
            .into_iter()
            .filter_map(|t| {
                ClothTriangle::new(
                    [3 * t[0], 3 * t[1], 3 * t[2]],
                    [rest_uv(n, l, t[0]), rest_uv(n, l, t[1]), rest_uv(n, l, t[2])],
                )
            })
            .collect();
        let area = 0.5 * l * l;
        let hinges: Vec<ClothHinge> = hinge_nodes(n)
            .into_iter()
            .map(|h| {
                let (a, b) = (rest_uv(n, l, h[1]), rest_uv(n, l, h[2]));
                let e2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
                ClothHinge { nodes: h.map(|i| 3 * i), weight: 3.0 * e2 / (2.0 * area) }
            })
            .collect();
        forces.push(Box::new(BwStretch {
            triangles: triangles.clone(),
            k: ks,
            kd: beta * ks,
            definite,
            damping_jacobian,
        }));
        forces.push(Box::new(BwShear { triangles, k: ksh, kd: beta * ksh, definite, damping_jacobian }));
        forces.push(Box::new(BwBend { hinges, k: kb, kd: beta * kb, damping_jacobian, jacobian: bend_jacobian }));
    } else {
        let kbs = kb / (l * l);
        forces.push(Box::new(grid_springs("structural springs", n, &[(0, 1), (1, 0)], l, ks, beta * ks)));
        forces.push(Box::new(grid_springs("shear springs", n, &[(1, 1), (1, -1)], l * 2f64.sqrt(), ksh, beta * ksh)));
        forces.push(Box::new(grid_springs("bend springs", n, &[(0, 2), (2, 0)], 2.0 * l, kbs, beta * kbs)));
    }
    forces.push(Box::new(Gravity::on_particles(&dofs, &masses, g)));
    let drag = p.real("drag");
    if drag > 0.0 {
        forces.push(Box::new(LinearDrag {
            particles: dofs.iter().zip(&masses).map(|(&i, &m)| (i, drag * m / density)).collect(),
        }));
    }
    if drape {
        let (kc, mu, eps) = (p.real("k_contact") * l * l, p.real("mu"), p.real("friction_eps"));
        forces.push(Box::new(SphereContact {
            epsilon: eps,
            definite,
            ..SphereContact::new(dofs.clone(), [0.0, 0.0, radius], radius, kc, mu)
        }));
        forces.push(Box::new(GroundContact { epsilon: eps, ..GroundContact::new(dofs.clone(), 0.0, kc, mu) }));
    }
    let mut fixed = vec![false; 3 * np];
    for i in pinned(n, p.choice("pins")) {
        fixed[3 * i..3 * i + 3].fill(true);
    }
    let drawing = Drawing { triangles: triangle_nodes(n), ..Drawing::particles(dofs.clone()) };
    let mut model = Model::new(
        "cloth",
        p.pairs(),
        y0,
        vec![0.0; 3 * np],
        Box::new(LumpedMass::particles3(&masses)),
        forces,
        fixed,
        3,
    )?
    .with_drawing(drawing);
    if p.choice("pins") == "top-edge-sliding" {
        // a curtain rod: the top row between the pinned corners slides along x (in both
        // scenes the top edge starts parallel to x), so its velocity has no y or z part
        model.sliding = (1..n - 1)
            .map(|c| SlidingConstraint {
                node: 3 * node_index(n, 0, c),
                normals: vec![[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            })
            .collect();
    }
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mesh_counts_and_masses() {
        let n = 4;
        assert_eq!(triangle_nodes(n).len(), 18);
        // interior edges: horizontal 3·2 + vertical 2·3 + diagonals 9
        assert_eq!(hinge_nodes(n).len(), 21);
        let m = node_masses(n, 1.0, 0.1);
        assert!((m.iter().sum::<f64>() - 0.1).abs() < 1e-15);
    }
}
