//! Bending on each pair of adjacent triangles from the dihedral angle, with condition-based damping.
//!
//! Hinge with edge `x₁ → x₂` and opposite nodes `x₀` (triangle `x₁x₂x₀`) and `x₃` (triangle
//! `x₂x₁x₃`, same orientation): `e = x₂ − x₁`, `N₀ = e × (x₀ − x₁)`, `N₁ = (x₃ − x₁) × e`,
//!
//! ```text
//! θ = atan2((N₀ × N₁)·e/|e|, N₀·N₁)        (sin θ = (n₀ × n₁)·ê, cos θ = n₀·n₁; 0 when flat)
//! U = ½·k_b·w·θ² ,   w = 3·|ē|²/(Ā₀ + Ā₁)  (rest edge length and areas: discrete shells,
//!                                            Grinspun et al. 2003; k_b in N·m)
//! F = −w·(k_b·θ + k_d·θ̇)·∇θ ,   θ̇ = ∇θ·ẋ
//! ∂F/∂x = −w·[k_b·∇θ∇θᵀ + (k_b·θ + k_d·θ̇)·∇²θ + k_d·∇θ·(∇²θ·ẋ)ᵀ] ,   ∂F/∂ẋ = −w·k_d·∇θ∇θᵀ
//! ```
//! `∇θ` and `∇²θ` (12 × 12, symmetric) are exact: the chain rule through `θ(N₀, N₁, e)` and the
//! bilinear `N₀`, `N₁` (see [`dihedral_angle`]). [`DampingJacobian::BaraffWitkin`] drops the
//! non-symmetric last term of `∂F/∂x`. The rest angle is 0 (a flat rest shape).

use super::cloth_triangle::{node, push_element_pattern, scatter_force, write_element, DampingJacobian};
use super::Force;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// One hinge: dof indices of `[x₀, x₁, x₂, x₃]` (`x₁x₂` the shared edge) and its weight `w` (m⁰).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClothHinge {
    pub nodes: [usize; 4],
    pub weight: f64,
}

/// Dihedral-angle bending of a set of hinges.
#[derive(Debug, Clone, PartialEq)]
pub struct BwBend {
    pub hinges: Vec<ClothHinge>,
    /// Bending stiffness `k_b` (N·m).
    pub k: f64,
    /// Damping `k_d` (N·m·s).
    pub kd: f64,
    pub damping_jacobian: DampingJacobian,
}

type M9 = SMatrix<f64, 9, 9>;
type V9 = SVector<f64, 9>;
type M12 = SMatrix<f64, 12, 12>;
type V12 = SVector<f64, 12>;

fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

fn set_block<const R: usize, const C: usize>(m: &mut SMatrix<f64, R, C>, a: usize, b: usize, x: &Matrix3<f64>) {
    m.fixed_view_mut::<3, 3>(3 * a, 3 * b).copy_from(x);
}

/// The dihedral angle `θ` of `x = [x₀, x₁, x₂, x₃]`, its gradient and Hessian (in that node
/// order), or `None` for a degenerate hinge (a zero-area triangle or zero-length edge).
///
/// With `z = (N₀, N₁, e)`, `S = (N₀ × N₁)·e/|e|`, `C = N₀·N₁`, `R = S² + C²`:
/// `∇_zθ = (C∇S − S∇C)/R`,
/// `∇²_zθ = (∇S∇Cᵀ − ∇C∇Sᵀ + C∇²S − S∇²C)/R − ∇_zθ·(2S∇S + 2C∇C)ᵀ/R`, then the chain rule to
/// `q = (e, a = x₀ − x₁, b = x₃ − x₁)` (`∇²_qθ = Jᵀ∇²_zθJ + Σ ∂θ/∂N·∇²N`, `N` bilinear) and the
/// linear map to `x`.
pub fn dihedral_angle(x: &[Vector3<f64>; 4]) -> Option<(f64, V12, M12)> {
    dihedral(x, true).map(|(theta, g, h)| (theta, g, h.expect("asked for")))
}

/// `θ` and `∇θ` only (what the force needs), as in [`dihedral_angle`].
pub fn dihedral_angle_gradient(x: &[Vector3<f64>; 4]) -> Option<(f64, V12)> {
    dihedral(x, false).map(|(theta, g, _)| (theta, g))
}

