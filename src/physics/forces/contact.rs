//! Penalty contact with the ground plane `z = ground`, with regularised Coulomb friction.
//!
//! For each listed particle with penetration `p = ground − z > 0` and tangential velocity
//! `u = (ẋ, ẏ)`, `s = √(|u|² + ε²)`:
//!
//! ```text
//! F_z = f_n = k_c·p ,   F_xy = −μ·f_n·u/s ,   U = ½·k_c·p²
//! ∂F_z/∂z = −k_c ,   ∂F_xy/∂z = μ·k_c·u/s ,   ∂F_xy/∂u = −μ·f_n·(s²·I − u·uᵀ)/s³
//! ```
//! and no force when `p ≤ 0`. Friction is zero at rest, so `F(y, 0) = −∇U`. There is no normal
//! damping: a dashpot `c_n·max(0, −ż)` switched on with contact would make `F` jump by `c_n·|ż|`
//! when `p` crosses 0, and the conservative normal force keeps energy reports clean (friction and
//! the model's own damping dissipate). Penalty contact with regularised Coulomb friction as in, e.g.,
//! Wriggers, Computational Contact Mechanics (2006).

use crate::model::force::Force;

/// Penalty ground contact with smooth Coulomb friction for particles (indices of their `x` dof).
#[derive(Debug, Clone, PartialEq)]
pub struct GroundContact {
    /// `x` dof index of each particle that can touch the ground.
    pub particles: Vec<usize>,
    /// Height of the ground plane (m).
    pub ground: f64,
    /// Penalty stiffness `k_c` (N/m).
    pub stiffness: f64,
    /// Friction coefficient `μ`.
    pub friction: f64,
    /// Friction regularisation speed `ε` (m/s): friction ramps up over `|u| ≈ ε`.
    pub epsilon: f64,
}

impl GroundContact {
    /// Contact for `particles` with the plane `z = ground`, `ε = 1e-3 m/s`.
    pub fn new(particles: Vec<usize>, ground: f64, stiffness: f64, friction: f64) -> GroundContact {
        GroundContact { particles, ground, stiffness, friction, epsilon: 1e-3 }
    }

    /// Force on the particle at dof `i` and its 3×3 blocks `∂F/∂x`, `∂F/∂ẋ` (row-major), or
    /// `None` when it does not touch the ground.
    #[allow(clippy::type_complexity)]
    fn terms(&self, i: usize, y: &[f64], v: &[f64]) -> Option<([f64; 3], [[f64; 3]; 3], [[f64; 3]; 3])> {
        let p = self.ground - y[i + 2];
        if p <= 0.0 {
            return None;
        }
        let fnorm = self.stiffness * p;
        let (ux, uy) = (v[i], v[i + 1]);
        let s2 = ux * ux + uy * uy + self.epsilon * self.epsilon;
        let s = s2.sqrt();
        let mu = self.friction;
        let f = [-mu * fnorm * ux / s, -mu * fnorm * uy / s, fnorm];
        let mut kx = [[0.0; 3]; 3];
        kx[0][2] = mu * self.stiffness * ux / s;
        kx[1][2] = mu * self.stiffness * uy / s;
        kx[2][2] = -self.stiffness;
        let mut kv = [[0.0; 3]; 3];
        let a = -mu * fnorm / (s2 * s);
        kv[0][0] = a * (s2 - ux * ux);
        kv[1][1] = a * (s2 - uy * uy);
        kv[0][1] = -a * ux * uy;
        kv[1][0] = kv[0][1];
        Some((f, kx, kv))
    }
}

