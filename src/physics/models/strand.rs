//! `strand`: one hair strand clamped at the origin with its tangent along `+x`, under gravity
//! `(0, 0, −g)`. `kind=super-helix` is a Super-Helix (Bertails et al. 2006, built by
//! [`super::strand_super_helix`]); `kind=rod` is a discrete elastic rod (Bergou et al. 2008).
//!
//! **State layout (`kind=rod`, `N = elements`):**
//! `y = [x₀, …, x_N, θ₀, …, θ_{N−1}, x₋₁, θ₋₁]` (`4N + 7` dofs): the `N+1` nodes as `x, y, z`
//! (dofs `3j..3j+3`), one twist angle per edge (dof [`twist_offset`]`(N) + j`, the material
//! frame's angle from the edge's reference director), then the clamp's ghost node `x₋₁` and the
//! ghost edge's twist `θ₋₁` (dofs [`ghost_offset`]`(N) ..+4`). It starts at rest in its natural
//! shape (`start=rest`, the default: the discrete helix of [`rod_rest_state`]) or straight
//! (`start=straight`, `x_j = (j·Δl, 0, 0)`, `θ = 0`), `Δl = length/N`, with `x₋₁ = (−Δl, 0, 0)`.
//! The clamp fixes `x₀`, `x₋₁` and `θ₋₁` (fixed dofs kept in the state); `x₁ … x_N` and every
//! `θ_j` are free.
//!
//! **The clamp: a ghost edge, second order.** The root `s = 0` is node 0 with position `x₀` and
//! tangent `t₀` imposed; the ghost edge `e₋₁ = x₀ − x₋₁ = Δl·t₀` carries the imposed tangent and,
//! through `θ₋₁`, the imposed material frame `(m₁, m₂)` at `s = 0`. Vertex 0 (between `e₋₁` and
//! `e₀`) is an ordinary bend–twist vertex with the Voronoi length of the rod it stands for,
//! `ℓ̄₀ = Δl/2` (the cell `[0, Δl/2]`; the ghost edge is outside the rod). Why this is second
//! order (small deflections; the nonlinear case has the same structure): the discrete rod is a
//! chain of rigid edges with rotational springs `B/ℓ̄ᵢ` at the vertices, so at equilibrium the
//! turning angle is `φᵢ = ℓ̄ᵢ·M(sᵢ)/B` with `M(sᵢ)` the moment of the lumped loads beyond node `i`
//! (their trapezoidal rule: `O(Δl²)`). The slope of edge `j` is `ψ_j = Σ_{i≤j} φᵢ` (the ghost's
//! slope is the clamp's, 0), and the continuous slope at the edge's midpoint is
//! `ψ((j+½)Δl) = ∫₀^{(j+½)Δl} M/B ds`: the sum is that integral by the midpoint rule on the cells
//! `[(i−½)Δl, (i+½)Δl]`, `i ≥ 1` (`O(Δl³)` each) plus the half cell `[0, Δl/2]` taken as
//! `(Δl/2)·M(0)` (`O(Δl²)`), so `ψ_j = ψ((j+½)Δl) + O(Δl²)`, and the node positions, edge sums
//! `x_j = Σ_{k<j} Δl·(cos ψ_k, sin ψ_k)` of midpoint slopes, are the centreline to `O(Δl²)`.
//! (`ℓ̄₀ = Δl` would add `(Δl/2)·M(0)/B` to every slope: first order. Fixing `x₁` instead, the
//! old rigid first edge, clamps the rod at `Δl/2`: the effective length `L − Δl/2`, first order.)
//! The twist clamp is the same construction: `θ₋₁` holds the material frame at `s = 0`, `θ₀` is
//! the frame at the edge midpoint `Δl/2`, and vertex 0's twist spring `k_t/ℓ̄₀` is exactly a
//! torsion spring of length `Δl/2` between them.
//!
//! **Natural shape at the root.** Vertex `i ≥ 1` has `m̄ᵢ = τ·Δl`, `|ω̄ᵢ| = κ·Δl`; vertex 0 has the
//! same formulas with `ℓ̄₀ = Δl/2`: `m̄₀ = τΔl/2`, `|ω̄₀| = κΔl/2`. The material frame of edge `j`
//! at rest is then the frame of the helix at `(j+½)Δl` and the ghost's is the root frame (each
//! vertex turns the frame by a symmetric half-twist, bend, half-twist splitting of the helix's
//! constant Darboux vector `Ω = τ·t + κ·b` over its Voronoi cell: `O(ℓ³)` per vertex), so the rest
//! shape has zero energy and its nodes lie on the helix through `x₀` with tangent `t₀` and
//! principal normal `m₁(0)` to `O(Δl²)` (tests/strand.rs).
//!
//! Energies: stretch `½·k_s·(|e|/ℓ̄ − 1)²·ℓ̄` per edge (all `N`; the ghost edge is rigid),
//! `k_s = E·π·r²` (springs `k_s/ℓ̄`); bending and twist per vertex `0 … N−1` with
//! `B = E·π·r⁴/4`, `k_t = G·π·r⁴/2`, `G = E/(2(1+ν))` ([`RodBendTwist`]: the energies of
//! [`crate::physics::forces::rod_elastic`] with their closed-form gradient and exact Hessian, tested equal
//! to that force's dual numbers; reference frames by time-parallel transport from the straight
//! start). The natural shape is the helix of curvature
//! `κ` and torsion `τ`: `m̄ = τ·ℓ̄ᵢ`, `|ω̄| = κ·ℓ̄ᵢ` with the material normal `m₁` on the principal
//! normal, `ω̄ᵢʲ = κℓ̄ᵢ·(cos(m̄/2), ±sin(m̄/2))` (`+` for edge `i−1`, `−` for edge `i`, so the rest
//! shape has zero energy). Lumped masses: `ρ·π·r²` times the node's Voronoi length (`Δl/2` at
//! both ends), `ρ·J·Δl` per twist angle (`J = π·r⁴/2`); the fixed ghost carries the root node's
//! `ρ·π·r²·Δl/2` and `ρ·J·Δl/2` (a fixed dof's mass never enters the motion; a positive one
//! keeps `M` invertible for the integrators that divide by it before zeroing fixed dofs).
//! `damping` `c` (1/s) adds `−c·M·ẏ` (air drag on nodes, internal damping on twists).

