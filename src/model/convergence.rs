//! Unit-free stopping tests for Newton solves (statics and every implicit stage).
//!
//! A residual is small only against the problem's own scale, never against a bare number: a real
//! hair's whole load is nanonewtons, a stiff rod's round-off is above any fixed `1e-9`. Two
//! measures, both scaling with the forces:
//!
//! ```text
//! S(y, ẏ)     = ‖ Σᵢ |Fᵢ(y, ẏ, t)| ‖₂                      the force scale (free dofs)
//! floor(y, ẏ) = ‖ F(y + δ, ẏ, t) − F(y, ẏ, t) ‖₂ + 32ε·S,   δⱼ = ±32ε·|yⱼ| (fixed pseudo-random signs)
//! ```
//!
//! `S` sums the magnitudes of the forces' separate contributions, so a balanced state (gravity
//! held by elasticity) keeps the scale of its loads; `floor` is what a few units of round-off in
//! the configuration do to the force, the level below which no residual can be resolved (a stiff
//! spring's `k·ε·|x|`). A solve has converged when `‖r‖ ≤ abs_tol + max(rel_tol·S, floor)`;
//! multiplying every force by any constant multiplies `‖r‖`, `S` and `floor` alike, so the answer
//! does not depend on units.

use crate::model::Model;

/// Relative size of the configuration perturbation that estimates the round-off floor: 32 ulps,
/// since a force's own rounding can exceed what a few ulps of `y` do (a spring's `k·(|d| − L)`
/// loses the digits `|d|` shares with `L`; a 10 cm rod of 80 elements stalls at 1.7× the
/// 8-ulp estimate).
const ULPS: f64 = 32.0 * f64::EPSILON;

/// Buffers and per-force row lists for [`Self::scale`] and [`Self::floor`]; built once per run,
/// allocation-free after.
pub struct ForceScale {
    /// Rows each force may write (from its declared Jacobian patterns); `None`: all rows (a force
    /// with no Jacobian, e.g. gravity).
    rows: Vec<Option<Vec<usize>>>,
    scratch: Vec<f64>,
    sum: Vec<f64>,
    perturbed: Vec<f64>,
}

impl ForceScale {
    /// Row lists of every force of `model`.
    pub fn new(model: &Model) -> ForceScale {
        let n = model.ndof();
        let rows = model
            .forces
            .iter()
            .map(|f| {
                let (mut py, mut pv) = (Vec::new(), Vec::new());
                f.jacobian_pattern(&mut py, &mut pv);
                if py.is_empty() && pv.is_empty() {
                    return None;
                }
                let mut r: Vec<usize> = py.iter().chain(&pv).map(|&(r, _)| r).collect();
                r.sort_unstable();
                r.dedup();
                Some(r)
            })
            .collect();
        ForceScale { rows, scratch: vec![0.0; n], sum: vec![0.0; n], perturbed: vec![0.0; n] }
    }

    /// `S = ‖Σᵢ |Fᵢ(y, ẏ, t)|‖₂` over the free degrees of freedom.
    pub fn scale(&mut self, model: &Model, y: &[f64], v: &[f64], t: f64) -> f64 {
        self.sum.fill(0.0);
        self.scratch.fill(0.0);
        for (force, rows) in model.forces.iter().zip(&self.rows) {
            force.add_force(y, v, t, &mut self.scratch);
            match rows {
                Some(rows) => {
                    for &r in rows {
                        self.sum[r] += self.scratch[r].abs();
                        self.scratch[r] = 0.0;
                    }
                }
                None => {
                    for (s, x) in self.sum.iter_mut().zip(self.scratch.iter_mut()) {
                        *s += x.abs();
                        *x = 0.0;
                    }
                }
            }
        }
        model.zero_fixed(&mut self.sum);
        self.sum.iter().map(|x| x * x).sum::<f64>().sqrt()
    }

    /// `‖F(y + δ) − F(y)‖₂ + 32ε·scale`, `δⱼ = ±32ε·|yⱼ|`: the force's round-off floor at `(y, ẏ, t)`
    /// (free dofs), given `f = F(y, ẏ, t)` and the force scale `scale`.
    pub fn floor(&mut self, model: &Model, y: &[f64], v: &[f64], t: f64, f: &[f64], scale: f64) -> f64 {
        for (j, (p, &x)) in self.perturbed.iter_mut().zip(y).enumerate() {
            *p = x + sign(j) * ULPS * x.abs();
        }
        model.force(&self.perturbed, v, t, &mut self.scratch);
        for (d, &f) in self.scratch.iter_mut().zip(f) {
            *d -= f;
        }
        model.zero_fixed(&mut self.scratch);
        let noise = self.scratch.iter().map(|x| x * x).sum::<f64>().sqrt();
        self.scratch.fill(0.0);
        noise + ULPS * scale
    }
}

/// A fixed pseudo-random sign per index (so that a uniform stretch does not cancel in the floor).
fn sign(j: usize) -> f64 {
    let h = (j as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 63;
    if h == 0 {
        1.0
    } else {
        -1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::models;

    /// `scale` reads only the rows each force declares: on every catalogue model it equals the
    /// plain sum over forces of `|Fᵢ|` evaluated into a zeroed full vector each.
    #[test]
    fn force_scale_by_declared_rows_equals_the_full_sum_on_every_model() {
        for info in models::CATALOGUE {
            let model = models::build_small(info).unwrap();
            let n = model.ndof();
            let y: Vec<f64> = model.y0.iter().enumerate().map(|(i, &x)| x + 1e-3 * (i as f64 * 1.3).sin()).collect();
            let v: Vec<f64> = (0..n).map(|i| 0.1 * (i as f64 * 0.7).cos()).collect();
            let mut want = vec![0.0; n];
            for force in &model.forces {
                let mut f = vec![0.0; n];
                force.add_force(&y, &v, 0.0, &mut f);
                for (w, x) in want.iter_mut().zip(&f) {
                    *w += x.abs();
                }
            }
            model.zero_fixed(&mut want);
            let want = want.iter().map(|x| x * x).sum::<f64>().sqrt();
            let got = ForceScale::new(&model).scale(&model, &y, &v, 0.0);
            assert!((got - want).abs() <= 1e-14 * want, "{}: {got} against {want}", info.name);
        }
    }

    /// A spring of stiffness `k` at position `x` has the floor `64·k·ε·|x|` (the perturbation's
    /// `32ε·|x|` times `k`, plus `32ε` of the force scale `k·|x|`).
    #[test]
    fn floor_of_a_linear_spring_is_64_k_epsilon_x() {
        let over = [("k".to_string(), "1e6".to_string()), ("x0".to_string(), "0.5".to_string())];
        let model = models::build("oscillator", &over).unwrap();
        let mut fs = ForceScale::new(&model);
        let (y, v) = (model.y0.clone(), vec![0.0]);
        let mut f = vec![0.0];
        model.force(&y, &v, 0.0, &mut f);
        let s = fs.scale(&model, &y, &v, 0.0);
        let floor = fs.floor(&model, &y, &v, 0.0, &f, s);
        // linear: F(y + δ) − F(y) = −k·δ exactly, |δ| = 32ε·|x|, plus 32ε·S with S = k·|x|
        let kex = 1e6 * f64::EPSILON * 0.5;
        let want = 64.0 * kex;
        // F(y + δ) − F(y) is a difference of two forces of size k·|x|, each rounded to its ulp
        assert!((floor - want).abs() <= 2.0 * kex, "floor {floor:e} against 64·k·ε·|x| = {want:e}");
    }
}
