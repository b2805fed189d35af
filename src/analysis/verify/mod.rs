//! Verification: checks that a model's code agrees with its mathematics, independently of any
//! integrator.
//!
//! * [`jacobian`]: every force's `∂F/∂y` and `∂F/∂ẏ` against central finite differences of its
//!   own `add_force`, the declared sparsity pattern against the entries the differences find,
//!   `F(y, 0, t) = −∇U(y)` for forces that report a potential, and the symmetry of `∂F/∂y`
//!   (at rest, for conservative forces; everywhere, for forces that declare `symmetric()`);
//!   Jacobians that are inexact by design against their own definition ([`InexactCheck`]).
//!   This backs `pbm check-jacobian` and the property tests in `tests/jacobians.rs`.

pub mod jacobian;

pub use jacobian::{
    check_force, check_model, check_model_samples, length_scale, random_state, sample_state, Check, Entry, ForceReport,
    InexactCheck, JacobianCheckOptions, JacobianKind, JacobianReport, WorstEntry,
};