use crate::error::{PbmError, Result};
use crate::model::drawing::Drawing;
use crate::model::force::Force;
use crate::model::mass::LumpedMass;
use crate::model::params::{ParamSpec, Params};
use crate::model::Model;
use crate::physics::forces::gravity::Gravity;
use crate::physics::forces::rod_bend_twist::RodBendTwist;
use crate::physics::forces::rod_damping::RodDamping;
use crate::physics::forces::rod_elastic::RodVertex;
use crate::physics::forces::spring::{End, Spring, Springs};
use std::f64::consts::PI;

pub const SUMMARY: &str =
    "hair strand clamped at the root: Super-Helix (kind=super-helix) or discrete elastic rod (kind=rod), natural helix";

pub const SPECS: [ParamSpec; 14] = [
    ParamSpec::choice(
        "kind",
        "rod",
        &["super-helix", "rod"],
        "strand model: Super-Helix (reduced coordinates) or discrete elastic rod",
    ),
    ParamSpec::count("elements", "10", 2, "elements (edges) along the strand"),
    ParamSpec::positive("length", "0.1", "strand length L (m)"),
    ParamSpec::positive("radius", "50e-6", "cross-section radius r (m)"),
    ParamSpec::positive("E", "3e9", "Young's modulus (Pa)"),
    ParamSpec::real("nu", "0.48", "Poisson's ratio (−1 < ν < 0.5)"),
    ParamSpec::positive("rho", "1300", "density (kg/m³)"),
    ParamSpec::nonneg("g", "9.81", "gravity (m/s²), along −z"),
    ParamSpec::nonneg("damping", "0", "mass-proportional damping rate c (1/s): F = −c·M·ẏ"),
    ParamSpec::nonneg("curvature", "0", "natural curvature κ (1/m)"),
    ParamSpec::real("torsion", "0", "natural torsion τ (1/m)"),
    ParamSpec::count("strands", "1", 1, "independent identical strands sharing the root (kind=super-helix)"),
    ParamSpec::nonneg(
        "damping_time",
        "0",
        "Kelvin–Voigt damping time η: −η·K·q̇ on the curvatures, kind=super-helix (s)",
    ),
    ParamSpec::choice(
        "start",
        "rest",
        &["rest", "straight"],
        "initial shape, at rest: the natural helix (rest) or the straight strand (straight)",
    ),
];

pub use crate::physics::rod::{constants, ghost_offset, rest_curvature, twist_offset, StrandConstants};

/// Rod (`4N + 7` dofs): a 6×6 block per stretch spring, an 11×11 per vertex for bending and for
/// twist, the mass (and damping) diagonal. Super-Helix (`3N` per strand): its dense `3N × 3N`
/// mass and field Jacobians (`∂F/∂y`, `∂F/∂ẏ`) per strand and the springs' diagonals.
pub fn footprint(p: &Params) -> super::Footprint {
    let n = p.count("elements") as f64;
    let damped = super::one_if(p.real("damping") > 0.0);
    if p.choice("kind") == "super-helix" {
        let (s, q) = (p.count("strands") as f64, 3.0 * n);
        return super::Footprint { dofs: s * q, pattern: s * (3.0 * q * q + 2.0 * q) };
    }
    let dofs = 4.0 * n + 7.0;
    // stretch springs 36 a spring, bend–twist 11×11 a vertex, the diagonal mass and damping
    super::Footprint { dofs, pattern: 36.0 * n + 121.0 * n + dofs * (1.0 + damped) }
}

