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
//! `definite` drops `k·s·Sₘₙ·I` (indefinite for every `s ≠ 0`; leaves the Gauss–Newton part
//! `k·gₘgₙᵀ`, not the exact Jacobian); [`DampingJacobian::BaraffWitkin`] drops the
//! non-symmetric last term.

use super::cloth_triangle::{add_block, node, push_element_pattern, scatter_force, write_element, ClothTriangle, DampingJacobian};
use super::Force;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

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

type M9 = SMatrix<f64, 9, 9>;
type V9 = SVector<f64, 9>;

impl BwShear {
    fn terms(&self, t: &ClothTriangle, y: &[f64], v: &[f64], want_jac: bool) -> (V9, M9, M9) {
        let (mut f, mut kx, mut kv) = (V9::zeros(), M9::zeros(), M9::zeros());
        let (wu, wv) = t.w(y);
        let (mut wud, mut wvd) = (Vector3::zeros(), Vector3::zeros());
        for m in 0..3 {
            let x = node(v, t.nodes[m]);
            wud += t.alpha[m] * x;
            wvd += t.beta[m] * x;
        }
        let s = wu.dot(&wv);
        let sd = wud.dot(&wv) + wu.dot(&wvd);
        let g: [Vector3<f64>; 3] = std::array::from_fn(|m| t.alpha[m] * wv + t.beta[m] * wu);
        let coef = t.area * (self.k * s + self.kd * sd);
        for (m, gm) in g.iter().enumerate() {
            f.fixed_rows_mut::<3>(3 * m).axpy(-coef, gm, 1.0);
        }
        if want_jac {
            let curvature = t.area * (if self.definite { 0.0 } else { self.k * s } + self.kd * sd);
            for a in 0..3 {
                for b in 0..3 {
                    let ggt = g[a] * g[b].transpose();
                    let sab = t.alpha[a] * t.beta[b] + t.beta[a] * t.alpha[b];
                    let mut mx = -t.area * self.k * ggt - curvature * sab * Matrix3::identity();
                    if self.damping_jacobian == DampingJacobian::Exact {
                        mx -= t.area * self.kd * g[a] * (t.alpha[b] * wvd + t.beta[b] * wud).transpose();
                    }
                    add_block(&mut kx, a, b, 1.0, &mx);
                    add_block(&mut kv, a, b, -t.area * self.kd, &ggt);
                }
            }
        }
        (f, kx, kv)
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
        for t in &self.triangles {
            let (fe, _, _) = self.terms(t, y, v, false);
            scatter_force(&t.nodes, &fe, f);
        }
    }

    fn jacobians(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        let mut k = 0;
        for t in &self.triangles {
            let (_, kx, kv) = self.terms(t, y, v, true);
            write_element(&kx, &mut dfdy[k..]);
            k += write_element(&kv, &mut dfdv[k..]);
        }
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
}
