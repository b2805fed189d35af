//! Penalty contact of hair nodes with the moving head sphere, with regularised Coulomb friction
//! against the head's surface velocity.
//!
//! The head (see [`crate::physics::hair::head::Head`]) has centre `c(t)` and angular velocity `ω(t)` about
//! the pivot `o`; the contact sphere has radius `R_c` (head radius plus the strand's contact
//! radius). For each listed node with `r = |x − c|`, `n̂ = (x − c)/r`, penetration `p = R_c − r > 0`,
//! relative velocity `w = ẋ − ω × (x − o)`, tangential part `u = P·w` (`P = I − n̂n̂ᵀ`),
//! `s = √(|u|² + ε²)`, `T = (I − uuᵀ/s²)/s`:
//!
//! ```text
//! F = f_n·n̂ − μ·f_n·u/s ,   f_n = k_c·p ,   U = ½·k_c·p²
//! ∂F/∂x = −k_c·n̂n̂ᵀ + f_n·P/r + μ·k_c·(u/s)·n̂ᵀ + μ·f_n·T·((n̂·w)·P + n̂·uᵀ)/r + μ·f_n·T·P·[ω]×
//! ∂F/∂ẋ = −μ·f_n·T·P
//! ```
//! (the last `∂F/∂x` term because the surface velocity depends on where the node is). With the
//! head at rest this is exactly [`crate::physics::forces::sphere_contact::SphereContact`]; the same penalty and
//! friction law as the ground contact (Wriggers, Computational Contact Mechanics, 2006).

use crate::model::force::{Exactness, Force, Inexact, JacobianExactness};
use crate::physics::hair::head::Head;
use nalgebra::{Matrix3, Vector3};

/// Nodes (indices of their `x` dof) against the moving head sphere.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadContact {
    pub particles: Vec<usize>,
    pub head: Head,
    /// Contact sphere radius `R_c` (m).
    pub radius: f64,
    /// Penalty stiffness `k_c` (N/m).
    pub stiffness: f64,
    /// Friction coefficient `μ`.
    pub friction: f64,
    /// Friction regularisation speed `ε` (m/s).
    pub epsilon: f64,
    /// Drop `f_n·P/r` from `∂F/∂x`: that negative tangential stiffness makes the implicit system
    /// `M − h²·∂F/∂x` indefinite once `f_n/r` exceeds `m/h²` plus the strand's bending stiffness,
    /// which for light hair nodes at `h = 1/60` happens at sub-millimetre depths (as
    /// [`crate::physics::forces::sphere_contact::SphereContact::definite`]). The Jacobian is then not exact.
    pub definite: bool,
    /// Linearise friction as a viscous damping with its coefficient and its normal frozen at the
    /// current state: `∂F/∂ẋ = −μ·f_n·P/s` instead of `−μ·f_n·T·P`, and no friction terms in
    /// `∂F/∂x` (they are not symmetric; without them the system is, and Cholesky applies). The exact Jacobian vanishes along a fast slip
    /// (`T·u = ε²u/s³`), so one linearised step applies the whole Coulomb impulse `h·μ·f_n`
    /// explicitly there; for a light hair node that exceeds its momentum by orders of magnitude and
    /// the slip reverses (measured: curly guides at `h = 1/60` reached 230 m/s). `P/s ⪰ T·P`, so the
    /// frozen coefficient only adds implicit damping: a step can stop a slip, never reverse it.
    /// Equal to the exact Jacobian when sticking (`|u| ≪ ε`). The Jacobian is then not exact.
    pub viscous_friction: bool,
}

