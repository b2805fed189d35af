//! The head of hair: penetrations during the scripted motion, a friction test that can fail, and
//! determinism of the whole pipeline (simulation, interpolation, render).

use pbm_testbed::driver::{self, Observer, RunConfig};
use pbm_testbed::forces::head_contact::HeadContact;
use pbm_testbed::forces::rod_bend_twist::RodHessian;
use pbm_testbed::hair::guide::{RodMaterial, RodParts};
use pbm_testbed::hair::head::{Head, Motion};
use pbm_testbed::hair::interpolation::HairSet;
use pbm_testbed::hair::penetration::{self, PenetrationMax};
use pbm_testbed::hair::render::{render, Camera};
use pbm_testbed::integrators::{self, Merit, NewtonSettings, State, StepStats};
use pbm_testbed::mass::LumpedMass;
use pbm_testbed::models::head::{build_scene, HeadScene, SPECS};
use pbm_testbed::params::Params;
use pbm_testbed::{Model, Result};

fn scene(extra: &[(&str, &str)]) -> (Model, HeadScene) {
    let mut o: Vec<(String, String)> = [("guides", "30"), ("elements", "6"), ("t_start", "0.1"), ("start", "combed")]
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    o.extend(extra.iter().map(|(k, v)| (k.to_string(), v.to_string())));
    build_scene(&Params::resolve("head", &SPECS, &o).unwrap()).unwrap()
}

struct Pen<'a> {
    scene: &'a HeadScene,
    grid: pbm_testbed::hair::broad_phase::SegmentGrid,
    after_start: PenetrationMax,
    /// Guide crossings over the whole run, the still phase included, and the last state.
    crossings: usize,
    last: Vec<f64>,
}

impl Observer for Pen<'_> {
    fn observe(&mut self, _m: &Model, s: &State, _st: &StepStats) -> Result<()> {
        if s.t >= self.scene.head.t_start {
            let p = penetration::measure(self.scene, &s.y, s.t, &mut self.grid);
            self.after_start.add(&p, s.t);
        }
        if !self.last.is_empty() {
            self.crossings += penetration::crossings(self.scene, &self.last, &s.y);
        }
        self.last.clone_from(&s.y);
        Ok(())
    }
}

/// The penetration test's scene: 80 guides of 6 elements with 5-mm wisps (contact distance
/// d = 1 cm, root spacing ≈ 2.3 cm), dense enough that guides meet while they settle and move.
fn crowded(motion: &str, k_hair: &str) -> (Model, HeadScene) {
    scene(&[("guides", "80"), ("wisp_radius", "0.005"), ("motion", motion), ("k_hair", k_hair)])
}

/// Runs the scripted motion (45 steps of 1/60 s) and returns the penetration maxima after `t_start`.
fn penetrations(m: &Model, sc: &HeadScene, what: &str) -> PenetrationMax {
    let integ = integrators::by_name(
        "semi-implicit",
        NewtonSettings { rel_tol: 1e-6, abs_tol: 1e-9, ..NewtonSettings::default() },
    )
    .unwrap();
    let mut pen = Pen {
        scene: sc,
        grid: penetration::grid_for(sc),
        after_start: PenetrationMax::default(),
        crossings: 0,
        last: Vec::new(),
    };
    let out = match driver::run(m, integ.as_ref(), &RunConfig::new(1.0 / 60.0, 45), &mut [&mut pen]) {
        Ok(o) => o,
        Err(e) => panic!("{what}: {e}"),
    };
    assert!(out.state.is_finite(), "{what}");
    let mut p = pen.after_start;
    p.hair_crossings = pen.crossings;
    eprintln!(
        "{what}: head {:.3e} m, head contact sphere {:.3e} m, hair {:.3e} m (t = {:.2}); active hair pairs ≤ {}, in {}/{} states; {} guide crossings",
        p.head, p.head_contact, p.hair, p.hair_t, p.hair_pairs, p.states_in_contact, p.states, p.hair_crossings
    );
    p
}

// Tolerances: nodes are kept off the head by the contact sphere R + wisp; the head itself may be
// touched by at most 1 mm (a fifth of the wisp radius). Wisps may overlap, but by at most one wisp
// radius (centrelines at least r_w apart, half the contact distance d = 2·r_w): the penalty stops
// an approach at depth v_rel·√(m/k) and a pair entering within one step (frozen candidates) goes
// v_rel·h deeper; measured 2.8 mm of the 5-mm bound, while the guides settle from their separated
// start (1.7–2.2 mm from the overlapping drape, 0.9–1.2 mm before the definite rod and friction Jacobians; the trajectory is chaotic: with rod_hessian=frame-projected one deep overlap
// reaches 8.8 mm in the turn), while without hair–hair contact the same guides overlap by 9 mm
// (see the next test).
#[test]
fn guides_stay_out_of_the_head_and_apart_while_in_contact_during_the_motion() {
    for motion in ["turn", "shake", "nod"] {
        let (m, sc) = crowded(motion, "5");
        let what = format!("semi-implicit/{motion}");
        let p = penetrations(&m, &sc, &what);
        assert!(
            p.states_in_contact > 0 && p.hair_pairs > 0,
            "{what}: no active hair–hair contact, the hair check would be vacuous"
        );
        assert!(p.head <= 1e-3, "{what}: {:.3e} m into the head", p.head);
        assert!(
            p.hair <= sc.wisp_radius,
            "{what}: guides overlap by {:.3e} m > wisp radius {:.1e} m",
            p.hair,
            sc.wisp_radius
        );
        assert_eq!(p.hair_crossings, 0, "{what}: guides passed through each other");
    }
}

