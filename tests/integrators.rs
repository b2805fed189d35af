//! Integrators against closed forms and against each other. Every test names the property it
//! specifies and could fail if an integrator were wrong.

use pbm_testbed::driver::{self, EnergyRecorder, RunConfig};
use pbm_testbed::integrators::{self, Integrator, NewtonSettings, State, Workspace};
use pbm_testbed::models::{self, oscillator};
use pbm_testbed::stability;
use pbm_testbed::Model;

fn model(name: &str, params: &[(&str, &str)]) -> Model {
    let p: Vec<(String, String)> = params.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    models::build(name, &p).unwrap()
}

fn integrator(name: &str) -> Box<dyn Integrator> {
    integrators::by_name(name, NewtonSettings::default()).unwrap()
}

fn energies(m: &Model, name: &str, h: f64, steps: usize) -> Vec<f64> {
    let mut rec = EnergyRecorder::with_capacity(steps);
    driver::run(m, integrator(name).as_ref(), &RunConfig::new(h, steps), &mut [&mut rec]).unwrap();
    rec.rows.iter().map(|r| r[3]).collect()
}

#[test]
fn explicit_euler_energy_grows_by_one_plus_h2_omega2_per_step() {
    let m = model("oscillator", &[]);
    let (h, omega2) = (0.01, 100.0);
    let e = energies(&m, "explicit-euler", h, 50);
    for w in e.windows(2) {
        // exact in exact arithmetic; 1e-13 allows a few ulps of round-off per step
        assert!((w[1] / w[0] - (1.0 + h * h * omega2)).abs() < 1e-13, "{} vs {}", w[1] / w[0], 1.0 + h * h * omega2);
    }
}

#[test]
fn backward_euler_and_semi_implicit_energy_shrink_by_one_plus_h2_omega2_per_step() {
    let m = model("oscillator", &[]);
    let (h, omega2) = (0.05, 100.0);
    for name in ["backward-euler", "semi-implicit", "semi-implicit-first-order"] {
        let e = energies(&m, name, h, 50);
        for w in e.windows(2) {
            assert!((w[0] / w[1] - (1.0 + h * h * omega2)).abs() < 1e-12, "{name}: {}", w[0] / w[1]);
        }
    }
}

#[test]
fn implicit_midpoint_conserves_the_energy_of_the_undamped_oscillator() {
    let m = model("oscillator", &[]);
    let e = energies(&m, "implicit-midpoint", 0.1, 200);
    // a quadratic invariant is conserved exactly; the Newton tolerance (1e-9 relative) bounds the drift
    assert!(e.iter().all(|&x| (x / e[0] - 1.0).abs() < 1e-8), "max {:?}", e.iter().cloned().fold(0.0, f64::max));
}

