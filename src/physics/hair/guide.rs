//! Guide strands as discrete elastic rods (the `strand` model's `kind=rod` physics, see
//! [`crate::physics::models::strand`]), appended one after another at dof offsets, with an arbitrary
//! initial centreline.
//!
//! **Layout of one guide** (`N` elements) at offset `o`: nodes `x_j` at dofs `o + 3j`
//! (`j = 0..=N`), twist angles `θ_j` at `o + 3(N+1) + j`; `4N + 3` dofs, and a clamped guide's
//! ghost node `x₋₁` and ghost twist `θ₋₁` after them at `o + 4N + 3 .. o + 4N + 7` (`4N + 7` dofs).
//! The same energies as the
//! strand: stretch springs `k_s/ℓ̄` per edge, bending `B` and twist `k_t` per vertex
//! ([`RodBendTwist`], the strand's two `RodElastic` terms in one), lumped masses `ρπr²` times the Voronoi length and `ρJΔl` per twist, gravity on
//! the nodes, mass-proportional damping `−c·M·ẏ`. The reference frame of each edge is anchored at
//! its initial tangent, with directors parallel-transported along the initial centreline (so the
//! initial reference twist is 0); the natural helix `(κ, τ)` is given in the material frame as for
//! the strand. A clamped guide has the strand's second-order clamp ([`crate::physics::models::strand`]):
//! it fixes `x₀`, the ghost node `x₋₁ = x₀ − Δl·t₀` (`t₀` the first edge's initial tangent) and
//! the ghost edge's twist `θ₋₁` (its director the first edge's), and vertex 0 between the ghost
//! edge and edge 0 bends and twists with the Voronoi length `Δl/2` and the half natural turn;
//! `x₁` and `θ₀` are free. A free guide has no ghost and vertices `1 … N−1` only.

use crate::linalg::dual::V3;
use crate::model::force::Force;
use crate::physics::forces::gravity::Gravity;
use crate::physics::forces::rod_bend_twist::{RodBendTwist, RodHessian};
use crate::physics::forces::rod_damping::RodDamping;
use crate::physics::forces::rod_elastic::{transport, RodVertex};
use crate::physics::forces::spring::{End, Spring, Springs};
use crate::physics::rod::{rest_curvature, StrandConstants};
use std::f64::consts::PI;

/// Material and shape of the guides.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RodMaterial {
    pub c: StrandConstants,
    pub radius: f64,
    pub rho: f64,
    pub g: f64,
    /// Mass-proportional damping rate (1/s).
    pub damping: f64,
    /// Natural curvature `κ` and torsion `τ` (1/m).
    pub kappa: f64,
    pub tau: f64,
}

/// Where one guide's dofs are and its root frame at rest (for driving the clamp).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuideDofs {
    pub offset: usize,
    pub elements: usize,
    /// Whether the guide is clamped at its root (and has the ghost node and twist).
    pub clamped: bool,
    /// Tangent and reference director of the root edge at rest.
    pub root_tangent: [f64; 3],
    pub root_director: [f64; 3],
}