/// The same scene without hair–hair contact (`k_hair = 0`): the guides overlap beyond the bound
/// of the test above, so that bound is what the contact force achieves.
#[test]
fn without_hair_contact_the_crowded_guides_overlap_beyond_the_penetration_bound() {
    let (m, sc) = crowded("turn", "0");
    let p = penetrations(&m, &sc, "k_hair = 0/turn");
    assert!(p.hair > 1.5 * sc.wisp_radius, "overlap {:.3e} m without contact", p.hair);
}

/// A free 3-element rod lying downhill on a plane tilted by `alpha` (a sphere of radius 100 m),
/// friction `mu`; returns how far it slid in `t_end`.
fn slide(alpha_deg: f64, mu: f64, t_end: f64) -> f64 {
    let p = Params::resolve(
        "strand",
        &pbm_testbed::models::strand::SPECS,
        &[("elements".into(), "3".into()), ("length".into(), "0.03".into())],
    )
    .unwrap();
    let c = pbm_testbed::models::strand::constants(&p).unwrap();
    let mat = RodMaterial { c, radius: 1e-4, rho: 1300.0, g: 9.81, damping: 0.0, kappa: 0.0, tau: 0.0 };
    let big = 100.0;
    let head = Head { radius: big, motion: Motion::None, t_start: 0.0 };
    let a = alpha_deg.to_radians();
    let (n, down) = ([a.sin(), 0.0, a.cos()], [a.cos(), 0.0, -a.sin()]);
    let centre = head.centre(0.0);
    let k = 50.0;
    let nodes: Vec<[f64; 3]> = (0..=3)
        .map(|j| {
            let s = (j as f64 - 1.5) * c.dl;
            std::array::from_fn(|d| centre[d] + big * n[d] + s * down[d])
        })
        .collect();
    let mut parts = RodParts::default();
    parts.append(&nodes, &mat, false);
    let (mut forces, _) = parts.forces(&mat, RodHessian::Exact);
    forces.push(Box::new(HeadContact {
        particles: parts.node_dofs.clone(),
        head,
        radius: big,
        stiffness: k,
        friction: mu,
        epsilon: 1e-4,
        definite: true,
        viscous_friction: false,
    }));
    let n_dof = parts.y0.len();
    let m = Model::new(
        "rod-on-slope",
        vec![],
        parts.y0.clone(),
        vec![0.0; n_dof],
        Box::new(LumpedMass { diagonal: parts.diagonal.clone() }),
        forces,
        vec![false; n_dof],
        3,
    )
    .unwrap();
    let integ = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let h = 1e-3;
    let out = driver::run(&m, integ.as_ref(), &RunConfig::new(h, (t_end / h).round() as usize), &mut []).unwrap();
    let mid = |y: &[f64]| -> [f64; 3] { std::array::from_fn(|d| 0.5 * (y[3 + d] + y[6 + d])) };
    let (m0, m1) = (mid(&parts.y0), mid(&out.state.y));
    (0..3).map(|d| (m1[d] - m0[d]) * down[d]).sum()
}

#[test]
fn a_rod_on_a_slope_holds_below_the_friction_angle_and_slides_above() {
    // μ = 0.4: friction angle atan(0.4) = 21.8°.
    let (mu, t) = (0.4, 0.5);
    let hold = slide(15.0, mu, t);
    let go = slide(30.0, mu, t);
    // Sliding at 30°: a = g(sin α − μ cos α) = 1.508 m/s², s = ½at² = 0.188 m in 0.5 s; the
    // regularised law lags behind Coulomb by at most the creep speed, so ask for 80 %.
    let coulomb = 0.5 * 9.81 * (30f64.to_radians().sin() - mu * 30f64.to_radians().cos()) * t * t;
    // Holding at 15°: the regularised law creeps at u = ε·r/√(1 − r²), r = tan α/μ = 0.67,
    // u = 0.9e-4 m/s, i.e. ≤ 0.05 mm in 0.5 s; allow 1 mm (also the settling into the penalty).
    eprintln!("slid {hold:.3e} m at 15°, {go:.3e} m at 30° (Coulomb {coulomb:.3e} m)");
    assert!(hold.abs() < 1e-3, "held rod slid {hold} m");
    assert!(go > 0.8 * coulomb && go < 1.05 * coulomb, "sliding rod moved {go} m, Coulomb {coulomb} m");
}

#[test]
fn the_pipeline_is_deterministic() {
    let run = || {
        let (m, sc) = scene(&[("motion", "shake")]);
        let integ = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
        let out = driver::run(&m, integ.as_ref(), &RunConfig::new(1.0 / 60.0, 12), &mut []).unwrap();
        let mut hairs = HairSet::new(&sc, 3000, 16, 0.006, 7);
        let mut buf = vec![[0.0f32; 3]; 3000 * 16];
        hairs.sample_guides(&sc, &out.state.y);
        hairs.interpolate(&sc.head, out.state.t, &mut buf);
        let img = render(
            &buf,
            16,
            &hairs.tone,
            &sc.head,
            out.state.t,
            &Camera::head_view(160, 160, sc.head.radius, sc.length),
        );
        (out.state.y, buf, img.hash(), img.rgb.iter().filter(|&&b| b < 120).count())
    };
    let (a, b) = (run(), run());
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, b.1);
    assert_eq!(a.2, b.2);
    assert!(a.3 > 500, "the render shows hair (dark pixels: {})", a.3);
}

// ---------------------------------------------------------------------------------------------
// Curly guides: several strands in one model, and the bend–twist Jacobian.

/// Largest node speed (m/s) over all guides.
fn max_node_speed(sc: &HeadScene, v: &[f64]) -> f64 {
    sc.guides.iter().flat_map(|g| (0..3 * (g.elements + 1)).map(move |i| v[g.offset + i].abs())).fold(0.0, f64::max)
}

