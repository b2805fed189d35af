//! Bending and twisting of a discrete elastic rod (Bergou, Wardetzky, Robinson, Audoly, Grinspun,
//! *Discrete Elastic Rods*, SIGGRAPH 2008), one energy per interior vertex `i`:
//!
//! ```text
//! (κb)ᵢ = 2·tᵢ₋₁×tᵢ/(1 + tᵢ₋₁·tᵢ),   ωᵢʲ = ((κb)ᵢ·m₂ʲ, −(κb)ᵢ·m₁ʲ),  j ∈ {i−1, i}
//! E_bend = B/(2ℓ̄ᵢ) · ½·Σⱼ |ωᵢʲ − ω̄ᵢʲ|²,   E_twist = k_t/(2ℓ̄ᵢ)·(mᵢ − m̄ᵢ)²,   mᵢ = θᵢ − θᵢ₋₁ + m_refᵢ
//! ```
//! with `ℓ̄ᵢ` the rest Voronoi length, material frame `m₁ʲ = cos θⱼ·uʲ + sin θⱼ·vʲ`,
//! `m₂ʲ = tʲ×m₁ʲ`, `vʲ = tʲ×uʲ`.
//!
//! **Reference frame: time-parallel transport from a fixed anchor.** Each edge's reference
//! director is `uʲ = P(t̄ʲ → tʲ)·ūʲ`, the parallel transport (rotation about `t̄ʲ×tʲ`) of a
//! director `ūʲ` given at an anchor tangent `t̄ʲ` (the initial configuration). Bergou updates the
//! anchor every step; here it stays fixed, so `F(y)` is a pure function of the state and each
//! vertex energy depends on its 11 local unknowns only `(xᵢ₋₁, xᵢ, xᵢ₊₁, θᵢ₋₁, θᵢ)`: the Jacobian is
//! 11×11 blocks per vertex (banded), exact, symmetric. The reference twist
//! `m_refᵢ = ∠(P(tᵢ₋₁ → tᵢ)·uⁱ⁻¹, uⁱ)` (signed about `tᵢ`) keeps the energy independent of the
//! choice of reference frame; it is taken on the branch within `π` of [`RodVertex::ref_twist`]
//! (Bergou et al. update it incrementally for the same reason: with moving anchors the reference
//! twist accumulates, and an angle wrapped to `(−π, π]` would jump by `2π`, a kick of
//! `2π·k_t/ℓ̄` on the nearly massless twist). Limit: the transport is singular when an edge
//! points opposite to its anchor tangent (far from the rest shape).
//!
//! Gradient and Hessian come from second-order forward-mode differentiation ([`Dual2`]) of the
//! energy above (exact to round-off, checked against finite differences in `tests/jacobians.rs`).

use crate::linalg::dual::{Dual2, Scalar, V3};
use crate::model::force::Force;
use std::f64::consts::TAU;

/// Local unknowns of one vertex: `xᵢ₋₁, xᵢ, xᵢ₊₁` (9) then `θᵢ₋₁, θᵢ`.
pub const LOCAL: usize = 11;

/// The rest data of interior vertex `i` (between edges `i−1` and `i`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RodVertex {
    /// Indices of the `x` dofs of nodes `i−1, i, i+1`.
    pub nodes: [usize; 3],
    /// Indices of the twist angles `θᵢ₋₁, θᵢ`.
    pub twists: [usize; 2],
    /// Anchor tangents `t̄` of edges `i−1, i` (unit).
    pub anchor_tangent: [[f64; 3]; 2],
    /// Reference directors `ū` at the anchor (unit, ⊥ `t̄`).
    pub anchor_director: [[f64; 3]; 2],
    /// Natural material curvatures `ω̄ᵢʲ`, `j = i−1, i` (integrated: dimensionless).
    pub omega_bar: [[f64; 2]; 2],
    /// Natural integrated twist `m̄ᵢ` (rad).
    pub twist_bar: f64,
    /// Rest Voronoi length `ℓ̄ᵢ = (|ēᵢ₋₁| + |ēᵢ|)/2` (m).
    pub voronoi: f64,
    /// The branch of the reference twist: `m_refᵢ` is the angle within `π` of this value (rad).
    /// 0 for a new rod; moved anchors (time-parallel transport) carry the current, unwrapped
    /// `m_ref` here, so the reference twist may accumulate beyond `±π` without jumping by `2π`.
    pub ref_twist: f64,
}

