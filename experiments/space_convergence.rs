//! `space-convergence`: the spatial discretisations under refinement against independent
//! references (strand sag against the elastica, first bending frequency, natural helix, hanging
//! cloth), with observed orders and grid-convergence indices (writes `OUT/space-convergence/`).

use anyhow::Result;
use clap::Parser;
use pbm_testbed::experiments::space_convergence::{run, Options};

#[derive(Parser)]
#[command(about = "Space convergence of the strands and the cloth, with orders and GCI")]
struct Cli {
    /// Element counts of the strand studies, comma separated (each twice the last).
    #[arg(long, value_delimiter = ',', default_value = "5,10,20,40,80")]
    elements: Vec<usize>,
    /// Strand lengths of the sag study (m), comma separated.
    #[arg(long, value_delimiter = ',', default_value = "0.01,0.05,0.1")]
    lengths: Vec<f64>,
    /// Nodes per side of the hanging cloth, comma separated (n − 1 doubling).
    #[arg(long, value_delimiter = ',', default_value = "5,9,17,33")]
    cloth: Vec<usize>,
    /// Output directory (the experiment writes into OUT/space-convergence/).
    #[arg(long, default_value = "reports")]
    out: std::path::PathBuf,
}

fn main() -> Result<()> {
    let c = Cli::parse();
    let o = Options { elements: c.elements, lengths: c.lengths, cloth: c.cloth, ..Options::default() };
    pbm_testbed::experiments::run_from_binary("space-convergence", || run(&o, &c.out))?;
    Ok(())
}
