//! Newton's stopping rules (static equilibrium and every implicit stage) are relative to the
//! problem's own force scale, so the answer does not depend on units, a real hair's nanonewton
//! load is never taken for converged before an iteration, and a stiff rod stops at its round-off
//! floor instead of failing.

use pbm_testbed::driver::{self, RunConfig};
use pbm_testbed::forces::Force;
use pbm_testbed::integrators::{self, NewtonSettings};
use pbm_testbed::mass::LumpedMass;
use pbm_testbed::models;
use pbm_testbed::statics::{self, Equilibrium, StaticSettings};
use pbm_testbed::Model;

fn pairs(set: &[(&str, &str)]) -> Vec<(String, String)> {
    set.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect()
}

/// A force multiplied by a constant `s` (its value, Jacobians and potential).
struct Scaled {
    inner: Box<dyn Force>,
    s: f64,
}

impl Force for Scaled {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        self.inner.jacobian_pattern(dfdy, dfdv)
    }
    fn add_force(&self, y: &[f64], v: &[f64], t: f64, f: &mut [f64]) {
        let mut own = vec![0.0; f.len()];
        self.inner.add_force(y, v, t, &mut own);
        for (f, x) in f.iter_mut().zip(&own) {
            *f += self.s * x;
        }
    }
    fn jacobians(&self, y: &[f64], v: &[f64], t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        self.inner.jacobians(y, v, t, dfdy, dfdv);
        dfdy.iter_mut().chain(dfdv.iter_mut()).for_each(|x| *x *= self.s);
    }
    fn potential(&self, y: &[f64]) -> Option<f64> {
        self.inner.potential(y).map(|u| self.s * u)
    }
    fn symmetric(&self) -> bool {
        self.inner.symmetric()
    }
    fn energy_merit(&self) -> bool {
        self.inner.energy_merit()
    }
}

/// `model` with every force multiplied by `s`.
fn scaled(mut model: Model, s: f64) -> Model {
    model.forces = std::mem::take(&mut model.forces)
        .into_iter()
        .map(|inner| Box::new(Scaled { inner, s }) as Box<dyn Force>)
        .collect();
    model
}

fn solve(model: &Model) -> Equilibrium {
    statics::solve(model, &StaticSettings::default()).unwrap_or_else(|e| panic!("{}: {e}", model.name))
}

/// The worst difference of two equilibria relative to the larger displacement from the start.
fn shape_difference(model: &Model, a: &Equilibrium, b: &Equilibrium) -> f64 {
    let moved = a.x.iter().zip(&model.y0).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    a.x.iter().zip(&b.x).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / moved
}

#[test]
fn equilibria_keep_their_shape_when_every_force_is_scaled_by_1e_minus_8_and_by_1e8() {
    let cases: [(&str, &[(&str, &str)]); 5] = [
        ("strand", &[("kind", "super-helix"), ("length", "0.05")]),
        ("strand", &[("kind", "rod"), ("length", "0.05")]),
        ("strand", &[("kind", "rod"), ("E", "3e13")]),
        ("cloth", &[("n", "6")]),
        ("chain", &[]),
    ];
    for (name, set) in cases {
        let build = || models::build(name, &pairs(set)).unwrap();
        let model = build();
        let reference = solve(&model);
        assert!(reference.converged && reference.iterations > 0, "{name} {set:?}: {reference:?}");
        for s in [1e-8, 1e8] {
            let eq = solve(&scaled(build(), s));
            let diff = shape_difference(&model, &reference, &eq);
            println!(
                "{name} {set:?} ×{s:e}: {} iterations (reference {}), shape difference {diff:.2e}",
                eq.iterations, reference.iterations
            );
            // the residual scale follows the forces
            let ratio = eq.residual_scale / (s * reference.residual_scale);
            assert!((ratio - 1.0).abs() < 1e-6, "{name} ×{s:e}: residual scale ratio {ratio}");
            assert!(diff <= 1e-9, "{name} {set:?} ×{s:e}: shape differs by {diff:e} of the displacement");
        }
    }
}

/// A 1 cm real hair (r = 50 µm, E = 3 GPa, ρ = 1300 kg/m³) weighs ~1e-6 N: the fixed absolute
/// test `‖F‖ ≤ 1e-9` took its straight start as converged. Now Newton iterates, and the tip drop
/// matches the small-deflection cantilever `w·L⁴/(8·EI)` (`w·L³/EI` ≈ 0.007, so the nonlinear
/// correction is below 0.1 %) within the discretisation error (`L²/(3N²)`-like, 2e-4 at 40).
#[test]
fn a_real_hair_sags_under_its_weight_instead_of_staying_straight() {
    for n in ["10", "40"] {
        let set = [
            ("kind", "super-helix"),
            ("length", "0.01"),
            ("elements", n),
            ("radius", "50e-6"),
            ("E", "3e9"),
            ("rho", "1300"),
            ("g", "9.81"),
        ];
        let model = models::build("strand", &pairs(&set)).unwrap();
        let eq = solve(&model);
        assert!(eq.iterations > 0 && eq.converged);
        let drop = -models::strand::tip(&model, &eq.x).unwrap()[2];
        let (r, e, rho, g, l) = (50e-6f64, 3e9, 1300.0, 9.81, 0.01f64);
        let (w, ei) = (rho * std::f64::consts::PI * r * r * g, e * std::f64::consts::PI * r.powi(4) / 4.0);
        let linear = w * l.powi(4) / (8.0 * ei);
        let err = (drop - linear).abs() / linear;
        println!(
            "N = {n}: tip drop {drop:.6e} m against w·L⁴/(8EI) = {linear:.6e} m ({err:.2e}), {} iterations",
            eq.iterations
        );
        assert!(err < 5e-3, "tip drop {drop:e} against {linear:e}");
    }
}

