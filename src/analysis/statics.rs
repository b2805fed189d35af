//! Static equilibrium `F(y, 0, 0) = 0` by Newton with a line search and a Levenberg-style shift
//! `(μ·M − ∂F/∂y)·Δy = F` that is raised when the stiffness is singular or indefinite (a chain
//! starting straight has no transverse stiffness) and lowered after each good step. For models
//! whose forces all have potentials the line search minimises the energy `U`, otherwise `‖F‖²`.
//!
//! Converged when `‖F(y)‖₂ ≤ abs_tol + rel_tol·S(y)` with the force scale `S` of
//! [`crate::model::convergence`], or, once Newton stalls (the residual falls by less than half in an
//! iteration), when `‖F(y)‖₂ ≤ abs_tol + floor(y)`, the round-off floor (an estimate: after five
//! stalled iterations in a row, within ten times it): both scale with the
//! forces, so a hair weighing nanonewtons and the same hair with every force ×10⁸ stop at the
//! same shape, and a stiff rod whose round-off is above `rel_tol·S` stops at its floor and not
//! before. The start is accepted without an iteration only if `‖F‖ ≤ abs_tol + rel_tol·S`.

use crate::error::{PbmError, Result};
use crate::linalg::solvers;
use crate::model::assembly::Assembly;
use crate::model::convergence::ForceScale;
use crate::model::Model;
use serde::Serialize;

/// Settings of the static solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticSettings {
    /// Converged when `‖F‖₂ ≤ abs_tol + rel_tol·S`, or at the round-off floor (module docs); `abs_tol`
    /// is in the model's force units and 0 by default (unit-free).
    pub abs_tol: f64,
    /// Tolerance relative to the force scale `S = ‖Σᵢ|Fᵢ|‖₂`.
    pub rel_tol: f64,
    pub max_iterations: usize,
}

impl Default for StaticSettings {
    fn default() -> Self {
        StaticSettings { abs_tol: 0.0, rel_tol: 1e-10, max_iterations: 500 }
    }
}

/// An equilibrium and how it was found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Equilibrium {
    pub x: Vec<f64>,
    /// `‖F(x)‖₂` over the free dofs.
    pub residual: f64,
    /// The force scale `S = ‖Σᵢ|Fᵢ(x)|‖₂` the residual is measured against.
    pub residual_scale: f64,
    /// The tolerance `x` was judged by: `abs_tol + rel_tol·S`, or the floor's once Newton stalled.
    pub tolerance: f64,
    /// Whether `residual ≤ tolerance` (false: the last iterate of a solve that did not converge).
    pub converged: bool,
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

/// Solve for static equilibrium starting from `y0` (pins stay where `y0` puts them); an error
/// unless it converged.
pub fn solve_from(model: &Model, y0: &[f64], settings: &StaticSettings) -> Result<Equilibrium> {
    let eq = attempt(model, y0, settings)?;
    if eq.converged {
        Ok(eq)
    } else {
        Err(PbmError::NoEquilibrium { iterations: eq.iterations, residual: eq.residual, tolerance: eq.tolerance })
    }
}

