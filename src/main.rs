//! `pbm`: the testbed's command line. It only wires models, integrators, solvers and the driver
//! together; every number it prints comes from the library.

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use pbm_testbed::driver::{self, EnergyRecorder, RunConfig};
use pbm_testbed::integrators::{self, Merit, NewtonSettings};
use pbm_testbed::{models, output, params, solvers, stability, statics, verify, Model, PbmError};
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "pbm", version, about = "Verification-focused testbed for time integrators of physically based animation")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Args, Clone)]
struct ModelArgs {
    /// Model name (see `pbm list`).
    #[arg(long)]
    model: String,
    /// Model parameter override, `key=value` (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE")]
    params: Vec<String>,
}

impl ModelArgs {
    fn build(&self) -> anyhow::Result<Model> {
        let overrides = params::parse_assignments(&self.params)?;
        Ok(models::build(&self.model, &overrides)?)
    }
}

#[derive(Args, Clone)]
struct NewtonArgs {
    /// Newton absolute tolerance on ‖r‖₂, in the model's units [default: 0: the test is relative].
    #[arg(long, allow_negative_numbers = true)]
    newton_abs_tol: Option<f64>,
    /// Newton tolerance relative to the problem's force (or impulse) scale
    /// [default: 1e-9 for time steps, 1e-10 for `static`].
    #[arg(long, allow_negative_numbers = true)]
    newton_rel_tol: Option<f64>,
    /// Most Newton iterations per step [default: 25; 500 for `static`].
    #[arg(long)]
    newton_max_iterations: Option<usize>,
    /// Turn the Newton line search off.
    #[arg(long)]
    no_line_search: bool,
    /// What the Newton line search decreases: `residual` (Armijo on ‖r‖₂), `energy` (the stage's
    /// incremental potential, approximate Wolfe test on its slope r·Δv), or `auto` (energy when
    /// every force allows it: symmetric Jacobians, or the head's contacts with exact friction).
    #[arg(long, default_value = "auto")]
    newton_merit: String,
}

impl NewtonArgs {
    /// The tolerances and iteration cap given, each defaulting to `(abs, rel, max)`.
    fn tolerances(&self, (abs, rel, max): (f64, f64, usize)) -> anyhow::Result<(f64, f64, usize)> {
        let (abs, rel) = (self.newton_abs_tol.unwrap_or(abs), self.newton_rel_tol.unwrap_or(rel));
        for (what, v) in [("--newton-abs-tol", abs), ("--newton-rel-tol", rel)] {
            if !(v >= 0.0 && v.is_finite()) {
                anyhow::bail!("{what} must be a finite number ≥ 0 (got {v})");
            }
        }
        let max = self.newton_max_iterations.unwrap_or(max);
        if max == 0 {
            anyhow::bail!("--newton-max-iterations must be at least 1");
        }
        Ok((abs, rel, max))
    }

    fn settings(&self) -> anyhow::Result<NewtonSettings> {
        let d = NewtonSettings::default();
        let (abs_tol, rel_tol, max_iterations) = self.tolerances((d.abs_tol, d.rel_tol, d.max_iterations))?;
        Ok(NewtonSettings {
            abs_tol,
            rel_tol,
            max_iterations,
            line_search: !self.no_line_search,
            merit: Merit::parse(&self.newton_merit)?,
            ..d
        })
    }

    /// The static solve's settings (its own defaults; the line-search options do not apply).
    fn static_settings(&self) -> anyhow::Result<statics::StaticSettings> {
        let d = statics::StaticSettings::default();
        let (abs_tol, rel_tol, max_iterations) = self.tolerances((d.abs_tol, d.rel_tol, d.max_iterations))?;
        Ok(statics::StaticSettings { abs_tol, rel_tol, max_iterations })
    }
}

