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
//! and damping `d = −k_d·(∂C/∂x)·Ċ` (§5). Options: `definite` clamps the coefficient of `P`,
//! `k·(1 − 1/ℓ) + k_d·(ŵ·ẇ)/ℓ`, at 0 (the only indefinite part: negative under compression,
//! and while a condition shrinks fast, `ŵ·ẇ < −k·(ℓ − 1)/k_d`; not the exact Jacobian then);
//! [`DampingJacobian::BaraffWitkin`] drops the non-symmetric `ŵ·ẇᵀP/ℓ` term, so with both the
//! stiffness `−∂F/∂x` is positive semi-definite.

use super::cloth_triangle::{
    combine, mix3, node, push_element_pattern, scatter_scaled, BlockSink, ClothTriangle, DampingJacobian,
};
use crate::model::force::{Exactness, Force, Inexact, JacobianExactness};
use nalgebra::{Matrix3, Vector3};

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

/// One condition (`w_u` or `w_v`) of one triangle: `fw` (the force is `cₘ·fw` on node `m`) and,
/// if asked for, the 3×3 matrices `mx`, `mv` (the `(m, n)` blocks of the Jacobians are
/// `cₘcₙ·mx`, `cₘcₙ·mv`). Zero when `|w| = 0` (direction undefined: no force).
struct Condition {
    fw: Vector3<f64>,
    mx: Matrix3<f64>,
    mv: Matrix3<f64>,
}

impl BwStretch {
    #[inline(always)]
    fn condition(&self, t: &ClothTriangle, c: &[f64; 3], y: &[f64], v: &[f64], want_jac: bool) -> Condition {
        let mut w = Vector3::zeros();
        let mut wd = Vector3::zeros();
        for (&cm, &i) in c.iter().zip(&t.nodes) {
            w += cm * node(y, i);
            wd += cm * node(v, i);
        }
        let l = w.norm();
        if l <= f64::MIN_POSITIVE {
            return Condition { fw: Vector3::zeros(), mx: Matrix3::zeros(), mv: Matrix3::zeros() };
        }
        let n = w / l;
        let rate = n.dot(&wd);
        let fw = -t.area * (self.k * (l - 1.0) + self.kd * rate) * n;
        if !want_jac {
            return Condition { fw, mx: Matrix3::zeros(), mv: Matrix3::zeros() };
        }
        let nn = n * n.transpose();
        let p = Matrix3::identity() - nn;
        // the coefficient of P: negative under compression, or while the condition shrinks fast
        let mut transverse = self.k * (1.0 - 1.0 / l) + self.kd * rate / l;
        if self.definite {
            transverse = transverse.max(0.0);
        }
        let mut mx = -t.area * (self.k * nn + transverse * p);
        if self.damping_jacobian == DampingJacobian::Exact {
            mx -= (t.area * self.kd / l) * n * (wd.transpose() * p);
        }
        let mv = -t.area * self.kd * nn;
        Condition { fw, mx, mv }
    }

    /// Whether one condition's blocks differ from the exact ones: the transverse coefficient
    /// clamped (`definite`, negative) or the dropped damping term nonzero (`P·ẇ ≠ 0` with
    /// [`DampingJacobian::BaraffWitkin`]); a condition with `|w| = 0` has no direction (no force).
    fn condition_inexact(&self, t: &ClothTriangle, c: &[f64; 3], y: &[f64], v: &[f64]) -> bool {
        let (mut w, mut wd) = (Vector3::zeros(), Vector3::zeros());
        for (&cm, &i) in c.iter().zip(&t.nodes) {
            w += cm * node(y, i);
            wd += cm * node(v, i);
        }
        let l = w.norm();
        if l <= f64::MIN_POSITIVE {
            return true;
        }
        let n = w / l;
        let rate = n.dot(&wd);
        let clamped = self.definite && self.k * (1.0 - 1.0 / l) + self.kd * rate / l < 0.0;
        let dropped =
            self.kd != 0.0 && self.damping_jacobian == DampingJacobian::BaraffWitkin && (wd - rate * n).norm() > 0.0;
        clamped || dropped
    }