/// Build the strand.
pub fn build(p: &Params) -> Result<Model> {
    if p.choice("kind") == "super-helix" {
        return super::strand_super_helix::build(p);
    }
    for key in ["strands", "damping_time"] {
        if p.real(key) != if key == "strands" { 1.0 } else { 0.0 } {
            return Err(PbmError::InvalidParameter {
                model: "strand".into(),
                key: key.into(),
                value: p.choice(key).to_string(),
                reason: "only kind=super-helix supports it; use kind=super-helix or the default".into(),
            });
        }
    }
    let c = constants(p)?;
    let (n, dl) = (c.elements, c.dl);
    let (r, rho, g) = (p.real("radius"), p.real("rho"), p.real("g"));
    let (kappa, tau, damping) = (p.real("curvature"), p.real("torsion"), p.real("damping"));
    let tw = twist_offset(n);
    let ghost = ghost_offset(n);
    let ndof = ghost + 4;
    let y0 = if p.choice("start") == "rest" { rod_rest_state(n, dl, kappa, tau) } else { rod_straight_state(n, dl) };
    // Lumped masses: nodes by Voronoi length, twists by ρ·J·Δl; the fixed ghost as the root node.
    let area = PI * r * r;
    let twist_mass = rho * PI * r.powi(4) / 2.0 * dl;
    let node_mass: Vec<f64> = (0..=n).map(|j| rho * area * dl * if j == 0 || j == n { 0.5 } else { 1.0 }).collect();
    let mut diagonal: Vec<f64> = node_mass.iter().flat_map(|&m| [m, m, m]).collect();
    diagonal.extend(std::iter::repeat_n(twist_mass, n));
    diagonal.extend([node_mass[0]; 3]);
    diagonal.push(0.5 * twist_mass);

    let springs = (0..n)
        .map(|j| Spring {
            a: End::Particle(3 * (j + 1)),
            b: End::Particle(3 * j),
            k: c.ks / dl,
            rest: dl,
            damping: 0.0,
        })
        .collect();
    let vertices: Vec<RodVertex> = (0..n)
        .map(|i| {
            let (voronoi, twist_bar, omega_bar) = rest_curvature(i, dl, kappa, tau);
            RodVertex {
                nodes: if i == 0 { [ghost, 0, 3] } else { [3 * (i - 1), 3 * i, 3 * (i + 1)] },
                twists: if i == 0 { [ghost + 3, tw] } else { [tw + i - 1, tw + i] },
                anchor_tangent: [[1.0, 0.0, 0.0]; 2],
                anchor_director: [[0.0, 1.0, 0.0]; 2],
                omega_bar,
                twist_bar,
                ref_twist: 0.0,
                voronoi,
            }
        })
        .collect();
    let node_dofs: Vec<usize> = (0..=n).map(|j| 3 * j).collect();
    let mut forces: Vec<Box<dyn Force>> = vec![
        Box::new(Springs::new("rod stretch", springs)),
        Box::new(RodBendTwist::new(c.bend, c.twist, vertices)),
        Box::new(Gravity::on_particles(&node_dofs, &node_mass, g)),
    ];
    if damping > 0.0 {
        forces
            .push(Box::new(RodDamping { dofs: diagonal.iter().enumerate().map(|(k, &m)| (k, damping * m)).collect() }));
    }
    let mut fixed = vec![false; ndof];
    fixed[0..3].fill(true);
    fixed[ghost..ghost + 4].fill(true);
    // the centreline: nodes x₀ … x_N (no twists, no ghost node)
    let mut drawing = Drawing::particles(node_dofs);
    drawing.polylines.push((0..=n).collect());
    Model::new("strand", p.pairs(), y0, vec![0.0; ndof], Box::new(LumpedMass { diagonal }), forces, fixed, 3)
        .map(|m| m.with_drawing(drawing))
}

/// The straight rod `x_j = (j·Δl, 0, 0)`, `θ = 0` (layout of the module docs).
fn rod_straight_state(n: usize, dl: f64) -> Vec<f64> {
    let mut y0 = vec![0.0; ghost_offset(n) + 4];
    for j in 0..=n {
        y0[3 * j] = j as f64 * dl;
    }
    y0[ghost_offset(n)] = -dl;
    y0
}

