//! Cost of one semi-implicit Baraff–Witkin step on the `cloth` (stretch, shear, bend, gravity,
//! drag; `definite=true damping_jacobian=bw` so the system is symmetric positive definite) for
//! `n×n` nodes, per linear-solver choice, split into its phases: Jacobian evaluation, assembly
//! of `A = M − h·∂F/∂ẏ − h²·∂F/∂y`, factorisation (or preconditioner set-up) and solve.
//! Writes `timings.csv`, `summary.json` and a log-log figure with fitted exponents into
//! `<reports>/cloth-perf/`. Medians of repeats, machine-dependent (the criterion bench
//! `benches/cloth.rs` is the reference measurement).

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use super::newton::{fitted_exponent, progress_bar, write_csv};
use super::{FigureEntry, Report};
use crate::error::Result;
use crate::io::output;
use crate::io::plot::{Figure, Series};
use crate::linalg::solvers::filtered_pcg::{FilteredPcg, Preconditioner};
use crate::linalg::solvers::multigrid::MultigridPcg;
use crate::linalg::solvers::sparse_cholesky::{Ordering, SparseCholesky, Variant};
use crate::linalg::solvers::LinearSolver;
use crate::model::assembly::Product;
use crate::model::Model;
use crate::time::integrators::semi_implicit::SemiImplicit;
use crate::time::integrators::{Integrator, State, Workspace};

/// The solver choices compared (names used in the CSV and the figure).
pub const CHOICES: [&str; 7] = [
    "amd-supernodal",
    "amd-simplicial",
    "nd-supernodal",
    "nd-simplicial",
    "pcg-jacobi",
    "pcg-block-jacobi",
    "pcg-multigrid",
];

/// Build the solver of a choice.
pub fn solver_of(choice: &str) -> Box<dyn LinearSolver> {
    let pcg = |p| Box::new(FilteredPcg::with(p));
    match choice {
        "amd-supernodal" => Box::new(SparseCholesky::with(Ordering::Amd, Variant::Supernodal)),
        "amd-simplicial" => Box::new(SparseCholesky::with(Ordering::Amd, Variant::Simplicial)),
        "nd-supernodal" => Box::new(SparseCholesky::with(Ordering::NestedDissection, Variant::Supernodal)),
        "nd-simplicial" => Box::new(SparseCholesky::with(Ordering::NestedDissection, Variant::Simplicial)),
        "pcg-jacobi" => pcg(Preconditioner::Jacobi),
        "pcg-multigrid" => Box::new(MultigridPcg::default()),
        "lagged-cholesky" => Box::new(crate::linalg::solvers::lagged_cholesky::LaggedCholesky::default()),
        _ => pcg(Preconditioner::BlockJacobi),
    }
}

/// The benchmark cloth: `n×n`, stiff default stretch, the symmetric definite configuration.
pub fn perf_cloth(n: usize) -> Result<Model> {
    perf_cloth_with(n, &[])
}

/// [`perf_cloth`] with further `cloth` parameters (`extra` overrides the defaults above).
pub fn perf_cloth_with(n: usize, extra: &[(String, String)]) -> Result<Model> {
    let mut p: Vec<(String, String)> =
        [("n", n.to_string()), ("definite", "true".into()), ("damping_jacobian", "bw".into())]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect();
    p.retain(|(k, _)| !extra.iter().any(|(e, _)| e == k));
    p.extend(extra.iter().cloned());
    crate::physics::models::build("cloth", &p)
}

/// A start state in motion: `steps` semi-implicit steps of `h` from rest with the auto solver.
pub fn moving_state(m: &Model, h: f64, steps: usize) -> Result<State> {
    let mut s = State::initial(m);
    let mut ws = Workspace::new(m, "auto")?;
    for _ in 0..steps {
        SemiImplicit.step(m, &mut s, h, &mut ws)?;
    }
    Ok(s)
}

/// What to time.
#[derive(Debug, Clone, Serialize)]
pub struct Options {
    /// Nodes per side.
    pub ns: Vec<usize>,
    pub choices: Vec<String>,
    /// Step size (s).
    pub h: f64,
    pub repeats: usize,
    /// A choice is not timed on larger sizes once a step took longer than this (s).
    pub max_step_s: f64,
    pub progress: bool,
    /// Further `cloth` parameters (`key=value`), e.g. `bend_jacobian=majorized`; `n` is set per size.
    pub params: Vec<(String, String)>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            ns: vec![16, 24, 32, 48, 64, 96, 128],
            choices: CHOICES.iter().map(|s| s.to_string()).collect(),
            h: 1.0 / 60.0,
            repeats: 3,
            max_step_s: 2.0,
            progress: true,
            params: Vec::new(),
        }
    }
}

