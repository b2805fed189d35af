//! The `cloth` model: exact Jacobians of every cloth force at deformed states, `F = −∇U`, the
//! definite-stiffness and Baraff–Witkin damping-Jacobian options, the hanging closed form, and
//! stability of the implicit integrators at `h = 1/60`.

use nalgebra::{DMatrix, SymmetricEigen};
use pbm_testbed::driver::{self, RunConfig};
use pbm_testbed::forces::gravity::Gravity;
use pbm_testbed::forces::sphere_contact::SphereContact;
use pbm_testbed::forces::Force;
use pbm_testbed::integrators::{self, NewtonSettings, State};
use pbm_testbed::models::{self, cloth};
use pbm_testbed::statics::{self, StaticSettings};
use pbm_testbed::verify::{self, Check, JacobianCheckOptions};
use pbm_testbed::Model;

fn build(params: &[(&str, &str)]) -> Model {
    let o: Vec<(String, String)> = params.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    models::build("cloth", &o).unwrap()
}

/// Dense `∂F/∂y`, `∂F/∂ẏ` of the forces whose names contain one of `names` (all if empty).
fn dense_jacobians(m: &Model, y: &[f64], v: &[f64], names: &[&str]) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = m.ndof();
    let (mut ay, mut av) = (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
    for f in m.forces.iter().filter(|f| names.is_empty() || names.iter().any(|s| f.name().contains(s))) {
        let (mut py, mut pv) = (Vec::new(), Vec::new());
        f.jacobian_pattern(&mut py, &mut pv);
        let (mut jy, mut jv) = (vec![0.0; py.len()], vec![0.0; pv.len()]);
        f.jacobians(y, v, 0.0, &mut jy, &mut jv);
        py.iter().zip(&jy).for_each(|(&(r, c), x)| ay[(r, c)] += x);
        pv.iter().zip(&jv).for_each(|(&(r, c), x)| av[(r, c)] += x);
    }
    (ay, av)
}

/// A strongly deformed state: the rest shape folded about a diagonal-ish line, wrinkled, squashed
/// in u and stretched in v (θ up to about 1 rad, triangles compressed and stretched), moving.
fn folded_state(m: &Model, size: f64) -> (Vec<f64>, Vec<f64>) {
    let n = m.ndof();
    let mut y = m.y0.clone();
    let mut v = vec![0.0; n];
    for p in 0..n / 3 {
        if m.fixed[3 * p] {
            continue;
        }
        let (x, z) = (m.y0[3 * p], m.y0[3 * p + 2]);
        let s = (x - 0.3 * z) / size;
        y[3 * p] = 0.8 * x + 0.05 * size * (7.0 * s).sin();
        y[3 * p + 1] = 0.25 * size * (3.0 * s).sin() + 0.1 * size * (5.0 * z / size).cos();
        y[3 * p + 2] = 1.15 * z + 0.05 * size * (4.0 * x / size).cos();
        for r in 0..3 {
            v[3 * p + r] = (1.7 * (3 * p + r) as f64 + 0.4).sin();
        }
    }
    (y, v)
}

/// Check every force at the initial state, the folded state and random states; all must pass
/// (Jacobians, pattern, `F = −∇U`, symmetry at rest, declared symmetry).
fn assert_exact(m: &Model, label: &str, extra: &[(Vec<f64>, Vec<f64>)]) {
    let opts = JacobianCheckOptions::default();
    let mut states: Vec<(Vec<f64>, Vec<f64>)> = extra.to_vec();
    states.push((m.y0.clone(), m.v0.clone()));
    for seed in 0..4 {
        states.push(verify::random_state(m, 1000 + seed, 0.25));
    }
    for (k, (y, v)) in states.iter().enumerate() {
        let report = verify::check_model(m, y, v, 0.3, &opts);
        if k == 0 {
            println!("{label}, deformed state:\n{report}");
        }
        assert!(report.pass, "{label}, state {k}:\n{report}");
        // potentials were checked for every force that has one
        for f in &report.forces {
            if f.name.starts_with("cloth") || f.name.contains("contact") || f.name.contains("springs") {
                assert!(f.gradient_error.is_some(), "{label}: {} has no potential", f.name);
            }
        }
    }
}

