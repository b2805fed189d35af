//! Bending and twisting of discrete elastic rods in one force term: the same per-vertex energies
//! as two `RodElastic` terms (`RodTerm::Bend` + `RodTerm::Twist`, Bergou et al. 2008), evaluated
//! together, with the closed-form gradient and Hessian of [`super::rod_analytic`] (the dual-number
//! energy [`bend_twist_energy`] stays as the tests' reference: equal to round-off).
//!
//! `E_i = B/(4ℓ̄ᵢ)·Σⱼ|ωᵢʲ − ω̄ᵢʲ|² + k_t/(2ℓ̄ᵢ)·(mᵢ − m̄ᵢ)²`, `F = −∇E`, `∂F/∂y = −∇²E` (11×11 per vertex).
//! Checked against the two separate (dual-number) terms to round-off (tests below).
//!
//! **Projected Hessian ([`RodHessian::Projected`]).** Away from the natural shape the vertex
//! Hessian is indefinite: a straight or draped edge pair with natural curvature `ω̄ ≠ 0` is a
//! saddle (the mixed `∂²E/∂θ∂x = −B/(2ℓ̄)·ω̄·∂(Jω)/∂x` couples the light twist to the nodes while
//! `∂²E/∂θ² = k_t/ℓ̄` is small). With `M − h²·∂F/∂y` then indefinite, a linearised implicit step
//! amplifies the unstable directions: curly guides (κℓ̄ = 1) exploded from the draped start at
//! every step size tried. The projected variant clamps each vertex's 11×11 Hessian to its
//! positive semi-definite part (`H = QΛQᵀ → Q·max(Λ, 0)·Qᵀ`, Teran et al. 2005's per-element
//! definiteness fix) so every step matrix is SPD; the force and the energy are unchanged, only
//! the Jacobian is no longer exact where the energy is not convex. Cheaper definite variants:
//! [`RodHessian::GaussNewton`] and [`RodHessian::FrameProjected`] (see [`super::rod_analytic::Second`]).

use super::rod_analytic::{bend_twist_derivatives, Second};
use super::rod_elastic::{geometry, transport, RodVertex, LOCAL};
use crate::linalg::dual::Scalar;
use crate::linalg::dual::V3;
use crate::model::force::Force;
use std::sync::{Arc, RwLock};

/// Bend + twist energy of vertex `v` at local unknowns `q`.
pub fn bend_twist_energy<T: Scalar>(q: &[T; LOCAL], v: &RodVertex, bend: f64, twist: f64) -> T {
    let g = geometry(q, v);
    let mut sum = T::cst(0.0);
    for j in 0..2 {
        let w1 = g.kb.dot(&g.m2[j]) - T::cst(v.omega_bar[j][0]);
        let w2 = -g.kb.dot(&g.m1[j]) - T::cst(v.omega_bar[j][1]);
        sum = sum + w1 * w1 + w2 * w2;
    }
    let d = g.twist - T::cst(v.twist_bar);
    sum.scale(0.25 * bend / v.voronoi) + (d * d).scale(0.5 * twist / v.voronoi)
}

fn dof(v: &RodVertex, k: usize) -> usize {
    if k < 9 {
        v.nodes[k / 3] + k % 3
    } else {
        v.twists[k - 9]
    }
}

/// Bending (`B`, N·m²) and twisting (`k_t`, N·m²) of rods over all their interior vertices.
///
/// **Moving anchors (time-parallel transport, Bergou et al. 2008 §5).** [`RodBendTwist::update_anchors`]
/// (called once per step, outside the solve) moves every edge's anchor to its current tangent,
/// carrying the reference director along by parallel transport. At that state the reference
/// frames, and so the energy, are unchanged (its gradient at fixed twist angles is not: the frames
/// vary differently with the nodes); within a step the
/// transport is from the start-of-step tangent, so it never meets the singular half-turn that a
/// fixed anchor hits when a curly strand's edges swing round. Clones share the anchors.
#[derive(Debug, Clone)]
pub struct RodBendTwist {
    pub bend: f64,
    pub twist: f64,
    /// Which Hessian [`Force::jacobians`] returns.
    pub hessian: RodHessian,
    vertices: Arc<RwLock<Vec<RodVertex>>>,
}

/// The Jacobian of the bend–twist force: exact `−∇²E`, or minus the per-vertex PSD projection of `∇²E`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RodHessian {
    Exact,
    Projected,
    /// The Gauss–Newton part of the Hessian ([`Second::GaussNewton`]): PSD without an eigen-decomposition.
    GaussNewton,
    /// PSD in the material-frame coordinates ([`Second::FrameProjected`]): a 6×6 eigen-decomposition.
    FrameProjected,
}