/// Curly guides at rest from the draped start, contact off, head still: nothing drives them but
/// gravity and their natural curl, so no node can move faster than if its guide's whole start
/// energy (the draped start's elastic energy plus its weight falling one strand length) went
/// into its lightest node, the tip (`ρπr²Δl/2`): `v = √(2·(U_el/guides + m·g·L)/m_tip)`, 19 m/s
/// here; a faster node was kicked by the integrator. With the exact bend–twist Hessian the
/// linearised step of the draped start (a saddle of the energy) explodes (5e6 m/s measured); with
/// the projected one it does not: 10.9 m/s measured, at one curly tip whose last edges the
/// linearised step stretched several times over (the clamp at the root node lets the curls start
/// at the root, so the trajectories differ from the old rigid root edge's, which stayed at
/// 1.7 m/s here; over 10–16 guides the free root edge measured 1.9–13 m/s, the rigid 1.7).
#[test]
fn curly_guides_from_the_draped_start_explode_with_the_exact_rod_hessian_and_not_projected() {
    let run = |hessian: &str| -> f64 {
        let (m, sc) = scene(&[
            ("curl", "curly"),
            ("elements", "10"),
            ("guides", "12"),
            ("length", "0.2"),
            ("k_head", "0"),
            ("k_hair", "0"),
            ("motion", "none"),
            ("rod_hessian", hessian),
        ]);
        let integ = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
        let mut vmax = 0.0f64;
        struct Speed<'a>(&'a HeadScene, &'a mut f64);
        impl Observer for Speed<'_> {
            fn observe(&mut self, _m: &Model, s: &State, _st: &StepStats) -> Result<()> {
                *self.1 = self.1.max(max_node_speed(self.0, &s.v));
                Ok(())
            }
        }
        let out = driver::run(&m, integ.as_ref(), &RunConfig::new(1.0 / 60.0, 60), &mut [&mut Speed(&sc, &mut vmax)]);
        if out.is_err() {
            f64::INFINITY
        } else {
            vmax
        }
    };
    let (exact, projected) = (run("exact"), run("projected"));
    let (m, sc) = scene(&[
        ("curl", "curly"),
        ("elements", "10"),
        ("guides", "12"),
        ("length", "0.2"),
        ("k_head", "0"),
        ("k_hair", "0"),
        ("motion", "none"),
    ]);
    let u_el: f64 = m.forces.iter().filter(|f| f.name() != "gravity").filter_map(|f| f.potential(&m.y0)).sum();
    let line = 1300.0 * std::f64::consts::PI * 1e-4f64.powi(2);
    let (guide_mass, tip_mass) = (line * sc.length, line * sc.length / 10.0 / 2.0);
    let bound = (2.0 * (u_el / sc.guides.len() as f64 + guide_mass * 9.81 * sc.length) / tip_mass).sqrt();
    eprintln!("curly, 12 guides, 1 s at h = 1/60: max node speed exact {exact:.3e} m/s, projected {projected:.3e} m/s; start energy in the tip {bound:.3e} m/s");
    assert!(exact > bound, "the exact Hessian no longer explodes ({exact} m/s): the projection may be unnecessary");
    assert!(projected < bound, "projected: {projected} m/s");
}

/// Three copies of one curly guide, translated 1 m apart in one model, evolve exactly like the
/// guide alone (the model is block diagonal: no shared dofs, no shared rest data); and the
/// Jacobian of the several-guide bend–twist force matches finite differences.
#[test]
fn identical_curly_guides_in_one_model_evolve_like_a_single_guide() {
    let p = Params::resolve(
        "strand",
        &pbm_testbed::models::strand::SPECS,
        &[("elements".into(), "8".into()), ("length".into(), "0.16".into())],
    )
    .unwrap();
    let c = pbm_testbed::models::strand::constants(&p).unwrap();
    let mat = RodMaterial { c, radius: 1e-4, rho: 1300.0, g: 9.81, damping: 2.0, kappa: 50.0, tau: 20.0 };
    let shape: Vec<[f64; 3]> = (0..=8)
        .map(|j| {
            let a = 0.25 * j as f64;
            [c.dl * j as f64 * a.cos(), 0.3 * c.dl * j as f64 * a.sin(), -0.8 * c.dl * j as f64]
        })
        .collect();
    let build = |offsets: &[usize]| {
        let mut parts = RodParts::default();
        for &k in offsets {
            let nodes: Vec<[f64; 3]> = shape.iter().map(|x| [x[0] + k as f64, x[1], x[2]]).collect();
            parts.append(&nodes, &mat, true);
        }
        let (forces, bt) = parts.forces(&mat, RodHessian::Projected);
        let n = parts.y0.len();
        let m = Model::new(
            "guides",
            vec![],
            parts.y0.clone(),
            vec![0.0; n],
            Box::new(LumpedMass { diagonal: parts.diagonal.clone() }),
            forces,
            parts.fixed.clone(),
            3,
        )
        .unwrap();
        (m, parts, bt)
    };
    let integ = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let cfg = RunConfig::new(1.0 / 240.0, 40);
    let (three, p3, bt3) = build(&[0, 1, 2]);
    let b = driver::run(&three, integ.as_ref(), &cfg, &mut []).unwrap().state;
    let mut worst = 0.0f64;
    for (k, g) in p3.guides.iter().enumerate() {
        // the same guide alone at the same place (same coordinates, so the same rounding)
        let (one, p1, _) = build(&[k]);
        let a = driver::run(&one, integ.as_ref(), &cfg, &mut []).unwrap().state;
        let scale = a.y.iter().fold(0.0f64, |s, x| s.max(x.abs()));
        for i in 0..p1.guides[0].len() {
            worst = worst.max((b.y[g.offset + i] - a.y[i]).abs() / scale);
            // Round-off only: the bigger system is factorised with other pivots and the step
            // matrix is badly conditioned (twist inertia ρJΔl ≈ 4e-15 against bending ≈ 1e-5,
            // cond ≈ 1e10), so ulp-level differences grow to ~6e-10 in 40 steps (measured,
            // printed below). A per-guide indexing error (offsets, rest data) would be O(1).
            assert!(
                (b.y[g.offset + i] - a.y[i]).abs() <= 1e-8 * scale,
                "guide {k} dof {i}: {} vs {}",
                b.y[g.offset + i],
                a.y[i]
            );
        }
    }
    eprintln!("three curly guides vs each alone: max relative difference {worst:.1e}");
    // the moved state is well away from the natural shape; the exact Jacobian matches FD there
    let exact = bt3.clone().with_hessian(RodHessian::Exact);
    let rep = pbm_testbed::verify::check_force(
        &exact,
        b.y.len(),
        &b.y,
        &b.v,
        0.0,
        &pbm_testbed::verify::JacobianCheckOptions::default(),
    );
    assert!(rep.pass, "{rep:#?}");
    assert_eq!(p3.vertices.len(), 3 * 8); // vertex 0 at the clamp's ghost edge and 1 … 7
}

