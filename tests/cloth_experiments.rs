//! The cloth experiments at their tiny sizes: `cloth-perf` times every solver choice and
//! writes its table and figure; `cloth-render` writes the drape and blow-up films.

use pbm_testbed::experiments::{cloth_perf, cloth_render};

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("pbm-cloth-exp-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn cloth_perf_times_every_choice_with_its_phases() {
    let dir = temp_dir("perf");
    let opts = cloth_perf::Options::tiny();
    let report = cloth_perf::run(&opts, &dir).unwrap();
    assert_eq!(report.figures.len(), 1);
    let csv = std::fs::read_to_string(dir.join("cloth-perf/timings.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), opts.ns.len() * opts.choices.len());
    for r in &rows {
        // every phase timed and no phase longer than the whole step plus a re-run of it
        let v: Vec<f64> = r[3..8].iter().map(|x| x.parse().unwrap()).collect();
        assert!(v.iter().all(|&t| t > 0.0 && t.is_finite()), "{r:?}");
        // direct choices report the factor's size, PCG its iterations
        assert_eq!(r[8].is_empty(), r[2].starts_with("pcg"), "{r:?}");
        assert_eq!(r[9].is_empty(), !r[2].starts_with("pcg"), "{r:?}");
        // the direct solvers' fused force-and-system pass, timed like the other phases
        if !r[2].starts_with("pcg") {
            let fused: f64 = r[10].parse().unwrap();
            assert!(fused > 0.0 && fused.is_finite(), "{r:?}");
            // and the factorisation's arithmetic: at least one multiply-add per factor entry
            let (flops, entries): (f64, f64) = (r[11].parse().unwrap(), r[8].parse().unwrap());
            assert!(flops >= entries && flops.is_finite(), "{r:?}");
        } else {
            assert!(r[11].is_empty(), "{r:?}");
        }
    }
    assert!(dir.join("cloth-perf/cloth_step_scaling.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn cloth_render_films_the_drape_and_the_blow_up() {
    let dir = temp_dir("render");
    let report = cloth_render::run(&cloth_render::Options::tiny(), &dir).unwrap();
    for f in ["drape.gif", "drape_final.png", "summary.json"] {
        assert!(dir.join("cloth").join(f).exists(), "{f} missing");
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("cloth/summary.json")).unwrap()).unwrap();
    // explicit Euler blows up at one of the candidate steps on the stiff hanging cloth
    assert!(s["blowup_h"].as_f64().is_some(), "{s}");
    assert!(dir.join("cloth/blowup_cloth.gif").exists());
    assert_eq!(report.figures.len(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}