impl HeadContact {
    #[allow(clippy::type_complexity)]
    fn terms(&self, i: usize, y: &[f64], v: &[f64], t: f64) -> Option<(Vector3<f64>, Matrix3<f64>, Matrix3<f64>)> {
        let c = Vector3::from(self.head.centre(t));
        let x = Vector3::new(y[i], y[i + 1], y[i + 2]);
        let d = x - c;
        let r = d.norm();
        let p = self.radius - r;
        if p <= 0.0 || r <= f64::MIN_POSITIVE {
            return None;
        }
        let n = d / r;
        let om = Vector3::from(self.head.omega(t));
        let w = Vector3::new(v[i], v[i + 1], v[i + 2]) - om.cross(&(x - Vector3::from(self.head.pivot())));
        let proj = Matrix3::identity() - n * n.transpose();
        let u = proj * w;
        let s2 = u.norm_squared() + self.epsilon * self.epsilon;
        let s = s2.sqrt();
        let (k, mu) = (self.stiffness, self.friction);
        let fn_ = k * p;
        let f = fn_ * n - (mu * fn_ / s) * u;
        let tt = (Matrix3::identity() - u * u.transpose() / s2) / s;
        let normal = -k * n * n.transpose() + if self.definite { Matrix3::zeros() } else { (fn_ / r) * proj };
        if self.viscous_friction {
            return Some((f, normal, -(mu * fn_ / s) * proj));
        }
        let kx = normal
            + (mu * k / s) * u * n.transpose()
            + (mu * fn_ / r) * tt * (n.dot(&w) * proj + n * u.transpose())
            + mu * fn_ * tt * proj * om.cross_matrix();
        let kv = -mu * fn_ * tt * proj;
        Some((f, kx, kv))
    }
}