/// [`solve_from`], returning the last iterate with `converged: false` when Newton stops short.
pub fn attempt(model: &Model, y0: &[f64], settings: &StaticSettings) -> Result<Equilibrium> {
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
    let mut scales = ForceScale::new(model);
    model.force(&y, &zero, 0.0, &mut f);
    model.zero_fixed(&mut f);
    let mass_scale = asm.mass.values.iter().cloned().fold(0.0, f64::max).max(f64::MIN_POSITIVE);
    let mut mu = 0.0f64;
    // a Newton step longer than ten model sizes runs along a null space of the stiffness (a free
    // translation, as a frictionless body on the ground has): it is refused and the shift raised
    // (no limit for a start at the origin of its coordinates: a straight Super-Helix, q = 0)
    let size = model.y0.iter().zip(&model.fixed).filter(|(_, &f)| !f).fold(0.0f64, |m, (x, _)| m.max(x.abs()));
    let size = if size > 0.0 { size } else { f64::INFINITY };
    let mut last = (f64::NAN, f64::NAN);
    let mut previous = f64::INFINITY;
    let mut stalls = 0usize;
    let stop =
        |y: &[f64], residual: f64, (scale, tolerance): (f64, f64), converged: bool, iterations: usize| Equilibrium {
            x: y.to_vec(),
            residual,
            residual_scale: scale,
            tolerance,
            converged,
            iterations,
            potential_energy: model.potential_energy(y),
        };
    for iteration in 0..settings.max_iterations {
        let fnorm = free_norm(model, &f);
        if !fnorm.is_finite() {
            return Ok(stop(&y, fnorm, last, false, iteration));
        }
        let scale = scales.scale(model, &y, &zero, 0.0);
        last = (scale, settings.abs_tol + settings.rel_tol * scale);
        stalls = if fnorm > 0.5 * previous { stalls + 1 } else { 0 };
        if fnorm > last.1 && stalls > 0 {
            // stalled: is it at the round-off floor? After five stalled iterations in a row the
            // residual has shown it cannot go lower: within 10× of the floor's estimate is enough
            let floor = scales.floor(model, &y, &zero, 0.0, &f, scale);
            last.1 = last.1.max(settings.abs_tol + if stalls >= 5 { 10.0 * floor } else { floor });
        }
        previous = fnorm;
        if fnorm <= last.1 {
            return Ok(stop(&y, fnorm, last, true, iteration));
        }
        asm.eval_jacobians(model, &y, &zero, 0.0);
        let stiffness_scale =
            asm.dfdy.values.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(f64::MIN_POSITIVE) / mass_scale;
        let phi0 = merit(&y, &mut ft);
        let mut accepted = false;
        for _attempt in 0..30 {
            asm.assemble(mu * stiffness_scale, 0.0, 1.0);
            let direction_ok = solver.factor(&asm.system).is_ok()
                && {
                    dy.iter_mut().for_each(|x| *x = 0.0);
                    solver.solve(&asm.system, &f, &mut dy).is_ok()
                }
                && dy.iter().all(|x| x.is_finite())
                && dy.iter().fold(0.0f64, |m, x| m.max(x.abs())) <= 10.0 * size;
            let slope: f64 = dy.iter().zip(&f).map(|(a, b)| a * b).sum(); // −∇U·Δy
            if direction_ok && (!conservative || slope > 0.0) {
                let mut alpha = 1.0;
                for _ in 0..40 {
                    for i in 0..n {
                        yt[i] = y[i] + alpha * dy[i];
                    }
                    // near the solution the energy's decrease (~ slope) falls below its own
                    // round-off (~ ε·|U|): the energy cannot judge the step, the residual can
                    let resolvable = !conservative || alpha * slope > 1e3 * f64::EPSILON * phi0.abs();
                    let sufficient = if resolvable {
                        let phi = merit(&yt, &mut ft);
                        let decrease = if conservative { 1e-4 * alpha * slope } else { 1e-4 * alpha * phi0 };
                        phi.is_finite() && phi <= phi0 - decrease.max(0.0)
                    } else {
                        model.force(&yt, &zero, 0.0, &mut ft);
                        model.zero_fixed(&mut ft);
                        let r = free_norm(model, &ft);
                        r.is_finite() && r <= (1.0 - 1e-4 * alpha) * fnorm
                    };
                    if sufficient {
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
                // no progress at all: converged only if already at the round-off floor
                let tolerance = last.1.max(settings.abs_tol + scales.floor(model, &y, &zero, 0.0, &f, last.0));
                return Ok(stop(&y, fnorm, (last.0, tolerance), fnorm <= tolerance, iteration));
            }
        }
        std::mem::swap(&mut y, &mut yt);
        model.force(&y, &zero, 0.0, &mut f);
        model.zero_fixed(&mut f);
        mu = if mu < 1e-10 { 0.0 } else { mu / 10.0 };
    }
    let fnorm = free_norm(model, &f);
    let scale = scales.scale(model, &y, &zero, 0.0);
    let floor = scales.floor(model, &y, &zero, 0.0, &f, scale);
    let tolerance = settings.abs_tol + (settings.rel_tol * scale).max(if fnorm > 0.5 * previous { floor } else { 0.0 });
    Ok(stop(&y, fnorm, (scale, tolerance), fnorm <= tolerance, settings.max_iterations))
}
