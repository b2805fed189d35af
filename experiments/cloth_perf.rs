//! `cloth-perf`: time per semi-implicit cloth step and its phases against n×n nodes, per
//! linear-solver choice (reports/cloth-perf/).

use std::path::PathBuf;

use clap::Parser;
use pbm_testbed::experiments::cloth_perf::{self, Options};

#[derive(Parser)]
#[command(about = "Time per semi-implicit cloth step (and phases) against n×n nodes, per solver choice")]
struct Args {
    /// Reports directory (the experiment writes into OUT/cloth-perf/).
    #[arg(long, default_value = "reports")]
    out: PathBuf,
    /// Nodes per side.
    #[arg(long, value_delimiter = ',')]
    ns: Option<Vec<usize>>,
    /// Solver choices: amd-supernodal, amd-simplicial, nd-supernodal, nd-simplicial, pcg-jacobi, pcg-block-jacobi, pcg-multigrid.
    #[arg(long, value_delimiter = ',')]
    choices: Option<Vec<String>>,
    /// Timed repeats per case (the median is reported).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// The few-second test size.
    #[arg(long)]
    tiny: bool,
    /// A further cloth parameter, `key=value` (repeatable), e.g. `--param bend_jacobian=majorized`.
    #[arg(long = "param")]
    params: Vec<String>,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let mut o = if a.tiny { Options::tiny() } else { Options::default() };
    if let Some(v) = a.ns {
        o.ns = v;
    }
    if let Some(v) = a.choices {
        for c in &v {
            if !cloth_perf::CHOICES.contains(&c.as_str()) {
                anyhow::bail!("unknown choice '{c}'; known: {}", cloth_perf::CHOICES.join(", "));
            }
        }
        o.choices = v;
    }
    if !a.tiny {
        o.repeats = a.repeats;
    }
    for kv in &a.params {
        let Some((k, v)) = kv.split_once('=') else {
            anyhow::bail!("--param '{kv}': write it as key=value, e.g. --param bend_jacobian=majorized");
        };
        if k == "n" {
            anyhow::bail!("--param n: the sizes come from --ns");
        }
        o.params.push((k.to_string(), v.to_string()));
    }
    pbm_testbed::experiments::run_from_binary("cloth-perf", || cloth_perf::run(&o, &a.out))?;
    Ok(())
}
