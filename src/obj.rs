//! Wavefront OBJ export of frames: one `v x y z` line per particle and, for the cloth, one
//! `f a b c` line per triangle (1-based indices, the orientation of
//! [`crate::models::cloth::triangle_nodes`]). Other models are written as vertices only.

use crate::driver::Observer;
use crate::error::Result;
use crate::integrators::{State, StepStats};
use crate::model::Model;
use crate::output;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// The triangles of a model's surface, if it has one (the cloth: from its `n` parameter).
pub fn faces_of(model: &Model) -> Vec<[usize; 3]> {
    if model.name != "cloth" {
        return Vec::new();
    }
    let n = model.params.iter().find(|(k, _)| k == "n").and_then(|(_, v)| v.parse::<usize>().ok());
    match n {
        Some(n) if n * n * 3 == model.ndof() => crate::models::cloth::triangle_nodes(n),
        _ => Vec::new(),
    }
}

/// The OBJ text of one frame: particles `y` (3 dofs each) and `faces`.
pub fn obj_string(y: &[f64], faces: &[[usize; 3]], comment: &str) -> String {
    let mut s = String::with_capacity(40 * y.len() / 3 + 24 * faces.len() + 64);
    let _ = writeln!(s, "# {comment}");
    for p in y.chunks_exact(3) {
        let _ = writeln!(s, "v {} {} {}", p[0], p[1], p[2]);
    }
    for f in faces {
        let _ = writeln!(s, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    s
}

/// An observer that keeps every `every`-th frame (the start included) as OBJ text; `write`
/// puts them into `DIR/frames/frame_00000.obj`, … once the run has succeeded (a failed run
/// writes none).
pub struct ObjFrames {
    every: usize,
    faces: Vec<[usize; 3]>,
    seen: usize,
    pub frames: Vec<String>,
}

impl ObjFrames {
    /// Keep every `every`-th observation (`every ≥ 1`) of `model`.
    pub fn new(model: &Model, every: usize) -> ObjFrames {
        ObjFrames { every: every.max(1), faces: faces_of(model), seen: 0, frames: Vec::new() }
    }

    /// Write the kept frames into `dir/frames/`; returns the directory.
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        let frames = dir.join("frames");
        output::ensure_dir(&frames)?;
        for (k, text) in self.frames.iter().enumerate() {
            output::write_atomic(&frames.join(format!("frame_{k:05}.obj")), text.as_bytes())?;
        }
        Ok(frames)
    }
}

impl Observer for ObjFrames {
    fn observe(&mut self, model: &Model, state: &State, _stats: &StepStats) -> Result<()> {
        if self.seen % self.every == 0 && model.dofs_per_node == 3 {
            self.frames.push(obj_string(&state.y, &self.faces, &format!("{} t = {}", model.name, state.t)));
        }
        self.seen += 1;
        Ok(())
    }
}

/// An observer that writes every `every`-th frame (the start included) straight to
/// `frames/frame_00000.obj`, … inside a [`crate::run_output::Staging`] folder as the run goes:
/// nothing is kept in memory.
pub struct ObjStream<'a> {
    staging: &'a crate::run_output::Staging,
    every: usize,
    faces: Vec<[usize; 3]>,
    seen: usize,
    /// Frames written so far.
    pub written: usize,
}

impl<'a> ObjStream<'a> {
    /// Write every `every`-th observation (`every ≥ 1`) of `model` into `staging`.
    pub fn new(staging: &'a crate::run_output::Staging, model: &Model, every: usize) -> ObjStream<'a> {
        ObjStream { staging, every: every.max(1), faces: faces_of(model), seen: 0, written: 0 }
    }
}

impl Observer for ObjStream<'_> {
    fn observe(&mut self, model: &Model, state: &State, _stats: &StepStats) -> Result<()> {
        if self.seen % self.every == 0 && model.dofs_per_node == 3 {
            let mut f = self.staging.create(&format!("frames/frame_{:05}.obj", self.written))?;
            write!(f, "# {} t = {}\n", model.name, state.t)?;
            for p in state.y.chunks_exact(3) {
                write!(f, "v {} {} {}\n", p[0], p[1], p[2])?;
            }
            for t in &self.faces {
                write!(f, "f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1)?;
            }
            f.finish()?;
            self.written += 1;
        }
        self.seen += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cloth_frame_has_every_node_and_triangle() {
        let p = vec![("n".to_string(), "4".to_string())];
        let m = crate::models::build("cloth", &p).unwrap();
        let faces = faces_of(&m);
        assert_eq!(faces.len(), 18);
        let text = obj_string(&m.y0, &faces, "test");
        let v: Vec<&str> = text.lines().filter(|l| l.starts_with("v ")).collect();
        let f: Vec<&str> = text.lines().filter(|l| l.starts_with("f ")).collect();
        assert_eq!((v.len(), f.len()), (16, 18));
        // node 5 = row 1, column 1 at rest in the hang scene: (l − ½, 0, −l) with l = 1/3
        let xyz: Vec<f64> = v[5][2..].split(' ').map(|x| x.parse().unwrap()).collect();
        assert!((xyz[0] + 1.0 / 6.0).abs() < 1e-15 && xyz[1] == 0.0 && (xyz[2] + 1.0 / 3.0).abs() < 1e-15);
        // 1-based and in range
        assert!(f.iter().all(|l| l[2..].split(' ').all(|i| (1..=16).contains(&i.parse::<usize>().unwrap()))));
    }
}