impl Force for GroundContact {
    fn name(&self) -> &str {
        "ground contact"
    }

    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        crate::model::force::particle_block_pattern(&self.particles, dfdy, dfdv);
    }

    fn add_force(&self, y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        for &i in &self.particles {
            if let Some((fi, _, _)) = self.terms(i, y, v) {
                for r in 0..3 {
                    f[i + r] += fi[r];
                }
            }
        }
    }

    fn jacobians(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        let mut k = 0;
        for &i in &self.particles {
            let (_, kx, kv) = self.terms(i, y, v).unwrap_or(([0.0; 3], [[0.0; 3]; 3], [[0.0; 3]; 3]));
            for c in 0..3 {
                for r in 0..3 {
                    dfdy[k] = kx[r][c];
                    dfdv[k] = kv[r][c];
                    k += 1;
                }
            }
        }
    }

    fn potential(&self, y: &[f64]) -> Option<f64> {
        Some(
            self.particles
                .iter()
                .map(|&i| {
                    let p = (self.ground - y[i + 2]).max(0.0);
                    0.5 * self.stiffness * p * p
                })
                .sum(),
        )
    }

    fn symmetric(&self) -> bool {
        self.friction == 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::forces::gravity::Gravity;

    /// Dense `∂F/∂y` and `∂F/∂ẏ` assembled from the pattern.
    fn dense(f: &dyn Force, y: &[f64], v: &[f64]) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let n = y.len();
        let (mut py, mut pv) = (Vec::new(), Vec::new());
        f.jacobian_pattern(&mut py, &mut pv);
        let (mut jy, mut jv) = (vec![0.0; py.len()], vec![0.0; pv.len()]);
        f.jacobians(y, v, 0.0, &mut jy, &mut jv);
        let (mut ay, mut av) = (vec![vec![0.0; n]; n], vec![vec![0.0; n]; n]);
        for (&(r, c), x) in py.iter().zip(&jy) {
            ay[r][c] += x;
        }
        for (&(r, c), x) in pv.iter().zip(&jv) {
            av[r][c] += x;
        }
        (ay, av)
    }

    fn force(f: &dyn Force, y: &[f64], v: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; y.len()];
        f.add_force(y, v, 0.0, &mut out);
        out
    }

    /// Central-difference Jacobian of `F` w.r.t. `y` (`wrt_v = false`) or `ẏ`, column by column.
    fn fd(f: &dyn Force, y: &[f64], v: &[f64], wrt_v: bool, delta: f64) -> Vec<Vec<f64>> {
        let n = y.len();
        let mut out = vec![vec![0.0; n]; n];
        for c in 0..n {
            let (mut yp, mut vp, mut ym, mut vm) = (y.to_vec(), v.to_vec(), y.to_vec(), v.to_vec());
            if wrt_v {
                vp[c] += delta;
                vm[c] -= delta;
            } else {
                yp[c] += delta;
                ym[c] -= delta;
            }
            let (fp, fm) = (force(f, &yp, &vp), force(f, &ym, &vm));
            for r in 0..n {
                out[r][c] = (fp[r] - fm[r]) / (2.0 * delta);
            }
        }
        out
    }

    fn max_diff(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
        a.iter().flatten().zip(b.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
    }

    fn max_abs(a: &[Vec<f64>]) -> f64 {
        a.iter().flatten().map(|x| x.abs()).fold(0.0, f64::max)
    }

    /// Three particles: sliding (|u| ≫ ε), nearly stuck (|u| < ε), and one above the ground.
    fn setup() -> (GroundContact, Vec<f64>, Vec<f64>) {
        let c = GroundContact::new(vec![0, 3, 6], 0.1, 1e4, 0.5);
        let y = vec![0.3, -0.2, 0.09, 1.0, 2.0, 0.095, 0.0, 0.0, 0.2];
        let v = vec![0.7, -0.4, -0.3, 4e-4, -3e-4, 0.1, 1.0, 1.0, -1.0];
        (c, y, v)
    }

    #[test]
    fn jacobians_match_central_differences() {
        let (c, y, v) = setup();
        let (ay, av) = dense(&c, &y, &v);
        // Central differences err by δ²·|F'''|/6 plus round-off ≈ 1e-16·|F|/δ. Positions: F is
        // piecewise linear in z (and constant in x, y), so only round-off: δ = 1e-6 gives
        // ≈ 1e-16·100/1e-6 = 1e-8. Velocities: F''' ~ μ·f_n/ε³ = 50/1e-9, so δ = 1e-3·ε = 1e-6
        // gives ≈ 1e-12·5e10/6 ≈ 1e-2 against entries up to μ·f_n/ε = 5e4, i.e. 2e-7 relative.
        // Tolerance 1e-6 relative to the largest entry (and absolute 1e-6 for small blocks).
        let dy = fd(&c, &y, &v, false, 1e-6);
        let dv = fd(&c, &y, &v, true, 1e-3 * c.epsilon);
        let ey = max_diff(&ay, &dy);
        let ev = max_diff(&av, &dv);
        assert!(ey <= 1e-6 * max_abs(&dy).max(1.0), "dF/dy error {ey:e}");
        assert!(ev <= 1e-6 * max_abs(&dv).max(1.0), "dF/dv error {ev:e}");
        // The particle above the ground writes zeros; friction couples z into x, y.
        assert!(ay[6..9].iter().all(|r| r.iter().all(|&x| x == 0.0)));
        assert!(ay[0][2] != 0.0 && ay[2][0] == 0.0);
        assert!(!c.symmetric());
        let mut py = Vec::new();
        c.jacobian_pattern(&mut py, &mut Vec::new());
        assert_eq!(py.len(), 27);
    }

    #[test]
    fn force_at_rest_is_minus_gradient_of_potential() {
        let (c, y, _) = setup();
        let f = force(&c, &y, &[0.0; 9]);
        let d = 1e-7; // U is piecewise quadratic: central differences are exact up to round-off
        for i in 0..9 {
            let (mut yp, mut ym) = (y.clone(), y.clone());
            yp[i] += d;
            ym[i] -= d;
            let g = (c.potential(&yp).unwrap() - c.potential(&ym).unwrap()) / (2.0 * d);
            assert!((f[i] + g).abs() < 1e-6, "dof {i}: F = {}, −∇U = {}", f[i], -g);
        }
        assert_eq!(f[0], 0.0); // no friction at rest
    }

    #[test]
    fn resting_particle_at_penalty_depth_is_in_equilibrium() {
        let (m, g, kc, ground) = (0.2, 9.81, 1e4, 0.05);
        let contact = GroundContact::new(vec![0], ground, kc, 0.5);
        let gravity = Gravity::on_particles(&[0], &[m], g);
        let y = [0.1, 0.2, ground - m * g / kc];
        let mut f = vec![0.0; 3];
        contact.add_force(&y, &[0.0; 3], 0.0, &mut f);
        gravity.add_force(&y, &[0.0; 3], 0.0, &mut f);
        assert!(f.iter().all(|x| x.abs() < 1e-12), "{f:?}");
        assert!(GroundContact::new(vec![0], 0.0, kc, 0.0).symmetric());
    }
}
