//! Mass-proportional damping of a rod: `Fₖ = −c·Mₖₖ·ẏₖ` on every listed dof (node positions as air
//! drag, twist angles as internal rotational damping), `c` in 1/s; no potential.

use crate::model::force::Force;

/// Linear damping `−cₖ·ẏₖ` on each listed `(dof, cₖ)` (cₖ in N·s/m or N·m·s).
#[derive(Debug, Clone, PartialEq)]
pub struct RodDamping {
    pub dofs: Vec<(usize, f64)>,
}

impl Force for RodDamping {
    fn name(&self) -> &str {
        "rod damping"
    }
    fn jacobian_pattern(&self, _dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        dfdv.extend(self.dofs.iter().map(|&(i, _)| (i, i)));
    }
    fn add_force(&self, _y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        for &(i, c) in &self.dofs {
            f[i] -= c * v[i];
        }
    }
    fn jacobians(&self, _y: &[f64], _v: &[f64], _t: f64, _dfdy: &mut [f64], dfdv: &mut [f64]) {
        for (slot, &(_, c)) in dfdv.iter_mut().zip(&self.dofs) {
            *slot = -c;
        }
    }
    fn potential(&self, _y: &[f64]) -> Option<f64> {
        None
    }

    /// `∂F/∂ẏ = −c·M` (diagonal), `∂F/∂y` zero.
    fn symmetric(&self) -> bool {
        true
    }
}