#[test]
fn baraff_witkin_forces_have_exact_jacobians_and_are_minus_the_gradient_of_their_energy() {
    // stiff damping so the damping terms are as large as the elastic ones
    let m = build(&[("n", "5"), ("damping_time", "0.05"), ("k_bend", "0.5"), ("pins", "top-edge")]);
    let names: Vec<&str> = m.forces.iter().map(|f| f.name()).collect();
    assert_eq!(names, ["cloth stretch", "cloth shear", "cloth bend", "gravity", "air drag"]);
    let folded = folded_state(&m, 1.0);
    assert_exact(&m, "bw", &[folded]);
    assert!(!m.symmetric(), "exact damping Jacobians are not symmetric");
    let undamped = build(&[("n", "4"), ("damping_time", "0"), ("drag", "0"), ("pins", "none")]);
    let folded = folded_state(&undamped, 1.0);
    assert_exact(&undamped, "bw undamped", &[folded]);
    assert!(undamped.symmetric());
}

#[test]
fn mass_spring_cloth_has_exact_jacobians() {
    let m = build(&[("n", "5"), ("forces", "springs"), ("damping_time", "0.05"), ("k_bend", "0.5")]);
    let names: Vec<&str> = m.forces.iter().map(|f| f.name()).collect();
    assert_eq!(names, ["structural springs", "shear springs", "bend springs", "gravity", "air drag"]);
    let folded = folded_state(&m, 1.0);
    assert_exact(&m, "springs", &[folded]);
}

#[test]
fn sphere_and_ground_contact_have_exact_jacobians_in_contact() {
    let m = build(&[("n", "6"), ("scene", "drape"), ("pins", "none"), ("damping_time", "0.01")]);
    let r = 0.25;
    let n = m.ndof();
    // a dome through the sphere's top and below the ground at the corners, sliding sideways
    let mut y = m.y0.clone();
    let mut v = vec![0.0; n];
    for p in 0..n / 3 {
        let (x, yy) = (m.y0[3 * p], m.y0[3 * p + 1]);
        y[3 * p + 2] = 2.0 * r - 0.05 - 1.8 * (x * x + yy * yy) + 0.01 * (3.0 * p as f64).sin();
        v[3 * p] = 0.4 + 0.1 * (p as f64).cos();
        v[3 * p + 1] = -0.3 + 0.1 * (2.0 * p as f64).sin();
        v[3 * p + 2] = 0.2 * (p as f64).sin();
    }
    let mut fs = vec![0.0; n];
    let sphere = m.forces.iter().find(|f| f.name() == "sphere contact").unwrap();
    sphere.add_force(&y, &v, 0.0, &mut fs);
    let ground = m.forces.iter().find(|f| f.name() == "ground contact").unwrap();
    let mut fg = vec![0.0; n];
    ground.add_force(&y, &v, 0.0, &mut fg);
    assert!(fs.iter().any(|&x| x != 0.0) && fg.iter().any(|&x| x != 0.0), "both contacts active");
    assert_exact(&m, "drape", &[(y.clone(), v.clone())]);
    // a resting node pressed into the sphere's top is in equilibrium at depth m·g/k_c
    let (mass, g, kc) = (0.01, 9.81, 1e3);
    let sphere = SphereContact::new(vec![0], [0.1, 0.2, 0.3], r, kc, 0.5);
    let gravity = Gravity::on_particles(&[0], &[mass], g);
    let y = [0.1, 0.2, 0.3 + r - mass * g / kc];
    let mut f = vec![0.0; 3];
    sphere.add_force(&y, &[0.0; 3], 0.0, &mut f);
    gravity.add_force(&y, &[0.0; 3], 0.0, &mut f);
    assert!(f.iter().all(|x| x.abs() < 1e-12), "{f:?}");
}

