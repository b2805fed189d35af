//! When Newton's stage Jacobian `J = M − a·c_w·∂F/∂ẏ − a·c_y·∂F/∂y` is evaluated and factorised
//! (`--newton-jacobian`): at every iteration (full Newton, the default), once per step, or kept
//! with its factor across iterations and steps while the iteration contracts.
//!
//! With a kept factor `J₀` the correction `Δv = −J₀⁻¹·r(v)` is the chord (modified Newton)
//! iteration, which converges linearly with rate `‖I − J₀⁻¹·J(v*)‖` to the same root `r(v*) = 0`
//! (Kelley, *Iterative Methods for Linear and Nonlinear Equations*, SIAM 1995, §5.4; Hairer &
//! Wanner, *Solving ODEs II*, §IV.8, whose stiff codes keep `J` over steps the same way). A
//! correction with the kept factor is accepted only if it contracts:
//!
//! ```text
//! ‖r(v + Δv)‖ ≤ ½·‖r(v)‖   and   ‖Δv‖ ≤ ½·‖Δv_prev‖   (the previous correction of this step, if any)
//! ```
//!
//! otherwise it is undone and `J` is evaluated and factorised at `v` (a full Newton iteration with
//! its line search). The kept factor is dropped when the stage coefficients `(a·c_w, a·c_y)` change
//! (a new `h`, another stage of the integrator) and when anything else is factorised in the solver
//! (the mass alone for an explicit step). The stopping test is the same in every policy, so all
//! reach the full-Newton state to the Newton tolerance. The semi-implicit step is one linearised
//! iteration by definition and always takes a fresh Jacobian.

use crate::error::{PbmError, Result};

/// When the stage Jacobian is refreshed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum JacobianPolicy {
    /// Evaluate and factorise at every Newton iteration (full Newton).
    #[default]
    EveryIteration,
    /// At the first iteration of each step (the linearised one), then keep it for the step's
    /// chord iterations while they contract.
    EveryStep,
    /// Keep the Jacobian and its factor across iterations and steps while the chord iterations
    /// contract and the stage coefficients stay the same.
    Reuse,
}

/// The largest ratio `‖r(v + Δv)‖ / ‖r(v)‖` (and `‖Δv‖ / ‖Δv_prev‖`) a correction with a kept
/// factor may leave.
pub const CONTRACTION: f64 = 0.5;

impl JacobianPolicy {
    /// The names it is selected by.
    pub const NAMES: [&'static str; 3] = ["every-iteration", "every-step", "reuse"];

    /// The policy called `name`.
    pub fn parse(name: &str) -> Result<JacobianPolicy> {
        match name {
            "every-iteration" => Ok(JacobianPolicy::EveryIteration),
            "every-step" => Ok(JacobianPolicy::EveryStep),
            "reuse" => Ok(JacobianPolicy::Reuse),
            _ => Err(PbmError::UnknownName {
                kind: "Newton Jacobian policy",
                name: name.to_string(),
                known: Self::NAMES.join(", "),
            }),
        }
    }

    /// The name it is selected by.
    pub fn name(self) -> &'static str {
        match self {
            JacobianPolicy::EveryIteration => "every-iteration",
            JacobianPolicy::EveryStep => "every-step",
            JacobianPolicy::Reuse => "reuse",
        }
    }
}

/// What the solver's current factor is the factor of (kept in the [`Workspace`](super::Workspace)).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KeptFactor {
    /// The stage coefficients `(a·c_w, a·c_y)` of the factorised stage Jacobian; `None` when the
    /// solver holds anything else (or nothing).
    coeffs: Option<(f64, f64)>,
}

impl KeptFactor {
    /// Whether the solver holds a stage Jacobian factorised with exactly these coefficients.
    pub fn matches(&self, coeffs: (f64, f64)) -> bool {
        self.coeffs == Some(coeffs)
    }
    /// The solver now holds the stage Jacobian with these coefficients.
    pub fn set(&mut self, coeffs: (f64, f64)) {
        self.coeffs = Some(coeffs);
    }
    /// The solver holds something else (or a failed factorisation).
    pub fn clear(&mut self) {
        self.coeffs = None;
    }
}

/// Whether a correction with a kept factor contracts enough to keep it: the residual and the
/// correction both at most [`CONTRACTION`] times their predecessors (`dv_prev = ∞`: no
/// predecessor). False for non-finite values.
pub fn contracts(r_new: f64, r_old: f64, dv: f64, dv_prev: f64) -> bool {
    r_new <= CONTRACTION * r_old
        && (dv_prev == f64::INFINITY || dv <= CONTRACTION * dv_prev)
        && r_new.is_finite()
        && dv.is_finite()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_refused() {
        for n in JacobianPolicy::NAMES {
            assert_eq!(JacobianPolicy::parse(n).unwrap().name(), n);
        }
        assert_eq!(JacobianPolicy::default(), JacobianPolicy::EveryIteration);
        let e = JacobianPolicy::parse("sometimes").unwrap_err().to_string();
        assert!(e.contains("every-iteration, every-step, reuse"), "{e}");
    }

    #[test]
    fn a_correction_must_halve_both_the_residual_and_the_step() {
        assert!(contracts(0.5, 1.0, 0.5, 1.0));
        assert!(!contracts(0.51, 1.0, 0.1, 1.0));
        assert!(!contracts(0.1, 1.0, 0.51, 1.0));
        assert!(contracts(0.1, 1.0, 7.0, f64::INFINITY), "the first correction has no predecessor");
        assert!(!contracts(f64::NAN, 1.0, 0.1, 1.0));
    }

    #[test]
    fn a_kept_factor_matches_only_its_own_coefficients() {
        let mut k = KeptFactor::default();
        assert!(!k.matches((1e-3, 1e-6)));
        k.set((1e-3, 1e-6));
        assert!(k.matches((1e-3, 1e-6)));
        assert!(!k.matches((2e-3, 4e-6)));
        k.clear();
        assert!(!k.matches((1e-3, 1e-6)));
    }
}