/// Run `steps` steps from the model's initial state and return the final state.
fn final_state(m: &Model, name: &str, h: f64, steps: usize) -> State {
    driver::run(m, integrator(name).as_ref(), &RunConfig::new(h, steps), &mut []).unwrap().state
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn semi_implicit_equals_backward_euler_on_linear_models() {
    // The oscillator (damped) and the linearisations of every model are linear: one Newton step
    // solves backward Euler's stage exactly, up to the linear solve's round-off. So (a) backward
    // Euler stopped after its first iterate is the semi-implicit step, and (b) converged backward
    // Euler only polishes that round-off: at most three iterations a step (the exact one, a
    // polish, and one that finds the residual at its round-off floor, which is looked for only
    // once Newton stalls), moving the state by ‖A⁻¹·r₁‖ ≲ ε·cond(A)·|v|: measured 3.7e-9 of the
    // state on the linearised head at h = 0.02 (stiff rod stretch beside soft bending), below
    // 1e-12 elsewhere; bound 1e-7.
    let mut linear: Vec<Model> = vec![model("oscillator", &[("c", "3")])];
    for info in models::CATALOGUE {
        let m = models::build_small(info).unwrap();
        {
            let mut lin = stability::linearize(&m).unwrap();
            lin.y0 = m.y0.iter().map(|_| 0.01).collect();
            linear.push(lin);
        }
    }
    let (h, steps) = (0.02, 20);
    let first_iterate = NewtonSettings { rel_tol: 1e300, ..NewtonSettings::default() };
    for m in &linear {
        let a = final_state(m, "semi-implicit", h, steps);
        let scale = a.y.iter().chain(&a.v).fold(1e-300f64, |s, x| s.max(x.abs()));
        let be1 = integrators::by_name("backward-euler", first_iterate).unwrap();
        let b1 =
            driver::run(m, be1.as_ref(), &RunConfig { newton: first_iterate, ..RunConfig::new(h, steps) }, &mut [])
                .unwrap();
        let (dy1, dv1) = (max_diff(&a.y, &b1.state.y), max_diff(&a.v, &b1.state.v));
        assert!(dy1 <= 1e-12 * scale && dv1 <= 1e-12 * scale, "{}: first iterate differs by {dy1:e}, {dv1:e}", m.name);
        assert_eq!(b1.stats.newton_iterations, steps, "{}", m.name);
        let b = driver::run(m, integrator("backward-euler").as_ref(), &RunConfig::new(h, steps), &mut []).unwrap();
        let (dy, dv) = (max_diff(&a.y, &b.state.y), max_diff(&a.v, &b.state.v));
        println!(
            "{}: converged backward Euler {} iterations in {steps} steps, {:.1e} of the state from semi-implicit",
            m.name,
            b.stats.newton_iterations,
            dy.max(dv) / scale
        );
        assert!(
            b.stats.max_newton_iterations <= 3,
            "{}: {} Newton iterations in a step",
            m.name,
            b.stats.max_newton_iterations
        );
        assert!(
            dy <= 1e-7 * scale && dv <= 1e-7 * scale,
            "{}: y differs by {dy:e}, v by {dv:e}, scale {scale:e}",
            m.name
        );
    }
}

#[test]
fn first_order_form_gives_the_same_step_as_the_velocity_form_on_every_model() {
    for info in models::CATALOGUE {
        let m = models::build_small(info).unwrap();
        for h in [1e-3, 1e-2] {
            let a = final_state(&m, "semi-implicit", h, 5);
            let b = final_state(&m, "semi-implicit-first-order", h, 5);
            let scale = a.y.iter().chain(&a.v).fold(1.0f64, |s, x| s.max(x.abs()));
            // both solve the same linear system; only factorisation round-off differs
            let d = max_diff(&a.y, &b.y).max(max_diff(&a.v, &b.v));
            assert!(d <= 1e-10 * scale, "{} h={h}: {d:e}", info.name);
        }
    }
}

/// Least-squares slope of `log err` against `log h`.
fn fitted_slope(hs: &[f64], errs: &[f64]) -> f64 {
    let xs: Vec<f64> = hs.iter().map(|h| h.ln()).collect();
    let ys: Vec<f64> = errs.iter().map(|e| e.ln()).collect();
    let n = xs.len() as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    sxy / sxx
}

/// The order tests' problem: the oscillator with `c = 1` (m = 1, k = 100, x₀ = 1, v₀ = 0) and its
/// closed-form state at t = 1.
fn damped_oscillator_to_one_second() -> (Model, f64, (f64, f64)) {
    let (mm, k, c, x0, v0) = (1.0, 100.0, 1.0, 1.0, 0.0);
    let t_end = 1.0;
    (model("oscillator", &[("c", "1")]), t_end, oscillator::exact(mm, k, c, x0, v0, t_end))
}

#[test]
fn fitted_convergence_orders_are_one_for_the_euler_family_and_two_for_midpoint_and_bdf2() {
    let (m, t_end, (xe, ve)) = damped_oscillator_to_one_second();
    for info in pbm_testbed::integrators::CATALOGUE {
        let name = info.name;
        let order = f64::from((info.build)(Default::default()).order());
        let hs: Vec<f64> = (0..5).map(|i| 1e-3 / 2f64.powi(i)).collect();
        let errs: Vec<f64> = hs
            .iter()
            .map(|&h| {
                let s = final_state(&m, name, h, (t_end / h).round() as usize);
                ((s.y[0] - xe).powi(2) + ((s.v[0] - ve) / 10.0).powi(2)).sqrt()
            })
            .collect();
        let p = fitted_slope(&hs, &errs);
        // in the asymptotic range the slope is the order up to O(h) corrections: ±0.1
        assert!((p - order).abs() < 0.1, "{name}: fitted order {p:.3}, errors {errs:?}");
    }
}

/// Variable-step BDF2 (`ω = h/h_prev`, as `--adaptive` halves and restores steps) keeps order 2:
/// on the damped oscillator with steps repeating `H, H/2, H/2` (ratios ½, 1, 2) the error at
/// t = 1 against the closed form has fitted slope 2 ± 0.1 in `H`. The constant-step formula on
/// the same varying steps (ω taken as 1) would be first order at best.
#[test]
fn variable_step_bdf2_keeps_order_two_on_halved_and_restored_steps() {
    let (m, t_end, (xe, ve)) = damped_oscillator_to_one_second();
    let bdf2 = integrator("bdf2");
    let hs: Vec<f64> = (0..5).map(|i| 2e-3 / 2f64.powi(i)).collect();
    let errs: Vec<f64> = hs
        .iter()
        .map(|&big| {
            let mut ws = Workspace::new(&m, "auto").unwrap();
            bdf2.prepare(&m, &mut ws).unwrap();
            let mut s = State::initial(&m);
            let pattern = [big, 0.5 * big, 0.5 * big];
            let mut k = 0;
            while s.t < t_end - 1e-12 {
                let h = pattern[k % 3].min(t_end - s.t);
                bdf2.step(&m, &mut s, h, &mut ws).unwrap();
                k += 1;
            }
            ((s.y[0] - xe).powi(2) + ((s.v[0] - ve) / 10.0).powi(2)).sqrt()
        })
        .collect();
    let p = fitted_slope(&hs, &errs);
    assert!((p - 2.0).abs() < 0.1, "fitted order {p:.3}, errors {errs:?}");
}

#[test]
fn newton_residual_falls_quadratically_on_the_nonlinear_chain() {
    // a large step on a stiff chain, so that Newton needs several iterations
    let m = model("chain", &[("k", "1000")]);
    // tight tolerance so that each step shows its whole convergence history
    let be =
        integrators::by_name("backward-euler", NewtonSettings { rel_tol: 1e-13, ..NewtonSettings::default() }).unwrap();
    let mut ws = Workspace::new(&m, "auto").unwrap();
    let mut s = State::initial(&m);
    let mut checked = 0;
    for _ in 0..20 {
        be.step(&m, &mut s, 0.05, &mut ws).unwrap();
        // Quadratic convergence: r_{k+1} ≤ C·r_k² once r_k is small. C = 100 (N·s)⁻¹ bounds the
        // measured constants (0.04 … 36); a linearly converging Newton (a wrong Jacobian) gives
        // r_{k+1}/r_k² = ρ/r_k ≥ 1e3·ρ for r_k ≤ 1e-3 and fails. Residuals at the round-off floor
        // (Newton stagnates near 2e-15 N·s here) carry no information and are skipped.
        for w in ws.residual_history.windows(2) {
            if w[0] <= 1e-3 && w[1] > 1e-13 {
                assert!(w[1] <= 100.0 * w[0] * w[0], "residuals {:?}", ws.residual_history);
                checked += 1;
            }
        }
    }
    assert!(checked > 0, "no multi-iteration Newton solve was observed");
}

#[test]
fn a_failed_newton_solve_is_a_typed_error_naming_time_iterations_and_residual() {
    let m = model("chain", &[("k", "100000")]);
    let settings = NewtonSettings { max_iterations: 2, ..NewtonSettings::default() };
    let be = integrators::by_name("backward-euler", settings).unwrap();
    let err = driver::run(&m, be.as_ref(), &RunConfig::new(0.05, 10), &mut []).unwrap_err();
    match err {
        pbm_testbed::PbmError::NewtonDidNotConverge { t, iterations, residual, .. } => {
            assert!(t > 0.0 && iterations == 2 && residual > 0.0);
        }
        e => panic!("unexpected error {e}"),
    }
}

fn measured_and_predicted(m: &Model, name: &str, growth: f64) -> (f64, Option<f64>) {
    let opts = stability::StabilityOptions { growth, ..Default::default() };
    let r = stability::search(m, integrator(name).as_ref(), &opts).unwrap();
    (r.h_max, r.predicted_h_max)
}

#[test]
fn measured_stability_limits_match_closed_forms_on_the_damped_oscillator() {
    let (k, mm, c): (f64, f64, f64) = (100.0, 1.0, 4.0);
    let m = model("oscillator", &[("c", "4")]);
    let omega = (k / mm).sqrt();
    let zeta = c / (2.0 * (k * mm).sqrt());
    // explicit Euler: |1 + hλ| ≤ 1 ⇔ h ≤ 2ζ/ω = c/k; symplectic Euler (Jury test): hω ≤ 2(√(1+ζ²) − ζ)
    // Symplectic Euler's stable orbits are ellipses on which the energy swings by a factor
    // (1 + hω/2)/(1 − hω/2) (undamped): near hω = 2 that exceeds any modest growth limit, so its
    // energy criterion needs a large G (1e4 ⇒ hω within 0.02 % of 2) to measure the spectral limit.
    for (name, closed, growth) in
        [("explicit-euler", c / k, 2.0), ("symplectic-euler", 2.0 / omega * ((1.0 + zeta * zeta).sqrt() - zeta), 1e4)]
    {
        let (measured, predicted) = measured_and_predicted(&m, name, growth);
        let predicted = predicted.unwrap();
        // the spectral radius is computed to round-off and bisected to 1e-6
        assert!((predicted / closed - 1.0).abs() < 1e-5, "{name}: predicted {predicted} vs closed {closed}");
        // a finite horizon (T = 20 s, growth 2) lets slightly unstable steps pass: within 3 %
        assert!((measured / closed - 1.0).abs() < 0.03, "{name}: measured {measured} vs closed {closed}");
    }
    for name in ["backward-euler", "semi-implicit", "bdf2", "implicit-midpoint"] {
        let (measured, predicted) = measured_and_predicted(&m, name, 2.0);
        assert_eq!(predicted, None, "{name} is A-stable");
        assert_eq!(measured, 1.0, "{name} is stable over the whole search range");
    }
}

#[test]
fn bad_step_sizes_are_errors_not_panics() {
    let m = model("oscillator", &[]);
    for h in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(driver::run(&m, integrator("backward-euler").as_ref(), &RunConfig::new(h, 3), &mut []).is_err());
    }
}

