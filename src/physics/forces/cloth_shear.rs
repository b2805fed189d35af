//! Baraff–Witkin shear: energy per unit rest area, with condition-based damping.
//!
//! Per triangle (rest area `A`), `s = w_u·w_v`, `ṡ = ẇ_u·w_v + w_u·ẇ_v`, `gₘ = αₘ·w_v + βₘ·w_u`
//! (`= ∂s/∂xₘ`), `Sₘₙ = αₘβₙ + βₘαₙ` (`∂gₘ/∂xₙ = Sₘₙ·I`):
//!
//! ```text
//! U = ½·k·A·s² ,   Fₘ = −A·(k·s + k_d·ṡ)·gₘ
//! ∂Fₘ/∂xₙ = −A·[k·gₘgₙᵀ + (k·s + k_d·ṡ)·Sₘₙ·I + k_d·gₘ·(αₙ·ẇ_v + βₙ·ẇ_u)ᵀ]
//! ∂Fₘ/∂ẋₙ = −A·k_d·gₘgₙᵀ
//! ```
//! Baraff & Witkin 1998 §4.2 with `C = √A·s`, damping `d = −k_d·(∂C/∂x)·Ċ` (§5). Options:
//! `definite` drops `(k·s + k_d·ṡ)·Sₘₙ·I` (`S` is indefinite, so this term is for every
//! `k·s + k_d·ṡ ≠ 0`; leaves the Gauss–Newton part `k·gₘgₙᵀ`, not the exact Jacobian);
//! [`DampingJacobian::BaraffWitkin`] drops the non-symmetric last term, so with both the
//! stiffness `−∂F/∂x` is positive semi-definite.

use super::cloth_triangle::{combine, mix, node, push_element_pattern, BlockSink, ClothTriangle, DampingJacobian};
use crate::model::force::{Exactness, Force, Inexact, JacobianExactness};
use nalgebra::Vector3;

/// Shear (`w_u·w_v = 0` at rest) of a set of triangles.
#[derive(Debug, Clone, PartialEq)]
pub struct BwShear {
    pub triangles: Vec<ClothTriangle>,
    /// Stiffness `k` (N/m).
    pub k: f64,
    /// Damping `k_d` (N·s/m).
    pub kd: f64,
    /// Drop the indefinite part of the stiffness.
    pub definite: bool,
    pub damping_jacobian: DampingJacobian,
}

