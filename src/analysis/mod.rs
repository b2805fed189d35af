//! Layer 6, analysis: linear stability of the integrators ([`stability`]), static equilibria
//! ([`statics`]), vibration modes ([`modes`]) and the checks of a model's code against its
//! mathematics ([`verify`]). Imports only the layers below (up to `time`).

pub mod modes;
pub mod stability;
pub mod statics;
pub mod verify;
