//! Damped springs between particles (or between a particle and a fixed anchor point).
//!
//! For a spring from end `a` to end `b` with `d = x_a − x_b`, `ℓ = |d|`, `d̂ = d/ℓ`, `u = ẋ_a − ẋ_b`:
//!
//! ```text
//! F_a = −k·(ℓ − L)·d̂ − c·(u·d̂)·d̂ ,   F_b = −F_a ,   U = ½·k·(ℓ − L)²
//! ∂F_a/∂x_a = −k·[d̂d̂ᵀ + (1 − L/ℓ)·(I − d̂d̂ᵀ)] − (c/ℓ)·[d̂·uᵀ·P + (u·d̂)·P],   P = I − d̂d̂ᵀ
//! ∂F_a/∂ẋ_a = −c·d̂d̂ᵀ
//! ```
//! and the other blocks follow from `F_b = −F_a` and `∂/∂x_b = −∂/∂x_a`. The damping term of
//! `∂F/∂x` is exact (it is not symmetric, so a damped spring set reports `symmetric() == false`;
//! Baraff & Witkin 1998 §5 drop it to keep the system symmetric).

use super::Force;
use nalgebra::{Matrix3, Vector3};

/// One end of a spring: a particle (index of its `x` degree of freedom) or a fixed point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum End {
    /// A particle whose position is `y[dof..dof + 3]`.
    Particle(usize),
    /// A point that never moves.
    Fixed([f64; 3]),
}

/// One spring: its ends, stiffness `k` (N/m), rest length `L` (m) and damping `c` (N·s/m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spring {
    pub a: End,
    pub b: End,
    pub k: f64,
    pub rest: f64,
    pub damping: f64,
}

/// A set of damped springs: one force term of a model.
#[derive(Debug, Clone, PartialEq)]
pub struct Springs {
    name: String,
    springs: Vec<Spring>,
}

impl Springs {
    /// A named set of springs ("structural springs", ...).
    pub fn new(name: &str, springs: Vec<Spring>) -> Springs {
        Springs { name: name.to_string(), springs }
    }

    /// The springs in the set.
    pub fn springs(&self) -> &[Spring] {
        &self.springs
    }

    /// Whether any spring is damped (otherwise `∂F/∂ẏ = 0` and no entries are declared for it).
    fn damped(&self) -> bool {
        self.springs.iter().any(|s| s.damping != 0.0)
    }
}

fn position(end: End, y: &[f64]) -> Vector3<f64> {
    match end {
        End::Particle(i) => Vector3::new(y[i], y[i + 1], y[i + 2]),
        End::Fixed(p) => Vector3::from(p),
    }
}

fn velocity(end: End, v: &[f64]) -> Vector3<f64> {
    match end {
        End::Particle(i) => Vector3::new(v[i], v[i + 1], v[i + 2]),
        End::Fixed(_) => Vector3::zeros(),
    }
}

fn add3(f: &mut [f64], end: End, x: Vector3<f64>) {
    if let End::Particle(i) = end {
        f[i] += x.x;
        f[i + 1] += x.y;
        f[i + 2] += x.z;
    }
}

/// The particle ends of a spring with the sign of their block: `∂F_p/∂x_q = s_p·s_q·∂F_a/∂x_a`.
fn signed_ends(s: &Spring) -> impl Iterator<Item = (usize, f64)> {
    let a = match s.a {
        End::Particle(i) => Some((i, 1.0)),
        End::Fixed(_) => None,
    };
    let b = match s.b {
        End::Particle(i) => Some((i, -1.0)),
        End::Fixed(_) => None,
    };
    a.into_iter().chain(b)
}

/// Force on end `a` alone (the cheap path for force evaluations).
fn spring_force(s: &Spring, y: &[f64], v: &[f64]) -> Option<Vector3<f64>> {
    let d = position(s.a, y) - position(s.b, y);
    let l = d.norm();
    if l <= f64::MIN_POSITIVE {
        return None;
    }
    let n = d / l;
    let mut f = -s.k * (l - s.rest) * n;
    if s.damping != 0.0 {
        f -= s.damping * (velocity(s.a, v) - velocity(s.b, v)).dot(&n) * n;
    }
    Some(f)
}

/// Force on end `a` and the blocks `∂F_a/∂x_a`, `∂F_a/∂ẋ_a`.
fn spring_terms(s: &Spring, y: &[f64], v: &[f64]) -> Option<(Vector3<f64>, Matrix3<f64>, Matrix3<f64>)> {
    let d = position(s.a, y) - position(s.b, y);
    let l = d.norm();
    if l <= f64::MIN_POSITIVE {
        return None; // coincident ends: direction undefined, no force
    }
    let n = d / l;
    let u = velocity(s.a, v) - velocity(s.b, v);
    let un = u.dot(&n);
    let f = -s.k * (l - s.rest) * n - s.damping * un * n;
    let nn = n * n.transpose();
    let p = Matrix3::identity() - nn;
    let mut kx = -s.k * (nn + (1.0 - s.rest / l) * p);
    let mut kv = Matrix3::zeros();
    if s.damping != 0.0 {
        kx -= (s.damping / l) * (n * (u.transpose() * p) + un * p);
        kv = -s.damping * nn;
    }
    Some((f, kx, kv))
}

impl Force for Springs {
    fn name(&self) -> &str {
        &self.name
    }

    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        let damped = self.damped();
        for s in &self.springs {
            for (p, _) in signed_ends(s) {
                for (q, _) in signed_ends(s) {
                    for c in 0..3 {
                        for r in 0..3 {
                            dfdy.push((p + r, q + c));
                            if damped {
                                dfdv.push((p + r, q + c));
                            }
                        }
                    }
                }
            }
        }
    }

    fn add_force(&self, y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        for s in &self.springs {
            if let Some(fa) = spring_force(s, y, v) {
                add3(f, s.a, fa);
                add3(f, s.b, -fa);
            }
        }
    }

    fn jacobians(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        let damped = self.damped();
        let mut k = 0;
        for s in &self.springs {
            let (_, kx, kv) = spring_terms(s, y, v).unwrap_or((Vector3::zeros(), Matrix3::zeros(), Matrix3::zeros()));
            for (_, sp) in signed_ends(s) {
                for (_, sq) in signed_ends(s) {
                    let sign = sp * sq;
                    for c in 0..3 {
                        for r in 0..3 {
                            dfdy[k] = sign * kx[(r, c)];
                            if damped {
                                dfdv[k] = sign * kv[(r, c)];
                            }
                            k += 1;
                        }
                    }
                }
            }
        }
    }

    fn potential(&self, y: &[f64]) -> Option<f64> {
        Some(
            self.springs
                .iter()
                .map(|s| {
                    let stretch = (position(s.a, y) - position(s.b, y)).norm() - s.rest;
                    0.5 * s.k * stretch * stretch
                })
                .sum(),
        )
    }

    fn symmetric(&self) -> bool {
        self.springs.iter().all(|s| s.damping == 0.0)
    }
}
