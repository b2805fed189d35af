//! Contact of the cloth with the sphere and the ground at `h = 1/60`: the semi-implicit drape
//! settles without jitter and without sinking into the sphere; backward Euler's Newton on the
//! drape fails with a typed error, for the measured reason below.

use pbm_testbed::driver::{self, EnergyRecorder, RunConfig};
use pbm_testbed::integrators::{self, NewtonSettings};
use pbm_testbed::models;
use pbm_testbed::{Model, PbmError};

fn build(params: &[(&str, &str)]) -> Model {
    let o: Vec<(String, String)> = params.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    models::build("cloth", &o).unwrap()
}

const H: f64 = 1.0 / 60.0;

/// `(peak kinetic energy, largest kinetic energy over the last second, final state)` of 4 s of
/// the semi-implicit drape.
fn drape(extra: &[(&str, &str)]) -> (f64, f64, Vec<f64>) {
    let mut p =
        vec![("n", "12"), ("scene", "drape"), ("pins", "none"), ("definite", "true"), ("damping_jacobian", "bw")];
    p.extend_from_slice(extra);
    let m = build(&p);
    let si = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let steps = 240;
    let mut e = EnergyRecorder::with_capacity(steps);
    let out = driver::run(&m, si.as_ref(), &RunConfig::new(H, steps), &mut [&mut e]).unwrap();
    let peak = e.rows.iter().map(|r| r[1]).fold(0.0, f64::max);
    let last_second = e.rows[steps + 1 - 60..].iter().map(|r| r[1]).fold(0.0, f64::max);
    (peak, last_second, out.state.y)
}

#[test]
fn semi_implicit_drape_settles_on_the_sphere_without_jitter() {
    let (peak, late, y) = drape(&[]);
    // Settling: the fall and slide peak near 8.5e-2 J; in the last of 4 s the kinetic energy
    // stays below 1e-5 of that peak (8.5e-7 J: an rms speed of 4 mm/s for the 0.1 kg cloth;
    // measured 1.2e-7 J). A jittering contact keeps it high: with friction_eps = 1e-3 it
    // stalls at 1.4e-4 J, 1.7e-3 of the peak (next test).
    assert!(peak > 1e-2, "the cloth did not fall ({peak:e} J)");
    assert!(late < 1e-5 * peak, "kinetic energy of the last second {late:e} J vs peak {peak:e} J");
    // No sinking: the static penetration under a node's own weight is ρ·g/k_contact ≈ 1e-6 m;
    // the cloth's tension over the sphere presses harder (measured 2.4e-5 m at n = 12): allow
    // 1e-4 m (0.04 % of the radius 0.25 m). The ground likewise (measured 1.7e-6 m).
    let (r, c) = (0.25, [0.0, 0.0, 0.25]);
    let mut sphere = 0.0f64;
    let mut ground = 0.0f64;
    let mut on_ground = 0;
    for p in y.chunks_exact(3) {
        let d = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt();
        sphere = sphere.max(r - d);
        ground = ground.max(-p[2]);
        on_ground += usize::from(p[2] < 0.01);
    }
    assert!(sphere < 1e-4, "a node is {sphere:e} m inside the sphere");
    assert!(ground < 1e-4, "a node is {ground:e} m below the ground");
    // draped, not stuck: the cloth (1 m wide, sphere 0.5 m wide) reaches the ground
    assert!(on_ground >= 4, "only {on_ground} nodes on the ground");
    eprintln!(
        "peak {peak:e} J, last second {late:e} J, sphere {sphere:e} m, ground {ground:e} m, {on_ground} on the ground"
    );
}

#[test]
fn stiff_friction_regularisation_jitters() {
    // The reason for the default friction_eps = 1e-2 m/s: with ε = 1e-3 the friction's slope
    // μ·f_n/ε is ten times steeper and the linearised step overshoots it every step, so the
    // drape keeps moving (this test fails if that ever stops being true, and the default and
    // its comment in models/cloth.rs must then be revisited).
    let (peak, late, _) = drape(&[("friction_eps", "1e-3")]);
    eprintln!("ε = 1e-3: peak {peak:e} J, last second {late:e} J");
    assert!(late > 1e-5 * peak, "ε = 1e-3 settled: {late:e} J vs peak {peak:e} J");
}

#[test]
fn backward_euler_newton_stalls_on_the_drape_with_a_typed_error() {
    // Measured (n = 16, h = 1/60, mu = 0, exact Jacobians): at the first contact step the line
    // search stalls at ‖r‖ ≈ 5e-6 N·s (tolerance 2.5e-11) where the stage Jacobian
    // M − h·∂F/∂ẏ − h²·∂F/∂y is singular (σ_min 4.9e-7 vs σ_max 1.25, one negative eigenvalue of
    // its symmetric part): the cloth buckles over the sphere and the compressed stretch/shear
    // stiffness (indefinite, and the sphere's turning normal force f_n·P/r) is larger than
    // M/h², so ‖r‖ has a local minimum that is not a root. A C¹ contact onset did not help
    // (tried); with definite=true Newton converges only linearly (ratio ≈ 0.88 per iteration)
    // and needs more than the 25 iterations allowed. Smaller steps (h/2 …) remove the fold.
    let m = build(&[("n", "16"), ("scene", "drape"), ("mu", "0")]);
    let be = integrators::by_name("backward-euler", NewtonSettings::default()).unwrap();
    match driver::run(&m, be.as_ref(), &RunConfig::new(H, 60), &mut []) {
        Err(PbmError::NewtonDidNotConverge { t, .. }) => assert!(t > 0.1 && t < 0.5, "failed at t = {t}"),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("backward Euler converged on the drape: update this test and the README"),
    }
}