/// Largest node speed during the scripted motion (`t ≥ t_start`) over `steps` steps of `h`
/// (∞ if the run fails).
fn max_speed_during_motion(extra: &[(&str, &str)], h: f64, steps: usize) -> f64 {
    max_speed_with_solver(extra, h, steps, "auto")
}

/// [`max_speed_during_motion`] with the linear solver `solver`.
fn max_speed_with_solver(extra: &[(&str, &str)], h: f64, steps: usize, solver: &str) -> f64 {
    let (m, sc) = scene(extra);
    let integ = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let mut vmax = 0.0f64;
    struct Speed<'a>(&'a HeadScene, &'a mut f64);
    impl Observer for Speed<'_> {
        fn observe(&mut self, _m: &Model, s: &State, _st: &StepStats) -> Result<()> {
            if s.t >= self.0.head.t_start {
                *self.1 = self.1.max(max_node_speed(self.0, &s.v));
            }
            Ok(())
        }
    }
    let cfg = RunConfig { solver: solver.to_string(), ..RunConfig::new(h, steps) };
    let out = driver::run(&m, integ.as_ref(), &cfg, &mut [&mut Speed(&sc, &mut vmax)]);
    if out.is_err() {
        f64::INFINITY
    } else {
        vmax
    }
}

/// Issue 6: semi-implicit stays stable with contact on at h = 1/60. 30 guides × 10 elements with
/// hair–head and hair–hair contact and friction, the head turning from t = 0.5 s to 1.5 s: node
/// speeds during the motion stay below 2 m/s. Reference: the same scenes at h = 1/240 reach
/// 0.77 m/s (curly) and 0.38 m/s (straight) during the motion; at h = 1/60 the default measured
/// 1.53 and 0.39 m/s (the curly trajectory is chaotic: 0.82 with the earlier grid broad phase's
/// candidate order, 1.23 before the post-step impulses; the bound leaves room for the step's
/// first-order error, not for a kick).
/// Before the fixes (compressed rod edges' negative transverse stiffness, the reference twist
/// wrapping at ±π, the explicit Coulomb impulse of the exact friction Jacobian) the curly run
/// reached 80–3,000 m/s. The last check is the one that can fail: with the exact friction
/// Jacobian the same curly run exceeds the bound (without the post-step corrections, which put
/// the kicked nodes back on the scalp and take their inward speed: 1.7 m/s with them).
#[test]
fn curly_and_straight_guides_with_contact_are_stable_at_h_1_60() {
    let h = 1.0 / 60.0;
    let base = [("elements", "10"), ("t_start", "0.5"), ("motion", "turn")];
    for curl in ["curly", "straight"] {
        let mut p = base.to_vec();
        p.push(("curl", curl));
        let v = max_speed_during_motion(&p, h, 90);
        eprintln!("{curl}, 30 guides, contact on, turn, h = 1/60: max node speed during the motion {v:.3e} m/s");
        assert!(v < 2.0, "{curl}: max node speed {v} m/s at h = 1/60");
    }
    let mut p = base.to_vec();
    p.extend([("curl", "curly"), ("friction_jacobian", "exact"), ("hair_impacts", "false")]);
    // (its system is not symmetric: `auto` takes GMRES with a lagged preconditioner, whose
    // 1e-10 residuals steer this chaotic run elsewhere, to 1.95 m/s; the kick was characterised,
    // and is checked, with a fresh factor each step)
    let v = max_speed_with_solver(&p, h, 90, "gmres-cholesky");
    eprintln!("curly with the exact friction Jacobian: max node speed during the motion {v:.3e} m/s");
    assert!(v > 2.0, "the exact friction Jacobian no longer kicks ({v} m/s): the bound above may be vacuous");
}

/// Per run: the largest node speed after `t_start` and the most Newton iterations in a step.
fn newton_run(integrator: &str, merit: Merit, extra: &[(&str, &str)], h: f64, steps: usize) -> Result<(f64, usize)> {
    let (m, sc) = scene(extra);
    let integ = integrators::by_name(integrator, NewtonSettings { merit, ..NewtonSettings::default() })?;
    struct Watch<'a>(&'a HeadScene, f64, usize);
    impl Observer for Watch<'_> {
        fn observe(&mut self, _m: &Model, s: &State, st: &StepStats) -> Result<()> {
            if s.t >= self.0.head.t_start {
                self.1 = self.1.max(max_node_speed(self.0, &s.v));
            }
            self.2 = self.2.max(st.newton_iterations);
            Ok(())
        }
    }
    let mut w = Watch(&sc, 0.0, 0);
    driver::run(&m, integ.as_ref(), &RunConfig::new(h, steps), &mut [&mut w])?;
    Ok((w.1, w.2))
}

