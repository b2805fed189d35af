//! `head`: the head-of-hair pipeline end to end — simulate the guides (`head` model) under a
//! scripted motion with contact, interpolate render hairs every frame, render PNG frames, a GIF
//! (straight and curly side by side) and a straight-vs-curly comparison, and record the measured
//! maximum penetrations (hair–head and hair–hair) and the guides' crossings through each other
//! between steps ([`penetration::crossings`]) in `summary.json`.

use super::{FigureEntry, Report};
use crate::error::Result;
use crate::io::output;
use crate::io::plot::{Canvas, GifWriter};
use crate::model::params::Params;
use crate::model::Model;
use crate::physics::hair::broad_phase::SegmentGrid;
use crate::physics::hair::interpolation::HairSet;
use crate::physics::hair::penetration::{self, PenetrationMax};
use crate::physics::hair::render::{render, Camera, Image};
use crate::physics::models::head::{build_scene, HeadScene, SPECS};
use crate::time::driver::{self, Observer, RunConfig};
use crate::time::integrators::{self, NewtonSettings, State, StepStats};
use serde_json::json;
use std::path::Path;
use std::time::Instant;

/// Sizes and settings of the experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    pub guides: usize,
    pub elements: usize,
    pub render_hairs: usize,
    /// Points per render hair.
    pub points: usize,
    pub motion: String,
    pub integrator: String,
    pub h: f64,
    /// Simulated time (s).
    pub duration: f64,
    /// GIF frames (evenly spaced over the run).
    pub frames: usize,
    /// Full-size PNG frames per curl (evenly spaced).
    pub png_frames: usize,
    /// Full image size (pixels, square); GIF frames are half of it.
    pub size: usize,
    /// Render-hair fan-out at the tip (m).
    pub spread: f64,
    pub seed: u64,
    /// Curls compared (first two go side by side).
    pub curls: Vec<String>,
    /// Extra `head` model parameters `key=value`.
    pub params: Vec<(String, String)>,
}

impl Default for Options {
    /// The report size: 64 guides at h = 1/240, straight and curly side by side (the pictures'
    /// resolution in time; [`Options::real_time`] is the h = 1/60 report).
    fn default() -> Self {
        Options {
            guides: 64,
            elements: 10,
            render_hairs: 50_000,
            points: 32,
            motion: "turn".into(),
            integrator: "semi-implicit".into(),
            h: 1.0 / 240.0,
            duration: 1.5,
            frames: 16,
            png_frames: 2,
            size: 768,
            spread: 0.006,
            seed: 2024,
            curls: vec!["straight".into(), "curly".into()],
            params: Vec::new(),
        }
    }
}

impl Options {
    /// The real-time report: the default head (100 guides × 10 elements) at h = 1/60. Curly tips
    /// moving ~2 m/s travel 3 cm a step: the post-step impacts (`hair_impacts=true`) keep them out
    /// of the head and from passing through each other (without them the 64-guide report scene
    /// measured 21 mm into the head and 141 crossings at this step).
    pub fn real_time() -> Options {
        Options { guides: 100, h: 1.0 / 60.0, ..Options::default() }
    }

    /// The few-second test size.
    pub fn tiny() -> Options {
        Options {
            guides: 12,
            elements: 5,
            render_hairs: 2_000,
            points: 12,
            duration: 0.25,
            frames: 3,
            png_frames: 1,
            size: 128,
            ..Options::default()
        }
    }
}

/// Penetrations every step and guide states at the frame times.
struct Recorder<'a> {
    scene: &'a HeadScene,
    grid: SegmentGrid,
    max: PenetrationMax,
    frame_steps: Vec<usize>,
    frames: Vec<(f64, Vec<f64>)>,
    step: usize,
    /// The last state, for the crossings of the step since.
    last: Vec<f64>,
}

impl Observer for Recorder<'_> {
    fn observe(&mut self, _m: &Model, s: &State, _st: &StepStats) -> Result<()> {
        let p = penetration::measure(self.scene, &s.y, s.t, &mut self.grid);
        self.max.add(&p, s.t);
        if !self.last.is_empty() {
            self.max.hair_crossings += penetration::crossings(self.scene, &self.last, &s.y);
        }
        self.last.clone_from(&s.y);
        if self.frame_steps.contains(&self.step) {
            self.frames.push((s.t, s.y.clone()));
        }
        self.step += 1;
        Ok(())
    }
}

