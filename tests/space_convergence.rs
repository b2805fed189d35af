//! The space-convergence experiment at `Options::tiny()` size: it writes its files and the data
//! shows the orders its captions claim (second order for both strand kinds).

use pbm_testbed::experiments::space_convergence::{run, Options};
use serde_json::Value;

#[test]
fn strand_sag_and_frequency_converge_at_second_order_and_the_files_are_written() {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
    let root = std::env::temp_dir().join(format!("pbm-space-convergence-{}-{nanos}", std::process::id()));
    let report = run(&Options::tiny(), &root).unwrap();
    for d in &report.data {
        assert!(root.join(d).is_file(), "missing {d}");
    }
    for f in &report.figures {
        assert!(root.join(format!("{}.png", f.file)).is_file() && root.join(format!("{}.svg", f.file)).is_file());
    }
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("space-convergence/summary.json")).unwrap()).unwrap();
    for study in s["sag"].as_array().unwrap().iter().chain(s["frequency"].as_array().unwrap()) {
        let p = study["fitted_order"].as_f64().unwrap_or(f64::NAN);
        println!("{}: fitted order {p:.3}, errors {}", study["name"], study["errors"]);
        // both clamps are second order (5, 10, 20 elements): measured 1.9–2.0
        assert!(p >= 1.8, "{}: order {p}", study["name"]);
    }
    // the Super-Helix's rest shape is the exact helix for any element count
    let sh = s["helix"].as_array().unwrap().iter().find(|h| h["name"] == "super-helix").unwrap();
    assert!(sh["errors"].as_array().unwrap().iter().all(|e| e.as_f64().unwrap() < 1e-12), "{sh}");
    let _ = std::fs::remove_dir_all(&root);
}
