//! The implicit stage shared by backward Euler, semi-implicit, implicit midpoint and BDF2:
//! find the new velocity `v` with
//!
//! ```text
//! r(v) = M·(v − v̂) − a·F(ŷ + c_y·v, ŵ + c_w·v, t) = 0 ,   ∂r/∂v = M − a·c_w·∂F/∂ẏ − a·c_y·∂F/∂y
//! ```
//!
//! `M` is frozen at the linearisation state (backward Euler, semi-implicit) or, for a
//! configuration-dependent mass under implicit midpoint and BDF2 ([`Stage::mass_at_stage`]),
//! taken at the stage's configuration `ŷ + c_y·v` (the midpoint's, BDF2's new one), so that
//! `∂r/∂v` gains `c_y·∂(M·u)/∂y` with `u = v − v̂`: with `M(qₙ)` frozen both methods fall to
//! first order on a Super-Helix (a consistent but `O(h)` perturbation of their equations).
//! Far from rest (large rates, so `c_y·Δv` moves `M` at `O(1)` within one Newton step) that
//! residual is much more nonlinear in `v` than the frozen one and the line search can crawl:
//! a Newton that fails with `M` at the stage is continued, once, with `M` frozen (whose
//! solution is `O(h)` away) and, once that converges, again with `M` at the stage from there
//! (each phase with its own `max_iterations`; the answer is always the stage's own).
//!
//! Iteration 1 linearises `F` at the start state `(y_lin, ẏ_lin)` of the step: for backward Euler
//! this is exactly the Baraff & Witkin (1998, eq. 6) step `(M − h·∂F/∂ẏ − h²·∂F/∂y)·Δv =
//! h·(F₀ + h·∂F/∂y·v₀)`, i.e. the first Newton iterate of the first-order form `(I − h·∂G/∂x)·Δx =
//! h·G(xₙ)`. The semi-implicit integrator stops there; the others continue with full Newton on
//! `r(v)` with a backtracking line search (on `‖r‖` or on the stage's incremental potential, see
//! [`Merit`]) until
//!
//! ```text
//! ‖r‖ ≤ abs_tol + max(rel_tol·S, floor),   S = ‖r_lin‖ + a·‖Σᵢ|Fᵢ(y_lin, ẏ_lin)|‖
//! ```
//!
//! `S` is the stage's impulse scale: the first right-hand side and the summed magnitudes of the
//! forces' contributions at the start ([`crate::model::convergence`]), so a balanced hair at rest keeps
//! the scale of its weight. `floor` is the residual's round-off level, `a·‖F(y + δ) − F(y)‖` for a
//! few ulps `δ` of the configuration plus `8ε·‖M·|v|‖`, computed only when Newton stalls (the
//! residual falls by less than half in an iteration) or runs out of iterations. Both scale with
//! the forces, so the test does not depend on units; `abs_tol` is 0 by default.

use super::jacobian_policy::{self, JacobianPolicy};
use super::merit::{self, Merit};
use super::stats::StepStats;
use super::workspace::Workspace;
use crate::error::{PbmError, Result};
use crate::model::assembly::Product;
use crate::model::Model;

/// Newton settings (tolerances on the residual `‖r‖₂`, in N·s for particle models).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonSettings {
    /// Absolute tolerance on `‖r‖₂`, in the model's impulse units; 0 by default (unit-free).
    pub abs_tol: f64,
    /// Tolerance relative to the stage's impulse scale `S` (see the module docs).
    pub rel_tol: f64,
    /// Most Newton iterations per step, the linearised first one included.
    pub max_iterations: usize,
    /// Backtracking line search on `‖r‖₂`.
    pub line_search: bool,
    /// Most halvings of the step length in one line search.
    pub max_backtracks: usize,
    /// What the line search decreases (see [`Merit`]).
    pub merit: Merit,
    /// When the stage Jacobian is evaluated and factorised (see [`JacobianPolicy`]).
    pub jacobian: JacobianPolicy,
}

impl Default for NewtonSettings {
    fn default() -> Self {
        NewtonSettings {
            abs_tol: 0.0,
            rel_tol: 1e-9,
            max_iterations: 25,
            line_search: true,
            max_backtracks: 12,
            merit: Merit::Auto,
            jacobian: JacobianPolicy::EveryIteration,
        }
    }
}