#[test]
fn the_same_inputs_give_the_same_numbers() {
    let m = model("chain", &[("c", "0.5")]);
    let a = final_state(&m, "backward-euler", 0.01, 50);
    let b = final_state(&m, "backward-euler", 0.01, 50);
    assert_eq!(a, b);
}

#[test]
fn an_indefinite_chain_system_falls_back_to_lu_inside_the_fused_step_and_matches_sparse_lu() {
    // Springs compressed to half their rest length are unstable sideways (∂F/∂y has the positive
    // eigenvalue k(L/ℓ − 1) = k across each spring), so at h = 0.1 the system M − h²·∂F/∂y is
    // indefinite (from h ≈ √(m/2k) = 0.022 on): auto's block-tridiagonal LDLᵀ fails inside the fused assembly path, sparse LU
    // takes over for the run, and the step must equal a sparse-LU step from the same state.
    let m = model("chain", &[("n", "20")]);
    let mut y = m.y0.clone();
    for (i, p) in y.chunks_exact_mut(3).enumerate() {
        p[0] *= 0.5;
        p[2] = 0.001 * ((i as f64) * 1.3).sin();
    }
    let start = State::new(0.0, y, vec![0.0; m.ndof()]);
    // (backward Euler's Newton still converges at h = 0.03; at 0.1 the buckling chain has no
    // nearby solution and it reports NewtonDidNotConverge)
    for (name, h) in [("semi-implicit", 0.1), ("backward-euler", 0.03)] {
        let integ = integrator(name);
        let mut reference = start.clone();
        let mut ws_lu = Workspace::new(&m, "sparse-lu").unwrap();
        integ.step(&m, &mut reference, h, &mut ws_lu).unwrap();
        let mut s = start.clone();
        let mut ws = Workspace::new(&m, "auto").unwrap();
        assert_eq!(ws.solver.name(), "block-tridiagonal");
        integ.step(&m, &mut s, h, &mut ws).unwrap();
        assert_eq!(ws.solver.name(), "sparse-lu", "{name}: the fallback took over");
        // the same LU factorisation of the same matrix: equal to round-off of the velocities
        let scale = reference.v.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(max_diff(&s.v, &reference.v) <= 1e-12 * scale, "{name}: {:e}", max_diff(&s.v, &reference.v));
        // and a second step stays on LU without re-trying the Cholesky path
        integ.step(&m, &mut s, h, &mut ws).unwrap();
        integ.step(&m, &mut reference, h, &mut ws_lu).unwrap();
        assert!(max_diff(&s.v, &reference.v) <= 1e-10 * scale, "{name}, step 2: {:e}", max_diff(&s.v, &reference.v));
    }
}

