//! `cube`: an `n×n×n` jelly cube of particles dropped, tilted, onto the ground `z = 0` (the
//! course notes' cube that blows up under explicit Euler).
//!
//! Particle `(i, j, k)` has index `i + n·j + n²·k` (x fastest) and the state lists particles in
//! that order, each as `x, y, z`. Damped springs `(k, c)` join axis neighbours (structural), face
//! and body diagonals (shear) and particles two apart along an axis (bend), with rest lengths of
//! the undeformed lattice of spacing `a = size/(n − 1)`. Gravity `(0, 0, −g)` and penalty contact
//! with friction ([`GroundContact`]) act on every particle of mass `mass/n³`. The cube starts at
//! rest, undeformed, rotated by `tilt` degrees about the y axis, lowest particle at `height`.

use crate::error::Result;
use crate::model::drawing::Drawing;
use crate::model::force::Force;
use crate::model::mass::LumpedMass;
use crate::model::params::{ParamSpec, Params};
use crate::model::Model;
use crate::physics::forces::contact::GroundContact;
use crate::physics::forces::gravity::Gravity;
use crate::physics::forces::spring::{End, Spring, Springs};

pub const SUMMARY: &str = "n×n×n jelly cube of springs dropped tilted onto the ground (contact + friction)";

pub const SPECS: [ParamSpec; 11] = [
    ParamSpec::count("n", "4", 2, "particles per edge"),
    ParamSpec::positive("size", "0.5", "edge length of the undeformed cube (m)"),
    ParamSpec::positive("mass", "1", "mass of the whole cube, split evenly (kg)"),
    ParamSpec::positive("k", "500", "stiffness of each spring (N/m)"),
    ParamSpec::nonneg("c", "1", "damping along each spring (N·s/m)"),
    ParamSpec::nonneg("g", "9.81", "gravity (m/s²)"),
    ParamSpec::nonneg("height", "0.3", "initial height of the lowest particle above the ground (m)"),
    ParamSpec::real("tilt", "20", "initial rotation about the y axis (degrees)"),
    ParamSpec::positive("k_ground", "1e4", "ground penalty stiffness per particle (N/m)"),
    ParamSpec::nonneg("mu", "0.5", "ground friction coefficient"),
    ParamSpec::positive("friction_eps", "1e-3", "friction regularisation speed ε (m/s)"),
];

const STRUCTURAL: [[i64; 3]; 3] = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
const SHEAR: [[i64; 3]; 10] = [
    [1, 1, 0],
    [1, -1, 0],
    [1, 0, 1],
    [1, 0, -1],
    [0, 1, 1],
    [0, 1, -1],
    [1, 1, 1],
    [1, 1, -1],
    [1, -1, 1],
    [1, -1, -1],
];
const BEND: [[i64; 3]; 3] = [[2, 0, 0], [0, 2, 0], [0, 0, 2]];

/// Particle pairs `(p, q)` of the lattice joined by one of the `offsets`, with the offset.
fn pairs(n: usize, offsets: &[[i64; 3]]) -> Vec<(usize, usize, [i64; 3])> {
    let ni = n as i64;
    let mut out = Vec::new();
    for k in 0..ni {
        for j in 0..ni {
            for i in 0..ni {
                for &o in offsets {
                    let (a, b, c) = (i + o[0], j + o[1], k + o[2]);
                    if (0..ni).contains(&a) && (0..ni).contains(&b) && (0..ni).contains(&c) {
                        out.push(((i + ni * j + ni * ni * k) as usize, (a + ni * b + ni * ni * c) as usize, o));
                    }
                }
            }
        }
    }
    out
}

/// The structural springs' particle pairs (axis neighbours), for rendering the cube's lattice.
pub fn edges(n: usize) -> Vec<(usize, usize)> {
    pairs(n, &STRUCTURAL).into_iter().map(|(p, q, _)| (p, q)).collect()
}

