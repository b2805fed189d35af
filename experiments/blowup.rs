//! `blowup`: the jelly cube under explicit and semi-implicit Euler at one h, as a GIF and a film
//! strip (reports/blowup/).

use std::path::PathBuf;

use clap::Parser;
use pbm_testbed::experiments::blowup::{self, Options};

#[derive(Parser)]
#[command(about = "Animated GIF and film strip of the cube blowing up under explicit Euler")]
struct Args {
    /// Reports directory (the experiment writes into OUT/blowup/).
    #[arg(long, default_value = "reports")]
    out: PathBuf,
    /// Step size (s); without it the smallest candidate at which explicit Euler blows up is used.
    #[arg(long)]
    h: Option<f64>,
    /// Candidate steps of the search (s).
    #[arg(long, value_delimiter = ',')]
    h_candidates: Option<Vec<f64>>,
    /// Integrators side by side.
    #[arg(long, value_delimiter = ',')]
    integrators: Option<Vec<String>>,
    /// Cube parameter override key=value (repeatable).
    #[arg(long = "param")]
    params: Vec<String>,
    /// Simulated time (s).
    #[arg(long, default_value_t = 1.0)]
    duration: f64,
    /// GIF frames.
    #[arg(long, default_value_t = 80)]
    frames: usize,
    /// The few-second test size.
    #[arg(long)]
    tiny: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let mut o = if a.tiny { Options::tiny() } else { Options::default() };
    o.h = a.h;
    if let Some(v) = a.h_candidates {
        o.h_candidates = v;
    }
    if let Some(v) = a.integrators {
        o.integrators = v;
    }
    for p in &a.params {
        let (k, v) = p.split_once('=').ok_or_else(|| anyhow::anyhow!("--param {p}: write it as key=value"))?;
        o.cube_params.push((k.to_string(), v.to_string()));
    }
    if !a.tiny {
        o.duration = a.duration;
        o.frames = a.frames;
    }
    pbm_testbed::experiments::run_from_binary("blowup", || blowup::run(&o, &a.out))?;
    Ok(())
}
