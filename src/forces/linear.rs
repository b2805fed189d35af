//! A linear spring and dashpot on one degree of freedom: `F = −k·(y − y_rest) − c·ẏ`,
//! `U = ½·k·(y − y_rest)²` (the oscillator's force).

use super::Force;

/// Linear spring `k` (N/m) and damper `c` (N·s/m) acting on degree of freedom `dof`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearSpring {
    pub dof: usize,
    pub k: f64,
    pub c: f64,
    pub rest: f64,
}

impl Force for LinearSpring {
    fn name(&self) -> &str {
        "linear spring"
    }
    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        dfdy.push((self.dof, self.dof));
        dfdv.push((self.dof, self.dof));
    }
    fn add_force(&self, y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        f[self.dof] += -self.k * (y[self.dof] - self.rest) - self.c * v[self.dof];
    }
    fn jacobians(&self, _y: &[f64], _v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        dfdy[0] = -self.k;
        dfdv[0] = -self.c;
    }
    fn potential(&self, y: &[f64]) -> Option<f64> {
        let s = y[self.dof] - self.rest;
        Some(0.5 * self.k * s * s)
    }
}
