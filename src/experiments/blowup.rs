//! The jelly cube under explicit Euler and semi-implicit Euler at the same step `h`, side by
//! side: an animated GIF, a film strip (PNG + SVG) and the largest particle speed against time.
//! Writes into `<reports>/blowup/`.
//!
//! The renderer draws a list of 3-D segments (a [`Wireframe`] of particle pairs), projected
//! obliquely onto the x–z plane, so any particle model with an edge list (the cloth, later) can
//! be shown the same way.

use std::path::Path;

use serde::Serialize;

use super::newton::{build_model, solver_for, write_csv};
use super::{FigureEntry, Report};
use crate::error::Result;
use crate::io::output;
use crate::io::plot::{palette, Canvas, Figure, GifWriter, Rgb, Series};
use crate::model::Model;
use crate::time::integrators::{self, Integrator, NewtonSettings, State, Workspace};

/// What to film.
#[derive(Debug, Clone, Serialize)]
pub struct Options {
    /// Cube parameter overrides (`key=value`).
    pub cube_params: Vec<(String, String)>,
    /// The integrators filmed side by side (the first is expected to blow up).
    pub integrators: Vec<String>,
    /// Step size (s); `None`: the smallest of `h_candidates` at which the first integrator
    /// blows up within `duration` while all the others stay finite.
    pub h: Option<f64>,
    pub h_candidates: Vec<f64>,
    /// Simulated time (s).
    pub duration: f64,
    pub frames: usize,
    /// Frames of the film strip.
    pub strip_frames: usize,
    /// GIF frame delay (ms).
    pub frame_delay_ms: u32,
    /// Size of one panel (px).
    pub panel_width: u32,
    pub panel_height: u32,
    /// The state counts as blown up when a particle leaves `|x|, |y| ≤ box_half_width`,
    /// `box_z.0 ≤ z ≤ box_z.1` (m).
    pub box_half_width: f64,
    pub box_z: (f64, f64),
}

impl Default for Options {
    fn default() -> Self {
        Options {
            cube_params: vec![],
            integrators: vec!["explicit-euler".into(), "semi-implicit".into()],
            h: None,
            h_candidates: vec![5e-4, 1e-3, 2e-3, 3e-3, 5e-3, 1e-2],
            duration: 1.0,
            frames: 80,
            strip_frames: 6,
            frame_delay_ms: 50,
            panel_width: 400,
            panel_height: 320,
            box_half_width: 3.0,
            box_z: (-1.0, 4.0),
        }
    }
}