impl GuideDofs {
    /// Dof of the `x` coordinate of node `j`.
    pub fn node(&self, j: usize) -> usize {
        self.offset + 3 * j
    }
    /// Dof of the twist angle of edge `j`.
    pub fn twist(&self, j: usize) -> usize {
        self.offset + 3 * (self.elements + 1) + j
    }
    /// Dof of the `x` coordinate of the clamp's ghost node `x₋₁` (a clamped guide's).
    pub fn ghost_node(&self) -> usize {
        self.offset + 4 * self.elements + 3
    }
    /// Dof of the ghost edge's twist angle `θ₋₁` (a clamped guide's).
    pub fn ghost_twist(&self) -> usize {
        self.offset + 4 * self.elements + 6
    }
    /// Dofs per guide, `4N + 3`, and `4N + 7` with the clamp's ghost.
    pub fn len(&self) -> usize {
        4 * self.elements + if self.clamped { 7 } else { 3 }
    }
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// The pieces of a set of rods, gathered before they become forces.
#[derive(Debug, Clone, Default)]
pub struct RodParts {
    pub springs: Vec<Spring>,
    pub vertices: Vec<RodVertex>,
    pub node_dofs: Vec<usize>,
    pub node_mass: Vec<f64>,
    /// Lumped mass per dof.
    pub diagonal: Vec<f64>,
    pub y0: Vec<f64>,
    pub fixed: Vec<bool>,
    pub guides: Vec<GuideDofs>,
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

/// A unit vector perpendicular to the unit `t`.
pub fn perpendicular(t: [f64; 3]) -> [f64; 3] {
    let a = if t[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let d = a[0] * t[0] + a[1] * t[1] + a[2] * t[2];
    unit([a[0] - d * t[0], a[1] - d * t[1], a[2] - d * t[2]])
}

impl RodParts {
    /// Append one rod through `nodes` (`N + 1` points, edges of length `Δl`), clamped at its root or free.
    pub fn append(&mut self, nodes: &[[f64; 3]], m: &RodMaterial, clamp: bool) -> GuideDofs {
        self.append_shaped(nodes, None, m, clamp)
    }

    /// [`RodParts::append`] with a given clamp and material frame: `root` = `(t₋₁, θ)`, the ghost
    /// edge's unit tangent (the imposed root tangent, which the first edge need not follow) and
    /// the twist angles `θ₀ … θ_{N−1}` against the reference directors, which are
    /// `perpendicular(t₋₁)` on the ghost edge, parallel-transported along the centreline (so the
    /// initial reference twists are 0 and `θⱼ − θⱼ₋₁` is vertex `j`'s twist, `θ₋₁ = 0`). `None`:
    /// the ghost along the first edge, every `θ = 0`.
    pub fn append_shaped(
        &mut self,
        nodes: &[[f64; 3]],
        root: Option<([f64; 3], &[f64])>,
        m: &RodMaterial,
        clamp: bool,
    ) -> GuideDofs {
        let n = nodes.len() - 1;
        let dl = m.c.dl;
        let offset = self.y0.len();
        let tangents: Vec<[f64; 3]> = (0..n)
            .map(|j| {
                unit([nodes[j + 1][0] - nodes[j][0], nodes[j + 1][1] - nodes[j][1], nodes[j + 1][2] - nodes[j][2]])
            })
            .collect();
        // the ghost edge's tangent and reference director, then edge 0's
        let (ghost_t, ghost_d, first_d) = match root {
            None => (tangents[0], perpendicular(tangents[0]), perpendicular(tangents[0])),
            Some((t, _)) => {
                let d = perpendicular(t);
                (t, d, unit(transport(&V3(d), &V3(t), &V3(tangents[0])).0))
            }
        };
        let mut directors = vec![first_d];
        for j in 1..n {
            let u = transport(&V3(directors[j - 1]), &V3(tangents[j - 1]), &V3(tangents[j])).0;
            directors.push(unit(u));
        }
        let g = GuideDofs { offset, elements: n, clamped: clamp, root_tangent: ghost_t, root_director: ghost_d };
        for p in nodes {
            self.y0.extend_from_slice(p);
        }
        match root {
            Some((_, twists)) => {
                assert_eq!(twists.len(), n, "one twist angle per edge");
                self.y0.extend_from_slice(twists);
            }
            None => self.y0.extend(std::iter::repeat_n(0.0, n)),
        }
        let area = PI * m.radius * m.radius;
        let twist_mass = m.rho * PI * m.radius.powi(4) / 2.0 * dl;
        for j in 0..=n {
            let mass = m.rho * area * dl * if j == 0 || j == n { 0.5 } else { 1.0 };
            self.node_dofs.push(g.node(j));
            self.node_mass.push(mass);
            self.diagonal.extend([mass; 3]);
        }
        self.diagonal.extend(std::iter::repeat_n(twist_mass, n));
        for j in 0..n {
            self.springs.push(Spring {
                a: End::Particle(g.node(j + 1)),
                b: End::Particle(g.node(j)),
                k: m.c.ks / dl,
                rest: dl,
                damping: 0.0,
            });
        }
        if clamp {
            // the ghost node one edge behind the root along the root tangent, its twist 0
            let t = ghost_t;
            self.y0.extend([nodes[0][0] - dl * t[0], nodes[0][1] - dl * t[1], nodes[0][2] - dl * t[2], 0.0]);
            self.diagonal.extend([0.5 * m.rho * area * dl; 3]);
            self.diagonal.push(0.5 * twist_mass);
        }
        for i in usize::from(!clamp)..n {
            let (voronoi, twist_bar, omega_bar) = rest_curvature(i, dl, m.kappa, m.tau);
            let (nodes, twists, prev) = if i == 0 {
                ([g.ghost_node(), g.node(0), g.node(1)], [g.ghost_twist(), g.twist(0)], (ghost_t, ghost_d))
            } else {
                (
                    [g.node(i - 1), g.node(i), g.node(i + 1)],
                    [g.twist(i - 1), g.twist(i)],
                    (tangents[i - 1], directors[i - 1]),
                )
            };
            self.vertices.push(RodVertex {
                nodes,
                twists,
                anchor_tangent: [prev.0, tangents[i]],
                anchor_director: [prev.1, directors[i]],
                omega_bar,
                twist_bar,
                ref_twist: 0.0,
                voronoi,
            });
        }
        let mut fixed = vec![false; g.len()];
        if clamp {
            fixed[0..3].fill(true);
            fixed[4 * n + 3..4 * n + 7].fill(true);
        }
        self.fixed.extend(fixed);
        self.guides.push(g);
        g
    }

    /// The forces of all appended rods: stretch, bending, twist, gravity and (if `damping > 0`) damping.
    /// The bend–twist term (with Jacobian `hessian`) is returned too (its anchors are moved once per step).
    /// With [`RodHessian::Projected`] the stretch springs' Jacobian is definite as well
    /// ([`Springs::definite`]: the PSD projection of each edge's stiffness).
    pub fn forces(&self, m: &RodMaterial, hessian: RodHessian) -> (Vec<Box<dyn Force>>, RodBendTwist) {
        let bt = RodBendTwist::new(m.c.bend, m.c.twist, self.vertices.clone()).with_hessian(hessian);
        let mut forces: Vec<Box<dyn Force>> = vec![
            Box::new(Springs::new("rod stretch", self.springs.clone()).definite(hessian != RodHessian::Exact)),
            Box::new(bt.clone()),
            Box::new(Gravity::on_particles(&self.node_dofs, &self.node_mass, m.g)),
        ];
        if m.damping > 0.0 {
            let dofs = self.diagonal.iter().enumerate().map(|(k, &mk)| (k, m.damping * mk)).collect();
            forces.push(Box::new(RodDamping { dofs }));
        }
        (forces, bt)
    }
}

/// An initial centreline for a guide rooted at `root` (on the head sphere of radius `head_r`
/// centred at the origin) leaving along the unit `normal`: the root edge along the normal, then
/// edges of length `dl` turning towards the unit `comb` direction and kept at least `clearance`
/// outside the head.
pub fn drape(
    root: [f64; 3],
    normal: [f64; 3],
    comb: [f64; 3],
    head_r: f64,
    clearance: f64,
    n: usize,
    dl: f64,
) -> Vec<[f64; 3]> {
    let mut pts = vec![root, [root[0] + dl * normal[0], root[1] + dl * normal[1], root[2] + dl * normal[2]]];
    let mut dir = normal;
    let keep = head_r + clearance;
    for _ in 2..=n {
        let last = *pts.last().expect("two points");
        dir = unit(std::array::from_fn(|k| dir[k] + 0.45 * (comb[k] - dir[k])));
        let mut cand: [f64; 3] = std::array::from_fn(|k| last[k] + dl * dir[k]);
        for _ in 0..3 {
            let r = (cand[0] * cand[0] + cand[1] * cand[1] + cand[2] * cand[2]).sqrt();
            if r < keep {
                cand = std::array::from_fn(|k| cand[k] * keep / r);
            }
            let d = unit(std::array::from_fn(|k| cand[k] - last[k]));
            cand = std::array::from_fn(|k| last[k] + dl * d[k]);
        }
        dir = unit(std::array::from_fn(|k| cand[k] - last[k]));
        pts.push(cand);
    }
    pts
}