#[test]
fn definite_option_clamps_the_indefinite_stiffness_and_is_not_the_exact_jacobian() {
    let exact = build(&[("n", "4"), ("pins", "none"), ("damping_time", "0")]);
    let clamped = build(&[("n", "4"), ("pins", "none"), ("damping_time", "0"), ("definite", "true")]);
    // compress in u by 40 % and shear: stretch and shear stiffness are indefinite there
    let mut y = exact.y0.clone();
    for p in 0..y.len() / 3 {
        let (x, z) = (exact.y0[3 * p], exact.y0[3 * p + 2]);
        y[3 * p] = 0.6 * x + 0.2 * z;
        y[3 * p + 1] = 0.01 * (p as f64).sin();
    }
    let v = vec![0.0; y.len()];
    let min_eig = |m: &Model| {
        let (ay, _) = dense_jacobians(m, &y, &v, &["stretch", "shear"]);
        let k = -(&ay + ay.transpose()) * 0.5;
        SymmetricEigen::new(k).eigenvalues.min()
    };
    let (e_exact, e_clamped) = (min_eig(&exact), min_eig(&clamped));
    assert!(e_exact < -1.0, "exact stiffness is indefinite under compression: λ_min = {e_exact}");
    assert!(e_clamped > -1e-9 * 500.0, "clamped stiffness is positive semidefinite: λ_min = {e_clamped}");
    // the clamped option is deliberately not the derivative of the force: it says so, and the
    // check compares it with the differences only on the triangles whose clamp is inactive
    // (the compressed ones are skipped), so it passes against its own definition
    let report = verify::check_model(&clamped, &y, &v, 0.0, &JacobianCheckOptions::default());
    let stretch = report.forces.iter().find(|f| f.name == "cloth stretch").unwrap();
    assert!(!stretch.failed.contains(&Check::Dfdy) && stretch.pass, "{stretch}");
    assert_eq!(stretch.inexact.len(), 1, "{stretch}");
    assert!(stretch.inexact[0].skipped_entries > 0 && stretch.inexact[0].reason.starts_with("definite"), "{stretch}");
    let exact_stretch = verify::check_model(&exact, &y, &v, 0.0, &JacobianCheckOptions::default());
    assert!(exact_stretch.forces.iter().all(|f| f.inexact.is_empty() && f.pass), "{exact_stretch}");
    assert!(clamped.forces.iter().all(|f| f.name() == "gravity" || f.name() == "air drag" || f.symmetric()));
}

#[test]
fn definite_stiffness_stays_positive_semidefinite_while_damped_conditions_shrink_fast() {
    // Stretch and shear damping put `k_d·(ŵ·ẇ)/ℓ` on stretch's transverse projector and
    // `k_d·ṡ·S` (S indefinite) on shear: a sheet compressed in u and still closing at 2 /s,
    // shearing at 1 /s, has an indefinite damped stiffness unless `definite` clamps those terms
    // too (before it did, the crumpled start below blew up on some seeds). Tolerance: round-off
    // of entries of size k·A·c² ≈ 1e3.
    for forces_bw in ["exact", "bw"] {
        let opts = [
            ("n", "5"),
            ("pins", "none"),
            ("k_stretch", "5000"),
            ("k_shear", "500"),
            ("damping_time", "1e-3"),
            ("damping_jacobian", forces_bw),
        ];
        let exact = build(&opts);
        let clamped = build(&[&opts[..], &[("definite", "true")]].concat());
        let mut y = exact.y0.clone();
        let mut v = vec![0.0; y.len()];
        for p in 0..y.len() / 3 {
            let (x, z) = (exact.y0[3 * p], exact.y0[3 * p + 2]);
            y[3 * p] = 0.8 * x + 0.1 * z;
            v[3 * p] = -2.0 * x + 1.0 * z;
        }
        let min_eig = |m: &Model| {
            let (ay, _) = dense_jacobians(m, &y, &v, &["stretch", "shear"]);
            let k = -(&ay + ay.transpose()) * 0.5;
            SymmetricEigen::new(k).eigenvalues.min()
        };
        let (e_exact, e_clamped) = (min_eig(&exact), min_eig(&clamped));
        println!("damping_jacobian={forces_bw}: λ_min exact {e_exact:.3e}, definite {e_clamped:.3e}");
        assert!(e_exact < -1.0, "the exact damped stiffness is indefinite here: λ_min = {e_exact}");
        if forces_bw == "bw" {
            assert!(e_clamped > -1e-9 * 1e3, "definite damped stiffness is positive semidefinite: λ_min = {e_clamped}");
        }
    }
}