impl Options {
    /// A few-second version for the tests.
    pub fn tiny() -> Options {
        Options {
            cube_params: vec![("n".into(), "3".into())],
            frames: 16,
            strip_frames: 4,
            panel_width: 200,
            panel_height: 160,
            ..Options::default()
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Rendering
// ---------------------------------------------------------------------------------------------

/// Particles joined by edges; particle `p` sits at `y[3p..3p+3]`.
#[derive(Debug, Clone)]
pub struct Wireframe {
    pub edges: Vec<(usize, usize)>,
}

impl Wireframe {
    /// The structural edges of an `n×n×n` cube.
    pub fn cube(n: usize) -> Wireframe {
        Wireframe { edges: crate::physics::models::cube::edges(n) }
    }

    /// The 3-D segments of the state `y`.
    pub fn segments(&self, y: &[f64]) -> Vec<([f64; 3], [f64; 3])> {
        let p = |i: usize| [y[3 * i], y[3 * i + 1], y[3 * i + 2]];
        self.edges.iter().filter(|(a, b)| 3 * a.max(b) + 2 < y.len()).map(|&(a, b)| (p(a), p(b))).collect()
    }
}

/// Oblique projection onto the x–z plane: depth `y` moves a point up and to the right.
pub fn project(p: [f64; 3]) -> (f64, f64) {
    (p[0] + 0.3 * p[1], p[2] + 0.2 * p[1])
}

/// A panel drawn into a bitmap and recorded as SVG elements at the same pixel positions.
pub struct Panel {
    pub canvas: Canvas,
    svg: Vec<String>,
}

fn hex(c: Rgb) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

impl Panel {
    pub fn new(width: u32, height: u32, x_range: (f64, f64), y_range: (f64, f64)) -> Panel {
        Panel { canvas: Canvas::new(width, height, x_range, y_range), svg: Vec::new() }
    }

    /// A segment in projected world coordinates.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), colour: Rgb, width: u32) {
        if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
            return;
        }
        self.canvas.line(a, b, colour, width);
        let (pa, pb) = (self.canvas.to_pixel(a), self.canvas.to_pixel(b));
        let big = 1e5;
        if [pa.0, pa.1, pb.0, pb.1].iter().all(|v| v.abs() < big) {
            self.svg.push(format!(
                r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-width="{width}"/>"#,
                pa.0,
                pa.1,
                pb.0,
                pb.1,
                hex(colour)
            ));
        }
    }

    /// Black text with its top-left corner at pixel `(x, y)`.
    pub fn text(&mut self, (x, y): (i32, i32), text: &str, size: u32) -> Result<()> {
        self.canvas.text((x, y), text, size)?;
        self.svg.push(format!(
            r#"<text x="{x}" y="{}" font-family="sans-serif" font-size="{size}">{}</text>"#,
            y + size as i32 * 4 / 5,
            escape(text)
        ));
        Ok(())
    }

    /// Text in the caption band.
    pub fn caption(&mut self, text: &str) -> Result<()> {
        self.text((8, 5), text, 18)
    }

    /// The projected wireframe and the ground line `z = 0`.
    pub fn scene(&mut self, segments: &[([f64; 3], [f64; 3])], offset_z: f64, colour: Rgb) {
        self.line((-100.0, offset_z), (100.0, offset_z), Rgb(120, 100, 80), 2);
        for (a, b) in segments {
            let (pa, pb) = (project(*a), project(*b));
            self.line((pa.0, pa.1 + offset_z), (pb.0, pb.1 + offset_z), colour, 2);
        }
    }
}

/// Panels left to right as one SVG document (the same layout as [`Canvas::side_by_side`]).
fn svg_side_by_side(panels: &[&Panel]) -> String {
    let gap = 2;
    let width: u32 = panels.iter().map(|p| p.canvas.width()).sum::<u32>() + gap * panels.len().saturating_sub(1) as u32;
    let height = panels.iter().map(|p| p.canvas.height()).max().unwrap_or(1);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" viewBox=\"0 0 {width} {height}\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    let mut x0 = 0;
    for (k, p) in panels.iter().enumerate() {
        if k > 0 {
            s.push_str(&format!("<rect x=\"{x0}\" y=\"0\" width=\"{gap}\" height=\"{height}\" fill=\"#a0a0a0\"/>\n"));
            x0 += gap;
        }
        s.push_str(&format!("<g transform=\"translate({x0},0)\">\n"));
        for e in &p.svg {
            s.push_str(e);
            s.push('\n');
        }
        s.push_str("</g>\n");
        x0 += p.canvas.width();
    }
    s.push_str("</svg>\n");
    s
}

// ---------------------------------------------------------------------------------------------
// Simulation
// ---------------------------------------------------------------------------------------------

/// One integrator's film: the state at every frame (frozen after a blow-up).
#[derive(Debug, Clone, Serialize)]
pub struct Film {
    pub integrator: String,
    /// Time of the first step whose state is non-finite or outside the box (s).
    pub blew_up_at: Option<f64>,
    /// Why it stopped (non-finite state, left the box, a failed solve).
    pub reason: Option<String>,
    /// Largest particle speed reached before any blow-up (m/s).
    pub max_speed: f64,
    #[serde(skip)]
    pub frames: Vec<(f64, Vec<f64>)>,
    /// `(t, largest particle speed)` after every step until a blow-up.
    #[serde(skip)]
    pub speeds: Vec<(f64, f64)>,
}

fn max_speed(v: &[f64]) -> f64 {
    v.chunks(3).map(|c| c.iter().map(|x| x * x).sum::<f64>().sqrt()).fold(0.0, f64::max)
}

fn inside(opts: &Options, y: &[f64]) -> bool {
    y.chunks(3).all(|p| {
        p[0].abs() <= opts.box_half_width
            && p[1].abs() <= opts.box_half_width
            && p[2] >= opts.box_z.0
            && p[2] <= opts.box_z.1
    })
}

/// Simulate `steps` steps of `h`, keeping the state every `every` steps.
fn film(opts: &Options, model: &Model, name: &str, h: f64, steps: usize, every: usize) -> Result<Film> {
    let integ: Box<dyn Integrator> = integrators::by_name(name, NewtonSettings::default())?;
    let mut ws = Workspace::new(model, solver_for(model))?;
    integ.prepare(model, &mut ws)?;
    let mut s = State::initial(model);
    let mut f = Film {
        integrator: name.into(),
        blew_up_at: None,
        reason: None,
        max_speed: 0.0,
        frames: vec![(0.0, s.y.clone())],
        speeds: vec![(0.0, max_speed(&s.v))],
    };
    for k in 1..=steps {
        let t = k as f64 * h;
        let stop = match integ.step(model, &mut s, h, &mut ws) {
            Err(e) => Some(e.to_string()),
            Ok(_) if !s.is_finite() => Some("the state became non-finite".to_string()),
            Ok(_) if !inside(opts, &s.y) => Some("a particle left the bounding box".to_string()),
            Ok(_) => None,
        };
        if let Some(reason) = stop {
            f.blew_up_at = Some(t);
            f.reason = Some(reason);
            break;
        }
        let sp = max_speed(&s.v);
        f.max_speed = f.max_speed.max(sp);
        f.speeds.push((t, sp));
        if k % every == 0 {
            f.frames.push((t, s.y.clone()));
        }
    }
    Ok(f)
}

#[derive(Serialize)]
struct Candidate {
    h: f64,
    first_blew_up_at: Option<f64>,
    others_finite: Option<bool>,
}

#[derive(Serialize)]
struct Summary<'a> {
    experiment: &'static str,
    options: &'a Options,
    h: f64,
    h_chosen_by_search: bool,
    /// Simulated time of the film (whole frames of whole steps) (s).
    simulated_s: f64,
    search: &'a [Candidate],
    cube_n: usize,
    films: &'a [Film],
    gif_bytes: u64,
    gif_frames: usize,
}

