//! The linearisation of a model's force about a state: `F(y, ẏ) = K·y + D·ẏ` with constant
//! `K = ∂F/∂y` and `D = ∂F/∂ẏ` (triplets). Used for linear stability analysis of perturbations.

use crate::linalg::sparse::Triplets;
use crate::model::force::Force;

/// `F = K·y + D·ẏ` with constant sparse `K`, `D`.
#[derive(Debug, Clone, PartialEq)]
pub struct Linearized {
    pub dfdy: Triplets,
    pub dfdv: Triplets,
}

impl Force for Linearized {
    fn name(&self) -> &str {
        "linearized"
    }
    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        dfdy.extend_from_slice(&self.dfdy.pattern);
        dfdv.extend_from_slice(&self.dfdv.pattern);
    }
    fn add_force(&self, y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        self.dfdy.mul_vec_add(1.0, y, f);
        self.dfdv.mul_vec_add(1.0, v, f);
    }
    fn jacobians(&self, _y: &[f64], _v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        dfdy.copy_from_slice(&self.dfdy.values);
        dfdv.copy_from_slice(&self.dfdv.values);
    }
    fn potential(&self, _y: &[f64]) -> Option<f64> {
        None
    }
    fn symmetric(&self) -> bool {
        false
    }
}
