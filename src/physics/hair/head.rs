//! The head: a sphere of radius `R` centred at the origin at rest, moved rigidly by a scripted
//! rotation `R(t)` about the neck pivot `o = (0, 0, −R)`: `x(t) = o + R(t)·(x_ref − o)`, surface
//! velocity `ẋ = ω(t) × (x − o)` with `ω = θ̇(t)·a`.
//!
//! Motions (after a still start of `t_start` seconds, so the hair settles first; `s = t − t_start`):
//! `turn`: yaw about `+z`, `θ = 1.0·sin²(πs/2)` (to the side and back every 2 s);
//! `nod`: pitch about `+y`, `θ = 0.35·sin(2πs)·σ(s)`; `shake`: yaw, `θ = 0.6·sin(2πs/0.8)·σ(s)`,
//! with `σ(s) = min(1, s/0.5)²` easing the oscillations in. The face looks along `+x`.

use crate::error::{PbmError, Result};

/// A scripted motion of the head.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    None,
    Turn,
    Nod,
    Shake,
}

impl Motion {
    /// The motion called `name` (`none`, `turn`, `nod`, `shake`).
    pub fn parse(name: &str) -> Result<Motion> {
        Ok(match name {
            "none" => Motion::None,
            "turn" => Motion::Turn,
            "nod" => Motion::Nod,
            "shake" => Motion::Shake,
            _ => {
                return Err(PbmError::UnknownName {
                    kind: "head motion",
                    name: name.to_string(),
                    known: "none, turn, nod, shake".into(),
                })
            }
        })
    }
}

/// The head's geometry and its scripted rigid motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Head {
    /// Sphere radius `R` (m); the centre is at the origin at rest.
    pub radius: f64,
    pub motion: Motion,
    /// Time the motion starts (s).
    pub t_start: f64,
}

impl Head {
    /// The neck pivot `o = (0, 0, −R)`.
    pub fn pivot(&self) -> [f64; 3] {
        [0.0, 0.0, -self.radius]
    }

    /// Rotation axis (unit) and angle `θ(t)`.
    pub fn angle(&self, t: f64) -> ([f64; 3], f64) {
        let s = (t - self.t_start).max(0.0);
        let ease = (s / 0.5).min(1.0).powi(2);
        let pi = std::f64::consts::PI;
        match self.motion {
            Motion::None => ([0.0, 0.0, 1.0], 0.0),
            Motion::Turn => ([0.0, 0.0, 1.0], 1.0 * (pi * s / 2.0).sin().powi(2)),
            Motion::Nod => ([0.0, 1.0, 0.0], 0.35 * (2.0 * pi * s).sin() * ease),
            Motion::Shake => ([0.0, 0.0, 1.0], 0.6 * (2.0 * pi * s / 0.8).sin() * ease),
        }
    }

    /// Rotation matrix `R(t)` (row-major), by Rodrigues' formula.
    pub fn rotation(&self, t: f64) -> [[f64; 3]; 3] {
        let (a, th) = self.angle(t);
        rotation(a, th)
    }

    /// Angular velocity `ω(t) = θ̇·a` (central difference of `θ`, step 1e-5 s: error ≈ 1e-10·θ‴).
    pub fn omega(&self, t: f64) -> [f64; 3] {
        let d = 1e-5;
        let (a, p) = self.angle(t + d);
        let (_, m) = self.angle(t - d);
        let w = (p - m) / (2.0 * d);
        [a[0] * w, a[1] * w, a[2] * w]
    }

    /// Where the head-fixed point `x_ref` (given at rest) is at time `t`.
    pub fn transform(&self, rot: &[[f64; 3]; 3], x_ref: [f64; 3]) -> [f64; 3] {
        let o = self.pivot();
        let d = [x_ref[0] - o[0], x_ref[1] - o[1], x_ref[2] - o[2]];
        let r = mat_vec(rot, d);
        [o[0] + r[0], o[1] + r[1], o[2] + r[2]]
    }

    /// The sphere's centre at time `t`.
    pub fn centre(&self, t: f64) -> [f64; 3] {
        self.transform(&self.rotation(t), [0.0; 3])
    }
}

/// `R·v`.
pub fn mat_vec(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

/// Rotation by `theta` about the unit axis `a`: `R = cos θ·I + sin θ·[a]× + (1 − cos θ)·aaᵀ`.
pub fn rotation(a: [f64; 3], theta: f64) -> [[f64; 3]; 3] {
    let (s, c) = theta.sin_cos();
    let k = 1.0 - c;
    [
        [c + k * a[0] * a[0], k * a[0] * a[1] - s * a[2], k * a[0] * a[2] + s * a[1]],
        [k * a[1] * a[0] + s * a[2], c + k * a[1] * a[1], k * a[1] * a[2] - s * a[0]],
        [k * a[2] * a[0] - s * a[1], k * a[2] * a[1] + s * a[0], c + k * a[2] * a[2]],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_is_orthonormal_and_omega_matches_the_motion_of_points() {
        let h = Head { radius: 0.1, motion: Motion::Shake, t_start: 0.2 };
        let t = 0.9;
        let r = h.rotation(t);
        for i in 0..3 {
            for j in 0..3 {
                let d: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-14);
            }
        }
        // ẋ of a head-fixed point by differences of positions equals ω × (x − o)
        let xr = [0.05, -0.07, 0.04];
        let e = 1e-6;
        let (xp, xm) = (h.transform(&h.rotation(t + e), xr), h.transform(&h.rotation(t - e), xr));
        let x = h.transform(&r, xr);
        let w = h.omega(t);
        let o = h.pivot();
        let d = [x[0] - o[0], x[1] - o[1], x[2] - o[2]];
        let cross = [w[1] * d[2] - w[2] * d[1], w[2] * d[0] - w[0] * d[2], w[0] * d[1] - w[1] * d[0]];
        for k in 0..3 {
            assert!(((xp[k] - xm[k]) / (2.0 * e) - cross[k]).abs() < 1e-7);
        }
        assert!(Motion::parse("wiggle").is_err());
    }
}
