//! Linear air drag on particles: `Fᵢ = −cᵢ·ẋᵢ` (`cᵢ` in N·s/m), no potential.

use crate::model::force::Force;

/// Linear drag `−c·ẋ` on each listed particle `(x dof index, c)`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearDrag {
    pub particles: Vec<(usize, f64)>,
}

impl Force for LinearDrag {
    fn name(&self) -> &str {
        "air drag"
    }
    fn jacobian_pattern(&self, _dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        for &(i, _) in &self.particles {
            dfdv.extend((0..3).map(|r| (i + r, i + r)));
        }
    }
    fn add_force(&self, _y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        for &(i, c) in &self.particles {
            for r in 0..3 {
                f[i + r] -= c * v[i + r];
            }
        }
    }
    fn jacobians(&self, _y: &[f64], _v: &[f64], _t: f64, _dfdy: &mut [f64], dfdv: &mut [f64]) {
        for (k, &(_, c)) in self.particles.iter().enumerate() {
            dfdv[3 * k..3 * k + 3].fill(-c);
        }
    }
    fn potential(&self, _y: &[f64]) -> Option<f64> {
        None
    }

    /// `∂F/∂ẏ` is diagonal, `∂F/∂y` zero.
    fn symmetric(&self) -> bool {
        true
    }
}