/// The start is accepted without an iteration only when it already balances: a straight strand
/// without gravity is at rest (0 iterations); with gravity it is not.
#[test]
fn the_start_is_accepted_without_an_iteration_only_when_it_balances() {
    let rest = solve(&models::build("strand", &pairs(&[("kind", "super-helix"), ("g", "0")])).unwrap());
    assert_eq!(rest.iterations, 0);
    assert_eq!(rest.residual, 0.0);
    for kind in ["super-helix", "rod"] {
        let loaded = solve(&models::build("strand", &pairs(&[("kind", kind), ("length", "0.01")])).unwrap());
        assert!(loaded.iterations > 0, "{kind}: {loaded:?}");
        // the rod's stiff stretch puts its round-off floor at ~1e-6 of its weight (measured
        // 1.4e-6); the residual it reaches is far below (8e-8)
        assert!(
            loaded.residual <= loaded.tolerance && loaded.residual < 1e-6 * loaded.residual_scale,
            "{kind}: {loaded:?}"
        );
    }
}

/// A frictionless body on the ground can slide freely: the static solve must not walk off along
/// that null space (it once ended 1e10 m away, "converged" at the round-off floor there).
#[test]
fn a_free_body_on_the_ground_comes_to_rest_near_where_it_started() {
    let model = models::build("cube", &pairs(&[("n", "3")])).unwrap();
    let eq = solve(&model);
    let far = eq.x.iter().zip(&model.y0).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    assert!(far < 1.0, "moved {far} m");
    assert!(eq.residual <= 1e-9 * eq.residual_scale, "{eq:?}");
}

/// `steps` backward-Euler steps of `model` from its start with Newton `settings`: the final `y`
/// and the total Newton iterations.
fn backward_euler(model: &Model, settings: NewtonSettings, h: f64, steps: usize) -> (Vec<f64>, usize) {
    let integ = integrators::by_name("backward-euler", settings).unwrap();
    let cfg = RunConfig { newton: settings, ..RunConfig::new(h, steps) };
    let out = driver::run(model, integ.as_ref(), &cfg, &mut []).unwrap();
    (out.state.y, out.stats.newton_iterations)
}

fn rod_hair() -> Model {
    models::build("strand", &pairs(&[("kind", "rod")])).unwrap()
}

/// A 10 cm real hair (rod, 10 elements) falling from straight under backward Euler at h = 1 ms:
/// its impulses are ~1e-10 N·s, so the old absolute test (‖r‖ ≤ 1e-12 + 1e-9·‖r₁‖) stopped
/// Newton at about 1 % of the step's impulse. With the relative rule the default settings agree
/// with Newton run to its round-off floor (`rel_tol = 0`) to 1e-7 of the motion, and the same
/// hair with every force and mass ×10⁸ (the same motion) gives the same states to 1e-9.
#[test]
fn backward_euler_on_a_real_hair_converges_whatever_the_units() {
    let (h, steps) = (1e-3, 20);
    let model = rod_hair();
    let moved = |y: &[f64]| y.iter().zip(&model.y0).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    let differ = |a: &[f64], b: &[f64]| a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    let (y, its) = backward_euler(&model, NewtonSettings::default(), h, steps);
    let (floor, floor_its) =
        backward_euler(&model, NewtonSettings { rel_tol: 0.0, ..NewtonSettings::default() }, h, steps);
    let scale = moved(&floor);
    let err = differ(&y, &floor) / scale;
    println!("default: {its} Newton iterations, {err:.2e} of the motion ({scale:.3e} m) from the floor's ({floor_its} iterations)");
    assert!(err <= 1e-7, "default settings {err:e} of the motion away from the converged steps");
    let old = NewtonSettings { abs_tol: 1e-12, ..NewtonSettings::default() };
    let (y_old, its_old) = backward_euler(&model, old, h, steps);
    let err_old = differ(&y_old, &floor) / scale;
    println!("old absolute test: {its_old} iterations, {err_old:.2e} of the motion");
    assert!(err_old > 10.0 * err, "the old absolute test should stop early on a real hair");
    for s in [1e-8, 1e8] {
        let mut big = scaled(rod_hair(), s);
        let diagonal: Vec<f64> = big.mass.lumped().expect("the rod's mass is lumped").iter().map(|m| s * m).collect();
        big.mass = Box::new(LumpedMass { diagonal });
        let (ys, its_s) = backward_euler(&big, NewtonSettings::default(), h, steps);
        let d = differ(&ys, &y) / scale;
        println!("×{s:e}: {its_s} iterations, {d:.2e} of the motion");
        assert!(d <= 1e-9, "×{s:e}: {d:e}");
    }
}
