//! `--newton-jacobian`: every policy solves the same backward-Euler stage as full Newton, to the
//! Newton tolerance, on the damped chain, the default cloth, the rod and the Super-Helix strand;
//! `reuse` keeps its factor across steps and refactors when `h` changes.

use pbm_testbed::convergence::ForceScale;
use pbm_testbed::integrators::{self, JacobianPolicy, NewtonSettings, State, Workspace};
use pbm_testbed::models;
use pbm_testbed::Model;

fn model(name: &str, params: &[(&str, &str)]) -> Model {
    let p: Vec<(String, String)> = params.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    models::build(name, &p).unwrap()
}

fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// The backward-Euler stage residual `r(v) = M(y₀)·(v − v₀) − h·F(y₀ + h·v, v, t + h)` (zero on
/// fixed dofs), from the model alone (not from the Newton code).
fn stage_residual(m: &Model, s: &State, h: f64, v: &[f64]) -> Vec<f64> {
    let n = m.ndof();
    let y: Vec<f64> = s.y.iter().zip(v).map(|(y, v)| y + h * v).collect();
    let mut f = vec![0.0; n];
    m.force(&y, v, s.t + h, &mut f);
    let dv: Vec<f64> = v.iter().zip(&s.v).map(|(a, b)| a - b).collect();
    let mut r = vec![0.0; n];
    m.mass.apply(&s.y, &dv, &mut r);
    for (r, f) in r.iter_mut().zip(&f) {
        *r -= h * f;
    }
    m.zero_fixed(&mut r);
    r
}

/// The stage's stopping tolerance as Newton's test sets it, `rel_tol·(‖r(v₀)‖ + h·S_F)`, with
/// `‖r(v₀)‖` standing for the linearised right-hand side (equal to first order in h).
fn tolerance(m: &Model, s: &State, h: f64) -> f64 {
    let r0 = norm(&stage_residual(m, s, h, &s.v));
    NewtonSettings::default().rel_tol * (r0 + h * ForceScale::new(m).scale(m, &s.y, &s.v, s.t))
}

/// The residual's round-off floor at `v` as Newton's test defines it (`newton.rs`): `h·‖F(y + δ) −
/// F(y)‖` for a few ulps `δ` of the configuration plus the forces' rounding, and `8ε·‖M·|v|‖`. A
/// chord iteration that stalls there has converged as far as the arithmetic allows (a stiff rod at
/// rest: 1e-15 N·s, where full Newton's quadratic step may land lower by chance).
fn round_off_floor(m: &Model, s: &State, h: f64, v: &[f64]) -> f64 {
    let n = m.ndof();
    let y: Vec<f64> = s.y.iter().zip(v).map(|(y, v)| y + h * v).collect();
    let mut f = vec![0.0; n];
    m.force(&y, v, s.t + h, &mut f);
    let mut fs = ForceScale::new(m);
    let scale = fs.scale(m, &y, v, s.t + h);
    let abs_v: Vec<f64> = v.iter().map(|x| x.abs()).collect();
    let mut mv = vec![0.0; n];
    m.mass.apply(&s.y, &abs_v, &mut mv);
    m.zero_fixed(&mut mv);
    h * fs.floor(m, &y, v, s.t + h, &f, scale) + 8.0 * f64::EPSILON * norm(&mv)
}

fn settings(policy: JacobianPolicy) -> NewtonSettings {
    NewtonSettings { jacobian: policy, ..NewtonSettings::default() }
}