/// One simulated curl.
struct CurlRun {
    curl: String,
    scene: HeadScene,
    hairs: HairSet,
    frames: Vec<(f64, Vec<f64>)>,
    max: PenetrationMax,
    step_ms: f64,
    newton_iterations: usize,
    pairs_end: usize,
}

fn simulate(o: &Options, curl: &str, frame_steps: &[usize], steps: usize) -> Result<CurlRun> {
    let mut overrides: Vec<(String, String)> = vec![
        ("guides".into(), o.guides.to_string()),
        ("elements".into(), o.elements.to_string()),
        ("curl".into(), curl.into()),
        ("motion".into(), o.motion.clone()),
        // the draped, untangled start: the rest helices of wavy and curly guides cross
        ("start".into(), "combed".into()),
    ];
    overrides.extend(o.params.iter().cloned());
    let params = Params::resolve("head", &SPECS, &overrides)?;
    let (model, scene) = build_scene(&params)?;
    let integ = integrators::by_name(&o.integrator, NewtonSettings::default())?;
    let mut cfg = RunConfig::new(o.h, steps);
    cfg.progress = true;
    let mut rec = Recorder {
        scene: &scene,
        grid: penetration::grid_for(&scene),
        max: PenetrationMax::default(),
        frame_steps: frame_steps.to_vec(),
        frames: Vec::new(),
        step: 0,
        last: Vec::new(),
    };
    let out = driver::run(&model, integ.as_ref(), &cfg, &mut [&mut rec])?;
    let (frames, max) = (rec.frames, rec.max);
    let hairs = HairSet::new(&scene, o.render_hairs, o.points, o.spread, o.seed);
    let pairs_end = scene.contact.pairs();
    Ok(CurlRun {
        curl: curl.into(),
        scene,
        hairs,
        frames,
        max,
        step_ms: 1e3 * out.wall_s / steps.max(1) as f64,
        newton_iterations: out.stats.newton_iterations,
        pairs_end,
    })
}

/// Interpolate and render one frame of a run; returns the image and the interpolation and render times (s).
fn frame(run: &mut CurlRun, k: usize, size: usize, buf: &mut Vec<[f32; 3]>) -> (Image, f64, f64) {
    let (t, y) = (run.frames[k].0, run.frames[k].1.clone());
    buf.resize(run.hairs.count * run.hairs.points, [0.0; 3]);
    let t0 = Instant::now();
    run.hairs.sample_guides(&run.scene, &y);
    run.hairs.interpolate(&run.scene.head, t, buf);
    let ti = t0.elapsed().as_secs_f64();
    let cam = Camera::head_view(size, size, run.scene.head.radius, run.scene.length);
    let t1 = Instant::now();
    let img = render(buf, run.hairs.points, &run.hairs.tone, &run.scene.head, t, &cam);
    (img, ti, t1.elapsed().as_secs_f64())
}

fn canvas(img: &Image, label: &str) -> Result<Canvas> {
    let mut c = Canvas::from_rgb(img.width as u32, img.height as u32, img.rgb.clone()).expect("sizes agree");
    let size = (img.width as u32 / 32).clamp(10, 28);
    c.text((8, 6), label, size)?;
    Ok(c)
}