/// The scalars of a stage; its vectors `ŷ, ŵ, v̂` are in `ws.b, ws.c, ws.d` and the starting
/// guess for `v` in `ws.vn`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stage {
    pub c_y: f64,
    pub c_w: f64,
    pub a: f64,
    /// Time at which the residual's force is evaluated.
    pub t: f64,
    /// Time of the linearisation point.
    pub t_lin: f64,
    /// The backward-Euler stage started at its linearisation point: `ŷ = y_lin`, `ŵ = 0`,
    /// `c_w = 1` and the guess `v = v̂ = ẏ_lin`, so the first right-hand side is just
    /// `a·(F₀ + c_y·∂F/∂y·ẏ_lin)` (Baraff & Witkin's). The semi-implicit step then needs none of
    /// `ŷ, ŵ, v̂` in `ws.b, ws.c, ws.d`.
    pub at_start: bool,
    /// The residual takes `M` at the stage's configuration `ŷ + c_y·v` (implicit midpoint,
    /// BDF2: their own `M`), and Newton's matrix its tangent `c_y·∂(M·u)/∂y`, `u = v − v̂`
    /// ([`Mass::add_momentum_jacobian`](crate::model::mass::Mass::add_momentum_jacobian)); else `M` is
    /// frozen at the linearisation state `y_lin` (backward Euler, semi-implicit: a consistent
    /// first-order stage). The same for a mass that does not depend on the state.
    pub mass_at_stage: bool,
}

/// `r = M(v − v̂) − a·F(ŷ + c_y·v, ŵ + c_w·v, t)` (zero on fixed dofs), `M` at `y_mass` or, when
/// that is `None`, at the stage's own state `ŷ + c_y·v`; returns `‖r‖₂`.
#[allow(clippy::too_many_arguments)]
fn residual(
    model: &Model,
    st: &Stage,
    y_mass: Option<&[f64]>,
    (y_hat, w_hat, v_hat): (&[f64], &[f64], &[f64]),
    v: &[f64],
    (ya, wa, f, mv): (&mut [f64], &mut [f64], &mut [f64], &mut [f64]),
    r: &mut [f64],
) -> f64 {
    for ((((ya, wa), mv), &v), ((&y, &w), &vh)) in
        ya.iter_mut().zip(wa.iter_mut()).zip(mv.iter_mut()).zip(v).zip(y_hat.iter().zip(w_hat).zip(v_hat))
    {
        *ya = y + st.c_y * v;
        *wa = w + st.c_w * v;
        *mv = v - vh;
    }
    model.force(ya, wa, st.t, f);
    match y_mass {
        Some(y) => model.mass.apply(y, mv, r),
        None => model.mass.apply_at(ya, wa, mv, r),
    }
    for (r, &f) in r.iter_mut().zip(f.iter()) {
        *r -= st.a * f;
    }
    model.zero_fixed(r);
    norm(r)
}

