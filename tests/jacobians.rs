//! Property tests: every force of every catalogue model has Jacobians that match central finite
//! differences of its own force, at random states, for the model's small instance
//! (`ModelInfo::small`: default parameters, fewer elements) and a few variations that switch
//! physics on (damping, contact, natural curvature); the true defaults are checked too where they
//! fit. Conservative forces are the negative gradient of their potential with a symmetric
//! stiffness at rest, and forces that let the solvers assume symmetric Jacobians have them.
//! Jacobians that are inexact by design (cloth's `definite=true`, the head's default definite
//! and viscous-friction Jacobians, ...) are checked against their own definition: compared with
//! the differences where their force marks them exact, and negative semi-definite where so
//! declared (`Check::Definition`).
//!
//! A new model is covered by adding it to `models::CATALOGUE`; list parameter variations that
//! switch its physics on in `variations` below (parameters it does not declare are ignored).
//! Without a list, every parameter that defaults to 0 is switched on to 0.3.
//!
//! Cost: a check is dense (`6n` force evaluations per force and state, `n` dofs), so the main
//! property runs `CASES` random states and the secondary ones (which reuse the same check but
//! judge other numbers) `SECONDARY_CASES`.

use std::sync::OnceLock;

use pbm_testbed::models::{self, ModelInfo, CATALOGUE};
use pbm_testbed::params::ParamKind;
use pbm_testbed::verify::{self, Check, ForceReport, JacobianCheckOptions, JacobianReport};
use pbm_testbed::Model;
use proptest::prelude::*;

/// Random states per model-and-parameter set for the Jacobian property.
const CASES: u32 = 16;
/// Random states per model-and-parameter set for the gradient, symmetry and total properties.
const SECONDARY_CASES: u32 = 8;

/// Models with more degrees of freedom than this are rebuilt with every count parameter the set
/// does not mention capped at `SHRUNK_COUNT` (for models without a `small` instance), and the
/// default-parameter check skips them (their small instance has the same physics per element).
const MAX_TEST_DOFS: usize = 400;
const SHRUNK_COUNT: usize = 4;

/// Parameter sets each model is checked with, each applied on top of `ModelInfo::small`: the
/// small instance itself and the hand-picked sets below (or, for a model without any, every
/// parameter that defaults to 0 switched on to 0.3). Configurations with deliberately inexact
/// Jacobians belong here too: their forces declare which Jacobian, and where it is exact.
fn variations(info: &ModelInfo) -> Vec<Vec<(String, String)>> {
    let specific: &[&[(&str, &str)]] = match info.name {
        "oscillator" => &[&[("c", "0.7")], &[("k", "1e4"), ("c", "3"), ("x0", "-0.2"), ("v0", "2")]],
        "chain" => &[&[("n", "4"), ("c", "0.3")], &[("n", "3"), ("k", "1e4"), ("L", "0.5"), ("c", "2"), ("g", "0")]],
        "cube" => &[
            // resting on a corner: random states push it into the ground (contact and friction)
            &[("n", "2"), ("height", "0")],
            // undamped and frictionless: every force declares symmetric Jacobians
            &[("n", "3"), ("height", "0"), ("c", "0"), ("mu", "0")],
            // a whole face on the ground, stiff contact, strong friction
            &[("n", "2"), ("height", "0"), ("tilt", "0"), ("k_ground", "1e6"), ("mu", "1")],
        ],
        "cloth" => &[
            &[("n", "4"), ("forces", "springs")],
            // drapes onto the sphere: the middle node starts 0.05·size = 0.1·l above its top, so
            // random states often push it in (contact and friction, then frictionless)
            &[("n", "3"), ("scene", "drape")],
            &[("n", "3"), ("scene", "drape"), ("pins", "top-edge"), ("mu", "0")],
            // undamped, no drag, no pins: the continuum forces declare symmetric Jacobians
            &[("n", "3"), ("pins", "none"), ("damping_time", "0"), ("drag", "0")],
            // inexact by design: definite clamps (majorized bend), Baraff–Witkin damping,
            // Gauss–Newton bend, the definite sphere contact
            &[("n", "3"), ("definite", "true")],
            &[("n", "3"), ("definite", "true"), ("damping_jacobian", "bw")],
            &[("n", "3"), ("bend_jacobian", "gauss-newton"), ("damping_jacobian", "bw")],
            &[("n", "3"), ("scene", "drape"), ("definite", "true"), ("mu", "0")],
        ],
        // a damped rod and damped Super-Helices with a natural helix (two strands: block structure)
        "strand" => &[
            &[("kind", "rod"), ("elements", "3"), ("curvature", "30"), ("torsion", "10"), ("damping", "0.3")],
            &[("kind", "super-helix")],
            &[
                ("kind", "super-helix"),
                ("elements", "3"),
                ("strands", "2"),
                ("curvature", "30"),
                ("torsion", "10"),
                ("damping", "0.3"),
                ("damping_time", "0.01"),
            ],
        ],
        // the small instance has the exact Jacobians; these are the default (definite) ones
        "head" => &[
            &[("head_jacobian", "definite"), ("rod_hessian", "gauss-newton"), ("friction_jacobian", "viscous")],
            &[
                ("head_jacobian", "definite"),
                ("rod_hessian", "projected"),
                ("friction_jacobian", "viscous"),
                ("hair_jacobian", "majorized"),
            ],
            &[("rod_hessian", "frame-projected")],
            // the natural-helix and straight starts (exact Jacobians of the small instance)
            &[("start", "rest"), ("curl", "curly")],
            &[("start", "straight"), ("curl", "wavy")],
        ],
        _ => &[],
    };
    let declared = |k: &str| info.params.iter().any(|p| p.name == k);
    let on_small = |set: &[(&str, &str)]| {
        let mut out: Vec<(String, String)> = info.small.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        for &(k, v) in set.iter().filter(|(k, _)| declared(k)) {
            match out.iter_mut().find(|(kk, _)| kk == k) {
                Some(entry) => entry.1 = v.to_string(),
                None => out.push((k.to_string(), v.to_string())),
            }
        }
        out
    };
    let mut out = vec![on_small(&[])];
    out.extend(specific.iter().map(|set| on_small(set)));
    if specific.is_empty() {
        let zero_by_default: Vec<(&str, &str)> = info
            .params
            .iter()
            .filter(|p| {
                matches!(p.kind, ParamKind::Real { min: Some(m), strict: false } if m == 0.0)
                    && p.default.parse::<f64>() == Ok(0.0)
            })
            .map(|p| (p.name, "0.3"))
            .collect();
        out.push(on_small(&zero_by_default));
    }
    let mut unique: Vec<Vec<(String, String)>> = Vec::new();
    for set in out {
        if !unique.contains(&set) {
            unique.push(set);
        }
    }
    unique
}

