//! Gravity, or any constant force: `F_i = w_i` on chosen degrees of freedom, `U = −Σ w_i·y_i`.

use crate::model::force::Force;

/// A constant force: weight `w` (N) on degree of freedom `dof`, for each listed pair.
#[derive(Debug, Clone, PartialEq)]
pub struct Gravity {
    loads: Vec<(usize, f64)>,
}

impl Gravity {
    /// `(0, 0, −g)` on particles whose `x` dofs are `dofs` with masses `masses`.
    pub fn on_particles(dofs: &[usize], masses: &[f64], g: f64) -> Gravity {
        Gravity { loads: dofs.iter().zip(masses).map(|(&i, &m)| (i + 2, -m * g)).collect() }
    }

    /// Arbitrary constant loads `(dof, force)`.
    pub fn loads(loads: Vec<(usize, f64)>) -> Gravity {
        Gravity { loads }
    }
}

impl Force for Gravity {
    fn name(&self) -> &str {
        "gravity"
    }
    fn jacobian_pattern(&self, _dfdy: &mut Vec<(usize, usize)>, _dfdv: &mut Vec<(usize, usize)>) {}
    fn add_force(&self, _y: &[f64], _v: &[f64], _t: f64, f: &mut [f64]) {
        for &(i, w) in &self.loads {
            f[i] += w;
        }
    }
    fn jacobians(&self, _y: &[f64], _v: &[f64], _t: f64, _dfdy: &mut [f64], _dfdv: &mut [f64]) {}
    fn potential(&self, y: &[f64]) -> Option<f64> {
        Some(-self.loads.iter().map(|&(i, w)| w * y[i]).sum::<f64>())
    }

    /// Both Jacobians are zero.
    fn symmetric(&self) -> bool {
        true
    }
}
