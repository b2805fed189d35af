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

/// Build model `name` with parameter overrides `key=value`.
pub fn build(name: &str, overrides: &[(String, String)]) -> Result<Model> {
    let info = info(name)?;
    let params = Params::resolve(name, info.params, overrides)?;
    (info.build)(&params)
}
