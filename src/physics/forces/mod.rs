//! Forces: the physics of a model, one small type per file.
//!
//! A model's force is the sum `F(y, ẏ, t) = Σ Fᵢ(y, ẏ, t)`. Each force adds its part into the
//! global force vector and writes its Jacobians `∂Fᵢ/∂y` and `∂Fᵢ/∂ẏ` as values in a fixed list of
//! `(row, col)` positions that it declares once (`jacobian_pattern`). The assembly concatenates
//! all patterns, analyses the union once per run, and refills values every evaluation.
//!
//! Every force implements [`crate::model::force::Force`] (the trait lives in the model layer, so
//! the model and its assembly know no force type); the hair's contact forces are in
//! [`crate::physics::hair`] ([`head_contact`](crate::physics::hair::head_contact),
//! [`strand_contact`](crate::physics::hair::strand_contact)) beside the broad phase they use, and
//! the rods' dual numbers in [`crate::linalg::dual`]. These files import only `linalg`, `model`
//! and the layers below.
//!
//! To add a force: copy `spring.rs`, change the physics, and add it to the property test in
//! `tests/jacobians.rs` (it checks both Jacobians against central finite differences and, where
//! `potential` is given, `F = −∇U` and the symmetry of `∂F/∂y`).

pub mod cloth_bend;
pub mod cloth_shear;
pub mod cloth_stretch;
pub mod cloth_triangle;
pub mod contact;
pub mod drag;
pub mod gravity;
pub mod linear;
pub mod linearized;
pub mod rod_analytic;
pub mod rod_bend_twist;
pub mod rod_damping;
pub mod rod_elastic;
pub mod sphere_contact;
pub mod spring;
