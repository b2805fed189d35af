//! `strand`: Frenet frame figure of a Super-Helix at rest, natural-helix errors and the cantilever
//! table of both strand kinds (writes `OUT/strand/`).

use anyhow::Result;
use clap::Parser;
use pbm_testbed::experiments::strand::{run, Options};

#[derive(Parser)]
#[command(about = "Frenet frames, natural helix and cantilever convergence of the hair strands")]
struct Cli {
    /// Natural curvature κ of the figure's helix (1/m).
    #[arg(long, default_value_t = 40.0)]
    curvature: f64,
    /// Natural torsion τ of the figure's helix (1/m).
    #[arg(long, default_value_t = 30.0)]
    torsion: f64,
    /// Elements of the figure's strand.
    #[arg(long, default_value_t = 10)]
    elements: usize,
    /// Element counts of the cantilever table, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "4,8,16,32")]
    cantilever: Vec<usize>,
    /// Output directory (the experiment writes into OUT/strand/).
    #[arg(long, default_value = "reports")]
    out: std::path::PathBuf,
}

fn main() -> Result<()> {
    let c = Cli::parse();
    let o = Options {
        curvature: c.curvature,
        torsion: c.torsion,
        elements: c.elements,
        cantilever: c.cantilever,
        ..Options::default()
    };
    pbm_testbed::experiments::run_from_binary("strand", || run(&o, &c.out))?;
    Ok(())
}