/// Issue 6: backward Euler's and BDF2's full Newton converge (to the default tolerances, 1e-12 N·s
/// absolute) at h = 1/60 on 12 straight guides × 10 elements with hair–head contact and friction
/// through the turn (2.5 s, 150 steps), within the default 25 iterations a step: measured at most
/// 18 (backward Euler) and 19 (BDF2). The line search decreases the step's incremental potential
/// (`Merit::Auto` picks it: the scene's Jacobians are symmetric). The check that can fail: with
/// Armijo on `‖r‖` (`Merit::Residual`) the same run stalls within its first three steps (at the
/// third: residual 8.0e-7 N·s after 25 iterations; with the old rigid root edge at the first,
/// 4.9e-6 N·s: a full step's linearised rotation stretches the stiff edges, which rules `‖r‖`
/// but barely moves the potential). The speed bound is the semi-implicit test's (2 m/s).
#[test]
fn backward_euler_converges_on_12_straight_guides_at_h_1_60_through_the_turn() {
    let p = [("guides", "12"), ("elements", "10"), ("t_start", "0.5"), ("motion", "turn"), ("curl", "straight")];
    let h = 1.0 / 60.0;
    for integrator in ["backward-euler", "bdf2"] {
        let (v, its) = newton_run(integrator, Merit::Auto, &p, h, 150).unwrap_or_else(|e| panic!("{integrator}: {e}"));
        eprintln!("{integrator}, 12 straight guides, h = 1/60: max node speed during the motion {v:.3e} m/s, ≤ {its} Newton iterations a step");
        assert!(v < 2.0, "{integrator}: max node speed {v} m/s at h = 1/60");
    }
    let stalled = newton_run("backward-euler", Merit::Residual, &p, h, 3);
    assert!(
        matches!(stalled, Err(pbm_testbed::PbmError::NewtonDidNotConverge { .. })),
        "Armijo on ‖r‖ now converges too ({stalled:?}): the energy merit is no longer what this test shows"
    );
}

/// Issue 6: full Newton needs the consistent Jacobian. The default rod Jacobian (Gauss–Newton)
/// and friction Jacobian (viscous, a majorizer of the friction's dissipation: along a slip it
/// is `μ·f_n/s` where the exact derivative is `μ·f_n·ε²/s³`) keep the semi-implicit step stable,
/// but Newton then converges only linearly (by ~0.78 an iteration in the tail) and 30 straight
/// guides × 10 elements at h = 1/60 miss the default 25 iterations at the first step. With
/// `rod_hessian=exact friction_jacobian=exact` and the energy merit (which `auto` picks for the
/// head's contacts although exact friction is not symmetric; Armijo on `‖r‖` stalls on rods) the tail is quadratic
/// and the same turn converges within the default cap: measured at most 17 iterations a step
/// (mean 4.7; 22 / 4.9 from the overlapping drape before the untangled start). The bound on node speed is the semi-implicit test's (2 m/s).
#[test]
fn backward_euler_with_exact_jacobians_converges_on_30_straight_guides_within_the_default_cap() {
    let base = [("guides", "30"), ("elements", "10"), ("t_start", "0.5"), ("motion", "turn"), ("curl", "straight")];
    let exact = [&base[..], &[("friction_jacobian", "exact"), ("rod_hessian", "exact")]].concat();
    let h = 1.0 / 60.0;
    let (v, its) =
        newton_run("backward-euler", Merit::Energy, &exact, h, 150).unwrap_or_else(|e| panic!("exact Jacobians: {e}"));
    eprintln!("backward Euler, 30 straight guides, exact Jacobians, h = 1/60: max node speed {v:.3e} m/s, ≤ {its} Newton iterations a step");
    assert!(v < 2.0, "max node speed {v} m/s at h = 1/60");
    let default = newton_run("backward-euler", Merit::Auto, &base, h, 1);
    assert!(
        matches!(default, Err(pbm_testbed::PbmError::NewtonDidNotConverge { .. })),
        "the default Jacobians now converge too ({default:?}): this test no longer shows what the exact ones buy"
    );
}

/// Issue 6: the default head (100 guides × 10 elements, straight, and curly) starts with no two
/// guides closer than the contact distance and no node inside the head: the drape alone leaves 75
/// pairs overlapping by up to 5.6 of 6 mm, which the separation sweeps remove before the start
/// (so the first steps do not begin with a kick; backward Euler's first step with exact Jacobians
/// 38 → 25 Newton iterations).
#[test]
fn the_default_head_starts_with_the_guides_apart_and_outside_the_head() {
    for curl in ["straight", "curly"] {
        let o = [("curl", curl), ("start", "combed")].map(|(k, v)| (k.to_string(), v.to_string()));
        let (m, sc) = build_scene(&Params::resolve("head", &SPECS, &o).unwrap()).unwrap();
        let s = sc.separation;
        eprintln!(
            "{curl}: drape {} pairs overlapping, deepest {:.2e} m; after {} sweeps {} pairs",
            s.overlapping_pairs_before, s.deepest_before, s.sweeps, s.overlapping_pairs
        );
        assert!(s.overlapping_pairs_before > 0, "the drape no longer overlaps: {s:?}");
        let p = penetration::measure(&sc, &m.y0, 0.0, &mut penetration::grid_for(&sc));
        assert_eq!(p.hair_pairs, 0, "{curl}: {p:?}");
        assert_eq!(p.head_contact, 0.0, "{curl}: {p:?}");
        assert!(p.hair_min_dist >= 2.0 * sc.wisp_radius, "{curl}: {p:?}");
    }
}