/// With `bend_jacobian=gauss-newton` the bend Jacobian is `−w·k_b·∇θ∇θᵀ`: on a folded
/// sheet its stiffness is positive semi-definite of rank at most the number of hinges, while the
/// exact one (with `k_b·θ·∇²θ`) is indefinite there; the force is the same, and both agree on the
/// damping Jacobian `−w·k_d·∇θ∇θᵀ`.
#[test]
fn definite_bend_jacobian_is_the_gauss_newton_part_and_positive_semidefinite() {
    let p = [("n", "4"), ("pins", "none"), ("damping_time", "0.05"), ("k_bend", "0.5"), ("damping_jacobian", "bw")];
    let exact = build(&p);
    let mut q = p.to_vec();
    q.push(("bend_jacobian", "gauss-newton"));
    let gn = build(&q);
    let (y, v) = folded_state(&exact, 1.0);
    let stiffness_eigs = |m: &Model| {
        let (ay, av) = dense_jacobians(m, &y, &v, &["bend"]);
        let k = -(&ay + ay.transpose()) * 0.5;
        (SymmetricEigen::new(k).eigenvalues, av)
    };
    let ((e_exact, av_exact), (e_gn, av_gn)) = (stiffness_eigs(&exact), stiffness_eigs(&gn));
    let scale = e_exact.amax();
    assert!(e_exact.min() < -1e-3 * scale, "the exact bend stiffness is indefinite on the fold: λ = {e_exact}");
    assert!(e_gn.min() > -1e-12 * scale, "the Gauss–Newton bend stiffness is PSD: λ_min = {}", e_gn.min());
    let hinges = 21; // interior edges of a 4×4 node grid of 18 triangles: 33 edges − 12 on the boundary
    let rank = e_gn.iter().filter(|&&l| l > 1e-9 * scale).count();
    assert!(rank <= hinges, "rank {rank} of a sum of {hinges} rank-one terms");
    assert!((&av_exact - &av_gn).amax() <= 1e-15 * av_exact.amax(), "the damping Jacobians differ");
    let (mut fe, mut fg) = (vec![0.0; y.len()], vec![0.0; y.len()]);
    exact.force(&y, &v, 0.0, &mut fe);
    gn.force(&y, &v, 0.0, &mut fg);
    assert_eq!(fe, fg, "definite changes only the Jacobian");
    // majorized: the Gauss–Newton stiffness plus the PSD Σ w·k_b·(g₀ − g₃)(g₀ − g₃)ᵀ
    let mut r = p.to_vec();
    r.push(("bend_jacobian", "majorized"));
    let mj = build(&r);
    let stiffness = |m: &Model| {
        let (ay, _) = dense_jacobians(m, &y, &v, &["bend"]);
        -(&ay + ay.transpose()) * 0.5
    };
    let extra = stiffness(&mj) - stiffness(&gn);
    let e_extra = SymmetricEigen::new(extra.clone()).eigenvalues;
    assert!(e_extra.min() > -1e-12 * scale, "majorized − Gauss–Newton is PSD: λ_min = {}", e_extra.min());
    assert!(extra.amax() > 1e-6 * scale, "majorized equals Gauss–Newton");
    let mut fm = vec![0.0; y.len()];
    mj.force(&y, &v, 0.0, &mut fm);
    assert_eq!(fe, fm, "majorized changes only the Jacobian");
}

