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
        let geom = Geometry { elements: n, ell: length / n as f64, line_mass: 1.0 };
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
        let m = build(&[("elements", n.to_string()), ("g", "0".into()), ("curvature", kappa.to_string()), ("torsion", tau.to_string())]);
        let eq = statics::solve(&m, &StaticSettings { abs_tol: 1e-14, rel_tol: 1e-12, max_iterations: 50 }).expect("helix");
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
    let geom = Geometry { elements: 4, ell: 0.025, line_mass: 1.0 };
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
fn every_super_helix_force_matches_finite_differences_on_strongly_curved_states() {
    // The catalogue property test samples near the straight start (series branch); here up to
    // |Ω|ℓ ≈ 3 rad per element (closed-form branch), with velocities, damping and a tip load.
    let set = [("elements", "3".to_string()), ("length", "0.06".into()), ("damping", "0.7".into()), ("internal_damping", "0.01".into()), ("curvature", "30".into()), ("torsion", "-20".into())];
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
        println!("super-helix cantilever N={n:3}: tip drop {drop:.8e}, wL⁴/8EI {exact:.8e}, rel err {e:.3e}, {} iterations", eq.iterations);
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
    let rows: Vec<Vec<f64>> = cant.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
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
    let geom = Geometry { elements: 5, ell: 0.02, line_mass: 1.3e-5 };
    let n = geom.ndof();
    let kinds = [FieldKind::Gravity { g: 9.81 }, FieldKind::Inertia, FieldKind::Drag { c: 0.7 }, FieldKind::TipLoad { force: [-1e-5, 2e-5, 3e-5] }];
    let (mut worst, mut worst_force) = (0.0f64, 0.0f64);
    for seed in 0..3u64 {
        let q = random(seed, n, 80.0);
        let v = random(seed + 11, n, 40.0);
        for kind in kinds {
            let f = SuperHelixField::new(kind, geom, 0);
            let (mut ay, mut av, mut dy, mut dv) = (vec![0.0; n * n], vec![0.0; n * n], vec![0.0; n * n], vec![0.0; n * n]);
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

#[test]
fn explicit_euler_on_a_straight_super_helix_is_a_typed_singular_mass_error() {
    // Straight, the twist of an element moves no centreline mass: M(q) (the contract's
    // ∫ρS ∂r·∂r ds) has a null space, and explicit Euler cannot form M⁻¹F. It must say so and
    // what to change, not panic; an implicit step (M − h²∂F/∂q is regular) runs from there.
    use pbm_testbed::integrators::{self, NewtonSettings, State, Workspace};
    use pbm_testbed::PbmError;
    let m = build(&[("elements", "4".into())]);
    let ee = integrators::by_name("explicit-euler", NewtonSettings::default()).unwrap();
    let mut ws = Workspace::new(&m, "auto").unwrap();
    ee.prepare(&m, &mut ws).unwrap();
    let err = ee.step(&m, &mut State::initial(&m), 1e-4, &mut ws).unwrap_err();
    assert!(matches!(err, PbmError::SingularMass { .. }), "{err}");
    assert!(err.to_string().contains("implicit integrator"), "{err}");
    let si = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let mut ws = Workspace::new(&m, "auto").unwrap();
    si.prepare(&m, &mut ws).unwrap();
    assert!(si.step(&m, &mut State::initial(&m), 1e-4, &mut ws).is_ok());
}

#[test]
fn block_lu_steps_equal_sparse_lu_steps_on_independent_strands() {
    // Two exact solvers of the same systems (block-lu assembled in place, the automatic choice;
    // sparse-lu through the CSC matrix): states after 20 steps agree to round-off, relative to
    // each state vector's largest entry (measured 2e-14; 1e-11 leaves room for other pivot
    // orders of systems with condition numbers ~1e4; a wrong slot or pivot gives O(1)).
    use pbm_testbed::integrators::{self, NewtonSettings, State, Workspace};
    let m = build(&[("elements", "4".into()), ("strands", "3".into()), ("curvature", "30".into()), ("torsion", "10".into()), ("damping", "0.2".into())]);
    let mut worst = 0.0f64;
    for name in ["semi-implicit", "backward-euler"] {
        let integ = integrators::by_name(name, NewtonSettings::default()).unwrap();
        let mut states = Vec::new();
        for solver in ["auto", "block-lu", "sparse-lu"] {
            let mut ws = Workspace::new(&m, solver).unwrap();
            assert_eq!(ws.solver.name(), if solver == "sparse-lu" { "sparse-lu" } else { "block-lu" });
            integ.prepare(&m, &mut ws).unwrap();
            let mut s = State::initial(&m);
            s.y.iter_mut().enumerate().for_each(|(i, q)| *q = [10.0, 0.0, 30.0][i % 3]);
            for _ in 0..20 {
                integ.step(&m, &mut s, 1e-3, &mut ws).unwrap();
            }
            states.push(s);
        }
        for s in &states[1..] {
            for (a, b) in [(&states[0].y, &s.y), (&states[0].v, &s.v)] {
                let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                let err = a.iter().zip(b.iter()).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
                worst = worst.max(err / scale);
                assert!(err <= 1e-11 * scale, "{name}: {err:.2e} of {scale:.2e}");
            }
        }
    }
    println!("block-lu vs sparse-lu after 20 steps: worst relative difference {worst:.1e}");
}

#[test]
fn one_strand_fields_force_equals_the_sum_of_the_separate_fields() {
    // The model's fused force (one frames pass, one fill with summed point forces) against the
    // sum of the separate fields: the same terms added in another order (round-off, 1e-13 of the
    // largest entry); with drag and a tip load, curvatures up to 80/m.
    use pbm_testbed::super_helix::field::StrandFields;
    let geom = Geometry { elements: 5, ell: 0.02, line_mass: 1.3e-5 };
    let n = geom.ndof();
    let kinds = vec![FieldKind::Gravity { g: 9.81 }, FieldKind::Inertia, FieldKind::Drag { c: 0.7 }, FieldKind::TipLoad { force: [-1e-5, 2e-5, 3e-5] }];
    let fused = StrandFields::new(kinds.clone(), geom, 0);
    let max = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for seed in 0..3u64 {
        let (q, v) = (random(seed, n, 80.0), random(seed + 11, n, 40.0));
        let (mut fa, mut ya, mut va) = (vec![0.0; n], vec![0.0; n * n], vec![0.0; n * n]);
        fused.add_force_and_jacobians(&q, &v, 0.0, &mut fa, &mut ya, &mut va);
        let (mut fb, mut yb, mut vb) = (vec![0.0; n], vec![0.0; n * n], vec![0.0; n * n]);
        for &kind in &kinds {
            let f = SuperHelixField::new(kind, geom, 0);
            let (mut dy, mut dv) = (vec![0.0; n * n], vec![0.0; n * n]);
            f.add_force(&q, &v, 0.0, &mut fb);
            f.jacobians(&q, &v, 0.0, &mut dy, &mut dv);
            yb.iter_mut().zip(&dy).for_each(|(a, b)| *a += b);
            if matches!(kind, FieldKind::Inertia | FieldKind::Drag { .. }) {
                vb.iter_mut().zip(&dv).for_each(|(a, b)| *a += b);
            }
        }
        for (what, a, b) in [("force", &fa, &fb), ("dF/dq", &ya, &yb), ("dF/dq'", &va, &vb)] {
            let err = a.iter().zip(b.iter()).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(err <= 1e-13 * max(b), "{what} seed {seed}: {err:.2e} of {:.2e}", max(b));
        }
        // the product override against the triplets'
        let (x1, x2) = (random(seed + 3, n, 1.0), random(seed + 4, n, 1.0));
        let mut pattern_y = Vec::new();
        let mut pattern_v = Vec::new();
        fused.jacobian_pattern(&mut pattern_y, &mut pattern_v);
        let (ty, tv) = (pbm_testbed::sparse::TripletsRef { pattern: &pattern_y, values: &ya }, pbm_testbed::sparse::TripletsRef { pattern: &pattern_v, values: &va });
        let (mut p1, mut p2) = (vec![0.0; n], vec![0.0; n]);
        fused.add_jacobian_product(ty, tv, 0.3, &x1, &x2, &mut p1);
        ty.mul_vec_add(0.3, &x1, &mut p2);
        tv.mul_vec_add(0.3, &x2, &mut p2);
        let err = p1.iter().zip(&p2).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(err <= 1e-14 * max(&p2), "product seed {seed}: {err:.2e}");
    }
}

#[test]
fn every_strand_of_nine_steps_bit_for_bit_as_it_does_alone() {
    // Nine strands: two bundles of four side by side sharing one frames scratch, and one left
    // over; curved strands (up to 120/m), strand k + 4 in the shape of strand k but moving
    // otherwise, so the bundles differ by their velocities only. Five semi-implicit steps (the
    // fields add the mass to the system) must give every strand exactly the bits of the same
    // strand stepped alone: the frames' state keys never mix the bundles up, and each lane is
    // the plain pass. (Only the one-step method separates by strand: Newton's global
    // residual norm and line search couple the strands of backward Euler.)
    use pbm_testbed::integrators::{self, NewtonSettings, State, Workspace};
    let (strands, elements) = (9, 6);
    let set = |s: usize| [("elements", elements.to_string()), ("strands", s.to_string()), ("damping", "0.2".to_string())];
    let (many, one) = (build(&set(strands)), build(&set(1)));
    let n = 3 * elements;
    let si = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let mut s = State::initial(&many);
    for k in 0..strands {
        s.y[k * n..(k + 1) * n].copy_from_slice(&random((k % 4) as u64 + 1, n, 40.0 * (k % 4) as f64));
        s.v[k * n..(k + 1) * n].copy_from_slice(&random(k as u64 + 30, n, 3.0));
    }
    let mut alone: Vec<State> = (0..strands)
        .map(|k| {
            let mut a = State::initial(&one);
            a.y.copy_from_slice(&s.y[k * n..(k + 1) * n]);
            a.v.copy_from_slice(&s.v[k * n..(k + 1) * n]);
            a
        })
        .collect();
    let (mut ws, mut ws1) = (Workspace::new(&many, "auto").unwrap(), Workspace::new(&one, "auto").unwrap());
    for _ in 0..5 {
        si.step(&many, &mut s, 1e-3, &mut ws).unwrap();
        for a in alone.iter_mut() {
            si.step(&one, a, 1e-3, &mut ws1).unwrap();
        }
    }
    let same = |x: &[f64], y: &[f64]| x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits());
    for (k, a) in alone.iter().enumerate() {
        assert!(same(&s.y[k * n..(k + 1) * n], &a.y) && same(&s.v[k * n..(k + 1) * n], &a.v), "strand {k} differs from itself alone");
    }
}
