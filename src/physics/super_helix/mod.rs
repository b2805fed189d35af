//! Super-Helices (Bertails, Audoly, Cani, Querleux, Leroy, Lévêque, *Super-Helices for Predicting
//! the Dynamics of Natural Hair*, SIGGRAPH 2006): a strand of `N` elements with piecewise-constant
//! twist and curvatures `q = (τ, κ₁, κ₂)` per element, whose centreline is a closed-form helix per
//! element chained from a clamped root.
//!
//! `M(q)·q̈ = −K·(q − q̄) − η·K·q̇ + Q_gravity + Q_drag + Q_inertia`, with
//! `K = ℓ·diag(GJ, EI₁, EI₂)` per element ([`crate::physics::forces::linear::LinearSprings`], one per
//! strand), `M(q)` from [`mass`] (the centreline's and the cross-section's rotary kinetic energy, so
//! positive definite at every `q`), the point-force fields and the velocity-quadratic inertia
//! terms from [`field`], the geometry from [`kinematics`], the element functions and their
//! derivatives in plain arithmetic from [`local`] (nested dual numbers, [`crate::linalg::nested_dual`], are the
//! tested reference), on [`crate::linalg::lanes`]`::Lanes<W>`: the strands of a bundle side by side (`W = 4`), or one
//! strand (`W = 1`).
//!
//! **How integrators treat `M(q)`.** Explicit and symplectic Euler solve `M(qₙ)·a = F` every step
//! (the mass is re-factorised since `depends_on_state()`). Backward Euler, semi-implicit,
//! implicit midpoint and BDF2 share the implicit stage, which freezes `M` at the step's start
//! state `qₙ` (the stage is `M(qₙ)·(v − v̂) = a·F(…)`); the state dependence of the inertia enters
//! through the velocity-quadratic force, with exact Jacobians. The first-order form refuses the
//! model (it needs a diagonal mass).

pub mod analytic;
pub mod field;
pub mod kinematics;
pub mod local;
pub mod mass;