/// Which energy of the vertex a force term holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RodTerm {
    /// Isotropic bending, `B = E·π·r⁴/4` (N·m²).
    Bend { stiffness: f64 },
    /// Twisting, `k_t = G·π·r⁴/2` (N·m²).
    Twist { stiffness: f64 },
}

/// Parallel transport of `w` from unit `a` to unit `b`: rotation about `a×b` taking `a` to `b`.
pub fn transport<T: Scalar>(w: &V3<T>, a: &V3<T>, b: &V3<T>) -> V3<T> {
    let c = a.dot(b);
    let k = a.cross(b);
    let s = k.dot(w).div(T::cst(1.0) + c);
    w.mul(c).add(&k.cross(w)).add(&k.mul(s))
}

/// Tangents, reference directors, material frames and twists of one vertex.
pub struct VertexGeometry<T> {
    pub tangent: [V3<T>; 2],
    pub m1: [V3<T>; 2],
    pub m2: [V3<T>; 2],
    /// Curvature binormal `(κb)ᵢ`.
    pub kb: V3<T>,
    /// Integrated twist `mᵢ = θᵢ − θᵢ₋₁ + m_refᵢ`.
    pub twist: T,
}

/// The geometry of vertex `v` from its local unknowns `q` (layout [`LOCAL`]).
pub fn geometry<T: Scalar>(q: &[T; LOCAL], v: &RodVertex) -> VertexGeometry<T> {
    let x = |k: usize| V3([q[3 * k], q[3 * k + 1], q[3 * k + 2]]);
    let t = [x(1).sub(&x(0)).unit(), x(2).sub(&x(1)).unit()];
    let mut u = [t[0]; 2];
    for j in 0..2 {
        u[j] = transport(&V3::cst(v.anchor_director[j]), &V3::cst(v.anchor_tangent[j]), &t[j]);
    }
    let p = transport(&u[0], &t[0], &t[1]);
    let raw = p.cross(&u[1]).dot(&t[1]).atan2(p.dot(&u[1]));
    let m_ref = raw - T::cst(TAU * ((raw.value() - v.ref_twist) / TAU).round());
    let mut m1 = u;
    let mut m2 = u;
    for j in 0..2 {
        let vj = t[j].cross(&u[j]);
        let (s, c) = (q[9 + j].sin(), q[9 + j].cos());
        m1[j] = u[j].mul(c).add(&vj.mul(s));
        m2[j] = vj.mul(c).sub(&u[j].mul(s));
    }
    let kb = t[0].cross(&t[1]).mul(T::cst(2.0).div(T::cst(1.0) + t[0].dot(&t[1])));
    VertexGeometry { tangent: t, m1, m2, kb, twist: q[10] - q[9] + m_ref }
}

/// The energy `term` of vertex `v` at local unknowns `q`.
pub fn vertex_energy<T: Scalar>(q: &[T; LOCAL], v: &RodVertex, term: RodTerm) -> T {
    let g = geometry(q, v);
    match term {
        RodTerm::Bend { stiffness } => {
            let mut sum = T::cst(0.0);
            for j in 0..2 {
                let w1 = g.kb.dot(&g.m2[j]) - T::cst(v.omega_bar[j][0]);
                let w2 = -g.kb.dot(&g.m1[j]) - T::cst(v.omega_bar[j][1]);
                sum = sum + w1 * w1 + w2 * w2;
            }
            sum.scale(0.25 * stiffness / v.voronoi)
        }
        RodTerm::Twist { stiffness } => {
            let d = g.twist - T::cst(v.twist_bar);
            (d * d).scale(0.5 * stiffness / v.voronoi)
        }
    }
}

