//! The semi-implicit step in the course notes' first-order form, for verification: with
//! `x = [y; ẏ]` and `G(x) = [ẏ; M⁻¹F(y, ẏ)]`, solve `(I − h·∂G/∂x)·Δx = h·G(xₙ)` (2n unknowns),
//! `∂G/∂x = [[0, I], [M⁻¹·∂F/∂y, M⁻¹·∂F/∂ẏ]]`. Eliminating `Δy` gives exactly the Baraff–Witkin
//! system, so both forms must agree to round-off (tested). Needs a lumped (diagonal) mass.

use super::{Integrator, State, StepStats, Workspace};
use crate::error::{PbmError, Result};
use crate::linalg::solvers::{dense_lu::DenseLu, sparse_lu::SparseLu, LinearSolver};
use crate::linalg::sparse::CscMatrix;
use crate::model::Model;

/// The `2n×2n` system and its solver, built once per run by `prepare`.
pub struct FirstOrderSystem {
    matrix: CscMatrix,
    /// Dense LU up to 400 unknowns, sparse LU above (whose pivot-dependent fill may make it
    /// allocate on a later step: this form is for verification, not speed).
    solver: Box<dyn LinearSolver>,
    /// Slot of `(i, n+i)` for each `i`.
    top_right: Vec<usize>,
    map_y: Vec<usize>,
    map_v: Vec<usize>,
    /// Slots in the rows and columns of fixed dofs (both their `y` and `ẏ` unknowns):
    /// (slot, is diagonal). Pins are eliminated as in the velocity form.
    fixed_slots: Vec<(usize, bool)>,
    rhs: Vec<f64>,
    dx: Vec<f64>,
}

/// The first-order-form semi-implicit step (no settings).
#[derive(Debug, Clone, Copy, Default)]
pub struct SemiImplicitFirstOrder;

impl Integrator for SemiImplicitFirstOrder {
    fn name(&self) -> &'static str {
        "semi-implicit-first-order"
    }
    fn order(&self) -> u32 {
        1
    }
    fn implicit(&self) -> bool {
        true
    }

    fn prepare(&self, model: &Model, ws: &mut Workspace) -> Result<()> {
        if model.mass.lumped().is_none() {
            return Err(PbmError::InvalidSetting {
                what: "semi-implicit-first-order",
                requirement: "used with a model whose mass matrix is diagonal",
                value: model.name.clone(),
            });
        }
        let n = model.ndof();
        let mut entries: Vec<(usize, usize)> = (0..n).map(|i| (i, n + i)).collect();
        let ey: Vec<(usize, usize)> = ws.asm.dfdy.pattern.iter().map(|&(r, c)| (n + r, c)).collect();
        let ev: Vec<(usize, usize)> = ws.asm.dfdv.pattern.iter().map(|&(r, c)| (n + r, n + c)).collect();
        entries.extend(&ey);
        entries.extend(&ev);
        let matrix = CscMatrix::from_pattern(2 * n, &entries);
        let top_right = (0..n).map(|i| matrix.index_of(i, n + i).expect("in pattern")).collect();
        let map_y = matrix.scatter_map(&ey);
        let map_v = matrix.scatter_map(&ev);
        let pinned = |i: usize| model.fixed[i % n];
        let mut fixed_slots = Vec::new();
        for j in 0..2 * n {
            for k in matrix.col_ptr[j]..matrix.col_ptr[j + 1] {
                let i = matrix.row_idx[k];
                if pinned(i) || pinned(j) {
                    fixed_slots.push((k, i == j));
                }
            }
        }
        if !model.sliding.is_empty() {
            return Err(crate::error::PbmError::InvalidSetting {
                what: "integrator for a model with sliding constraints",
                requirement: "a velocity-form integrator (its own 2n×2n solve cannot filter them)",
                value: "semi-implicit-first-order".into(),
            });
        }
        let mut solver: Box<dyn LinearSolver> =
            if 2 * n <= 400 { Box::new(DenseLu::default()) } else { Box::new(SparseLu::default()) };
        solver.analyze(&matrix)?;
        ws.first_order = Some(FirstOrderSystem {
            matrix,
            solver,
            top_right,
            map_y,
            map_v,
            fixed_slots,
            rhs: vec![0.0; 2 * n],
            dx: vec![0.0; 2 * n],
        });
        Ok(())
    }

    fn step(&self, model: &Model, s: &mut State, h: f64, ws: &mut Workspace) -> Result<StepStats> {
        if ws.first_order.is_none() {
            self.prepare(model, ws)?;
        }
        let n = model.ndof();
        let m = model.mass.lumped().expect("checked by prepare");
        model.force(&s.y, &s.v, s.t, &mut ws.f);
        ws.asm.eval_jacobians(model, &s.y, &s.v, s.t);
        let fo = ws.first_order.as_mut().expect("prepared");
        let a = &mut fo.matrix;
        a.values.iter_mut().for_each(|x| *x = 0.0);
        for &d in &a.diag_idx {
            a.values[d] = 1.0;
        }
        for &slot in &fo.top_right {
            a.values[slot] = -h;
        }
        for ((&slot, &(r, _)), &val) in fo.map_y.iter().zip(&ws.asm.dfdy.pattern).zip(&ws.asm.dfdy.values) {
            a.values[slot] -= h * val / m[r];
        }
        for ((&slot, &(r, _)), &val) in fo.map_v.iter().zip(&ws.asm.dfdv.pattern).zip(&ws.asm.dfdv.values) {
            a.values[slot] -= h * val / m[r];
        }
        for &(slot, diag) in &fo.fixed_slots {
            a.values[slot] = if diag { 1.0 } else { 0.0 };
        }
        for i in 0..n {
            // a pinned dof moves with its fixed velocity: Δy = h·ẏ, Δẏ = 0
            fo.rhs[i] = h * s.v[i];
            fo.rhs[n + i] = if model.fixed[i] { 0.0 } else { h * ws.f[i] / m[i] };
        }
        fo.solver.factor(a)?;
        fo.solver.solve(a, &fo.rhs, &mut fo.dx)?;
        for i in 0..n {
            s.y[i] += fo.dx[i];
            s.v[i] += fo.dx[n + i];
        }
        s.advance(h);
        Ok(StepStats {
            force_evals: 1,
            jacobian_evals: 1,
            factorizations: 1,
            linear_solves: 1,
            newton_iterations: 1,
            ..StepStats::default()
        })
    }
}