fn label(name: &str, set: &[(String, String)]) -> String {
    let shown: Vec<String> = set.iter().map(|(k, v)| format!("{k}={v}")).collect();
    if shown.is_empty() {
        format!("{name} (defaults)")
    } else {
        format!("{name} {}", shown.join(" "))
    }
}

/// One model built with one parameter set (or the reason it does not build).
struct Case {
    label: String,
    model: Result<Model, String>,
}

/// Every catalogue model with every variation, built once.
fn cases() -> &'static [Case] {
    static CASES: OnceLock<Vec<Case>> = OnceLock::new();
    CASES.get_or_init(|| {
        CATALOGUE
            .iter()
            .flat_map(|info| {
                variations(info).into_iter().map(move |mut set| {
                    let mut model = models::build(info.name, &set);
                    if model.as_ref().is_ok_and(|m| m.ndof() > MAX_TEST_DOFS) {
                        for p in info.params {
                            if matches!(p.kind, ParamKind::Count { .. }) && !set.iter().any(|(k, _)| k == p.name) {
                                set.push((p.name.to_string(), SHRUNK_COUNT.to_string()));
                            }
                        }
                        model = models::build(info.name, &set);
                    }
                    Case { label: label(info.name, &set), model: model.map_err(|e| e.to_string()) }
                })
            })
            .collect()
    })
}

/// Check every case at the random state `(seed, scale)` and time `t`; collect the complaints of
/// `judge` about each report, and every model that does not build.
fn complaints(seed: u64, scale: f64, t: f64, judge: impl Fn(&JacobianReport) -> Vec<String>) -> Vec<String> {
    let opts = JacobianCheckOptions::default();
    let mut out = Vec::new();
    for case in cases() {
        match &case.model {
            Err(e) => out.push(format!("{}: does not build: {e}", case.label)),
            Ok(model) => {
                let (y, v) = verify::random_state(model, seed, scale);
                let report = verify::check_model(model, &y, &v, t, &opts);
                for c in judge(&report) {
                    out.push(format!("{} (seed {seed}, scale {scale}, t {t}): {c}", case.label));
                }
            }
        }
    }
    out
}

/// The reports (forces and total) that failed one of `checks`, shown in full.
fn failing(report: &JacobianReport, checks: &[Check], include_total: bool) -> Vec<String> {
    let total = include_total.then_some(&report.total);
    report
        .forces
        .iter()
        .chain(total)
        .filter(|r: &&ForceReport| r.failed.iter().any(|c| checks.contains(c)))
        .map(|r| r.to_string())
        .collect()
}

#[test]
fn every_catalogue_model_builds_with_its_defaults_and_every_variation() {
    let mut broken: Vec<String> =
        cases().iter().filter_map(|c| c.model.as_ref().err().map(|e| format!("{}: {e}", c.label))).collect();
    for info in CATALOGUE {
        if let Err(e) = models::build(info.name, &[]) {
            broken.push(format!("{} (defaults): {e}", info.name));
        }
        assert!(cases().iter().any(|c| c.label.starts_with(info.name)), "{} is not covered", info.name);
    }
    assert!(broken.is_empty(), "models that do not build:\n{}", broken.join("\n"));
}

