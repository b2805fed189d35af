//! The stability, energy-drift and convergence experiments at `Options::tiny()` size: each
//! writes its files, and the data shows what its figures claim.

use pbm_testbed::experiments::{convergence, energy_drift, stability, Report};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// A fresh directory under the system temp dir, unique to this test and process.
fn temp_dir(name: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
    let d = std::env::temp_dir().join(format!("pbm-experiments-a-{name}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn summary(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json exists");
    serde_json::from_str(&text).expect("summary.json parses")
}

/// Every data file exists (CSV files start with `header`) and every figure has a PNG and an SVG.
fn check_files(root: &Path, report: &Report, csv: &str, header: &str) {
    for d in &report.data {
        assert!(root.join(d).is_file(), "missing data file {d}");
    }
    let text = std::fs::read_to_string(root.join(csv)).unwrap();
    assert!(text.starts_with(header), "{csv} header: {}", text.lines().next().unwrap_or(""));
    assert!(text.lines().count() > 1, "{csv} has no rows");
    assert!(!report.figures.is_empty());
    for f in &report.figures {
        for ext in ["png", "svg"] {
            let p = root.join(format!("{}.{ext}", f.file));
            assert!(p.is_file() && std::fs::metadata(&p).unwrap().len() > 0, "missing {}", p.display());
        }
        assert!(f.caption.chars().any(|c| c.is_ascii_digit()), "caption without numbers: {}", f.caption);
    }
}

fn str_of<'a>(v: &'a Value, key: &str) -> &'a str {
    v[key].as_str().unwrap_or_default()
}