#[test]
fn baraff_witkin_damping_jacobian_is_symmetric_and_drops_only_the_nonsymmetric_term() {
    let exact = build(&[("n", "4"), ("damping_time", "0.05"), ("k_bend", "0.5")]);
    let bw = build(&[("n", "4"), ("damping_time", "0.05"), ("k_bend", "0.5"), ("damping_jacobian", "bw")]);
    assert!(bw.symmetric() && !exact.symmetric());
    let (y, v) = folded_state(&exact, 1.0);
    let names = ["stretch", "shear", "bend"];
    let (ey, ev) = dense_jacobians(&exact, &y, &v, &names);
    let (by, bv) = dense_jacobians(&bw, &y, &v, &names);
    assert_eq!(ev, bv, "∂F/∂ẏ is the same (exact) in both");
    let asym = (&by - by.transpose()).abs().max();
    assert!(asym <= 1e-12 * by.abs().max(), "B&W ∂F/∂y symmetric: {asym:e}");
    let diff = (&ey - &by).abs().max();
    assert!(diff > 1e-3 * ey.abs().max(), "the dropped term is not negligible here: {diff:e}");
    // at rest the damping terms vanish and both are the exact stiffness
    let zero = vec![0.0; v.len()];
    let (ey0, _) = dense_jacobians(&exact, &y, &zero, &names);
    let (by0, _) = dense_jacobians(&bw, &y, &zero, &names);
    assert!((&ey0 - &by0).abs().max() <= 1e-12 * ey0.abs().max());
}

/// Worst relative error of the row-mean elongations against [`cloth::hanging_heights`], and the
/// largest horizontal drift (in units of the spacing `l`), at the static equilibrium.
fn hanging_errors(n: usize, k: f64) -> (f64, f64) {
    let (size, rho, g) = (1.0, 0.1, 9.81);
    let (ns, ks, ksh) = (n.to_string(), k.to_string(), (0.1 * k).to_string());
    let m = build(&[
        ("n", &ns),
        ("pins", "top-edge"),
        ("k_stretch", &ks),
        ("k_shear", &ksh),
        ("k_bend", "0"),
        ("drag", "0"),
        ("damping_time", "0"),
    ]);
    let eq = statics::solve(&m, &StaticSettings::default()).expect("equilibrium");
    let want = cloth::hanging_heights(n, size, rho, g, k);
    let bottom = rho * g * size * size / (2.0 * k);
    assert!((want[n - 1] + size + bottom).abs() < 1e-12, "closed form bottom drop");
    let l = size / (n - 1) as f64;
    let mut worst = 0.0f64;
    for (r, &zr) in want.iter().enumerate().skip(1) {
        let mean = (0..n).map(|c| eq.x[3 * (r * n + c) + 2]).sum::<f64>() / n as f64;
        let rest = -(r as f64) * l;
        let (got, exp) = (rest - mean, rest - zr);
        worst = worst.max((got - exp).abs() / exp);
        if r == n - 1 {
            println!("n = {n}: bottom row elongation {got:.6} m, closed form {exp:.6} m");
        }
    }
    let drift = (0..n * n).map(|p| (eq.x[3 * p] - m.y0[3 * p]).abs()).fold(0.0, f64::max) / l;
    println!("n = {n}: worst relative error of row elongation {worst:.2e}, horizontal drift {drift:.2e}·l");
    (worst, drift)
}

#[test]
fn hanging_cloth_stretches_as_the_closed_form_predicts() {
    // Pinned along the top edge, stretch only (shear k/10, no bend, drag or damping): at depth
    // v the sheet carries the weight below, k·(|w_v| − 1)·width = ρ·g·width·(size − v), so
    // z(v) = −v − (ρg/k)·(size·v − v²/2) and the bottom row drops by ρ·g·size²/(2k) beyond its
    // rest depth (the stretch energy is linear in |w_v|, so this holds at any strain). The
    // configuration with uniform rows reproduces it exactly at the nodes (gap j from the bottom
    // carries ρ·g·width·l·(j − ½): half of its own strip's lumped mass hangs below it), and has
    // w_u = (1, 0, 0) ⟂ w_v, so no horizontal stretch or shear force. The only discretisation
    // error is the uneven lumped mass at the bottom corners (l²/3 and l²/6 times ρ instead of
    // l²/4 each, from the one-way diagonals), which pulls the bottom row slightly sideways and
    // out of level; its load is ~ρ·g·l²/12 against the row's ρ·g·size·l/2, a relative effect of
    // order 1/(6n) on the bottom row, and far less on the mean. Measured with k = 2 N/m (25 %
    // strain at the top): 7.4e-5 (n = 7), 1.5e-5 (n = 11), shrinking with refinement. Tolerance
    // 1e-3, with margin for the solver's 1e-9 N residual, yet 25 times below a 1/(6n) error;
    // the refined grid must also be closer (the error is discretisation, not a wrong formula).
    let mut previous = f64::INFINITY;
    for n in [7, 11] {
        let (worst, drift) = hanging_errors(n, 2.0);
        assert!(worst < 1e-3, "n = {n}: row elongation off by {worst:.2e} of the closed form");
        assert!(worst < previous, "n = {n}: error {worst:.2e} does not shrink with refinement");
        assert!(drift < 0.05, "n = {n}: horizontal drift {drift:.2e}·l");
        previous = worst;
    }
    // stiffer (500 N/m, 0.1 % strain): the same relative agreement
    let (worst, _) = hanging_errors(7, 500.0);
    assert!(worst < 1e-3, "k = 500: {worst:.2e}");
}

