//! A linear spring and dashpot on one degree of freedom: `F = −k·(y − y_rest) − c·ẏ`,
//! `U = ½·k·(y − y_rest)²` (the oscillator's force).

use crate::linalg::sparse::TripletsRef;
use crate::model::assembly::SystemPart;
use crate::model::force::Force;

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

    /// One degree of freedom: 1×1 Jacobians.
    fn symmetric(&self) -> bool {
        true
    }
}

/// [`LinearSpring`]s on the consecutive dofs `first..first + k.len()` as one force, spring `i`
/// with `k[i]`, `c[i]`, `rest[i]` (a strand's `3N` springs: one force with one pass instead of
/// `3N` forces through the triplet path). Each entry gets the same sums as from its own
/// [`LinearSpring`] (tested bit for bit).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearSprings {
    pub first: usize,
    pub k: Vec<f64>,
    pub c: Vec<f64>,
    pub rest: Vec<f64>,
}

impl LinearSprings {
    fn dofs(&self) -> std::ops::Range<usize> {
        self.first..self.first + self.k.len()
    }

    /// `out += s·(∂F/∂y·xy + ∂F/∂ẏ·xv)`, per entry as the triplets' `out += s·value·x` (value
    /// `−k`, then `−c`).
    fn add_product(&self, s: f64, xy: &[f64], xv: &[f64], out: &mut [f64]) {
        let r = self.dofs();
        for ((((o, &xy), &xv), &k), &c) in
            out[r.clone()].iter_mut().zip(&xy[r.clone()]).zip(&xv[r]).zip(&self.k).zip(&self.c)
        {
            *o += s * -k * xy;
            *o += s * -c * xv;
        }
    }
}

impl Force for LinearSprings {
    fn name(&self) -> &str {
        "linear springs"
    }
    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        dfdy.extend(self.dofs().map(|d| (d, d)));
        dfdv.extend(self.dofs().map(|d| (d, d)));
    }
    fn add_force(&self, y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        let r = self.dofs();
        for ((((f, &y), &v), &k), (&c, &rest)) in
            f[r.clone()].iter_mut().zip(&y[r.clone()]).zip(&v[r]).zip(&self.k).zip(self.c.iter().zip(&self.rest))
        {
            *f += -k * (y - rest) - c * v;
        }
    }
    fn jacobians(&self, _y: &[f64], _v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        for (d, &k) in dfdy.iter_mut().zip(&self.k) {
            *d = -k;
        }
        for (d, &c) in dfdv.iter_mut().zip(&self.c) {
            *d = -c;
        }
    }
    fn potential(&self, y: &[f64]) -> Option<f64> {
        Some(
            y[self.dofs()]
                .iter()
                .zip(&self.k)
                .zip(&self.rest)
                .map(|((&y, &k), &rest)| 0.5 * k * (y - rest) * (y - rest))
                .sum(),
        )
    }
    fn add_jacobian_product(
        &self,
        _dfdy: TripletsRef<'_>,
        _dfdv: TripletsRef<'_>,
        s: f64,
        xy: &[f64],
        xv: &[f64],
        out: &mut [f64],
    ) {
        self.add_product(s, xy, xv, out);
    }
    /// The diagonal entries straight into the solver's storage, one pass for all the springs.
    fn add_force_and_system(
        &self,
        y: &[f64],
        v: &[f64],
        t: f64,
        f: Option<&mut [f64]>,
        part: &mut SystemPart<'_>,
    ) -> bool {
        if let Some(f) = f {
            self.add_force(y, v, t, f);
        }
        if let Some(p) = part.product.as_mut() {
            self.add_product(p.s, p.xy, p.xv, p.out);
        }
        part.add_y(0, &self.k, -1.0);
        part.add_v(0, &self.c, -1.0);
        true
    }

    /// Diagonal Jacobians `−k[i]`, `−c[i]` (one spring per dof).
    fn symmetric(&self) -> bool {
        true
    }
}
