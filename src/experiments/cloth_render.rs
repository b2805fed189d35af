//! Shaded renders of the cloth ([`crate::io::render`]) into `<reports>/cloth/`:
//! - `drape.gif` and `drape_final.png`: the semi-implicit drape over the sphere and the ground
//!   at `h = 1/60` (definite stiffness, Baraff–Witkin damping Jacobian, no pins);
//! - `blowup_cloth.gif` and `blowup_cloth.png`: the hanging cloth (top edge pinned) under
//!   explicit Euler and semi-implicit Euler side by side at the smallest candidate step where
//!   explicit Euler blows up within the film while semi-implicit stays finite.

use std::path::Path;

use serde::Serialize;

use super::{FigureEntry, Report};
use crate::error::{PbmError, Result};
use crate::io::output;
use crate::io::plot::{Canvas, GifWriter};
use crate::io::render::{ground_triangles, mesh_triangles, render, sphere_triangles, Camera, Tri};
use crate::model::Model;
use crate::time::integrators::{self, NewtonSettings, State, Workspace};

/// What to film.
#[derive(Debug, Clone, Serialize)]
pub struct Options {
    /// Nodes per side.
    pub n: usize,
    /// Drape: simulated time (s) and a frame every this many steps of `h = 1/60`.
    pub drape_s: f64,
    pub drape_every: usize,
    /// Blow-up: candidate steps (s), simulated time (s), frames.
    pub blowup_h: Vec<f64>,
    pub blowup_s: f64,
    pub blowup_frames: usize,
    pub width: u32,
    pub height: u32,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            n: 24,
            drape_s: 3.0,
            drape_every: 3,
            blowup_h: vec![2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3],
            blowup_s: 0.5,
            blowup_frames: 40,
            width: 480,
            height: 400,
        }
    }
}

impl Options {
    /// A few-second version for the tests.
    pub fn tiny() -> Options {
        // 6×6 nodes: 4.6× heavier nodes than at 24×24, so explicit Euler's limit is larger
        Options {
            n: 6,
            drape_s: 0.5,
            drape_every: 10,
            blowup_h: vec![2e-3, 5e-3, 1e-2],
            blowup_s: 0.3,
            blowup_frames: 5,
            width: 160,
            height: 140,
        }
    }
}

const FRONT: [u8; 3] = [70, 110, 200];
const BACK: [u8; 3] = [220, 140, 60];

fn cloth(n: usize, extra: &[(&str, &str)]) -> Result<Model> {
    let mut p = vec![("n".to_string(), n.to_string())];
    p.extend(extra.iter().map(|(k, v)| (k.to_string(), v.to_string())));
    crate::physics::models::build("cloth", &p)
}

fn frame(
    model: &Model,
    y: &[f64],
    extra: &[Tri],
    cam: &Camera,
    bx: ([f64; 3], [f64; 3]),
    opts: &Options,
    caption: &str,
) -> Result<Canvas> {
    // the drawing's triangles as particle indices (its corners are read from y)
    let faces: Vec<[usize; 3]> =
        model.drawing.as_ref().map_or_else(Vec::new, |d| d.triangle_dofs()).iter().map(|t| t.map(|d| d / 3)).collect();
    let mut tris = mesh_triangles(y, &faces, FRONT, BACK);
    tris.extend_from_slice(extra);
    let mut c = render(&tris, cam, bx, opts.width, opts.height);
    c.caption(caption)?;
    Ok(c)
}

#[derive(Serialize)]
struct Summary {
    experiment: &'static str,
    drape_final_kinetic_j: f64,
    drape_max_sphere_penetration_m: f64,
    blowup_h: Option<f64>,
    blowup_explicit_at_s: Option<f64>,
}