/// Step each policy from full Newton's states (so that differences do not accumulate) with its
/// own workspace kept across steps, `h` changing half-way; every final state solves the stage
/// to (twice) the tolerance that full Newton meets. Returns the factorisations of each policy.
fn check(label: &str, m: &Model, h: f64, steps: usize) -> Vec<usize> {
    let full = integrators::by_name("backward-euler", NewtonSettings::default()).unwrap();
    let policies = [JacobianPolicy::EveryIteration, JacobianPolicy::EveryStep, JacobianPolicy::Reuse];
    let integ: Vec<_> =
        policies.iter().map(|&p| integrators::by_name("backward-euler", settings(p)).unwrap()).collect();
    let mut ws: Vec<Workspace> = policies.iter().map(|_| Workspace::new(m, "auto").unwrap()).collect();
    let mut ws_full = Workspace::new(m, "auto").unwrap();
    let mut factorizations = vec![0; policies.len()];
    let mut s = State::initial(m);
    for step in 0..steps {
        let h = if step < steps / 2 { h } else { 0.5 * h };
        let mut reference = s.clone();
        full.step(m, &mut reference, h, &mut ws_full).unwrap();
        let r_full = norm(&stage_residual(m, &s, h, &reference.v));
        // Newton's test stops at the tolerance or, once it stalls, at the residual's round-off
        // floor (a rod at rest: 1e-17 N·s), which full Newton's own final residual shows
        let tol = tolerance(m, &s, h).max(r_full);
        for (i, p) in policies.iter().enumerate() {
            let mut t = s.clone();
            let st = integ[i].step(m, &mut t, h, &mut ws[i]).unwrap_or_else(|e| panic!("{label} {}: {e}", p.name()));
            factorizations[i] += st.factorizations;
            let r = norm(&stage_residual(m, &s, h, &t.v));
            let dv = t.v.iter().zip(&reference.v).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            let floor = round_off_floor(m, &s, h, &t.v);
            assert!(r <= 2.0 * tol.max(floor), "{label} {} step {step}: stage residual {r:e} > 2·max({tol:e}, floor {floor:e}) (‖v − v_full‖∞ = {dv:e})", p.name());
        }
        s = reference;
    }
    factorizations
}

#[test]
fn every_policy_reaches_full_newtons_state_on_the_damped_chain_and_reuse_factors_least() {
    let m = model("chain", &[("n", "200"), ("c", "0.1")]);
    let f = check("chain c=0.1", &m, 1e-3, 10);
    // full Newton factors every iteration; reuse once per h (twice) unless a chord stalls
    assert!(f[2] < f[1] && f[1] < f[0], "factorisations every-iteration, every-step, reuse: {f:?}");
}

#[test]
fn every_policy_reaches_full_newtons_state_on_the_default_cloth() {
    let m = model("cloth", &[("n", "6")]);
    check("cloth n=6", &m, 1.0 / 60.0, 6);
}

#[test]
fn every_policy_reaches_full_newtons_state_on_the_rod() {
    let m = model("strand", &[("elements", "6")]);
    check("rod", &m, 1e-3, 6);
}

#[test]
fn every_policy_reaches_full_newtons_state_on_the_super_helix() {
    let m = model("strand", &[("kind", "super-helix"), ("elements", "4"), ("curvature", "30"), ("damping", "0.3")]);
    check("super-helix", &m, 1e-3, 6);
}

#[test]
fn reuse_keeps_one_factor_across_steps_of_the_same_h_and_refactors_when_h_changes() {
    let m = model("chain", &[("n", "100"), ("c", "0.1")]);
    let integ = integrators::by_name("backward-euler", settings(JacobianPolicy::Reuse)).unwrap();
    let mut ws = Workspace::new(&m, "auto").unwrap();
    let mut s = State::initial(&m);
    let counts: Vec<usize> = [1e-3, 1e-3, 1e-3, 2e-3, 2e-3]
        .iter()
        .map(|&h| integ.step(&m, &mut s, h, &mut ws).unwrap().factorizations)
        .collect();
    assert_eq!(counts[0], 1, "the first step factors once (the linearised iteration): {counts:?}");
    assert_eq!(counts[1..3], [0, 0], "the same h reuses the factor: {counts:?}");
    assert!(counts[3] >= 1, "a new h refactors: {counts:?}");
}

#[test]
fn an_unknown_policy_name_is_refused_with_the_known_ones() {
    let e = JacobianPolicy::parse("lazy").unwrap_err().to_string();
    assert!(e.contains("every-iteration") && e.contains("reuse"), "{e}");
}