#[test]
fn stability_limits_match_predictions_and_a_stable_methods_are_unbounded() {
    let root = temp_dir("stability");
    let report = stability::run(&stability::Options::tiny(), &root).unwrap();
    check_files(
        &root,
        &report,
        "stability/limits.csv",
        "model,params,k,integrator,t_end,measured_h_max,bounded,predicted_h_max",
    );
    let s = summary(&root.join("stability"));
    let limits = s["limits"].as_array().unwrap();
    let row = |name: &str| {
        limits.iter().find(|r| str_of(r, "integrator") == name && str_of(r, "model") == "oscillator").unwrap()
    };

    // explicit Euler on the damped oscillator: within 5 % of the predicted c/k (m = 1)
    let ee = row("explicit-euler");
    assert_eq!(ee["bounded"], Value::Bool(true));
    let predicted = ee["predicted_h_max"].as_f64().unwrap();
    let measured = ee["measured_h_max"].as_f64().unwrap();
    assert!((predicted / (4.0 / 100.0) - 1.0).abs() < 1e-4, "predicted {predicted}");
    assert!((measured / predicted - 1.0).abs() < 0.05, "measured {measured} vs predicted {predicted}");
    assert!((ee["relative_difference"].as_f64().unwrap() - (measured / predicted - 1.0)).abs() < 1e-12);

    // A-stable methods: stable over the whole range, measured and predicted
    for name in ["backward-euler", "implicit-midpoint", "bdf2"] {
        let r = row(name);
        assert_eq!(r["bounded"], Value::Bool(false), "{name}");
        assert_eq!(str_of(r, "predicted_status"), "unbounded-in-range", "{name}");
    }
    // the regions from the step maps agree with the closed forms
    for c in s["region_closed_form_check"].as_array().unwrap() {
        assert!(c[1].as_f64().unwrap() < 1e-8, "{c}");
    }
    assert!(s["options"]["k_values"].is_array());
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn energy_grows_under_explicit_euler_decays_under_backward_euler_and_is_kept_by_midpoint() {
    let root = temp_dir("energy");
    let opts = energy_drift::Options::tiny();
    let report = energy_drift::run(&opts, &root).unwrap();
    check_files(&root, &report, "energy-drift/drift.csv", "model,params,integrator,h,t_end,outcome");
    check_files(&root, &report, "energy-drift/energy_oscillator.csv", "integrator,h,t,energy_rel");
    let s = summary(&root.join("energy-drift"));
    let runs = s["runs"].as_array().unwrap();
    assert_eq!(runs.len(), opts.h_values.len() * opts.integrators.len());
    for r in runs {
        assert_eq!(str_of(r, "outcome"), "completed", "{r}");
        let rate = r["drift_rate"].as_f64().unwrap();
        let dev = r["max_rel_dev"].as_f64().unwrap();
        match str_of(r, "integrator") {
            "explicit-euler" => assert!(rate > 0.0, "{r}"),
            "backward-euler" => assert!(rate < 0.0, "{r}"),
            "implicit-midpoint" => assert!(rate.abs() < 1e-8 && dev < 1e-8, "{r}"),
            // bounded oscillation of size O(h·ω)
            "symplectic-euler" => assert!(dev < 0.1 && rate.abs() < 0.01, "{r}"),
            _ => {}
        }
    }
    // explicit Euler: ln ε(T)/T = ln(1 + h²ω²)/h ≈ h·ω², a slope of 1 in h
    let slopes = s["slopes"].as_array().unwrap();
    let slope = |name: &str| slopes.iter().find(|r| str_of(r, "integrator") == name).unwrap();
    for (name, behaviour) in [
        ("explicit-euler", "growth"),
        ("backward-euler", "decay"),
        ("symplectic-euler", "bounded oscillation"),
        ("implicit-midpoint", "no drift"),
    ] {
        assert_eq!(str_of(slope(name), "behaviour"), behaviour, "{name}");
    }
    // symplectic Euler's bounded energy error is O(h)
    assert!((slope("symplectic-euler")["max_dev_fit"]["slope"].as_f64().unwrap() - 1.0).abs() < 0.15);
    let ee = slope("explicit-euler");
    assert_eq!(ee["sign"], 1);
    assert!((ee["drift_rate_fit"]["slope"].as_f64().unwrap() - 1.0).abs() < 0.05, "{ee}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn fitted_orders_are_one_for_the_euler_family_and_two_for_midpoint_and_bdf2() {
    let root = temp_dir("convergence");
    let report = convergence::run(&convergence::Options::tiny(), &root).unwrap();
    check_files(
        &root,
        &report,
        "convergence/errors.csv",
        "model,integrator,solver,solver_requested,h,steps,error,wall_s",
    );
    let s = summary(&root.join("convergence"));
    let orders = s["orders"].as_array().unwrap();
    assert_eq!(orders.len(), convergence::Options::tiny().integrators.len());
    for o in orders {
        let expected = match str_of(o, "integrator") {
            "implicit-midpoint" | "bdf2" => 2.0,
            _ => 1.0,
        };
        assert_eq!(o["declared"].as_f64().unwrap(), expected);
        let p = o["fit"]["slope"].as_f64().unwrap();
        assert!((p - expected).abs() < 0.15, "{}: fitted order {p}", str_of(o, "integrator"));
        assert!(o["fit"]["slope_stderr"].as_f64().unwrap() < 0.05, "{o}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_undamped_swinging_super_helix_loses_energy_under_backward_euler_and_keeps_it_under_midpoint() {
    // A 3-element Super-Helix released straight and horizontal swings under gravity; one swing
    // (0.25 s of the ≈ 0.5 s period) at two steps.
    let root = temp_dir("energy-strand");
    let opts = energy_drift::Options {
        models: vec![energy_drift::swinging_strand(3)],
        integrators: ["backward-euler", "implicit-midpoint", "bdf2"].iter().map(|s| s.to_string()).collect(),
        h_values: vec![1e-3, 2e-3],
        t_end_large: 0.25,
        show_h: 0,
        ..energy_drift::Options::tiny()
    };
    let report = energy_drift::run(&opts, &root).unwrap();
    check_files(&root, &report, "energy-drift/energy_strand.csv", "integrator,h,t,energy_rel");
    let s = summary(&root.join("energy-drift"));
    for r in s["runs"].as_array().unwrap() {
        println!("{} h={} rate {} max dev {}", str_of(r, "integrator"), r["h"], r["drift_rate"], r["max_rel_dev"]);
        assert_eq!(str_of(r, "outcome"), "completed", "{r}");
        assert_eq!(r["t_end"].as_f64().unwrap(), 0.25, "a configuration-dependent mass runs t_end_large");
    }
    let runs = s["runs"].as_array().unwrap();
    let get = |integ: &str, h: f64, key: &str| {
        runs.iter().find(|r| str_of(r, "integrator") == integ && r["h"].as_f64() == Some(h)).unwrap()[key]
            .as_f64()
            .unwrap()
    };
    // Backward Euler's numerical dissipation is first order: the rate doubles with h (measured 1.93×).
    let (be1, be2) = (get("backward-euler", 1e-3, "drift_rate"), get("backward-euler", 2e-3, "drift_rate"));
    assert!(be1 < 0.0 && (1.7..2.3).contains(&(be2 / be1)), "{be1} {be2}");
    // Midpoint (and BDF2) keep the energy to 0.1–0.2 % over the swing (measured ≤ 2.4e-3), far
    // below backward Euler's 8–14 %. Not to round-off as on the oscillator: the implicit stage
    // freezes M at the step's start state, an O(h) change of the method for a state-dependent mass.
    for integ in ["implicit-midpoint", "bdf2"] {
        for h in opts.h_values.iter().copied() {
            let dev = get(integ, h, "max_rel_dev");
            assert!(dev < 5e-3 && dev < 0.05 * get("backward-euler", h, "max_rel_dev"), "{integ} h={h}: {dev}");
        }
    }
    let _ = std::fs::remove_dir_all(&root);
}