impl BwShear {
    /// Whether a triangle's blocks differ from the exact ones: `definite` with
    /// `k·s + k_d·ṡ ≠ 0` (beyond `1e-9·k·|w_u||w_v|`, where the dropped term is far below any
    /// check's tolerance), or Baraff–Witkin damping with `ẇ_u` or `ẇ_v ≠ 0`.
    fn triangle_inexact(&self, t: &ClothTriangle, y: &[f64], v: &[f64]) -> bool {
        let (mut wu, mut wv, mut wud, mut wvd) =
            (Vector3::zeros(), Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        for m in 0..3 {
            let (x, xd) = (node(y, t.nodes[m]), node(v, t.nodes[m]));
            wu += t.alpha[m] * x;
            wv += t.beta[m] * x;
            wud += t.alpha[m] * xd;
            wvd += t.beta[m] * xd;
        }
        let coef = self.k * wu.dot(&wv) + self.kd * (wud.dot(&wv) + wu.dot(&wvd));
        let dropped_curvature = self.definite && coef.abs() > 1e-9 * self.k * wu.norm() * wv.norm();
        let dropped_damping = self.kd != 0.0
            && self.damping_jacobian == DampingJacobian::BaraffWitkin
            && (wud.norm() > 0.0 || wvd.norm() > 0.0);
        dropped_curvature || dropped_damping
    }

    /// Force (if `f` is given) and Jacobian blocks (into `sink`) of every triangle, one pass.
    fn eval(&self, y: &[f64], v: &[f64], mut f: Option<&mut [f64]>, mut sink: BlockSink<'_, '_>) {
        for (e, t) in self.triangles.iter().enumerate() {
            let (mut wu, mut wv, mut wud, mut wvd) =
                (Vector3::zeros(), Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
            for m in 0..3 {
                let (x, xd) = (node(y, t.nodes[m]), node(v, t.nodes[m]));
                wu += t.alpha[m] * x;
                wv += t.beta[m] * x;
                wud += t.alpha[m] * xd;
                wvd += t.beta[m] * xd;
            }
            let s = wu.dot(&wv);
            let sd = wud.dot(&wv) + wu.dot(&wvd);
            let g: [Vector3<f64>; 3] = std::array::from_fn(|m| t.alpha[m] * wv + t.beta[m] * wu);
            if let Some(f) = f.as_deref_mut() {
                let coef = t.area * (self.k * s + self.kd * sd);
                for (gm, &p) in g.iter().zip(&t.nodes) {
                    let o = &mut f[p..p + 3];
                    o[0] -= coef * gm.x;
                    o[1] -= coef * gm.y;
                    o[2] -= coef * gm.z;
                }
            }
            if !sink.wants_blocks() {
                continue;
            }
            let curvature = if self.definite { 0.0 } else { t.area * (self.k * s + self.kd * sd) };
            let (ak, akd) = (t.area * self.k, t.area * self.kd);
            let exact = self.damping_jacobian == DampingJacobian::Exact;
            // ∂ṡ/∂xₙ = αₙ·ẇ_v + βₙ·ẇ_u (the exact damping term's right factor)
            let h: [Vector3<f64>; 3] = std::array::from_fn(|n| t.alpha[n] * wvd + t.beta[n] * wud);
            let (al, be) = (&t.alpha, &t.beta);
            // blocks gₐ·(c_g·g_b + c_h·h_b)ᵀ + c_i·Sₐ_b·I
            sink.element_mixed::<3, _>(
                e,
                &t.nodes,
                |sy, sv| {
                    (
                        mix(sy, -ak, sv, -akd),
                        if exact { mix(sy, -akd, 0.0, 0.0) } else { 0.0 },
                        mix(sy, -curvature, 0.0, 0.0),
                    )
                },
                |&(cg, ch, ci), a, b| {
                    let mut m = g[a] * (cg * g[b] + ch * h[b]).transpose();
                    let d = ci * (al[a] * be[b] + be[a] * al[b]);
                    m[(0, 0)] += d;
                    m[(1, 1)] += d;
                    m[(2, 2)] += d;
                    Some(m)
                },
            );
            // product: gₐ·Σ_b (−k·g_b·xy_b − k_d·g_b·xv_b − k_d·h_b·xy_b) − c·(αₐ·Σβ_b·xy_b + βₐ·Σα_b·xy_b)
            sink.product::<3>(&t.nodes, |xy, xv| {
                let dot =
                    |u: &[Vector3<f64>; 3], x: &[Vector3<f64>; 3]| u[0].dot(&x[0]) + u[1].dot(&x[1]) + u[2].dot(&x[2]);
                let mut p = -ak * dot(&g, xy) - akd * dot(&g, xv);
                if exact {
                    p -= akd * dot(&h, xy);
                }
                let (sa, sb) = (combine(al, xy), combine(be, xy));
                std::array::from_fn(|a| p * g[a] - curvature * (al[a] * sb + be[a] * sa))
            });
        }
    }
}

impl Force for BwShear {
    fn name(&self) -> &str {
        "cloth shear"
    }

    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        for t in &self.triangles {
            push_element_pattern(&t.nodes, dfdy, dfdv);
        }
    }

    fn add_force(&self, y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        self.eval(y, v, Some(f), BlockSink::None);
    }

    fn jacobians(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        self.eval(y, v, None, BlockSink::Triplets(dfdy, dfdv));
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
        self.eval(y, v, Some(f), BlockSink::Triplets(dfdy, dfdv));
    }

    fn add_force_and_system(
        &self,
        y: &[f64],
        v: &[f64],
        _t: f64,
        f: Option<&mut [f64]>,
        part: &mut crate::model::assembly::SystemPart<'_>,
    ) -> bool {
        self.eval(y, v, f, BlockSink::System { part, symmetric: self.symmetric() });
        true
    }

    fn add_jacobian_product(
        &self,
        dfdy: crate::linalg::sparse::TripletsRef<'_>,
        dfdv: crate::linalg::sparse::TripletsRef<'_>,
        s: f64,
        xy: &[f64],
        xv: &[f64],
        out: &mut [f64],
    ) {
        super::cloth_triangle::add_element_products::<3>(
            self.triangles.iter().map(|t| t.nodes),
            dfdy.values,
            dfdv.values,
            s,
            xy,
            xv,
            out,
        );
    }

    fn potential(&self, y: &[f64]) -> Option<f64> {
        Some(
            self.triangles
                .iter()
                .map(|t| {
                    let (wu, wv) = t.w(y);
                    0.5 * self.k * t.area * wu.dot(&wv).powi(2)
                })
                .sum(),
        )
    }

    fn symmetric(&self) -> bool {
        self.kd == 0.0 || self.damping_jacobian == DampingJacobian::BaraffWitkin
    }

    /// `∂F/∂y` is inexact with `definite` (the curvature term dropped) or with Baraff–Witkin
    /// damping (the non-symmetric term dropped); `−∂F/∂y = A·k·gₘgₙᵀ` (symmetric PSD) when both
    /// hold (or `definite` without damping).
    fn jacobian_exactness(&self) -> JacobianExactness {
        let bw = self.kd != 0.0 && self.damping_jacobian == DampingJacobian::BaraffWitkin;
        let dfdy = match (self.definite, bw) {
            (false, false) => Exactness::Exact,
            (true, false) => Inexact::exactness(
                "definite: the indefinite term −A·(k·s + k_d·ṡ)·Sₘₙ·I dropped (the Gauss–Newton part −A·k·gₘgₙᵀ and the damping terms kept)",
                self.kd == 0.0,
                "triangles with k·s + k_d·ṡ = 0 (unsheared, not shearing)",
            ),
            (false, true) => Inexact::exactness(
                "damping_jacobian=bw: the non-symmetric damping term −A·k_d·gₘ·(αₙẇ_v + βₙẇ_u)ᵀ dropped (Baraff & Witkin 1998 §5)",
                false,
                "triangles at rest (ẇ_u = ẇ_v = 0)",
            ),
            (true, true) => Inexact::exactness(
                "definite, damping_jacobian=bw: −A·(k·s + k_d·ṡ)·Sₘₙ·I and the damping term −A·k_d·gₘ·(αₙẇ_v + βₙẇ_u)ᵀ dropped",
                true,
                "unsheared triangles at rest (s = 0, ẇ_u = ẇ_v = 0)",
            ),
        };
        JacobianExactness { dfdy, dfdv: Exactness::Exact }
    }

    fn exact_slots(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [bool], _dfdv: &mut [bool]) {
        for (e, t) in self.triangles.iter().enumerate() {
            if self.triangle_inexact(t, y, v) {
                dfdy[81 * e..81 * (e + 1)].fill(false);
            }
        }
    }
}
