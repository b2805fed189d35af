//! Assembly of the Jacobians and of the implicit system matrix `A = α·M − β·∂F/∂ẏ − γ·∂F/∂y`.
//!
//! The pattern of every force (and of the mass) is collected once per run, the union is analysed
//! into one [`CscMatrix`], and scatter maps from each triplet to its value slot are precomputed,
//! so refilling the matrix each evaluation is a single pass with no search and no allocation.
//! Fixed degrees of freedom get identity rows and columns (elimination that keeps symmetry).

use crate::model::Model;
use crate::sparse::{CscMatrix, Triplets};
use std::ops::Range;

/// Jacobian and system-matrix storage for one model, built once per run.
pub struct Assembly {
    /// `∂F/∂y` of all forces, concatenated in force order.
    pub dfdy: Triplets,
    /// `∂F/∂ẏ` of all forces, concatenated in force order.
    pub dfdv: Triplets,
    /// The mass matrix entries.
    pub mass: Triplets,
    /// Each force's slice of `dfdy.values` and `dfdv.values`.
    pub force_ranges: Vec<(Range<usize>, Range<usize>)>,
    /// The system matrix (pattern = mass ∪ ∂F/∂y ∪ ∂F/∂ẏ ∪ diagonal).
    pub system: CscMatrix,
    map_y: Vec<usize>,
    map_v: Vec<usize>,
    map_m: Vec<usize>,
    /// Value slots of the system matrix in a fixed row or column: (slot, is diagonal).
    fixed_slots: Vec<(usize, bool)>,
    mass_filled: bool,
}

impl Assembly {
    /// Analyse the model's patterns (once per run).
    pub fn new(model: &Model) -> Assembly {
        let n = model.ndof();
        let (mut py, mut pv) = (Vec::new(), Vec::new());
        let mut force_ranges = Vec::with_capacity(model.forces.len());
        for f in &model.forces {
            let (y0, v0) = (py.len(), pv.len());
            f.jacobian_pattern(&mut py, &mut pv);
            force_ranges.push((y0..py.len(), v0..pv.len()));
        }
        let mut pm = Vec::new();
        model.mass.pattern(&mut pm);
        let all: Vec<(usize, usize)> = pm.iter().chain(&py).chain(&pv).copied().collect();
        let system = CscMatrix::from_pattern(n, &all);
        let map_y = system.scatter_map(&py);
        let map_v = system.scatter_map(&pv);
        let map_m = system.scatter_map(&pm);
        let mut fixed_slots = Vec::new();
        if model.has_fixed() {
            for j in 0..n {
                for k in system.col_ptr[j]..system.col_ptr[j + 1] {
                    let i = system.row_idx[k];
                    if model.fixed[i] || model.fixed[j] {
                        fixed_slots.push((k, i == j));
                    }
                }
            }
        }
        let tri = |p: Vec<(usize, usize)>| {
            let len = p.len();
            Triplets { pattern: p, values: vec![0.0; len] }
        };
        Assembly {
            dfdy: tri(py),
            dfdv: tri(pv),
            mass: tri(pm),
            force_ranges,
            system,
            map_y,
            map_v,
            map_m,
            fixed_slots,
            mass_filled: false,
        }
    }

    /// Evaluate every force's `∂F/∂y` and `∂F/∂ẏ` at `(y, ẏ, t)` into `dfdy`, `dfdv`.
    pub fn eval_jacobians(&mut self, model: &Model, y: &[f64], v: &[f64], t: f64) {
        for (f, (ry, rv)) in model.forces.iter().zip(&self.force_ranges) {
            f.jacobians(y, v, t, &mut self.dfdy.values[ry.clone()], &mut self.dfdv.values[rv.clone()]);
        }
    }

    /// Evaluate `M(y)` (only once if the mass does not depend on the state).
    pub fn eval_mass(&mut self, model: &Model, y: &[f64]) {
        if !self.mass_filled || model.mass.depends_on_state() {
            model.mass.fill(y, &mut self.mass.values);
            self.mass_filled = true;
        }
    }

    /// `system = α·M − β·∂F/∂ẏ − γ·∂F/∂y` from the last evaluations, with identity rows and
    /// columns for fixed degrees of freedom.
    pub fn assemble(&mut self, alpha: f64, beta: f64, gamma: f64) {
        let vals = &mut self.system.values;
        vals.iter_mut().for_each(|x| *x = 0.0);
        for (&slot, &m) in self.map_m.iter().zip(&self.mass.values) {
            vals[slot] += alpha * m;
        }
        if beta != 0.0 {
            for (&slot, &d) in self.map_v.iter().zip(&self.dfdv.values) {
                vals[slot] -= beta * d;
            }
        }
        if gamma != 0.0 {
            for (&slot, &k) in self.map_y.iter().zip(&self.dfdy.values) {
                vals[slot] -= gamma * k;
            }
        }
        for &(slot, diag) in &self.fixed_slots {
            vals[slot] = if diag { 1.0 } else { 0.0 };
        }
    }
}