impl Options {
    /// The size the tests use.
    pub fn tiny() -> Options {
        Options { ns: vec![6, 8, 12], repeats: 1, progress: false, ..Options::default() }
    }
}

/// One timed case.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    pub n: usize,
    pub dofs: usize,
    pub choice: String,
    /// Median wall time of a whole step and of its phases (s).
    pub step_s: f64,
    pub jacobians_s: f64,
    pub assembly_s: f64,
    /// The step's fused pass instead of the two above, where the solver has storage of its
    /// own: force, Jacobian blocks straight into the system and the right-hand-side product.
    pub fused_s: Option<f64>,
    pub factor_s: f64,
    pub solve_s: f64,
    /// Entries of the Cholesky factor (direct choices) or CG iterations of the step (PCG).
    pub factor_entries: Option<usize>,
    /// The factorisation's arithmetic `Σⱼ cⱼ²` over the factor's columns (direct choices).
    pub factor_flops: Option<f64>,
    pub cg_iterations: Option<usize>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time_case(m: &Model, start: &State, choice: &str, opts: &Options) -> Result<Timing> {
    let mut ws = Workspace::new(m, "sparse-lu")?;
    ws.replace_solver(m, solver_of(choice))?;
    let (factor_entries, factor_flops) = match choice {
        c if c.starts_with("pcg") => (None, None),
        c => {
            let mut s = SparseCholesky::with(
                if c.starts_with("nd") { Ordering::NestedDissection } else { Ordering::Amd },
                if c.ends_with("simplicial") { Variant::Simplicial } else { Variant::Supernodal },
            );
            s.analyze(&ws.asm.system)?;
            (s.factor_entries(), s.factor_flops())
        }
    };
    let h = opts.h;
    let (mut step, mut jac, mut asm, mut fused, mut fac, mut sol) = (vec![], vec![], vec![], vec![], vec![], vec![]);
    // consecutive steps from the start state (so PCG warm-starts from the previous step's Δv,
    // as in a run), one untimed first; after each timed step its phases are timed again on
    // the new state (the step's own right-hand side is not kept: a solve of h·F is the same
    // work for the direct solvers and close to it for PCG, warm-started likewise)
    let mut s = start.clone();
    SemiImplicit.step(m, &mut s, h, &mut ws)?;
    let mut iterations = Vec::new();
    for _ in 0..opts.repeats.max(1) {
        let t = Instant::now();
        let st = SemiImplicit.step(m, &mut s, h, &mut ws)?;
        step.push(t.elapsed().as_secs_f64());
        iterations.push(st.linear_iterations as f64);
        let t = Instant::now();
        ws.asm.eval_jacobians(m, &s.y, &s.v, s.t);
        jac.push(t.elapsed().as_secs_f64());
        // as the step does it: straight into the solver's storage when it has one
        let direct = ws.asm.has_direct();
        let t = Instant::now();
        if direct {
            ws.asm.assemble_direct(1.0, h, h * h, ws.solver.direct_values());
        } else {
            ws.asm.assemble(1.0, h, h * h);
        }
        asm.push(t.elapsed().as_secs_f64());
        if direct && ws.solver.direct_active() {
            // the semi-implicit step's own pass: rhs product with h·v, force into ws.f
            for (e, &v) in ws.e.iter_mut().zip(&s.v) {
                *e = h * v;
            }
            ws.a.fill(0.0);
            ws.rhs.fill(0.0);
            let t = Instant::now();
            let product = Product { s: h, xy: &ws.e, xv: &ws.a, out: &mut ws.rhs };
            let target = ws.solver.direct_values();
            ws.asm.assemble_fused(m, (&s.y, &s.v, s.t), Some(&mut ws.f), (1.0, h, h * h), Some(product), target);
            fused.push(t.elapsed().as_secs_f64());
        }
        let t = Instant::now();
        if !(direct && ws.solver.factor_direct()?) {
            ws.asm.assemble(1.0, h, h * h);
            ws.solver.factor(&ws.asm.system)?;
        }
        fac.push(t.elapsed().as_secs_f64());
        m.force(&s.y, &s.v, s.t, &mut ws.f);
        for i in 0..ws.rhs.len() {
            ws.rhs[i] = h * ws.f[i];
        }
        m.zero_fixed(&mut ws.rhs);
        ws.vt.copy_from_slice(&ws.dx);
        let t = Instant::now();
        ws.solver.solve(&ws.asm.system, &ws.rhs, &mut ws.vt)?;
        sol.push(t.elapsed().as_secs_f64());
    }
    let iterations = median(iterations) as usize;
    Ok(Timing {
        n: (m.ndof() / 3).isqrt(),
        dofs: m.ndof(),
        choice: choice.to_string(),
        step_s: median(step),
        jacobians_s: median(jac),
        assembly_s: median(asm),
        fused_s: (!fused.is_empty()).then(|| median(fused)),
        factor_s: median(fac),
        solve_s: median(sol),
        factor_entries,
        factor_flops,
        cg_iterations: choice.starts_with("pcg").then_some(iterations),
    })
}

