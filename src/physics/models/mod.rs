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
use crate::model::params::{ParamSpec, Params};
use crate::model::Model;

/// `1.0` if `b`, else `0.0` (for pattern counts of optional terms).
fn one_if(b: bool) -> f64 {
    if b {
        1.0
    } else {
        0.0
    }
}

/// A model's entry in the registry.
pub struct ModelInfo {
    pub name: &'static str,
    pub summary: &'static str,
    pub params: &'static [ParamSpec],
    pub build: fn(&Params) -> Result<Model>,
    /// Its size from the parameters alone, checked against the available memory before
    /// `build` allocates anything ([`Footprint`]).
    pub footprint: fn(&Params) -> Footprint,
    /// Overrides that make a small instance, for tests that loop over the catalogue.
    pub small: &'static [(&'static str, &'static str)],
}

/// Every model the testbed knows.
pub const CATALOGUE: &[ModelInfo] = &[
    ModelInfo {
        name: "oscillator",
        summary: oscillator::SUMMARY,
        params: &oscillator::SPECS,
        build: oscillator::build,
        footprint: oscillator::footprint,
        small: &[],
    },
    ModelInfo {
        name: "chain",
        summary: chain::SUMMARY,
        params: &chain::SPECS,
        build: chain::build,
        footprint: chain::footprint,
        small: &[("n", "4")],
    },
    ModelInfo {
        name: "cube",
        summary: cube::SUMMARY,
        params: &cube::SPECS,
        build: cube::build,
        footprint: cube::footprint,
        small: &[("n", "3")],
    },
    ModelInfo {
        name: "cloth",
        summary: cloth::SUMMARY,
        params: &cloth::SPECS,
        build: cloth::build,
        footprint: cloth::footprint,
        small: &[("n", "4")],
    },
    ModelInfo {
        name: "strand",
        summary: strand::SUMMARY,
        params: &strand::SPECS,
        build: strand::build,
        footprint: strand::footprint,
        small: &[("elements", "4")],
    },
    ModelInfo {
        name: "head",
        summary: head::SUMMARY,
        params: &head::SPECS,
        build: head::build,
        footprint: head::footprint,
        small: &[
            ("guides", "4"),
            ("elements", "4"),
            ("head_jacobian", "exact"),
            ("rod_hessian", "exact"),
            ("friction_jacobian", "exact"),
            ("hair_jacobian", "lagged"),
        ],
    },
];

/// A model's size computed from its parameters before it is built: what
/// [`build`] checks against the available memory ([`crate::memory`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Degrees of freedom (exact).
    pub dofs: f64,
    /// Jacobian pattern entries as declared: the mass's and every force's `∂F/∂y` and `∂F/∂ẏ`
    /// (duplicates counted; exactly [`pattern_entries`] of the built model).
    pub pattern: f64,
}

/// Bytes a run needs per degree of freedom: the state, velocities, forces, masses and the
/// integrator's and solvers' vectors (about 40 vectors of `f64`).
pub const BYTES_PER_DOF: f64 = 320.0;

/// Bytes a run needs per declared pattern entry: its `(row, col)` pair when collected (16) and
/// again in the assembly's union (16), the triplet value (8), the scatter map (8), the solver's
/// direct maps (8), the system matrix and the solver's copy of it (fewer entries than declared:
/// ≤ 16). Measured as peak resident size (`/usr/bin/time -v pbm simulate … --steps 2`) less the
/// program's own (4.6 MB, the oscillator), over the pattern entries: cloth 64² with `cg` 48 B
/// (5.99e6 entries, 283 MB), cloth 128² with `cg` 43 B (2.44e7, 1.02 GB), cube 12³ with `cg` 63 B
/// (1.70e6, 109 MB), Super-Helix 64 strands × 20 elements 63 B (6.99e5, 49 MB), head 300
/// guides 94 B (7.69e5, 77 MB, its contact grids included): 100 bounds them all. A solver's
/// factor is its own check (`crate::linalg::solvers`).
pub const BYTES_PER_ENTRY: f64 = 100.0;

impl Footprint {
    /// The estimated bytes of a run of the model (before its solver's factor).
    pub fn bytes(&self) -> f64 {
        BYTES_PER_DOF * self.dofs + BYTES_PER_ENTRY * self.pattern
    }
}

