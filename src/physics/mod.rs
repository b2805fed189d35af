//! Layer 4, physics: the force types ([`forces`]), the discrete elastic rod's constants and dof
//! layout ([`rod`]), Frenet frames ([`frenet`]), Super-Helices ([`super_helix`]), a head of hair
//! with its contacts ([`hair`]) and the model registry that builds every model from them
//! ([`models`]). Imports only the layers below (`error`, `memory`, `linalg`, `model`). Inside,
//! bottom to top: `rod`, `frenet` and `forces` (none imports another), `super_helix`, `hair`
//! (its contact forces and scene included), `models`; each imports only the parts below it.

pub mod forces;
pub mod frenet;
pub mod hair;
pub mod models;
pub mod rod;
pub mod super_helix;
