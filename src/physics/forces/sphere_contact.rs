//! Penalty contact of particles with a fixed sphere, with regularised Coulomb friction.
//!
//! For each listed particle with `r = |x − c|`, `n̂ = (x − c)/r`, penetration `p = R − r > 0`,
//! tangential velocity `u = P·ẋ` (`P = I − n̂n̂ᵀ`), `s = √(|u|² + ε²)`, `T = (I − uuᵀ/s²)/s`:
//!
//! ```text
//! F = f_n·n̂ − μ·f_n·u/s ,   f_n = k_c·p ,   U = ½·k_c·p²
//! ∂F/∂x = −k_c·n̂n̂ᵀ + f_n·P/r + μ·k_c·(u/s)·n̂ᵀ + μ·f_n·T·((n̂·ẋ)·P + n̂·(Pẋ)ᵀ)/r
//! ∂F/∂ẋ = −μ·f_n·T·P
//! ```
//! and no force when `p ≤ 0`. Friction vanishes at rest, so `F(y, 0) = −∇U`. Option `definite`
//! drops `f_n·P/r` from `∂F/∂x` (see the field). The same penalty and
//! friction law as [`super::contact::GroundContact`] (Wriggers, Computational Contact Mechanics, 2006).

use crate::model::force::{Exactness, Force, Inexact, JacobianExactness};
use nalgebra::{Matrix3, Vector3};

/// Penalty contact of particles (indices of their `x` dof) with the sphere `|x − centre| = radius`.
#[derive(Debug, Clone, PartialEq)]
pub struct SphereContact {
    pub particles: Vec<usize>,
    pub centre: [f64; 3],
    pub radius: f64,
    /// Penalty stiffness `k_c` (N/m).
    pub stiffness: f64,
    /// Friction coefficient `μ`.
    pub friction: f64,
    /// Friction regularisation speed `ε` (m/s).
    pub epsilon: f64,
    /// Drop `f_n·P/r` from `∂F/∂x` (a negative tangential stiffness: the normal force turns with
    /// the node; it makes `M − h²·∂F/∂x` indefinite once `f_n/r > m/h²`). Not exact then.
    pub definite: bool,
}

impl SphereContact {
    /// Contact of `particles` with a sphere, `ε = 1e-3 m/s`, exact Jacobian.
    pub fn new(particles: Vec<usize>, centre: [f64; 3], radius: f64, stiffness: f64, friction: f64) -> SphereContact {
        SphereContact { particles, centre, radius, stiffness, friction, epsilon: 1e-3, definite: false }
    }

    fn terms(&self, i: usize, y: &[f64], v: &[f64]) -> Option<(Vector3<f64>, Matrix3<f64>, Matrix3<f64>)> {
        let d = Vector3::new(y[i], y[i + 1], y[i + 2]) - Vector3::from(self.centre);
        let r = d.norm();
        let p = self.radius - r;
        if p <= 0.0 || r <= f64::MIN_POSITIVE {
            return None;
        }
        let n = d / r;
        let xd = Vector3::new(v[i], v[i + 1], v[i + 2]);
        let proj = Matrix3::identity() - n * n.transpose();
        let u = proj * xd;
        let s2 = u.norm_squared() + self.epsilon * self.epsilon;
        let s = s2.sqrt();
        let (k, mu) = (self.stiffness, self.friction);
        let fn_ = k * p;
        let f = fn_ * n - (mu * fn_ / s) * u;
        let t = (Matrix3::identity() - u * u.transpose() / s2) / s;
        let kx = -k * n * n.transpose()
            + if self.definite { Matrix3::zeros() } else { (fn_ / r) * proj }
            + (mu * k / s) * u * n.transpose()
            + (mu * fn_ / r) * t * (n.dot(&xd) * proj + n * u.transpose());
        let kv = -mu * fn_ * t * proj;
        Some((f, kx, kv))
    }
}

impl Force for SphereContact {
    fn name(&self) -> &str {
        "sphere contact"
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
            let (_, kx, kv) = self.terms(i, y, v).unwrap_or((Vector3::zeros(), Matrix3::zeros(), Matrix3::zeros()));
            for c in 0..3 {
                for r in 0..3 {
                    dfdy[k] = kx[(r, c)];
                    dfdv[k] = kv[(r, c)];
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
                    let d = Vector3::new(y[i], y[i + 1], y[i + 2]) - Vector3::from(self.centre);
                    let p = (self.radius - d.norm()).max(0.0);
                    0.5 * self.stiffness * p * p
                })
                .sum(),
        )
    }

    fn symmetric(&self) -> bool {
        self.friction == 0.0
    }

    /// With `definite`, `∂F/∂x` lacks `f_n·P/r` on the particles in contact.
    fn jacobian_exactness(&self) -> JacobianExactness {
        let dfdy = if self.definite {
            Inexact::exactness(
                "definite: the turning normal force's negative tangential stiffness f_n·P/r dropped",
                self.friction == 0.0,
                "particles not in contact",
            )
        } else {
            Exactness::Exact
        };
        JacobianExactness { dfdy, dfdv: Exactness::Exact }
    }

    fn exact_slots(&self, y: &[f64], _v: &[f64], _t: f64, dfdy: &mut [bool], _dfdv: &mut [bool]) {
        for (k, &i) in self.particles.iter().enumerate() {
            let d = Vector3::new(y[i], y[i + 1], y[i + 2]) - Vector3::from(self.centre);
            if d.norm() < self.radius {
                dfdy[9 * k..9 * k + 9].fill(false);
            }
        }
    }
}
