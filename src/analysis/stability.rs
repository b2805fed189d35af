//! Stability of an integrator on a model: the largest stable step measured by bisection, and the
//! limit predicted by linear stability analysis — the spectral radius of the integrator's own
//! one-step map on the model linearised at its initial state, obtained by stepping unit
//! perturbations through the real integrator code (so no per-method formula can disagree with it).

use crate::analysis::statics;
use crate::error::{PbmError, Result};
use crate::linalg::sparse::Triplets;
use crate::model::Model;
use crate::physics::forces::linearized::Linearized;
use crate::time::driver::{self, Observer, RunConfig};
use crate::time::integrators::{Integrator, NewtonSettings, State, StepStats, Workspace};
use serde::Serialize;

/// Settings of a stability search.
#[derive(Debug, Clone, PartialEq)]
pub struct StabilityOptions {
    /// Horizon `T` of each trial run (s).
    pub t_end: f64,
    /// A run is unstable once its energy above the rest state exceeds `growth ×` the initial one.
    pub growth: f64,
    /// The search range of `h` (s).
    pub h_min: f64,
    pub h_max: f64,
    /// Relative width at which the bisection stops.
    pub rel_tol: f64,
    pub solver: String,
    pub newton: NewtonSettings,
    /// Largest first-order dimension (`2n·(1 + history)`) for the dense eigen-solve (default 200:
    /// faer's Schur iteration was seen to take minutes on the 384-unknown map of the free-floating
    /// cube, whose rigid modes make it defective).
    pub max_dense: usize,
    /// Cap on the steps of one trial run (the horizon becomes `min(T, max_steps·h)`); `None`
    /// runs the full horizon. Sweeps over stiff models (hair: explicit limits near 1e-7 s) set it.
    pub max_steps: Option<usize>,
}

impl Default for StabilityOptions {
    fn default() -> Self {
        StabilityOptions {
            t_end: 20.0,
            growth: 2.0,
            h_min: 1e-7,
            h_max: 1.0,
            rel_tol: 1e-3,
            solver: "auto".into(),
            newton: NewtonSettings::default(),
            max_dense: 200,
            max_steps: None,
        }
    }
}

/// The outcome of a stability search.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StabilityReport {
    pub model: String,
    pub integrator: String,
    /// Largest stable step found (the top of the range if every step in it was stable).
    pub h_max: f64,
    /// Whether an unstable step was found in the range (false: `h_max` is a lower bound).
    pub bounded: bool,
    /// Predicted limit; `None` when unbounded in the range or not computable.
    pub predicted_h_max: Option<f64>,
    /// `finite`, `unbounded-in-range` or `not-computed: <why>`.
    pub predicted_status: String,
    /// `h_max / predicted_h_max − 1` when both are finite.
    pub relative_difference: Option<f64>,
    /// The limit the spectral radius predicts for the measured criterion itself: the largest
    /// `h` whose amplitude growth over the horizon stays within the energy budget,
    /// `ρ(h)^(2T/h) ≤ G`. It differs from `predicted_h_max` where `ρ` exceeds 1 slowly: an
    /// undamped oscillator under explicit Euler (`ρ = √(1 + h²ω²) > 1` at every `h`) is
    /// unstable at every step, but its energy stays within `G` over `T` up to `h ≈ ln G/(ω²T)`.
    pub predicted_h_max_within_growth: Option<f64>,
    pub t_end: f64,
    pub growth: f64,
    /// The cap on steps per trial, if any (then short steps see a shorter horizon).
    pub max_steps: Option<usize>,
    pub h_range: [f64; 2],
    /// Energy of the rest (static equilibrium) state that "energy above rest" is measured from.
    pub rest_energy: f64,
    pub trial_runs: usize,
}

/// Stops a run as soon as its energy above rest exceeds the growth limit.
struct EnergyWatch {
    rest: f64,
    limit: f64,
    exceeded: bool,
}

impl Observer for EnergyWatch {
    fn observe(&mut self, model: &Model, s: &State, _stats: &StepStats) -> Result<()> {
        let e = model.total_energy(&s.y, &s.v) - self.rest;
        if !(e <= self.limit) {
            self.exceeded = true;
            return Err(PbmError::NonFiniteState { t: s.t, step: s.steps }); // stops the run
        }
        Ok(())
    }
}