/// Positions `x, y, z` of the undeformed cube, particle order `i + n·j + n²·k`: rotated by `tilt`
/// degrees about the y axis, centred on `x = y = 0`, lowest particle at `z = height`.
pub fn undeformed_positions(n: usize, size: f64, tilt: f64, height: f64) -> Vec<f64> {
    let a = size / (n - 1) as f64;
    let (s, c) = tilt.to_radians().sin_cos();
    let half = 0.5 * size;
    let mut out = Vec::with_capacity(3 * n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let (x, y, z) = (i as f64 * a - half, j as f64 * a - half, k as f64 * a - half);
                out.extend_from_slice(&[c * x + s * z, y, -s * x + c * z]);
            }
        }
    }
    let zmin = out.iter().skip(2).step_by(3).fold(f64::INFINITY, |m, &z| m.min(z));
    out.iter_mut().skip(2).step_by(3).for_each(|z| *z += height - zmin);
    out
}

fn springs(name: &str, n: usize, offsets: &[[i64; 3]], a: f64, k: f64, c: f64) -> Springs {
    let list = pairs(n, offsets)
        .into_iter()
        .map(|(p, q, o)| Spring {
            a: End::Particle(3 * p),
            b: End::Particle(3 * q),
            k,
            rest: a * ((o[0] * o[0] + o[1] * o[1] + o[2] * o[2]) as f64).sqrt(),
            damping: c,
        })
        .collect();
    Springs::new(name, list)
}

/// `3n³` dofs; per spring (structural, shear, bend: counted on the lattice) a 6×6 block in
/// `∂F/∂y` and, when damped, `∂F/∂ẏ`; a 3×3 contact block per particle in both; the mass diagonal.
pub fn footprint(p: &Params) -> super::Footprint {
    let n = p.count("n") as f64;
    let np = n * n * n;
    let (m1, m2) = (n - 1.0, (n - 2.0).max(0.0));
    let springs = 3.0 * n * n * m1 + 6.0 * n * m1 * m1 + 4.0 * m1 * m1 * m1 + 3.0 * n * n * m2;
    let pattern = 3.0 * np + 18.0 * np + 36.0 * springs * (1.0 + super::one_if(p.real("c") > 0.0));
    super::Footprint { dofs: 3.0 * np, pattern }
}