fn dihedral(x: &[Vector3<f64>; 4], hessian: bool) -> Option<(f64, V12, Option<M12>)> {
    let e = x[2] - x[1];
    let a = x[0] - x[1];
    let b = x[3] - x[1];
    let n0 = e.cross(&a);
    let n1 = b.cross(&e);
    let l = e.norm();
    let t = n0.cross(&n1).dot(&e);
    let c = n0.dot(&n1);
    let s = t / l;
    let r = s * s + c * c; // = |N₀|²·|N₁|²
    let regular = l > 0.0 && r > f64::MIN_POSITIVE && n0.norm_squared() * n1.norm_squared() > 1e-300;
    if !regular {
        return None; // also for NaN input
    }
    let theta = s.atan2(c);
    let eh = e / l;
    // derivatives in z = (N₀, N₁, e)
    let mut dc = V9::zeros();
    dc.fixed_rows_mut::<3>(0).copy_from(&n1);
    dc.fixed_rows_mut::<3>(3).copy_from(&n0);
    let mut dt = V9::zeros();
    dt.fixed_rows_mut::<3>(0).copy_from(&n1.cross(&e));
    dt.fixed_rows_mut::<3>(3).copy_from(&e.cross(&n0));
    dt.fixed_rows_mut::<3>(6).copy_from(&n0.cross(&n1));
    let mut dl = V9::zeros();
    dl.fixed_rows_mut::<3>(6).copy_from(&eh);
    let ds = dt / l - (t / (l * l)) * dl;
    let gz = (c * ds - s * dc) / r;
    // z as a function of q = (e, a, b)
    let mut j = M9::zeros();
    set_block(&mut j, 0, 0, &-skew(&a)); // ∂(e × a)/∂e
    set_block(&mut j, 0, 1, &skew(&e)); // ∂(e × a)/∂a
    set_block(&mut j, 1, 0, &skew(&b)); // ∂(b × e)/∂e
    set_block(&mut j, 1, 2, &-skew(&e)); // ∂(b × e)/∂b
    set_block(&mut j, 2, 0, &Matrix3::identity());
    let gq = j.transpose() * gz;
    // q = Q·x with e = x₂ − x₁, a = x₀ − x₁, b = x₃ − x₁
    let mut q = SMatrix::<f64, 9, 12>::zeros();
    let id = Matrix3::identity();
    set_block(&mut q, 0, 1, &-id);
    set_block(&mut q, 0, 2, &id);
    set_block(&mut q, 1, 0, &id);
    set_block(&mut q, 1, 1, &-id);
    set_block(&mut q, 2, 1, &-id);
    set_block(&mut q, 2, 3, &id);
    let g = q.transpose() * gq;
    if !hessian {
        return Some((theta, g, None));
    }
    let mut hc = M9::zeros();
    set_block(&mut hc, 0, 1, &Matrix3::identity());
    set_block(&mut hc, 1, 0, &Matrix3::identity());
    let mut ht = M9::zeros();
    set_block(&mut ht, 0, 1, &-skew(&e));
    set_block(&mut ht, 1, 0, &skew(&e));
    set_block(&mut ht, 0, 2, &skew(&n1));
    set_block(&mut ht, 2, 0, &-skew(&n1));
    set_block(&mut ht, 1, 2, &-skew(&n0));
    set_block(&mut ht, 2, 1, &skew(&n0));
    let mut hl = M9::zeros();
    set_block(&mut hl, 2, 2, &((Matrix3::identity() - eh * eh.transpose()) / l));
    let hs = ht / l - (dt * dl.transpose() + dl * dt.transpose()) / (l * l) + (2.0 * t / (l * l * l)) * dl * dl.transpose()
        - (t / (l * l)) * hl;
    let hz = (ds * dc.transpose() - dc * ds.transpose() + c * hs - s * hc) / r - gz * (2.0 * s * ds + 2.0 * c * dc).transpose() / r;
    let mut hq = j.transpose() * hz * j;
    let lam: Vector3<f64> = gz.fixed_rows::<3>(0).into();
    let mu: Vector3<f64> = gz.fixed_rows::<3>(3).into();
    // λ·(e × a) = e·(a × λ): ∂²/∂e∂a = −[λ]×;  μ·(b × e) = e·(μ × b): ∂²/∂e∂b = [μ]×
    let (sl, sm) = (skew(&lam), skew(&mu));
    let mut extra = M9::zeros();
    set_block(&mut extra, 0, 1, &-sl);
    set_block(&mut extra, 1, 0, &sl);
    set_block(&mut extra, 0, 2, &sm);
    set_block(&mut extra, 2, 0, &-sm);
    hq += extra;
    let h = q.transpose() * hq * q;
    let h = 0.5 * (h + h.transpose()); // exact in exact arithmetic; removes round-off asymmetry
    Some((theta, g, Some(h)))
}