#[test]
fn semi_implicit_and_backward_euler_are_stable_on_the_hanging_cloth_with_stiff_stretch() {
    // k_stretch = 5000 N/m (10× the default) on a 12×12 cloth of 0.1 kg/m²: node mass
    // ρ·l² ≈ 8e-4 kg, ω_max ≈ 2·√(k/m) ≈ 5e3 rad/s, h·ω_max ≈ 80 at h = 1/60 (explicit
    // Euler's limit is far below the step).
    for forces in ["bw", "springs"] {
        let params =
            [("n", "12"), ("k_stretch", "5000"), ("k_shear", "500"), ("pins", "two-corners"), ("forces", forces)];
        stable_on_hang(&build(&params), forces);
    }
}

#[test]
fn semi_implicit_with_the_definite_stiffness_recovers_from_a_crumpled_start() {
    // Every free node displaced by up to l/4 and moving at up to l per second, stiff stretch:
    // many triangles compressed and closing fast, where the exact stiffness is indefinite. With
    // definite=true the step's matrix M − h·∂F/∂ẏ − h²·∂F/∂x is positive definite and the
    // semi-implicit step dissipates, on every seed and with either definite bend Jacobian: the
    // energy never rises above its start (220 J for seed 7) and ends near the rest energy.
    // (Measured, not asserted: with the exact Jacobian the seed-7 run grows from 220 J to ~5e9 J,
    // and backward Euler's Newton stalls at the first step, with either option, residual 0.16 or
    // 0.06 after 200 iterations. Before `definite` also clamped the damping terms, seeds 4 and 7
    // spiked to 4e14 and 2.6e27 J.)
    let h = 1.0 / 60.0;
    let integ = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    for bend in ["gauss-newton", "majorized"] {
        let m = build(&[
            ("n", "12"),
            ("k_stretch", "5000"),
            ("k_shear", "500"),
            ("definite", "true"),
            ("bend_jacobian", bend),
        ]);
        for seed in 1..=8 {
            let (y, v) = verify::random_state(&m, seed, 0.25);
            let e0 = m.total_energy(&y, &v);
            let mut s = State::new(0.0, y.clone(), v);
            let mut ws = integrators::Workspace::new(&m, "auto").unwrap();
            let mut peak = f64::NEG_INFINITY;
            for _ in 0..60 {
                integ.step(&m, &mut s, h, &mut ws).unwrap_or_else(|e| panic!("{bend} seed {seed}: {e}"));
                peak = peak.max(m.total_energy(&s.y, &s.v));
            }
            let e1 = m.total_energy(&s.y, &s.v);
            let w = max_stretch(&m, &s.y);
            println!(
                "{bend} seed {seed}: E {e0:.4} → peak {peak:.4} → {e1:.4} J, max |w| {:.4} → {w:.4}",
                max_stretch(&m, &y)
            );
            assert!(s.is_finite() && peak < e0, "{bend} seed {seed}: energy {e0} rose to {peak}");
            assert!(e1 < 1e-2 * e0, "{bend} seed {seed}: energy {e0} → {e1}");
            assert!(w < 1.1, "{bend} seed {seed}: |w| = {w}");
        }
    }
    // the exact stiffness at the same start (recorded only)
    let m = build(&[("n", "12"), ("k_stretch", "5000"), ("k_shear", "500")]);
    let (y, v) = verify::random_state(&m, 7, 0.25);
    let out =
        driver::run_from(&m, integ.as_ref(), &RunConfig::new(h, 60), State::new(0.0, y.clone(), v.clone()), &mut []);
    match out {
        Ok(out) => println!(
            "definite=false: E {:.4} → {:.4} J",
            m.total_energy(&y, &v),
            m.total_energy(&out.state.y, &out.state.v)
        ),
        Err(e) => println!("definite=false: {e}"),
    }
}

