//! `newton`: Newton iterations, residual histories and semi-implicit departure (reports/newton/).

use std::path::PathBuf;

use clap::Parser;
use pbm_testbed::experiments::newton::{self, Options};

#[derive(Parser)]
#[command(about = "Newton iterations per step, residual history of one step, semi-implicit vs backward Euler")]
struct Args {
    /// Reports directory (the experiment writes into OUT/newton/).
    #[arg(long, default_value = "reports")]
    out: PathBuf,
    /// Models of the iteration sweep.
    #[arg(long, value_delimiter = ',')]
    models: Option<Vec<String>>,
    /// Implicit integrators of the iteration sweep.
    #[arg(long, value_delimiter = ',')]
    integrators: Option<Vec<String>>,
    /// Stiffnesses k (N/m).
    #[arg(long, value_delimiter = ',')]
    ks: Option<Vec<f64>>,
    /// Smallest step of the sweeps (s).
    #[arg(long, default_value_t = 1e-3)]
    h_min: f64,
    /// Largest step of the sweeps (s).
    #[arg(long, default_value_t = 1e-1)]
    h_max: f64,
    /// Number of steps sizes (log-spaced) of the iteration sweep.
    #[arg(long, default_value_t = 7)]
    h_count: usize,
    /// Simulated time of each sweep run (s).
    #[arg(long, default_value_t = 1.0)]
    duration: f64,
    /// Models of the semi-implicit vs backward-Euler comparison.
    #[arg(long, value_delimiter = ',')]
    departure_models: Option<Vec<String>>,
    /// The few-second test size.
    #[arg(long)]
    tiny: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let mut o = if a.tiny { Options::tiny() } else { Options::default() };
    if !a.tiny {
        o.hs = newton::log_space(a.h_min, a.h_max, a.h_count);
        o.departure_hs = newton::log_space(a.h_min, a.h_max, 9);
        o.duration = a.duration;
    }
    if let Some(v) = a.models {
        o.models = v;
    }
    if let Some(v) = a.integrators {
        o.integrators = v;
    }
    if let Some(v) = a.ks {
        o.ks = v;
    }
    if let Some(v) = a.departure_models {
        o.departure_models = v;
    }
    pbm_testbed::experiments::run_from_binary("newton", || newton::run(&o, &a.out))?;
    Ok(())
}
