//! `head`: a head of hair — guides simulated with contact, 10⁵ interpolated hairs rendered to PNG
//! frames, a GIF (straight | curly) and a comparison image, with measured penetrations in
//! `summary.json` (reports/head/).

use std::path::PathBuf;

use clap::Parser;
use pbm_testbed::experiments::head::{self, Options};

#[derive(Parser)]
#[command(about = "Head of hair: simulate guides with contact, interpolate and render hairs")]
struct Args {
    /// Output directory.
    #[arg(long, default_value = "reports/head")]
    out: PathBuf,
    /// Guide strands.
    #[arg(long)]
    guides: Option<usize>,
    /// Elements per guide.
    #[arg(long)]
    elements: Option<usize>,
    /// Interpolated render hairs.
    #[arg(long)]
    render_hairs: Option<usize>,
    /// Points per render hair.
    #[arg(long)]
    points: Option<usize>,
    /// Head motion: turn, nod, shake, none.
    #[arg(long)]
    motion: Option<String>,
    /// Integrator.
    #[arg(long)]
    integrator: Option<String>,
    /// Step size (s).
    #[arg(long)]
    h: Option<f64>,
    /// Simulated time (s).
    #[arg(long)]
    duration: Option<f64>,
    /// GIF frames.
    #[arg(long)]
    frames: Option<usize>,
    /// Full-size PNG frames per curl.
    #[arg(long)]
    png_frames: Option<usize>,
    /// Image size (pixels, square; the GIF is half).
    #[arg(long)]
    size: Option<usize>,
    /// Curls to compare (the first two side by side; default straight,curly).
    #[arg(long, value_delimiter = ',')]
    curls: Vec<String>,
    /// Seed of the render hairs.
    #[arg(long)]
    seed: Option<u64>,
    /// Extra head-model parameter key=value (repeatable).
    #[arg(long = "param")]
    params: Vec<String>,
    /// The few-second test size.
    #[arg(long)]
    tiny: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let mut o = if a.tiny { Options::tiny() } else { Options::default() };
    o.guides = a.guides.unwrap_or(o.guides);
    o.elements = a.elements.unwrap_or(o.elements);
    o.render_hairs = a.render_hairs.unwrap_or(o.render_hairs);
    o.points = a.points.unwrap_or(o.points);
    o.h = a.h.unwrap_or(o.h);
    o.duration = a.duration.unwrap_or(o.duration);
    o.frames = a.frames.unwrap_or(o.frames);
    o.png_frames = a.png_frames.unwrap_or(o.png_frames);
    o.size = a.size.unwrap_or(o.size);
    o.seed = a.seed.unwrap_or(o.seed);
    o.motion = a.motion.unwrap_or(o.motion);
    o.integrator = a.integrator.unwrap_or(o.integrator);
    if !a.curls.is_empty() {
        o.curls = a.curls;
    }
    for p in &a.params {
        let (k, v) = p.split_once('=').ok_or_else(|| anyhow::anyhow!("--param {p}: write it as key=value"))?;
        o.params.push((k.to_string(), v.to_string()));
    }
    pbm_testbed::experiments::run_from_binary("head", || head::run(&o, &a.out))?;
    Ok(())
}