/// Build the cube.
pub fn build(p: &Params) -> Result<Model> {
    let (n, size, mass, k, c, g) =
        (p.count("n"), p.real("size"), p.real("mass"), p.real("k"), p.real("c"), p.real("g"));
    let np = n * n * n;
    let a = size / (n - 1) as f64;
    let masses = vec![mass / np as f64; np];
    let dofs: Vec<usize> = (0..np).map(|i| 3 * i).collect();
    let forces: Vec<Box<dyn Force>> = vec![
        Box::new(springs("structural springs", n, &STRUCTURAL, a, k, c)),
        Box::new(springs("shear springs", n, &SHEAR, a, k, c)),
        Box::new(springs("bend springs", n, &BEND, a, k, c)),
        Box::new(Gravity::on_particles(&dofs, &masses, g)),
        Box::new(GroundContact {
            epsilon: p.real("friction_eps"),
            ..GroundContact::new(dofs.clone(), 0.0, p.real("k_ground"), p.real("mu"))
        }),
    ];
    Model::new(
        "cube",
        p.pairs(),
        undeformed_positions(n, size, p.real("tilt"), p.real("height")),
        vec![0.0; 3 * np],
        Box::new(LumpedMass::particles3(&masses)),
        forces,
        vec![false; 3 * np],
        3,
    )
    .map(|model| {
        // every spring (structural, shear, bend) as a 2-point line between its particles
        let mut d = Drawing::particles(dofs);
        d.polylines = [&STRUCTURAL[..], &SHEAR[..], &BEND[..]]
            .iter()
            .flat_map(|o| pairs(n, o))
            .map(|(p, q, _)| vec![p, q])
            .collect();
        model.with_drawing(d)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, SymmetricEigen};

    fn cube(overrides: &[(&str, &str)]) -> Model {
        let o: Vec<(String, String)> = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        crate::physics::models::build("cube", &o).unwrap()
    }

    fn counts(n: usize) -> Vec<usize> {
        [&STRUCTURAL[..], &SHEAR[..], &BEND[..]].iter().map(|o| pairs(n, o).len()).collect()
    }

    #[test]
    fn spring_counts_match_hand_count() {
        // n = 2: 12 cube edges; shear 6 faces × 2 diagonals + 4 body diagonals = 16; no bend.
        // All 28 = C(8, 2) pairs of corners are joined exactly once.
        assert_eq!(counts(2), vec![12, 16, 0]);
        // n = 3: structural 3 axes × 2 per line × 9 lines = 54; face diagonals 3 orientations ×
        // 3 planes × 4 squares × 2 = 72, body diagonals 8 cells × 4 = 32, shear 104; bend 3 × 9 = 27.
        assert_eq!(counts(3), vec![54, 104, 27]);
        assert_eq!(edges(3).len(), 54);
        let m = cube(&[("n", "3")]);
        let names: Vec<&str> = m.forces.iter().map(|f| f.name()).collect();
        assert_eq!(names, ["structural springs", "shear springs", "bend springs", "gravity", "ground contact"]);
        assert_eq!(m.ndof(), 81);
    }

    #[test]
    fn initial_state_feels_only_gravity_and_has_the_right_mass_and_energy() {
        let (mass, g, height) = (1.0, 9.81, 0.3);
        let m = cube(&[]);
        let np = m.ndof() / 3;
        let total_mass: f64 = m.mass.lumped().unwrap().iter().sum::<f64>() / 3.0;
        assert!((total_mass - mass).abs() < 1e-12);
        let mut f = vec![0.0; m.ndof()];
        m.force(&m.y0, &m.v0, 0.0, &mut f);
        for p in 0..np {
            let want = [0.0, 0.0, -mass * g / np as f64];
            for r in 0..3 {
                assert!((f[3 * p + r] - want[r]).abs() < 1e-9, "particle {p}: {:?}", &f[3 * p..3 * p + 3]);
            }
        }
        let fz: f64 = f.iter().skip(2).step_by(3).sum();
        assert!((fz + mass * g).abs() < 1e-9);
        let zmin = m.y0.iter().skip(2).step_by(3).fold(f64::INFINITY, |a, &z| a.min(z));
        assert!((zmin - height).abs() < 1e-12);
        let zcom = m.y0.iter().skip(2).step_by(3).sum::<f64>() / np as f64;
        assert!((m.potential_energy(&m.y0) - mass * g * zcom).abs() < 1e-9);
        assert_eq!(m.kinetic_energy(&m.y0, &m.v0), 0.0);
    }

    /// Highest natural frequency `ω_max = √λ_max(M⁻¹·K)`, `K = −∂F/∂y` at rest in state `y`.
    fn omega_max(m: &Model, y: &[f64]) -> f64 {
        let n = m.ndof();
        let mut k = DMatrix::<f64>::zeros(n, n);
        let v = vec![0.0; n];
        for f in &m.forces {
            let (mut py, mut pv) = (Vec::new(), Vec::new());
            f.jacobian_pattern(&mut py, &mut pv);
            let (mut jy, mut jv) = (vec![0.0; py.len()], vec![0.0; pv.len()]);
            f.jacobians(y, &v, 0.0, &mut jy, &mut jv);
            for (&(r, c), x) in py.iter().zip(&jy) {
                k[(r, c)] -= x;
            }
        }
        let w: Vec<f64> = m.mass.lumped().unwrap().iter().map(|x| 1.0 / x.sqrt()).collect();
        let a = DMatrix::from_fn(n, n, |r, c| w[r] * k[(r, c)] * w[c]);
        let asym = (&a - a.transpose()).abs().max();
        assert!(asym < 1e-9 * a.abs().max(), "K not symmetric at rest: {asym:e}");
        SymmetricEigen::new(a).eigenvalues.max().sqrt()
    }

    #[test]
    fn explicit_euler_limit_is_below_the_demo_step() {
        let m = cube(&[]);
        let air = omega_max(&m, &m.y0);
        // Upper bound with contact: the whole undeformed cube sunk below the ground, so every
        // particle's contact spring adds k_ground to its z stiffness.
        let pressed = undeformed_positions(4, 0.5, 0.0, -0.51);
        let ground = omega_max(&m, &pressed);
        println!(
            "cube ω_max = {air:.1} rad/s (2/ω = {:.3e} s); in contact {ground:.1} rad/s (2/ω = {:.3e} s)",
            2.0 / air,
            2.0 / ground
        );
        for w in [air, ground] {
            assert!(2.0 / w < 1e-2 && 2.0 / w > 1e-4, "2/ω_max = {:e}", 2.0 / w);
        }
        assert!(ground >= air);
    }

    #[test]
    fn model_jacobians_match_central_differences_in_contact() {
        let m = cube(&[("n", "2"), ("tilt", "10"), ("height", "0")]);
        let n = m.ndof();
        // Deformed, sinking 1 cm, sliding: every term active, no particle within 1e-4 of a kink.
        let y: Vec<f64> =
            (0..n).map(|i| m.y0[i] + 0.01 * (1.3 * i as f64).sin() - if i % 3 == 2 { 0.01 } else { 0.0 }).collect();
        let v: Vec<f64> = (0..n).map(|i| 0.5 * (0.7 * i as f64 + 0.3).cos()).collect();
        assert!(y.iter().skip(2).step_by(3).all(|z| z.abs() > 1e-4) && y.iter().skip(2).step_by(3).any(|&z| z < 0.0));
        let (mut ay, mut av) = (DMatrix::<f64>::zeros(n, n), DMatrix::<f64>::zeros(n, n));
        for f in &m.forces {
            let (mut py, mut pv) = (Vec::new(), Vec::new());
            f.jacobian_pattern(&mut py, &mut pv);
            let (mut jy, mut jv) = (vec![0.0; py.len()], vec![0.0; pv.len()]);
            f.jacobians(&y, &v, 0.0, &mut jy, &mut jv);
            py.iter().zip(&jy).for_each(|(&(r, c), x)| ay[(r, c)] += x);
            pv.iter().zip(&jv).for_each(|(&(r, c), x)| av[(r, c)] += x);
        }
        // δ = 1e-6: truncation δ²·|F'''| (|u| ≳ 0.1 ≫ ε, so F''' is moderate) and round-off
        // 1e-16·|F|/δ both ≲ 1e-8, against entries of order k_c = 1e4.
        let d = 1e-6;
        let (mut fy, mut fv) = (DMatrix::<f64>::zeros(n, n), DMatrix::<f64>::zeros(n, n));
        let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
        for c in 0..n {
            for (wrt_v, out) in [(false, &mut fy), (true, &mut fv)] {
                let (mut yp, mut ym, mut vp, mut vm) = (y.clone(), y.clone(), v.clone(), v.clone());
                if wrt_v {
                    vp[c] += d;
                    vm[c] -= d;
                } else {
                    yp[c] += d;
                    ym[c] -= d;
                }
                m.force(&yp, &vp, 0.0, &mut fp);
                m.force(&ym, &vm, 0.0, &mut fm);
                for r in 0..n {
                    out[(r, c)] = (fp[r] - fm[r]) / (2.0 * d);
                }
            }
        }
        let (ey, ev) = ((&ay - &fy).abs().max(), (&av - &fv).abs().max());
        assert!(ey < 1e-6 * fy.abs().max(), "dF/dy error {ey:e}");
        assert!(ev < 1e-6 * fv.abs().max().max(1.0), "dF/dv error {ev:e}");
        assert!(!m.symmetric());
    }
}
