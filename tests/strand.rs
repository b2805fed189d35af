//! The `strand` model (`kind=rod`, a discrete elastic rod) and the discrete Frenet frame against
//! closed forms of rod mechanics and geometry, with the measured errors printed
//! (`cargo test --release --test strand -- --nocapture`).

use nalgebra::{DMatrix, Vector3};
use pbm_testbed::forces::gravity::Gravity;
use pbm_testbed::frenet::frenet_frames;
use pbm_testbed::models::{self, strand};
use pbm_testbed::params::Params;
use pbm_testbed::statics::{self, StaticSettings};
use pbm_testbed::{Model, PbmError};
use std::f64::consts::PI;

fn params(set: &[(&str, String)]) -> Vec<(String, String)> {
    set.iter().map(|(k, v)| (k.to_string(), v.clone())).collect()
}

fn build(set: &[(&str, String)]) -> Model {
    models::build("strand", &params(set)).expect("strand builds")
}

fn constants(set: &[(&str, String)]) -> strand::StrandConstants {
    let info = models::info("strand").unwrap();
    strand::constants(&Params::resolve("strand", info.params, &params(set)).unwrap()).unwrap()
}

fn node(y: &[f64], j: usize) -> Vector3<f64> {
    Vector3::new(y[3 * j], y[3 * j + 1], y[3 * j + 2])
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

fn tight() -> StaticSettings {
    StaticSettings { abs_tol: 1e-13, rel_tol: 1e-10, max_iterations: 2000 }
}

/// A static solve to the tightest residual (N) the round-off floor allows: the stiff stretch
/// (`k_s/Δl` ≈ 1e5 N/m) puts it near `ε·k_s·N` ≈ 1e-13 N; the residual reached is returned.
fn solve_tightest(m: &Model, y0: &[f64], max_iterations: usize) -> (statics::Equilibrium, f64) {
    for abs_tol in [1e-15, 1e-14, 1e-13, 1e-12, 1e-11] {
        let s = StaticSettings { abs_tol, rel_tol: 0.0, max_iterations };
        if let Ok(eq) = statics::solve_from(m, y0, &s) {
            return (eq, abs_tol);
        }
    }
    panic!("no equilibrium to 1e-11 N");
}

#[test]
fn super_helix_only_parameters_are_refused_for_the_rod() {
    for (key, value) in [("strands", "2"), ("damping_time", "0.1")] {
        let err =
            models::build("strand", &params(&[("kind", "rod".into()), (key, value.into())])).err().expect("refused");
        assert!(matches!(err, PbmError::InvalidParameter { .. }), "{err}");
        assert!(err.to_string().contains("kind=super-helix"), "{err}");
    }
    assert!(models::build("strand", &params(&[("kind", "rod".into()), ("nu", "0.5".into())])).is_err());
}

#[test]
fn state_layout_clamp_and_tip() {
    let m = build(&[("elements", "5".into())]);
    assert_eq!(m.ndof(), 3 * 6 + 5 + 4);
    assert_eq!((strand::twist_offset(5), strand::ghost_offset(5)), (18, 23));
    // the clamp: the root node, the ghost node one edge behind it along −x, the ghost's twist
    let fixed: Vec<usize> = (0..m.ndof()).filter(|&i| m.fixed[i]).collect();
    assert_eq!(fixed, vec![0, 1, 2, 23, 24, 25, 26]);
    assert_eq!(&m.y0[23..27], &[-0.02, 0.0, 0.0, 0.0]);
    assert_eq!(strand::tip(&m, &m.y0), Some([0.1, 0.0, 0.0]));
    let chain = models::build("chain", &[]).unwrap();
    assert_eq!(strand::tip(&chain, &chain.y0), None);
    // Total mass ρ·π·r²·L on the nodes.
    let mass: f64 = m.mass.lumped().unwrap()[..18].iter().step_by(3).sum();
    let expected = 1300.0 * PI * 50e-6f64.powi(2) * 0.1;
    assert!((mass / expected - 1.0).abs() < 1e-12, "{mass} {expected}");
}

// ---------------------------------------------------------------------------------------------
// Frenet frame of a sampled helix.

/// The helix of radius `a` and pitch `2πb` by arc length `s`: position, T, N, B; κ and τ.
fn helix(a: f64, b: f64, s: f64) -> [Vector3<f64>; 4] {
    let c = (a * a + b * b).sqrt();
    let phi = s / c;
    let r = Vector3::new(a * phi.cos(), a * phi.sin(), b * phi);
    let t = Vector3::new(-a * phi.sin(), a * phi.cos(), b) / c;
    let n = Vector3::new(-phi.cos(), -phi.sin(), 0.0);
    [r, t, n, t.cross(&n)]
}

#[test]
fn frenet_frame_of_a_sampled_helix_converges_at_second_order() {
    let (a, b) = (0.02, 0.005);
    let (kappa, tau) = (a / (a * a + b * b), b / (a * a + b * b));
    let length = 0.3;
    let mut hs = Vec::new();
    let mut errs = Vec::new();
    for n in [25usize, 50, 100, 200] {
        let h = length / n as f64;
        let pts: Vec<[f64; 3]> = (0..=n).map(|i| helix(a, b, i as f64 * h)[0].into()).collect();
        let frames = frenet_frames(&pts);
        assert_eq!(frames.len(), n - 1);
        let (mut ek, mut et, mut er, mut ef) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for f in &frames {
            let [_, t, nn, bb] = helix(a, b, f.node as f64 * h);
            ek = ek.max((f.curvature - kappa).abs() / kappa);
            et = et.max((f.torsion - tau).abs() / tau);
            er = er.max((f.radius - 1.0 / kappa).abs() * kappa);
            ef = ef.max((f.tangent - t).norm()).max((f.normal - nn).norm()).max((f.binormal - bb).norm());
        }
        println!("frenet helix n={n:4} h={h:.2e}: rel err κ {ek:.3e}  τ {et:.3e}  1/κ {er:.3e}  frame {ef:.3e}");
        hs.push(h);
        errs.push([ek, et, er, ef]);
    }
    for (q, name) in ["curvature", "torsion", "radius", "frame"].iter().enumerate() {
        let e: Vec<f64> = errs.iter().map(|x| x[q]).collect();
        let p = fitted_order(&hs, &e);
        println!("frenet {name}: observed order {p:.2}");
        assert!(p > 1.8, "{name}: order {p:.2}, errors {e:?}");
        assert!(e[3] < 1e-3, "{name}: error {:.3e} at the finest sampling", e[3]);
    }
}

// ---------------------------------------------------------------------------------------------
// Natural helix.

/// Radius and signed pitch of a discrete helix through the nodes (exact for a screw orbit):
/// second differences point at the axis, consecutive ones turn by the step angle `δ` about it.
fn discrete_helix(y: &[f64], n: usize) -> (f64, f64, f64) {
    let w = |i: usize| node(y, i + 1) - 2.0 * node(y, i) + node(y, i - 1);
    let (mut radii, mut pitches) = (Vec::new(), Vec::new());
    for i in 1..n - 1 {
        let (w0, w1) = (w(i), w(i + 1));
        let axis = w0.cross(&w1).normalize();
        let delta = w0.cross(&w1).norm().atan2(w0.dot(&w1));
        radii.push(w0.norm() / (2.0 * (1.0 - delta.cos())));
        pitches.push(2.0 * PI * (node(y, i + 1) - node(y, i)).dot(&axis) / delta);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let spread = radii.iter().fold(0.0f64, |m, r| m.max((r - mean(&radii)).abs())) / mean(&radii);
    (mean(&radii), mean(&pitches), spread)
}

#[test]
fn natural_helix_is_the_rest_shape_and_converges_to_the_closed_form() {
    let (kappa, tau) = (40.0, 30.0);
    let radius = kappa / (kappa * kappa + tau * tau);
    let pitch = 2.0 * PI * tau / (kappa * kappa + tau * tau);
    let (mut hs, mut er, mut ep) = (Vec::new(), Vec::new(), Vec::new());
    let mut mirror = None;
    for n in [10usize, 20, 40] {
        let set = [
            ("elements", n.to_string()),
            ("g", "0".into()),
            ("curvature", kappa.to_string()),
            ("torsion", tau.to_string()),
            ("start", "straight".into()),
        ];
        let m = build(&set);
        let eq = statics::solve(&m, &tight()).expect("the helix is found");
        let (r, p, spread) = discrete_helix(&eq.x, n);
        let e0 = m.potential_energy(&m.y0);
        let (rel_r, rel_p) = ((r - radius).abs() / radius, (p - pitch).abs() / pitch);
        println!(
            "helix N={n:3}: radius {r:.6e} (exact {radius:.6e}, rel err {rel_r:.3e}), pitch {p:.6e} (exact {pitch:.6e}, rel err {rel_p:.3e}), \
             radius spread {spread:.1e}, U_eq/U_straight {:.1e}, {} Newton iterations",
            eq.potential_energy / e0,
            eq.iterations
        );
        assert!(eq.potential_energy.abs() < 1e-9 * e0, "the rest shape has zero energy");
        assert!(spread < 1e-6, "the equilibrium is one discrete helix");
        if n == 20 {
            mirror = Some((r, p));
        }
        hs.push(1.0 / n as f64);
        er.push(rel_r);
        ep.push(rel_p);
    }
    let (pr, pp) = (fitted_order(&hs, &er), fitted_order(&hs, &ep));
    println!("helix: observed order radius {pr:.2}, pitch {pp:.2}");
    assert!(er[2] < er[1] && er[1] < er[0] && ep[2] < ep[1] && ep[1] < ep[0]);
    assert!(pr > 1.8 && pp > 1.8, "orders {pr:.2} {pp:.2}");
    assert!(er[2] < 2e-2 && ep[2] < 2e-2);
    // Negative torsion: the mirror image, a left-handed helix of the same radius.
    let set = [
        ("elements", "20".to_string()),
        ("g", "0".into()),
        ("curvature", kappa.to_string()),
        ("torsion", (-tau).to_string()),
        ("start", "straight".into()),
    ];
    let m = build(&set);
    let (r, p, _) = discrete_helix(&statics::solve(&m, &tight()).expect("left-handed helix").x, 20);
    println!("helix N= 20, τ = −{tau}: radius {r:.6e}, pitch {p:.6e}");
    let (r20, p20) = mirror.expect("N = 20 was solved");
    assert!((r - r20).abs() < 1e-8 * r20 && (p + p20).abs() < 1e-8 * p20, "mirror image: {r} {r20}, {p} {p20}");
}

/// The helix of curvature `κ` and torsion `τ` through the origin with tangent `x̂`, principal
/// normal `ŷ` and binormal `ẑ` at `s = 0`, by arc length: the screw motion of its constant
/// Darboux vector `Ω = τ·T₀ + κ·B₀`,
/// `r(s) = (t₀·ω)ω·s + t₀⊥·sin(|Ω|s)/|Ω| + ω×t₀⊥·(1 − cos(|Ω|s))/|Ω|`, `ω = Ω/|Ω|`.
fn root_helix(kappa: f64, tau: f64, s: f64) -> Vector3<f64> {
    let om = Vector3::new(tau, 0.0, kappa);
    let (w, a) = (om.normalize(), om.norm());
    let t0 = Vector3::x();
    let par = t0.dot(&w) * w;
    let perp = t0 - par;
    par * s + perp * (a * s).sin() / a + w.cross(&perp) * (1.0 - (a * s).cos()) / a
}

#[test]
fn natural_helix_nodes_lie_on_the_helix_through_the_clamp_at_second_order() {
    // the clamp imposes x₀ = 0, t₀ = x̂ and the material frame m₁ = ŷ (the principal normal of
    // the natural shape) at s = 0: the rest shape is the one helix through that frame
    let (kappa, tau, length) = (40.0, 30.0, 0.1);
    let (mut hs, mut errs) = (Vec::new(), Vec::new());
    for n in [10usize, 20, 40, 80] {
        let set = [
            ("elements", n.to_string()),
            ("g", "0".into()),
            ("length", length.to_string()),
            ("curvature", kappa.to_string()),
            ("torsion", tau.to_string()),
            ("start", "straight".into()),
        ];
        let m = build(&set);
        // absolute tolerance above the round-off floor ε·k_s·N ≈ 4e-13 N at N = 80; a residual
        // of 1e-11 N moves the nodes by ~1e-11 N/(B/Δl³) ≈ 1e-12 m, far below the errors measured
        let settings = StaticSettings { abs_tol: 1e-11, rel_tol: 0.0, max_iterations: 2000 };
        let eq = statics::solve(&m, &settings).expect("the helix is found");
        let dl = length / n as f64;
        let err =
            (0..=n).map(|j| (node(&eq.x, j) - root_helix(kappa, tau, j as f64 * dl)).norm()).fold(0.0f64, f64::max)
                / length;
        let e0 = m.potential_energy(&m.y0);
        println!("helix through the clamp N={n:3}: max node distance to the closed form {err:.3e}·L, U_eq/U_straight {:.1e}, {} iterations", eq.potential_energy / e0, eq.iterations);
        assert!(eq.potential_energy.abs() < 1e-9 * e0, "the rest shape has zero energy");
        hs.push(dl);
        errs.push(err);
    }
    let p = fitted_order(&hs, &errs);
    println!("helix through the clamp: observed order {p:.2}");
    // the old rigid first edge turned the whole helix by O(Δl): 9 % of L at N = 10, order 1
    assert!(errs.windows(2).all(|w| w[1] < w[0]), "{errs:?}");
    assert!(p >= 1.9, "order {p:.2}, errors {errs:?}");
    assert!(errs[3] < 1e-3, "{errs:?}");
}

#[test]
fn the_rods_rest_start_is_the_natural_helix_with_zero_elastic_energy() {
    // start=rest builds the discrete helix of constant material curvature and twist: every
    // vertex's bending and twist energy vanishes (round-off of the frames: 1e-12 of the
    // straight start's energy) and, without gravity, it is a static equilibrium (forces within
    // 1e-9 of the straight start's largest force); a left-handed helix too, with edges of
    // length Δl. The rest state is the one the statics finds from the straight start.
    for (kappa, tau) in [(40.0, 30.0), (20.0, -10.0), (50.0, 20.0)] {
        let set = |start: &str| {
            [
                ("elements", "20".to_string()),
                ("g", "0".into()),
                ("curvature", kappa.to_string()),
                ("torsion", tau.to_string()),
                ("start", start.to_string()),
            ]
        };
        let (rest, straight) = (build(&set("rest")), build(&set("straight")));
        let (u_rest, u_straight) = (rest.potential_energy(&rest.y0), straight.potential_energy(&straight.y0));
        let n = rest.ndof();
        let (mut f_rest, mut f_straight) = (vec![0.0; n], vec![0.0; n]);
        rest.force(&rest.y0, &vec![0.0; n], 0.0, &mut f_rest);
        straight.force(&straight.y0, &vec![0.0; n], 0.0, &mut f_straight);
        rest.zero_fixed(&mut f_rest);
        straight.zero_fixed(&mut f_straight);
        let max = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let eq = statics::solve(&straight, &tight()).expect("the helix is found");
        let dist = eq.x.iter().zip(&rest.y0).take(3 * 21).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        println!("rod rest κ={kappa} τ={tau}: U_rest/U_straight {:.1e}, |F_rest|/|F_straight| {:.1e}, statics from straight lands {dist:.1e} m from it", u_rest / u_straight, max(&f_rest) / max(&f_straight));
        assert!(u_rest.abs() < 1e-12 * u_straight, "rest energy {u_rest:.3e} of {u_straight:.3e}");
        assert!(max(&f_rest) < 1e-9 * max(&f_straight));
        assert!(dist < 1e-9, "statics from straight ends {dist:.2e} m away");
    }
}

// ---------------------------------------------------------------------------------------------
// Cantilever under self-weight.

#[test]
fn cantilever_tip_drop_converges_to_the_beam_formula_at_second_order() {
    // A short strand (L = 1 cm): w·L³/(8·EI) ≈ 1e-3 rad, well inside small deflection (the
    // elastica differs from the linear formula by ~1e-6 relative here).
    let (mut hs, mut errs) = (Vec::new(), Vec::new());
    for n in [5usize, 10, 20, 40, 80] {
        let set = [("elements", n.to_string()), ("length", "0.01".into())];
        let c = constants(&set);
        let m = build(&set);
        let (eq, tol) = solve_tightest(&m, &m.y0, 60);
        let drop = -strand::tip(&m, &eq.x).unwrap()[2];
        let exact = c.weight * c.length.powi(4) / (8.0 * c.bend);
        let e = (drop - exact).abs() / exact;
        println!("cantilever N={n:3}: tip drop {drop:.6e}, wL⁴/8EI {exact:.6e} (rel err {e:.3e}); residual ≤ {tol:.0e} N, {} iterations", eq.iterations);
        hs.push(c.dl / c.length);
        errs.push(e);
    }
    let p = fitted_order(&hs, &errs);
    println!("cantilever: observed order vs wL⁴/8EI {p:.2}");
    assert!(errs.windows(2).all(|w| w[1] < w[0]), "{errs:?}");
    // the old rigid first edge: order 0.94 and 2.5 % at N = 80
    assert!(p > 1.9, "order {p:.2}, errors {errs:?}");
    assert!(errs[4] < 1e-3, "{errs:?}");
}

// ---------------------------------------------------------------------------------------------
// Self-weight sag against the inextensible elastica.

/// The inextensible elastica of a horizontal cantilever under its weight `w` (N/m):
/// `EI·θ'' = −w·(L − s)·cos θ`, `θ(0) = 0`, `θ'(L) = 0` (θ the slope below the horizontal), by
/// shooting on `θ'(0)` (bisection, RK4 with `steps` steps). Returns the tip `(x, drop)` =
/// `(∫cos θ ds, ∫sin θ ds)`.
fn elastica_tip(w: f64, ei: f64, l: f64, steps: usize) -> (f64, f64) {
    // the space-convergence experiment's reference (the same shooting, shared)
    let [x, z] = pbm_testbed::experiments::space_convergence::elastica_tip(w, ei, l, steps);
    (x, -z)
}

#[test]
fn rod_self_weight_sag_converges_to_the_elastica_at_second_order() {
    // Real hair, L = 5 cm: w·L³/EI = 0.85, where the linear formula w·L⁴/8EI overestimates the
    // drop by 0.9 %: the reference must be the elastica.
    let set0 =
        [("length", "0.05".to_string()), ("radius", "50e-6".into()), ("E", "3e9".into()), ("rho", "1300".into())];
    let c = constants(&set0);
    let (x_ref, drop_ref) = elastica_tip(c.weight, c.bend, c.length, 20_000);
    // the reference against itself at half the steps: RK4 converged far below the rod's errors
    let (x_half, drop_half) = elastica_tip(c.weight, c.bend, c.length, 10_000);
    assert!((drop_half - drop_ref).abs() < 1e-10 * drop_ref && (x_half - x_ref).abs() < 1e-10 * c.length);
    let linear = c.weight * c.length.powi(4) / (8.0 * c.bend);
    println!(
        "elastica L = {} m, wL³/EI = {:.3}: tip ({x_ref:.6e}, −{drop_ref:.6e}) m, linear drop {linear:.6e} (+{:.2} %)",
        c.length,
        c.weight * c.length.powi(3) / c.bend,
        100.0 * (linear / drop_ref - 1.0)
    );
    assert!(linear / drop_ref - 1.0 > 5e-3, "the load is in the nonlinear range");
    let (mut hs, mut ed, mut ex) = (Vec::new(), Vec::new(), Vec::new());
    for n in [5usize, 10, 20, 40, 80] {
        let mut set = set0.to_vec();
        set.push(("elements", n.to_string()));
        let m = build(&set);
        // explicit, tight settings (absolute, no relative part): see solve_tightest
        let (eq, _) = solve_tightest(&m, &m.y0, 200);
        let tip = strand::tip(&m, &eq.x).unwrap();
        let (e_drop, e_x) = ((-tip[2] - drop_ref).abs() / drop_ref, (tip[0] - x_ref).abs() / c.length);
        println!(
            "sag N={n:3}: tip ({:.6e}, {:.6e}) m, rel err drop {e_drop:.3e}, tip x err {e_x:.3e}·L; residual {:.1e} N, {} iterations",
            tip[0], tip[2], eq.residual, eq.iterations
        );
        hs.push(1.0 / n as f64);
        ed.push(e_drop);
        ex.push(e_x);
    }
    let (pd, px) = (fitted_order(&hs, &ed), fitted_order(&hs, &ex));
    println!("sag: observed order drop {pd:.2}, tip x {px:.2}");
    // the old rigid first edge: −2/N + 1/N², order ≈ 1 (19 % at N = 10)
    assert!(ed.windows(2).all(|w| w[1] < w[0]), "{ed:?}");
    assert!(pd >= 1.9, "order {pd:.2}, errors {ed:?}");
    assert!(ed[4] < 1e-3, "{ed:?}");
}

// ---------------------------------------------------------------------------------------------
// First bending frequency.

/// The lowest natural frequency (Hz) of `m` linearised at `y`: the generalised symmetric
/// eigenproblem `K·φ = ω²·M·φ` on the free dofs, `K = −∂F/∂y`, `M` the lumped mass (solved as
/// `M^{-1/2}·K·M^{-1/2}`).
fn lowest_frequency(m: &Model, y: &[f64]) -> f64 {
    let free: Vec<usize> = (0..m.ndof()).filter(|&i| !m.fixed[i]).collect();
    let k = stiffness(m, y);
    let mass = m.mass.lumped().expect("lumped mass");
    let a = DMatrix::from_fn(free.len(), free.len(), |r, c| {
        let (i, j) = (free[r], free[c]);
        0.5 * (k[(i, j)] + k[(j, i)]) / (mass[i] * mass[j]).sqrt()
    });
    let lambda = a.symmetric_eigen().eigenvalues.min();
    assert!(lambda > 0.0, "the clamped rod is stable: {lambda}");
    lambda.sqrt() / (2.0 * PI)
}

#[test]
fn rod_first_bending_frequency_converges_to_euler_bernoulli_at_second_order() {
    // L = 2 cm of real hair, g = 0, straight: f₁ = 1.8751²/(2π)·√(EI/(ρA·L⁴)) = 53.13 Hz.
    let set0 = [("length", "0.02".to_string()), ("g", "0".into())];
    let c = constants(&set0);
    let (rho, r) = (1300.0, 50e-6);
    let exact = 1.875_104_068_711_961f64.powi(2) / (2.0 * PI) * (c.bend / (rho * PI * r * r * c.length.powi(4))).sqrt();
    assert!((exact - 53.13).abs() < 0.01, "{exact}");
    let (mut hs, mut errs) = (Vec::new(), Vec::new());
    for n in [5usize, 10, 20, 40, 80] {
        let mut set = set0.to_vec();
        set.push(("elements", n.to_string()));
        let m = build(&set);
        let f = lowest_frequency(&m, &m.y0);
        let e = (f - exact).abs() / exact;
        println!("first bending mode N={n:3}: f₁ {f:.6} Hz (Euler–Bernoulli {exact:.6} Hz), rel err {e:.3e}");
        hs.push(1.0 / n as f64);
        errs.push(e);
    }
    let p = fitted_order(&hs, &errs);
    println!("first bending mode: observed order {p:.2}");
    // the old rigid first edge: +10.6 % at N = 10, +5.2 % at N = 20, order ≈ 1
    assert!(errs.windows(2).all(|w| w[1] < w[0]), "{errs:?}");
    assert!(p >= 1.9, "order {p:.2}, errors {errs:?}");
    assert!(errs[4] < 1e-3, "{errs:?}");
}

// ---------------------------------------------------------------------------------------------
// Euler buckling.

/// `K = −∂F/∂y` densely: the model's own Jacobian assembly, summed into a dense matrix.
fn stiffness(m: &Model, y: &[f64]) -> DMatrix<f64> {
    let mut asm = pbm_testbed::assembly::Assembly::new(m);
    asm.eval_jacobians(m, y, &vec![0.0; m.ndof()], 0.0);
    -asm.dfdy.to_dense(m.ndof())
}

/// The strand under a compressive tip load `P` along its axis (`−x` on the free end).
fn column(n: usize, p: f64) -> Model {
    let mut m = build(&[("elements", n.to_string()), ("g", "0".into())]);
    m.forces.push(Box::new(Gravity::loads(vec![(3 * n, -p)])));
    m
}

/// Whether the straight compressed column is stable: `K` positive definite on the free dofs.
fn straight_is_stable(n: usize, p: f64, ks: f64) -> bool {
    let m = column(n, p);
    let mut y = m.y0.clone();
    let dl = 0.1 / n as f64;
    for j in 1..=n {
        y[3 * j] = j as f64 * dl * (1.0 - p / ks); // every edge shortened by P/k_s
    }
    let free: Vec<usize> = (0..m.ndof()).filter(|&i| !m.fixed[i]).collect();
    let k = stiffness(&m, &y);
    let kf = DMatrix::from_fn(free.len(), free.len(), |r, c| k[(free[r], free[c])]);
    kf.cholesky().is_some()
}

#[test]
fn clamped_column_buckles_at_the_euler_load() {
    let c = constants(&[]);
    let euler = PI * PI * c.bend / (4.0 * c.length * c.length);
    // The discrete critical load: where the straight column loses stability (bisection).
    let (mut hs, mut errs) = (Vec::new(), Vec::new());
    for n in [10usize, 20, 40] {
        let (mut lo, mut hi) = (0.5 * euler, 2.0 * euler);
        assert!(straight_is_stable(n, lo, c.ks) && !straight_is_stable(n, hi, c.ks));
        for _ in 0..50 {
            let mid = 0.5 * (lo + hi);
            if straight_is_stable(n, mid, c.ks) {
                lo = mid
            } else {
                hi = mid
            }
        }
        let dl = c.length / n as f64;
        let a = (lo - euler).abs() / euler;
        println!("buckling N={n:3}: discrete P_cr {lo:.6e} N, Euler {euler:.6e} (rel err {a:.3e})");
        hs.push(dl);
        errs.push(a);
    }
    let p = fitted_order(&hs, &errs);
    println!("buckling: observed order vs Euler {p:.2}");
    // the old rigid first edge: order 0.9 against Euler (second order only against L − Δl/2)
    assert!(errs.windows(2).all(|w| w[1] < w[0]) && errs[2] < 1e-3, "{errs:?}");
    assert!(p > 1.8, "order {p:.2}, errors {errs:?}");

    // Static solves from a slightly bent start: straight below P_cr, buckled above.
    let n = 20;
    for (factor, buckles) in [(0.9, false), (1.2, true)] {
        let m = column(n, factor * euler);
        let mut y = m.y0.clone();
        for j in 1..=n {
            y[3 * j + 1] = 1e-3 * c.length * (j as f64 / n as f64).powi(2);
        }
        let s = StaticSettings { abs_tol: 1e-12, rel_tol: 0.0, max_iterations: 1500 };
        let eq = statics::solve_from(&m, &y, &s).expect("column equilibrium");
        let tip = strand::tip(&m, &eq.x).unwrap();
        let lateral = (tip[1] * tip[1] + tip[2] * tip[2]).sqrt() / c.length;
        println!(
            "column P = {factor}·P_euler: tip lateral deflection {lateral:.3e}·L, tip x {:.4}·L, {} iterations",
            tip[0] / c.length,
            eq.iterations
        );
        if buckles {
            // The elastica of the clamped column: k·L = K(p), tip angle α = 2·asin p, lateral
            // tip deflection 2p/k (Timoshenko & Gere §2.7).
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
            println!("column P = {factor}·P_euler: elastica lateral deflection {elastica:.4e}·L (rel err of the rod {err:.2e})");
            assert!(lateral > 0.1, "buckled above the Euler load");
            assert!(err < 2e-2, "post-buckling amplitude of the elastica");
        } else {
            assert!(lateral < 1e-8, "straight below the Euler load");
        }
    }
}

/// The complete elliptic integral of the first kind `K(p) = π/(2·AGM(1, √(1 − p²)))`.
fn elliptic_k(p: f64) -> f64 {
    let (mut a, mut b) = (1.0f64, (1.0 - p * p).sqrt());
    for _ in 0..40 {
        let (a1, b1) = (0.5 * (a + b), (a * b).sqrt());
        a = a1;
        b = b1;
    }
    PI / (2.0 * a)
}
