//! `stability`: measured against predicted stability limits, swept over stiffness, and the
//! integrators' stability regions (writes `OUT/stability/`).

use anyhow::Result;
use clap::Parser;
use pbm_testbed::experiments::stability::{logspace, Options};

#[derive(Parser)]
#[command(about = "Stability limits (measured vs predicted) and stability regions")]
struct Cli {
    /// Models to run, comma separated (e.g. oscillator,chain,cube).
    #[arg(long, value_delimiter = ',')]
    models: Option<Vec<String>>,
    /// Integrators to run, comma separated.
    #[arg(long, value_delimiter = ',')]
    integrators: Option<Vec<String>>,
    /// Smallest swept stiffness k (N/m).
    #[arg(long, default_value_t = 10.0)]
    k_min: f64,
    /// Largest swept stiffness k (N/m).
    #[arg(long, default_value_t = 1000.0)]
    k_max: f64,
    /// Number of log-spaced stiffness values.
    #[arg(long, default_value_t = 5)]
    k_count: usize,
    /// Oscillator damping c (N·s/m).
    #[arg(long, default_value_t = 4.0)]
    oscillator_c: f64,
    /// Chain spring damping c (N·s/m).
    #[arg(long, default_value_t = 0.5)]
    chain_c: f64,
    /// Horizon of each trial run (s).
    #[arg(long, default_value_t = 20.0)]
    t_end: f64,
    /// Horizon for models with more than 100 dofs (s).
    #[arg(long, default_value_t = 2.0)]
    t_end_large: f64,
    /// Search range of h (s).
    #[arg(long, default_value_t = 1e-6)]
    h_min: f64,
    #[arg(long, default_value_t = 1.0)]
    h_max: f64,
    /// Cells per axis of the region pictures.
    #[arg(long, default_value_t = 240)]
    region_resolution: usize,
    /// Output directory (the experiment writes into OUT/stability/).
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
    opts.k_values = logspace(cli.k_min, cli.k_max, cli.k_count);
    opts.oscillator_c = cli.oscillator_c;
    opts.chain_c = cli.chain_c;
    opts.t_end = cli.t_end;
    opts.t_end_large = cli.t_end_large;
    opts.h_min = cli.h_min;
    opts.h_max = cli.h_max;
    opts.region_resolution = cli.region_resolution;
    pbm_testbed::experiments::run_from_binary("stability", || {
        pbm_testbed::experiments::stability::run(&opts, &cli.out)
    })?;
    Ok(())
}
