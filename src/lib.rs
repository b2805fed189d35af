//! pbm-testbed: a verification-focused testbed for the time integrators of physically based
//! animation. Models `M(y)·ÿ = F(y, ẏ, t)` are sums of small force types; integrators,
//! linear solvers and the driver loop are interchangeable, and every claim is measured.

pub mod error;
pub mod forces;
pub mod frenet;
pub mod hair;
pub mod mass;
pub mod model;
pub mod models;
pub mod modes;
pub mod params;
pub mod solvers;
pub mod sparse;

pub use error::{PbmError, Result};
pub use model::Model;
pub mod adaptive;
pub mod assembly;
pub mod convergence;
pub mod drawing;
pub mod driver;
pub mod experiments;
pub mod integrators;
pub mod memory;
pub mod obj;
pub mod output;
pub mod plot;
pub mod render;
pub mod run_output;
pub mod stability;
pub mod statics;
pub mod super_helix;
pub mod verify;
