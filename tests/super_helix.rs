//! The `strand kind=super-helix` model (Bertails et al. 2006) against closed forms: the natural
//! helix (exact for any number of elements), Lagrange's equations (mass matrix and inertia terms
//! against finite differences of the kinetic energy), exact Jacobians, the cantilever's tip drop
//! and Euler buckling, with measured errors printed
//! (`cargo test --release --test super_helix -- --nocapture`).

use nalgebra::{DMatrix, Vector3};
use pbm_testbed::forces::Force;
use pbm_testbed::models::{self, strand, strand_super_helix};
use pbm_testbed::params::Params;
use pbm_testbed::statics::{self, StaticSettings};
use pbm_testbed::super_helix::field::{FieldKind, SuperHelixField};
use pbm_testbed::super_helix::kinematics::{self as kin, Geometry};
use pbm_testbed::verify::{check_force, JacobianCheckOptions};
use pbm_testbed::Model;
use std::f64::consts::PI;

fn params(set: &[(&str, String)]) -> Vec<(String, String)> {
    let mut out = vec![("kind".to_string(), "super-helix".to_string())];
    out.extend(set.iter().map(|(k, v)| (k.to_string(), v.clone())));
    out
}

fn build(set: &[(&str, String)]) -> Model {
    models::build("strand", &params(set)).expect("super-helix strand builds")
}

fn resolved(set: &[(&str, String)]) -> Params {
    Params::resolve("strand", models::info("strand").unwrap().params, &params(set)).unwrap()
}

fn constants(set: &[(&str, String)]) -> strand::StrandConstants {
    strand::constants(&resolved(set)).unwrap()
}

/// Least-squares slope of `log e` against `log h`: the observed order.
fn fitted_order(h: &[f64], e: &[f64]) -> f64 {
    let n = h.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = h.iter().zip(e).map(|(a, b)| (a.ln(), b.ln())).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

/// The helix of curvature `κ`, torsion `τ` from the clamp (origin, tangent `+x`, principal
/// normal `+y`) at arc length `s`: a screw motion about the axis `ω = (τ, 0, κ)/|Ω|` through
/// `c = (0, R, 0)`, by angle `|Ω|·s` and advance `τ·s/|Ω|`.
fn screw_helix(kappa: f64, tau: f64, s: f64) -> Vector3<f64> {
    let om = (kappa * kappa + tau * tau).sqrt();
    let radius = kappa / (om * om);
    let w = Vector3::new(tau, 0.0, kappa) / om;
    let c = Vector3::new(0.0, radius, 0.0);
    let a = -c;
    let phi = om * s;
    let rotated = a * phi.cos() + w.cross(&a) * phi.sin() + w * w.dot(&a) * (1.0 - phi.cos());
    c + rotated + w * (tau * s / om)
}

#[test]
fn the_natural_helix_is_exact_for_any_number_of_elements() {
    let (kappa, tau, length) = (40.0, 30.0, 0.1);
    let om2 = kappa * kappa + tau * tau;
    let (radius, pitch) = (kappa / om2, 2.0 * PI * tau / om2);
    let w = Vector3::new(tau, 0.0, kappa) / om2.sqrt();
    let c = Vector3::new(0.0, radius, 0.0);
    for n in [1usize, 2, 3, 7, 10, 40] {
        let geom = Geometry { elements: n, ell: length / n as f64, line_mass: 1.0, section: 0.0 };
        let q: Vec<f64> = (0..n).flat_map(|_| [tau, 0.0, kappa]).collect();
        let pts = kin::centreline(&geom, &q, 8);
        let (mut e_pos, mut e_rad, mut e_axial) = (0.0f64, 0.0f64, 0.0f64);
        for (i, (x, frame)) in pts.iter().enumerate() {
            let s = i as f64 * geom.ell / 8.0;
            let x = Vector3::from(*x);
            e_pos = e_pos.max((x - screw_helix(kappa, tau, s)).norm() / length);
            let d = x - c;
            e_rad = e_rad.max(((d - w * w.dot(&d)).norm() - radius).abs() / radius);
            // The axial advance per turn is the pitch: advance/s = τ/|Ω| = pitch·|Ω|/(2π).
            e_axial = e_axial.max((w.dot(&d) - pitch * om2.sqrt() / (2.0 * PI) * s).abs() / length);
            // The material tangent is the centreline's tangent, at angle atan(τ/κ) to the axis' normal plane.
            let t = Vector3::new(frame[0][0], frame[1][0], frame[2][0]);
            assert!((t.dot(&w) - tau / om2.sqrt()).abs() < 1e-13, "tangent at s = {s}");
        }
        println!("natural helix N={n:2}: max |r − r_helix|/L {e_pos:.2e}, radius rel err {e_rad:.2e}, axial (pitch) err/L {e_axial:.2e}");
        // Round-off: a few hundred operations of ε along the chain.
        assert!(e_pos < 1e-13 && e_rad < 1e-12 && e_axial < 1e-13, "N = {n}");
    }
    // The model's static equilibrium without gravity, from the straight start, is that helix.
    for n in [3usize, 10] {
        let m = build(&[
            ("elements", n.to_string()),
            ("g", "0".into()),
            ("curvature", kappa.to_string()),
            ("torsion", tau.to_string()),
        ]);
        let eq =
            statics::solve(&m, &StaticSettings { abs_tol: 1e-14, rel_tol: 1e-12, max_iterations: 50 }).expect("helix");
        let tip = Vector3::from(strand::tip(&m, &eq.x).unwrap());
        let err = (tip - screw_helix(kappa, tau, length)).norm() / length;
        println!("natural helix statics N={n:2}: tip error/L {err:.2e}, {} iterations", eq.iterations);
        assert!(err < 1e-13);
    }
}

#[test]
fn the_helix_functions_are_continuous_across_the_series_switch_and_straight_at_zero() {
    // Both branches of the series reference at x = 1/4 ∓ 1e-15 (series below, closed form
    // above) agree to round-off.
    let lo = kin::helix_functions_by_series(0.25 - 1e-15);
    let hi = kin::helix_functions_by_series(0.25 + 1e-15);
    for i in 0..3 {
        assert!((lo[i] - hi[i]).abs() < 4e-16, "f{} jumps: {} {}", i + 1, lo[i], hi[i]);
    }
    assert_eq!(kin::helix_functions(0.0), [1.0, 0.5, 1.0 / 6.0]);
    assert_eq!(kin::helix_functions_by_series(0.0), [1.0, 0.5, 1.0 / 6.0]);
    let geom = Geometry { elements: 4, ell: 0.025, line_mass: 1.0, section: 0.0 };
    assert_eq!(kin::tip(&geom, &[0.0; 12]), [0.1, 0.0, 0.0]);
}

#[test]
fn closed_form_helix_derivatives_equal_the_series_differentiated_through_nested_duals() {
    // fₘ′ = −fₘ₊₂ applied level by level must reproduce the reference (series below x = 1/4,
    // closed forms above, differentiated by the dual arithmetic) in the value, the first
    // partials and the second directional derivative, across both switches (1/4 and 16).
    use pbm_testbed::super_helix::dual::Dual;
    type T = Dual<Dual<f64, 1>, 3>;
    let mut worst = 0.0f64;
    for &x0 in &[0.0, 1e-6, 0.1, 0.2499, 0.2501, 1.0, 5.0, 9.8696, 15.99, 16.01, 40.0, 400.0] {
        let (a, b) = (0.7, -1.3);
        let x = T::new(Dual::new(x0, [a]), [Dual::new(a, [0.0]), Dual::new(b, [0.4]), Dual::new(0.0, [2.0])]);
        let fast = kin::helix_functions(x);
        let slow = kin::helix_functions_by_series(x);
        for m in 0..3 {
            let parts = |f: &T| [f.v.v, f.v.d[0], f.d[0].v, f.d[0].d[0], f.d[1].v, f.d[1].d[0], f.d[2].d[0]];
            let (pf, ps) = (parts(&fast[m]), parts(&slow[m]));
            for (u, w) in pf.iter().zip(&ps) {
                // The closed forms of the reference lose ε/x per derivative order just above
                // x = 1/4 (cancellation in 1 − cos θ, θ − sin θ): a few 1e-15 relative to 1/m!.
                let err = (u - w).abs();
                worst = worst.max(err);
                assert!(err < 2e-14, "f{} at x = {x0}: {u} vs {w}", m + 1);
            }
        }
    }
    // Continuity across the recurrence switch at x = 16 (series and downward recurrence below,
    // closed forms and upward recurrence from 16 on): the neighbouring doubles agree to a few ε
    // (f₁ = 1 − 16·f₃ cancels a factor 6; the slope over one ulp is 3e-17).
    let (lo, hi) = (kin::helix_functions(16f64.next_down()), kin::helix_functions(16.0));
    for i in 0..3 {
        assert!((lo[i] - hi[i]).abs() < 1e-15, "f{} jumps at 16: {} {}", i + 1, lo[i], hi[i]);
    }
    let mut seven = [0.0; 7];
    kin::helix_values(0.0, &mut seven);
    let fact = [1.0, 2.0, 6.0, 24.0, 120.0, 720.0, 5040.0];
    assert!(seven.iter().zip(fact).all(|(f, m)| *f == 1.0 / m), "{seven:?}");
    println!("closed-form helix derivatives vs series through duals: worst {worst:.1e}");
}

/// `T(q, q̇) = ½ Σₚ mₚ |ẋₚ|²` with `ẋₚ` by central differences of the quadrature points along `q̇`.
fn kinetic_fd(geom: &Geometry, q: &[f64], v: &[f64]) -> f64 {
    let h = 1e-6;
    let shifted = |s: f64| {
        let qs: Vec<f64> = q.iter().zip(v).map(|(a, b)| a + s * b).collect();
        let mut pts = Vec::new();
        kin::for_each_point(geom, &qs, |_, x, m| pts.push((Vector3::from(x), m)));
        pts
    };
    let (p, m) = (shifted(h), shifted(-h));
    p.iter().zip(&m).map(|((a, mass), (b, _))| 0.5 * mass * ((a - b) / (2.0 * h)).norm_squared()).sum()
}

fn random(seed: u64, n: usize, scale: f64) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            scale * (((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0)
        })
        .collect()
}