fn stable_on_hang(m: &Model, forces: &str) {
    let h = 1.0 / 60.0;
    let cfg = RunConfig::new(h, 60);
    let e0 = m.total_energy(&m.y0, &m.v0);
    for name in ["semi-implicit", "backward-euler"] {
        let integ = integrators::by_name(name, NewtonSettings::default()).unwrap();
        let out = driver::run(m, integ.as_ref(), &cfg, &mut []).unwrap_or_else(|e| panic!("{forces} {name}: {e}"));
        let s = &out.state;
        assert!(s.is_finite(), "{forces} {name}");
        let e1 = m.total_energy(&s.y, &s.v);
        // dissipative forces only (damping, drag, numerical damping): energy cannot grow
        assert!(e1 <= e0 + 1e-9 * e0.abs().max(1.0), "{forces} {name}: energy grew from {e0} to {e1}");
        // the cloth swings below its pins but stays a cloth: every node within 1.5 m of the
        // top-left pin, and no triangle stretched by more than 10 %
        let far = (0..m.ndof() / 3)
            .map(|p| ((s.y[3 * p] + 0.5).powi(2) + s.y[3 * p + 1].powi(2) + s.y[3 * p + 2].powi(2)).sqrt())
            .fold(0.0, f64::max);
        assert!(far < 1.5, "{forces} {name}: node {far} m from the pin");
        let max_stretch = max_stretch(m, &s.y);
        println!("{forces} {name}: E {e0:.4} → {e1:.4} J, max |w| = {max_stretch:.4}, farthest node {far:.3} m");
        assert!(max_stretch < 1.1, "{forces} {name}: |w| = {max_stretch}");
        assert!(m.fixed.iter().zip(s.y.iter().zip(&m.y0)).all(|(&f, (a, b))| !f || a == b), "pins stay");
    }
    // the test can fail: explicit Euler at the same step blows up
    let ee = integrators::by_name("explicit-euler", NewtonSettings::default()).unwrap();
    match driver::run(m, ee.as_ref(), &cfg, &mut []) {
        Err(_) => {}
        Ok(out) => assert!(max_stretch(m, &out.state.y) > 10.0, "{forces}: explicit Euler should blow up"),
    }
}

/// Largest `|w_u|`, `|w_v|` over all triangles of a cloth state.
fn max_stretch(m: &Model, y: &[f64]) -> f64 {
    let n = (m.ndof() / 3).isqrt();
    let l = 1.0 / (n - 1) as f64;
    let mut worst = 0.0f64;
    for t in cloth::triangle_nodes(n) {
        // rest (u, v) of the nodes: (c·l, r·l)
        let uv = t.map(|i| [(i % n) as f64 * l, (i / n) as f64 * l]);
        let tri = pbm_testbed::forces::cloth_triangle::ClothTriangle::new(t.map(|i| 3 * i), uv).unwrap();
        let (wu, wv) = tri.w(y);
        worst = worst.max(wu.norm()).max(wv.norm());
    }
    if worst.is_finite() {
        worst
    } else {
        f64::INFINITY
    }
}

