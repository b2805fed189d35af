//! Cost of one semi-implicit step against the number of degrees of freedom, per linear solver,
//! on chains (banded systems) and cubes (3-D lattices), and on the non-symmetric systems of the
//! damped chain and the default cloth. Writes `timings.csv`, `summary.json`
//! and log-log figures with fitted exponents into `<reports>/scaling/`. Timings are medians of
//! repeats after a warm-up, and depend on the machine.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use super::newton::{build_model, fitted_exponent, progress_bar, write_csv};
use super::{FigureEntry, Report};
use crate::error::Result;
use crate::io::output;
use crate::io::plot::{Figure, Series};
use crate::model::Model;
use crate::time::integrators::semi_implicit::SemiImplicit;
use crate::time::integrators::{Integrator, State, Workspace};

/// What to time.
#[derive(Debug, Clone, Serialize)]
pub struct Options {
    /// Chain sizes (free particles; 3n dofs).
    pub chain_ns: Vec<usize>,
    /// Cube sizes (particles per edge; 3n³ dofs). Skipped with a note if the cube does not build.
    pub cube_ns: Vec<usize>,
    pub solvers: Vec<String>,
    /// Damped chain sizes (c = 0.1 along the springs: a non-symmetric block-tridiagonal system).
    pub damped_chain_ns: Vec<usize>,
    /// Default cloth sizes (n × n nodes, exact damping Jacobian: non-symmetric; 3n² dofs).
    pub cloth_ns: Vec<usize>,
    /// The solvers of the non-symmetric families.
    pub nonsymmetric_solvers: Vec<String>,
    /// dense-lu is timed only up to this many dofs.
    pub dense_max_dofs: usize,
    /// Step size (s).
    pub h: f64,
    /// Untimed steps before the repeats.
    pub warmup_steps: usize,
    /// Most steps timed per repeat (fewer for slow cases, at least `min_steps_per_repeat`).
    pub steps_per_repeat: usize,
    pub min_steps_per_repeat: usize,
    /// Wall time a repeat aims for (s); decides the steps per repeat between the two bounds.
    pub target_repeat_s: f64,
    pub repeats: usize,
    /// A solver is not timed on larger sizes of a family once a step took longer than this (s).
    pub max_step_s: f64,
    pub progress: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            chain_ns: vec![100, 250, 630, 1600, 4000, 10000],
            cube_ns: (3..=10).collect(),
            solvers: vec!["dense-lu".into(), "sparse-cholesky".into(), "sparse-lu".into(), "cg".into()],
            damped_chain_ns: vec![100, 250, 630, 1600, 4000, 10000],
            cloth_ns: vec![8, 16, 32, 64],
            nonsymmetric_solvers: vec!["auto".into(), "sparse-lu".into(), "dense-lu".into()],
            dense_max_dofs: 1000,
            h: 1e-2,
            warmup_steps: 3,
            steps_per_repeat: 30,
            min_steps_per_repeat: 1,
            target_repeat_s: 0.05,
            repeats: 5,
            max_step_s: 0.25,
            progress: true,
        }
    }
}

impl Options {
    /// A few-second version for the tests.
    pub fn tiny() -> Options {
        Options {
            chain_ns: vec![500, 1500, 5000],
            cube_ns: vec![3, 4],
            solvers: vec!["sparse-cholesky".into(), "cg".into()],
            damped_chain_ns: vec![500, 1500],
            cloth_ns: vec![6, 10],
            nonsymmetric_solvers: vec!["auto".into(), "sparse-lu".into()],
            steps_per_repeat: 100,
            target_repeat_s: 0.02,
            repeats: 5,
            progress: false,
            ..Options::default()
        }
    }
}

/// One timed case.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    pub family: String,
    pub n: usize,
    pub dofs: usize,
    pub solver: String,
    /// Median over repeats of the mean time per step (s); NaN if the case failed.
    pub median_step_s: f64,
    pub min_step_s: f64,
    pub max_step_s: f64,
    pub steps_per_repeat: usize,
    pub failure: Option<String>,
}

