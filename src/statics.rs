//! Static equilibrium `F(y, 0, 0) = 0` by Newton with a line search and a Levenberg-style shift
//! `(μ·M − ∂F/∂y)·Δy = F` that is raised when the stiffness is singular or indefinite (a chain
//! starting straight has no transverse stiffness) and lowered after each good step. For models
//! whose forces all have potentials the line search minimises the energy `U`, otherwise `‖F‖²`.

use crate::assembly::Assembly;
use crate::error::{PbmError, Result};
use crate::model::Model;
use crate::solvers;
use serde::Serialize;

/// Settings of the static solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticSettings {
    /// Converged when `‖F‖₂ ≤ abs_tol + rel_tol·‖F(y₀)‖₂` (N).
    pub abs_tol: f64,
    pub rel_tol: f64,
    pub max_iterations: usize,
}

impl Default for StaticSettings {
    fn default() -> Self {
        StaticSettings { abs_tol: 1e-9, rel_tol: 1e-11, max_iterations: 500 }
    }
}

/// An equilibrium and how it was found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Equilibrium {
    pub x: Vec<f64>,
    pub residual: f64,
    pub iterations: usize,
    pub potential_energy: f64,
}

fn free_norm(model: &Model, f: &[f64]) -> f64 {
    f.iter().zip(&model.fixed).filter(|(_, &fx)| !fx).map(|(v, _)| v * v).sum::<f64>().sqrt()
}

/// Solve for static equilibrium starting from the model's initial configuration.
pub fn solve(model: &Model, settings: &StaticSettings) -> Result<Equilibrium> {
    solve_from(model, &model.y0, settings)
}

/// Solve for static equilibrium starting from `y0` (pins stay where `y0` puts them).
pub fn solve_from(model: &Model, y0: &[f64], settings: &StaticSettings) -> Result<Equilibrium> {
    let n = model.ndof();
    let zero = vec![0.0; n];
    let conservative = model.forces.iter().all(|f| f.potential(y0).is_some());
    let merit = |y: &[f64], f: &mut [f64]| -> f64 {
        if conservative {
            model.potential_energy(y)
        } else {
            model.force(y, &zero, 0.0, f);
            model.zero_fixed(f);
            f.iter().map(|v| v * v).sum()
        }
    };
    let mut asm = Assembly::new(model);
    asm.eval_mass(model, y0);
    let mut solver = solvers::by_name("sparse-lu", false)?;
    solver.analyze(&asm.system)?;
    let mut y = y0.to_vec();
    let (mut f, mut dy, mut yt, mut ft) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    model.force(&y, &zero, 0.0, &mut f);
    model.zero_fixed(&mut f);
    let tol = settings.abs_tol + settings.rel_tol * free_norm(model, &f);
    let mass_scale = asm.mass.values.iter().cloned().fold(0.0, f64::max).max(f64::MIN_POSITIVE);
    let mut mu = 0.0f64;
    for iteration in 0..settings.max_iterations {
        let fnorm = free_norm(model, &f);
        if !fnorm.is_finite() {
            break;
        }
        if fnorm <= tol {
            return Ok(Equilibrium { x: y.clone(), residual: fnorm, iterations: iteration, potential_energy: model.potential_energy(&y) });
        }
        asm.eval_jacobians(model, &y, &zero, 0.0);
        let stiffness_scale = asm.dfdy.values.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12) / mass_scale;
        let phi0 = merit(&y, &mut ft);
        let mut accepted = false;
        for _attempt in 0..30 {
            asm.assemble(mu * stiffness_scale, 0.0, 1.0);
            let direction_ok = solver.factor(&asm.system).is_ok() && {
                dy.iter_mut().for_each(|x| *x = 0.0);
                solver.solve(&asm.system, &f, &mut dy).is_ok()
            } && dy.iter().all(|x| x.is_finite());
            let slope: f64 = dy.iter().zip(&f).map(|(a, b)| a * b).sum(); // −∇U·Δy
            if direction_ok && (!conservative || slope > 0.0) {
                let mut alpha = 1.0;
                for _ in 0..40 {
                    for i in 0..n {
                        yt[i] = y[i] + alpha * dy[i];
                    }
                    let phi = merit(&yt, &mut ft);
                    let decrease = if conservative { 1e-4 * alpha * slope } else { 1e-4 * alpha * phi0 };
                    if phi.is_finite() && phi <= phi0 - decrease.max(0.0) {
                        accepted = true;
                        break;
                    }
                    alpha *= 0.5;
                }
                if accepted {
                    break;
                }
            }
            mu = if mu == 0.0 { 1e-6 } else { mu * 10.0 };
        }
        if !accepted {
            // No progress is possible on the merit function: accept a plain Newton step if it at
            // least lowers the residual (round-off floor near the solution), else give up.
            asm.assemble(mu * stiffness_scale, 0.0, 1.0);
            let ok = solver.factor(&asm.system).is_ok() && solver.solve(&asm.system, &f, &mut dy).is_ok();
            for i in 0..n {
                yt[i] = y[i] + dy[i];
            }
            model.force(&yt, &zero, 0.0, &mut ft);
            model.zero_fixed(&mut ft);
            if !ok || free_norm(model, &ft) >= fnorm {
                return Err(PbmError::NoEquilibrium { iterations: iteration, residual: fnorm });
            }
        }
        std::mem::swap(&mut y, &mut yt);
        model.force(&y, &zero, 0.0, &mut f);
        model.zero_fixed(&mut f);
        mu = if mu < 1e-10 { 0.0 } else { mu / 10.0 };
    }
    Err(PbmError::NoEquilibrium { iterations: settings.max_iterations, residual: free_norm(model, &f) })
}
