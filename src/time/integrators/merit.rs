//! What a damped Newton step `v + α·Δv` of the implicit stage must decrease: the residual norm
//! (Armijo) or the stage's incremental potential (an approximate Wolfe test on its slope).
//!
//! ```text
//! residual:  ‖r(v + αΔv)‖ ≤ (1 − c₁·α)·‖r(v)‖
//! energy:    φ'(α) ≤ (2c₁ − 1)·φ'(0),   φ(α) = Φ(v + αΔv),  φ'(α) = r(v + αΔv)·Δv,   c₁ = 10⁻⁴
//! ```
//!
//! For conservative forces `F = −∇U` the stage residual `r = M(v − v̂) − a·F(ŷ + c_y·v, …)` is
//! the gradient of `Φ(v) = ½‖v − v̂‖²_M + (a/c_y)·U(ŷ + c_y·v)` (backward Euler: `a = c_y = h`,
//! the incremental potential of optimisation-based time stepping, Gast et al., *Optimization
//! Integrator for Large Time Steps*, TVCG 2015); a Rayleigh damping adds its dissipation
//! potential. The energy test is Hager & Zhang's approximate Wolfe condition (SIAM J. Optim. 16,
//! 2005): the trapezoid estimate `φ(α) − φ(0) ≈ α/2·(φ'(0) + φ'(α))`, exact for a
//! quadratic `φ`, put into Armijo's test. It needs only residuals, no potentials.
//!
//! Why it matters: on a stiff spring (a rod's stretch) a step along the linearised rotation
//! lengthens the edge by `O(α²·|Δx|²/ℓ)`, which raises `‖r‖` by `h·k·O(α²)` but `Φ` only by
//! `k·O(α⁴)`. Armijo on `‖r‖` then takes `α ≈ 10⁻²` (12 straight guides on the head at
//! h = 1/60: residual 4.9e-6 after 25 iterations), while the energy test takes full steps and
//! converges in 11 iterations at the first step.
//!
//! The energy test needs a descent direction (`φ'(0) < 0`): Newton's `Δv = −J⁻¹·r` is one when
//! the stage Jacobian `J` is symmetric positive definite. A step whose `φ'(0) ≥ 0` (an
//! indefinite `J`) falls back to the residual test; `auto` picks `energy` only when every force
//! allows it ([`crate::model::force::Force::energy_merit`]: symmetric Jacobians, so `r` is a gradient
//! field as far as the solve can see, or the head's penalty contacts with exact friction, whose
//! asymmetry is friction's dependence on the frozen contact), so models with damped springs or
//! the ground's exact friction (the chain, the cube) keep Armijo on `‖r‖`.

use crate::error::{PbmError, Result};
use crate::model::Model;

/// Armijo's sufficient-decrease constant `c₁`.
const C1: f64 = 1e-4;

/// The quantity a Newton line search decreases (`--newton-merit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Merit {
    /// Armijo's test on `‖r‖₂`.
    Residual,
    /// The approximate Wolfe test on the slope of the incremental potential.
    Energy,
    /// `energy` when every force allows it ([`crate::model::force::Force::energy_merit`]), else
    /// `residual` (the default).
    Auto,
}

impl Merit {
    /// The names it is selected by.
    pub const NAMES: [&'static str; 3] = ["auto", "residual", "energy"];

    /// The merit called `name`.
    pub fn parse(name: &str) -> Result<Merit> {
        match name {
            "auto" => Ok(Merit::Auto),
            "residual" => Ok(Merit::Residual),
            "energy" => Ok(Merit::Energy),
            _ => Err(PbmError::UnknownName {
                kind: "Newton merit",
                name: name.to_string(),
                known: Merit::NAMES.join(", "),
            }),
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Merit::Auto => "auto",
            Merit::Residual => "residual",
            Merit::Energy => "energy",
        }
    }

    /// `auto` made concrete for `model`.
    pub fn resolve(self, model: &Model) -> Merit {
        match self {
            Merit::Auto if model.energy_merit() => Merit::Energy,
            Merit::Auto => Merit::Residual,
            m => m,
        }
    }
}

/// Armijo's test on the residual norm at the trial `α`.
pub fn residual_decreases(trial: f64, rnorm: f64, alpha: f64) -> bool {
    trial.is_finite() && trial <= (1.0 - C1 * alpha) * rnorm
}

/// The approximate Wolfe test: `slope = r(v + αΔv)·Δv` against `slope0 = r(v)·Δv < 0`.
pub fn energy_decreases(trial: f64, slope: f64, slope0: f64) -> bool {
    trial.is_finite() && slope <= (2.0 * C1 - 1.0) * slope0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_an_unknown_name_is_a_typed_error() {
        for n in Merit::NAMES {
            assert_eq!(Merit::parse(n).unwrap().name(), n);
        }
        assert!(matches!(Merit::parse("armijo"), Err(PbmError::UnknownName { kind: "Newton merit", .. })));
    }

    /// `auto` keeps Armijo on `‖r‖` where the stability experiment runs (a damped chain, the cube
    /// with friction: non-symmetric Jacobians) and takes the energy on the head and the undamped chain.
    #[test]
    fn auto_is_energy_for_symmetric_jacobians_and_the_heads_contacts() {
        let build = |name: &str, p: &[(&str, &str)]| {
            let o: Vec<(String, String)> = p.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
            crate::physics::models::build(name, &o).unwrap()
        };
        assert_eq!(Merit::Auto.resolve(&build("chain", &[("c", "0.5")])), Merit::Residual);
        assert_eq!(Merit::Auto.resolve(&build("cube", &[])), Merit::Residual);
        assert_eq!(Merit::Auto.resolve(&build("chain", &[])), Merit::Energy);
        assert_eq!(Merit::Auto.resolve(&build("head", &[("guides", "3")])), Merit::Energy);
        // the head's exact friction is not symmetric, but its contacts allow the energy merit
        let exact = build("head", &[("guides", "3"), ("friction_jacobian", "exact")]);
        assert!(!exact.symmetric());
        assert_eq!(Merit::Auto.resolve(&exact), Merit::Energy);
        assert_eq!(Merit::Residual.resolve(&build("chain", &[])), Merit::Residual);
    }

    /// On `φ(α) = ½·q·(α − α*)²` (`φ'(0) = −q·α*`) the test accepts exactly `α ≤ 2(1 − c₁)·α*`,
    /// Armijo's range on the function itself.
    #[test]
    fn the_energy_test_is_armijo_on_a_quadratic() {
        let (q, star) = (3.0, 0.4);
        let slope = |a: f64| q * (a - star);
        let phi = |a: f64| 0.5 * q * (a - star) * (a - star);
        for k in 1..200 {
            let a = k as f64 * 0.005;
            let armijo = phi(a) - phi(0.0) <= C1 * a * slope(0.0);
            assert_eq!(energy_decreases(1.0, slope(a), slope(0.0)), armijo, "α = {a}");
        }
        assert!(!energy_decreases(f64::NAN, -1.0, -1.0));
    }
}