#[test]
fn mass_matrix_and_inertia_terms_satisfy_lagranges_equations() {
    let m = build(&[("elements", "4".into()), ("length", "0.1".into())]);
    let geom = strand_super_helix::geometry_of(&m).unwrap();
    let n = m.ndof();
    let inertia = SuperHelixField::new(FieldKind::Inertia, geom, 0);
    for seed in 0..3u64 {
        // curvatures up to 60/m (θ = |Ω|ℓ up to 2.6 rad per element: both branches of f₁..f₃)
        let q = random(seed, n, 60.0);
        let v = random(seed + 100, n, 30.0);
        // ½ q̇ᵀ M q̇ against ½ Σ m |ẋ|² with ẋ by finite differences (error O(h²) ≈ 1e-10 relative).
        let t = m.kinetic_energy(&q, &v);
        let t_fd = kinetic_fd(&geom, &q, &v);
        assert!((t - t_fd).abs() < 1e-8 * t, "T {t} vs {t_fd}");
        // Lagrange: Q_inertia = ∂T/∂q − (∂(M q̇)/∂q)·q̇, both by central differences of M and T.
        let h = 1e-6;
        let mut q_fd = vec![0.0; n];
        for a in 0..n {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[a] += h;
            qm[a] -= h;
            q_fd[a] = (m.kinetic_energy(&qp, &v) - m.kinetic_energy(&qm, &v)) / (2.0 * h);
        }
        let (qp, qm): (Vec<f64>, Vec<f64>) = q.iter().zip(&v).map(|(a, b)| (a + h * b, a - h * b)).unzip();
        let (mut mvp, mut mvm) = (vec![0.0; n], vec![0.0; n]);
        m.mass.apply(&qp, &v, &mut mvp);
        m.mass.apply(&qm, &v, &mut mvm);
        for a in 0..n {
            q_fd[a] -= (mvp[a] - mvm[a]) / (2.0 * h);
        }
        let mut qf = vec![0.0; n];
        inertia.add_force(&q, &v, 0.0, &mut qf);
        let scale = q_fd.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let err = qf.iter().zip(&q_fd).fold(0.0f64, |a, (x, y)| a.max((x - y).abs())) / scale;
        println!("Lagrange seed {seed}: T rel err {:.1e}, inertia terms vs FD rel err {err:.1e}", (t - t_fd).abs() / t);
        assert!(err < 1e-6, "inertia terms vs finite differences: {err:.2e}");
        // M is symmetric positive definite.
        let mut mv = vec![0.0; n * n];
        m.mass.fill(&q, &mut mv);
        let dm = DMatrix::from_column_slice(n, n, &mv);
        assert!((&dm - dm.transpose()).amax() == 0.0 && dm.clone().cholesky().is_some());
    }
}

