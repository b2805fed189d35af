//! pbm-testbed: a verification-focused testbed for the time integrators of physically based
//! animation. Models `M(y)·ÿ = F(y, ẏ, t)` are sums of small force types; integrators,
//! linear solvers and the driver loop are interchangeable, and every claim is measured.
//!
//! # Layers
//!
//! The source tree is cut into layers, bottom to top. Each imports only from the layers below it
//! (a folder imports its own files freely; `#[cfg(test)]` modules may import anything), so no
//! two folders or loose files import each other, directly or around a cycle. `tests/layers.rs`
//! checks it.
//!
//! | layer | holds |
//! | --- | --- |
//! | 1. [`error`], [`memory`] | typed errors; the memory and disk budget |
//! | 2. [`linalg`] | sparse matrices, linear solvers, SIMD lanes, dual numbers, the sliding constraint |
//! | 3. [`model`] | [`Model`], the force trait, mass matrices, assembly, convergence scales, drawing, parameters |
//! | 4. [`physics`] | forces, the rod's constants, Frenet frames, Super-Helices, hair, the model registry |
//! | 5. [`time`] | integrators, the driver loop, adaptive stepping |
//! | 6. [`analysis`] | stability, statics, modes, the Jacobian checks |
//! | 7. [`io`] | CSV/JSON output, OBJ frames, run output, plots, rendering |
//! | 8. [`experiments`], the binaries | the measurements behind `reports/`; `pbm` and the experiment binaries |
//!
//! The old top-level names (`pbm_testbed::forces`, `pbm_testbed::solvers`, …) stay as
//! re-exports, for the binaries, tests, benches and examples; code inside the library uses the
//! layered paths.

pub mod error;
pub mod memory;

pub mod linalg;

pub mod model;

pub mod physics;

pub mod time;

pub mod analysis;

pub mod io;

pub mod experiments;

pub use error::{PbmError, Result};
pub use model::Model;

// The old top-level names, for the binaries, tests, benches and examples.
pub use analysis::{modes, stability, statics, verify};
pub use io::{obj, output, plot, render, run_output};
pub use linalg::{solvers, sparse};
pub use model::{assembly, convergence, drawing, mass, params};
pub use physics::{frenet, hair, models};
pub use time::{adaptive, driver, integrators};

/// The old `forces` path: [`physics::forces`], with the force trait of [`model::force`], the
/// contacts now in [`physics::hair`] and the dual numbers now in [`linalg::dual`].
pub mod forces {
    pub use crate::linalg::dual as rod_dual;
    pub use crate::model::force::*;
    pub use crate::physics::forces::*;
    pub use crate::physics::hair::{head_contact, strand_contact};
}

/// The old `super_helix` path: [`physics::super_helix`], with its lanes and nested dual numbers
/// now in [`linalg::lanes`] and [`linalg::nested_dual`].
pub mod super_helix {
    pub use crate::linalg::lanes;
    pub use crate::linalg::nested_dual as dual;
    pub use crate::physics::super_helix::*;
}