/// Run the experiment, writing into `reports_dir/blowup/`.
pub fn run(opts: &Options, reports_dir: &Path) -> Result<Report> {
    let dir = reports_dir.join("blowup");
    output::ensure_dir(&dir)?;
    let overrides: Vec<(&str, String)> = opts.cube_params.iter().map(|(k, v)| (k.as_str(), v.clone())).collect();
    let model = build_model("cube", &overrides)?;
    let n = ((model.ndof() / 3) as f64).cbrt().round() as usize;
    let wire = Wireframe::cube(n);
    let first = opts.integrators.first().cloned().unwrap_or_else(|| "explicit-euler".into());

    // The step: given, or searched.
    let mut search = Vec::new();
    let h = match opts.h {
        Some(h) => h,
        None => {
            let mut chosen = None;
            for &h in &opts.h_candidates {
                let steps = (opts.duration / h).round() as usize;
                let f = film(opts, &model, &first, h, steps, steps.max(1))?;
                let mut c = Candidate { h, first_blew_up_at: f.blew_up_at, others_finite: None };
                if f.blew_up_at.is_some() {
                    let mut ok = true;
                    for other in opts.integrators.iter().skip(1) {
                        ok &= film(opts, &model, other, h, steps, steps.max(1))?.blew_up_at.is_none();
                    }
                    c.others_finite = Some(ok);
                    search.push(c);
                    if ok {
                        chosen = Some(h);
                        break;
                    }
                } else {
                    search.push(c);
                }
            }
            chosen.unwrap_or_else(|| opts.h_candidates.last().copied().unwrap_or(1e-2))
        }
    };
    let steps_per_frame = ((opts.duration / (opts.frames.max(1) as f64 * h)).round() as usize).max(1);
    // As many frames of `steps_per_frame` steps as fit in the duration.
    let frames = ((opts.duration / (steps_per_frame as f64 * h)).round() as usize).max(1);
    let steps = steps_per_frame * frames;
    let films: Vec<Film> = opts
        .integrators
        .iter()
        .map(|name| film(opts, &model, name, h, steps, steps_per_frame))
        .collect::<Result<_>>()?;

    // Panels.
    let view_x = (-0.9, 0.9);
    let view_z = (-0.15, 1.05);
    // The frame drawn at `frame`: itself, or after a blow-up the last frame still in view.
    let shown_frame = |f: &Film, frame: usize| -> usize {
        if frame < f.frames.len() {
            return frame;
        }
        let in_view = |y: &[f64]| {
            y.chunks(3).all(|p| {
                let (x, z) = project([p[0], p[1], p[2]]);
                x >= view_x.0 && x <= view_x.1 && z >= view_z.0 && z <= view_z.1
            })
        };
        (0..f.frames.len()).rev().find(|&i| in_view(&f.frames[i].1)).unwrap_or(0)
    };
    let frame_panel = |f: &Film, frame: usize, colour: Rgb| -> Result<Panel> {
        let mut p = Panel::new(opts.panel_width, opts.panel_height, view_x, view_z);
        p.scene(&wire.segments(&f.frames[shown_frame(f, frame)].1), 0.0, colour);
        let t_now = frame as f64 * steps_per_frame as f64 * h;
        p.caption(&format!("{}, t = {:.3} s", f.integrator, t_now))?;
        if frame >= f.frames.len() {
            let msg = format!("blew up at t = {:.3} s", f.blew_up_at.unwrap_or(f64::NAN));
            let size = (opts.panel_width / 20).clamp(10, 20);
            p.text((10, 34), &msg, size)?;
        }
        Ok(p)
    };
    // The same colour per integrator as in the speed figure.
    let colours: Vec<Rgb> = (0..films.len()).map(palette).collect();

    // GIF.
    let gif_path = dir.join("blowup.gif");
    let width = opts.panel_width * films.len() as u32 + 2 * (films.len() as u32).saturating_sub(1);
    let mut gif = GifWriter::new(&gif_path, width, opts.panel_height, opts.frame_delay_ms)?;
    // The first frame after the first blow-up (or the last frame) is also kept as a PNG.
    let still = films.iter().map(|f| f.frames.len()).filter(|&l| l <= frames).min().unwrap_or(frames);
    for frame in 0..=frames {
        let panels: Vec<Panel> =
            films.iter().zip(&colours).map(|(f, &c)| frame_panel(f, frame, c)).collect::<Result<_>>()?;
        let refs: Vec<&Canvas> = panels.iter().map(|p| &p.canvas).collect();
        let canvas = Canvas::side_by_side(&refs);
        if frame == still {
            canvas.save_png(&dir.join("gif_frame.png"))?;
        }
        gif.add_frame(&canvas)?;
    }
    let gif_frames = gif.frames();
    gif.finish()?;
    let gif_bytes = std::fs::metadata(&gif_path).map(|m| m.len()).unwrap_or(0);

    // Film strip: one column per time, the integrators stacked (first on top).
    let rows = films.len();
    let row_h = view_z.1 - view_z.0 + 0.1;
    let strip_w = (opts.panel_width * 11 / 20).max(120);
    let strip_h = 28 + ((strip_w as f64 - 12.0) / (view_x.1 - view_x.0) * row_h * rows as f64) as u32 + 12;
    let strip_times: Vec<usize> = (0..opts.strip_frames.max(2))
        .map(|i| ((i * frames) as f64 / (opts.strip_frames.max(2) - 1) as f64).round() as usize)
        .collect();
    let mut columns = Vec::new();
    for &frame in &strip_times {
        let mut p = Panel::new(strip_w, strip_h, view_x, (view_z.0, view_z.0 + row_h * rows as f64));
        for (r, (f, &c)) in films.iter().zip(&colours).enumerate() {
            let offset = (rows - 1 - r) as f64 * row_h;
            p.scene(&wire.segments(&f.frames[shown_frame(f, frame)].1), offset, c);
        }
        p.caption(&format!("t = {:.3} s", frame as f64 * steps_per_frame as f64 * h))?;
        for (r, f) in films.iter().enumerate() {
            let offset = (rows - 1 - r) as f64 * row_h;
            let (lx, ly) = p.canvas.to_pixel((view_x.0, offset + view_z.1 + 0.05));
            // one label line above the scene, so the message never covers the frozen cube
            let label = if frame >= f.frames.len() {
                format!("{}: blew up at t = {:.3} s", f.integrator, f.blew_up_at.unwrap_or(f64::NAN))
            } else {
                f.integrator.clone()
            };
            p.text((lx as i32 + 2, ly as i32 + 2), &label, 12)?;
        }
        columns.push(p);
    }
    let refs: Vec<&Canvas> = columns.iter().map(|p| &p.canvas).collect();
    Canvas::side_by_side(&refs).save_png(&dir.join("film_strip.png"))?;
    let panel_refs: Vec<&Panel> = columns.iter().collect();
    output::write_atomic(&dir.join("film_strip.svg"), svg_side_by_side(&panel_refs).as_bytes())?;

    // Speeds.
    let mut fig = Figure::new(
        format!("Largest particle speed of the falling cube, h = {h} s"),
        "time t [s]",
        "largest particle speed [m/s]",
    );
    fig.y_log = true;
    let mut rows_csv = Vec::new();
    for f in &films {
        fig.series.push(Series::line(
            match f.blew_up_at {
                Some(t) => format!("{} (blew up at t = {t:.3} s)", f.integrator),
                None => format!("{} (max {:.2} m/s)", f.integrator, f.max_speed),
            },
            f.speeds.iter().copied().filter(|&(_, s)| s > 0.0).collect(),
        ));
        rows_csv.extend(f.speeds.iter().map(|&(t, s)| vec![f.integrator.clone(), format!("{t}"), format!("{s}")]));
    }
    fig.save(&dir.join("speed"))?;
    write_csv(&dir.join("speed.csv"), &["integrator", "t", "max_particle_speed"], &rows_csv)?;

    let describe: Vec<String> = films
        .iter()
        .map(|f| match f.blew_up_at {
            Some(t) => format!(
                "{} blows up at t = {t:.3} s ({}; largest speed before that {:.2} m/s)",
                f.integrator,
                f.reason.as_deref().unwrap_or("?"),
                f.max_speed
            ),
            None => format!(
                "{} stays bounded for the whole {:.2} s (largest speed {:.2} m/s)",
                f.integrator,
                steps as f64 * h,
                f.max_speed
            ),
        })
        .collect();
    let chosen = if opts.h.is_none() {
        " (the smallest tried step at which the first blows up and the others do not)"
    } else {
        ""
    };
    let summary = Summary {
        experiment: "blowup",
        options: opts,
        h,
        h_chosen_by_search: opts.h.is_none(),
        simulated_s: steps as f64 * h,
        search: &search,
        cube_n: n,
        films: &films,
        gif_bytes,
        gif_frames,
    };
    output::write_json(&dir.join("summary.json"), &summary)?;
    let captions = describe.join("; ");
    Ok(Report {
        experiment: "blowup".into(),
        figures: vec![
            FigureEntry {
                file: "blowup/film_strip".into(),
                title: format!("The {n}×{n}×{n} jelly cube at h = {h} s"),
                caption: format!(
                    "Film strip of the falling cube at h = {h} s{chosen}: {captions}. The animation (blowup/blowup.gif, {gif_frames} frames, {:.1} MB) shows the same side by side.",
                    gif_bytes as f64 / 1e6
                ),
            },
            FigureEntry {
                file: "blowup/speed".into(),
                title: fig.title.clone(),
                caption: format!("Largest particle speed after every step at h = {h} s: {captions}. Explicit Euler amplifies the stiff spring and contact modes by |1 + hλ| > 1 every step."),
            },
        ],
        data: vec!["blowup/blowup.gif".into(), "blowup/gif_frame.png".into(), "blowup/speed.csv".into(), "blowup/summary.json".into()],
    })
}
