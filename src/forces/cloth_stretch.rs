//! Baraff–Witkin stretch: energy per unit rest area, with condition-based damping.
//!
//! Per triangle (rest area `A`), for each of `w = w_u` (coefficients `cₘ = αₘ`) and `w = w_v`
//! (`cₘ = βₘ`), `ℓ = |w|`, `ŵ = w/ℓ`, `P = I − ŵŵᵀ`, `ẇ = Σ cₘ·ẋₘ`:
//!
//! ```text
//! U = ½·k·A·(ℓ − 1)² ,   Fₘ = −cₘ·A·[k·(ℓ − 1) + k_d·(ŵ·ẇ)]·ŵ
//! ∂Fₘ/∂xₙ = −cₘcₙ·A·[k·(ŵŵᵀ + (1 − 1/ℓ)·P) + k_d·((ŵ·ẇ)·P + ŵ·ẇᵀP)/ℓ]
//! ∂Fₘ/∂ẋₙ = −cₘcₙ·A·k_d·ŵŵᵀ
//! ```
//! This is Baraff & Witkin 1998 §4.2 with `C = √A·(ℓ − 1)` (so `½·k·C²` is the contract's energy)
//! and damping `d = −k_d·(∂C/∂x)·Ċ` (§5). Options: `definite` replaces `1 − 1/ℓ` by
//! `max(0, 1 − 1/ℓ)` (the only indefinite part, negative under compression; not the exact
//! Jacobian then); [`DampingJacobian::BaraffWitkin`] drops the non-symmetric `ŵ·ẇᵀP/ℓ` term.

use super::cloth_triangle::{add_block, node, push_element_pattern, scatter_force, write_element, ClothTriangle, DampingJacobian};
use super::Force;
use nalgebra::{Matrix3, SMatrix, SVector};

/// Stretch (`|w_u| = |w_v| = 1` at rest) of a set of triangles.
#[derive(Debug, Clone, PartialEq)]
pub struct BwStretch {
    pub triangles: Vec<ClothTriangle>,
    /// Stiffness `k` (N/m: energy per unit rest area per unit strain²).
    pub k: f64,
    /// Damping `k_d` (N·s/m).
    pub kd: f64,
    /// Clamp the indefinite part of the stiffness.
    pub definite: bool,
    pub damping_jacobian: DampingJacobian,
}

type M9 = SMatrix<f64, 9, 9>;
type V9 = SVector<f64, 9>;

impl BwStretch {
    /// Element force and Jacobians of triangle `t`.
    fn terms(&self, t: &ClothTriangle, y: &[f64], v: &[f64], want_jac: bool) -> (V9, M9, M9) {
        let (mut f, mut kx, mut kv) = (V9::zeros(), M9::zeros(), M9::zeros());
        for c in [&t.alpha, &t.beta] {
            let mut w = nalgebra::Vector3::zeros();
            let mut wd = nalgebra::Vector3::zeros();
            for (&cm, &i) in c.iter().zip(&t.nodes) {
                w += cm * node(y, i);
                wd += cm * node(v, i);
            }
            let l = w.norm();
            if l <= f64::MIN_POSITIVE {
                continue; // direction undefined: no force
            }
            let n = w / l;
            let rate = n.dot(&wd);
            let fw = -t.area * (self.k * (l - 1.0) + self.kd * rate) * n;
            for (m, &cm) in c.iter().enumerate() {
                f.fixed_rows_mut::<3>(3 * m).axpy(cm, &fw, 1.0);
            }
            if !want_jac {
                continue;
            }
            let nn = n * n.transpose();
            let p = Matrix3::identity() - nn;
            let mut gamma = 1.0 - 1.0 / l;
            if self.definite {
                gamma = gamma.max(0.0);
            }
            let mut mx = -t.area * (self.k * (nn + gamma * p) + (self.kd * rate / l) * p);
            if self.damping_jacobian == DampingJacobian::Exact {
                mx -= (t.area * self.kd / l) * n * (wd.transpose() * p);
            }
            let mv = -t.area * self.kd * nn;
            for a in 0..3 {
                for b in 0..3 {
                    add_block(&mut kx, a, b, c[a] * c[b], &mx);
                    add_block(&mut kv, a, b, c[a] * c[b], &mv);
                }
            }
        }
        (f, kx, kv)
    }
}

impl Force for BwStretch {
    fn name(&self) -> &str {
        "cloth stretch"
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
                    0.5 * self.k * t.area * ((wu.norm() - 1.0).powi(2) + (wv.norm() - 1.0).powi(2))
                })
                .sum(),
        )
    }

    fn symmetric(&self) -> bool {
        self.kd == 0.0 || self.damping_jacobian == DampingJacobian::BaraffWitkin
    }
}
