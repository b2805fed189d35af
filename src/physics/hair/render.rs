//! A small software renderer for hair: thin shaded lines into an RGB buffer with a z-buffer, over
//! a ray-cast head sphere (with a nose, so turns are visible), orthographic camera.
//!
//! Hair shading is Kajiya–Kay (*Rendering fur with three dimensional textures*, SIGGRAPH 1989):
//! with unit tangent `T`, light `L`, view `V`, diffuse `sin(T, L)` and specular
//! `(T·L·T·V + sin(T,L)·sin(T,V))⁴⁰`, darkened towards the root. Lines are drawn with a DDA, one
//! pixel wide, depth-tested per pixel. The hairs are split into a fixed number of chunks rendered
//! in parallel into their own buffers and merged by depth (ties to the lower chunk), so the image
//! does not depend on the thread count.

use super::head::Head;
use rayon::prelude::*;

/// An orthographic camera: looks along `-dir` at `target`, `scale` pixels per metre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub width: usize,
    pub height: usize,
    pub target: [f64; 3],
    /// Unit vector from the scene towards the camera.
    pub dir: [f64; 3],
    pub scale: f64,
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Camera {
    /// The default view of the head: from the front-left, slightly above, framing hair of `length`.
    pub fn head_view(width: usize, height: usize, head_radius: f64, length: f64) -> Camera {
        let span = 2.2 * head_radius + 1.6 * length;
        Camera {
            width,
            height,
            target: [0.0, 0.0, 0.1 * head_radius - 0.4 * length],
            dir: unit([0.9, -1.0, 0.3]),
            scale: width.min(height) as f64 / span,
        }
    }

    /// Right and up unit vectors of the image plane.
    pub fn basis(&self) -> ([f64; 3], [f64; 3]) {
        let right = unit(cross([0.0, 0.0, 1.0], self.dir));
        let up = cross(self.dir, right);
        (right, up)
    }
}

/// An RGB image (3 bytes a pixel, rows from the top).
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

struct Layer {
    rgb: Vec<[f32; 3]>,
    depth: Vec<f32>,
}

const CHUNKS: usize = 8;