/// Run the experiment, writing into `out` (e.g. `reports/head`).
pub fn run(o: &Options, out: &Path) -> Result<Report> {
    output::ensure_dir(out)?;
    let steps = (o.duration / o.h).round().max(1.0) as usize;
    let nf = o.frames.max(1);
    let frame_steps: Vec<usize> = (0..nf).map(|k| ((k + 1) * steps) / nf).collect();
    let mut runs = Vec::new();
    for curl in &o.curls {
        runs.push(simulate(o, curl, &frame_steps, steps)?);
    }
    let dir_name = out.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "head".into());
    let mut files = Vec::new();
    let mut buf = Vec::new();
    let (mut interp_s, mut render_s, mut renders) = (Vec::new(), 0.0, 0usize);
    // GIF: the first two curls side by side at half size
    let gif_path = out.join("head.gif");
    let half = (o.size / 2).max(16);
    let shown = runs.len().min(2);
    let mut gif = GifWriter::new(&gif_path, (shown * half + 2 * (shown - 1)) as u32, half as u32, 60)?;
    let mut hashes = Vec::new();
    for k in 0..nf.min(runs[0].frames.len()) {
        let mut panels = Vec::new();
        for run in runs.iter_mut().take(shown) {
            let (img, ti, tr) = frame(run, k, half, &mut buf);
            interp_s.push(ti);
            render_s += tr;
            renders += 1;
            hashes.push(img.hash());
            panels.push(canvas(&img, &format!("{}  t = {:.2} s", run.curl, run.frames[k].0))?);
        }
        let refs: Vec<&Canvas> = panels.iter().collect();
        gif.add_frame(&Canvas::side_by_side(&refs))?;
    }
    gif.finish()?;
    files.push(format!("{dir_name}/head.gif"));
    // full-size PNG frames and the comparison at the last frame
    let last = runs[0].frames.len().saturating_sub(1);
    let np = o.png_frames.max(1).min(last + 1);
    let mut full_render_s = Vec::new();
    let mut comparison = Vec::new();
    for j in 0..np {
        let k = if np == 1 { last } else { (j * last) / (np - 1) };
        for run in runs.iter_mut() {
            let (img, ti, tr) = frame(run, k, o.size, &mut buf);
            interp_s.push(ti);
            full_render_s.push(tr);
            let name = format!("frame_{:02}_{}.png", j, run.curl);
            canvas(&img, &format!("{}  t = {:.2} s", run.curl, run.frames[k].0))?.save_png(&out.join(&name))?;
            files.push(format!("{dir_name}/{name}"));
            if k == last {
                comparison.push(canvas(&img, &format!("{}  (t = {:.2} s)", run.curl, run.frames[k].0))?);
            }
        }
    }
    let refs: Vec<&Canvas> = comparison.iter().take(2).collect();
    Canvas::side_by_side(&refs).save_png(&out.join("comparison.png"))?;
    interp_s.sort_by(f64::total_cmp);
    full_render_s.sort_by(f64::total_cmp);
    let median = |v: &[f64]| if v.is_empty() { f64::NAN } else { v[v.len() / 2] };
    let run_json: Vec<_> = runs
        .iter()
        .map(|r| {
            json!({
                "curl": r.curl,
                "max_penetration": {
                    "head": r.max.head,
                    "head_contact_sphere": r.max.head_contact,
                    "hair": r.max.hair,
                    "hair_t": r.max.hair_t,
                },
                "hair_crossings": r.max.hair_crossings,
                "active_hair_pairs_max": r.max.hair_pairs,
                "states_in_hair_contact": r.max.states_in_contact,
                "wisp_radius": r.scene.wisp_radius,
                "contact_distance": r.scene.contact.distance(),
                "step_ms_with_measurement": r.step_ms,
                "newton_iterations": r.newton_iterations,
                "contact_pairs_last_step": r.pairs_end,
                "impacts": r.scene.impacts.as_ref().map(|f| f.stats()),
                "initial_separation": r.scene.separation,
            })
        })
        .collect();
    let summary = json!({
        "guides": o.guides,
        "elements": o.elements,
        "render_hairs": o.render_hairs,
        "points": o.points,
        "motion": o.motion,
        "integrator": o.integrator,
        "h": o.h,
        "steps": steps,
        "duration": o.duration,
        "size": o.size,
        "runs": run_json,
        "interpolation_ms_median": 1e3 * median(&interp_s),
        "render_ms_median_full_size": 1e3 * median(&full_render_s),
        "render_ms_mean_gif_size": 1e3 * render_s / renders.max(1) as f64,
        "gif_frame_hashes": hashes,
        "files": files,
    });
    output::write_json(&out.join("summary.json"), &summary)?;
    let penetrations: Vec<String> = runs
        .iter()
        .map(|r| {
            format!(
                "{}: max penetration into the head {:.2e} m, hair–hair overlap {:.2e} m of the {:.1e} m contact distance, {} guide crossings",
                r.curl,
                r.max.head,
                r.max.hair,
                r.scene.contact.distance(),
                r.max.hair_crossings
            )
        })
        .collect();
    let caption = format!(
        "{} guides ({} elements, {}), {} render hairs × {} points, {} with h = {:.4} s; {}.",
        o.guides,
        o.elements,
        o.motion,
        o.render_hairs,
        o.points,
        o.integrator,
        o.h,
        penetrations.join("; ")
    );
    Ok(Report {
        experiment: dir_name.clone(),
        figures: vec![FigureEntry {
            file: format!("{dir_name}/comparison"),
            title: format!("A head of hair: straight vs curly, {} guides at h = 1/{:.0} s", o.guides, 1.0 / o.h),
            caption,
        }],
        data: vec![format!("{dir_name}/summary.json")],
    })
}
