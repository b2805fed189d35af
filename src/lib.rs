//! pbm-testbed: a verification-focused testbed for the time integrators of physically based
//! animation. Models `M(y)·ÿ = F(y, ẏ, t)` are sums of small force types; integrators,
//! linear solvers and the driver loop are interchangeable, and every claim is measured.

pub mod error;
pub mod forces;
pub mod frenet;
pub mod hair;
pub mod mass;
pub mod model;
pub mod modes;
pub mod models;
pub mod params;
pub mod solvers;
pub mod sparse;

pub use error::{PbmError, Result};
pub use model::Model;
pub mod assembly;
pub mod integrators;
pub mod driver;
pub mod statics;
pub mod convergence;
pub mod stability;
pub mod super_helix;
pub mod output;
pub mod plot;
pub mod verify;
pub mod experiments;
pub mod obj;
pub mod drawing;
pub mod memory;
pub mod adaptive;
pub mod run_output;
pub mod render;