/// Render `hairs` (`points` points each, `tone` per hair) around `head` at time `t`.
pub fn render(hairs: &[[f32; 3]], points: usize, tone: &[f32], head: &Head, t: f64, cam: &Camera) -> Image {
    let (w, h) = (cam.width, cam.height);
    let (right, up) = cam.basis();
    let view = cam.dir;
    let light = unit([0.3, -0.6, 1.0]);
    let cx = 0.5 * w as f64;
    let cy = 0.5 * h as f64;
    // pixel coordinates and depth (smaller = nearer the camera)
    let project = |p: [f32; 3]| -> (f32, f32, f32) {
        let d = [p[0] as f64 - cam.target[0], p[1] as f64 - cam.target[1], p[2] as f64 - cam.target[2]];
        ((cx + cam.scale * dot(d, right)) as f32, (cy - cam.scale * dot(d, up)) as f32, -dot(d, view) as f32)
    };
    let nhair = tone.len().min(hairs.len() / points.max(1));
    let per = nhair.div_ceil(CHUNKS).max(1);
    let layers: Vec<Layer> = (0..CHUNKS)
        .into_par_iter()
        .map(|c| {
            let mut layer = Layer { rgb: vec![[0.0; 3]; w * h], depth: vec![f32::INFINITY; w * h] };
            let (lo, hi) = ((c * per).min(nhair), ((c + 1) * per).min(nhair));
            for hair in lo..hi {
                let pts = &hairs[hair * points..(hair + 1) * points];
                let base = [0.36 * tone[hair], 0.22 * tone[hair], 0.12 * tone[hair]];
                for k in 0..points - 1 {
                    let (a, b) = (pts[k], pts[k + 1]);
                    let tg = unit([(b[0] - a[0]) as f64 + 1e-12, (b[1] - a[1]) as f64, (b[2] - a[2]) as f64]);
                    let (tl, tv) = (dot(tg, light), dot(tg, view));
                    let (sl, sv) = ((1.0 - tl * tl).max(0.0).sqrt(), (1.0 - tv * tv).max(0.0).sqrt());
                    let spec = (tl * tv + sl * sv).max(0.0).powi(40);
                    let along = (k as f64 + 0.5) / (points - 1) as f64;
                    let shade = (0.15 + 0.85 * sl) * (0.45 + 0.55 * along.sqrt());
                    let col = [
                        (base[0] as f64 * shade + 0.30 * spec) as f32,
                        (base[1] as f64 * shade + 0.26 * spec) as f32,
                        (base[2] as f64 * shade + 0.20 * spec) as f32,
                    ];
                    let (pa, pb) = (project(a), project(b));
                    let Some((f0, f1)) = clip((pa.0, pa.1), (pb.0, pb.1), w as f32, h as f32) else { continue };
                    let len = (pb.0 - pa.0).abs().max((pb.1 - pa.1).abs()) * (f1 - f0);
                    let steps = len.ceil().max(1.0) as usize;
                    for s in 0..=steps {
                        let f = f0 + (f1 - f0) * s as f32 / steps as f32;
                        let x = (pa.0 + f * (pb.0 - pa.0)).round();
                        let y = (pa.1 + f * (pb.1 - pa.1)).round();
                        if x < 0.0 || y < 0.0 || x >= w as f32 || y >= h as f32 {
                            continue;
                        }
                        let z = pa.2 + f * (pb.2 - pa.2);
                        let i = y as usize * w + x as usize;
                        if z < layer.depth[i] {
                            layer.depth[i] = z;
                            layer.rgb[i] = col;
                        }
                    }
                }
            }
            layer
        })
        .collect();
    // head and nose by ray casting, then the nearest hair layer
    let rot = head.rotation(t);
    let centre = head.centre(t);
    let nose_dir = super::head::mat_vec(&rot, [1.0, 0.0, 0.0]);
    let nose_c: [f64; 3] = std::array::from_fn(|d| centre[d] + 0.95 * head.radius * nose_dir[d]);
    let spheres = [(centre, head.radius), (nose_c, 0.18 * head.radius)];
    let mut rgb = vec![0u8; 3 * w * h];
    rgb.par_chunks_mut(3 * w).enumerate().for_each(|(py, row)| {
        for px in 0..w {
            let sx = (px as f64 + 0.5 - cx) / cam.scale;
            let sy = (cy - py as f64 - 0.5) / cam.scale;
            let o: [f64; 3] = std::array::from_fn(|d| cam.target[d] + sx * right[d] + sy * up[d]);
            // background: a vertical grey gradient
            let g = 0.82 + 0.12 * (py as f64 / h as f64);
            let mut col = [g as f32, g as f32, (g + 0.02) as f32];
            let mut depth = f32::INFINITY;
            for &(c, r) in &spheres {
                // ray o + s·view (s grows towards the camera); depth −s; the nearer hit is the larger s
                let oc: [f64; 3] = std::array::from_fn(|d| o[d] - c[d]);
                let b = dot(oc, view);
                let disc = b * b - (dot(oc, oc) - r * r);
                if disc >= 0.0 {
                    let s = -b + disc.sqrt();
                    let z = -s as f32;
                    if z < depth {
                        let p: [f64; 3] = std::array::from_fn(|d| o[d] + s * view[d]);
                        let n = unit(std::array::from_fn(|d| p[d] - c[d]));
                        let lam = dot(n, light).max(0.0);
                        let sh = 0.35 + 0.65 * lam;
                        col = [(0.93 * sh) as f32, (0.76 * sh) as f32, (0.64 * sh) as f32];
                        depth = z;
                    }
                }
            }
            let i = py * w + px;
            for layer in &layers {
                if layer.depth[i] < depth {
                    depth = layer.depth[i];
                    col = layer.rgb[i];
                }
            }
            for d in 0..3 {
                row[3 * px + d] = (col[d].clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
    });
    Image { width: w, height: h, rgb }
}

/// Liang–Barsky: the parameter range `[f0, f1]` of segment `a → b` inside `[0, w) × [0, h)`, if any
/// (non-finite ends give `None`).
fn clip(a: (f32, f32), b: (f32, f32), w: f32, h: f32) -> Option<(f32, f32)> {
    if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
        return None;
    }
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut f0, mut f1) = (0.0f32, 1.0f32);
    for (p, q) in [(-dx, a.0), (dx, w - 1e-3 - a.0), (-dy, a.1), (dy, h - 1e-3 - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                f0 = f0.max(r);
            } else {
                f1 = f1.min(r);
            }
        }
    }
    (f0 <= f1).then_some((f0, f1))
}

impl Image {
    /// Halve the size by averaging 2×2 blocks (for GIF frames).
    pub fn half(&self) -> Image {
        let (w, h) = (self.width / 2, self.height / 2);
        let mut rgb = vec![0u8; 3 * w * h];
        for y in 0..h {
            for x in 0..w {
                for d in 0..3 {
                    let s: u32 = [(2 * y, 2 * x), (2 * y, 2 * x + 1), (2 * y + 1, 2 * x), (2 * y + 1, 2 * x + 1)]
                        .iter()
                        .map(|&(yy, xx)| u32::from(self.rgb[3 * (yy * self.width + xx) + d]))
                        .sum();
                    rgb[3 * (y * w + x) + d] = ((s + 2) / 4) as u8;
                }
            }
        }
        Image { width: w, height: h, rgb }
    }

    /// FNV-1a hash of the pixels (for determinism checks).
    pub fn hash(&self) -> u64 {
        self.rgb.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3))
    }
}
