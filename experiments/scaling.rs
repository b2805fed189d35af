//! `scaling`: time per semi-implicit step against dofs for each linear solver (reports/scaling/).

use std::path::PathBuf;

use clap::Parser;
use pbm_testbed::experiments::scaling::{self, Options};

#[derive(Parser)]
#[command(about = "Time per semi-implicit step against degrees of freedom, per linear solver")]
struct Args {
    /// Reports directory (the experiment writes into OUT/scaling/).
    #[arg(long, default_value = "reports")]
    out: PathBuf,
    /// Chain sizes (free particles).
    #[arg(long, value_delimiter = ',')]
    chain_ns: Option<Vec<usize>>,
    /// Cube sizes (particles per edge); empty to skip the cube.
    #[arg(long, value_delimiter = ',')]
    cube_ns: Option<Vec<usize>>,
    /// Linear solvers.
    #[arg(long, value_delimiter = ',')]
    solvers: Option<Vec<String>>,
    /// dense-lu only up to this many dofs.
    #[arg(long, default_value_t = 1000)]
    dense_max_dofs: usize,
    /// Timed repeats per case (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Most steps timed per repeat.
    #[arg(long, default_value_t = 30)]
    steps_per_repeat: usize,
    /// The few-second test size.
    #[arg(long)]
    tiny: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let mut o = if a.tiny { Options::tiny() } else { Options::default() };
    if let Some(v) = a.chain_ns {
        o.chain_ns = v;
    }
    if let Some(v) = a.cube_ns {
        o.cube_ns = v;
    }
    if let Some(v) = a.solvers {
        o.solvers = v;
    }
    if !a.tiny {
        o.dense_max_dofs = a.dense_max_dofs;
        o.repeats = a.repeats;
        o.steps_per_repeat = a.steps_per_repeat;
    }
    pbm_testbed::experiments::run_from_binary("scaling", || scaling::run(&o, &a.out))?;
    Ok(())
}