/// Issue 6: backward Euler at h = 1/60 through the turn on the default head (100 straight guides
/// × 10 elements, contact on) with the exact rod and friction Jacobians, the energy merit and
/// reject-and-halve stepping (`--adaptive`): the default 25 iterations suffice in all but a few
/// steps, which are retried as two half steps (measured: 2 rejections, 152 substeps, smallest
/// step h/2, at most 25 iterations). Without halving the same run fails at step 8. The bound on
/// node speed is the semi-implicit test's (2 m/s).
#[test]
fn backward_euler_with_exact_jacobians_and_halving_runs_the_default_head_through_the_turn() {
    let p = [("friction_jacobian", "exact"), ("rod_hessian", "exact"), ("start", "combed")]
        .map(|(k, v)| (k.to_string(), v.to_string()));
    let (m, sc) = build_scene(&Params::resolve("head", &SPECS, &p).unwrap()).unwrap();
    let be =
        integrators::by_name("backward-euler", NewtonSettings { merit: Merit::Energy, ..NewtonSettings::default() })
            .unwrap();
    struct Speed<'a>(&'a HeadScene, f64);
    impl Observer for Speed<'_> {
        fn observe(&mut self, _m: &Model, s: &State, _st: &StepStats) -> Result<()> {
            self.1 = self.1.max(max_node_speed(self.0, &s.v));
            Ok(())
        }
    }
    let mut w = Speed(&sc, 0.0);
    let cfg = RunConfig::new(1.0 / 60.0, 150);
    let (out, a) = pbm_testbed::adaptive::run(&m, be.as_ref(), &cfg, Default::default(), &mut [&mut w])
        .unwrap_or_else(|e| panic!("{e}"));
    eprintln!("backward Euler, default head, exact Jacobians, halving: {a:?}, max node speed {:.3e} m/s, ≤ {} Newton iterations", w.1, out.stats.max_newton_iterations);
    assert!((out.state.t - 2.5).abs() < 1e-9);
    assert!(a.rejected_steps <= 10 && a.min_h >= cfg.h / 8.0, "{a:?}");
    assert!(w.1 < 2.0, "max node speed {} m/s", w.1);
}

/// The largest total energy (J) over `steps` steps of `integrator` on one guide with no contact
/// and the head still, and the start energy; a Newton failure ends the run early (the energy
/// reached until then is what counts).
fn lone_guide_energy(integrator: &str, h: f64, steps: usize) -> (f64, f64) {
    let (m, _) = scene(&[("guides", "1"), ("elements", "10"), ("k_hair", "0"), ("k_head", "0"), ("motion", "none")]);
    let integ = integrators::by_name(integrator, NewtonSettings::default()).unwrap();
    struct Top(f64);
    impl Observer for Top {
        fn observe(&mut self, m: &Model, s: &State, _st: &StepStats) -> Result<()> {
            self.0 = self.0.max(m.total_energy(&s.y, &s.v));
            Ok(())
        }
    }
    let start = State::initial(&m);
    let e0 = m.total_energy(&start.y, &start.v);
    let mut top = Top(e0);
    let _ = driver::run(&m, integ.as_ref(), &RunConfig::new(h, steps), &mut [&mut top]);
    (e0, top.0)
}

/// Issue 6: why implicit midpoint fails on the head, whatever the contact. On one guide with no
/// contact at all, under gravity and drag (so the energy should only fall), the midpoint rule
/// at h = 1/60 pumps energy into the stiff stretch and bending modes (ω·h ≈ 1,300 for the
/// stretch): measured 362× the start energy within 18 steps, after which Newton fails (step
/// 20). This is the midpoint rule's known instability on stiff nonlinear elastodynamics (Simo,
/// Tarnow & Wong 1992, who built the energy–momentum method against it); it is not a contact
/// or Jacobian matter (the same happens on `strand kind=rod`). At h = 0.1 ms the same 0.3 s never
/// exceed the start energy (measured: ×1; 1 + 8.6e-7 at 0.25 ms, the rule's bounded O(h²) energy
/// error, ×1.05 at 0.5 ms, ×26 at 1 ms, ×890 at h = 1/240: the
/// clamp at the root node frees the root edge, whose draped start snaps at ~1 m/s within 3 ms;
/// with the old rigid root edge ×1 at 1 ms and ×2.8 at 1/240), nor does backward Euler at
/// h = 1/60. Bounds: 10× for the growth (measured 362×), the start energy plus round-off for the
/// others.
#[test]
fn implicit_midpoint_pumps_energy_into_a_lone_guide_at_h_1_60_and_not_at_0_1_ms() {
    let (e0, im) = lone_guide_energy("implicit-midpoint", 1.0 / 60.0, 18);
    eprintln!(
        "implicit midpoint, one guide, no contact, h = 1/60: max energy {im:.3e} J, start {e0:.3e} J (×{:.0})",
        im / e0
    );
    assert!(im > 10.0 * e0, "implicit midpoint no longer gains energy at h = 1/60 ({im:.3e} from {e0:.3e} J)");
    let (_, small) = lone_guide_energy("implicit-midpoint", 1e-4, 3000);
    let (_, be) = lone_guide_energy("backward-euler", 1.0 / 60.0, 18);
    eprintln!("implicit midpoint at h = 0.1 ms: max {small:.3e} J; backward Euler at h = 1/60: max {be:.3e} J");
    for (what, e) in [("implicit midpoint at h = 0.1 ms", small), ("backward Euler at h = 1/60", be)] {
        assert!(e <= e0 * (1.0 + 1e-9), "{what}: energy rose to {e:.3e} from {e0:.3e} J");
    }
}

