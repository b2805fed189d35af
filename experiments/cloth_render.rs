//! `cloth-render`: shaded renders of the cloth (drape GIF/PNG, explicit-vs-semi-implicit
//! blow-up of the hanging cloth) into reports/cloth/.

use std::path::PathBuf;

use clap::Parser;
use pbm_testbed::experiments::cloth_render::{self, Options};

#[derive(Parser)]
#[command(about = "Shaded renders of the cloth: the drape and the explicit-Euler blow-up")]
struct Args {
    /// Reports directory (the experiment writes into OUT/cloth/).
    #[arg(long, default_value = "reports")]
    out: PathBuf,
    /// Nodes per side.
    #[arg(long)]
    n: Option<usize>,
    /// The few-second test size.
    #[arg(long)]
    tiny: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let mut o = if a.tiny { Options::tiny() } else { Options::default() };
    if let Some(n) = a.n {
        anyhow::ensure!(n >= 2, "--n must be at least 2 (nodes per side)");
        o.n = n;
    }
    pbm_testbed::experiments::run_from_binary("cloth-render", || cloth_render::run(&o, &a.out))?;
    Ok(())
}
