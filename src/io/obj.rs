//! Wavefront OBJ export of frames, from the model's own [`crate::model::drawing::Drawing`]: one
//! `v x y z` line per vertex (the drawing's anchors, then its points at the frame's state), one
//! `l a b …` line per polyline (a strand's centreline, a spring, a chain) and one `f a b c` line
//! per triangle (the cloth, in the orientation of [`crate::physics::models::cloth::triangle_nodes`]);
//! indices 1-based. A model without a drawing has no frames (the CLI refuses `--obj-every`).

use crate::error::{PbmError, Result};
use crate::io::run_output::{StagedFile, Staging};
use crate::model::drawing::Drawing;
use crate::model::Model;
use crate::time::driver::Observer;
use crate::time::integrators::{State, StepStats};

/// Write one frame of `drawing` at state `y` (`points`: a buffer of `drawing.point_count()`).
pub fn write_frame(
    f: &mut StagedFile,
    drawing: &Drawing,
    y: &[f64],
    points: &mut [[f64; 3]],
    comment: std::fmt::Arguments<'_>,
) -> Result<()> {
    write!(f, "# {comment}\n")?;
    drawing.points_into(y, points);
    for p in drawing.anchors.iter().chain(points.iter()) {
        write!(f, "v {} {} {}\n", p[0], p[1], p[2])?;
    }
    for line in &drawing.polylines {
        f.write_all(b"l")?;
        for &v in line {
            write!(f, " {}", v + 1)?;
        }
        f.write_all(b"\n")?;
    }
    for t in &drawing.triangles {
        write!(f, "f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1)?;
    }
    Ok(())
}

/// Most bytes of one frame of `drawing`: the comment line (≤ 128), a vertex line per vertex
/// (three shortest round-trip numbers of ≤ 24 characters: ≤ 77), and per element its tag and
/// indices of at most as many digits as the vertex count has.
pub fn frame_bytes(drawing: &Drawing) -> f64 {
    let nv = drawing.vertex_count() as f64;
    let digits = (nv.max(1.0).log10().floor() + 1.0) + 1.0; // a space before each index
    let lines: f64 = drawing.polylines.iter().map(|l| 2.0 + l.len() as f64 * digits).sum();
    128.0 + 77.0 * nv + lines + drawing.triangles.len() as f64 * (2.0 + 3.0 * digits)
}

/// An observer that writes every `every`-th frame (the start included) straight to
/// `frames/frame_00000.obj`, … inside a [`Staging`] folder as the run goes: nothing is kept in
/// memory but one frame's points, sized once.
pub struct ObjStream<'a> {
    staging: &'a Staging,
    every: usize,
    seen: usize,
    points: Vec<[f64; 3]>,
    /// Frames written so far.
    pub written: usize,
}

impl<'a> ObjStream<'a> {
    /// Write every `every`-th observation (`every ≥ 1`) of `model` into `staging`; an error if
    /// the model has no drawing.
    pub fn new(staging: &'a Staging, model: &Model, every: usize) -> Result<ObjStream<'a>> {
        let d = drawing_of(model)?;
        Ok(ObjStream { staging, every: every.max(1), seen: 0, points: vec![[0.0; 3]; d.point_count()], written: 0 })
    }
}

/// The model's drawing, or the error that it has none.
pub fn drawing_of(model: &Model) -> Result<&Drawing> {
    model.drawing.as_ref().ok_or_else(|| PbmError::InvalidSetting {
        what: "--obj-every",
        requirement: "a model that says how it is drawn",
        value: format!("model '{}' has no drawing", model.name),
    })
}

impl Observer for ObjStream<'_> {
    fn observe(&mut self, model: &Model, state: &State, _stats: &StepStats) -> Result<()> {
        if self.seen % self.every == 0 {
            let d = drawing_of(model)?;
            let mut f = self.staging.create(&format!("frames/frame_{:05}.obj", self.written))?;
            write_frame(&mut f, d, &state.y, &mut self.points, format_args!("{} t = {}", model.name, state.t))?;
            f.finish()?;
            self.written += 1;
        }
        self.seen += 1;
        Ok(())
    }
}