/// Issue 6: no guide passes through another or into the head. At h = 1/60 the curls snap at
/// ~2 m/s, 3 cm a step, more than the 6-mm contact distance, so the penalty alone lets curly
/// guides jump through each other: 60 curly guides × 10 elements, 40 steps of the semi-implicit
/// step, measured 70 crossings ([`penetration::crossings`], between consecutive states) and 7.5 mm
/// into the head with `hair_impacts=false` (the default head over its 150 steps: 485 crossings, 3,190
/// with no hair contact at all). The post-step corrections (`hair_impacts=true`, the default;
/// [`pbm_testbed::hair::impacts`]) leave none: measured 133 impulses in 39 of the 40 steps, at most
/// 3 passes a step, none unresolved, 33 nodes put back on the scalp, 0.59 mm into the head (a
/// chord between nodes on the surface; the bound is the penetration test's 1 mm). Node speeds
/// stay within the stability test's 2 m/s (1.0 m/s at the end).
#[test]
fn impulses_stop_curly_guides_passing_through_each_other_at_h_1_60() {
    let run = |impacts: &str| {
        let (m, sc) = scene(&[("guides", "60"), ("elements", "10"), ("curl", "curly"), ("hair_impacts", impacts)]);
        let integ = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
        let mut pen = Pen {
            scene: &sc,
            grid: penetration::grid_for(&sc),
            after_start: PenetrationMax::default(),
            crossings: 0,
            last: Vec::new(),
        };
        let out = driver::run(&m, integ.as_ref(), &RunConfig::new(1.0 / 60.0, 40), &mut [&mut pen]).unwrap();
        let speed = max_node_speed(&sc, &out.state.v);
        (pen.crossings, pen.after_start.head, speed, sc.impacts.as_ref().map(|f| f.stats()))
    };
    let (crossed, head_off, _, none) = run("false");
    assert!(none.is_none());
    eprintln!("60 curly guides, h = 1/60, hair_impacts=false: {crossed} crossings, {head_off:.2e} m into the head");
    assert!(crossed > 0, "the curly guides no longer cross without impulses: this test shows nothing");
    let (crossed, head, speed, stats) = run("true");
    let stats = stats.expect("hair_impacts=true");
    eprintln!(
        "hair_impacts=true: {crossed} crossings, {stats:?}, {head:.2e} m into the head, end speed {speed:.3} m/s"
    );
    assert_eq!(crossed, 0, "guides passed through each other despite the impulses ({stats:?})");
    assert_eq!(stats.unresolved, 0, "{stats:?}");
    assert!(stats.impulses > 0);
    assert!(head <= 1e-3, "{head} m into the head");
    assert!(speed < 2.0, "end speed {speed} m/s");
}

/// The default head, combed unless `extra` names another `start` (the tests below were written
/// for the draped, untangled guides; `start=rest` is the model's default).
fn default_head(extra: &[(&str, &str)]) -> (Model, HeadScene) {
    let o: Vec<(String, String)> =
        std::iter::once(&("start", "combed")).chain(extra).map(|(k, v)| (k.to_string(), v.to_string())).collect();
    build_scene(&Params::resolve("head", &SPECS, &o).unwrap()).unwrap()
}

/// The elastic force `F(y₀, 0)` of a head built with gravity, drag and contact off (what is left
/// is the rods' stretch, bend and twist), on the free dofs.
fn elastic_force(m: &Model) -> Vec<f64> {
    let mut f = vec![0.0; m.ndof()];
    m.force(&m.y0, &vec![0.0; m.ndof()], 0.0, &mut f);
    m.zero_fixed(&mut f);
    f
}

const ELASTIC_ONLY: [(&str, &str); 6] =
    [("g", "0"), ("damping", "0"), ("k_head", "0"), ("k_hair", "0"), ("mu_head", "0"), ("mu_hair", "0")];

/// The round-off scale of the rods' elastic force at a state of the default head: the stretch
/// springs `k_s/Δl` (`k_s = E·π·r²`, 4.7e3 N/m) times the rounding of a coordinate of size
/// `R + L` (0.3 m), with 16 roundings to spare for the helix recursion and the turn into the
/// root frame: 5e-12 N per dof.
fn elastic_round_off(sc: &HeadScene) -> f64 {
    let p = Params::resolve("head", &SPECS, &[]).unwrap();
    let ks = p.real("E") * std::f64::consts::PI * p.real("radius").powi(2);
    let dl = sc.length / sc.guides[0].elements as f64;
    16.0 * f64::EPSILON * ks / dl * (sc.head.radius + sc.length)
}

fn max_abs(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |m, a| m.max(a.abs()))
}

/// Issue 17 item 3: `start=rest` starts every guide in its natural shape, so with zero velocity
/// and gravity, drag and contact off the rods' elastic forces vanish at t = 0: below the force's
/// round-off scale ([`elastic_round_off`]), while the same guides from the straight start carry
/// the natural curl's whole bending and twisting moment (≈ B·κ/Δl² per node; measured, largest
/// dof: 2.1e-13 (wavy) and 1.8e-13 N (curly) against 2.3e-4 and 5.8e-4 N). And the clamp is the scalp's: each root node on the
/// head sphere at its root direction, the ghost edge (the imposed root tangent) along the scalp
/// normal.
#[test]
fn rest_start_has_no_elastic_force_and_is_clamped_along_the_scalp_normal() {
    for curl in ["wavy", "curly"] {
        let mut p = ELASTIC_ONLY.to_vec();
        p.push(("curl", curl));
        let (rest, sc) = default_head(&[p.clone(), vec![("start", "rest")]].concat());
        let (straight, _) = default_head(&[p, vec![("start", "straight")]].concat());
        let (fr, fs, bound) =
            (max_abs(&elastic_force(&rest)), max_abs(&elastic_force(&straight)), elastic_round_off(&sc));
        eprintln!("{curl}: largest elastic force at t = 0: rest {fr:.3e} N, straight {fs:.3e} N; round-off scale {bound:.2e} N");
        assert!(fs > 1e6 * bound, "{curl}: the straight start should be stressed ({fs:.3e} N)");
        assert!(
            fr <= bound,
            "{curl}: the rest start is not at rest: {fr:.3e} N against a round-off scale of {bound:.3e} N"
        );
        let dl = sc.length / sc.guides[0].elements as f64;
        for (g, u) in sc.guides.iter().zip(&sc.roots) {
            let x0 = &rest.y0[g.node(0)..g.node(0) + 3];
            let ghost = &rest.y0[g.ghost_node()..g.ghost_node() + 3];
            for r in 0..3 {
                assert!((x0[r] - sc.head.radius * u[r]).abs() <= 1e-15, "{curl}: root off the scalp: {x0:?} vs {u:?}");
                assert!(((x0[r] - ghost[r]) / dl - u[r]).abs() <= 1e-12, "{curl}: root tangent off the normal");
                assert!((g.root_tangent[r] - u[r]).abs() <= 1e-12);
            }
        }
    }
}

