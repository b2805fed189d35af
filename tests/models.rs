//! Models against their reference solutions, and pins handled the same way by every integrator.

use pbm_testbed::driver::{self, RunConfig};
use pbm_testbed::forces::gravity::Gravity;
use pbm_testbed::forces::spring::{End, Spring, Springs};
use pbm_testbed::integrators::{self, NewtonSettings};
use pbm_testbed::mass::LumpedMass;
use pbm_testbed::models::{self, chain};
use pbm_testbed::{statics, Model};

#[test]
fn hanging_chain_springs_stretch_by_j_m_g_over_k() {
    for (n, k) in [(10, 100.0), (25, 1000.0)] {
        let m = models::build("chain", &[("n".into(), n.to_string()), ("k".into(), k.to_string())]).unwrap();
        let eq = statics::solve(&m, &Default::default()).unwrap();
        let expect = chain::hanging_positions(n, 0.1, k, 0.1, 9.81);
        let err = eq.x.iter().zip(&expect).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        // Newton converges to ‖F‖ ≤ 1e-9 N; with stiffness ≥ 100 N/m that is ≤ 1e-11 m per spring
        assert!(err < 1e-9, "n={n} k={k}: max position error {err:e}");
    }
}

#[test]
fn the_oscillator_rests_at_the_origin() {
    let m = models::build("oscillator", &[("x0".into(), "3".into())]).unwrap();
    let eq = statics::solve(&m, &Default::default()).unwrap();
    assert!(eq.x[0].abs() < 1e-12 && eq.iterations <= 2);
}

/// The chain with its pin as particle 0 *in the state*, held by fixed degrees of freedom.
fn chain_with_pinned_particle(n: usize, c: f64) -> Model {
    let (m, k, l, g) = (0.1, 100.0, 0.1, 9.81);
    let y0: Vec<f64> = (0..=n).flat_map(|i| [i as f64 * l, 0.0, 0.0]).collect();
    let springs = (1..=n)
        .map(|i| Spring { a: End::Particle(3 * i), b: End::Particle(3 * (i - 1)), k, rest: l, damping: c })
        .collect();
    let dofs: Vec<usize> = (0..=n).map(|i| 3 * i).collect();
    let mut fixed = vec![false; 3 * (n + 1)];
    fixed[..3].iter_mut().for_each(|f| *f = true);
    Model::new(
        "chain-pinned",
        vec![],
        y0,
        vec![0.0; 3 * (n + 1)],
        Box::new(LumpedMass::particles3(&vec![m; n + 1])),
        vec![Box::new(Springs::new("springs", springs)), Box::new(Gravity::on_particles(&dofs, &vec![m; n + 1], g))],
        fixed,
        3,
    )
    .unwrap()
}

#[test]
fn every_integrator_treats_a_pinned_particle_like_a_fixed_anchor() {
    let (n, c) = (6, 0.2);
    let anchored = models::build("chain", &[("n".into(), n.to_string()), ("c".into(), c.to_string())]).unwrap();
    let pinned = chain_with_pinned_particle(n, c);
    for &name in &integrators::NAMES {
        let integ = integrators::by_name(name, NewtonSettings::default()).unwrap();
        let h = if integ.implicit() { 0.01 } else { 0.001 };
        for solver in ["dense-lu", "sparse-lu", "cg"] {
            let cfg = RunConfig { solver: solver.into(), ..RunConfig::new(h, 50) };
            let a = driver::run(&anchored, integ.as_ref(), &cfg, &mut []).unwrap().state;
            let b = driver::run(&pinned, integ.as_ref(), &cfg, &mut []).unwrap().state;
            assert!(b.y[..3].iter().all(|&x| x == 0.0) && b.v[..3].iter().all(|&x| x == 0.0), "{name}: pin moved");
            let d =
                a.y.iter()
                    .zip(&b.y[3..])
                    .chain(a.v.iter().zip(&b.v[3..]))
                    .map(|(p, q)| (p - q).abs())
                    .fold(0.0, f64::max);
            // the same equations, solved through a larger system: round-off (and CG's 1e-10) only
            assert!(d < 1e-8, "{name}/{solver}: pinned and anchored chains differ by {d:e}");
        }
    }
}