    /// Force (if `f` is given) and Jacobian blocks (into `sink`) of every triangle, one pass.
    fn eval(&self, y: &[f64], v: &[f64], mut f: Option<&mut [f64]>, mut sink: BlockSink<'_, '_>) {
        let want_jac = sink.wants_blocks();
        for (e, t) in self.triangles.iter().enumerate() {
            let cu = self.condition(t, &t.alpha, y, v, want_jac);
            let cv = self.condition(t, &t.beta, y, v, want_jac);
            if let Some(f) = f.as_deref_mut() {
                scatter_scaled(&t.nodes, &t.alpha, &cu.fw, f);
                scatter_scaled(&t.nodes, &t.beta, &cv.fw, f);
            }
            let (al, be) = (&t.alpha, &t.beta);
            // blocks αₐα_b·M_u + βₐβ_b·M_v; product αₐ·M_u·(Σ α_b·x_b) + βₐ·M_v·(Σ β_b·x_b)
            sink.element_mixed::<3, _>(
                e,
                &t.nodes,
                |sy, sv| (mix3(sy, &cu.mx, sv, &cu.mv), mix3(sy, &cv.mx, sv, &cv.mv)),
                |(mu, mv), a, b| Some((al[a] * al[b]) * mu + (be[a] * be[b]) * mv),
            );
            sink.product::<3>(&t.nodes, |xy, xv| {
                let wu = cu.mx * combine(al, xy) + cu.mv * combine(al, xv);
                let wv = cv.mx * combine(be, xy) + cv.mv * combine(be, xv);
                std::array::from_fn(|a| al[a] * wu + be[a] * wv)
            });
        }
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
                    0.5 * self.k * t.area * ((wu.norm() - 1.0).powi(2) + (wv.norm() - 1.0).powi(2))
                })
                .sum(),
        )
    }

    fn symmetric(&self) -> bool {
        self.kd == 0.0 || self.damping_jacobian == DampingJacobian::BaraffWitkin
    }

    /// `∂F/∂y` is inexact with `definite` (the clamp) or with Baraff–Witkin damping (the dropped
    /// term); `−∂F/∂y` is then symmetric PSD when both hold (or `definite` without damping).
    fn jacobian_exactness(&self) -> JacobianExactness {
        let bw = self.kd != 0.0 && self.damping_jacobian == DampingJacobian::BaraffWitkin;
        let dfdy = match (self.definite, bw) {
            (false, false) => Exactness::Exact,
            (true, false) => Inexact::exactness(
                "definite: each condition's transverse coefficient k·(1 − 1/ℓ) + k_d·(ŵ·ẇ)/ℓ clamped at 0 (negative under compression or fast shrinking)",
                self.kd == 0.0,
                "triangles whose two conditions have a non-negative transverse coefficient",
            ),
            (false, true) => Inexact::exactness(
                "damping_jacobian=bw: the non-symmetric damping term −A·k_d·ŵ·(Pẇ)ᵀ/ℓ dropped (Baraff & Witkin 1998 §5)",
                false,
                "triangles whose conditions change only in length (Pẇ = 0, e.g. at rest)",
            ),
            (true, true) => Inexact::exactness(
                "definite, damping_jacobian=bw: the transverse coefficient clamped at 0 and the damping term −A·k_d·ŵ·(Pẇ)ᵀ/ℓ dropped",
                true,
                "triangles with non-negative transverse coefficients whose conditions change only in length (Pẇ = 0)",
            ),
        };
        JacobianExactness { dfdy, dfdv: Exactness::Exact }
    }

    fn exact_slots(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [bool], _dfdv: &mut [bool]) {
        for (e, t) in self.triangles.iter().enumerate() {
            if self.condition_inexact(t, &t.alpha, y, v) || self.condition_inexact(t, &t.beta, y, v) {
                dfdy[81 * e..81 * (e + 1)].fill(false);
            }
        }
    }
}