impl Force for HeadContact {
    fn name(&self) -> &str {
        "head contact"
    }

    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        crate::model::force::particle_block_pattern(&self.particles, dfdy, dfdv);
    }

    fn add_force(&self, y: &[f64], v: &[f64], t: f64, f: &mut [f64]) {
        for &i in &self.particles {
            if let Some((fi, _, _)) = self.terms(i, y, v, t) {
                for r in 0..3 {
                    f[i + r] += fi[r];
                }
            }
        }
    }

    fn jacobians(&self, y: &[f64], v: &[f64], t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        let mut k = 0;
        for &i in &self.particles {
            let (_, kx, kv) = self.terms(i, y, v, t).unwrap_or((Vector3::zeros(), Matrix3::zeros(), Matrix3::zeros()));
            for c in 0..3 {
                for r in 0..3 {
                    dfdy[k] = kx[(r, c)];
                    dfdv[k] = kv[(r, c)];
                    k += 1;
                }
            }
        }
    }

    /// `None`: the force depends on time through the head pose (a driven obstacle), so it has no
    /// potential of `y` alone; its work shows up in the energy reports as a change of total energy.
    fn potential(&self, _y: &[f64]) -> Option<f64> {
        None
    }

    fn symmetric(&self) -> bool {
        self.friction == 0.0 || self.viscous_friction
    }

    /// `definite` drops `f_n·P/r`; viscous friction drops the friction terms of `∂F/∂x` and
    /// freezes `∂F/∂ẋ = −μ·f_n·P/s`: both only on the nodes touching the head.
    fn jacobian_exactness(&self) -> JacobianExactness {
        let viscous = self.viscous_friction && self.friction != 0.0;
        let dfdy = match (self.definite, viscous) {
            (false, false) => Exactness::Exact,
            (true, false) => Inexact::exactness(
                "head_jacobian=definite: the turning normal force's negative tangential stiffness f_n·P/r dropped",
                self.friction == 0.0,
                "nodes not touching the head",
            ),
            (false, true) => Inexact::exactness(
                "friction_jacobian=viscous: the friction terms of ∂F/∂x dropped (friction linearised as a viscous damping frozen at the state)",
                false,
                "nodes not touching the head",
            ),
            (true, true) => Inexact::exactness(
                "head_jacobian=definite, friction_jacobian=viscous: f_n·P/r and the friction terms of ∂F/∂x dropped, leaving the penalty's −k_c·n̂n̂ᵀ",
                true,
                "nodes not touching the head",
            ),
        };
        let dfdv = if viscous {
            Inexact::exactness(
                "friction_jacobian=viscous: −μ·f_n·P/s, a viscous damping frozen at the current slip, instead of −μ·f_n·T·P (P/s ⪰ T·P)",
                true,
                "nodes not touching the head, or sticking (u = 0)",
            )
        } else {
            Exactness::Exact
        };
        JacobianExactness { dfdy, dfdv }
    }

    fn exact_slots(&self, y: &[f64], v: &[f64], t: f64, dfdy: &mut [bool], dfdv: &mut [bool]) {
        let (c, om, o) =
            (Vector3::from(self.head.centre(t)), Vector3::from(self.head.omega(t)), Vector3::from(self.head.pivot()));
        for (k, &i) in self.particles.iter().enumerate() {
            let x = Vector3::new(y[i], y[i + 1], y[i + 2]);
            let d = x - c;
            if d.norm() >= self.radius {
                continue;
            }
            dfdy[9 * k..9 * k + 9].fill(false);
            let n = d / d.norm();
            let w = Vector3::new(v[i], v[i + 1], v[i + 2]) - om.cross(&(x - o));
            if (w - n.dot(&w) * n).norm() > 0.0 {
                dfdv[9 * k..9 * k + 9].fill(false);
            }
        }
    }

    /// The exact friction Jacobian is not symmetric only through friction's dependence on the
    /// contact (its normal force, normal and the scalp's motion): the penalty is a potential and
    /// the friction a dissipation potential at a frozen contact, so the energy merit applies
    /// (measured on the head: with Armijo on `‖r‖` the exact Jacobians stall, with the energy
    /// merit they converge quadratically).
    fn energy_merit(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::verify::{check_force, JacobianCheckOptions};
    use crate::physics::hair::head::Motion;

    #[test]
    fn jacobians_of_the_moving_head_match_finite_differences() {
        let head = Head { radius: 0.1, motion: Motion::Shake, t_start: 0.0 };
        let c = HeadContact {
            particles: vec![0, 3, 6],
            head,
            radius: 0.102,
            stiffness: 10.0,
            friction: 0.4,
            epsilon: 1e-2,
            definite: false,
            viscous_friction: false,
        };
        let t = 0.37;
        let ctr = head.centre(t);
        // two nodes inside the contact sphere (one sliding fast, one slow), one outside
        let y = vec![
            ctr[0] + 0.06,
            ctr[1] + 0.07,
            ctr[2] + 0.03,
            ctr[0] - 0.02,
            ctr[1] + 0.01,
            ctr[2] + 0.099,
            ctr[0] + 0.2,
            ctr[1],
            ctr[2],
        ];
        let v = vec![0.3, -0.2, 0.1, 0.004, -0.003, 0.001, 0.1, 0.1, 0.1];
        let rep = check_force(&c, 9, &y, &v, t, &JacobianCheckOptions::default());
        assert!(rep.pass, "{rep:#?}");
    }

    #[test]
    fn viscous_friction_damps_at_least_as_much_as_the_exact_linearisation_and_is_symmetric() {
        let head = Head { radius: 0.1, motion: Motion::Turn, t_start: 0.0 };
        let exact = HeadContact {
            particles: vec![0],
            head,
            radius: 0.103,
            stiffness: 10.0,
            friction: 0.3,
            epsilon: 1e-3,
            definite: true,
            viscous_friction: false,
        };
        let viscous = HeadContact { viscous_friction: true, ..exact.clone() };
        let t = 0.4;
        let c = head.centre(t);
        // a node 1 mm deep, sliding fast (|u| ≫ ε) and slowly
        for v in [[0.3, -0.2, 0.05], [2e-4, 1e-4, 0.0]] {
            let y = [c[0] + 0.102 * 0.6, c[1] + 0.102 * 0.8, c[2]];
            let (fe, ke, de) = exact.terms(0, &y, &v, t).unwrap();
            let (fv, kv, dv) = viscous.terms(0, &y, &v, t).unwrap();
            assert_eq!(fe, fv, "the force is unchanged");
            assert!((dv - dv.transpose()).norm() == 0.0 && (kv - kv.transpose()).norm() < 1e-15 * kv.norm());
            // −∂F/∂ẋ: viscous ⪰ exact (P/s ⪰ T·P), both PSD
            let diff = (de - dv).symmetric_part();
            let eig = diff.symmetric_eigenvalues();
            assert!(eig.min() > -1e-12 * dv.norm(), "{eig:?}");
            // the position Jacobian keeps only the normal penalty
            let n: Vector3<f64> = Vector3::new(0.6, 0.8, 0.0);
            let nn: Matrix3<f64> = n * n.transpose();
            assert!((kv + nn * 10.0).norm() < 1e-12, "{kv}");
            assert!((ke - kv).norm() > 0.0);
        }
    }
}