/// Energy of the rest state: the static equilibrium's potential energy, or `U(y₀)` when the
/// model has none (then energy is measured from the initial potential energy).
pub fn rest_energy(model: &Model) -> f64 {
    statics::solve(model, &statics::StaticSettings::default())
        .map(|e| e.potential_energy)
        .unwrap_or_else(|_| model.potential_energy(&model.y0))
}

/// Whether a run of horizon `t_end` with step `h` stays finite and below the energy limit.
pub fn is_stable(model: &Model, integrator: &dyn Integrator, h: f64, opts: &StabilityOptions, rest: f64) -> bool {
    let mut steps = (opts.t_end / h).ceil().max(1.0) as usize;
    if let Some(cap) = opts.max_steps {
        steps = steps.min(cap.max(1));
    }
    let e0 = model.total_energy(&model.y0, &model.v0) - rest;
    let mut watch = EnergyWatch { rest, limit: opts.growth * e0.max(1e-12 * e0.abs().max(1.0)), exceeded: false };
    let cfg = RunConfig { h, steps, solver: opts.solver.clone(), newton: opts.newton, progress: false };
    driver::run(model, integrator, &cfg, &mut [&mut watch]).is_ok() && !watch.exceeded
}

/// Measure the largest stable step by bisection (in `log h`) and compare with the prediction.
pub fn search(model: &Model, integrator: &dyn Integrator, opts: &StabilityOptions) -> Result<StabilityReport> {
    crate::time::integrators::check_step(opts.h_min)?;
    crate::time::integrators::check_step(opts.h_max)?;
    if !(opts.growth > 1.0 && opts.growth.is_finite()) {
        return Err(PbmError::InvalidSetting {
            what: "--growth",
            requirement: "a finite number above 1",
            value: opts.growth.to_string(),
        });
    }
    if !(opts.t_end > 0.0 && opts.t_end.is_finite()) {
        return Err(PbmError::InvalidSetting {
            what: "--t-end",
            requirement: "positive and finite",
            value: opts.t_end.to_string(),
        });
    }
    let rest = rest_energy(model);
    let mut runs = 0;
    let mut stable = |h: f64| {
        runs += 1;
        is_stable(model, integrator, h, opts, rest)
    };
    // Scan down from the top of the range by halving until a stable step is found, then bisect.
    let (h_max, bounded) = if stable(opts.h_max) {
        (opts.h_max, false)
    } else {
        let mut hi = opts.h_max;
        let mut lo = hi / 2.0;
        while lo > opts.h_min && !stable(lo) {
            hi = lo;
            lo /= 2.0;
        }
        if lo <= opts.h_min {
            (0.0, true)
        } else {
            while hi / lo - 1.0 > opts.rel_tol {
                let mid = (lo * hi).sqrt();
                if stable(mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            (lo, true)
        }
    };
    let (predicted_h_max, predicted_status) = match predicted_limit(model, integrator, opts) {
        Ok(Some(h)) => (Some(h), "finite".to_string()),
        Ok(None) => (None, "unbounded-in-range".to_string()),
        Err(e) => (None, format!("not-computed: {e}")),
    };
    let predicted_h_max_within_growth = predicted_limit_within_growth(model, integrator, opts).ok().flatten();
    let relative_difference = match predicted_h_max {
        Some(p) if p > 0.0 && bounded => Some(h_max / p - 1.0),
        _ => None,
    };
    Ok(StabilityReport {
        model: model.name.clone(),
        integrator: integrator.name().to_string(),
        h_max,
        bounded,
        predicted_h_max,
        predicted_status,
        relative_difference,
        predicted_h_max_within_growth,
        t_end: opts.t_end,
        growth: opts.growth,
        max_steps: opts.max_steps,
        h_range: [opts.h_min, opts.h_max],
        rest_energy: rest,
        trial_runs: runs,
    })
}

/// The model linearised at its initial state: `M·δÿ = ∂F/∂y·δy + ∂F/∂ẏ·δẏ`, same mass and pins.
pub fn linearize(model: &Model) -> Result<Model> {
    let mut ws = Workspace::new(model, "sparse-lu")?;
    ws.asm.eval_jacobians(model, &model.y0, &model.v0, 0.0);
    let force = Linearized {
        dfdy: Triplets { pattern: ws.asm.dfdy.pattern.clone(), values: ws.asm.dfdy.values.clone() },
        dfdv: Triplets { pattern: ws.asm.dfdv.pattern.clone(), values: ws.asm.dfdv.values.clone() },
    };
    let n = model.ndof();
    // The configuration-dependent mass (if any) is frozen at y₀ by evaluating it there.
    let mut pm = Vec::new();
    model.mass.pattern(&mut pm);
    let mut mv = vec![0.0; pm.len()];
    model.mass.fill(&model.y0, &mut mv);
    let mass: Box<dyn crate::model::mass::Mass> = match model.mass.lumped() {
        Some(d) => Box::new(crate::model::mass::LumpedMass { diagonal: d.to_vec() }),
        None => Box::new(FrozenMass { m: Triplets { pattern: pm, values: mv } }),
    };
    Model::new(
        &model.name,
        model.params.clone(),
        vec![0.0; n],
        vec![0.0; n],
        mass,
        vec![Box::new(force)],
        model.fixed.clone(),
        model.dofs_per_node,
    )
}

/// A constant sparse mass matrix (a configuration-dependent one frozen at a state).
struct FrozenMass {
    m: Triplets,
}

impl crate::model::mass::Mass for FrozenMass {
    fn pattern(&self, out: &mut Vec<(usize, usize)>) {
        out.extend_from_slice(&self.m.pattern);
    }
    fn fill(&self, _y: &[f64], values: &mut [f64]) {
        values.copy_from_slice(&self.m.values);
    }
    fn apply(&self, _y: &[f64], x: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        self.m.mul_vec_add(1.0, x, out);
    }
    fn kinetic_energy(&self, y: &[f64], v: &[f64]) -> f64 {
        let mut mv = vec![0.0; v.len()];
        self.apply(y, v, &mut mv);
        0.5 * mv.iter().zip(v).map(|(a, b)| a * b).sum::<f64>()
    }
    fn lumped(&self) -> Option<&[f64]> {
        None
    }
}

/// The one-step map of `integrator` with step `h` on a linear model, as a dense matrix over the
/// free degrees of freedom `[y; ẏ]` (and one step of history for multistep methods).
pub fn step_matrix(lin: &Model, integrator: &dyn Integrator, h: f64, solver: &str) -> Result<nalgebra::DMatrix<f64>> {
    let free: Vec<usize> = (0..lin.ndof()).filter(|&i| !lin.fixed[i]).collect();
    let nf = free.len();
    let blocks = 2 * (1 + integrator.history());
    let dim = blocks * nf;
    let mut ws = Workspace::new(lin, solver)?;
    integrator.prepare(lin, &mut ws)?;
    let mut s = State::new(0.0, vec![0.0; lin.ndof()], vec![0.0; lin.ndof()]);
    let mut map = nalgebra::DMatrix::zeros(dim, dim);
    for col in 0..dim {
        s.t = 0.0;
        s.steps = integrator.history(); // history counts as available
        for buf in [&mut s.y, &mut s.v, &mut s.y_prev, &mut s.v_prev] {
            buf.iter_mut().for_each(|x| *x = 0.0);
        }
        let (block, k) = (col / nf, free[col % nf]);
        match block {
            0 => s.y[k] = 1.0,
            1 => s.v[k] = 1.0,
            2 => s.y_prev[k] = 1.0,
            _ => s.v_prev[k] = 1.0,
        }
        let before = s.clone();
        integrator.step(lin, &mut s, h, &mut ws)?;
        for (row, &i) in free.iter().enumerate() {
            map[(row, col)] = s.y[i];
            map[(nf + row, col)] = s.v[i];
            if blocks == 4 {
                map[(2 * nf + row, col)] = before.y[i];
                map[(3 * nf + row, col)] = before.v[i];
            }
        }
    }
    Ok(map)
}

/// Spectral radius of a dense matrix: nalgebra's real Schur iteration with an iteration cap,
/// tried at the convergence thresholds ε, 1e-13 and 1e-11 (the defective maps of models with
/// zero-stiffness directions can keep it from converging at ε), then faer's eigenvalue solver
/// (whose aggressive early deflation was seen to loop without end on a damped chain's step map,
/// so it comes last). Eigenvalues within [`UNIT_CLUSTER`] of 1 are left out as neutral; `NaN`
/// if every solver fails.
pub fn radius(map: &nalgebra::DMatrix<f64>) -> f64 {
    if map.iter().any(|x| !x.is_finite()) {
        return f64::INFINITY;
    }
    let largest = |ev: &mut dyn Iterator<Item = (f64, f64)>| {
        ev.filter(|(re, im)| (re - 1.0).hypot(*im) >= UNIT_CLUSTER).map(|(re, im)| re.hypot(im)).fold(0.0, f64::max)
    };
    let cap = 100 * map.nrows().max(1);
    for eps in [f64::EPSILON, 1e-13, 1e-11] {
        if let Some(schur) = map.clone().try_schur(eps, cap) {
            return largest(&mut schur.complex_eigenvalues().iter().map(|z| (z.re, z.im)));
        }
    }
    let m = faer::Mat::<f64>::from_fn(map.nrows(), map.ncols(), |i, j| map[(i, j)]);
    match m.eigenvalues() {
        Ok(ev) => largest(&mut ev.iter().map(|z| (z.re, z.im))),
        Err(_) => f64::NAN,
    }
}

/// Spectral radius of the one-step map of `integrator` at step `h` on the linear model `lin`.
pub fn spectral_radius(lin: &Model, integrator: &dyn Integrator, h: f64, opts: &StabilityOptions) -> Result<f64> {
    let r = radius(&step_matrix(lin, integrator, h, &opts.solver)?);
    if r.is_nan() {
        return Err(PbmError::InvalidSetting {
            what: "eigenvalues of the step map",
            requirement: "computable",
            value: format!("h = {h}"),
        });
    }
    Ok(r)
}

/// Tolerance on `ρ − 1` counted as neutral (eigenvalues on the unit circle: symplectic methods,
/// undamped modes), above the eigen-solver's round-off on these maps.
pub const NEUTRAL_TOLERANCE: f64 = 1e-8;

/// Eigenvalues within this distance of 1 are neutral: zero-stiffness directions (the chain's
/// transverse ones at its straight initial state, rigid modes of a free body) give defective
/// eigenvalues 1 that round-off splits into `1 ± √(ε·‖map‖)`; only modes with `|hλ| < 1e-4` are
/// affected.
pub const UNIT_CLUSTER: f64 = 1e-4;

/// The predicted limit: the first `h` in the range where the spectral radius exceeds 1.
/// `Ok(None)` if the map stays stable over the whole range.
pub fn predicted_limit(model: &Model, integrator: &dyn Integrator, opts: &StabilityOptions) -> Result<Option<f64>> {
    first_unstable_h(model, integrator, opts, |_, rho| rho > 1.0 + NEUTRAL_TOLERANCE)
}

/// The predicted limit of the measured criterion: the first `h` in the range where the
/// amplitude growth over the horizon, `ρ(h)^(T/h)`, squared (energy goes as amplitude²), exceeds
/// the budget `G`; `T` is the horizon a trial run covers (`min(T, max_steps·h)`). Transient
/// growth of non-normal maps is not counted, so this is a prediction, not a bound.
pub fn predicted_limit_within_growth(
    model: &Model,
    integrator: &dyn Integrator,
    opts: &StabilityOptions,
) -> Result<Option<f64>> {
    let horizon = |h: f64| opts.max_steps.map_or(opts.t_end, |n| opts.t_end.min(n as f64 * h));
    let budget = opts.growth.ln();
    first_unstable_h(model, integrator, opts, |h, rho| 2.0 * (horizon(h) / h).ceil() * rho.ln() > budget)
}

/// The first `h` in the search range at which `unstable(h, ρ(h))` holds, by doubling from
/// `h_min` and bisecting to 1e-6 relative; `Ok(None)` if it never holds in the range.
fn first_unstable_h(
    model: &Model,
    integrator: &dyn Integrator,
    opts: &StabilityOptions,
    unstable_at: impl Fn(f64, f64) -> bool,
) -> Result<Option<f64>> {
    let free = model.fixed.iter().filter(|&&f| !f).count();
    let dim = 2 * free * (1 + integrator.history());
    if dim > opts.max_dense {
        return Err(PbmError::InvalidSetting {
            what: "dense eigen-analysis",
            requirement: "at most max_dense first-order unknowns",
            value: dim.to_string(),
        });
    }
    let lin = linearize(model)?;
    let unstable = |h: f64| -> Result<bool> { Ok(unstable_at(h, spectral_radius(&lin, integrator, h, opts)?)) };
    if unstable(opts.h_min)? {
        return Ok(Some(0.0));
    }
    let mut lo = opts.h_min;
    let mut hi = lo;
    loop {
        hi *= 2.0;
        if hi > opts.h_max {
            if unstable(opts.h_max)? {
                hi = opts.h_max;
                break;
            }
            return Ok(None);
        }
        if unstable(hi)? {
            break;
        }
        lo = hi;
    }
    while hi / lo - 1.0 > 1e-6 {
        let mid = 0.5 * (lo + hi);
        if unstable(mid)? {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(Some(lo))
}