/// Replace the symmetric `h` by its positive semi-definite part (negative eigenvalues set to 0).
pub fn project_psd(h: &mut [[f64; LOCAL]; LOCAL]) {
    let m = nalgebra::SMatrix::<f64, LOCAL, LOCAL>::from_fn(|r, c| 0.5 * (h[r][c] + h[c][r]));
    let mut eig = nalgebra::SymmetricEigen::new(m);
    if eig.eigenvalues.iter().all(|&l| l >= 0.0) {
        return;
    }
    eig.eigenvalues.iter_mut().for_each(|l| *l = l.max(0.0));
    let p = eig.recompose();
    for (r, row) in h.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = p[(r, c)];
        }
    }
}

fn unit3(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

impl RodBendTwist {
    pub fn new(bend: f64, twist: f64, vertices: Vec<RodVertex>) -> RodBendTwist {
        RodBendTwist { bend, twist, hessian: RodHessian::Exact, vertices: Arc::new(RwLock::new(vertices)) }
    }

    /// The same force with Jacobian `hessian`.
    pub fn with_hessian(mut self, hessian: RodHessian) -> RodBendTwist {
        self.hessian = hessian;
        self
    }

    /// Anchor tangent and reference director of edge `slot` (0: `i−1`, 1: `i`) of vertex `vertex`.
    pub fn edge_anchor(&self, vertex: usize, slot: usize) -> ([f64; 3], [f64; 3]) {
        let v = self.vertices.read().expect("not poisoned");
        (v[vertex].anchor_tangent[slot], v[vertex].anchor_director[slot])
    }

    /// Move every anchor to the current tangents of `y` (parallel transport of the directors).
    pub fn update_anchors(&self, y: &[f64]) {
        let mut verts = self.vertices.write().expect("not poisoned");
        for v in verts.iter_mut() {
            for j in 0..2 {
                let (a, b) = (v.nodes[j], v.nodes[j + 1]);
                let t = unit3([y[b] - y[a], y[b + 1] - y[a + 1], y[b + 2] - y[a + 2]]);
                let u = transport(&V3(v.anchor_director[j]), &V3(v.anchor_tangent[j]), &V3(t)).0;
                let d = u[0] * t[0] + u[1] * t[1] + u[2] * t[2];
                v.anchor_director[j] = unit3([u[0] - d * t[0], u[1] - d * t[1], u[2] - d * t[2]]);
                v.anchor_tangent[j] = t;
            }
            // the frames at y are unchanged by the move; carry the reference twist's branch
            let q: [f64; LOCAL] = std::array::from_fn(|k| y[dof(v, k)]);
            let g = geometry(&q, v);
            v.ref_twist = g.twist - q[10] + q[9];
        }
    }
}

impl RodBendTwist {
    /// The Jacobian values (and the force into `f` when given) from the closed-form derivatives.
    fn evaluate(&self, y: &[f64], mut f: Option<&mut [f64]>, dfdy: &mut [f64]) {
        let (mut g, mut h) = ([0.0; LOCAL], [[0.0; LOCAL]; LOCAL]);
        let mut slot = 0;
        for v in self.vertices.read().expect("not poisoned").iter() {
            let q: [f64; LOCAL] = std::array::from_fn(|k| y[dof(v, k)]);
            let second = match self.hessian {
                RodHessian::GaussNewton => Second::GaussNewton,
                RodHessian::FrameProjected => Second::FrameProjected,
                _ => Second::Exact,
            };
            bend_twist_derivatives(&q, v, self.bend, self.twist, second, &mut g, &mut h);
            if let Some(f) = f.as_deref_mut() {
                for k in 0..LOCAL {
                    f[dof(v, k)] -= g[k];
                }
            }
            if self.hessian == RodHessian::Projected {
                project_psd(&mut h);
            }
            for c in 0..LOCAL {
                for r in 0..LOCAL {
                    dfdy[slot] = -h[r][c];
                    slot += 1;
                }
            }
        }
    }
}

impl Force for RodBendTwist {
    fn name(&self) -> &str {
        "rod bending and twist"
    }

    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, _dfdv: &mut Vec<(usize, usize)>) {
        for v in self.vertices.read().expect("not poisoned").iter() {
            for c in 0..LOCAL {
                for r in 0..LOCAL {
                    dfdy.push((dof(v, r), dof(v, c)));
                }
            }
        }
    }

    fn add_force(&self, y: &[f64], _v: &[f64], _t: f64, f: &mut [f64]) {
        let (mut g, mut h) = ([0.0; LOCAL], [[0.0; LOCAL]; LOCAL]);
        for v in self.vertices.read().expect("not poisoned").iter() {
            let q: [f64; LOCAL] = std::array::from_fn(|k| y[dof(v, k)]);
            bend_twist_derivatives(&q, v, self.bend, self.twist, Second::Skip, &mut g, &mut h);
            for k in 0..LOCAL {
                f[dof(v, k)] -= g[k];
            }
        }
    }

    fn jacobians(&self, y: &[f64], _v: &[f64], _t: f64, dfdy: &mut [f64], _dfdv: &mut [f64]) {
        self.evaluate(y, None, dfdy);
    }

    fn add_force_and_jacobians(
        &self,
        y: &[f64],
        _v: &[f64],
        _t: f64,
        f: &mut [f64],
        dfdy: &mut [f64],
        _dfdv: &mut [f64],
    ) {
        self.evaluate(y, Some(f), dfdy);
    }

    fn potential(&self, y: &[f64]) -> Option<f64> {
        Some(
            self.vertices
                .read()
                .expect("not poisoned")
                .iter()
                .map(|v| {
                    let q: [f64; LOCAL] = std::array::from_fn(|k| y[dof(v, k)]);
                    bend_twist_energy(&q, v, self.bend, self.twist)
                })
                .sum(),
        )
    }

    /// `∂F/∂y = −∇²E` or a symmetric (projected, Gauss–Newton) part of it.
    fn symmetric(&self) -> bool {
        true
    }

    /// The definite Hessians are PSD per vertex (so `−∂F/∂y` is), and exact only where the
    /// energy is convex or at the natural shape: no entry is marked exact.
    fn jacobian_exactness(&self) -> crate::model::force::JacobianExactness {
        let (reason, exact_where) = match self.hessian {
            RodHessian::Exact => return crate::model::force::JacobianExactness::exact(),
            RodHessian::Projected => (
                "rod_hessian=projected: each vertex's 11×11 Hessian clamped to its PSD part",
                "vertices whose Hessian is PSD (not marked)",
            ),
            RodHessian::GaussNewton => (
                "rod_hessian=gauss-newton: each vertex's Gauss–Newton part Jᵀ·(E_κκ·Σ∇κ∇κᵀ + E_mm·∇m∇mᵀ)·J",
                "the natural shape (not marked)",
            ),
            RodHessian::FrameProjected => (
                "rod_hessian=frame-projected: each vertex's Hessian PSD in the material-frame coordinates",
                "the natural shape (not marked)",
            ),
        };
        crate::model::force::JacobianExactness {
            dfdy: crate::model::force::Inexact::exactness(reason, true, exact_where),
            dfdv: crate::model::force::Exactness::Exact,
        }
    }

    fn exact_slots(&self, _y: &[f64], _v: &[f64], _t: f64, dfdy: &mut [bool], _dfdv: &mut [bool]) {
        dfdy.fill(false);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::dual::Dual2;
    use crate::physics::forces::rod_elastic::{RodElastic, RodTerm};
    use crate::physics::hair::guide::{RodMaterial, RodParts};
    use crate::physics::models;

    #[test]
    fn equals_the_separate_bend_and_twist_terms() {
        // a curly guide through a bent polyline, then perturbed
        let p =
            [("elements", "5"), ("curvature", "30"), ("torsion", "12")].map(|(k, v)| (k.to_string(), v.to_string()));
        let params = crate::model::params::Params::resolve("strand", &models::strand::SPECS, &p).unwrap();
        let c = models::strand::constants(&params).unwrap();
        let mat = RodMaterial { c, radius: 5e-5, rho: 1300.0, g: 9.81, damping: 0.0, kappa: 30.0, tau: 12.0 };
        let nodes: Vec<[f64; 3]> = (0..=5)
            .map(|j| {
                let a = 0.3 * j as f64;
                [c.dl * j as f64 * a.cos(), c.dl * j as f64 * a.sin(), 0.001 * j as f64]
            })
            .collect();
        let mut parts = RodParts::default();
        parts.append(&nodes, &mat, true);
        let mut y = parts.y0.clone();
        for (i, x) in y.iter_mut().enumerate() {
            *x += 0.004 * ((i as f64 * 1.7).sin() + 0.3 * (i as f64 * 0.3).cos());
        }
        let v = vec![0.0; y.len()];
        let verts = parts.vertices.clone();
        let both = RodBendTwist::new(c.bend, c.twist, verts.clone());
        let (b2, t2) = (
            RodElastic::new("b", RodTerm::Bend { stiffness: c.bend }, verts.clone()),
            RodElastic::new("t", RodTerm::Twist { stiffness: c.twist }, verts),
        );
        let n = y.len();
        let (mut f1, mut f2) = (vec![0.0; n], vec![0.0; n]);
        both.add_force(&y, &v, 0.0, &mut f1);
        b2.add_force(&y, &v, 0.0, &mut f2);
        t2.add_force(&y, &v, 0.0, &mut f2);
        let scale = f2.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        assert!(scale > 0.0);
        for i in 0..n {
            assert!((f1[i] - f2[i]).abs() <= 1e-12 * scale, "{i}: {} {}", f1[i], f2[i]);
        }
        let (mut p1, mut p2) = (Vec::new(), Vec::new());
        both.jacobian_pattern(&mut p1, &mut Vec::new());
        b2.jacobian_pattern(&mut p2, &mut Vec::new());
        assert_eq!(p1, p2);
        let (mut j1, mut jb, mut jt) = (vec![0.0; p1.len()], vec![0.0; p1.len()], vec![0.0; p1.len()]);
        both.jacobians(&y, &v, 0.0, &mut j1, &mut []);
        b2.jacobians(&y, &v, 0.0, &mut jb, &mut []);
        t2.jacobians(&y, &v, 0.0, &mut jt, &mut []);
        let js = jb.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        for k in 0..j1.len() {
            assert!((j1[k] - jb[k] - jt[k]).abs() <= 1e-12 * js);
        }
        let u = both.potential(&y).unwrap();
        let u2 = b2.potential(&y).unwrap() + t2.potential(&y).unwrap();
        assert!((u - u2).abs() <= 1e-12 * u2.abs());
        // moving the anchors to the current tangents leaves the energy unchanged (the reference
        // frames at this state are the same; how they vary with x, hence ∂E/∂x at fixed θ, is not),
        // and the Jacobians stay exact
        both.update_anchors(&y);
        assert!((both.potential(&y).unwrap() - u).abs() <= 1e-9 * u.abs());
        let rep = crate::analysis::verify::check_force(
            &both,
            n,
            &y,
            &v,
            0.0,
            &crate::analysis::verify::JacobianCheckOptions::default(),
        );
        assert!(rep.pass, "{rep:#?}");
    }

    #[test]
    fn projected_hessian_is_positive_semidefinite_and_keeps_a_convex_vertex_exact() {
        // a curly vertex bent the wrong way: its exact Hessian is indefinite
        let v = RodVertex {
            nodes: [0, 3, 6],
            twists: [9, 10],
            anchor_tangent: [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
            anchor_director: [[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            omega_bar: [[1.0, 0.2], [1.0, -0.2]],
            twist_bar: 0.4,
            voronoi: 0.02,
            ref_twist: 0.0,
        };
        let q = [0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.04, 0.001, 0.0, 0.0, 0.1];
        let qd: [Dual2<LOCAL>; LOCAL] = std::array::from_fn(|k| Dual2::var(q[k], k));
        let h = bend_twist_energy(&qd, &v, 2.4e-7, 1.6e-7).h;
        let eig = |h: &[[f64; LOCAL]; LOCAL]| {
            nalgebra::SymmetricEigen::new(nalgebra::SMatrix::<f64, LOCAL, LOCAL>::from_fn(|r, c| h[r][c])).eigenvalues
        };
        let scale = eig(&h).iter().fold(0.0f64, |a, l| a.max(l.abs()));
        assert!(eig(&h).min() < -1e-3 * scale, "the test vertex must be a saddle: {:?}", eig(&h));
        let mut p = h;
        project_psd(&mut p);
        // eigenvalues of the projection: ≥ 0 up to the round-off of one recomposition
        assert!(eig(&p).min() > -1e-12 * scale, "{:?}", eig(&p));
        // the positive part is kept: H − P is negative semi-definite
        let d: [[f64; LOCAL]; LOCAL] = std::array::from_fn(|r| std::array::from_fn(|c| h[r][c] - p[r][c]));
        assert!(eig(&d).max() < 1e-12 * scale);
        // a convex vertex (its own Hessian plus a large multiple of the identity) is left bit for bit
        let mut convex: [[f64; LOCAL]; LOCAL] =
            std::array::from_fn(|r| std::array::from_fn(|c| p[r][c] + if r == c { scale } else { 0.0 }));
        let before = convex;
        project_psd(&mut convex);
        assert_eq!(before, convex);
    }
}