/// The model of a family at size `n`. The cube starts high above the ground so that no contact
/// appears while it is timed, with undamped springs and frictionless ground (`c = 0`, `mu = 0`:
/// a damped spring's and friction's Jacobians are not symmetric, and Cholesky reads one
/// triangle, so the solvers would otherwise refuse it).
fn family_model(family: &str, n: usize) -> Result<Model> {
    match family {
        "cube" => build_model(
            "cube",
            &[("n", n.to_string()), ("height", "1000".into()), ("c", "0".into()), ("mu", "0".into())],
        ),
        "chain-damped" => build_model("chain", &[("n", n.to_string()), ("c", "0.1".into())]),
        _ => build_model(family, &[("n", n.to_string())]),
    }
}

/// A case being timed: its model, workspace and state live through all repeats.
struct Case {
    family: &'static str,
    n: usize,
    dofs: usize,
    solver: String,
    model: Model,
    ws: Workspace,
    state: State,
    /// Time of the probe step after the warm-up (s).
    probe_s: f64,
    steps: usize,
    per_step: Vec<f64>,
    failure: Option<String>,
}

impl Case {
    /// Build, warm up, and time one probe step (which decides the steps per repeat).
    fn set_up(opts: &Options, family: &'static str, n: usize, dofs: usize, solver: &str) -> Result<Case> {
        let model = family_model(family, n)?;
        let mut ws = Workspace::new(&model, solver)?;
        SemiImplicit.prepare(&model, &mut ws)?;
        let mut state = State::initial(&model);
        for _ in 0..opts.warmup_steps.max(1) {
            SemiImplicit.step(&model, &mut state, opts.h, &mut ws)?;
        }
        let t = Instant::now();
        SemiImplicit.step(&model, &mut state, opts.h, &mut ws)?;
        let probe_s = t.elapsed().as_secs_f64().max(1e-9);
        let steps = ((opts.target_repeat_s / probe_s).ceil() as usize)
            .clamp(opts.min_steps_per_repeat.max(1), opts.steps_per_repeat.max(1));
        Ok(Case {
            family,
            n,
            dofs,
            solver: solver.into(),
            model,
            ws,
            state,
            probe_s,
            steps,
            per_step: Vec::new(),
            failure: None,
        })
    }

