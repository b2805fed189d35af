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
    #[arg(long, default_value_t = 100)]
    guides: usize,
    /// Elements per guide.
    #[arg(long, default_value_t = 10)]
    elements: usize,
    /// Interpolated render hairs.
    #[arg(long, default_value_t = 100_000)]
    render_hairs: usize,
    /// Points per render hair.
    #[arg(long, default_value_t = 32)]
    points: usize,
    /// Head motion: turn, nod, shake, none.
    #[arg(long, default_value = "turn")]
    motion: String,
    /// Integrator.
    #[arg(long, default_value = "semi-implicit")]
    integrator: String,
    /// Step size (s).
    #[arg(long, default_value_t = 1.0 / 60.0)]
    h: f64,
    /// Simulated time (s).
    #[arg(long, default_value_t = 2.5)]
    duration: f64,
    /// GIF frames.
    #[arg(long, default_value_t = 50)]
    frames: usize,
    /// Full-size PNG frames per curl.
    #[arg(long, default_value_t = 4)]
    png_frames: usize,
    /// Image size (pixels, square; the GIF is half).
    #[arg(long, default_value_t = 1024)]
    size: usize,
    /// Curls to compare (the first two side by side). wavy and curly are unstable from the draped start (see README).
    #[arg(long, value_delimiter = ',', default_value = "straight")]
    curls: Vec<String>,
    /// Seed of the render hairs.
    #[arg(long, default_value_t = 2024)]
    seed: u64,
    /// Extra head-model parameter key=value (repeatable).
    #[arg(long = "param")]
    params: Vec<String>,
    /// The few-second test size.
    #[arg(long)]
    tiny: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let mut o = if a.tiny {
        Options::tiny()
    } else {
        Options {
            guides: a.guides,
            elements: a.elements,
            render_hairs: a.render_hairs,
            points: a.points,
            h: a.h,
            duration: a.duration,
            frames: a.frames,
            png_frames: a.png_frames,
            size: a.size,
            seed: a.seed,
            ..Options::default()
        }
    };
    o.motion = a.motion;
    o.integrator = a.integrator;
    o.curls = a.curls;
    for p in &a.params {
        let (k, v) = p.split_once('=').ok_or_else(|| anyhow::anyhow!("--param {p}: write it as key=value"))?;
        o.params.push((k.to_string(), v.to_string()));
    }
    if o.curls.is_empty() {
        anyhow::bail!("--curls: give at least one of straight, wavy, curly");
    }
    pbm_testbed::experiments::run_from_binary("head", || head::run(&o, &a.out))?;
    Ok(())
}