/// Film, write the files, return the report.
pub fn run(opts: &Options, reports: &Path) -> Result<Report> {
    let dir = reports.join("cloth");
    output::ensure_dir(&dir)?;
    // the drape
    let m = cloth(opts.n, &[("scene", "drape"), ("pins", "none"), ("definite", "true"), ("damping_jacobian", "bw")])?;
    let h = 1.0 / 60.0;
    let steps = (opts.drape_s / h).round() as usize;
    let si = integrators::by_name("semi-implicit", NewtonSettings::default())?;
    let mut ws = Workspace::new(&m, "auto")?;
    let mut s = State::initial(&m);
    let radius = 0.25;
    let mut scenery = sphere_triangles([0.0, 0.0, radius], radius, 16, [200, 200, 200]);
    scenery.extend(ground_triangles(0.0, 0.8, 8));
    let cam = Camera { azimuth: -1.0, elevation: 0.55 };
    let bx = ([-0.8, -0.8, 0.0], [0.8, 0.8, 0.6]);
    let drape_gif = dir.join("drape.gif");
    let mut gif = GifWriter::new(&drape_gif, opts.width, opts.height, 50)?;
    gif.add_frame(&frame(&m, &s.y, &scenery, &cam, bx, opts, "drape, semi-implicit, h = 1/60, t = 0.00 s")?)?;
    for k in 1..=steps {
        si.step(&m, &mut s, h, &mut ws)?;
        if k % opts.drape_every == 0 || k == steps {
            gif.add_frame(&frame(
                &m,
                &s.y,
                &scenery,
                &cam,
                bx,
                opts,
                &format!("drape, semi-implicit, h = 1/60, t = {:.2} s", s.t),
            )?)?;
        }
    }
    gif.finish()?;
    let kinetic = m.kinetic_energy(&s.y, &s.v);
    let pen =
        s.y.chunks_exact(3)
            .map(|p| radius - (p[0] * p[0] + p[1] * p[1] + (p[2] - radius).powi(2)).sqrt())
            .fold(f64::NEG_INFINITY, f64::max)
            .max(0.0);
    frame(&m, &s.y, &scenery, &cam, bx, opts, &format!("drape at t = {:.2} s (kinetic energy {kinetic:.1e} J)", s.t))?
        .save_png(&dir.join("drape_final.png"))?;

    // the blow-up: explicit vs semi-implicit on the hanging cloth
    let hang = cloth(opts.n, &[("pins", "top-edge"), ("definite", "true"), ("damping_jacobian", "bw")])?;
    let blown = |y: &[f64]| !y.iter().all(|v| v.is_finite() && v.abs() < 3.0);
    let mut chosen = None;
    for &hc in &opts.blowup_h {
        let steps = (opts.blowup_s / hc).round() as usize;
        let ee = integrators::by_name("explicit-euler", NewtonSettings::default())?;
        let mut w = Workspace::new(&hang, "auto")?;
        let mut st = State::initial(&hang);
        let mut at = None;
        for k in 1..=steps {
            if ee.step(&hang, &mut st, hc, &mut w).is_err() || blown(&st.y) {
                at = Some(k as f64 * hc);
                break;
            }
        }
        if at.is_some() {
            chosen = Some((hc, at));
            break;
        }
    }
    let mut figures = vec![FigureEntry {
        file: "cloth/drape_final".into(),
        title: format!("The {0}×{0} cloth draped over the sphere", opts.n),
        caption: format!(
            "Semi-implicit Baraff–Witkin step at h = 1/60 s after {:.1} s: kinetic energy {kinetic:.1e} J, deepest node {pen:.1e} m inside the sphere (radius {radius} m). The animation is cloth/drape.gif.",
            s.t
        ),
    }];
    let mut blow_at = None;
    if let Some((hb, at)) = chosen {
        blow_at = at;
        let frames_steps = (opts.blowup_s / hb).round() as usize;
        let every = (frames_steps / opts.blowup_frames.max(1)).max(1);
        let names = ["explicit-euler", "semi-implicit"];
        let mut runs: Vec<(Box<dyn integrators::Integrator>, Workspace, State, Option<f64>)> = Vec::new();
        for name in names {
            runs.push((
                integrators::by_name(name, NewtonSettings::default())?,
                Workspace::new(&hang, "auto")?,
                State::initial(&hang),
                None,
            ));
        }
        let hcam = Camera { azimuth: -1.2, elevation: 0.25 };
        let hbx = ([-0.6, -0.3, -1.1], [0.6, 0.3, 0.05]);
        let blow_gif = dir.join("blowup_cloth.gif");
        let mut gif = GifWriter::new(&blow_gif, 2 * opts.width + 2, opts.height, 60)?;
        let mut last = None;
        for k in 0..=frames_steps {
            if k > 0 {
                for (integ, w, st, dead) in runs.iter_mut() {
                    if dead.is_none() && (integ.step(&hang, st, hb, w).is_err() || blown(&st.y)) {
                        *dead = Some(k as f64 * hb);
                    }
                }
            }
            if k % every == 0 || k == frames_steps {
                let mut panels = Vec::new();
                for ((_, _, st, dead), name) in runs.iter().zip(names) {
                    let label = match dead {
                        Some(t) => format!("{name}, h = {hb:.0e}: blew up at t = {t:.3} s"),
                        None => format!("{name}, h = {hb:.0e}, t = {:.3} s", k as f64 * hb),
                    };
                    panels.push(frame(&hang, &st.y, &[], &hcam, hbx, opts, &label)?);
                }
                let c = Canvas::side_by_side(&[&panels[0], &panels[1]]);
                gif.add_frame(&c)?;
                last = Some(c);
            }
            if runs[0].3.is_some() && k % every == 0 && k > 0 {
                // keep filming a few frames past the blow-up, then stop
                if k as f64 * hb > runs[0].3.unwrap_or(0.0) + 3.0 * every as f64 * hb {
                    break;
                }
            }
        }
        gif.finish()?;
        let semi = match runs[1].3 {
            None => "semi-implicit Euler at the same step stays finite".to_string(),
            Some(t) => format!("semi-implicit Euler at the same step also failed (at t = {t:.3} s)"),
        };
        let last = last
            .ok_or_else(|| PbmError::Io { path: blow_gif.display().to_string(), reason: "no frame filmed".into() })?;
        last.save_png(&dir.join("blowup_cloth.png"))?;
        figures.push(FigureEntry {
            file: "cloth/blowup_cloth".into(),
            title: format!("Hanging {0}×{0} cloth: explicit vs semi-implicit Euler at h = {hb:.0e} s", opts.n),
            caption: format!(
                "The smallest candidate step at which explicit Euler blows up (at t = {:.3} s) on the cloth hanging from its top edge; {semi}. The animation is cloth/blowup_cloth.gif.",
                at.unwrap_or(f64::NAN)
            ),
        });
    }
    output::write_json(
        &dir.join("summary.json"),
        &Summary {
            experiment: "cloth-render",
            drape_final_kinetic_j: kinetic,
            drape_max_sphere_penetration_m: pen,
            blowup_h: chosen.map(|c| c.0),
            blowup_explicit_at_s: blow_at,
        },
    )?;
    Ok(Report { experiment: "cloth".into(), figures, data: vec!["cloth/summary.json".into()] })
}
