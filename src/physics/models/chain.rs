//! `chain`: particle 0 pinned at the origin, free particles `1..n` of mass `m` starting at
//! `(i·L, 0, 0)` at rest, joined in order by damped springs `(k, L, c)`, under gravity `(0, 0, −g)`.
//!
//! The state lists the free particles `1..n`, each as `x, y, z`; the pin is the fixed end of the
//! first spring. Reference solution: hanging at rest, spring `j` counted from the bottom
//! stretches by `j·m·g/k` (see [`hanging_positions`]).

use crate::error::Result;
use crate::model::drawing::Drawing;
use crate::model::mass::LumpedMass;
use crate::model::params::{ParamSpec, Params};
use crate::model::Model;
use crate::physics::forces::gravity::Gravity;
use crate::physics::forces::spring::{End, Spring, Springs};

pub const SUMMARY: &str = "pinned chain of n particles joined by damped springs, under gravity";

pub const SPECS: [ParamSpec; 6] = [
    ParamSpec::count("n", "10", 1, "free particles"),
    ParamSpec::positive("m", "0.1", "mass of each particle (kg)"),
    ParamSpec::positive("k", "100", "spring stiffness (N/m)"),
    ParamSpec::positive("L", "0.1", "spring rest length and initial spacing (m)"),
    ParamSpec::nonneg("c", "0", "spring damping along the spring (N·s/m)"),
    ParamSpec::nonneg("g", "9.81", "gravity (m/s²)"),
];

/// `3n` dofs; a 3×3 mass diagonal per particle, a 6×6 block per spring (3×3 for the pinned
/// one) in `∂F/∂y` and, when damped, in `∂F/∂ẏ`.
pub fn footprint(p: &Params) -> super::Footprint {
    let n = p.count("n") as f64;
    let springs = 36.0 * (n - 1.0) + 9.0;
    super::Footprint { dofs: 3.0 * n, pattern: 3.0 * n + springs * (1.0 + super::one_if(p.real("c") > 0.0)) }
}

/// Build the chain.
pub fn build(p: &Params) -> Result<Model> {
    let (n, m, k, l, c, g) = (p.count("n"), p.real("m"), p.real("k"), p.real("L"), p.real("c"), p.real("g"));
    let y0: Vec<f64> = (1..=n).flat_map(|i| [i as f64 * l, 0.0, 0.0]).collect();
    let springs = (0..n)
        .map(|i| Spring {
            a: End::Particle(3 * i),
            b: if i == 0 { End::Fixed([0.0; 3]) } else { End::Particle(3 * (i - 1)) },
            k,
            rest: l,
            damping: c,
        })
        .collect();
    let dofs: Vec<usize> = (0..n).map(|i| 3 * i).collect();
    Model::new(
        "chain",
        p.pairs(),
        y0,
        vec![0.0; 3 * n],
        Box::new(LumpedMass::particles3(&vec![m; n])),
        vec![Box::new(Springs::new("springs", springs)), Box::new(Gravity::on_particles(&dofs, &vec![m; n], g))],
        vec![false; 3 * n],
        3,
    )
    .map(|model| {
        // the pin (anchor 0) and the free particles, in order along the chain
        let mut d = Drawing::particles(dofs);
        d.anchors.push([0.0; 3]);
        d.polylines.push((0..=n).collect());
        model.with_drawing(d)
    })
}

/// Equilibrium of the chain hanging straight down from the pin: `z` of free particle `i`
/// (1-based) after springs stretched by `j·m·g/k`, `j` counted from the bottom.
pub fn hanging_positions(n: usize, m: f64, k: f64, l: f64, g: f64) -> Vec<f64> {
    let mut z = 0.0;
    let mut out = Vec::with_capacity(3 * n);
    for i in 1..=n {
        let j = n - i + 1; // spring i carries the particles i..n
        z -= l + j as f64 * m * g / k;
        out.extend_from_slice(&[0.0, 0.0, z]);
    }
    out
}