    /// One timed repeat.
    fn repeat(&mut self, h: f64) {
        if self.failure.is_some() {
            return;
        }
        let t = Instant::now();
        for _ in 0..self.steps {
            if let Err(e) = SemiImplicit.step(&self.model, &mut self.state, h, &mut self.ws) {
                self.failure = Some(e.to_string());
                return;
            }
        }
        self.per_step.push(t.elapsed().as_secs_f64() / self.steps as f64);
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[derive(Serialize)]
struct Exponent {
    family: String,
    solver: String,
    /// Least-squares slope of log(median time per step) against log(dofs).
    exponent: Option<f64>,
    /// The same from the fastest repeat of each size: load from other processes only adds
    /// time, so this estimates the cost's growth more robustly on a busy machine.
    exponent_from_min: Option<f64>,
    dofs_range: (usize, usize),
}

#[derive(Serialize)]
struct Summary<'a> {
    experiment: &'static str,
    timings_machine_dependent: bool,
    note: &'static str,
    threads: usize,
    options: &'a Options,
    skipped: &'a [String],
    exponents: &'a [Exponent],
    timings: &'a [Timing],
}

/// The fitted exponent of `solver` on `family` from the timings.
fn exponent_of(timings: &[Timing], family: &str, solver: &str, from_min: bool) -> Option<f64> {
    let pts: Vec<(f64, f64)> = timings
        .iter()
        .filter(|t| t.family == family && t.solver == solver)
        .map(|t| (t.dofs as f64, if from_min { t.min_step_s } else { t.median_step_s }))
        .collect();
    fitted_exponent(&pts)
}

/// Run the experiment, writing into `reports_dir/scaling/`.
pub fn run(opts: &Options, reports_dir: &Path) -> Result<Report> {
    let dir = reports_dir.join("scaling");
    output::ensure_dir(&dir)?;
    let mut skipped = Vec::new();
    let mut families = vec![("chain", opts.chain_ns.clone(), &opts.solvers)];
    if !opts.cube_ns.is_empty() {
        match family_model("cube", opts.cube_ns[0]) {
            Ok(_) => families.push(("cube", opts.cube_ns.clone(), &opts.solvers)),
            Err(e) => skipped.push(format!("cube: {e}")),
        }
    }
    // the non-symmetric systems users get by default beside the symmetric ones
    families.push(("chain-damped", opts.damped_chain_ns.clone(), &opts.nonsymmetric_solvers));
    families.push(("cloth", opts.cloth_ns.clone(), &opts.nonsymmetric_solvers));
    families.retain(|f| !f.1.is_empty());
    let mut cases = Vec::new();
    for (family, ns, solvers) in &families {
        for &n in ns {
            let dofs = match *family {
                "cube" => 3 * n * n * n,
                "cloth" => 3 * n * n,
                _ => 3 * n,
            };
            for solver in solvers.iter() {
                if solver == "dense-lu" && dofs > opts.dense_max_dofs {
                    continue;
                }
                cases.push((*family, n, dofs, solver.clone()));
            }
        }
    }
    // Sequential on purpose (concurrent cases would disturb each other's timings), and the
    // repeats interleaved over all cases, so a slow spell of the machine affects every size alike.
    let bar = progress_bar(opts.progress, cases.len() * (1 + opts.repeats), "scaling: timing");
    let mut live: Vec<Case> = Vec::new();
    let mut timings = Vec::new();
    let failed_row = |family: &str, n: usize, dofs: usize, solver: &str, failure: String| Timing {
        family: family.into(),
        n,
        dofs,
        solver: solver.into(),
        median_step_s: f64::NAN,
        min_step_s: f64::NAN,
        max_step_s: f64::NAN,
        steps_per_repeat: 0,
        failure: Some(failure),
    };
    for (family, n, dofs, solver) in cases {
        bar.set_message(format!("scaling: setting up {family} n = {n}, {solver}"));
        bar.inc(1);
        let too_slow = live.iter().any(|c| c.family == family && c.solver == solver && c.probe_s > opts.max_step_s);
        if too_slow {
            skipped.push(format!(
                "{family} n = {n} with {solver}: not timed, a smaller size already took over {} s a step",
                opts.max_step_s
            ));
            continue;
        }
        match Case::set_up(opts, family, n, dofs, &solver) {
            Ok(c) => live.push(c),
            Err(e) => {
                skipped.push(format!("{family} n = {n} with {solver}: {e}"));
                timings.push(failed_row(family, n, dofs, &solver, e.to_string()));
            }
        }
    }
    for r in 0..opts.repeats.max(1) {
        bar.set_message(format!("scaling: repeat {}/{}", r + 1, opts.repeats.max(1)));
        for c in live.iter_mut() {
            c.repeat(opts.h);
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    for c in live {
        timings.push(match c.failure {
            Some(f) => {
                skipped.push(format!("{} n = {} with {}: {f}", c.family, c.n, c.solver));
                failed_row(c.family, c.n, c.dofs, &c.solver, f)
            }
            None => Timing {
                family: c.family.into(),
                n: c.n,
                dofs: c.dofs,
                solver: c.solver.clone(),
                min_step_s: c.per_step.iter().copied().fold(f64::INFINITY, f64::min),
                max_step_s: c.per_step.iter().copied().fold(0.0, f64::max),
                median_step_s: median(c.per_step),
                steps_per_repeat: c.steps,
                failure: None,
            },
        });
    }
    // Back in sweep order.
    let order = |t: &Timing| {
        let f = families.iter().position(|f| f.0 == t.family);
        (f, t.n, f.and_then(|f| families[f].2.iter().position(|s| *s == t.solver)))
    };
    timings.sort_by_key(order);

    write_csv(
        &dir.join("timings.csv"),
        &["family", "n", "dofs", "solver", "median_step_s", "min_step_s", "max_step_s", "steps_per_repeat", "failed"],
        &timings
            .iter()
            .map(|t| {
                vec![
                    t.family.clone(),
                    t.n.to_string(),
                    t.dofs.to_string(),
                    t.solver.clone(),
                    format!("{}", t.median_step_s),
                    format!("{}", t.min_step_s),
                    format!("{}", t.max_step_s),
                    t.steps_per_repeat.to_string(),
                    u8::from(t.failure.is_some()).to_string(),
                ]
            })
            .collect::<Vec<_>>(),
    )?;

    let mut exponents = Vec::new();
    let mut figures = Vec::new();
    for (family, _, solvers) in &families {
        let mut fig = Figure::new(
            format!("Time per semi-implicit step, {family} (h = {} s)", opts.h),
            "degrees of freedom [-]",
            "time per step [s] (median of repeats)",
        );
        fig.x_log = true;
        fig.y_log = true;
        let mut parts = Vec::new();
        for solver in solvers.iter() {
            let sel: Vec<&Timing> = timings.iter().filter(|t| t.family == *family && &t.solver == solver).collect();
            if sel.is_empty() {
                continue;
            }
            let e = exponent_of(&timings, family, solver, false);
            let d0 = sel.iter().map(|t| t.dofs).min().unwrap_or(0);
            let d1 = sel.iter().map(|t| t.dofs).max().unwrap_or(0);
            let label = match e {
                Some(e) => format!("{solver} (exponent {e:.2})"),
                None => format!("{solver} (no fit)"),
            };
            fig.series
                .push(Series::line_and_points(label, sel.iter().map(|t| (t.dofs as f64, t.median_step_s)).collect()));
            let last = sel.iter().filter(|t| t.failure.is_none()).max_by_key(|t| t.dofs);
            if let (Some(e), Some(l)) = (e, last) {
                parts.push(format!("{solver} {e:.2} ({:.2} ms at {} dofs)", 1e3 * l.median_step_s, l.dofs));
            }
            exponents.push(Exponent {
                family: family.to_string(),
                solver: solver.clone(),
                exponent: e,
                exponent_from_min: exponent_of(&timings, family, solver, true),
                dofs_range: (d0, d1),
            });
        }
        // Reference slope 1 through the first sparse-cholesky point (or the first point).
        let anchor = timings
            .iter()
            .filter(|t| t.family == *family && t.failure.is_none())
            .find(|t| t.solver == "sparse-cholesky")
            .or_else(|| timings.iter().find(|t| t.family == *family && t.failure.is_none()));
        if let Some(a) = anchor {
            let dmax = timings.iter().filter(|t| t.family == *family).map(|t| t.dofs).max().unwrap_or(a.dofs) as f64;
            let d0 = a.dofs as f64;
            fig.series.push(Series::dashed(
                "slope 1 (linear cost)",
                vec![(d0, 0.5 * a.median_step_s), (dmax, 0.5 * a.median_step_s * dmax / d0)],
            ));
        }
        fig.save(&dir.join(format!("scaling_{family}")))?;
        let structure = match *family {
            "chain" => "A chain's system is banded (block tridiagonal), so sparse solvers should cost O(dofs), while dense LU's factorisation grows like dofs³ (timed up to the dense limit only).",
            "chain-damped" => "Damping along the springs (c = 0.1) makes the chain's system non-symmetric but still block tridiagonal: auto's block LU costs O(dofs) like the symmetric block Thomas; sparse LU with pivoting is the general alternative.",
            "cloth" => "The default cloth's exact damping Jacobian is not symmetric: auto against sparse LU with partial pivoting on a 2-D grid, whose fill grows faster than linearly.",
            _ => "A cube's 3-D lattice gives fill-in in direct factorisations, so their exponents exceed 1.",
        };
        figures.push(FigureEntry {
            file: format!("scaling/scaling_{family}"),
            title: fig.title.clone(),
            caption: format!("Fitted exponents of time per step against dofs on the {family}: {}. {structure} Timings are machine-dependent.", parts.join("; ")),
        });
    }

    let summary = Summary {
        experiment: "scaling",
        timings_machine_dependent: true,
        note: "wall-clock timings on the machine that ran this; compare exponents, not absolute times",
        threads: rayon::current_num_threads(),
        options: opts,
        skipped: &skipped,
        exponents: &exponents,
        timings: &timings,
    };
    output::write_json(&dir.join("summary.json"), &summary)?;
    for s in &skipped {
        eprintln!("scaling: skipped {s}");
    }
    Ok(Report {
        experiment: "scaling".into(),
        figures,
        data: vec!["scaling/timings.csv".into(), "scaling/summary.json".into()],
    })
}
