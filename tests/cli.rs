//! The `pbm` command line as a contract: the commands, flags, files and JSON fields that later
//! work and outside checks script.

use std::path::PathBuf;
use std::process::{Command, Output};

fn pbm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pbm")).args(args).output().expect("pbm runs")
}

fn json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON object")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbm-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A bad invocation fails with one clear line on stderr and no panic.
fn assert_clear_error(args: &[&str], mention: &str) {
    assert_clear_error_mentioning_all(args, &[mention]);
}

/// [`assert_clear_error`] with every one of `mentions` in the line (one run).
fn assert_clear_error_mentioning_all(args: &[&str], mentions: &[&str]) {
    let out = pbm(args);
    assert!(!out.status.success(), "{args:?} should fail");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: not one line: {err}");
    for mention in mentions {
        assert!(err.contains(mention), "{args:?}: '{err}' does not mention '{mention}'");
    }
}

#[test]
fn list_names_every_model_with_parameters_integrator_and_solver() {
    let out = pbm(&["list"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for word in ["oscillator", "chain", "cube", "k_contact", "explicit-euler", "symplectic-euler", "backward-euler", "semi-implicit", "implicit-midpoint", "bdf2", "sparse-cholesky", "cg"] {
        assert!(text.contains(word), "pbm list lacks {word}");
    }
    let v = json(&pbm(&["list", "--json"]));
    let chain = v["models"].as_array().unwrap().iter().find(|m| m["name"] == "chain").unwrap();
    let defaults: Vec<(String, String)> = chain["params"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["name"].as_str().unwrap().to_string(), p["default"].as_str().unwrap().to_string()))
        .collect();
    for (k, d) in [("n", "10"), ("m", "0.1"), ("k", "100"), ("L", "0.1"), ("c", "0"), ("g", "9.81")] {
        assert!(defaults.contains(&(k.to_string(), d.to_string())), "chain default {k}={d}");
    }
}

#[test]
fn simulate_writes_energy_csv_and_summary_json() {
    let dir = temp_dir("simulate").join("nested");
    let out = pbm(&[
        "simulate", "--model", "chain", "--param", "n=5", "--param", "c=0.1", "--integrator", "backward-euler", "--h", "0.01",
        "--steps", "20", "--out", dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(dir.join("energy.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "t,kinetic,potential,total");
    assert_eq!(lines.len(), 1 + 21, "one row per step including t = 0");
    assert!(lines[1].starts_with("0,"));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    for key in ["model", "integrator", "solver", "h", "steps", "t_end", "x_end", "v_end", "energy0", "energy_end", "newton_iterations", "wall_s"] {
        assert!(!s[key].is_null(), "summary.json lacks {key}");
    }
    assert_eq!(s["x_end"].as_array().unwrap().len(), 15);
    assert!((s["t_end"].as_f64().unwrap() - 0.2).abs() < 1e-12);
    assert!(s["newton_iterations"].as_u64().unwrap() >= 20);
}

#[test]
fn stability_prints_measured_and_predicted_limits() {
    let v = json(&pbm(&["stability", "--model", "oscillator", "--param", "c=4", "--integrator", "explicit-euler", "--json"]));
    let (h, p) = (v["h_max"].as_f64().unwrap(), v["predicted_h_max"].as_f64().unwrap());
    assert!((p - 0.04).abs() < 1e-6, "predicted {p}: closed form c/k = 0.04");
    assert!((h / p - 1.0).abs() < 0.03, "measured {h}");
    let v = json(&pbm(&["stability", "--model", "oscillator", "--integrator", "backward-euler", "--t-end", "5", "--growth", "3", "--json"]));
    assert!(v["predicted_h_max"].is_null());
}

#[test]
fn check_jacobian_passes_on_the_chain_and_reports_per_force() {
    let v = json(&pbm(&["check-jacobian", "--model", "chain", "--param", "c=0.2", "--samples", "4", "--json"]));
    assert_eq!(v["pass"], true);
    assert!(v["forces"].as_array().unwrap().len() >= 2);
}

/// The default head and the definite cloth have Jacobians that are inexact by design (definite
/// clamps, viscous friction, Gauss–Newton bending): `check-jacobian` names each of them per
/// force, with the reason and the checks of its own definition, and passes; their default sizes
/// exceed the dense limit, so it checks their small counts and says so.
#[test]
fn check_jacobian_passes_on_inexact_jacobians_by_design_and_names_each_in_notes() {
    let cases: [(&[&str], &[&str]); 2] = [
        (&["--model", "head"], &["rod stretch", "rod bending and twist", "head contact", "strand contact"]),
        (&["--model", "cloth", "--param", "definite=true"], &["cloth stretch", "cloth shear", "cloth bend"]),
    ];
    for (args, inexact) in cases {
        let out = pbm(&[&["check-jacobian"], args].concat());
        let v = json(&out); // exit status 0, else this fails with its stderr
        assert_eq!(v["pass"], true, "{args:?}");
        let notes: Vec<&str> = v["notes"].as_array().unwrap().iter().map(|n| n.as_str().unwrap()).collect();
        assert!(notes[0].contains("max_dofs"), "{args:?}: {notes:?}");
        for name in inexact {
            assert!(notes.iter().any(|n| n.starts_with(name) && n.contains("deliberately inexact") && n.ends_with("pass")), "{args:?}: no note on {name}: {notes:#?}");
            let force = v["forces"].as_array().unwrap().iter().find(|f| f["name"] == *name).expect("the force is reported");
            let checks = force["inexact"].as_array().unwrap();
            assert!(!checks.is_empty(), "{name}");
            for c in checks {
                assert!(!c["reason"].as_str().unwrap().is_empty() && c["pass"] == true, "{name}: {c}");
                assert!(c["checks"].as_array().unwrap().iter().any(|x| x == "finite differences where exact"), "{name}: {c}");
            }
        }
    }
    // the exact modes: no inexact Jacobian, every entry compared with finite differences
    let v = json(&pbm(&["check-jacobian", "--model", "cloth", "--param", "n=4", "--samples", "2", "--json"]));
    assert_eq!(v["pass"], true);
    assert!(v["forces"].as_array().unwrap().iter().all(|f| f["inexact"].as_array().unwrap().is_empty()));
    assert!(v["notes"].as_array().unwrap().is_empty(), "{}", v["notes"]);
}

/// `auto` picks Cholesky for symmetric Jacobians and LU otherwise; each force declares its
/// symmetry (the default is `false`), and these are the choices from before that default changed.
#[test]
fn the_automatic_solver_choice_is_what_it_was_before_forces_declared_symmetry() {
    let cases: [(&[&str], &str); 8] = [
        (&["--model", "chain"], "block-tridiagonal"),
        (&["--model", "chain", "--param", "c=0.3"], "sparse-lu"),
        (&["--model", "cube", "--param", "c=0", "--param", "mu=0"], "sparse-cholesky"),
        (&["--model", "cloth", "--param", "n=8", "--param", "definite=true", "--param", "damping_jacobian=bw"], "banded-cholesky"),
        (&["--model", "cloth", "--param", "n=8", "--param", "definite=true"], "sparse-lu"),
        (&["--model", "strand"], "sparse-cholesky"),
        (&["--model", "strand", "--param", "kind=super-helix"], "block-lu"),
        (&["--model", "head", "--param", "guides=4", "--param", "elements=4"], "banded-cholesky"),
    ];
    for (k, (args, solver)) in cases.iter().enumerate() {
        let dir = temp_dir(&format!("auto-{k}"));
        let run = [&["simulate"], *args, &["--integrator", "semi-implicit", "--h", "0.001", "--steps", "1", "--solver", "auto", "--out", dir.to_str().unwrap()]].concat();
        let out = pbm(&run);
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
        assert_eq!(s["solver"], *solver, "{args:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn static_finds_the_hanging_chain() {
    let v = json(&pbm(&["static", "--model", "chain", "--param", "n=4", "--json"]));
    let x: Vec<f64> = v["x"].as_array().unwrap().iter().map(|a| a.as_f64().unwrap()).collect();
    let expect = pbm_testbed::models::chain::hanging_positions(4, 0.1, 100.0, 0.1, 9.81);
    for (a, b) in x.iter().zip(&expect) {
        assert!((a - b).abs() < 1e-8, "{x:?} vs {expect:?}");
    }
    assert!(v["residual"].as_f64().unwrap() < 1e-8);
}

#[test]
fn bad_input_exits_nonzero_with_one_clear_line() {
    let d = temp_dir("bad");
    let o = d.to_str().unwrap();
    assert_clear_error(&["simulate", "--model", "nope", "--integrator", "bdf2", "--h", "0.01", "--steps", "1", "--out", o], "unknown model 'nope'");
    assert_clear_error(&["simulate", "--model", "chain", "--integrator", "rk77", "--h", "0.01", "--steps", "1", "--out", o], "unknown integrator");
    assert_clear_error(&["simulate", "--model", "chain", "--param", "q=1", "--integrator", "bdf2", "--h", "0.01", "--steps", "1", "--out", o], "no parameter 'q'");
    assert_clear_error(&["simulate", "--model", "chain", "--param", "k=inf", "--integrator", "bdf2", "--h", "0.01", "--steps", "1", "--out", o], "finite");
    assert_clear_error(&["simulate", "--model", "chain", "--integrator", "bdf2", "--h", "0", "--steps", "1", "--out", o], "h must be positive");
    assert_clear_error(&["simulate", "--model", "chain", "--integrator", "bdf2", "--h", "NaN", "--steps", "1", "--out", o], "h must be positive");
    assert_clear_error(&["simulate", "--model", "chain", "--integrator", "bdf2", "--h", "0.01", "--steps", "1", "--solver", "magic", "--out", o], "unknown solver");
    assert_clear_error(&["simulate", "--model", "chain", "--integrator", "bdf2", "--h", "0.01", "--steps", "1", "--newton-merit", "armijo", "--out", o], "unknown Newton merit 'armijo'");
    // a solver whose pattern the model does not have says which ones fit
    assert_clear_error(
        &["simulate", "--model", "cube", "--integrator", "semi-implicit", "--h", "0.01", "--steps", "1", "--solver", "block-tridiagonal", "--out", o],
        "pass --solver auto",
    );
    // a lower-triangle solver on a model whose Jacobians are not symmetric (the cube's friction
    // and damped springs) would solve another system: refused, with the solvers that fit
    assert_clear_error(
        &["simulate", "--model", "cube", "--integrator", "semi-implicit", "--h", "0.01", "--steps", "1", "--solver", "sparse-cholesky", "--out", o],
        "sparse-lu, dense-lu, block-lu, cg or auto",
    );
    // a Newton failure: no files are written
    assert_clear_error(
        &["simulate", "--model", "chain", "--param", "k=100000", "--integrator", "backward-euler", "--h", "0.05", "--steps", "5", "--newton-max-iterations", "2", "--out", o],
        "Newton did not converge",
    );
    assert!(!d.join("energy.csv").exists() && !d.join("summary.json").exists());
    // on the head (30 guides, default Jacobians: fails at the first step) the line says what to change
    assert_clear_error_mentioning_all(
        &["simulate", "--model", "head", "--param", "guides=30", "--integrator", "backward-euler", "--h", "0.016667", "--steps", "2", "--out", o],
        &["Newton did not converge at t = 0.016667: 25 iterations", "--param rod_hessian=exact --param friction_jacobian=exact, and beyond 30 straight guides --adaptive"],
    );
    // implicit midpoint on the head (fails at step 7 of 12 straight guides): the line says to switch
    assert_clear_error(
        &["simulate", "--model", "head", "--param", "guides=12", "--integrator", "implicit-midpoint", "--h", "0.016667", "--steps", "10", "--out", o],
        "implicit midpoint cannot run the guides' stiff rods at h = 1/60",
    );
    // explicit Euler far beyond its limit: a non-finite state is reported, not written
    assert_clear_error(&["simulate", "--model", "chain", "--param", "k=10000", "--integrator", "explicit-euler", "--h", "0.05", "--steps", "2000", "--out", o], "non-finite");
    assert!(!d.join("energy.csv").exists());
}

#[test]
fn simulate_on_the_head_reports_the_post_step_impacts() {
    let dir = temp_dir("head-impacts");
    let d = dir.to_str().unwrap();
    let args = ["simulate", "--model", "head", "--param", "guides=60", "--param", "curl=curly", "--integrator", "semi-implicit", "--h", "0.016667", "--steps", "10", "--out", d];
    let out = pbm(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let impacts = &v["model_counters"]["impacts"];
    // curly guides snapping at h = 1/60 collide within the first steps (tests/head.rs)
    assert!(impacts["impulses"].as_u64().unwrap() > 0, "{impacts}");
    assert_eq!(impacts["unresolved"].as_u64(), Some(0), "{impacts}");
}

#[test]
fn simulate_writes_obj_frames_of_the_cloth() {
    let dir = temp_dir("obj");
    let d = dir.to_str().unwrap();
    let out = pbm(&["simulate", "--model", "cloth", "--param", "n=5", "--integrator", "semi-implicit", "--h", "0.01", "--steps", "6", "--obj-every", "3", "--out", d]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // frames at steps 0, 3, 6
    for k in 0..3 {
        let text = std::fs::read_to_string(dir.join(format!("frames/frame_{k:05}.obj"))).unwrap();
        assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 25);
        assert_eq!(text.lines().filter(|l| l.starts_with("f ")).count(), 32);
    }
    assert!(!dir.join("frames/frame_00003.obj").exists());
    assert_clear_error(&["simulate", "--model", "cloth", "--integrator", "semi-implicit", "--h", "0.01", "--steps", "1", "--obj-every", "0", "--out", d], "--obj-every");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn simulate_adaptive_reports_its_rejections() {
    // backward Euler's Newton stalls on the drape at h = 1/60 once the cloth reaches the sphere
    // (t ≈ 0.13 s); --adaptive halves those steps and the run completes
    let dir = temp_dir("adaptive");
    let d = dir.to_str().unwrap();
    let base = ["simulate", "--model", "cloth", "--param", "n=12", "--param", "scene=drape", "--param", "mu=0", "--integrator", "backward-euler", "--h", "0.016666666666666666", "--steps", "12", "--out", d];
    let out = pbm(&base);
    assert!(!out.status.success(), "the plain run was expected to fail");
    let mut args = base.to_vec();
    args.push("--adaptive");
    let out = pbm(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert!(s["adaptive"]["rejected_steps"].as_u64().unwrap() > 0, "{}", s["adaptive"]);
    assert!(s["adaptive"]["min_h"].as_f64().unwrap() < 0.0166);
    assert!((s["t_end"].as_f64().unwrap() - 0.2).abs() < 1e-12);
    let _ = std::fs::remove_dir_all(&dir);
}