#[derive(Subcommand)]
enum Command {
    /// List models (with parameters and defaults), integrators and solvers.
    List {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Run a simulation and write DIR/energy.csv and DIR/summary.json.
    Simulate {
        #[command(flatten)]
        model: ModelArgs,
        /// Integrator name (see `pbm list`).
        #[arg(long)]
        integrator: String,
        /// Time step (s).
        #[arg(long)]
        h: f64,
        /// Number of steps.
        #[arg(long)]
        steps: usize,
        /// Linear solver (see `pbm list`).
        #[arg(long, default_value = "auto")]
        solver: String,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Also write every K-th frame (the start included) as DIR/frames/frame_00000.obj, ...
        #[arg(long)]
        obj_every: Option<usize>,
        /// Reject a step that fails (Newton, linear solver, non-finite) or changes a cloth
        /// edge's length by more than 10 % and retry it as two half steps (up to 8 halvings;
        /// BDF2 in its variable-step form); summary.json then has an "adaptive" object with the counts.
        #[arg(long)]
        adaptive: bool,
        #[command(flatten)]
        newton: NewtonArgs,
    },
    /// Find the largest stable step by bisection and compare with linear stability analysis.
    Stability {
        #[command(flatten)]
        model: ModelArgs,
        #[arg(long)]
        integrator: String,
        /// Horizon of each trial run (s).
        #[arg(long, default_value_t = stability::StabilityOptions::default().t_end)]
        t_end: f64,
        /// Unstable once the energy above rest exceeds G times its initial value.
        #[arg(long, default_value_t = stability::StabilityOptions::default().growth)]
        growth: f64,
        /// Smallest step searched (s).
        #[arg(long, default_value_t = stability::StabilityOptions::default().h_min)]
        h_min: f64,
        /// Largest step searched (s).
        #[arg(long, default_value_t = stability::StabilityOptions::default().h_max)]
        h_max: f64,
        #[arg(long, default_value = "auto")]
        solver: String,
        /// Largest first-order dimension 2n·(1 + history) for the dense eigen-analysis behind
        /// `predicted_h_max` (larger models report it as not computed).
        #[arg(long, default_value_t = stability::StabilityOptions::default().max_dense)]
        max_dense: usize,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        newton: NewtonArgs,
    },
    /// Check every force's ∂F/∂y and ∂F/∂ẏ against central finite differences (deliberately
    /// inexact ones against their definition; above the dense limit, on the model's small counts).
    CheckJacobian {
        #[command(flatten)]
        model: ModelArgs,
        /// Random states to check (the initial state is always checked too).
        #[arg(long, default_value_t = 8)]
        samples: usize,
        /// Seed of the random states.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        json: bool,
    },
    /// Solve for static equilibrium F(y, 0) = 0 from the initial state.
    Static {
        #[command(flatten)]
        model: ModelArgs,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        newton: NewtonArgs,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let msg = format!("{e:#}").replace('\n', " ");
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::List { json } => list(json),
        Command::Simulate { model, integrator, h, steps, solver, out, obj_every, adaptive, newton } => {
            simulate(&model, &integrator, h, steps, &solver, &out, obj_every, adaptive, &newton)
        }
        Command::Stability { model, integrator, t_end, growth, h_min, h_max, solver, max_dense, json, newton } => {
            let m = model.build()?;
            solvers::validate_name(&solver)?;
            let newton = newton.settings()?;
            let integ = integrators::by_name(&integrator, newton)?;
            let opts = stability::StabilityOptions { t_end, growth, h_min, h_max, solver, newton, max_dense, ..Default::default() };
            if h_min >= h_max {
                anyhow::bail!("--h-min ({h_min}) must be below --h-max ({h_max})");
            }
            let report = stability::search(&m, integ.as_ref(), &opts)?;
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!(
                    "{} on {}: measured h_max = {:.6e} s{}; predicted {}",
                    report.integrator,
                    report.model,
                    report.h_max,
                    if report.bounded { "" } else { " (stable over the whole range)" },
                    report.predicted_h_max.map_or(report.predicted_status.clone(), |p| format!("{p:.6e} s"))
                );
            }
            Ok(())
        }
        Command::CheckJacobian { model, samples, seed, json } => {
            let opts = verify::JacobianCheckOptions::default();
            let (m, shrunk) = models::build_within(&model.model, &params::parse_assignments(&model.params)?, opts.max_dofs)?;
            let mut report = verify::check_model_samples(&m, samples, seed, &opts)?;
            if !shrunk.is_empty() {
                let counts: Vec<String> = shrunk.iter().map(|(k, v)| format!("{k}={v}")).collect();
                report.notes.insert(
                    0,
                    format!(
                        "the given parameters exceed the dense check's max_dofs = {} degrees of freedom: checked with {} ({} dofs; the physics per element is the same)",
                        opts.max_dofs,
                        counts.join(" "),
                        m.ndof()
                    ),
                );
            }
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&report)?);
            }
            if !report.pass {
                anyhow::bail!("Jacobian check failed for model '{}': see the report above", m.name);
            }
            Ok(())
        }
        Command::Static { model, json, newton } => {
            let m = model.build()?;
            let settings = newton.static_settings()?;
            let eq = statics::attempt(&m, &m.y0, &settings)?;
            let mut value = json!({
                "model": m.name, "params": params_json(&m), "x": eq.x, "residual": eq.residual,
                "residual_scale": eq.residual_scale, "tolerance": eq.tolerance, "converged": eq.converged,
                "iterations": eq.iterations, "potential_energy": eq.potential_energy,
                "newton": {"abs_tol": settings.abs_tol, "rel_tol": settings.rel_tol, "max_iterations": settings.max_iterations},
            });
            if let Some(tip) = models::strand::tip(&m, &eq.x) {
                value["tip"] = json!(tip);
            }
            if json {
                println!("{}", serde_json::to_string(&value)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&value)?);
            }
            if !eq.converged {
                return Err(PbmError::NoEquilibrium { iterations: eq.iterations, residual: eq.residual, tolerance: eq.tolerance }.into());
            }
            Ok(())
        }
    }
}

