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
    for word in [
        "oscillator",
        "chain",
        "cube",
        "k_contact",
        "explicit-euler",
        "symplectic-euler",
        "backward-euler",
        "semi-implicit",
        "implicit-midpoint",
        "bdf2",
        "sparse-cholesky",
        "cg",
    ] {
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
        "simulate",
        "--model",
        "chain",
        "--param",
        "n=5",
        "--param",
        "c=0.1",
        "--integrator",
        "backward-euler",
        "--h",
        "0.01",
        "--steps",
        "20",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(dir.join("energy.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "t,kinetic,potential,total");
    assert_eq!(lines.len(), 1 + 21, "one row per step including t = 0");
    assert!(lines[1].starts_with("0,"));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    for key in [
        "model",
        "integrator",
        "solver",
        "h",
        "steps",
        "t_end",
        "x_end",
        "v_end",
        "energy0",
        "energy_end",
        "newton_iterations",
        "wall_s",
    ] {
        assert!(!s[key].is_null(), "summary.json lacks {key}");
    }
    assert_eq!(s["x_end"].as_array().unwrap().len(), 15);
    assert!((s["t_end"].as_f64().unwrap() - 0.2).abs() < 1e-12);
    assert!(s["newton_iterations"].as_u64().unwrap() >= 20);
}

#[test]
fn stability_prints_measured_and_predicted_limits() {
    let v = json(&pbm(&[
        "stability",
        "--model",
        "oscillator",
        "--param",
        "c=4",
        "--integrator",
        "explicit-euler",
        "--json",
    ]));
    let (h, p) = (v["h_max"].as_f64().unwrap(), v["predicted_h_max"].as_f64().unwrap());
    assert!((p - 0.04).abs() < 1e-6, "predicted {p}: closed form c/k = 0.04");
    assert!((h / p - 1.0).abs() < 0.03, "measured {h}");
    let v = json(&pbm(&[
        "stability",
        "--model",
        "oscillator",
        "--integrator",
        "backward-euler",
        "--t-end",
        "5",
        "--growth",
        "3",
        "--json",
    ]));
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
        let out = pbm(&[&["check-jacobian", "--json"], args].concat());
        let v = json(&out); // exit status 0, else this fails with its stderr
        assert_eq!(v["pass"], true, "{args:?}");
        let notes: Vec<&str> = v["notes"].as_array().unwrap().iter().map(|n| n.as_str().unwrap()).collect();
        assert!(notes[0].contains("max_dofs"), "{args:?}: {notes:?}");
        for name in inexact {
            assert!(
                notes.iter().any(|n| n.starts_with(name) && n.contains("deliberately inexact") && n.ends_with("pass")),
                "{args:?}: no note on {name}: {notes:#?}"
            );
            let force =
                v["forces"].as_array().unwrap().iter().find(|f| f["name"] == *name).expect("the force is reported");
            let checks = force["inexact"].as_array().unwrap();
            assert!(!checks.is_empty(), "{name}");
            for c in checks {
                assert!(!c["reason"].as_str().unwrap().is_empty() && c["pass"] == true, "{name}: {c}");
                assert!(
                    c["checks"].as_array().unwrap().iter().any(|x| x == "finite differences where exact"),
                    "{name}: {c}"
                );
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
        // (damping along the springs: not symmetric, and since issue 19 the block-tridiagonal LU)
        (&["--model", "chain", "--param", "c=0.3"], "block-tridiagonal-lu"),
        (&["--model", "cube", "--param", "c=0", "--param", "mu=0"], "sparse-cholesky"),
        (
            &["--model", "cloth", "--param", "n=8", "--param", "definite=true", "--param", "damping_jacobian=bw"],
            "banded-cholesky",
        ),
        (&["--model", "cloth", "--param", "n=8", "--param", "definite=true"], "sparse-lu"),
        (&["--model", "strand"], "sparse-cholesky"),
        (&["--model", "strand", "--param", "kind=super-helix"], "block-lu"),
        (&["--model", "head", "--param", "guides=4", "--param", "elements=4"], "banded-cholesky"),
    ];
    for (k, (args, solver)) in cases.iter().enumerate() {
        let dir = temp_dir(&format!("auto-{k}"));
        let run = [
            &["simulate"],
            *args,
            &[
                "--integrator",
                "semi-implicit",
                "--h",
                "0.001",
                "--steps",
                "1",
                "--solver",
                "auto",
                "--out",
                dir.to_str().unwrap(),
            ],
        ]
        .concat();
        let out = pbm(&run);
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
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
    assert_clear_error(
        &["simulate", "--model", "nope", "--integrator", "bdf2", "--h", "0.01", "--steps", "1", "--out", o],
        "unknown model 'nope'",
    );
    assert_clear_error(
        &["simulate", "--model", "chain", "--integrator", "rk77", "--h", "0.01", "--steps", "1", "--out", o],
        "unknown integrator",
    );
    assert_clear_error(
        &[
            "simulate",
            "--model",
            "chain",
            "--param",
            "q=1",
            "--integrator",
            "bdf2",
            "--h",
            "0.01",
            "--steps",
            "1",
            "--out",
            o,
        ],
        "no parameter 'q'",
    );
    assert_clear_error(
        &[
            "simulate",
            "--model",
            "chain",
            "--param",
            "k=inf",
            "--integrator",
            "bdf2",
            "--h",
            "0.01",
            "--steps",
            "1",
            "--out",
            o,
        ],
        "finite",
    );
    assert_clear_error(
        &["simulate", "--model", "chain", "--integrator", "bdf2", "--h", "0", "--steps", "1", "--out", o],
        "h must be positive",
    );
    assert_clear_error(
        &["simulate", "--model", "chain", "--integrator", "bdf2", "--h", "NaN", "--steps", "1", "--out", o],
        "h must be positive",
    );
    // negative values reach the range checks (not clap's "unexpected argument '-1'")
    assert_clear_error(
        &["simulate", "--model", "chain", "--integrator", "bdf2", "--h", "-1", "--steps", "1", "--out", o],
        "h must be positive",
    );
    assert_clear_error(
        &["simulate", "--model", "chain", "--integrator", "bdf2", "--h", "-0.01", "--steps", "1", "--out", o],
        "h must be positive",
    );
    assert_clear_error(
        &["simulate", "--model", "chain", "--integrator", "bdf2", "--h", "0.01", "--steps", "-3", "--out", o],
        "--steps",
    );
    // clap's own errors are one line too
    assert_clear_error(&["simulate", "--model", "chain", "--integrator", "bdf2", "--h", "0.01", "--out", o], "--steps");
    assert_clear_error(
        &[
            "simulate",
            "--model",
            "chain",
            "--integrator",
            "bdf2",
            "--h",
            "0.01",
            "--steps",
            "1",
            "--solver",
            "magic",
            "--out",
            o,
        ],
        "unknown solver",
    );
    assert_clear_error(
        &[
            "simulate",
            "--model",
            "chain",
            "--integrator",
            "bdf2",
            "--h",
            "0.01",
            "--steps",
            "1",
            "--newton-merit",
            "armijo",
            "--out",
            o,
        ],
        "unknown Newton merit 'armijo'",
    );
    // a solver whose pattern the model does not have says which ones fit
    assert_clear_error(
        &[
            "simulate",
            "--model",
            "cube",
            "--integrator",
            "semi-implicit",
            "--h",
            "0.01",
            "--steps",
            "1",
            "--solver",
            "block-tridiagonal",
            "--out",
            o,
        ],
        "pass --solver auto",
    );
    // a lower-triangle solver on a model whose Jacobians are not symmetric (the cube's friction
    // and damped springs) would solve another system: refused, with the solvers that fit
    assert_clear_error(
        &[
            "simulate",
            "--model",
            "cube",
            "--integrator",
            "semi-implicit",
            "--h",
            "0.01",
            "--steps",
            "1",
            "--solver",
            "sparse-cholesky",
            "--out",
            o,
        ],
        "pass --solver auto, sparse-lu or dense-lu",
    );
    // every solver the refusals suggest runs the cube; none they name is refused
    for refused in ["sparse-cholesky", "block-tridiagonal", "banded-cholesky"] {
        let out = pbm(&[
            "simulate",
            "--model",
            "cube",
            "--integrator",
            "semi-implicit",
            "--h",
            "0.01",
            "--steps",
            "1",
            "--solver",
            refused,
            "--out",
            o,
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("cholesky,") && !err.contains("cholesky or") && !err.contains(" cg"), "{refused}: {err}");
    }
    for fits in ["auto", "sparse-lu", "dense-lu"] {
        let dd = temp_dir(&format!("cube-{fits}"));
        let out = pbm(&[
            "simulate",
            "--model",
            "cube",
            "--param",
            "n=3",
            "--integrator",
            "semi-implicit",
            "--h",
            "0.01",
            "--steps",
            "2",
            "--solver",
            fits,
            "--out",
            dd.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{fits}: {}", String::from_utf8_lossy(&out.stderr));
        let _ = std::fs::remove_dir_all(&dd);
    }
    // a Newton failure: no files are written
    assert_clear_error(
        &[
            "simulate",
            "--model",
            "chain",
            "--param",
            "k=100000",
            "--integrator",
            "backward-euler",
            "--h",
            "0.05",
            "--steps",
            "5",
            "--newton-max-iterations",
            "2",
            "--out",
            o,
        ],
        "Newton did not converge",
    );
    assert!(!d.join("energy.csv").exists() && !d.join("summary.json").exists());
    // on the combed head (30 guides, default Jacobians: fails at the first step) the line says
    // what to change
    assert_clear_error_mentioning_all(
        &[
            "simulate",
            "--model",
            "head",
            "--param",
            "guides=30",
            "--param",
            "start=combed",
            "--integrator",
            "backward-euler",
            "--h",
            "0.016667",
            "--steps",
            "2",
            "--out",
            o,
        ],
        &[
            "Newton did not converge at t = 0.016667: 25 iterations",
            "--param rod_hessian=exact --param friction_jacobian=exact, and beyond 30 straight guides --adaptive",
        ],
    );
    // implicit midpoint on the combed head (fails at step 5 of 12 guides): the line says to switch
    assert_clear_error(
        &[
            "simulate",
            "--model",
            "head",
            "--param",
            "guides=12",
            "--param",
            "start=combed",
            "--integrator",
            "implicit-midpoint",
            "--h",
            "0.016667",
            "--steps",
            "10",
            "--out",
            o,
        ],
        "implicit midpoint cannot run the guides' stiff rods at h = 1/60",
    );
    // explicit Euler far beyond its limit: the blow-up is caught (growth past 1e6) and nothing written
    assert_clear_error_mentioning_all(
        &[
            "simulate",
            "--model",
            "chain",
            "--param",
            "k=10000",
            "--integrator",
            "explicit-euler",
            "--h",
            "0.05",
            "--steps",
            "2000",
            "--out",
            o,
        ],
        &["blew up at step", "t = "],
    );
    assert!(!d.exists());
}

#[test]
fn simulate_on_the_head_reports_the_post_step_impacts() {
    let dir = temp_dir("head-impacts");
    let d = dir.to_str().unwrap();
    let args = [
        "simulate",
        "--model",
        "head",
        "--param",
        "guides=60",
        "--param",
        "curl=curly",
        "--integrator",
        "semi-implicit",
        "--h",
        "0.016667",
        "--steps",
        "10",
        "--out",
        d,
    ];
    let out = pbm(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let impacts = &v["model_counters"]["impacts"];
    // curly guides snapping at h = 1/60 collide within the first steps (tests/head.rs)
    assert!(impacts["impulses"].as_u64().unwrap() > 0, "{impacts}");
    assert_eq!(impacts["unresolved"].as_u64(), Some(0), "{impacts}");
}

#[test]
fn simulate_writes_obj_frames_of_the_cloth() {
    let dir = temp_dir("obj");
    let d = dir.to_str().unwrap();
    let out = pbm(&[
        "simulate",
        "--model",
        "cloth",
        "--param",
        "n=5",
        "--integrator",
        "semi-implicit",
        "--h",
        "0.01",
        "--steps",
        "6",
        "--obj-every",
        "3",
        "--out",
        d,
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // frames at steps 0, 3, 6
    for k in 0..3 {
        let text = std::fs::read_to_string(dir.join(format!("frames/frame_{k:05}.obj"))).unwrap();
        assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 25);
        assert_eq!(text.lines().filter(|l| l.starts_with("f ")).count(), 32);
    }
    assert!(!dir.join("frames/frame_00003.obj").exists());
    assert_clear_error(
        &[
            "simulate",
            "--model",
            "cloth",
            "--integrator",
            "semi-implicit",
            "--h",
            "0.01",
            "--steps",
            "1",
            "--obj-every",
            "0",
            "--out",
            d,
        ],
        "--obj-every",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn simulate_adaptive_reports_its_rejections() {
    // backward Euler's Newton stalls on the drape at h = 1/60 once the cloth reaches the sphere
    // (t ≈ 0.13 s); --adaptive halves those steps and the run completes
    let dir = temp_dir("adaptive");
    let d = dir.to_str().unwrap();
    let base = [
        "simulate",
        "--model",
        "cloth",
        "--param",
        "n=12",
        "--param",
        "scene=drape",
        "--param",
        "mu=0",
        "--integrator",
        "backward-euler",
        "--h",
        "0.016666666666666666",
        "--steps",
        "12",
        "--out",
        d,
    ];
    let out = pbm(&base);
    assert!(!out.status.success(), "the plain run was expected to fail");
    let mut args = base.to_vec();
    args.push("--adaptive");
    let out = pbm(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert!(s["adaptive"]["rejected_steps"].as_u64().unwrap() > 0, "{}", s["adaptive"]);
    assert!(s["adaptive"]["min_h"].as_f64().unwrap() < 0.0166);
    assert!((s["t_end"].as_f64().unwrap() - 0.2).abs() < 1e-12);
    let _ = std::fs::remove_dir_all(&dir);
}

fn sim(args: &[&str], out: &std::path::Path, extra: &[&str]) -> Output {
    let mut a: Vec<&str> = args.to_vec();
    a.extend_from_slice(&["--out", out.to_str().unwrap()]);
    a.extend_from_slice(extra);
    pbm(&a)
}

const CHAIN5: [&str; 10] = [
    "simulate",
    "--model",
    "chain",
    "--param",
    "n=5",
    "--integrator",
    "backward-euler",
    "--h",
    "0.01",
    "--obj-every=5",
];

fn no_partial_folders(parent: &std::path::Path) -> bool {
    std::fs::read_dir(parent)
        .map_or(true, |d| d.filter_map(|e| e.ok()).all(|e| !e.file_name().to_string_lossy().contains("pbm-partial")))
}

#[test]
fn out_is_checked_before_the_first_step() {
    let dir = temp_dir("out-check");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("a-file");
    std::fs::write(&file, "keep").unwrap();
    // a 64² cloth for 10⁶ steps would run for hours: the refusal comes at once
    let big = [
        "simulate",
        "--model",
        "cloth",
        "--param",
        "n=64",
        "--integrator",
        "backward-euler",
        "--h",
        "0.01",
        "--steps",
        "1000000",
    ];
    for out in [file.clone(), file.join("below"), PathBuf::from("/proc/pbm-cannot-be-here")] {
        let start = std::time::Instant::now();
        let o = sim(&big, &out, &[]);
        assert!(!o.status.success());
        assert!(start.elapsed().as_secs_f64() < 1.0, "{out:?} refused after {:?}", start.elapsed());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep");
    // an earlier run's folder is refused without --force, replaced whole with it
    let out = dir.join("run");
    assert!(sim(&CHAIN5, &out, &["--steps", "10"]).status.success());
    assert_eq!(std::fs::read_dir(out.join("frames")).unwrap().count(), 3);
    let o = sim(&CHAIN5, &out, &["--steps", "3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    let o = sim(&CHAIN5, &out, &["--steps", "3", "--force"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_dir(out.join("frames")).unwrap().count(), 1, "no frame of the 10-step run is left");
    assert_eq!(std::fs::read_to_string(out.join("energy.csv")).unwrap().lines().count(), 1 + 4);
    assert!(no_partial_folders(&dir));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_io_failure_at_any_write_leaves_out_as_it_was() {
    let dir = temp_dir("inject");
    let out = dir.join("run");
    assert!(sim(&CHAIN5, &out, &["--steps", "10"]).status.success());
    let before = std::fs::read_to_string(out.join("energy.csv")).unwrap();
    for target in ["energy.csv", "frames/frame_00000.obj", "frames/frame_00002.obj", "summary.json", "commit"] {
        let mut a: Vec<&str> = CHAIN5.to_vec();
        a.extend_from_slice(&["--steps", "10", "--param", "c=0.5", "--force", "--out", out.to_str().unwrap()]);
        let o = Command::new(env!("CARGO_BIN_EXE_pbm")).args(&a).env("PBM_INJECT_IO_FAILURE", target).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{target}: {}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(String::from_utf8_lossy(&o.stderr).trim_end().lines().count(), 1);
        assert_eq!(std::fs::read_to_string(out.join("energy.csv")).unwrap(), before, "{target}");
        assert_eq!(std::fs::read_dir(out.join("frames")).unwrap().count(), 3, "{target}");
        assert!(no_partial_folders(&dir), "{target}: a temporary folder is left");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[cfg(unix)]
#[test]
fn an_interrupted_run_leaves_out_untouched_and_no_temporary_folder() {
    let dir = temp_dir("interrupt");
    std::fs::create_dir_all(&dir).unwrap();
    for (signal, wait_ms) in [("-INT", 300u64), ("-TERM", 800)] {
        let out = dir.join("run");
        let child = Command::new(env!("CARGO_BIN_EXE_pbm"))
            .args([
                "simulate",
                "--model",
                "chain",
                "--param",
                "n=20",
                "--integrator",
                "backward-euler",
                "--h",
                "0.001",
                "--steps",
                "100000000",
                "--obj-every",
                "1000",
                "--out",
            ])
            .arg(&out)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // wait until it has started writing into its temporary folder
        let start = std::time::Instant::now();
        while no_partial_folders(&dir) && start.elapsed().as_secs() < 20 {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        std::thread::sleep(std::time::Duration::from_millis(wait_ms));
        assert!(!no_partial_folders(&dir), "the run never started writing");
        let st = Command::new("kill").args([signal, &child.id().to_string()]).status().unwrap();
        assert!(st.success());
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(130), "{signal}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stderr).contains("interrupted at step"));
        assert!(!out.exists(), "{signal}: --out was created");
        assert!(no_partial_folders(&dir), "{signal}: a temporary folder is left");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_blow_up_exits_3_and_writes_nothing_unless_kept() {
    // the undamped oscillator (m = 1, k = 100, x₀ = 1) under explicit Euler: E_n = E₀·(1 + h²ω²)ⁿ
    // = 50·2ⁿ J at h = 0.1; scale S = K₀ + U₀ + ‖F₀‖·ℓ = 0 + 50 + 100·1 = 150 J, so the growth
    // (E_n − E₀)/S first exceeds 10⁶ at 2ⁿ > 3·10⁶ + 1: step n = 22 of the 10⁶ asked
    let dir = temp_dir("blowup");
    let out = dir.join("run");
    let args =
        ["simulate", "--model", "oscillator", "--integrator", "explicit-euler", "--h", "0.1", "--steps", "1000000"];
    let o = sim(&args, &out, &[]);
    assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1);
    assert!(err.contains("blew up at step") && err.contains("t = "), "{err}");
    assert!(!out.exists());
    let o = sim(&args, &out, &["--keep-partial"]);
    assert_eq!(o.status.code(), Some(3));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "blew_up");
    let steps = s["steps_completed"].as_u64().unwrap();
    assert_eq!(steps, 22);
    let rows = std::fs::read_to_string(out.join("energy.csv")).unwrap().lines().count();
    assert_eq!(rows as u64, 1 + 1 + steps, "header, t = 0 and every step up to the one that stopped");
    assert!(s["energy_growth"].as_f64().unwrap() > 1e6);
    // a Newton failure kept
    let out2 = dir.join("newton");
    let o = sim(
        &[
            "simulate",
            "--model",
            "chain",
            "--param",
            "k=100000",
            "--integrator",
            "backward-euler",
            "--h",
            "0.05",
            "--steps",
            "5",
            "--newton-max-iterations",
            "2",
            "--keep-partial",
        ],
        &out2,
        &[],
    );
    assert_eq!(o.status.code(), Some(2));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "newton_failed");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_successful_run_says_ok_and_records_its_settings() {
    let dir = temp_dir("ok");
    let out = dir.join("run");
    let o = sim(&CHAIN5, &out, &["--steps", "10", "--newton-rel-tol", "1e-8"]);
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.starts_with("wrote ") && err.contains("10 steps in") && err.contains(" J"), "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "ok");
    assert_eq!(s["newton"]["rel_tol"], 1e-8);
    assert_eq!(s["flags"]["obj_every"], 5);
    assert_eq!(s["flags"]["max_energy_growth"], 1e6);
    assert_eq!(s["flags"]["adaptive"], false);
    assert_eq!(s["version"], env!("CARGO_PKG_VERSION"));
    // built from a checkout: the commit is recorded (7+ hex digits)
    if std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(".git").exists() {
        assert!(
            s["git_commit"].as_str().is_some_and(|c| c.len() >= 7 && c.chars().all(|x| x.is_ascii_hexdigit())),
            "{}",
            s["git_commit"]
        );
    }
    // a chain's system is symmetric and block-tridiagonal: auto says so
    assert_eq!(s["solver"], "block-tridiagonal");
    assert!(s["solver_reason"].as_str().unwrap().contains("block-tridiagonal"), "{}", s["solver_reason"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_closed_stdout_ends_quietly() {
    // `pbm list | head -0`: the reader is gone before pbm writes
    for _ in 0..3 {
        let mut child = Command::new(env!("CARGO_BIN_EXE_pbm"))
            .args(["list"])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "{err}");
        assert!(o.status.success(), "{:?}: {err}", o.status);
    }
}

#[test]
fn the_catalogue_describes_every_parameter() {
    let v = json(&pbm(&["list", "--json"]));
    let chain = v["models"].as_array().unwrap().iter().find(|m| m["name"] == "chain").unwrap();
    let k = chain["params"].as_array().unwrap().iter().find(|p| p["name"] == "k").unwrap();
    assert_eq!(k["type"], "real");
    assert_eq!(k["unit"], "N/m");
    assert_eq!(k["min"], 0.0);
    let n = chain["params"].as_array().unwrap().iter().find(|p| p["name"] == "n").unwrap();
    assert_eq!(n["type"], "count");
    let cloth = v["models"].as_array().unwrap().iter().find(|m| m["name"] == "cloth").unwrap();
    let pins = cloth["params"].as_array().unwrap().iter().find(|p| p["name"] == "pins").unwrap();
    assert_eq!(pins["type"], "choice");
    assert!(pins["choices"].as_array().unwrap().len() >= 2, "{pins}");
    // one model in full, as text and JSON
    let out = pbm(&["list", "cloth"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("damping_jacobian") && !text.contains("oscillator") && !text.contains("integrators:"),
        "{text}"
    );
    let first_choice = pins["choices"][0].as_str().unwrap();
    assert!(text.lines().any(|l| l.contains("pins") && l.contains(first_choice) && l.contains("choice")), "{text}");
    let one = json(&pbm(&["list", "chain", "--json"]));
    assert_eq!(one["name"], "chain");
    assert_clear_error(&["list", "nope"], "unknown model 'nope'");
    // a repeated --param is refused, not silently the last
    assert_clear_error(
        &[
            "simulate",
            "--model",
            "chain",
            "--param",
            "k=1",
            "--param",
            "k=2",
            "--integrator",
            "bdf2",
            "--h",
            "0.01",
            "--steps",
            "1",
            "--out",
            "/tmp/pbm-never-written",
        ],
        "given once per key",
    );
}

/// Without `--json`, `check-jacobian` prints a table a person reads: a header naming the model,
/// one row per force and one for the total, and `pass` as the last line.
#[test]
fn check_jacobian_prints_one_row_per_force_and_a_verdict() {
    let out = pbm(&["check-jacobian", "--model", "chain", "--param", "c=0.2", "--samples", "2"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines[0].starts_with("check-jacobian chain: 30 dofs, 3 states"), "{text}");
    let v = json(&pbm(&["check-jacobian", "--model", "chain", "--param", "c=0.2", "--samples", "2", "--json"]));
    for f in v["forces"].as_array().unwrap() {
        let name = f["name"].as_str().unwrap();
        assert!(
            lines.iter().any(|l| l.trim_start().starts_with(name) && l.ends_with("pass")),
            "no row for {name}: {text}"
        );
    }
    assert!(lines.iter().any(|l| l.trim_start().starts_with("total")), "{text}");
    assert_eq!(*lines.last().unwrap(), "pass");
}

/// The energy CSV writes the shortest digits that read back exactly, in exponent form for tiny
/// numbers: the chain's rest energy 6.16e-31 J is one short field, not 46 characters.
#[test]
fn energy_csv_numbers_are_short_and_round_trip() {
    let dir = std::env::temp_dir().join(format!("pbm-cli-short-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = pbm(&[
        "simulate",
        "--model",
        "chain",
        "--integrator",
        "semi-implicit",
        "--h",
        "0.01",
        "--steps",
        "3",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(dir.join("energy.csv")).unwrap();
    for field in csv.lines().skip(1).flat_map(|l| l.split(',')) {
        assert!(field.len() <= 24, "{field}");
        let x: f64 = field.parse().unwrap();
        assert!(x.is_finite());
        if x != 0.0 && x.abs() < 1e-4 {
            assert!(field.contains('e'), "{field}");
        }
    }
    assert!(csv.lines().nth(1).unwrap().contains("e-31"), "{csv}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 18 item 8: one word, one meaning. Over `list --json`: a parameter name has the same
/// type and unit in every model that has it; `damping` is always a rate (1/s), `damping_time`
/// a stiffness-proportional damping time (s), `friction_eps` the friction regularisation speed
/// (m/s); every friction coefficient is `mu` or `mu_<contact>`; every yes/no parameter is spelled
/// `false|true`. The renamed parameters are refused (exit 2) with one line naming the new one.
#[test]
fn one_word_has_one_meaning_and_old_names_say_their_new_one() {
    let v = json(&pbm(&["list", "--json"]));
    let mut seen: std::collections::BTreeMap<String, (String, serde_json::Value, String)> = Default::default();
    let mut clashes = Vec::new();
    for m in v["models"].as_array().unwrap() {
        let model = m["name"].as_str().unwrap();
        for p in m["params"].as_array().unwrap() {
            let name = p["name"].as_str().unwrap().to_string();
            let (ty, unit, help) = (
                p["type"].as_str().unwrap().to_string(),
                p["unit"].clone(),
                p["help"].as_str().unwrap().to_lowercase(),
            );
            match seen.get(&name) {
                Some((t0, u0, m0)) if *t0 != ty || *u0 != unit => {
                    clashes.push(format!("'{name}': {t0} {u0} in {m0}, {ty} {unit} in {model}"))
                }
                Some(_) => {}
                None => {
                    seen.insert(name.clone(), (ty.clone(), unit.clone(), model.to_string()));
                }
            }
            let want_unit = match name.as_str() {
                "damping" => Some("1/s"),
                "damping_time" => Some("s"),
                "friction_eps" => Some("m/s"),
                _ => None,
            };
            if let Some(u) = want_unit {
                assert_eq!(unit, u, "{model}.{name}: {p}");
            }
            if help.contains("friction coefficient") {
                assert!(
                    name == "mu" || name.starts_with("mu_"),
                    "{model}.{name} is a friction coefficient: call it mu or mu_<contact>"
                );
            }
            if help.contains("regularisation") {
                assert_eq!(name, "friction_eps", "{model}: a friction regularisation is friction_eps");
            }
            if unit == "1/s" {
                assert_eq!(name, "damping", "{model}.{name}: a damping rate (1/s) is called damping");
            }
            if let Some(c) = p["choices"].as_array() {
                let words: Vec<&str> = c.iter().map(|w| w.as_str().unwrap()).collect();
                for yes_no in ["on", "off", "yes", "no", "0", "1"] {
                    assert!(!words.contains(&yes_no), "{model}.{name} spells a boolean as {words:?}: use false|true");
                }
                if words.contains(&"true") || words.contains(&"false") {
                    assert_eq!(words, ["false", "true"], "{model}.{name}");
                }
            }
        }
    }
    assert!(clashes.is_empty(), "same name, different meaning: {clashes:#?}");
    assert_eq!(seen["damping"].1, "1/s");
    for (model, old, new) in [
        ("cloth", "damping", "damping_time"),
        ("cloth", "radius", "sphere_radius"),
        ("cube", "k_contact", "k_ground"),
        ("strand", "internal_damping", "damping_time"),
        ("head", "epsilon", "friction_eps"),
    ] {
        let args = [
            "simulate",
            "--model",
            model,
            "--param",
            &format!("{old}=1"),
            "--integrator",
            "semi-implicit",
            "--h",
            "0.01",
            "--steps",
            "1",
            "--out",
            "/tmp/pbm-never-written",
        ];
        let out = pbm(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim_end(), format!("error: parameter '{old}' of model '{model}' is now '{new}'"), "{args:?}");
        let known = v["models"].as_array().unwrap().iter().find(|m| m["name"] == model).unwrap()["params"]
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p["name"] == new);
        assert!(known, "{model} has no '{new}'");
    }
    // the old boolean spelling gets the choice message
    assert_clear_error(
        &[
            "simulate",
            "--model",
            "head",
            "--param",
            "hair_impacts=on",
            "--integrator",
            "semi-implicit",
            "--h",
            "0.01",
            "--steps",
            "1",
            "--out",
            "/tmp/pbm-never-written",
        ],
        "must be one of false|true",
    );
}

/// A run the estimates refuse: exit 2 with one line naming the estimate and what is available,
/// before any work (milliseconds; 10 s only separates "refused up front" from "ran, allocated").
fn assert_refused_up_front(args: &[&str], mentions: &[&str]) {
    let start = std::time::Instant::now();
    let out = pbm(args);
    let secs = start.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: not one line: {err}");
    for m in mentions.iter().chain(&["needs an estimated ", " is available"]) {
        assert!(err.contains(m), "{args:?}: '{err}' does not mention '{m}'");
    }
    assert!(secs < 10.0, "{args:?} took {secs:.1} s to refuse");
}

#[test]
fn a_model_too_large_for_memory_is_refused_before_it_is_built() {
    let dir = temp_dir("too-large");
    let d = dir.to_str().unwrap();
    let run = ["--integrator", "semi-implicit", "--h", "0.01", "--steps", "1", "--out", d];
    // 3·5000² = 7.5e7 dofs (it used to abort in models::cloth::build)
    let cloth: Vec<&str> = ["simulate", "--model", "cloth", "--param", "n=5000"].iter().chain(&run).copied().collect();
    assert_refused_up_front(&cloth, &["model 'cloth' (7.50e7 dofs)", "of memory"]);
    // a billion guides (it used to grow by 50 MB/s with no output)
    let head: Vec<&str> =
        ["simulate", "--model", "head", "--param", "guides=1000000000"].iter().chain(&run).copied().collect();
    assert_refused_up_front(&head, &["model 'head' (4.70e10 dofs)", "of memory"]);
    assert_clear_error(
        &[
            "simulate",
            "--model",
            "head",
            "--param",
            "guides=1e9",
            "--integrator",
            "semi-implicit",
            "--h",
            "0.01",
            "--steps",
            "1",
            "--out",
            d,
        ],
        "guides",
    );
    // the other commands build through the same check
    assert_refused_up_front(&["static", "--model", "cloth", "--param", "n=5000"], &["model 'cloth'"]);
    assert!(!dir.exists());
}

#[test]
fn a_solver_too_large_for_memory_is_refused_before_it_allocates() {
    let dir = temp_dir("solver-too-large");
    let d = dir.to_str().unwrap();
    // 120,000 unknowns: a dense factor of 16·n² = 2.3e11 bytes (it used to panic in faer)
    let args = [
        "simulate",
        "--model",
        "cloth",
        "--param",
        "n=200",
        "--solver",
        "dense-lu",
        "--integrator",
        "backward-euler",
        "--h",
        "0.01",
        "--steps",
        "1",
        "--out",
        d,
    ];
    assert_refused_up_front(&args, &["solver 'dense-lu' (120000 unknowns", "of memory"]);
    assert!(!dir.exists());
}

#[test]
fn an_output_too_large_for_the_disk_is_refused_before_the_first_step() {
    let dir = temp_dir("disk");
    let d = dir.to_str().unwrap();
    // 2⁶⁴ − 1 steps: 1.8e21 bytes of energy rows (it used to wrap and run forever)
    let args = [
        "simulate",
        "--model",
        "oscillator",
        "--integrator",
        "symplectic-euler",
        "--h",
        "0.01",
        "--steps",
        "18446744073709551615",
        "--out",
        d,
    ];
    assert_refused_up_front(&args, &["the output of 18446744073709551615 steps", "of disk space at"]);
    let frames = [
        "simulate",
        "--model",
        "chain",
        "--integrator",
        "symplectic-euler",
        "--h",
        "0.01",
        "--steps",
        "1000000000000",
        "--obj-every",
        "1",
        "--out",
        d,
    ];
    assert_refused_up_front(&frames, &["with its frames", "of disk space at"]);
    assert!(!dir.exists());
}

#[test]
fn newton_jacobian_policy_and_the_damped_chains_solver_are_recorded_in_the_summary() {
    let dir = temp_dir("jacobian");
    let out = dir.join("run");
    let args = [
        "simulate",
        "--model",
        "chain",
        "--param",
        "n=20",
        "--param",
        "c=0.1",
        "--integrator",
        "backward-euler",
        "--h",
        "0.001",
        "--steps",
        "10",
    ];
    let o = sim(&args, &out, &["--newton-jacobian", "reuse"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["newton"]["jacobian"], "reuse");
    // one factorisation for the run's single h (unless a chord iteration stalled), counted
    let per_step = s["newton"]["factorizations_per_step"].as_f64().unwrap();
    assert!(per_step > 0.0 && per_step < 1.0, "{per_step}");
    assert_eq!(s["newton"]["factorizations"], s["counters"]["factorizations"]);
    // damping along the springs: not symmetric, still block tridiagonal
    assert_eq!(s["solver"], "block-tridiagonal-lu");
    assert!(
        s["solver_reason"].as_str().unwrap().contains("not symmetric and block-tridiagonal"),
        "{}",
        s["solver_reason"]
    );
    // the default is full Newton
    let out2 = dir.join("default");
    assert!(sim(&args, &out2, &[]).status.success());
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["newton"]["jacobian"], "every-iteration");
    let bad = dir.join("bad");
    let bad_args = [
        "simulate",
        "--model",
        "chain",
        "--integrator",
        "backward-euler",
        "--h",
        "0.001",
        "--steps",
        "1",
        "--newton-jacobian",
        "lazy",
        "--out",
        bad.to_str().unwrap(),
    ];
    assert_clear_error(&bad_args, "every-iteration, every-step, reuse");
    let _ = std::fs::remove_dir_all(&dir);
}
