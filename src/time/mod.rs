//! Layer 5, time: the time integrators ([`integrators`]), the driver loop that runs one over a
//! model ([`driver`]) and adaptive stepping ([`adaptive`]). Imports only the layers below
//! (`error`, `memory`, `linalg`, `model`, `physics`).

pub mod adaptive;
pub mod driver;
pub mod integrators;
