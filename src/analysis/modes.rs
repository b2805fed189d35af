//! Natural frequencies of a model about a rest state: the generalized symmetric eigenproblem
//!
//! ```text
//! K·φ = ω²·M·φ,   K = −½(∂F/∂y + ∂F/∂yᵀ),   f = ω/(2π)
//! ```
//!
//! on the free degrees of freedom (fixed ones removed), solved densely by `M = L·Lᵀ` and the
//! symmetric eigenvalues of `L⁻¹·K·L⁻ᵀ` (nalgebra). For a verification test, e.g. a cantilever's
//! first bending mode against `f₁ = 1.8751²/(2π)·√(EI/(ρA·L⁴))`. Dense, so meant for models of a
//! few hundred unknowns.

use crate::error::{PbmError, Result};
use crate::model::assembly::Assembly;
use crate::model::Model;
use nalgebra::DMatrix;

/// Largest number of free unknowns [`natural_frequencies`] accepts (dense `O(n³)` work).
pub const MAX_DENSE: usize = 2000;

/// The natural frequencies (Hz, ascending) of `model` linearised about the state `y` at rest
/// (`ẏ = 0`, `t = 0`): all of them, one per free degree of freedom. A negative `ω²` (the state is
/// not a stable rest) is returned as a negative frequency `−√|ω²|/(2π)`.
pub fn natural_frequencies(model: &Model, y: &[f64]) -> Result<Vec<f64>> {
    let n = model.ndof();
    if y.len() != n {
        return Err(PbmError::DimensionMismatch { what: "rest state", expected: n, got: y.len() });
    }
    let free: Vec<usize> = (0..n).filter(|&i| !model.fixed[i]).collect();
    let m = free.len();
    if m > MAX_DENSE {
        return Err(PbmError::InvalidSetting {
            what: "natural frequencies",
            requirement: "at most 2000 free unknowns (dense eigen-solve)",
            value: m.to_string(),
        });
    }
    let mut position = vec![usize::MAX; n];
    for (k, &i) in free.iter().enumerate() {
        position[i] = k;
    }
    let zero = vec![0.0; n];
    let mut asm = Assembly::new(model);
    asm.eval_mass(model, y);
    asm.eval_jacobians(model, y, &zero, 0.0);
    let dense = |pattern: &[(usize, usize)], values: &[f64], sign: f64| {
        let mut a = DMatrix::<f64>::zeros(m, m);
        for (&(r, c), &v) in pattern.iter().zip(values) {
            let (pr, pc) = (position[r], position[c]);
            if pr != usize::MAX && pc != usize::MAX {
                a[(pr, pc)] += sign * v;
            }
        }
        a
    };
    let mass = dense(&asm.mass.pattern, &asm.mass.values, 1.0);
    let stiffness = dense(&asm.dfdy.pattern, &asm.dfdy.values, -1.0);
    let stiffness = (&stiffness + stiffness.transpose()) * 0.5;
    let mass = (&mass + mass.transpose()) * 0.5;
    let chol = mass.cholesky().ok_or_else(|| PbmError::SingularMass {
        model: model.name.clone(),
        reason: "not positive definite on the free degrees of freedom".into(),
    })?;
    let l = chol.l();
    // C = L⁻¹·K·L⁻ᵀ
    let lk = l.solve_lower_triangular(&stiffness).expect("Cholesky factor has a non-zero diagonal");
    let c = l.solve_lower_triangular(&lk.transpose()).expect("Cholesky factor has a non-zero diagonal");
    let c = (&c + c.transpose()) * 0.5;
    let eig = c.symmetric_eigenvalues();
    let mut f: Vec<f64> = eig.iter().map(|&w2| w2.signum() * w2.abs().sqrt() / (2.0 * std::f64::consts::PI)).collect();
    f.sort_by(f64::total_cmp);
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::models;

    #[test]
    fn oscillator_frequency_is_the_closed_form_omega_over_two_pi() {
        let over = [("k".to_string(), "100".to_string()), ("m".to_string(), "4".to_string())];
        let model = models::build("oscillator", &over).unwrap();
        let f = natural_frequencies(&model, &model.y0).unwrap();
        let want = (100.0f64 / 4.0).sqrt() / (2.0 * std::f64::consts::PI);
        assert_eq!(f.len(), 1);
        assert!((f[0] - want).abs() <= 1e-12 * want, "{f:?} against {want}");
    }

    /// The straight chain without gravity: `2n` transverse zero modes, and the `n` axial modes
    /// of a fixed–free spring chain, `ω_j = 2√(k/m)·sin((2j − 1)π/(2(2n + 1)))`.
    #[test]
    fn straight_chain_has_the_fixed_free_spring_chain_frequencies() {
        let (n, k, m) = (6usize, 100.0f64, 0.1f64);
        let over: Vec<(String, String)> = [("n", "6"), ("k", "100"), ("m", "0.1"), ("g", "0")]
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect();
        let model = models::build("chain", &over).unwrap();
        let f = natural_frequencies(&model, &model.y0).unwrap();
        let top = f.iter().cloned().fold(0.0, f64::max);
        let (zeros, axial): (Vec<f64>, Vec<f64>) = f.iter().partition(|&&x| x.abs() <= 1e-6 * top);
        assert_eq!(zeros.len(), 2 * n, "{f:?}");
        for (j, got) in axial.iter().enumerate() {
            let arg = (2 * j + 1) as f64 * std::f64::consts::PI / (2.0 * (2 * n + 1) as f64);
            let want = 2.0 * (k / m).sqrt() * arg.sin() / (2.0 * std::f64::consts::PI);
            assert!((got - want).abs() <= 1e-12 * top, "mode {j}: {got} against {want}");
        }
    }
}