fn params_json(m: &Model) -> serde_json::Value {
    serde_json::Value::Object(m.params.iter().map(|(k, v)| (k.clone(), json!(v))).collect())
}

fn list(as_json: bool) -> anyhow::Result<()> {
    let model_list: Vec<_> = models::CATALOGUE
        .iter()
        .map(|m| {
            json!({
                "name": m.name, "summary": m.summary,
                "params": m.params.iter().map(|p| json!({"name": p.name, "default": p.default, "help": p.help})).collect::<Vec<_>>(),
            })
        })
        .collect();
    let integ: Vec<_> = integrators::descriptions().iter().map(|(n, d)| json!({"name": n, "summary": d})).collect();
    let solv: Vec<_> = solvers::descriptions().iter().map(|(n, d)| json!({"name": n, "summary": d})).collect();
    if as_json {
        println!("{}", serde_json::to_string_pretty(&json!({"models": model_list, "integrators": integ, "solvers": solv}))?);
        return Ok(());
    }
    println!("models:");
    for m in models::CATALOGUE {
        println!("  {:<12} {}", m.name, m.summary);
        for p in m.params {
            println!("      {:<10} = {:<10} {}", p.name, p.default, p.help);
        }
    }
    println!("integrators:");
    for (n, d) in integrators::descriptions() {
        println!("  {n:<26} {d}");
    }
    println!("solvers:");
    for (n, d) in solvers::descriptions() {
        println!("  {n:<16} {d}");
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn simulate(
    model: &ModelArgs,
    integrator: &str,
    h: f64,
    steps: usize,
    solver: &str,
    out: &PathBuf,
    obj_every: Option<usize>,
    adaptive: bool,
    newton: &NewtonArgs,
) -> anyhow::Result<()> {
    let m = model.build()?;
    if obj_every == Some(0) {
        anyhow::bail!("--obj-every must be at least 1 (write every K-th frame)");
    }
    let mut frames = pbm_testbed::obj::ObjFrames::new(&m, obj_every.unwrap_or(1));
    let newton = newton.settings()?;
    let integ = integrators::by_name(integrator, newton)?;
    integrators::check_step(h)?;
    solvers::validate_name(solver)?;
    let cfg = RunConfig { h, steps, solver: solver.to_string(), newton, progress: true };
    let mut energy = EnergyRecorder::with_capacity(steps);
    let mut observers: Vec<&mut dyn driver::Observer> = vec![&mut energy];
    if obj_every.is_some() {
        observers.push(&mut frames);
    }
    let run = if adaptive {
        pbm_testbed::adaptive::run(&m, integ.as_ref(), &cfg, Default::default(), &mut observers).map(|(o, a)| (o, Some(a)))
    } else {
        driver::run(&m, integ.as_ref(), &cfg, &mut observers).map(|o| (o, None))
    };
    let (outcome, adaptive_stats) = match (run, m.newton_hint) {
        (Err(e @ PbmError::NewtonDidNotConverge { .. }), Some(hint)) => anyhow::bail!("{e}; {hint}"),
        (r, _) => r?,
    };
    drop(observers);
    output::ensure_dir(out)?;
    if obj_every.is_some() {
        frames.write(out).context("writing OBJ frames")?;
    }
    let csv = output::csv_string(&["t", "kinetic", "potential", "total"], energy.rows.iter().map(|r| r.to_vec()));
    output::write_atomic(&out.join("energy.csv"), csv.as_bytes()).context("writing energy.csv")?;
    let e0 = energy.rows.first().map_or(f64::NAN, |r| r[3]);
    let e1 = energy.rows.last().map_or(f64::NAN, |r| r[3]);
    let mut summary = json!({
        "model": m.name,
        "params": params_json(&m),
        "ndof": m.ndof(),
        "integrator": integ.name(),
        "solver": outcome.solver,
        "h": h,
        "steps": steps,
        "t_end": outcome.state.t,
        "x_end": outcome.state.y,
        "v_end": outcome.state.v,
        "energy0": e0,
        "energy_end": e1,
        "newton_iterations": outcome.stats.newton_iterations,
        "counters": outcome.stats,
        "wall_s": outcome.wall_s,
    });
    if let Some(a) = adaptive_stats {
        summary["adaptive"] = json!(a);
    }
    if let Some(c) = m.kinematics.as_ref().and_then(|k| k.counters()) {
        summary["model_counters"] = c;
    }
    if let Some(tip) = models::strand::tip(&m, &outcome.state.y) {
        summary["tip"] = json!(tip);
    }
    output::write_json(&out.join("summary.json"), &summary).context("writing summary.json")?;
    Ok(())
}