#[test]
fn the_momentum_jacobian_of_the_super_helix_mass_equals_central_differences_of_m_times_u() {
    // ∂(M(q)·u)/∂q, the tangent implicit midpoint and BDF2 add to Newton's matrix when they take
    // M at their stage, against central differences of M(q ± δ·e_b)·u. Two strands of one mass
    // (the block layout), straight (q = 0, the series branch) to 80/m per element (|Ω|ℓ up to
    // 3.2 rad, the closed-form branch). With δ = 1e-5·(1 + |q|) the difference quotient's
    // truncation (δ²/6 times the third derivative) and rounding (ε·|M·u|/δ) are each about
    // 1e-10…1e-8 of the largest entry (measured worst 1.0e-8, at q = 0): 1e-7 allows ten times that,
    // while a missing term of the tangent (the Hessian part H or the rate product P¹) is O(1).
    let geom = Geometry { elements: 5, ell: 0.04 / 5.0, line_mass: 1.3e-5, section: 2.5e-3 };
    let mass = pbm_testbed::super_helix::mass::SuperHelixMass::new(geom, 2);
    use pbm_testbed::mass::Mass;
    let n = 2 * geom.ndof();
    let nb = geom.ndof();
    let mut worst = 0.0f64;
    for (seed, scale) in [(1u64, 0.0), (2, 1.0), (3, 30.0), (4, 80.0)] {
        let q = random(seed, n, scale);
        let u = random(seed + 50, n, 40.0);
        let mut values = vec![0.0; 2 * nb * nb];
        mass.add_momentum_jacobian(&q, &u, 1.0, &mut values);
        // and adds s times it
        let mut twice = vec![1.0; 2 * nb * nb];
        mass.add_momentum_jacobian(&q, &u, -2.0, &mut twice);
        assert!(twice.iter().zip(&values).all(|(t, v)| (t - (1.0 - 2.0 * v)).abs() <= 1e-12 * (1.0 + v.abs())));
        let top = values.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(top > 0.0);
        let mut err = 0.0f64;
        for b in 0..n {
            let d = 1e-5 * (1.0 + q[b].abs());
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[b] += d;
            qm[b] -= d;
            let (mut mp, mut mm) = (vec![0.0; n], vec![0.0; n]);
            mass.apply(&qp, &u, &mut mp);
            mass.apply(&qm, &u, &mut mm);
            for a in 0..n {
                let fd = (mp[a] - mm[a]) / (2.0 * d);
                // strand s's block at s·nb², column-major; zero between strands
                let (sa, sb) = (a / nb, b / nb);
                let exact = if sa == sb { values[sa * nb * nb + (b % nb) * nb + a % nb] } else { 0.0 };
                err = err.max((exact - fd).abs());
            }
        }
        let rel = err / top;
        worst = worst.max(rel);
        println!("momentum Jacobian, curvatures up to {scale}/m: max |exact − central difference| = {rel:.1e} of its largest entry");
        assert!(rel < 1e-7, "scale {scale}: momentum Jacobian off central differences by {rel:.2e}");
    }
    println!("momentum Jacobian vs central differences: worst {worst:.1e}");
}

