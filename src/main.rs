//! `pbm`: the testbed's command line. It only wires models, integrators, solvers and the driver
//! together; every number it prints comes from the library.

use clap::{Args, Parser, Subcommand};
use pbm_testbed::driver::{self, RunConfig};
use pbm_testbed::integrators::{self, Merit, NewtonSettings};
use pbm_testbed::{models, params, run_output, solvers, stability, statics, verify, Model, PbmError};
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;

/// `println!` that ends the program quietly when stdout is a closed pipe (`pbm list | head -1`).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout().lock(), $($arg)*) {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
            anyhow::bail!("writing to stdout: {e}");
        }
    }};
}

#[derive(Parser)]
#[command(
    name = "pbm",
    version,
    about = "Verification-focused testbed for time integrators of physically based animation"
)]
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
    #[arg(long, allow_negative_numbers = true)]
    newton_max_iterations: Option<usize>,
    /// Turn the Newton line search off.
    #[arg(long)]
    no_line_search: bool,
    /// What the Newton line search decreases: `residual` (Armijo on ‖r‖₂), `energy` (the stage's
    /// incremental potential, approximate Wolfe test on its slope r·Δv), or `auto` (energy when
    /// every force allows it: symmetric Jacobians, or the head's contacts with exact friction).
    #[arg(long, default_value = "auto")]
    newton_merit: String,
    /// When Newton's stage Jacobian is evaluated and factorised: `every-iteration` (full Newton),
    /// `every-step` (at each step's first iteration, then chord iterations while they contract),
    /// `reuse` (kept with its factor across iterations and steps while the iterations contract
    /// and h stays the same). The semi-implicit step always takes a fresh one.
    #[arg(long, default_value = "every-iteration")]
    newton_jacobian: String,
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
            jacobian: integrators::JacobianPolicy::parse(&self.newton_jacobian)?,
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

#[derive(Args)]
struct SimulateArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Integrator name (see `pbm list`).
    #[arg(long)]
    integrator: String,
    /// Time step (s).
    #[arg(long, allow_negative_numbers = true)]
    h: f64,
    /// Number of steps.
    #[arg(long, allow_negative_numbers = true)]
    steps: usize,
    /// Linear solver (see `pbm list`).
    #[arg(long, default_value = "auto")]
    solver: String,
    /// Output folder: created if missing, refused if it already holds files (unless --force).
    /// The run writes into a temporary folder beside it and renames that into place when done.
    #[arg(long)]
    out: PathBuf,
    /// Replace an --out that already holds files, whole (its old contents are removed).
    #[arg(long)]
    force: bool,
    /// Also write every K-th frame (the start included) as DIR/frames/frame_00000.obj, ...
    #[arg(long, allow_negative_numbers = true)]
    obj_every: Option<usize>,
    /// Reject a step that fails (Newton, linear solver, non-finite) or changes a cloth
    /// edge's length by more than 10 % and retry it as two half steps (up to 8 halvings;
    /// BDF2 in its variable-step form); summary.json then has an "adaptive" object with the counts.
    #[arg(long)]
    adaptive: bool,
    /// Stop (exit 3) once |E(t) − E(0)| exceeds G times the initial energy scale
    /// K₀ + Σ|Uᵢ(y₀)| + ‖F(y₀)‖·size (see `pbm_testbed::run_output`).
    #[arg(long, default_value_t = 1e6, allow_negative_numbers = true)]
    max_energy_growth: f64,
    /// On a blow-up or a Newton failure, write what was computed, with its "status" in summary.json.
    #[arg(long)]
    keep_partial: bool,
    #[command(flatten)]
    newton: NewtonArgs,
}

