//! The newton, scaling and blowup experiments at their tiny sizes: each writes its files, and
//! the measured data has the properties the reports claim. No image comparisons.

use std::path::{Path, PathBuf};

use pbm_testbed::experiments::{blowup, newton, scaling};
use serde_json::Value;

/// A fresh, unique, empty directory under the system temp dir.
fn temp_dir(name: &str) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let dir = std::env::temp_dir().join(format!(
        "pbm-exp-b-{name}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn summary(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    serde_json::from_str(&text).expect("summary.json parses")
}

/// Rows of a CSV file as (header → cell) maps.
fn csv(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines.map(|l| header.iter().cloned().zip(l.split(',').map(String::from)).collect()).collect()
}

fn figures_exist(reports: &Path, report: &pbm_testbed::experiments::Report) {
    assert!(!report.figures.is_empty());
    for f in &report.figures {
        for ext in ["png", "svg"] {
            let p = reports.join(format!("{}.{ext}", f.file));
            assert!(p.exists(), "{} missing", p.display());
        }
        assert!(f.caption.chars().any(|c| c.is_ascii_digit()), "caption without numbers: {}", f.caption);
    }
    for d in &report.data {
        assert!(reports.join(d).exists(), "{d} missing");
    }
}

#[test]
fn newton_converges_quadratically_and_semi_implicit_departs_only_on_nonlinear_models() {
    let reports = temp_dir("newton");
    let report = newton::run(&newton::Options::tiny(), &reports).unwrap();
    figures_exist(&reports, &report);
    let dir = reports.join("newton");
    let s = summary(&dir);
    assert_eq!(s["experiment"], "newton");

    // Quadratic convergence: recompute the rates from the CSV residuals of backward Euler.
    let residuals: Vec<f64> = csv(&dir.join("residuals.csv"))
        .iter()
        .filter(|r| r["integrator"] == "backward-euler")
        .map(|r| r["residual_norm"].parse().unwrap())
        .collect();
    assert!(residuals.len() >= 4, "want a step with at least 4 iterations: {residuals:?}");
    let rates = newton::convergence_rates(&residuals);
    let asymptotic = newton::asymptotic_rates(&rates);
    assert!(!asymptotic.is_empty(), "no rate above the round-off floor: {residuals:?}");
    for r in &asymptotic {
        assert!(*r > 1.6, "asymptotic rate {r} (all: {rates:?}, residuals {residuals:?})");
    }

    // Semi-implicit = backward Euler on the linear oscillator; departs increasingly on the chain.
    let dep = csv(&dir.join("departure.csv"));
    let of = |m: &str| -> Vec<(f64, f64)> {
        dep.iter()
            .filter(|r| r["model"] == m)
            .map(|r| (r["h"].parse().unwrap(), r["one_step_rel_diff"].parse().unwrap()))
            .collect()
    };
    let osc = of("oscillator");
    assert!(!osc.is_empty());
    for (h, d) in &osc {
        assert!(*d <= 1e-10, "oscillator departure {d} at h = {h}");
    }
    let chain = of("chain");
    assert!(chain.len() >= 3);
    let slope = newton::fitted_exponent(&chain).unwrap();
    assert!(slope > 1.0, "chain departure slope {slope}: {chain:?}");
    assert!(chain.windows(2).all(|w| w[1].1 > w[0].1), "departure should grow with h: {chain:?}");

    // Iteration counts: at least one (the linearised step) and finite for the chain.
    for r in csv(&dir.join("iterations.csv")) {
        let mean: f64 = r["mean_iterations"].parse().unwrap();
        assert!(mean >= 1.0, "{r:?}");
    }

    // Jacobian policies: backward Euler's reach converged backward Euler to the Newton tolerance
    // (1e-9 of the impulse scale; 1e-6 relative in v leaves room for the conditioning), reuse
    // factors least, and the semi-implicit step departs from it.
    let pol = csv(&dir.join("policies.csv"));
    for model in ["chain c=0.1", "cloth (default)", "strand (rod)"] {
        let get = |method: &str, col: &str| -> f64 {
            let row = pol
                .iter()
                .find(|r| r["model"] == model && r["method"] == method)
                .unwrap_or_else(|| panic!("{model} {method} in {pol:?}"));
            row[col].parse().unwrap()
        };
        for method in ["full-newton", "every-step", "reuse"] {
            let d = get(method, "max_rel_distance");
            assert!(d <= 1e-6, "{model} {method}: {d:e} from converged backward Euler");
        }
        assert!(
            get("reuse", "factorizations_per_step") <= get("full-newton", "factorizations_per_step"),
            "{model}: {pol:?}"
        );
        assert!(get("semi-implicit", "max_rel_distance") > 0.0, "{model}");
    }
    std::fs::remove_dir_all(&reports).unwrap();
}

#[test]
fn sparse_cholesky_cost_is_linear_on_the_banded_chain() {
    let reports = temp_dir("scaling");
    let report = scaling::run(&scaling::Options::tiny(), &reports).unwrap();
    figures_exist(&reports, &report);
    let s = summary(&reports.join("scaling"));
    assert_eq!(s["timings_machine_dependent"], true);
    let entry = s["exponents"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["family"] == "chain" && e["solver"] == "sparse-cholesky")
        .cloned()
        .expect("a sparse-cholesky entry on the chain");
    assert!(entry["exponent"].as_f64().is_some(), "no median-based exponent: {entry}");
    // The fastest repeat estimates the cost: other processes on a shared machine only add time
    // (the median is what the report shows; the property is about the algorithm).
    let e = entry["exponent_from_min"].as_f64().expect("an exponent from the fastest repeats");
    assert!((0.7..=1.5).contains(&e), "sparse-cholesky exponent on the chain: {entry}");
    // the non-symmetric families are timed beside the symmetric ones, with auto and sparse LU
    for family in ["chain-damped", "cloth"] {
        for solver in ["auto", "sparse-lu"] {
            let ok = s["timings"]
                .as_array()
                .unwrap()
                .iter()
                .any(|t| t["family"] == family && t["solver"] == solver && t["failure"].is_null());
            assert!(ok, "no timing of {solver} on {family}");
        }
    }
    std::fs::remove_dir_all(&reports).unwrap();
}

#[test]
fn explicit_euler_blows_up_where_semi_implicit_stays_finite() {
    let reports = temp_dir("blowup");
    let opts = blowup::Options::tiny();
    let report = blowup::run(&opts, &reports).unwrap();
    figures_exist(&reports, &report);
    let dir = reports.join("blowup");
    let s = summary(&dir);
    let h = s["h"].as_f64().unwrap();
    assert!(h > 0.0);
    let films = s["films"].as_array().unwrap();
    assert_eq!(films[0]["integrator"], "explicit-euler");
    let t = films[0]["blew_up_at"].as_f64().expect("explicit Euler should blow up");
    assert!(t <= opts.duration + h);
    assert_eq!(films[1]["integrator"], "semi-implicit");
    assert!(films[1]["blew_up_at"].is_null(), "semi-implicit blew up: {}", films[1]);
    assert!(films[1]["max_speed"].as_f64().unwrap().is_finite());

    let gif = std::fs::read(dir.join("blowup.gif")).unwrap();
    assert_eq!(&gif[..6], b"GIF89a");
    let frames = s["gif_frames"].as_u64().unwrap() as usize;
    assert!(frames > opts.frames / 2 && frames <= 2 * opts.frames + 1, "{frames} GIF frames");
    assert!(gif.len() < 5_000_000);
    std::fs::remove_dir_all(&reports).unwrap();
}

#[test]
fn wireframe_draws_one_segment_per_edge() {
    let w = blowup::Wireframe::cube(3);
    let y: Vec<f64> = (0..81).map(|i| i as f64).collect();
    let segs = w.segments(&y);
    // 3 axes × 3 × 3 lines × 2 segments each
    assert_eq!(segs.len(), 54);
    assert_eq!(segs[0].0, [0.0, 1.0, 2.0]);
}