/// The rod's natural shape, where its bending and twist energies vanish: the discrete helix of
/// constant material curvature and twist. The material frame `Fⱼ = [tʲ m₁ʲ m₂ʲ]` of edge `j`
/// is `Fⱼ = Fⱼ₋₁·Rot(b̂, φ)·Rot(e₀, m̄)` in body axes: parallel transport across vertex `j`
/// (a turn by `φ = 2·atan(κΔl/2)`, so `|(κb)ⱼ| = 2·tan(φ/2) = κΔl = |ω̄ⱼ|`, about the binormal
/// at `b̂ = (0, −sin(m̄/2), cos(m̄/2))` in the frame of edge `j−1`, which gives `ω̄ⱼʲ⁻¹` and, after
/// the twist, `ω̄ⱼʲ`), then the natural twist `m̄ = τ·Δl` about the tangent; at the clamp's
/// vertex 0 (Voronoi length `Δl/2`, [`rest_curvature`]) the turn and twist are halved. The ghost
/// edge is `F₋₁ = I` (`+x`, `m₁ = +y`); nodes `x_{j+1} = xⱼ + Δl·tʲ`; the twist angles are the
/// material frames' angles from the reference directors, accumulated as
/// `θⱼ = θⱼ₋₁ + m̄ − m_refⱼ` so that `mⱼ = θⱼ − θⱼ₋₁ + m_refⱼ = m̄` with no 2π jump
/// ([`crate::physics::forces::rod_elastic`]: Bergou et al. 2008, §4–5).
pub fn rod_rest_state(n: usize, dl: f64, kappa: f64, tau: f64) -> Vec<f64> {
    use crate::linalg::dual::V3;
    use crate::physics::forces::rod_elastic::transport;
    type R = [[f64; 3]; 3];
    let mul = |a: &R, b: &R| -> R {
        std::array::from_fn(|i| std::array::from_fn(|c| a[i][0] * b[0][c] + a[i][1] * b[1][c] + a[i][2] * b[2][c]))
    };
    // Rodrigues: rotation by `angle` about the unit `k`
    let rot = |k: [f64; 3], angle: f64| -> R {
        let (sn, cs) = angle.sin_cos();
        let kx = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
        std::array::from_fn(|i| {
            std::array::from_fn(|c| {
                let k2 = k[i] * k[c] - if i == c { 1.0 } else { 0.0 };
                (if i == c { 1.0 } else { 0.0 }) + sn * kx[i][c] + (1.0 - cs) * k2
            })
        })
    };
    let step = |i: usize| {
        let (voronoi, m_bar, _) = rest_curvature(i, dl, kappa, tau);
        let phi = 2.0 * (0.5 * kappa * voronoi).atan();
        let (hs, hc) = (0.5 * m_bar).sin_cos();
        (mul(&rot([0.0, -hs, hc], phi), &rot([1.0, 0.0, 0.0], m_bar)), m_bar)
    };
    let col = |f: &R, c: usize| V3([f[0][c], f[1][c], f[2][c]]);
    let tw = twist_offset(n);
    let mut y0 = rod_straight_state(n, dl);
    y0[..3 * (n + 1)].fill(0.0);
    let mut frame: R = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let (anchor_t, anchor_u) = (V3([1.0, 0.0, 0.0]), V3([0.0, 1.0, 0.0]));
    let mut x = V3([0.0; 3]);
    let (mut prev_t, mut prev_u) = (anchor_t, anchor_u);
    let mut theta = 0.0; // θ₋₁, the ghost edge's twist
    for j in 0..n {
        let (turn, m_bar) = step(j);
        frame = mul(&frame, &turn);
        let t = col(&frame, 0);
        x = x.add(&t.mul(dl));
        y0[3 * (j + 1)..3 * (j + 2)].copy_from_slice(&x.0);
        let u = transport(&anchor_u, &anchor_t, &t);
        // m_ref = ∠(P(t_{j−1} → t_j)·u^{j−1}, u^j) about t_j, as the rod force takes it (edge −1
        // is the ghost edge)
        let pu = transport(&prev_u, &prev_t, &t);
        let m_ref = pu.cross(&u).dot(&t).atan2(pu.dot(&u));
        theta += m_bar - m_ref;
        y0[tw + j] = theta;
        (prev_t, prev_u) = (t, u);
    }
    y0
}

/// The free end's position `[x, y, z]` of a strand state `y` (`None` for other models or a state
/// that does not fit the strand layout).
pub fn tip(model: &Model, y: &[f64]) -> Option<[f64; 3]> {
    if let Some(geom) = super::strand_super_helix::geometry_of(model) {
        return (y.len() == model.ndof())
            .then(|| crate::physics::super_helix::kinematics::tip(&geom, &y[..geom.ndof()]));
    }
    if model.name != "strand" || y.len() < 15 || (y.len() - 7) % 4 != 0 || y.len() != model.ndof() {
        return None;
    }
    let n = (y.len() - 7) / 4;
    Some([y[3 * n], y[3 * n + 1], y[3 * n + 2]])
}