/// Entries of a built model's Jacobian patterns: the mass's and every force's `∂F/∂y` and `∂F/∂ẏ`.
pub fn pattern_entries(model: &Model) -> usize {
    let mut m = Vec::new();
    model.mass.pattern(&mut m);
    let mut total = m.len();
    for f in &model.forces {
        let (mut py, mut pv) = (Vec::new(), Vec::new());
        f.jacobian_pattern(&mut py, &mut pv);
        total += py.len() + pv.len();
    }
    total
}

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
pub fn build_within(
    name: &str,
    overrides: &[(String, String)],
    max_dofs: usize,
) -> Result<(Model, Vec<(String, String)>)> {
    // the full model is not built when its footprint already says it is too large
    if footprint(name, overrides)?.dofs <= max_dofs as f64 {
        let model = build(name, overrides)?;
        if model.ndof() <= max_dofs {
            return Ok((model, Vec::new()));
        }
    }
    let info = info(name)?;
    let counts: Vec<(String, String)> = info
        .small
        .iter()
        .filter(|(k, _)| {
            info.params.iter().any(|p| p.name == *k && matches!(p.kind, crate::model::params::ParamKind::Count { .. }))
        })
        .filter(|(k, _)| !overrides.iter().any(|(o, _)| o == k))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    if counts.is_empty() {
        return Ok((build(name, overrides)?, counts));
    }
    let mut shrunk = overrides.to_vec();
    shrunk.extend(counts.iter().cloned());
    Ok((build(name, &shrunk)?, counts))
}

/// The [`Footprint`] of model `name` with `overrides`, without building it.
pub fn footprint(name: &str, overrides: &[(String, String)]) -> Result<Footprint> {
    let info = info(name)?;
    Ok((info.footprint)(&Params::resolve(name, info.params, overrides)?))
}

/// Build model `name` with parameter overrides `key=value`, once its [`Footprint`] fits in the
/// available memory (else the one-line refusal naming both).
pub fn build(name: &str, overrides: &[(String, String)]) -> Result<Model> {
    let info = info(name)?;
    let params = Params::resolve(name, info.params, overrides)?;
    let f = (info.footprint)(&params);
    crate::memory::ensure_memory(|| format!("model '{name}' ({:.2e} dofs)", f.dofs), f.bytes())?;
    (info.build)(&params)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The footprint is computed from the parameters alone: exactly the built model's dofs and
    /// pattern entries (the memory estimate's inputs).
    #[test]
    fn footprints_match_the_built_models() {
        let cases: &[(&str, &[(&str, &str)])] = &[
            ("oscillator", &[]),
            ("chain", &[("n", "7")]),
            ("chain", &[("n", "7"), ("c", "0.3")]),
            ("cube", &[("n", "2")]),
            ("cube", &[("n", "5")]),
            ("cube", &[("n", "4"), ("c", "0")]),
            ("cloth", &[("n", "6")]),
            ("cloth", &[("n", "9"), ("scene", "drape")]),
            ("cloth", &[("n", "6"), ("definite", "true")]),
            ("cloth", &[("n", "7"), ("forces", "springs"), ("drag", "0")]),
            ("strand", &[("elements", "9")]),
            ("strand", &[("elements", "5"), ("damping", "0.5")]),
            ("strand", &[("kind", "super-helix"), ("elements", "4"), ("strands", "3")]),
            ("strand", &[("kind", "super-helix"), ("elements", "7"), ("damping", "1")]),
            ("head", &[("guides", "5"), ("elements", "4")]),
            ("head", &[("guides", "12"), ("elements", "6")]),
        ];
        for (name, p) in cases {
            let o: Vec<(String, String)> = p.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
            let f = footprint(name, &o).unwrap();
            let m = build(name, &o).unwrap();
            let entries = pattern_entries(&m) as f64;
            println!(
                "{name} {p:?}: dofs {} / {}, pattern {} / {entries} = {:.3}",
                f.dofs,
                m.ndof(),
                f.pattern,
                f.pattern / entries
            );
            assert_eq!(f.dofs, m.ndof() as f64, "{name} {p:?}");
            assert_eq!(f.pattern, entries, "{name} {p:?}");
        }
    }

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
            (
                "cloth",
                &[("n", "4"), ("scene", "drape"), ("definite", "true"), ("damping_jacobian", "bw"), ("mu", "0")],
                true,
            ),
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
                wrong.push(format!(
                    "{name} {p:?}: symmetric() = {}, was {symmetric} ({})",
                    m.symmetric(),
                    forces.join(", ")
                ));
            }
        }
        assert!(wrong.is_empty(), "{wrong:#?}");
    }
}