#[derive(Serialize)]
struct Summary<'a> {
    experiment: &'static str,
    timings_machine_dependent: bool,
    options: &'a Options,
    /// Fitted exponent of step time against dofs per choice (over the sizes timed).
    exponents: Vec<(String, Option<f64>)>,
    skipped: &'a [String],
    timings: &'a [Timing],
}

/// Run the sweep and write `<reports>/cloth-perf/`.
pub fn run(opts: &Options, reports: &Path) -> Result<Report> {
    let dir = reports.join("cloth-perf");
    output::ensure_dir(&dir)?;
    let mut timings = Vec::new();
    let mut skipped = Vec::new();
    let bar = progress_bar(opts.progress, opts.ns.len() * opts.choices.len(), "cloth-perf");
    let mut too_slow: Vec<String> = Vec::new();
    for &n in &opts.ns {
        let m = perf_cloth_with(n, &opts.params)?;
        let start = moving_state(&m, opts.h, 10)?;
        for choice in &opts.choices {
            bar.inc(1);
            if too_slow.contains(choice) {
                skipped.push(format!("{choice} at n = {n}: a smaller size exceeded {} s per step", opts.max_step_s));
                continue;
            }
            match time_case(&m, &start, choice, opts) {
                Ok(t) => {
                    if t.step_s > opts.max_step_s {
                        too_slow.push(choice.clone());
                    }
                    timings.push(t);
                }
                Err(e) => skipped.push(format!("{choice} at n = {n}: {e}")),
            }
        }
    }
    bar.finish_and_clear();
    let f = |x: f64| format!("{x:.6e}");
    write_csv(
        &dir.join("timings.csv"),
        &[
            "n",
            "dofs",
            "choice",
            "step_s",
            "jacobians_s",
            "assembly_s",
            "factor_s",
            "solve_s",
            "factor_entries",
            "cg_iterations",
            "fused_s",
            "factor_flops",
        ],
        &timings
            .iter()
            .map(|t| {
                vec![
                    t.n.to_string(),
                    t.dofs.to_string(),
                    t.choice.clone(),
                    f(t.step_s),
                    f(t.jacobians_s),
                    f(t.assembly_s),
                    f(t.factor_s),
                    f(t.solve_s),
                    t.factor_entries.map_or(String::new(), |e| e.to_string()),
                    t.cg_iterations.map_or(String::new(), |e| e.to_string()),
                    t.fused_s.map_or(String::new(), f),
                    t.factor_flops.map_or(String::new(), f),
                ]
            })
            .collect::<Vec<_>>(),
    )?;
    let mut fig = Figure::new(
        format!("Semi-implicit cloth step (stretch, shear, bend), h = {:.4} s", opts.h),
        "degrees of freedom [-]",
        "time per step [s] (median)",
    );
    fig.x_log = true;
    fig.y_log = true;
    let mut exponents = Vec::new();
    let mut parts = Vec::new();
    for choice in &opts.choices {
        let pts: Vec<(f64, f64)> =
            timings.iter().filter(|t| &t.choice == choice).map(|t| (t.dofs as f64, t.step_s)).collect();
        if pts.is_empty() {
            continue;
        }
        let e = fitted_exponent(&pts);
        fig.series.push(Series::line_and_points(
            match e {
                Some(e) => format!("{choice} (exponent {e:.2})"),
                None => format!("{choice} (no fit)"),
            },
            pts.clone(),
        ));
        if let (Some(e), Some(last)) = (e, pts.last()) {
            parts.push(format!("{choice} {e:.2} ({:.1} ms at {} dofs)", 1e3 * last.1, last.0));
        }
        exponents.push((choice.clone(), e));
    }
    fig.save(&dir.join("cloth_step_scaling"))?;
    output::write_json(
        &dir.join("summary.json"),
        &Summary {
            experiment: "cloth-perf",
            timings_machine_dependent: true,
            options: opts,
            exponents,
            skipped: &skipped,
            timings: &timings,
        },
    )?;
    Ok(Report {
        experiment: "cloth-perf".into(),
        figures: vec![FigureEntry {
            file: "cloth-perf/cloth_step_scaling".into(),
            title: fig.title.clone(),
            caption: format!(
                "Fitted exponents of time per semi-implicit cloth step against dofs: {}. Phases (Jacobians, assembly, or the step's fused force-and-system pass; factorisation, solve) are in timings.csv. Timings are machine-dependent.",
                parts.join("; ")
            ),
        }],
        data: vec!["cloth-perf/timings.csv".into(), "cloth-perf/summary.json".into()],
    })
}
