//! Baraff–Witkin constraints on the cloth through the `filtered-pcg` solver: pins through the
//! filter give the same step as pins by elimination with a direct solver, sliding particles
//! stay on their line, and direct solvers refuse sliding constraints with a typed error.

use pbm_testbed::assembly::Assembly;
use pbm_testbed::integrators::{self, NewtonSettings, State, Workspace};
use pbm_testbed::models;
use pbm_testbed::solvers::filtered_pcg::FilteredPcg;
use pbm_testbed::solvers::LinearSolver;
use pbm_testbed::{Model, PbmError};

fn build(params: &[(&str, &str)]) -> Model {
    let o: Vec<(String, String)> = params.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    models::build("cloth", &o).unwrap()
}

/// The symmetric positive definite configuration the semi-implicit step is meant for.
const SPD: [(&str, &str); 3] = [("n", "8"), ("definite", "true"), ("damping_jacobian", "bw")];

#[test]
fn pins_through_the_filter_give_the_eliminated_direct_step() {
    let h = 1.0 / 60.0;
    let pinned = build(&[SPD[0], SPD[1], SPD[2], ("pins", "two-corners")]);
    let free = build(&[SPD[0], SPD[1], SPD[2], ("pins", "none")]);
    // reference: one semi-implicit step from rest, pins eliminated, sparse Cholesky
    let si = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let mut ws = Workspace::new(&pinned, "sparse-cholesky").unwrap();
    let mut s = State::initial(&pinned);
    si.step(&pinned, &mut s, h, &mut ws).unwrap();
    // filtered: the same step's system (M − h·∂F/∂ẏ − h²·∂F/∂y)·Δv = h·F₀ (from rest) on the
    // model without pins, so the pinned rows and columns are full, pins only in the filter
    let n = free.ndof();
    let mut asm = Assembly::new(&free);
    asm.eval_jacobians(&free, &free.y0, &free.v0, 0.0);
    asm.eval_mass(&free, &free.y0);
    asm.assemble(1.0, h, h * h);
    let mut f = vec![0.0; n];
    free.force(&free.y0, &free.v0, 0.0, &mut f);
    let b: Vec<f64> = f.iter().map(|v| h * v).collect();
    let mut pcg = FilteredPcg::default();
    pcg.rel_tol = 1e-13;
    pcg.set_filter(&pinned.fixed, &[]).unwrap();
    pcg.analyze(&asm.system).unwrap();
    pcg.factor(&asm.system).unwrap();
    let mut dv = vec![0.0; n];
    let info = pcg.solve(&asm.system, &b, &mut dv).unwrap();
    assert!(info.iterations > 0);
    // the system is SPD with κ below ~1e5 here, and the filtered residual is at 1e-13 of ‖b‖:
    // the error in Δv is below ~1e-8 of ‖Δv‖∞ (Δv ≈ g·h ≈ 0.16 m/s)
    let scale = s.v.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let err = s.v.iter().zip(&dv).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
    assert!(scale > 0.1, "the step must move the cloth (Δv∞ = {scale})");
    assert!(err < 1e-8 * scale, "filtered vs eliminated: max |ΔΔv| = {err:e} (scale {scale})");
    for (i, &fx) in pinned.fixed.iter().enumerate() {
        if fx {
            assert_eq!(dv[i], 0.0, "pinned dof {i} moved");
        }
    }
}

#[test]
fn sliding_top_edge_stays_on_its_rod() {
    let h = 1.0 / 60.0;
    for scene in ["hang", "drape"] {
        // frictionless: friction's ∂F/∂ẏ is not symmetric, and CG needs a symmetric system
        let m = build(&[SPD[0], SPD[1], SPD[2], ("pins", "top-edge-sliding"), ("scene", scene), ("mu", "0")]);
        assert_eq!(m.sliding.len(), 6);
        // backward Euler's Newton stalls on the drape once the cloth buckles over the sphere
        // (tests/cloth_contact.rs measures why), so the drape runs the semi-implicit step only
        let names: &[&str] = if scene == "hang" { &["semi-implicit", "backward-euler"] } else { &["semi-implicit"] };
        for &name in names {
            let integ = integrators::by_name(name, NewtonSettings::default()).unwrap();
            let mut ws = Workspace::new(&m, "filtered-pcg").unwrap();
            let mut s = State::initial(&m);
            for _ in 0..40 {
                integ.step(&m, &mut s, h, &mut ws).unwrap_or_else(|e| panic!("{scene}/{name}: {e}"));
            }
            let mut moved_x: f64 = 0.0;
            for c in &m.sliding {
                let i = c.node;
                // y = y₀ + h·Σv with v·n = 0 every step up to the filtered CG's round-off:
                // the constrained velocity parts are set exactly (to z = 0) and only ever
                // updated by filtered directions, so they stay at exactly 0
                assert_eq!(s.y[i + 1], m.y0[i + 1], "{scene}/{name}: node {i} left its rod in y");
                assert_eq!(s.y[i + 2], m.y0[i + 2], "{scene}/{name}: node {i} left its rod in z");
                moved_x = moved_x.max((s.y[i] - m.y0[i]).abs());
            }
            // not vacuous: the rest of the cloth moved under gravity (hang: it stretches by
            // ρ·g·size²/(2·k_stretch) ≈ 1e-3 m at the bottom; drape: it falls freely) ...
            let moved_z = (0..m.ndof() / 3).map(|p| (s.y[3 * p + 2] - m.y0[3 * p + 2]).abs()).fold(0.0, f64::max);
            assert!(moved_z > 5e-4, "{scene}/{name}: the cloth did not move ({moved_z:e})");
            // ... and in the drape, the cloth pulls the rod's nodes along x
            if scene == "drape" {
                assert!(moved_x > 1e-4, "{scene}/{name}: no sliding along the rod ({moved_x:e})");
            }
        }
    }
}

#[test]
fn direct_solvers_refuse_sliding_constraints() {
    let m = build(&[SPD[0], SPD[1], SPD[2], ("pins", "top-edge-sliding")]);
    for solver in ["auto", "sparse-cholesky", "cg", "sparse-lu"] {
        match Workspace::new(&m, solver) {
            Err(PbmError::InvalidSetting { what, .. }) => assert!(what.contains("sliding"), "{what}"),
            Err(e) => panic!("{solver}: unexpected error {e}"),
            Ok(_) => panic!("{solver}: accepted sliding constraints it cannot honour"),
        }
    }
}

#[test]
fn the_first_order_system_refuses_sliding_constraints() {
    // it solves its own 2n×2n system with LU, which cannot filter sliding particles
    let m = build(&[SPD[0], SPD[1], SPD[2], ("pins", "top-edge-sliding")]);
    let integ = integrators::by_name("semi-implicit-first-order", NewtonSettings::default()).unwrap();
    let mut ws = Workspace::new(&m, "filtered-pcg").unwrap();
    let err = integ.prepare(&m, &mut ws).err();
    assert!(matches!(err, Some(PbmError::InvalidSetting { .. })), "{err:?}");
}