#[test]
fn drape_falls_onto_the_sphere_without_passing_through() {
    // The semi-implicit step (Baraff & Witkin's), with friction; and frictionless with the
    // definite stiffness, which it needs: the exact sphere Jacobian has the negative tangential
    // stiffness f_n/r, and with f_n/r > m/h² the linear system of the step is indefinite.
    for extra in [&[][..], &[("definite", "true"), ("mu", "0")][..]] {
        let mut params = vec![("n", "10"), ("scene", "drape"), ("pins", "none")];
        params.extend_from_slice(extra);
        let m = build(&params);
        let integ = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
        let out = driver::run(&m, integ.as_ref(), &RunConfig::new(1.0 / 60.0, 60), &mut []).unwrap();
        let y = &out.state.y;
        let r = 0.25;
        let n = 10;
        let mut deepest = 0.0f64;
        for p in 0..n * n {
            let d = (y[3 * p].powi(2) + y[3 * p + 1].powi(2) + (y[3 * p + 2] - r).powi(2)).sqrt();
            deepest = deepest.max(r - d);
        }
        let zc: f64 = [44usize, 45, 54, 55].iter().map(|&p| y[3 * p + 2]).sum::<f64>() / 4.0;
        let zmin = y.iter().skip(2).step_by(3).fold(f64::INFINITY, |a, &b| a.min(b));
        let (e0, e1) = (m.total_energy(&m.y0, &m.v0), m.total_energy(y, &out.state.v));
        println!("drape {extra:?}: centre z {zc:.4}, lowest z {zmin:.4}, deepest penetration {deepest:.2e} m, E {e0:.4} → {e1:.4} J");
        assert!(e1 < e0, "energy grew: {e0} → {e1}");
        assert!(deepest < 0.01, "penetration {deepest}");
        assert!((zc - 2.0 * r).abs() < 0.03, "centre at {zc}");
        assert!(zmin > -0.01 && zmin < 2.0 * r - 0.1, "lowest node at {zmin}");
    }
}

#[test]
fn cloth_forces_block_product_and_one_pass_equal_the_triplet_product_and_separate_calls() {
    // exact damping (non-symmetric blocks) and a perturbed, moving state so every term is on
    let m = pbm_testbed::models::build("cloth", &[("n".into(), "5".into())]).unwrap();
    let n = m.ndof();
    let y: Vec<f64> = m.y0.iter().enumerate().map(|(i, &x)| x + 0.02 * (i as f64 * 1.3).sin()).collect();
    let v: Vec<f64> = (0..n).map(|i| (i as f64 * 0.4).cos()).collect();
    let xy: Vec<f64> = (0..n).map(|i| 1.0 - 0.01 * i as f64).collect();
    let xv: Vec<f64> = (0..n).map(|i| (i as f64 * 0.9).sin()).collect();
    let mut checked = 0;
    for f in m.forces.iter().filter(|f| f.name().starts_with("cloth")) {
        checked += 1;
        let (mut py, mut pv) = (Vec::new(), Vec::new());
        f.jacobian_pattern(&mut py, &mut pv);
        let mut ty = pbm_testbed::sparse::Triplets { values: vec![0.0; py.len()], pattern: py };
        let mut tv = pbm_testbed::sparse::Triplets { values: vec![0.0; pv.len()], pattern: pv };
        f.jacobians(&y, &v, 0.0, &mut ty.values, &mut tv.values);
        let mut fast = vec![0.5; n];
        f.add_jacobian_product(ty.slice(0..ty.values.len()), tv.slice(0..tv.values.len()), 0.7, &xy, &xv, &mut fast);
        let mut slow = vec![0.5; n];
        ty.mul_vec_add(0.7, &xy, &mut slow);
        tv.mul_vec_add(0.7, &xv, &mut slow);
        let scale = ty.values.iter().chain(&tv.values).fold(0.0f64, |a, x| a.max(x.abs()));
        for i in 0..n {
            // the same sums in another order: round-off of a few dozen terms of size `scale`
            assert!(
                (fast[i] - slow[i]).abs() <= 1e-13 * scale.max(1.0),
                "{} dof {i}: {} vs {}",
                f.name(),
                fast[i],
                slow[i]
            );
        }
        let mut force = vec![0.0; n];
        f.add_force(&y, &v, 0.0, &mut force);
        let (mut jy, mut jv) = (vec![f64::NAN; ty.values.len()], vec![f64::NAN; tv.values.len()]);
        let mut force1 = vec![0.0; n];
        f.add_force_and_jacobians(&y, &v, 0.0, &mut force1, &mut jy, &mut jv);
        // one pass runs the same arithmetic: bit-identical
        assert_eq!(force, force1, "{}", f.name());
        assert_eq!(jy, ty.values, "{}", f.name());
        assert_eq!(jv, tv.values, "{}", f.name());
    }
    assert_eq!(checked, 3, "stretch, shear and bend");
}
