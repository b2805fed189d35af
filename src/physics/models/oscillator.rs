//! `oscillator`: one degree of freedom, `m·ẍ = −k·x − c·ẋ`, `U = ½·k·x²`.
//!
//! Reference solution (underdamped, `ζ = c/(2√(km)) < 1`): `x(t) = e^{−ζωt}·(A·cos ω_d t + B·sin ω_d t)`
//! with `ω = √(k/m)`, `ω_d = ω√(1−ζ²)`, `A = x₀`, `B = (v₀ + ζω·x₀)/ω_d` (see [`exact`]).

use crate::error::Result;
use crate::model::drawing::{Drawing, Points};
use crate::model::mass::LumpedMass;
use crate::model::params::{ParamSpec, Params};
use crate::model::Model;
use crate::physics::forces::linear::LinearSpring;

pub const SUMMARY: &str = "1-dof linear oscillator m·ẍ = −k·x − c·ẋ";

pub const SPECS: [ParamSpec; 5] = [
    ParamSpec::positive("m", "1", "mass (kg)"),
    ParamSpec::positive("k", "100", "stiffness (N/m)"),
    ParamSpec::nonneg("c", "0", "damping (N·s/m)"),
    ParamSpec::real("x0", "1", "initial position (m)"),
    ParamSpec::real("v0", "0", "initial velocity (m/s)"),
];

/// One dof; the mass, `∂F/∂y` and `∂F/∂ẏ` entries of the spring.
pub fn footprint(_p: &Params) -> super::Footprint {
    super::Footprint { dofs: 1.0, pattern: 3.0 }
}

/// Build the oscillator.
pub fn build(p: &Params) -> Result<Model> {
    let (m, k, c) = (p.real("m"), p.real("k"), p.real("c"));
    Model::new(
        "oscillator",
        p.pairs(),
        vec![p.real("x0")],
        vec![p.real("v0")],
        Box::new(LumpedMass { diagonal: vec![m] }),
        vec![Box::new(LinearSpring { dof: 0, k, c, rest: 0.0 })],
        vec![false],
        1,
    )
    .map(|m| m.with_drawing(drawing()))
}

/// The mass at `(x, 0, 0)` and the spring's anchor at the origin, joined by a line.
fn drawing() -> Drawing {
    Drawing {
        anchors: vec![[0.0; 3]],
        points: Points::Computed { count: 1, fill: Box::new(|y, out| out[0] = [y[0], 0.0, 0.0]) },
        polylines: vec![vec![0, 1]],
        triangles: Vec::new(),
    }
}

/// The exact solution `(x(t), ẋ(t))` for any damping (under-, critically or over-damped).
pub fn exact(m: f64, k: f64, c: f64, x0: f64, v0: f64, t: f64) -> (f64, f64) {
    // Roots of m·s² + c·s + k = 0, handled in complex arithmetic so all regimes share one formula.
    use nalgebra::Complex;
    let disc = Complex::new(c * c - 4.0 * m * k, 0.0).sqrt();
    let s1 = (-c + disc) / (2.0 * m);
    let s2 = (-c - disc) / (2.0 * m);
    if (s1 - s2).norm() < 1e-12 * (1.0 + s1.norm()) {
        // critical damping: x = (x0 + (v0 − s·x0)·t)·e^{st}
        let s = s1.re;
        let b = v0 - s * x0;
        let e = (s * t).exp();
        return ((x0 + b * t) * e, (b + s * (x0 + b * t)) * e);
    }
    // x = a·e^{s1 t} + b·e^{s2 t} with a + b = x0, a·s1 + b·s2 = v0
    let b = (v0 - s1 * x0) / (s2 - s1);
    let a = x0 - b;
    let e1 = (s1 * t).exp();
    let e2 = (s2 * t).exp();
    ((a * e1 + b * e2).re, (a * s1 * e1 + b * s2 * e2).re)
}

#[cfg(test)]
mod tests {
    use super::exact;

    #[test]
    fn exact_solution_satisfies_the_ode_and_initial_conditions() {
        for &(m, k, c) in &[(1.0, 100.0, 0.0), (1.0, 100.0, 2.0), (1.0, 100.0, 20.0), (2.0, 50.0, 40.0)] {
            let (x, v) = exact(m, k, c, 1.0, 0.5, 0.0);
            assert!((x - 1.0).abs() < 1e-12 && (v - 0.5).abs() < 1e-12);
            // residual of m·ẍ + c·ẋ + k·x via central differences of the velocity
            let (t, e) = (0.37, 1e-5);
            let (x1, v1) = exact(m, k, c, 1.0, 0.5, t);
            let a = (exact(m, k, c, 1.0, 0.5, t + e).1 - exact(m, k, c, 1.0, 0.5, t - e).1) / (2.0 * e);
            assert!((m * a + c * v1 + k * x1).abs() < 1e-5 * k, "m={m} k={k} c={c}");
        }
    }
}