/// `x·y`, in eight interleaved partial sums like [`norm`].
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (cx, cy) = (x.chunks_exact(8), y.chunks_exact(8));
    let tail: f64 = cx.remainder().iter().zip(cy.remainder()).map(|(a, b)| a * b).sum();
    for (a8, b8) in cx.zip(cy) {
        for ((s, a), b) in acc.iter_mut().zip(a8).zip(b8) {
            *s += a * b;
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// `‖x‖₂`, summed in eight interleaved partial sums: one running sum is a chain of dependent
/// additions (3,000 of them on the chain model, ~4 µs), eight run side by side.
fn norm(x: &[f64]) -> f64 {
    dot(x, x).sqrt()
}

/// Solve the stage; `one_step` stops after the linearised first iteration (semi-implicit).
/// On success `ws.vn` holds the new velocity.
pub fn solve_stage(
    model: &Model,
    ws: &mut Workspace,
    st: &Stage,
    y_lin: &[f64],
    w_lin: &[f64],
    settings: &NewtonSettings,
    one_step: bool,
) -> Result<StepStats> {
    let mut stats = StepStats::default();
    ws.residual_history.clear();

    // the stage Jacobian's coefficients `(a·c_w, a·c_y)`, and whether the solver still holds its
    // factor from an earlier step ([`JacobianPolicy::Reuse`]): then the linearised first iteration
    // is skipped and the chord iterations below start from the guess
    let jac = (st.a * st.c_w, st.a * st.c_y);
    let policy = if one_step { JacobianPolicy::EveryIteration } else { settings.jacobian };
    let reuse_start = policy == JacobianPolicy::Reuse && ws.kept.matches(jac);
    let mut tol = 0.0;
    // ‖Δv‖ of the last correction (for the contraction test of the next chord iteration)
    let mut dv_prev = f64::INFINITY;
    if reuse_start {
        // (the refresh after a chord iteration that does not contract adds M at the start state)
        ws.asm.eval_mass_at(model, y_lin, w_lin);
    } else {
        // Iteration 1: linearise at (y_lin, w_lin):
        // rhs = a·F₀ − M·(v − v̂) + a·(∂F/∂y·(ŷ + c_y·v − y_lin) + ∂F/∂ẏ·(ŵ + c_w·v − w_lin))
        let fused = ws.asm.has_direct() && ws.solver.direct_active();
        // From the start state the fused pass needs `M` only to add it: the forces that share their
        // pass with the mass (Super-Helices) add it themselves, else it is evaluated after the forces
        // (`assemble_fused_with_mass`); the one-step method then never copies `M` out at all.
        // (A constant mass is already filled: the fused pass adds it, no extra pass.)
        let mass_last = fused && st.at_start && model.mass.depends_on_state();
        if !mass_last {
            ws.asm.eval_mass_at(model, y_lin, w_lin);
        }
        stats.force_evals += 1;
        stats.jacobian_evals += 1;
        if st.at_start {
            // ŷ + c_y·v − y_lin = c_y·ẏ_lin, ŵ + c_w·v − ẏ_lin = 0, v̂ − v = 0
            for (e, &w) in ws.e.iter_mut().zip(w_lin) {
                *e = st.c_y * w;
            }
            ws.a.fill(0.0);
            ws.rhs.fill(0.0);
        } else {
            for (((((e, a), r), &v), &b), ((&c, &d), (&y, &w))) in
                ws.e.iter_mut()
                    .zip(ws.a.iter_mut())
                    .zip(ws.r.iter_mut())
                    .zip(&ws.vn)
                    .zip(&ws.b)
                    .zip(ws.c.iter().zip(&ws.d).zip(y_lin.iter().zip(w_lin)))
            {
                *e = (b + st.c_y * v) - y;
                *a = (c + st.c_w * v) - w;
                *r = d - v;
            }
            // rhs = M·(v̂ − v), then the product, then a·F₀
            model.mass.apply(y_lin, &ws.r, &mut ws.rhs);
        }
        let product = Product { s: st.a, xy: &ws.e, xv: &ws.a, out: &mut ws.rhs };
        // whether M(y_lin) is still to be evaluated (the forces added it to the system themselves)
        let mut mass_pending = false;
        if fused {
            let coeffs = (1.0, st.a * st.c_w, st.a * st.c_y);
            let state = (y_lin, w_lin, st.t_lin);
            if mass_last {
                // (the later iterations' residuals take M(y_lin): evaluated unless one step)
                let target = ws.solver.direct_values();
                mass_pending = !ws.asm.assemble_fused_with_mass(
                    model,
                    state,
                    Some(&mut ws.f),
                    coeffs,
                    Some(product),
                    target,
                    !one_step,
                );
            } else {
                ws.asm.assemble_fused(model, state, Some(&mut ws.f), coeffs, Some(product), ws.solver.direct_values());
            }
        } else {
            ws.asm.eval_force_and_jacobians(model, y_lin, w_lin, st.t_lin, &mut ws.f);
            ws.asm.add_jacobian_product(model, product.s, product.xy, product.xv, product.out);
        }
        for (rhs, &f) in ws.rhs.iter_mut().zip(&ws.f) {
            *rhs += st.a * f;
        }
        model.zero_fixed(&mut ws.rhs);
        // the impulse scale of the stopping test (not needed by the one-step method)
        let scale = if one_step { 0.0 } else { norm(&ws.rhs) + st.a * ws.scales.scale(model, y_lin, w_lin, st.t_lin) };
        tol = settings.abs_tol + settings.rel_tol * scale;
        if fused {
            factor_assembled(model, ws, st, (y_lin, w_lin, st.t_lin), mass_pending)?;
            stats.factorizations += 1;
            solve_factored(ws, &mut stats, true)?;
        } else {
            linear_solve(ws, st, &mut stats, true)?;
        }
        if st.at_start {
            for (v, (&w, &dx)) in ws.vn.iter_mut().zip(w_lin.iter().zip(&ws.dx)) {
                *v = w + dx;
            }
        } else {
            for (v, &dx) in ws.vn.iter_mut().zip(&ws.dx) {
                *v += dx;
            }
        }
        dv_prev = norm(&ws.dx);
        stats.newton_iterations = 1;
        if one_step {
            return Ok(stats);
        }
    }

    // Full Newton on r(v) with a backtracking line search; with `M` at the stage, the fallback
    // of the module docs (`frozen`: M(y_lin) in the residual and the matrix).
    let merit = settings.merit.resolve(model);
    let at_stage = st.mass_at_stage && model.mass.depends_on_state();
    let (mut frozen, mut retried, mut phase_iterations) = (!at_stage, false, stats.newton_iterations);
    let mut rnorm = residual(
        model,
        st,
        if frozen { Some(y_lin) } else { None },
        (&ws.b, &ws.c, &ws.d),
        &ws.vn,
        (&mut ws.e, &mut ws.a, &mut ws.f, &mut ws.rhs),
        &mut ws.r,
    );
    stats.force_evals += 2;
    if reuse_start {
        // the impulse scale with ‖r‖ at the guess in place of the linearised right-hand side
        // (the same to first order in h)
        tol = settings.abs_tol + settings.rel_tol * (rnorm + st.a * ws.scales.scale(model, y_lin, w_lin, st.t_lin));
    }
    let mut previous = f64::INFINITY;
    loop {
        if ws.residual_history.len() < ws.residual_history.capacity() {
            ws.residual_history.push(rnorm);
        }
        let y_mass = if frozen { Some(y_lin) } else { None };
        let stalled = rnorm > 0.5 * previous || phase_iterations >= settings.max_iterations;
        if rnorm.is_finite() && rnorm > tol && stalled {
            // ws.e, ws.a, ws.f hold ŷ + c_y·v, ŵ + c_w·v and F there (from `residual`)
            tol = tol.max(settings.abs_tol + round_off_floor(model, ws, st, y_mass));
            stats.force_evals += 2;
        }
        previous = rnorm;
        if rnorm.is_finite() && rnorm <= tol && !(at_stage && frozen) {
            stats.residual = Some(rnorm);
            return Ok(stats);
        }
        let failed = !rnorm.is_finite() || phase_iterations >= settings.max_iterations;
        if at_stage && (frozen && rnorm.is_finite() && rnorm <= tol || !frozen && failed && !retried) {
            // switch: from the frozen stage's solution to M at the stage, or (once) from a failed
            // Newton with M at the stage to the frozen one (from v̂ if the iterate is not finite)
            (frozen, retried, phase_iterations, previous) = (!frozen, true, 0, f64::INFINITY);
            if frozen {
                if !rnorm.is_finite() {
                    ws.vn.copy_from_slice(&ws.d);
                }
                ws.asm.eval_mass_at(model, y_lin, w_lin);
            }
            let y_mass = if frozen { Some(y_lin) } else { None };
            rnorm = residual(
                model,
                st,
                y_mass,
                (&ws.b, &ws.c, &ws.d),
                &ws.vn,
                (&mut ws.e, &mut ws.a, &mut ws.f, &mut ws.rhs),
                &mut ws.r,
            );
            stats.force_evals += 1;
            continue;
        }
        if failed {
            return Err(PbmError::NewtonDidNotConverge {
                t: st.t,
                iterations: stats.newton_iterations,
                residual: rnorm,
                tolerance: tol,
            });
        }
        if policy != JacobianPolicy::EveryIteration && ws.kept.matches(jac) {
            phase_iterations += 1;
            rnorm = chord_update(model, ws, st, y_mass, &mut stats, rnorm, &mut dv_prev)?;
            continue;
        }
        // `residual` left ws.e = ŷ + c_y·v and ws.a = ŵ + c_w·v at the current v (the accepted
        // trial was swapped into ws.vn): the state to linearise at
        stats.jacobian_evals += 1;
        for (rhs, &r) in ws.rhs.iter_mut().zip(&ws.r) {
            *rhs = -r;
        }
        if !frozen {
            // the mass entries of ∂r/∂v: M(ŷ + c_y·v) + c_y·∂(M·u)/∂y, u = v − v̂ (in ws.vt,
            // free until the line search)
            ws.asm.eval_mass_at(model, &ws.e, &ws.a);
            for (u, (&v, &d)) in ws.vt.iter_mut().zip(ws.vn.iter().zip(&ws.d)) {
                *u = v - d;
            }
            model.mass.add_momentum_jacobian(&ws.e, &ws.vt, st.c_y, &mut ws.asm.mass.values);
        }
        if ws.asm.has_direct() && ws.solver.direct_active() {
            let coeffs = (1.0, st.a * st.c_w, st.a * st.c_y);
            let target = ws.solver.direct_values();
            ws.asm.assemble_fused(model, (&ws.e, &ws.a, st.t), None, coeffs, None, target);
            // the fallback re-evaluates at this state: keep it out of ws for the call
            let (e, a) = (std::mem::take(&mut ws.e), std::mem::take(&mut ws.a));
            let res = factor_assembled(model, ws, st, (&e, &a, st.t), false);
            (ws.e, ws.a) = (e, a);
            res?;
            stats.factorizations += 1;
            solve_factored(ws, &mut stats, false)?;
        } else {
            ws.asm.eval_jacobians(model, &ws.e, &ws.a, st.t);
            linear_solve(ws, st, &mut stats, false)?;
        }
        stats.newton_iterations += 1;
        phase_iterations += 1;
        dv_prev = norm(&ws.dx);
        rnorm = damped_update(model, ws, st, y_mass, settings, merit, &mut stats, rnorm)?;
    }
}

/// One chord iteration with the kept factor: `Δv = −J₀⁻¹·r(v)`, accepted whole if it contracts
/// ([`jacobian_policy::contracts`]), else undone, with the kept factor dropped so that the next
/// iteration refreshes the Jacobian at `v`. Returns `‖r‖` at the (new or old) `v`, whose residual
/// and state are in `ws.r`, `ws.e`, `ws.a` as after [`damped_update`].
fn chord_update(
    model: &Model,
    ws: &mut Workspace,
    st: &Stage,
    y_mass: Option<&[f64]>,
    stats: &mut StepStats,
    rnorm: f64,
    dv_prev: &mut f64,
) -> Result<f64> {
    for (rhs, &r) in ws.rhs.iter_mut().zip(&ws.r) {
        *rhs = -r;
    }
    solve_factored(ws, stats, false)?;
    stats.newton_iterations += 1;
    let dv = norm(&ws.dx);
    for (vt, (&v, &dx)) in ws.vt.iter_mut().zip(ws.vn.iter().zip(&ws.dx)) {
        *vt = v + dx;
    }
    let trial = residual(
        model,
        st,
        y_mass,
        (&ws.b, &ws.c, &ws.d),
        &ws.vt,
        (&mut ws.e, &mut ws.a, &mut ws.f, &mut ws.rhs),
        &mut ws.r,
    );
    stats.force_evals += 1;
    if jacobian_policy::contracts(trial, rnorm, dv, *dv_prev) {
        std::mem::swap(&mut ws.vn, &mut ws.vt);
        *dv_prev = dv;
        return Ok(trial);
    }
    ws.kept.clear();
    stats.force_evals += 1;
    Ok(residual(
        model,
        st,
        y_mass,
        (&ws.b, &ws.c, &ws.d),
        &ws.vn,
        (&mut ws.e, &mut ws.a, &mut ws.f, &mut ws.rhs),
        &mut ws.r,
    ))
}

/// The residual's round-off floor at the current iterate: `a·‖F(y + δ) − F(y)‖ + 8ε·a·S_F`
/// ([`ForceScale::floor`](crate::model::convergence::ForceScale::floor), `δ` a few ulps of `y`) plus
/// `8ε·‖M·|v|‖` (the momentum's rounding; `M` as in [`residual`]). Reads `ws.e`, `ws.a`, `ws.f`
/// as `residual` left them; uses `ws.vt` and `ws.rhs` as scratch.
fn round_off_floor(model: &Model, ws: &mut Workspace, st: &Stage, y_mass: Option<&[f64]>) -> f64 {
    let force_scale = ws.scales.scale(model, &ws.e, &ws.a, st.t);
    let force = st.a * ws.scales.floor(model, &ws.e, &ws.a, st.t, &ws.f, force_scale);
    for (a, &v) in ws.vt.iter_mut().zip(&ws.vn) {
        *a = v.abs();
    }
    match y_mass {
        Some(y) => model.mass.apply(y, &ws.vt, &mut ws.rhs),
        None => model.mass.apply_at(&ws.e, &ws.a, &ws.vt, &mut ws.rhs),
    }
    model.zero_fixed(&mut ws.rhs);
    force + 8.0 * f64::EPSILON * norm(&ws.rhs)
}

/// Move `v` (in `ws.vn`) along the Newton correction `Δv` (in `ws.dx`) by a damping factor `α`,
/// halved from 1 until the merit's test holds ([`merit::residual_decreases`], or
/// [`merit::energy_decreases`] when `Δv` descends the incremental potential, `r·Δv < 0`; at most
/// `max_backtracks` times, then the last trial is taken), and return `‖r‖` at the accepted
/// point (whose residual and state stay in `ws.r`, `ws.e`, `ws.a`).
#[allow(clippy::too_many_arguments)]
fn damped_update(
    model: &Model,
    ws: &mut Workspace,
    st: &Stage,
    y_mass: Option<&[f64]>,
    settings: &NewtonSettings,
    merit: Merit,
    stats: &mut StepStats,
    rnorm: f64,
) -> Result<f64> {
    let mut alpha = 1.0;
    let mut backtracks = 0;
    // ws.r still holds r(v): the potential's slope along Δv at α = 0
    let slope0 = if merit == Merit::Energy { dot(&ws.r, &ws.dx) } else { 0.0 };
    let energy = slope0 < 0.0;
    let trial = loop {
        for (vt, (&v, &dx)) in ws.vt.iter_mut().zip(ws.vn.iter().zip(&ws.dx)) {
            *vt = v + alpha * dx;
        }
        let trial = residual(
            model,
            st,
            y_mass,
            (&ws.b, &ws.c, &ws.d),
            &ws.vt,
            (&mut ws.e, &mut ws.a, &mut ws.f, &mut ws.rhs),
            &mut ws.r,
        );
        stats.force_evals += 1;
        let sufficient = if energy {
            merit::energy_decreases(trial, dot(&ws.r, &ws.dx), slope0)
        } else {
            merit::residual_decreases(trial, rnorm, alpha)
        };
        if sufficient || !settings.line_search || backtracks >= settings.max_backtracks {
            break trial;
        }
        alpha *= 0.5;
        backtracks += 1;
    };
    std::mem::swap(&mut ws.vn, &mut ws.vt);
    Ok(trial)
}

/// Factorise the system `assemble_fused` wrote into the solver's storage. If the solver cannot
/// (its fallback took over, once per run), evaluate the Jacobians at the same state `(y, ẏ, t)`
/// into the triplet buffers (the fused pass skipped them), assemble the CSC matrix and factor that
/// (evaluating `M` there first if `mass_pending`: the forces had added it).
fn factor_assembled(
    model: &Model,
    ws: &mut Workspace,
    st: &Stage,
    (y, v, t): (&[f64], &[f64], f64),
    mass_pending: bool,
) -> Result<()> {
    ws.mass_factored = false;
    ws.kept.clear();
    if ws.solver.factor_direct()? {
        ws.kept.set((st.a * st.c_w, st.a * st.c_y));
        return Ok(());
    }
    if mass_pending {
        ws.asm.eval_mass_at(model, y, v);
    }
    ws.asm.eval_jacobians(model, y, v, t);
    ws.asm.assemble(1.0, st.a * st.c_w, st.a * st.c_y);
    ws.solver.factor(&ws.asm.system)?;
    ws.kept.set((st.a * st.c_w, st.a * st.c_y));
    Ok(())
}

/// Assemble `M − a·c_w·∂F/∂ẏ − a·c_y·∂F/∂y`, factorise, and solve for `ws.dx` from `ws.rhs`.
fn linear_solve(ws: &mut Workspace, st: &Stage, stats: &mut StepStats, warm: bool) -> Result<()> {
    ws.mass_factored = false;
    ws.factor_system(1.0, st.a * st.c_w, st.a * st.c_y)?;
    ws.kept.set((st.a * st.c_w, st.a * st.c_y));
    stats.factorizations += 1;
    solve_factored(ws, stats, warm)
}

/// Solve for `ws.dx` from `ws.rhs` with the factorised system.
fn solve_factored(ws: &mut Workspace, stats: &mut StepStats, warm: bool) -> Result<()> {
    if !warm {
        ws.dx.iter_mut().for_each(|x| *x = 0.0);
    }
    let info = ws.solver.solve(&ws.asm.system, &ws.rhs, &mut ws.dx)?;
    stats.linear_solves += 1;
    stats.linear_iterations += info.iterations;
    Ok(())
}
