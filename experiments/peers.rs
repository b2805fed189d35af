//! `peers`: the damped chain under backward Euler beside diffsol and russell_ode (reports/peers/).
//! Run through `scripts/peers.sh`, which builds the peer programs first.

use std::path::PathBuf;

use clap::Parser;
use pbm_testbed::experiments::peers::{self, Options};

#[derive(Parser)]
#[command(about = "Time per step of the damped chain beside the peer programs in ../shared/peers/")]
struct Args {
    /// Reports directory (the experiment writes into OUT/peers/).
    #[arg(long, default_value = "reports")]
    out: PathBuf,
    /// The diffsol_chain3d binary.
    #[arg(long)]
    diffsol: Option<PathBuf>,
    /// The russell_chain3d binary.
    #[arg(long)]
    russell: Option<PathBuf>,
    /// Chain sizes (free particles).
    #[arg(long, value_delimiter = ',')]
    ns: Option<Vec<usize>>,
    /// Runs per program and size (the median is reported).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Steps per run.
    #[arg(long, default_value_t = 200)]
    steps: usize,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let mut o =
        Options { diffsol: a.diffsol, russell: a.russell, repeats: a.repeats, steps: a.steps, ..Options::default() };
    if let Some(ns) = a.ns {
        o.ns = ns;
    }
    pbm_testbed::experiments::run_from_binary("peers", || peers::run(&o, &a.out))?;
    Ok(())
}