/// Each catalogue entry's closed-form stability function is what its own code does: at sample
/// points `z = hλ` of the left half-plane, `|R(z)|` (BDF2: the largest characteristic root)
/// equals the spectral radius of the integrator's one-step map on the oscillator whose
/// eigenvalues are `λ, λ̄` (h = 1, m = 1, k = |z|², c = −2·Re z), to 1e-12 of its size. Every
/// `z` has an imaginary part: a real `z` is a double eigenvalue, which the eigen-solver resolves
/// only to √ε.
#[test]
fn catalogue_stability_functions_equal_the_spectral_radius_of_each_step_map() {
    let zs = [(-0.5, 0.2), (-0.1, 1.0), (-1.0, 2.0), (-3.0, 0.5), (-0.01, 0.3), (-2.0, -1.5)];
    let mut checked = 0;
    for info in integrators::CATALOGUE {
        let Some(r) = info.amplification else { continue };
        let integ = (info.build)(NewtonSettings::default());
        for (re, im) in zs {
            let k = (re * re + im * im).to_string();
            let c = (-2.0 * re).to_string();
            let m = model("oscillator", &[("k", &k), ("c", &c)]);
            let map = stability::step_matrix(&m, integ.as_ref(), 1.0, "dense-lu").unwrap();
            let rho = map.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max);
            let closed = r(integrators::Complex::new(re, im));
            assert!(
                (rho - closed).abs() <= 1e-12 * closed.max(1.0),
                "{} at z = {re}{im:+}i: step map {rho}, closed form {closed}",
                info.name
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 6 * 6, "every entry but the partitioned symplectic Euler has a closed form");
}

/// Explicit Euler on the undamped oscillator is unstable at every step (`ρ = √(1 + h²ω²)`), yet
/// its energy, which grows by `1 + h²ω²` a step, stays within the budget `G` over `T` up to the
/// `h*` solving `(T/h)·ln(1 + h²ω²) = ln G` (≈ ln G/(ω²T)). The measured limit and the
/// growth-budget prediction both find `h*` (bisection tolerance 1e-3; the step count `⌈T/h⌉`
/// moves it by at most `h/T` relative), while the first `h` where `ρ > 1 + 1e-8` is 24× smaller.
#[test]
fn explicit_euler_on_the_undamped_oscillator_stays_within_the_growth_budget_up_to_ln_g_over_omega2_t() {
    let m = model("oscillator", &[]);
    let (omega2, t_end, growth) = (100.0_f64, 20.0_f64, 2.0_f64);
    let f = |h: f64| (t_end / h) * (1.0 + h * h * omega2).ln() - growth.ln();
    let (mut lo, mut hi) = (1e-6, 1e-2);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 {
            hi = mid
        } else {
            lo = mid
        }
    }
    let h_star = lo;
    assert!((h_star / (growth.ln() / (omega2 * t_end)) - 1.0).abs() < 1e-3);
    let opts = stability::StabilityOptions { growth, t_end, ..Default::default() };
    let r = stability::search(&m, integrator("explicit-euler").as_ref(), &opts).unwrap();
    let g = r.predicted_h_max_within_growth.expect("a growth-budget prediction");
    assert!((g / h_star - 1.0).abs() < 2e-3, "growth-budget prediction {g:e} against h* = {h_star:e}");
    assert!((r.h_max / h_star - 1.0).abs() < 2e-3, "measured {:e} against h* = {h_star:e}", r.h_max);
    assert!(
        r.predicted_h_max.unwrap() < 0.1 * h_star,
        "the ρ = 1 + 1e-8 crossing is far below: {:?}",
        r.predicted_h_max
    );
}
