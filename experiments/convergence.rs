//! `convergence`: error against step, fitted orders and work-precision diagrams
//! (writes `OUT/convergence/`).

use anyhow::Result;
use clap::Parser;
use pbm_testbed::experiments::convergence::Options;

#[derive(Parser)]
#[command(about = "Convergence orders and work-precision of every integrator")]
struct Cli {
    /// Models to run, comma separated (oscillator: exact solution; others: reference run).
    #[arg(long, value_delimiter = ',')]
    models: Option<Vec<String>>,
    /// Integrators to run, comma separated.
    #[arg(long, value_delimiter = ',')]
    integrators: Option<Vec<String>>,
    /// Largest step on the oscillator (s).
    #[arg(long, default_value_t = 1e-3)]
    h_largest_oscillator: f64,
    /// Largest step on the other models (s).
    #[arg(long, default_value_t = 1e-3)]
    h_largest_other: f64,
    /// Number of steps h, each half the previous.
    #[arg(long, default_value_t = 5)]
    h_count: usize,
    /// Linear solvers compared on the models other than the oscillator.
    #[arg(long, value_delimiter = ',', default_value = "dense-lu,sparse-cholesky,sparse-lu,cg")]
    solvers: Vec<String>,
    /// Repeats per timed run (median wall time).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Output directory (the experiment writes into OUT/convergence/).
    #[arg(long, default_value = "reports")]
    out: std::path::PathBuf,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let mut opts = Options::default();
    if let Some(m) = cli.models {
        opts.models = m.into_iter().map(|n| (n, vec![])).collect();
    }
    if let Some(i) = cli.integrators {
        opts.integrators = i;
    }
    opts.h_largest_oscillator = cli.h_largest_oscillator;
    opts.h_largest_other = cli.h_largest_other;
    opts.h_count = cli.h_count;
    opts.solvers = cli.solvers;
    opts.repeats = cli.repeats;
    pbm_testbed::experiments::run_from_binary("convergence", || {
        pbm_testbed::experiments::convergence::run(&opts, &cli.out)
    })?;
    Ok(())
}