#[test]
fn every_model_at_its_default_parameters_matches_central_differences_where_dense_checks_fit() {
    let opts = JacobianCheckOptions::default();
    let mut bad = Vec::new();
    for info in CATALOGUE {
        let Ok(model) = models::build(info.name, &[]) else { continue }; // reported by the build test
        if model.ndof() > MAX_TEST_DOFS {
            continue; // its small instance is checked by the properties
        }
        let report = verify::check_model_samples(&model, 1, 7, &opts).expect("small enough to check");
        if !report.pass {
            bad.push(format!("{} (defaults):\n{report}", info.name));
        }
    }
    assert!(bad.is_empty(), "\n{}", bad.join("\n"));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, ..ProptestConfig::default() })]

    /// Both Jacobians of every force, entry by entry, and the declared pattern holds every
    /// entry the differences find (an undeclared entry would be dropped by the assembly).
    #[test]
    fn every_force_of_every_model_matches_central_differences(
        seed in any::<u64>(), scale in 0.0f64..0.25, t in 0.0f64..10.0
    ) {
        let bad = complaints(seed, scale, t, |r| failing(
            r,
            &[Check::Dfdy, Check::Dfdv, Check::OutsidePattern, Check::NotFinite, Check::Contract, Check::Invalid, Check::Skipped, Check::Definition],
            false,
        ));
        prop_assert!(bad.is_empty(), "\n{}", bad.join("\n"));
    }

}

proptest! {
    #![proptest_config(ProptestConfig { cases: SECONDARY_CASES, ..ProptestConfig::default() })]

    #[test]
    fn every_force_with_a_potential_is_minus_its_gradient_with_a_symmetric_stiffness_at_rest(
        seed in any::<u64>(), scale in 0.0f64..0.25
    ) {
        let bad = complaints(seed, scale, 0.0, |r| failing(r, &[Check::Gradient, Check::Symmetry], true));
        prop_assert!(bad.is_empty(), "\n{}", bad.join("\n"));
    }

    #[test]
    fn forces_that_declare_symmetric_jacobians_have_symmetric_jacobians(
        seed in any::<u64>(), scale in 0.0f64..0.25
    ) {
        let bad = complaints(seed, scale, 0.0, |r| failing(r, &[Check::DeclaredSymmetry], true));
        prop_assert!(bad.is_empty(), "\n{}", bad.join("\n"));
    }

    #[test]
    fn the_total_force_of_every_model_matches_central_differences(
        seed in any::<u64>(), scale in 0.0f64..0.25, t in 0.0f64..10.0
    ) {
        let bad = complaints(seed, scale, t, |r| if r.total.pass { vec![] } else { vec![r.total.to_string()] });
        prop_assert!(bad.is_empty(), "\n{}", bad.join("\n"));
    }
}

/// The checks of the inexact Jacobians are not vacuous: at the cloth's flat rest state every
/// clamp is inactive, so each inexact Jacobian has entries compared with the differences (and
/// the PSD ones their eigenvalues checked), and at random states some clamps are active.
#[test]
fn inexact_cloth_jacobians_are_compared_where_their_clamps_are_inactive() {
    let p: Vec<(String, String)> = [("n", "4"), ("definite", "true"), ("damping_jacobian", "bw")]
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    let model = models::build("cloth", &p).unwrap();
    let opts = JacobianCheckOptions::default();
    let at_rest = verify::check_model(&model, &model.y0, &model.v0, 0.0, &opts);
    assert!(at_rest.pass, "{at_rest}");
    for name in ["cloth stretch", "cloth shear", "cloth bend"] {
        let r = at_rest.forces.iter().find(|r| r.name == name).unwrap();
        assert!(!r.inexact.is_empty(), "{name} declares an inexact Jacobian");
        for c in &r.inexact {
            assert!(c.compared_entries > 0, "{name}: {c:?}");
            assert!(c.max_eigenvalue.is_some_and(|e| e <= opts.sym_tol), "{name}: {c:?}");
        }
    }
    let report = verify::check_model_samples(&model, 4, 11, &opts).unwrap();
    assert!(report.pass, "{report}");
    let skipped: usize = report.forces.iter().flat_map(|r| &r.inexact).map(|c| c.skipped_entries).sum();
    assert!(skipped > 0, "random states activate some clamps: {report}");
    assert!(report.notes.iter().filter(|n| n.contains("deliberately inexact")).count() >= 4, "{:#?}", report.notes);
}

#[test]
fn the_sampled_check_behind_the_cli_passes_for_every_model_and_serializes_to_json() {
    let opts = JacobianCheckOptions::default();
    let mut bad = Vec::new();
    for case in cases() {
        let Ok(model) = &case.model else {
            bad.push(format!("{}: does not build", case.label));
            continue;
        };
        let report = verify::check_model_samples(model, 4, 2024, &opts).expect("small models are checked");
        assert_eq!(report.states_checked, 5);
        assert_eq!(report.forces.len(), model.forces.len());
        let json = serde_json::to_value(&report).expect("reports serialize");
        assert_eq!(json["pass"], serde_json::Value::Bool(report.pass));
        assert_eq!(json["model"], serde_json::Value::String(model.name.clone()));
        if !report.pass {
            bad.push(format!("{}:\n{report}", case.label));
        }
    }
    assert!(bad.is_empty(), "\n{}", bad.join("\n"));
}