/// Global dof index of local unknown `k` of vertex `v`.
fn dof(v: &RodVertex, k: usize) -> usize {
    if k < 9 {
        v.nodes[k / 3] + k % 3
    } else {
        v.twists[k - 9]
    }
}

/// Bending or twisting of a rod: one force term over all interior vertices.
#[derive(Debug, Clone, PartialEq)]
pub struct RodElastic {
    name: String,
    term: RodTerm,
    vertices: Vec<RodVertex>,
}

impl RodElastic {
    pub fn new(name: &str, term: RodTerm, vertices: Vec<RodVertex>) -> RodElastic {
        RodElastic { name: name.to_string(), term, vertices }
    }

    pub fn vertices(&self) -> &[RodVertex] {
        &self.vertices
    }

    fn local<T: Scalar>(v: &RodVertex, y: &[f64], lift: impl Fn(f64, usize) -> T) -> [T; LOCAL] {
        std::array::from_fn(|k| lift(y[dof(v, k)], k))
    }

    fn dual(&self, v: &RodVertex, y: &[f64]) -> Dual2<LOCAL> {
        let q = Self::local(v, y, Dual2::<LOCAL>::var);
        vertex_energy(&q, v, self.term)
    }
}

impl Force for RodElastic {
    fn name(&self) -> &str {
        &self.name
    }

    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, _dfdv: &mut Vec<(usize, usize)>) {
        for v in &self.vertices {
            for c in 0..LOCAL {
                for r in 0..LOCAL {
                    dfdy.push((dof(v, r), dof(v, c)));
                }
            }
        }
    }

    fn add_force(&self, y: &[f64], _v: &[f64], _t: f64, f: &mut [f64]) {
        for v in &self.vertices {
            let e = self.dual(v, y);
            for k in 0..LOCAL {
                f[dof(v, k)] -= e.g[k];
            }
        }
    }

    fn jacobians(&self, y: &[f64], _v: &[f64], _t: f64, dfdy: &mut [f64], _dfdv: &mut [f64]) {
        let mut slot = 0;
        for v in &self.vertices {
            let e = self.dual(v, y);
            for c in 0..LOCAL {
                for r in 0..LOCAL {
                    dfdy[slot] = -e.h[r][c];
                    slot += 1;
                }
            }
        }
    }

    fn potential(&self, y: &[f64]) -> Option<f64> {
        Some(self.vertices.iter().map(|v| vertex_energy(&Self::local(v, y, |x, _| x), v, self.term)).sum())
    }

    /// `∂F/∂y = −∇²E`, the Hessian of an energy.
    fn symmetric(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two collinear edges whose reference directors differ by `a` about the tangent.
    fn vertex(a: f64, ref_twist: f64) -> RodVertex {
        RodVertex {
            nodes: [0, 3, 6],
            twists: [9, 10],
            anchor_tangent: [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
            anchor_director: [[0.0, 1.0, 0.0], [0.0, a.cos(), a.sin()]],
            omega_bar: [[0.0; 2]; 2],
            twist_bar: 0.0,
            voronoi: 0.02,
            ref_twist,
        }
    }

    #[test]
    fn the_reference_twist_stays_on_the_branch_of_its_last_value() {
        let q = [0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.04, 0.0, 0.0, 0.0, 0.0];
        // a new rod (branch 0): the angle in (−π, π]
        assert!((geometry(&q, &vertex(3.1, 0.0)).twist - 3.1).abs() < 1e-12);
        assert!((geometry(&q, &vertex(-3.1, 0.0)).twist + 3.1).abs() < 1e-12);
        // carried past π: −3.1 is read as 2π − 3.1 (no 2π jump of the twist energy)
        assert!((geometry(&q, &vertex(-3.1, 3.0)).twist - (TAU - 3.1)).abs() < 1e-12);
        assert!((geometry(&q, &vertex(3.1, 3.0)).twist - 3.1).abs() < 1e-12);
        // several turns accumulated
        assert!((geometry(&q, &vertex(0.2, 2.0 * TAU + 0.1)).twist - (2.0 * TAU + 0.2)).abs() < 1e-12);
    }
}