#[test]
fn every_super_helix_force_matches_finite_differences_on_strongly_curved_states() {
    // The catalogue property test samples near the straight start (series branch); here up to
    // |Ω|ℓ ≈ 3 rad per element (closed-form branch), with velocities, damping and a tip load.
    let set = [
        ("elements", "3".to_string()),
        ("length", "0.06".into()),
        ("damping", "0.7".into()),
        ("damping_time", "0.01".into()),
        ("curvature", "30".into()),
        ("torsion", "-20".into()),
    ];
    let mut m = build(&set);
    let geom = strand_super_helix::geometry_of(&m).unwrap();
    m.forces.push(Box::new(SuperHelixField::new(FieldKind::TipLoad { force: [-1e-5, 2e-5, 3e-5] }, geom, 0)));
    let n = m.ndof();
    for seed in 0..4u64 {
        let q = random(seed, n, 80.0);
        let v = random(seed + 7, n, 40.0);
        for f in &m.forces {
            let r = check_force(f.as_ref(), n, &q, &v, 0.0, &JacobianCheckOptions::default());
            assert!(r.pass, "{r:#?}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Cantilever under self-weight.

fn tight(max_iterations: usize) -> StaticSettings {
    StaticSettings { abs_tol: 1e-20, rel_tol: 1e-11, max_iterations }
}

#[test]
fn cantilever_tip_drop_converges_to_the_beam_formula() {
    // L = 1 cm: w·L³/(8·EI) ≈ 1e-3 rad, small deflection (the geometric nonlinearity is ~1e-6).
    let (mut hs, mut errs) = (Vec::new(), Vec::new());
    for n in [2usize, 4, 8, 16, 32] {
        let set = [("elements", n.to_string()), ("length", "0.01".into())];
        let c = constants(&set);
        let m = build(&set);
        let eq = statics::solve(&m, &tight(100)).expect("cantilever equilibrium");
        let drop = -strand::tip(&m, &eq.x).unwrap()[2];
        let exact = c.weight * c.length.powi(4) / (8.0 * c.bend);
        let e = (drop - exact).abs() / exact;
        println!(
            "super-helix cantilever N={n:3}: tip drop {drop:.8e}, wL⁴/8EI {exact:.8e}, rel err {e:.3e}, {} iterations",
            eq.iterations
        );
        hs.push(1.0 / n as f64);
        errs.push(e);
    }
    let p = fitted_order(&hs, &errs);
    println!("super-helix cantilever: observed order {p:.2}");
    assert!(errs.windows(2).all(|w| w[1] < w[0]), "{errs:?}");
    assert!(p > 1.8, "order {p:.2}");
    assert!(errs[4] < 1e-3, "{errs:?}");
}

// ---------------------------------------------------------------------------------------------
// Euler buckling (same structure as the rod's test in tests/strand.rs).

/// The strand without gravity under a compressive tip load `P` along its axis (`−x`).
fn column(n: usize, p: f64) -> Model {
    let mut m = build(&[("elements", n.to_string()), ("g", "0".into())]);
    let geom = strand_super_helix::geometry_of(&m).unwrap();
    m.forces.push(Box::new(SuperHelixField::new(FieldKind::TipLoad { force: [-p, 0.0, 0.0] }, geom, 0)));
    m
}

/// `K = −∂F/∂q` densely: the model's own Jacobian assembly, summed into a dense matrix.
fn stiffness(m: &Model, y: &[f64]) -> DMatrix<f64> {
    let mut asm = pbm_testbed::assembly::Assembly::new(m);
    asm.eval_jacobians(m, y, &vec![0.0; m.ndof()], 0.0);
    -asm.dfdy.to_dense(m.ndof())
}

/// The straight column (`q = 0`, no stretch in reduced coordinates) is stable: `K` positive definite.
fn straight_is_stable(n: usize, p: f64) -> bool {
    let m = column(n, p);
    stiffness(&m, &m.y0).cholesky().is_some()
}

/// The complete elliptic integral of the first kind `K(p) = π/(2·AGM(1, √(1 − p²)))`.
fn elliptic_k(p: f64) -> f64 {
    let (mut a, mut b) = (1.0f64, (1.0 - p * p).sqrt());
    for _ in 0..40 {
        (a, b) = (0.5 * (a + b), (a * b).sqrt());
    }
    PI / (2.0 * a)
}

#[test]
fn clamped_column_buckles_at_the_euler_load() {
    let c = constants(&[]);
    let euler = PI * PI * c.bend / (4.0 * c.length * c.length);
    let (mut hs, mut errs) = (Vec::new(), Vec::new());
    for n in [5usize, 10, 20, 40] {
        let (mut lo, mut hi) = (0.5 * euler, 2.0 * euler);
        assert!(straight_is_stable(n, lo) && !straight_is_stable(n, hi));
        for _ in 0..50 {
            let mid = 0.5 * (lo + hi);
            if straight_is_stable(n, mid) {
                lo = mid
            } else {
                hi = mid
            }
        }
        let e = (lo - euler).abs() / euler;
        println!("super-helix buckling N={n:3}: discrete P_cr {lo:.8e} N, Euler {euler:.8e}, rel err {e:.3e}");
        hs.push(1.0 / n as f64);
        errs.push(e);
    }
    let p = fitted_order(&hs, &errs);
    println!("super-helix buckling: observed order {p:.2}");
    assert!(errs.windows(2).all(|w| w[1] < w[0]) && p > 1.8 && errs[3] < 1e-3, "{errs:?}");

    // Static solves from a slightly bent start: straight below P_cr, the elastica above it
    // (k·L = K(p), lateral tip deflection 2p/k; Timoshenko & Gere §2.7; the clamp is exact at s = 0).
    let n = 20;
    for (factor, buckles) in [(0.9, false), (1.2, true)] {
        let m = column(n, factor * euler);
        let y: Vec<f64> = (0..m.ndof()).map(|i| if i % 3 == 2 { 1.0 } else { 0.0 }).collect();
        // Generalised forces of the bent start are ~EI·κ·ℓ ≈ 7e-11 N·m²; the energy line search
        // stalls near √(ε·U·K) ≈ 1e-17, so 1e-15 (curvature error ~1e-15/(EI·ℓ) ≈ 1e-5 /m).
        // The straight solve is linear and reaches round-off with the tight setting.
        let s = if buckles { StaticSettings { abs_tol: 1e-15, rel_tol: 0.0, max_iterations: 500 } } else { tight(500) };
        let eq = statics::solve_from(&m, &y, &s).expect("column equilibrium");
        let tip = strand::tip(&m, &eq.x).unwrap();
        let lateral = (tip[1] * tip[1] + tip[2] * tip[2]).sqrt() / c.length;
        println!("super-helix column P = {factor}·P_euler: tip lateral deflection {lateral:.4e}·L, tip x {:.4}·L, {} iterations", tip[0] / c.length, eq.iterations);
        if buckles {
            let k = (factor * euler / c.bend).sqrt();
            let (mut lo, mut hi) = (0.0, 1.0 - 1e-12);
            for _ in 0..100 {
                let mid = 0.5 * (lo + hi);
                if elliptic_k(mid) < k * c.length {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            let elastica = 2.0 * lo / k / c.length;
            let err = (lateral - elastica).abs() / elastica;
            println!("super-helix column: elastica lateral deflection {elastica:.4e}·L (rel err {err:.2e})");
            // Piecewise-constant curvature at N = 20: the buckling load is off by ~1e-3 (above),
            // the post-buckled amplitude by the same order.
            assert!(err < 1e-2, "post-buckling amplitude of the elastica");
        } else {
            assert!(lateral < 1e-10, "straight below the Euler load");
        }
    }
}

#[test]
fn simulate_and_static_report_the_tip_of_a_super_helix() {
    let m = build(&[("elements", "5".into())]);
    assert_eq!(m.ndof(), 15);
    assert!(m.fixed.iter().all(|&f| !f) && m.mass.depends_on_state() && m.mass.lumped().is_none());
    assert_eq!(strand::tip(&m, &m.y0), Some([0.1, 0.0, 0.0]));
    // Two strands: the tip is the first strand's; both strands carry the same equilibrium.
    let m2 = build(&[("elements", "5".into()), ("strands", "2".into()), ("length", "0.01".into())]);
    let eq = statics::solve(&m2, &tight(100)).unwrap();
    assert!(eq.x[..15].iter().zip(&eq.x[15..]).all(|(a, b)| a == b));
    assert!(strand::tip(&m2, &eq.x).unwrap()[2] < 0.0);
}

#[test]
fn the_strand_experiment_writes_its_figures_and_tables() {
    use pbm_testbed::experiments::strand::{run, Options};
    let dir = std::env::temp_dir().join(format!("pbm-strand-experiment-{}", std::process::id()));
    let report = run(&Options::tiny(), &dir).expect("experiment runs");
    for f in &report.figures {
        assert!(dir.join(format!("{}.png", f.file)).exists(), "{}", f.file);
    }
    let helix = std::fs::read_to_string(dir.join("strand/natural_helix.csv")).unwrap();
    for line in helix.lines().skip(1) {
        let err: f64 = line.split(',').nth(1).unwrap().parse().unwrap();
        assert!(err < 1e-13, "natural helix radius error {err}");
    }
    let cant = std::fs::read_to_string(dir.join("strand/cantilever.csv")).unwrap();
    let rows: Vec<Vec<f64>> =
        cant.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    // Halving Δl divides the Super-Helix's error by 4 (second order) and the rod's by ~2.
    assert!((rows[0][2] / rows[1][2] - 4.0).abs() < 0.1 && rows[1][1] > rows[1][2], "{rows:?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn analytic_jacobians_and_mass_matrix_equal_the_nested_dual_reference() {
    // Two exact methods of the same derivatives: they may differ by round-off only. Entries are
    // compared relative to the largest entry of the matrix (sums of ~10² products of that size:
    // a few hundred ε ≈ 1e-13); curvatures up to 80/m (both helix-function branches), velocities,
    // and a tip load on the last point.
    let geom = Geometry { elements: 5, ell: 0.02, line_mass: 1.3e-5, section: 2e-3 };
    let n = geom.ndof();
    let kinds = [
        FieldKind::Gravity { g: 9.81 },
        FieldKind::Inertia,
        FieldKind::Drag { c: 0.7 },
        FieldKind::TipLoad { force: [-1e-5, 2e-5, 3e-5] },
    ];
    let (mut worst, mut worst_force) = (0.0f64, 0.0f64);
    for seed in 0..3u64 {
        let q = random(seed, n, 80.0);
        let v = random(seed + 11, n, 40.0);
        for kind in kinds {
            let f = SuperHelixField::new(kind, geom, 0);
            let (mut ay, mut av, mut dy, mut dv) =
                (vec![0.0; n * n], vec![0.0; n * n], vec![0.0; n * n], vec![0.0; n * n]);
            f.jacobians(&q, &v, 0.0, &mut ay, &mut av);
            f.jacobians_by_duals(&q, &v, &mut dy, &mut dv);
            // The plain force (through the frames) against one Tv chain pass: same sums in
            // another order, so round-off of the largest term.
            let (mut fa, mut fd) = (vec![0.0; n], vec![0.0; n]);
            f.add_force(&q, &v, 0.0, &mut fa);
            f.force_by_duals(&q, &v, &mut fd);
            let fscale = fd.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let ferr = fa.iter().zip(&fd).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(ferr <= 1e-12 * fscale, "{kind:?} force seed {seed}: {ferr:.2e} of {fscale:.2e}");
            worst_force = worst_force.max(ferr / fscale);
            for (a, b) in [(&ay, &dy), (&av, &dv)] {
                let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                let err = a.iter().zip(b.iter()).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
                if scale > 0.0 {
                    worst = worst.max(err / scale);
                    assert!(err <= 1e-12 * scale, "{kind:?} seed {seed}: {err:.2e} of {scale:.2e}");
                } else {
                    assert_eq!(err, 0.0);
                }
            }
        }
        let (mut m1, mut m2) = (vec![0.0; n * n], vec![0.0; n * n]);
        kin::mass_matrix(&geom, &q, &mut kin::MassBuf::new(&geom), &mut m1);
        let mut fr = pbm_testbed::super_helix::analytic::Frames::<1>::new(&geom);
        fr.update(&[&q], &[&v]);
        fr.mass_matrix(0, &mut m2);
        let scale = m1.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let err = m1.iter().zip(&m2).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(err <= 1e-12 * scale, "mass matrix seed {seed}: {err:.2e} of {scale:.2e}");
    }
    println!("analytic vs nested-dual Jacobians: worst relative difference {worst:.1e}; forces {worst_force:.1e}");
}

// ---------------------------------------------------------------------------------------------
// The cross-section's rotary inertia.

/// `M(q)` of one strand of `geom` (column-major `3N × 3N`) by the twists' pass.
fn mass_of(geom: &Geometry, q: &[f64]) -> DMatrix<f64> {
    use pbm_testbed::super_helix::mass::{mass_matrix_by_twists, TwistBuf};
    let n = geom.ndof();
    let mut m = vec![0.0; n * n];
    mass_matrix_by_twists(geom, q, &mut TwistBuf::new(geom), &mut m);
    DMatrix::from_column_slice(n, n, &m)
}

#[test]
fn the_straight_strands_twist_mass_is_the_sections_closed_form_and_m_is_positive_definite() {
    // At q = 0 the twist rates τ̇ᵢ spin the sections about n₀ = +x and move no centreline mass,
    // so the twist block is the rotary energy ½ρJ∫ω_x² ds alone, with ω_x(s) = Σᵢ τ̇ᵢ·Wᵢ(s),
    // Wᵢ = clip(s − sᵢ, 0, ℓ): M_ij = ρJℓ³·(N − 1 − max(i, j) + (1/3 if i = j else 1/2)), exact
    // under 4-point Gauss (degree 2 in s). It is decoupled from the bending coordinates (Θ is
    // diagonal in [n₀ n₁ n₂] and the section's points have zero first moment). Without the
    // rotary inertia this block was zero: M singular, explicit methods refused the strand.
    let m = build(&[("elements", "10".into()), ("start", "straight".into())]);
    let geom = strand_super_helix::geometry_of(&m).unwrap();
    let p = resolved(&[]);
    let (nel, n) = (geom.elements, geom.ndof());
    let (rho, r) = (p.real("rho"), p.real("radius"));
    let rho_j = rho * PI * r.powi(4) / 2.0;
    let mut mv = vec![0.0; n * n];
    m.mass.fill(&m.y0, &mut mv);
    let mm = DMatrix::from_column_slice(n, n, &mv);
    let top = mm.amax();
    let ell3 = geom.ell.powi(3);
    let (mut twist_err, mut coupling) = (0.0f64, 0.0f64);
    for i in 0..nel {
        for j in 0..nel {
            let a = nel - 1 - i.max(j);
            let exact = rho_j * ell3 * (a as f64 + if i == j { 1.0 / 3.0 } else { 0.5 });
            twist_err = twist_err.max((mm[(3 * i, 3 * j)] - exact).abs() / (rho_j * ell3));
            for b in 1..3 {
                coupling = coupling.max(mm[(3 * i, 3 * j + b)].abs());
            }
        }
    }
    let twist: DMatrix<f64> = DMatrix::from_fn(nel, nel, |i, j| mm[(3 * i, 3 * j)]);
    let tw_eig = twist.clone().symmetric_eigen().eigenvalues;
    let (tw_min, tw_max) = (tw_eig.min(), tw_eig.max());
    let eig = mm.clone().symmetric_eigen().eigenvalues;
    println!(
        "M(0), N = {nel}: twist block vs ρJℓ³·A rel err {twist_err:.1e}, twist–bend coupling {:.1e} of max entry; \
         λ_min(M) = {:.4e} = {:.4} ρJℓ²L (twist block's λ_min {tw_min:.4e}), λ_max = {:.4e}, λ_min/λ_max = {:.2e}",
        coupling / top,
        eig.min(),
        eig.min() / (rho_j * geom.ell * geom.ell * 0.1),
        eig.max(),
        eig.min() / eig.max()
    );
    // The twists' pass sums moments of absolute positions (|x| ≤ L) for an entry of size
    // ρA·b²: it cancels (L/b)² ≈ 1e7 of its terms' size, so round-off is ~100·ε·(L/b)² of
    // the entry (measured 3.4e-8; a wrong inertia is off by O(1)).
    let cancel = (0.1 / geom.section).powi(2);
    assert!(twist_err < 100.0 * f64::EPSILON * cancel, "twist block off the closed form: {twist_err:.2e}");
    assert!(coupling <= 1e-14 * top, "twist couples to bending at q = 0: {coupling:.2e}");
    assert!(mm.clone().cholesky().is_some() && twist.cholesky().is_some(), "M(0) not positive definite");
    // the smallest eigenvalue is the twist block's (bending rows carry ρA ≫ ρJ/ℓ²): the
    // eigen-solver's absolute error is ~ε·λ_max, so compare at that resolution
    assert!(
        eig.min() > 0.0 && (eig.min() - tw_min).abs() <= 1e3 * f64::EPSILON * eig.max(),
        "λ_min {:.4e} vs twist {tw_min:.4e}",
        eig.min()
    );
    assert!(tw_max <= eig.max());
}

#[test]
fn rotary_mass_equals_an_independent_quadrature_of_the_frames_angular_velocity() {
    // M(q) with the section's points minus M(q) of the centreline alone is the rotary mass
    // M_rot,ab = ρ∫[J·c⁰_a c⁰_b + I·c¹_a c¹_b + I·c²_a c²_b] ds with c⁰ = ∂n₁·n₂, c¹ = ∂n₂·n₀,
    // c² = ∂n₀·n₁ (ω·nₖ along q_a), here from the frames R(s) = Rⱼ·exp(u[qⱼ]×) on dual numbers
    // (no twists, no section points) at the same Gauss points; ρJ = ρS·b², ρI = ρS·b²/2 for the
    // section radius b. Curvatures up to 80/m; b = 4 mm (so M_rot is 1e-3 of M and the
    // difference loses 3 digits): agreement to 1e-11 of M_rot's largest entry.
    use pbm_testbed::super_helix::dual::Dual;
    let b = 4e-3;
    let with = Geometry { elements: 5, ell: 0.02, line_mass: 1.3e-5, section: b };
    let without = Geometry { section: 0.0, ..with };
    let (nel, n) = (with.elements, with.ndof());
    let mut worst = 0.0f64;
    for (seed, scale) in [(1u64, 0.0), (2, 1.0), (3, 30.0), (4, 80.0)] {
        let q = random(seed, n, scale);
        let diff = mass_of(&with, &q) - mass_of(&without, &q);
        // c[a][p] = (c⁰, c¹, c²) of column a at point p
        let mut c = vec![Vec::new(); n];
        let mut weights = Vec::new();
        for (a, ca) in c.iter_mut().enumerate() {
            let mut rm: kin::M3<Dual<f64, 1>> = kin::identity();
            for j in 0..nel {
                let qj: [Dual<f64, 1>; 3] = std::array::from_fn(|k| {
                    if 3 * j + k == a {
                        Dual::var(q[3 * j + k], 0)
                    } else {
                        Dual::lift(q[3 * j + k])
                    }
                });
                for k in 0..kin::QUAD {
                    let (u, mass) = with.quadrature(k);
                    let r = kin::mat_mul(&rm, &kin::local_rotation(&qj, u));
                    let col = |i: usize| [r[0][i], r[1][i], r[2][i]];
                    let dot_d =
                        |x: [Dual<f64, 1>; 3], y: [Dual<f64, 1>; 3]| (0..3).map(|t| x[t].d[0] * y[t].v).sum::<f64>();
                    ca.push([dot_d(col(1), col(2)), dot_d(col(2), col(0)), dot_d(col(0), col(1))]);
                    if a == 0 {
                        weights.push(mass);
                    }
                }
                rm = kin::mat_mul(&rm, &kin::local_rotation(&qj, with.ell));
            }
        }
        let reference = DMatrix::from_fn(n, n, |a, d| {
            weights
                .iter()
                .enumerate()
                .map(|(p, m)| {
                    m * b * b * (c[a][p][0] * c[d][p][0] + 0.5 * (c[a][p][1] * c[d][p][1] + c[a][p][2] * c[d][p][2]))
                })
                .sum::<f64>()
        });
        let err = (&diff - &reference).amax() / reference.amax();
        worst = worst.max(err);
        assert!(err < 1e-11, "scale {scale}: rotary mass off the frames' reference by {err:.2e}");
    }
    println!("rotary mass vs the frames' quadrature: worst relative difference {worst:.1e}");
}

/// Run `integrator` on `model` from its initial state for `t_end` at step `h`; the total
/// energies `(E₀, max E)` and the largest |E₀ − E| or an error.
fn run(m: &Model, integrator: &str, h: f64, t_end: f64) -> Result<(f64, f64, f64), String> {
    use pbm_testbed::integrators::{self, NewtonSettings, State, Workspace};
    let integ = integrators::by_name(integrator, NewtonSettings::default()).unwrap();
    let mut ws = Workspace::new(m, "auto").map_err(|e| e.to_string())?;
    integ.prepare(m, &mut ws).map_err(|e| e.to_string())?;
    let mut s = State::initial(m);
    let e0 = m.total_energy(&s.y, &s.v);
    let (mut top, mut spread) = (e0, 0.0f64);
    let steps = (t_end / h).round() as usize;
    for k in 0..steps {
        integ.step(m, &mut s, h, &mut ws).map_err(|e| format!("step {k}: {e}"))?;
        let e = m.total_energy(&s.y, &s.v);
        if !e.is_finite() || s.y.iter().chain(&s.v).any(|x| !x.is_finite()) {
            return Err(format!("step {k}: not finite"));
        }
        top = top.max(e);
        spread = spread.max((e - e0).abs());
    }
    Ok((e0, top, spread))
}

#[test]
fn implicit_integrators_run_the_curly_super_helix_from_its_natural_shape_and_the_dissipative_ones_lose_energy() {
    // Issue 17: κ = 20, τ = 10 /m, 10 elements, g = 9.81, released at rest from the natural
    // helix, with and without air drag, at h = 1/60 and 1e-3 s for 1 s. Before the rotary
    // inertia every h failed within a few steps (block LU singular or non-finite); with M(qₙ)
    // frozen in the stage, undamped implicit midpoint stalled in Newton at t ≈ 0.36 s (h = 1e-3)
    // and BDF2 rose 1.3e-4·mgL above E₀: both now take M at their stage (and its tangent).
    // Energy scale: the strand's weight times its length, m·g·L (1.0e-5 J). Every method but
    // undamped midpoint dissipates: E never exceeds E₀ by more than 1e-9·mgL (Newton stops at
    // 1e-9 of the stage's impulse scale, so a step's energy is exact to about that fraction;
    // E's own rounding is ~1e-16·mgL); measured: exactly 0 in every run. Undamped midpoint
    // (symplectic, no dissipation) oscillates with an O(h²) amplitude: measured max|E − E₀| =
    // 1.6e-3·mgL at 1/60 and 7.9e-6·mgL at 1e-3 (ratio 200, h² gives 278), bounded at 2.5
    // times those so that a drift is caught.
    let mut report = Vec::new();
    for damping in ["0", "2"] {
        let m = build(&[
            ("elements", "10".into()),
            ("curvature", "20".into()),
            ("torsion", "10".into()),
            ("damping", damping.into()),
            ("start", "rest".into()),
        ]);
        let c = constants(&[]);
        let scale = c.weight * c.length * c.length;
        for integrator in ["semi-implicit", "backward-euler", "bdf2", "implicit-midpoint"] {
            for h in [1.0 / 60.0, 1e-3] {
                let (e0, top, spread) = run(&m, integrator, h, 1.0)
                    .unwrap_or_else(|e| panic!("{integrator} damping={damping} h={h:.3e}: {e}"));
                let rise = (top - e0) / scale;
                report.push(format!(
                    "{integrator:17} c={damping} h={h:.2e}: max(E − E₀) = {rise:+.1e}·mgL, max|E − E₀| = {:.2e}·mgL",
                    spread / scale
                ));
                if integrator == "implicit-midpoint" && damping == "0" {
                    let bound = if h > 0.01 { 4e-3 } else { 2e-5 };
                    assert!(
                        spread / scale < bound,
                        "undamped midpoint h={h:.3e}: |E − E₀| reached {:.2e}·mgL",
                        spread / scale
                    );
                } else {
                    assert!(
                        rise <= 1e-9,
                        "{integrator} damping={damping} h={h:.3e}: energy rose above its start by {rise:.2e}·mgL"
                    );
                }
            }
        }
    }
    println!("{}", report.join("\n"));
}

#[test]
fn implicit_midpoint_and_bdf2_keep_second_order_on_the_curly_super_helix_whose_mass_moves() {
    // A soft curly strand (E = 1e5 Pa, κ = 20, τ = 10 /m, 5 elements, no gravity) released from
    // straight: it curls up into its helix within the run, so M(q) changes at O(1) (|q| from 0
    // to 24/m). Every mode is resolved (the stiffest, an element's twist, √(G/ρ)/ℓ ≈ 255 rad/s:
    // h·ω ≤ 0.05). The configuration at t = 0.05 s against the same method at h/8 of the finest
    // step (its own error 1/64 of the finest's); observed orders from h = 2e-4 to 5e-5. With
    // M frozen at the step's start both were first order here (0.97 and 1.1 measured before).
    let m = build(&[
        ("elements", "5".into()),
        ("curvature", "20".into()),
        ("torsion", "10".into()),
        ("E", "1e5".into()),
        ("g", "0".into()),
        ("start", "straight".into()),
    ]);
    let t_end = 0.05;
    let hs = [2e-4, 1e-4, 5e-5];
    for integrator in ["implicit-midpoint", "bdf2"] {
        let reference = final_state(&m, integrator, hs[2] / 8.0, t_end);
        let top = reference.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        let errs: Vec<f64> = hs
            .iter()
            .map(|&h| {
                final_state(&m, integrator, h, t_end)
                    .iter()
                    .zip(&reference)
                    .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()))
                    / top
            })
            .collect();
        let order = fitted_order(&hs, &errs);
        println!("{integrator}: relative errors {errs:?} at h = {hs:?}: observed order {order:.2}");
        assert!(order >= 1.9, "{integrator}: observed order {order:.2} (errors {errs:?})");
    }
}

/// The configuration `q` after `t_end` at step `h` from the model's initial state.
fn final_state(m: &Model, integrator: &str, h: f64, t_end: f64) -> Vec<f64> {
    use pbm_testbed::integrators::{self, NewtonSettings, State, Workspace};
    let integ = integrators::by_name(integrator, NewtonSettings::default()).unwrap();
    let mut ws = Workspace::new(m, "auto").unwrap();
    integ.prepare(m, &mut ws).unwrap();
    let mut s = State::initial(m);
    for k in 0..(t_end / h).round() as usize {
        integ.step(m, &mut s, h, &mut ws).unwrap_or_else(|e| panic!("{integrator} h={h:.2e} step {k}: {e}"));
    }
    s.y
}

#[test]
fn backward_euler_and_bdf2_run_the_curly_super_helix_from_straight_and_lose_energy() {
    // Issue 17's straight start (`start=straight`) of the curly strand (κ = 20, τ = 10 /m, 10
    // elements, g = 9.81, damping 0 and 2) for 1 s: the natural curvature's whole elastic energy
    // is released at once, and most of it goes into the elements' twist (ω ≈ √(G/ρ)/ℓ ≈ 9e4
    // rad/s with the section's rotary inertia; twist rates of 1e5–1e6 rad/s were measured in the
    // first steps). Backward Euler runs it at h = 1/60 and 1e-3, BDF2 at 1/60 and, with air
    // drag, at 1e-3 (through Newton's fallback to the frozen mass and back, see
    // `integrators::newton`), each with E never above E₀ (1e-9·mgL, as for the rest start;
    // measured exactly 0). Measured and not asserted here: implicit midpoint (no damping of the
    // ringing twist) fails in Newton within 2 ms at every h tried from 1/60 down to 3e-5 s
    // (h·ω ≥ 2), with M frozen as well as at the stage; undamped BDF2 at 1e-3 fails in Newton at
    // t = 0.069 s (0.021 s without the fallback); the
    // semi-implicit step (one linearised iteration) grows the energy from the first steps to a
    // non-finite state or a NaN pivot in the block LU (t = 0.029–0.042 s at 1e-3, 0.003 s at
    // 3e-5): not a singular M (M is positive definite at q = 0 with the rotary inertia, and the
    // state stays finite until the energy has grown by orders of magnitude).
    for damping in ["0", "2"] {
        let m = build(&[
            ("elements", "10".into()),
            ("curvature", "20".into()),
            ("torsion", "10".into()),
            ("damping", damping.into()),
            ("start", "straight".into()),
        ]);
        let c = constants(&[]);
        let scale = c.weight * c.length * c.length;
        let mut runs = vec![("backward-euler", 1.0 / 60.0), ("backward-euler", 1e-3), ("bdf2", 1.0 / 60.0)];
        if damping == "2" {
            runs.push(("bdf2", 1e-3));
        }
        for (integrator, h) in runs {
            let (e0, top, spread) = run(&m, integrator, h, 1.0)
                .unwrap_or_else(|e| panic!("straight {integrator} damping={damping} h={h:.3e}: {e}"));
            let rise = (top - e0) / scale;
            println!("straight {integrator:15} c={damping} h={h:.2e}: max(E − E₀) = {rise:+.1e}·mgL, max|E − E₀| = {:.2e}·mgL", spread / scale);
            assert!(
                rise <= 1e-9,
                "straight {integrator} damping={damping} h={h:.3e}: energy rose above its start by {rise:.2e}·mgL"
            );
        }
    }
}

#[test]
fn explicit_and_symplectic_euler_run_the_straight_super_helix_below_their_measured_limit() {
    // With the rotary inertia M(0) is regular, so the explicit methods run the straight strand
    // (they refused it before: singular mass). Limits measured by `pbm stability --model strand
    // --param kind=super-helix --param curvature=20 --param torsion=10 --param start=straight
    // --integrator NAME` (energy above rest below G = 2 times its start over T): explicit Euler
    // 7.73e-7 s over T = 1e-4 s (`--t-end 1e-4 --h-min 1e-9`; it grows the energy of undamped
    // modes at any h, so its limit shrinks with T), symplectic Euler 1.97e-7 s over T = 0.02 s.
    // At half the limit the run stays below the criterion, at twice it exceeds it (so this can
    // fail if the mass or the stiffest mode changes).
    let m = build(&[
        ("elements", "10".into()),
        ("curvature", "20".into()),
        ("torsion", "10".into()),
        ("start", "straight".into()),
    ]);
    let rest = pbm_testbed::stability::rest_energy(&m);
    for (integrator, limit, t_end) in [("explicit-euler", 7.73e-7, 1e-4), ("symplectic-euler", 1.97e-7, 0.02)] {
        let growth = |h: f64| match run(&m, integrator, h, t_end) {
            Err(_) => f64::INFINITY,
            Ok((e0, top, _)) => (top - rest) / (e0 - rest),
        };
        let (below, above) = (growth(0.5 * limit), growth(2.0 * limit));
        println!("{integrator}: energy above rest grows ×{below:.3} at h = {:.2e}, ×{above:.3e} at h = {:.2e} (limit {limit:.2e}, T = {t_end:e})", 0.5 * limit, 2.0 * limit);
        assert!(below < 2.0, "{integrator} unstable at half its measured limit: ×{below:.3}");
        assert!(above > 2.0, "{integrator} stable at twice its measured limit: ×{above:.3}");
    }
}

// ---------------------------------------------------------------------------------------------
// First bending frequency of a short cantilever.

/// The smallest `λ` of `K·v = λ·M·v` (`M` positive definite) and its mode, `λ` as the Rayleigh
/// quotient of the eigen-solver's vector (exact to second order in the vector's error, so the
/// conditioning of `M` enters squared: the rotary shift, ~1e-5 of f₁, is resolved).
fn lowest_mode(k: &DMatrix<f64>, m: &DMatrix<f64>) -> (f64, nalgebra::DVector<f64>) {
    let l = m.clone().cholesky().expect("M positive definite").l();
    let li = l.clone().try_inverse().unwrap();
    let c = &li * k * li.transpose();
    let c = (&c + c.transpose()) * 0.5;
    let e = c.symmetric_eigen();
    let i = e.eigenvalues.imin();
    let v = li.transpose() * e.eigenvectors.column(i);
    ((v.transpose() * k * &v)[(0, 0)] / (v.transpose() * m * &v)[(0, 0)], v)
}

/// The cantilever's first mode `φ(x) = cosh βx − cos βx − σ(sinh βx − sin βx)` on `[0, 1]`:
/// `∫φ′² / ∫φ²` by composite Simpson (2000 panels: 1e-13).
fn cantilever_mode_ratio() -> f64 {
    let beta: f64 = 1.875_104_068_711_961;
    let sigma = (beta.cosh() + beta.cos()) / (beta.sinh() + beta.sin());
    let phi = |x: f64| (beta * x).cosh() - (beta * x).cos() - sigma * ((beta * x).sinh() - (beta * x).sin());
    let dphi = |x: f64| beta * ((beta * x).sinh() + (beta * x).sin() - sigma * ((beta * x).cosh() - (beta * x).cos()));
    let simpson = |f: &dyn Fn(f64) -> f64| {
        let n = 2000;
        let h = 1.0 / n as f64;
        (0..=n)
            .map(|i| {
                f(i as f64 * h)
                    * if i == 0 || i == n {
                        1.0
                    } else if i % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    }
            })
            .sum::<f64>()
            * h
            / 3.0
    };
    simpson(&|x| dphi(x).powi(2)) / simpson(&|x| phi(x).powi(2))
}

#[test]
fn first_bending_frequency_of_a_2cm_strand_converges_to_the_cantilever_and_rotary_inertia_lowers_it_by_rayleighs_shift()
{
    // Linearised about the straight rest (g = 0, κ̄ = τ̄ = 0), the bending coordinates (twist is
    // decoupled at q = 0) give K·v = ω²·M·v with K = ℓ·EI, M = M(0). Against the Euler–Bernoulli
    // cantilever f₁ = 1.8751²/(2π)·√(EI/(ρA·L⁴)) (53.13 Hz for r = 50 µm, E = 3 GPa, ρ = 1300,
    // L = 2 cm): without rotary inertia the error falls at second order in ℓ (piecewise-constant
    // curvature). The section's rotary inertia ρI adds ½ρI∫ẇ′² to the kinetic energy, so by
    // Rayleigh's quotient f₁ moves by δ = −½·(I/A)/L²·∫φ′²/∫φ² (φ the cantilever's mode on
    // [0, 1]; first order in (r/L)² ≈ 6e-6, the next term ~1e-11): the measured shift must be
    // that within 1 % at N = 40 (the discrete mode shape differs from φ by O(1/N²)).
    let (length, r, e, rho): (f64, f64, f64, f64) = (0.02, 50e-6, 3e9, 1300.0);
    let (area, inertia) = (PI * r * r, PI * r.powi(4) / 4.0);
    let f_exact = 1.875_104_068_711_961f64.powi(2) / (2.0 * PI) * (e * inertia / (rho * area * length.powi(4))).sqrt();
    let shift_exact = -0.5 * (inertia / area) / (length * length) * cantilever_mode_ratio();
    let (mut hs, mut errs, mut shifts) = (Vec::new(), Vec::new(), Vec::new());
    let mut rows = Vec::new();
    for nel in [5usize, 10, 20, 40] {
        let mut f = [0.0; 2];
        for (slot, rotary) in [false, true].into_iter().enumerate() {
            let geom = Geometry::disc(nel, length / nel as f64, rho, r, rotary);
            let m = mass_of(&geom, &vec![0.0; geom.ndof()]);
            let bend: Vec<usize> = (0..geom.ndof()).filter(|i| i % 3 != 0).collect();
            let mb = DMatrix::from_fn(bend.len(), bend.len(), |i, j| m[(bend[i], bend[j])]);
            let kb = DMatrix::from_diagonal_element(bend.len(), bend.len(), e * inertia * geom.ell);
            let (lambda, _) = lowest_mode(&kb, &mb);
            f[slot] = lambda.sqrt() / (2.0 * PI);
        }
        let shift = f[1] / f[0] - 1.0;
        rows.push(format!(
            "N = {nel:2}: f₁ = {:.6} Hz without rotary inertia (rel err {:+.3e}), {:.6} Hz with (rel err {:+.3e}); shift {shift:+.4e} (Rayleigh {shift_exact:+.4e})",
            f[0],
            f[0] / f_exact - 1.0,
            f[1],
            f[1] / f_exact - 1.0
        ));
        hs.push(1.0 / nel as f64);
        errs.push((f[0] / f_exact - 1.0).abs());
        shifts.push(shift);
    }
    let order = fitted_order(&hs, &errs);
    println!(
        "Super-Helix, L = 2 cm, f₁(Euler–Bernoulli) = {f_exact:.6} Hz:\n{}\nobserved order {order:.2}",
        rows.join("\n")
    );
    assert!((f_exact - 53.13).abs() < 0.01, "the field notes' f₁: {f_exact}");
    assert!(errs.windows(2).all(|w| w[1] < w[0]) && order > 1.8, "not second order: {errs:?}, {order:.2}");
    assert!(errs[3] < 1e-3, "N = 40 off the cantilever by {:.2e}", errs[3]);
    assert!(shifts.iter().all(|&s| s < 0.0), "rotary inertia must lower f₁: {shifts:?}");
    assert!(
        (shifts[3] / shift_exact - 1.0).abs() < 1e-2,
        "rotary shift {:.4e} vs Rayleigh {shift_exact:.4e}",
        shifts[3]
    );
}

#[test]
fn first_bending_frequency_of_the_2cm_rod_for_comparison() {
    // The discrete elastic rod (kind=rod, lumped node masses, no rotary inertia of bending)
    // linearised about the straight rest (g = 0): the smallest ω² of M⁻¹K on the free dofs is
    // its first bending mode. Its clamp (fixed x₀, x₁, θ₀) shortens the cantilever by about an
    // edge, so f₁ converges at first order: the error must fall with N and be within 10 % at
    // N = 40 (the clamp is being reworked; the values are printed for the report).
    let (length, r, e, rho): (f64, f64, f64, f64) = (0.02, 50e-6, 3e9, 1300.0);
    let (area, inertia) = (PI * r * r, PI * r.powi(4) / 4.0);
    let f_exact = 1.875_104_068_711_961f64.powi(2) / (2.0 * PI) * (e * inertia / (rho * area * length.powi(4))).sqrt();
    let mut errs = Vec::new();
    for nel in [5usize, 10, 20, 40] {
        let set = vec![
            ("kind".to_string(), "rod".to_string()),
            ("elements".into(), nel.to_string()),
            ("length".into(), length.to_string()),
            ("g".into(), "0".into()),
            ("start".into(), "straight".into()),
        ];
        let m = models::build("strand", &set).unwrap();
        let k = stiffness(&m, &m.y0);
        let free: Vec<usize> = (0..m.ndof()).filter(|&i| !m.fixed[i]).collect();
        let mut diag = vec![0.0; m.ndof()];
        m.mass.fill(&m.y0, &mut diag);
        let kf = DMatrix::from_fn(free.len(), free.len(), |i, j| k[(free[i], free[j])]);
        let mf = DMatrix::from_fn(free.len(), free.len(), |i, j| if i == j { diag[free[i]] } else { 0.0 });
        let (lambda, _) = lowest_mode(&kf, &mf);
        let f = lambda.sqrt() / (2.0 * PI);
        println!("rod N = {nel:2}: f₁ = {f:.6} Hz (rel err {:+.3e})", f / f_exact - 1.0);
        errs.push((f / f_exact - 1.0).abs());
    }
    assert!(errs.windows(2).all(|w| w[1] < w[0]) && errs[3] < 0.1, "rod f₁ errors {errs:?}");
}