impl BwBend {
    fn positions(h: &ClothHinge, y: &[f64]) -> [Vector3<f64>; 4] {
        std::array::from_fn(|m| node(y, h.nodes[m]))
    }

    fn terms(&self, h: &ClothHinge, y: &[f64], v: &[f64], want_jac: bool) -> (V12, M12, M12) {
        let Some((theta, g, hess)) = dihedral(&Self::positions(h, y), want_jac) else {
            return (V12::zeros(), M12::zeros(), M12::zeros());
        };
        let mut vel = V12::zeros();
        for m in 0..4 {
            vel.fixed_rows_mut::<3>(3 * m).copy_from(&node(v, h.nodes[m]));
        }
        let rate = g.dot(&vel);
        let coef = self.k * theta + self.kd * rate;
        let f = -h.weight * coef * g;
        let Some(hess) = hess else {
            return (f, M12::zeros(), M12::zeros());
        };
        let ggt = g * g.transpose();
        let mut kx = -h.weight * (self.k * ggt + coef * hess);
        if self.damping_jacobian == DampingJacobian::Exact {
            kx -= (h.weight * self.kd) * g * (hess * vel).transpose();
        }
        let kv = -h.weight * self.kd * ggt;
        (f, kx, kv)
    }
}

impl Force for BwBend {
    fn name(&self) -> &str {
        "cloth bend"
    }

    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        for h in &self.hinges {
            push_element_pattern(&h.nodes, dfdy, dfdv);
        }
    }

    fn add_force(&self, y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        for h in &self.hinges {
            let (fe, _, _) = self.terms(h, y, v, false);
            scatter_force(&h.nodes, &fe, f);
        }
    }

    fn jacobians(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        let mut k = 0;
        for h in &self.hinges {
            let (_, kx, kv) = self.terms(h, y, v, true);
            write_element(&kx, &mut dfdy[k..]);
            k += write_element(&kv, &mut dfdv[k..]);
        }
    }

    fn potential(&self, y: &[f64]) -> Option<f64> {
        Some(
            self.hinges
                .iter()
                .map(|h| dihedral_angle_gradient(&Self::positions(h, y)).map_or(0.0, |(theta, _)| 0.5 * self.k * h.weight * theta * theta))
                .sum(),
        )
    }

    fn symmetric(&self) -> bool {
        self.kd == 0.0 || self.damping_jacobian == DampingJacobian::BaraffWitkin
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn theta_of(x: &[Vector3<f64>; 4]) -> f64 {
        dihedral_angle(x).unwrap().0
    }

    #[test]
    fn angle_gradient_and_hessian_match_central_differences() {
        // a folded, skewed hinge (θ ≈ 1 rad) and a nearly flat one
        let cases = [
            [Vector3::new(0.3, 0.9, 0.2), Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 0.1, -0.1), Vector3::new(0.6, -0.5, 0.8)],
            [Vector3::new(0.5, 1.0, 0.01), Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.4, -1.0, 0.02)],
        ];
        for x in cases {
            let (th, g, h) = dihedral_angle(&x).unwrap();
            let d = 1e-5;
            for j in 0..12 {
                let (mut xp, mut xm) = (x, x);
                xp[j / 3][j % 3] += d;
                xm[j / 3][j % 3] -= d;
                let fd = (theta_of(&xp) - theta_of(&xm)) / (2.0 * d);
                assert!((fd - g[j]).abs() < 1e-8, "dθ/dx_{j}: {} vs {fd} (θ = {th})", g[j]);
                let gp = dihedral_angle(&xp).unwrap().1;
                let gm = dihedral_angle(&xm).unwrap().1;
                for i in 0..12 {
                    let fd = (gp[i] - gm[i]) / (2.0 * d);
                    assert!((fd - h[(i, j)]).abs() < 1e-6, "d²θ/dx_{i}dx_{j}: {} vs {fd}", h[(i, j)]);
                }
            }
        }
    }

    #[test]
    fn angle_sign_and_value() {
        // flat: 0; opposite vertex x₃ lifted by 45° about the edge (x axis): |θ| = π/4
        let x = [Vector3::new(0.5, 1.0, 0.0), Vector3::zeros(), Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.5, -1.0, 0.0)];
        assert!(theta_of(&x).abs() < 1e-15);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let y = [x[0], x[1], x[2], Vector3::new(0.5, -s, s)];
        assert!((theta_of(&y).abs() - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    }
}