/// `start=straight`: every guide is the straight line from its root along the scalp normal, its
/// twists zero (and for `curl=straight` it is also the rest shape: no elastic force beyond
/// round-off).
#[test]
fn straight_start_lays_each_guide_along_the_scalp_normal() {
    let (m, sc) = default_head(&[ELASTIC_ONLY.to_vec(), vec![("start", "straight")]].concat());
    let dl = sc.length / sc.guides[0].elements as f64;
    for (g, u) in sc.guides.iter().zip(&sc.roots) {
        for j in 0..=g.elements {
            for r in 0..3 {
                let want = (sc.head.radius + j as f64 * dl) * u[r];
                assert!(
                    (m.y0[g.node(j) + r] - want).abs() <= 4.0 * f64::EPSILON * (sc.head.radius + sc.length),
                    "node {j}: {} vs {want}",
                    m.y0[g.node(j) + r]
                );
            }
        }
        assert!((0..g.elements).all(|j| m.y0[g.twist(j)] == 0.0));
    }
    let (f, bound) = (max_abs(&elastic_force(&m)), elastic_round_off(&sc));
    assert!(f <= bound, "straight guides with no curl are at rest: {f:.3e} N against {bound:.3e} N");
}

/// The largest tip speed of any guide over a run and the total energy at its start and end.
struct Tips<'a>(&'a HeadScene, f64);

impl Observer for Tips<'_> {
    fn observe(&mut self, _m: &Model, s: &State, _st: &StepStats) -> Result<()> {
        for g in &self.0.guides {
            let t = g.node(g.elements);
            self.1 = self.1.max((s.v[t].powi(2) + s.v[t + 1].powi(2) + s.v[t + 2].powi(2)).sqrt());
        }
        Ok(())
    }
}

/// What each start lays down (issue 17 item 3), and why wavy and curly heads take `combed`. The
/// default `start=rest` builds every guide's natural shape in its root frame: it stays outside
/// the head, but neighbouring helices (curly: 3.4 cm across, wavy: 8 cm, roots about 2.5 cm
/// apart) run through each other: at t = 0, of the default 100 guides, 693 (wavy) and 975
/// (curly) segment pairs of different guides are closer than the contact distance 2·wisp_radius,
/// the closest 8 and 13 µm apart: crossed guides, which contact cannot uncross. `combed` (draped,
/// then pulled apart) starts every curl with none; the default curl's rest shape is the
/// `straight` start (guides standing out along the normals, no overlap). The default head
/// (100 guides, 10 elements, the turn from 0.5 s), 1 s at h = 1/60 under semi-implicit Euler,
/// from each start: the initial overlaps, the energy and the largest tip speed (printed; the
/// head section of docs/hair.md quotes them). Every run must finish with a finite state, and the
/// model's own default must be the `rest` start.
#[test]
fn each_start_runs_the_default_head_and_curled_rest_starts_cross_each_other() {
    let integ = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    for curl in ["straight", "wavy", "curly"] {
        for start in ["combed", "rest", "straight"] {
            let (m, sc) = default_head(&[("curl", curl), ("start", start)]);
            let p = penetration::measure(&sc, &m.y0, 0.0, &mut penetration::grid_for(&sc));
            let mut tips = Tips(&sc, 0.0);
            let out = driver::run(&m, integ.as_ref(), &RunConfig::new(1.0 / 60.0, 60), &mut [&mut tips])
                .unwrap_or_else(|e| panic!("{curl} {start}: {e}"));
            assert!(out.state.is_finite(), "{curl} {start}");
            if start == "rest" {
                let o = [("curl".to_string(), curl.to_string())];
                let (default, _) = build_scene(&Params::resolve("head", &SPECS, &o).unwrap()).unwrap();
                assert_eq!(default.y0, m.y0, "curl={curl}: the default start is not `rest`");
            }
            let (e0, e1) = (m.total_energy(&m.y0, &m.v0), m.total_energy(&out.state.y, &out.state.v));
            eprintln!(
                "curl={curl} start={start}: at t = 0 {:.2e} m into the head, {} hair pairs closer than 2·wisp (closest {:.2e} m); energy {e0:.3e} → {e1:.3e} J, max tip speed {:.3} m/s",
                p.head, p.hair_pairs, p.hair_min_dist, tips.1
            );
            assert_eq!(p.head, 0.0, "{curl} {start}: {p:?}");
            if curl != "straight" && start == "rest" {
                assert!(
                    p.hair_pairs > 0 && p.hair_min_dist < 0.1 * sc.wisp_radius,
                    "the {curl} rest start no longer crosses guides ({p:?}): docs/hair.md's advice to comb is stale"
                );
            } else {
                assert_eq!(p.hair_pairs, 0, "{curl} {start}: {p:?}");
            }
        }
    }
}