#[derive(Subcommand)]
enum Command {
    /// List models (with parameters and defaults), integrators and solvers.
    List {
        /// Show only this model, in full.
        model: Option<String>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Run a simulation and write DIR/energy.csv and DIR/summary.json.
    Simulate(SimulateArgs),
    /// Find the largest stable step by bisection and compare with linear stability analysis.
    Stability {
        #[command(flatten)]
        model: ModelArgs,
        #[arg(long)]
        integrator: String,
        /// Horizon of each trial run (s).
        #[arg(long, default_value_t = stability::StabilityOptions::default().t_end, allow_negative_numbers = true)]
        t_end: f64,
        /// Unstable once the energy above rest exceeds G times its initial value.
        #[arg(long, default_value_t = stability::StabilityOptions::default().growth, allow_negative_numbers = true)]
        growth: f64,
        /// Smallest step searched (s).
        #[arg(long, default_value_t = stability::StabilityOptions::default().h_min, allow_negative_numbers = true)]
        h_min: f64,
        /// Largest step searched (s).
        #[arg(long, default_value_t = stability::StabilityOptions::default().h_max, allow_negative_numbers = true)]
        h_max: f64,
        #[arg(long, default_value = "auto")]
        solver: String,
        /// Largest first-order dimension 2n·(1 + history) for the dense eigen-analysis behind
        /// `predicted_h_max` (larger models report it as not computed).
        #[arg(long, default_value_t = stability::StabilityOptions::default().max_dense, allow_negative_numbers = true)]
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
        #[arg(long, default_value_t = 8, allow_negative_numbers = true)]
        samples: usize,
        /// Seed of the random states.
        #[arg(long, default_value_t = 1, allow_negative_numbers = true)]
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
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(),
        Err(e) => {
            let text = e.render().to_string();
            // clap's message without its usage block and hints, on one line
            let line: Vec<&str> = text
                .lines()
                .map(str::trim)
                .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
                .filter(|l| !l.is_empty() && !l.starts_with("tip:"))
                .collect();
            eprintln!("error: {}; see --help", line.join(" ").trim_start_matches("error: "));
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let msg = format!("{e:#}").replace('\n', " ");
            eprintln!("error: {msg}");
            ExitCode::from(match e.downcast_ref::<PbmError>() {
                Some(PbmError::BlewUp { .. } | PbmError::NonFiniteState { .. }) => 3,
                Some(PbmError::Interrupted { .. }) => 130,
                _ => 2,
            })
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::List { model, json } => list(model.as_deref(), json),
        Command::Simulate(args) => simulate(&args),
        Command::Stability { model, integrator, t_end, growth, h_min, h_max, solver, max_dense, json, newton } => {
            let m = model.build()?;
            solvers::validate_name(&solver)?;
            let newton = newton.settings()?;
            let integ = integrators::by_name(&integrator, newton)?;
            let opts = stability::StabilityOptions {
                t_end,
                growth,
                h_min,
                h_max,
                solver,
                newton,
                max_dense,
                ..Default::default()
            };
            if h_min >= h_max {
                anyhow::bail!("--h-min ({h_min}) must be below --h-max ({h_max})");
            }
            let report = stability::search(&m, integ.as_ref(), &opts)?;
            if json {
                say!("{}", serde_json::to_string(&report)?);
            } else {
                say!(
                    "{} on {}: measured h_max = {:.6e} s{}; predicted {}",
                    report.integrator,
                    report.model,
                    report.h_max,
                    if report.bounded { "" } else { " (stable over the whole range)" },
                    report.predicted_h_max.map_or(report.predicted_status.clone(), |p| format!("{p:.6e} s"))
                );
                // Where the map turns unstable slowly (ρ − 1 ∝ h², undamped modes under explicit
                // Euler) the growth budget, not ρ = 1, is what the measurement sees: say so.
                if let (Some(p), Some(g)) = (report.predicted_h_max, report.predicted_h_max_within_growth) {
                    if p > 0.0 && (g / p - 1.0).abs() > 0.1 {
                        say!(
                            "  the spectral radius first exceeds 1 + {:e} at {p:.6e} s but grows slowly: energy stays within {}× over {} s up to {g:.6e} s (predicted from ρ^(2T/h) ≤ G)",
                            stability::NEUTRAL_TOLERANCE,
                            report.growth,
                            report.t_end
                        );
                    }
                }
            }
            Ok(())
        }
        Command::CheckJacobian { model, samples, seed, json } => {
            let opts = verify::JacobianCheckOptions::default();
            let (m, shrunk) =
                models::build_within(&model.model, &params::parse_assignments(&model.params)?, opts.max_dofs)?;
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
                say!("{}", serde_json::to_string(&report)?);
            } else {
                say!("{}", jacobian_table(&report));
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
                say!("{}", serde_json::to_string(&value)?);
            } else {
                say!("{}", serde_json::to_string_pretty(&value)?);
            }
            if !eq.converged {
                return Err(PbmError::NoEquilibrium {
                    iterations: eq.iterations,
                    residual: eq.residual,
                    tolerance: eq.tolerance,
                }
                .into());
            }
            Ok(())
        }
    }
}

fn params_json(m: &Model) -> serde_json::Value {
    serde_json::Value::Object(m.params.iter().map(|(k, v)| (k.clone(), json!(v))).collect())
}

fn param_json(p: &params::ParamSpec) -> serde_json::Value {
    json!({
        "name": p.name, "default": p.default, "help": p.help, "type": p.type_name(), "unit": p.unit(),
        "min": p.min().map(|(m, _)| m), "min_exclusive": p.min().map(|(_, s)| s), "choices": p.choices(),
    })
}

fn list(only: Option<&str>, as_json: bool) -> anyhow::Result<()> {
    let chosen: Vec<&models::ModelInfo> = match only {
        Some(name) => vec![models::info(name)?],
        None => models::CATALOGUE.iter().collect(),
    };
    let model_list: Vec<_> = chosen
        .iter()
        .map(|m| json!({"name": m.name, "summary": m.summary, "params": m.params.iter().map(param_json).collect::<Vec<_>>()}))
        .collect();
    let integ: Vec<_> = integrators::descriptions().iter().map(|(n, d)| json!({"name": n, "summary": d})).collect();
    let solv: Vec<_> = solvers::descriptions().iter().map(|(n, d)| json!({"name": n, "summary": d})).collect();
    if as_json {
        let v = match only {
            Some(_) => model_list[0].clone(),
            None => json!({"models": model_list, "integrators": integ, "solvers": solv}),
        };
        say!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    if only.is_none() {
        say!("models (NAME = DEFAULT  TYPE RANGE [UNIT]  HELP):");
    }
    for m in &chosen {
        say!("  {:<12} {}", m.name, m.summary);
        for p in m.params {
            let unit = p.unit().map_or(String::new(), |u| format!(" [{u}]"));
            say!("      {:<18} = {:<10} {} {}{}  {}", p.name, p.default, p.type_name(), p.range_text(), unit, p.help);
        }
    }
    if only.is_some() {
        return Ok(());
    }
    say!("integrators:");
    for (n, d) in integrators::descriptions() {
        say!("  {n:<26} {d}");
    }
    say!("solvers:");
    for (n, d) in solvers::descriptions() {
        say!("  {n:<16} {d}");
    }
    Ok(())
}

/// Validate everything cheap, check `--out`, build, run streaming into a temporary folder beside
/// `--out`, and move it into place only when complete (or, with `--keep-partial`, after a blow-up
/// or a Newton failure, with that status).
fn simulate(a: &SimulateArgs) -> anyhow::Result<()> {
    if a.obj_every == Some(0) {
        anyhow::bail!("--obj-every must be at least 1 (write every K-th frame)");
    }
    if !(a.max_energy_growth > 0.0 && a.max_energy_growth.is_finite()) {
        anyhow::bail!("--max-energy-growth must be a finite number > 0 (got {:.3e})", a.max_energy_growth);
    }
    integrators::check_step(a.h)?;
    let newton = a.newton.settings()?;
    let integ = integrators::by_name(&a.integrator, newton.clone())?;
    solvers::validate_name(&a.solver)?;
    run_output::check_out(&a.out, a.force)?;
    if a.solver == "dense-lu" {
        // its n² is known from the footprint: refuse before building the model
        solvers::dense_lu::ensure_fits(
            models::footprint(&a.model.model, &params::parse_assignments(&a.model.params)?)?.dofs,
        )?;
    }
    let m = a.model.build()?;
    if a.obj_every.is_some() {
        pbm_testbed::obj::drawing_of(&m)?;
    }
    let what =
        || format!("the output of {} steps{}", a.steps, if a.obj_every.is_some() { " with its frames" } else { "" });
    pbm_testbed::memory::ensure_disk(what, run_output::output_bytes(&m, a.steps as f64, a.obj_every), &a.out)?;
    let staging = run_output::Staging::begin(&a.out, a.force)?;
    let _ = ctrlc::set_handler(run_output::request_interrupt);
    let cfg = RunConfig { h: a.h, steps: a.steps, solver: a.solver.clone(), newton: newton.clone(), progress: true };
    let mut recorder = run_output::RunRecorder::new(&staging, &m, a.max_energy_growth)?;
    let mut frames = a.obj_every.map(|k| pbm_testbed::obj::ObjStream::new(&staging, &m, k)).transpose()?;
    let mut observers: Vec<&mut dyn driver::Observer> = vec![&mut recorder];
    if let Some(f) = frames.as_mut() {
        observers.push(f);
    }
    let run = if a.adaptive {
        pbm_testbed::adaptive::run(&m, integ.as_ref(), &cfg, Default::default(), &mut observers)
            .map(|(o, a)| (o, Some(a)))
    } else {
        driver::run(&m, integ.as_ref(), &cfg, &mut observers).map(|o| (o, None))
    };
    drop(observers);
    recorder.finish()?;
    let mut summary = json!({
        "model": m.name,
        "params": params_json(&m),
        "ndof": m.ndof(),
        "integrator": integ.name(),
        "h": a.h,
        "steps": a.steps,
        "newton": {
            "abs_tol": newton.abs_tol, "rel_tol": newton.rel_tol, "max_iterations": newton.max_iterations,
            "line_search": newton.line_search, "merit": a.newton.newton_merit,
            "jacobian": newton.jacobian.name(),
        },
        "flags": {
            "adaptive": a.adaptive, "obj_every": a.obj_every, "max_energy_growth": a.max_energy_growth,
            "keep_partial": a.keep_partial, "force": a.force,
        },
        "version": env!("CARGO_PKG_VERSION"),
        "git_commit": option_env!("PBM_GIT_COMMIT").filter(|c| !c.is_empty()),
        "energy0": recorder.first[3],
        "energy_end": recorder.last[3],
        "energy_growth": recorder.growth(),
        "frames": frames.as_ref().map_or(0, |f| f.written),
    });
    let (outcome, adaptive_stats) = match run {
        Ok(r) => r,
        Err(e) => {
            let status = run_output::status_of(&e);
            if a.keep_partial && matches!(status, "blew_up" | "newton_failed") {
                summary["status"] = json!(status);
                summary["solver"] = json!(a.solver);
                summary["error"] = json!(e.to_string());
                summary["steps_completed"] = json!(recorder.steps);
                summary["t_end"] = json!(recorder.t);
                summary["x_end"] = json!(recorder.y);
                summary["v_end"] = json!(recorder.v);
                write_summary(&staging, &summary)?;
                staging.commit()?;
            }
            return Err(match (e, m.newton_hint) {
                (e @ PbmError::NewtonDidNotConverge { .. }, Some(hint)) => anyhow::anyhow!("{e}; {hint}"),
                (e, _) => e.into(),
            });
        }
    };
    summary["status"] = json!("ok");
    summary["solver"] = json!(outcome.solver);
    summary["solver_reason"] = json!(outcome.solver_reason);
    summary["steps_completed"] = json!(recorder.steps);
    summary["t_end"] = json!(outcome.state.t);
    summary["x_end"] = json!(outcome.state.y);
    summary["v_end"] = json!(outcome.state.v);
    summary["newton_iterations"] = json!(outcome.stats.newton_iterations);
    summary["newton"]["factorizations"] = json!(outcome.stats.factorizations);
    summary["newton"]["factorizations_per_step"] =
        json!(outcome.stats.factorizations as f64 / outcome.stats.steps.max(1) as f64);
    summary["counters"] = json!(outcome.stats);
    summary["wall_s"] = json!(outcome.wall_s);
    if let Some(s) = adaptive_stats {
        summary["adaptive"] = json!(s);
    }
    if let Some(c) = m.kinematics.as_ref().and_then(|k| k.counters()) {
        summary["model_counters"] = c;
    }
    if let Some(tip) = models::strand::tip(&m, &outcome.state.y) {
        summary["tip"] = json!(tip);
    }
    write_summary(&staging, &summary)?;
    staging.commit()?;
    eprintln!(
        "wrote {}: {} steps in {:.1} s, energy {:.3e} → {:.3e} J",
        a.out.display(),
        recorder.steps,
        outcome.wall_s,
        recorder.first[3],
        recorder.last[3]
    );
    Ok(())
}

fn write_summary(staging: &run_output::Staging, summary: &serde_json::Value) -> anyhow::Result<()> {
    let mut text = serde_json::to_string_pretty(summary)?;
    text.push('\n');
    staging.write("summary.json", text.as_bytes())?;
    Ok(())
}

/// The human form of a Jacobian check: one row per force (worst relative errors of `∂F/∂y` and
/// `∂F/∂ẏ`, entries outside the declared pattern, `F = −∇U` and symmetry errors), then the notes.
fn jacobian_table(r: &verify::JacobianReport) -> String {
    use std::fmt::Write as _;
    let num = |x: f64| if x == 0.0 { "0".to_string() } else { format!("{x:.1e}") };
    let opt = |x: Option<f64>| x.map_or("-".to_string(), num);
    let mut s = String::new();
    let seed = r.seed.map_or(String::new(), |s| format!(", seed {s}"));
    let _ = writeln!(s, "check-jacobian {}: {} dofs, {} states{seed}", r.model, r.ndof, r.states_checked);
    let _ = writeln!(
        s,
        "  {:<26} {:>10} {:>10} {:>8} {:>10} {:>10}  result",
        "force", "∂F/∂y rel", "∂F/∂ẏ rel", "outside", "F+∇U", "asymmetry"
    );
    for f in r.forces.iter().chain(std::iter::once(&r.total)) {
        let result = match (f.pass, f.inexact.is_empty()) {
            (true, true) => "pass".to_string(),
            (true, false) => "pass (inexact by design: see notes)".to_string(),
            (false, _) => format!("FAIL {:?}", f.failed),
        };
        let _ = writeln!(
            s,
            "  {:<26} {:>10} {:>10} {:>8} {:>10} {:>10}  {result}",
            f.name,
            num(f.max_rel_error_dfdy),
            num(f.max_rel_error_dfdv),
            f.outside_pattern.len(),
            opt(f.gradient_error),
            opt(f.symmetry_error),
        );
    }
    for n in &r.notes {
        let _ = writeln!(s, "note: {n}");
    }
    let _ = write!(s, "{}", if r.pass { "pass" } else { "FAIL" });
    s
}
