//! The model registry: every model by name, with its parameters, defaults and a builder.
//!
//! To add a model: write `models/<name>.rs` with a `SPECS` table and a `build(&Params)`, add it
//! to `CATALOGUE` below, and it is listed by `pbm list`, runnable by every integrator, and checked
//! by the Jacobian property tests (`tests/jacobians.rs` loops over the catalogue).

pub mod chain;
pub mod cloth;
pub mod cube;
pub mod head;
pub mod oscillator;
pub mod strand;
pub mod strand_super_helix;

use crate::error::{PbmError, Result};
use crate::model::Model;
use crate::params::{ParamSpec, Params};

/// A model's entry in the registry.
pub struct ModelInfo {
    pub name: &'static str,
    pub summary: &'static str,
    pub params: &'static [ParamSpec],
    pub build: fn(&Params) -> Result<Model>,
    /// Overrides that make a small instance, for tests that loop over the catalogue.
    pub small: &'static [(&'static str, &'static str)],
}

/// Every model the testbed knows.
pub const CATALOGUE: &[ModelInfo] = &[
    ModelInfo { name: "oscillator", summary: oscillator::SUMMARY, params: &oscillator::SPECS, build: oscillator::build, small: &[] },
    ModelInfo { name: "chain", summary: chain::SUMMARY, params: &chain::SPECS, build: chain::build, small: &[("n", "4")] },
    ModelInfo { name: "cube", summary: cube::SUMMARY, params: &cube::SPECS, build: cube::build, small: &[("n", "3")] },
    ModelInfo { name: "cloth", summary: cloth::SUMMARY, params: &cloth::SPECS, build: cloth::build, small: &[("n", "4")] },
    ModelInfo { name: "strand", summary: strand::SUMMARY, params: &strand::SPECS, build: strand::build, small: &[("elements", "4")] },
    ModelInfo { name: "head", summary: head::SUMMARY, params: &head::SPECS, build: head::build, small: &[("guides", "4"), ("elements", "4"), ("head_jacobian", "exact"), ("rod_hessian", "exact"), ("friction_jacobian", "exact"), ("hair_jacobian", "lagged")] },
];

/// The registry entry called `name`.
pub fn info(name: &str) -> Result<&'static ModelInfo> {
    CATALOGUE.iter().find(|m| m.name == name).ok_or_else(|| PbmError::UnknownName {
        kind: "model",
        name: name.to_string(),
        known: CATALOGUE.iter().map(|m| m.name).collect::<Vec<_>>().join(", "),
    })
}

/// Build the small test instance of a catalogue model.
pub fn build_small(info: &ModelInfo) -> Result<Model> {
    let p: Vec<(String, String)> = info.small.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    build(info.name, &p)
}

/// Build model `name` with `overrides`, and, if it has more than `max_dofs` degrees of freedom,
/// again with every count parameter that `overrides` does not set taken from the model's small
/// instance (`ModelInfo::small`: the same physics per element, fewer elements); the counts so
/// set are returned. What the dense Jacobian check (`pbm check-jacobian`) runs on.
pub fn build_within(name: &str, overrides: &[(String, String)], max_dofs: usize) -> Result<(Model, Vec<(String, String)>)> {
    let model = build(name, overrides)?;
    if model.ndof() <= max_dofs {
        return Ok((model, Vec::new()));
    }
    let info = info(name)?;
    let counts: Vec<(String, String)> = info
        .small
        .iter()
        .filter(|(k, _)| info.params.iter().any(|p| p.name == *k && matches!(p.kind, crate::params::ParamKind::Count { .. })))
        .filter(|(k, _)| !overrides.iter().any(|(o, _)| o == k))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    if counts.is_empty() {
        return Ok((model, counts));
    }
    let mut shrunk = overrides.to_vec();
    shrunk.extend(counts.iter().cloned());
    Ok((build(name, &shrunk)?, counts))
}

/// Build model `name` with parameter overrides `key=value`.
pub fn build(name: &str, overrides: &[(String, String)]) -> Result<Model> {
    let info = info(name)?;
    let params = Params::resolve(name, info.params, overrides)?;
    (info.build)(&params)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(name: &str, p: &[(&str, &str)]) -> Model {
        build(name, &p.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect::<Vec<_>>()).unwrap()
    }

    /// `Model::symmetric()` picks the solver `auto` uses (Cholesky or LU) and lets the
    /// lower-triangle solvers run at all. These are the catalogue configurations and their flags
    /// as they were while `Force::symmetric()` defaulted to `true`; every force now says so
    /// itself (the default is `false`), and none of these choices may change.
    #[test]
    fn catalogue_models_keep_their_symmetry_flags() {
        let cases: &[(&str, &[(&str, &str)], bool)] = &[
            ("oscillator", &[], true),
            ("oscillator", &[("c", "0.5")], true),
            ("chain", &[("n", "4")], true),
            ("chain", &[("n", "4"), ("c", "0.3")], false),
            ("cube", &[("n", "2")], false),
            ("cube", &[("n", "2"), ("c", "0"), ("mu", "0")], true),
            ("cloth", &[("n", "4")], false),
            ("cloth", &[("n", "4"), ("definite", "true"), ("damping_jacobian", "bw")], true),
            ("cloth", &[("n", "4"), ("definite", "true")], false),
            ("cloth", &[("n", "4"), ("damping_time", "0")], true),
            ("cloth", &[("n", "4"), ("damping_time", "0"), ("drag", "0")], true),
            ("cloth", &[("n", "4"), ("forces", "springs")], false),
            ("cloth", &[("n", "4"), ("forces", "springs"), ("damping_time", "0")], true),
            ("cloth", &[("n", "4"), ("scene", "drape"), ("definite", "true"), ("damping_jacobian", "bw"), ("mu", "0")], true),
            ("cloth", &[("n", "4"), ("scene", "drape"), ("definite", "true"), ("damping_jacobian", "bw")], false),
            ("strand", &[("elements", "4")], true),
            ("strand", &[("elements", "4"), ("damping", "0.3"), ("curvature", "30")], true),
            ("strand", &[("kind", "super-helix"), ("elements", "3")], false),
            ("head", &[("guides", "4"), ("elements", "4")], true),
            ("head", &[("guides", "4"), ("elements", "4"), ("rod_hessian", "exact"), ("head_jacobian", "exact")], true),
            ("head", &[("guides", "4"), ("elements", "4"), ("friction_jacobian", "exact")], false),
        ];
        let mut wrong = Vec::new();
        for (name, p, symmetric) in cases {
            let m = model(name, p);
            if m.symmetric() != *symmetric {
                let forces: Vec<String> = m.forces.iter().map(|f| format!("{}: {}", f.name(), f.symmetric())).collect();
                wrong.push(format!("{name} {p:?}: symmetric() = {}, was {symmetric} ({})", m.symmetric(), forces.join(", ")));
            }
        }
        assert!(wrong.is_empty(), "{wrong:#?}");
    }
}
