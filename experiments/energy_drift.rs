//! `energy-drift`: energy over long runs of the undamped models, and the drift rate against h
//! (writes `OUT/energy-drift/`).

use anyhow::Result;
use clap::Parser;
use pbm_testbed::experiments::energy_drift::Options;

#[derive(Parser)]
#[command(about = "Energy drift of every integrator on the undamped models")]
struct Cli {
    /// Models to run, comma separated (damping and friction are switched off).
    #[arg(long, value_delimiter = ',')]
    models: Option<Vec<String>>,
    /// Integrators to run, comma separated.
    #[arg(long, value_delimiter = ',')]
    integrators: Option<Vec<String>>,
    /// Steps h (s), comma separated.
    #[arg(long, value_delimiter = ',', default_value = "0.001,0.002,0.004,0.008")]
    h: Vec<f64>,
    /// Run length (s).
    #[arg(long, default_value_t = 20.0)]
    t_end: f64,
    /// Run length for models with more than 100 dofs (s).
    #[arg(long, default_value_t = 2.0)]
    t_end_large: f64,
    /// Most rows of ε(t) per run in the CSV.
    #[arg(long, default_value_t = 1000)]
    max_rows: usize,
    /// Output directory (the experiment writes into OUT/energy-drift/).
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
    opts.h_values = cli.h;
    opts.t_end = cli.t_end;
    opts.t_end_large = cli.t_end_large;
    opts.max_rows = cli.max_rows;
    pbm_testbed::experiments::run_from_binary("energy-drift", || {
        pbm_testbed::experiments::energy_drift::run(&opts, &cli.out)
    })?;
    Ok(())
}
