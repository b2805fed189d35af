//! The one error type of the library: every failure a user can cause or meet, with the numbers
//! that explain it and, in its message, what to change.

use thiserror::Error;

/// Everything that can go wrong in a run, a check or a solve.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PbmError {
    #[error("unknown {kind} '{name}'; known: {known}")]
    UnknownName { kind: &'static str, name: String, known: String },

    #[error("model '{model}' has no parameter '{key}'; its parameters are: {known}")]
    UnknownParameter { model: String, key: String, known: String },

    #[error("parameter '{key}' of model '{model}' is now '{now}'")]
    RenamedParameter { model: String, key: String, now: &'static str },

    #[error("parameter '{key}' of model '{model}': {reason} (got '{value}')")]
    InvalidParameter { model: String, key: String, value: String, reason: String },

    #[error("malformed --param '{given}': write it as key=value, e.g. k=100")]
    MalformedParameter { given: String },

    #[error("time step h must be positive and finite (got {}); pass e.g. --h 0.001", Short(*h))]
    NonPositiveStep { h: f64 },

    #[error("{what} must be {requirement} (got {value})")]
    InvalidSetting { what: &'static str, requirement: &'static str, value: String },

    #[error("the state became non-finite at step {step}, t = {}; the step h is probably beyond the integrator's stability limit: try a smaller --h or an implicit integrator", Short(*t))]
    NonFiniteState { t: f64, step: usize },

    #[error("Newton did not converge at t = {}: {iterations} iterations, residual {residual:.3e} (tolerance {tolerance:.3e}); try a smaller --h or a larger iteration cap", Short(*t))]
    NewtonDidNotConverge { t: f64, iterations: usize, residual: f64, tolerance: f64 },

    #[error("static equilibrium not found after {iterations} Newton iterations (residual {residual:.3e}, tolerance {tolerance:.3e}); the model may have no equilibrium (a free body under gravity) or need pins, or try a larger --newton-max-iterations")]
    NoEquilibrium { iterations: usize, residual: f64, tolerance: f64 },

    #[error("linear solver '{solver}' failed: {reason}; try a smaller --h, or another --solver (sparse-lu takes indefinite systems, dense-lu small ones)")]
    LinearSolveFailed { solver: &'static str, reason: String },

    #[error("the mass matrix M(y) of '{model}' is singular at this state ({reason}), so an explicit integrator cannot form M⁻¹F; use an implicit integrator (e.g. --integrator semi-implicit) or start where M(y) is regular (a curved super-helix strand)")]
    SingularMass { model: String, reason: String },

    #[error("conjugate gradients did not converge: {iterations} iterations, relative residual {residual:.3e}; the system may be indefinite: try --solver sparse-lu")]
    CgDidNotConverge { iterations: usize, residual: f64 },

    #[error("{what}: expected length {expected}, got {got}")]
    DimensionMismatch { what: &'static str, expected: usize, got: usize },

    #[error("the run blew up at step {step}, t = {}: the energy changed by {growth:.3e} times its initial scale (limit --max-energy-growth {limit:.3e}); try a smaller --h or an implicit integrator", Short(*t))]
    BlewUp { step: usize, t: f64, growth: f64, limit: f64 },

    #[error("interrupted at step {step}, t = {}; nothing was written", Short(*t))]
    Interrupted { step: usize, t: f64 },

    #[error("output folder '{path}' already holds files; pass --force to replace it whole, or choose another --out")]
    OutputNotEmpty { path: String },

    #[error("{what} needs an estimated {} of {resource} but {} is available", Bytes(*need), Bytes(*available))]
    TooLarge { what: String, resource: String, need: f64, available: f64 },

    #[error("i/o on '{path}': {reason}")]
    Io { path: String, reason: String },
}

/// A number in short form for messages: plain decimals for `10⁻⁴ ≤ |x| < 10⁶` (shortest
/// round-trip), else the exponent form `1.234e300` (never hundreds of digits).
#[derive(Debug, Clone, Copy)]
pub struct Short(pub f64);

impl std::fmt::Display for Short {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a == 0.0 || !a.is_finite() || (1e-4..1e6).contains(&a) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:.4e}", self.0)
        }
    }
}

/// The library's result type.
pub type Result<T> = std::result::Result<T, PbmError>;

/// Bytes in a short binary-prefixed form: `512 B`, `22.3 GiB`, `1.9 TiB`.
#[derive(Debug, Clone, Copy)]
pub struct Bytes(pub f64);

impl std::fmt::Display for Bytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        const UNITS: [&str; 9] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB", "ZiB", "YiB"];
        let (mut x, mut i) = (self.0, 0);
        while x >= 1024.0 && i + 1 < UNITS.len() {
            x /= 1024.0;
            i += 1;
        }
        match i {
            0 => write!(f, "{x:.0} B"),
            _ if x >= 1024.0 => write!(f, "{x:.2e} {}", UNITS[i]),
            _ => write!(f, "{x:.1} {}", UNITS[i]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_write_huge_and_tiny_numbers_in_exponent_form() {
        let e = PbmError::NonPositiveStep { h: -1e300 };
        assert!(e.to_string().contains("(got -1.0000e300)"), "{e}");
        assert_eq!(Short(0.016667).to_string(), "0.016667");
        assert_eq!(Short(1e-300).to_string(), "1.0000e-300");
        let e = PbmError::NewtonDidNotConverge { t: 1e300, iterations: 2, residual: 1.0, tolerance: 1e-9 };
        assert!(e.to_string().len() < 200, "{e}");
    }
}
