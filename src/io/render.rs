//! A small software renderer for cloth frames: shaded triangles with a z-buffer, orthographic
//! camera, one directional light, into a [`Canvas`] (so frames go to PNG or GIF).
//!
//! Shading is two-sided Lambert: `colour·(ambient + (1 − ambient)·|n̂·ℓ̂|)` with the face normal
//! `n̂` and light direction `ℓ̂`; the cloth's two sides get different colours, so folds read. Each
//! pixel keeps the nearest triangle (z-buffer), tested at the pixel centre by barycentric
//! coordinates (the standard edge-function rasteriser, Pineda 1988).

use crate::io::plot::Canvas;

/// A triangle in world coordinates with its front and back colours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tri {
    pub p: [[f64; 3]; 3],
    pub front: [u8; 3],
    pub back: [u8; 3],
}

/// An orthographic camera looking at the origin from azimuth/elevation (radians), `z` up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub azimuth: f64,
    pub elevation: f64,
}

impl Camera {
    /// Screen right, screen up and towards-the-viewer unit vectors.
    fn basis(&self) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let (ca, sa, ce, se) = (self.azimuth.cos(), self.azimuth.sin(), self.elevation.cos(), self.elevation.sin());
        let back = [ce * ca, ce * sa, se]; // from the scene towards the camera
        let right = [-sa, ca, 0.0];
        let up = cross(back, right);
        (right, up, back)
    }

    /// `(screen x, screen y, depth towards the viewer)` of a world point.
    pub fn project(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let (r, u, b) = self.basis();
        (dot(p, r), dot(p, u), dot(p, b))
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Cloth triangles from the state `y` (particles `x, y, z`) and node-index triangles.
pub fn mesh_triangles(y: &[f64], faces: &[[usize; 3]], front: [u8; 3], back: [u8; 3]) -> Vec<Tri> {
    let at = |i: usize| [y[3 * i], y[3 * i + 1], y[3 * i + 2]];
    faces.iter().map(|f| Tri { p: [at(f[0]), at(f[1]), at(f[2])], front, back }).collect()
}

/// A UV sphere of `rings × 2·rings` quads (two triangles each), outward-facing.
pub fn sphere_triangles(centre: [f64; 3], radius: f64, rings: usize, colour: [u8; 3]) -> Vec<Tri> {
    let segs = 2 * rings;
    let pt = |i: usize, j: usize| {
        let th = std::f64::consts::PI * i as f64 / rings as f64;
        let ph = 2.0 * std::f64::consts::PI * j as f64 / segs as f64;
        [
            centre[0] + radius * th.sin() * ph.cos(),
            centre[1] + radius * th.sin() * ph.sin(),
            centre[2] + radius * th.cos(),
        ]
    };
    let mut out = Vec::with_capacity(2 * rings * segs);
    for i in 0..rings {
        for j in 0..segs {
            let (a, b, c, d) = (pt(i, j), pt(i + 1, j), pt(i + 1, j + 1), pt(i, j + 1));
            out.push(Tri { p: [a, b, c], front: colour, back: colour });
            out.push(Tri { p: [a, c, d], front: colour, back: colour });
        }
    }
    out
}

/// A square of side `2·half` on the plane `z = height`, as a checkerboard of `k × k` tiles.
pub fn ground_triangles(height: f64, half: f64, k: usize) -> Vec<Tri> {
    let mut out = Vec::with_capacity(2 * k * k);
    let step = 2.0 * half / k as f64;
    for i in 0..k {
        for j in 0..k {
            let (x0, y0) = (-half + i as f64 * step, -half + j as f64 * step);
            let c = if (i + j) % 2 == 0 { [205, 205, 200] } else { [180, 180, 175] };
            let (a, b, cc, d) =
                ([x0, y0, height], [x0 + step, y0, height], [x0 + step, y0 + step, height], [x0, y0 + step, height]);
            out.push(Tri { p: [a, b, cc], front: c, back: c });
            out.push(Tri { p: [a, cc, d], front: c, back: c });
        }
    }
    out
}

/// Render `tris` seen by `camera` into a `width × height` canvas whose view fits the world
/// box `(lo, hi)` (fixed across the frames of an animation). Background white.
pub fn render(tris: &[Tri], camera: &Camera, world_box: ([f64; 3], [f64; 3]), width: u32, height: u32) -> Canvas {
    let (lo, hi) = world_box;
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..8 {
        let c = [
            if k & 1 == 0 { lo[0] } else { hi[0] },
            if k & 2 == 0 { lo[1] } else { hi[1] },
            if k & 4 == 0 { lo[2] } else { hi[2] },
        ];
        let (x, y, _) = camera.project(c);
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    let mut canvas = Canvas::new(width, height, (x0, x1), (y0, y1));
    let (w, h) = (width as usize, height as usize);
    let mut depth = vec![f64::NEG_INFINITY; w * h];
    let (_, _, towards_viewer) = camera.basis();
    // light from the upper left, a little towards the viewer
    let light = {
        let (r, u, b) = camera.basis();
        let l = [
            -0.4 * r[0] + 0.7 * u[0] + 0.6 * b[0],
            -0.4 * r[1] + 0.7 * u[1] + 0.6 * b[1],
            -0.4 * r[2] + 0.7 * u[2] + 0.6 * b[2],
        ];
        let n = dot(l, l).sqrt();
        [l[0] / n, l[1] / n, l[2] / n]
    };
    let ambient = 0.3;
    let pixels: Vec<[(f64, f64); 3]> = tris
        .iter()
        .map(|t| {
            let q = |p: [f64; 3]| {
                let (x, y, _) = camera.project(p);
                canvas.to_pixel((x, y))
            };
            [q(t.p[0]), q(t.p[1]), q(t.p[2])]
        })
        .collect();
    let buf = canvas.pixels_mut();
    for (t, px) in tris.iter().zip(&pixels) {
        let nrm = cross(sub(t.p[1], t.p[0]), sub(t.p[2], t.p[0]));
        let len = dot(nrm, nrm).sqrt();
        if !(len > 0.0) {
            continue;
        }
        let n = [nrm[0] / len, nrm[1] / len, nrm[2] / len];
        let base = if dot(n, towards_viewer) >= 0.0 { t.front } else { t.back };
        let shade = ambient + (1.0 - ambient) * dot(n, light).abs();
        let colour = base.map(|c| (f64::from(c) * shade).round().clamp(0.0, 255.0) as u8);
        let d = [camera.project(t.p[0]).2, camera.project(t.p[1]).2, camera.project(t.p[2]).2];
        let area = (px[1].0 - px[0].0) * (px[2].1 - px[0].1) - (px[2].0 - px[0].0) * (px[1].1 - px[0].1);
        if area.abs() < 1e-12 {
            continue;
        }
        let bx0 = px.iter().map(|p| p.0).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
        let bx1 = (px.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max).ceil() as i64).min(w as i64 - 1);
        let by0 = px.iter().map(|p| p.1).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
        let by1 = (px.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max).ceil() as i64).min(h as i64 - 1);
        if bx1 < 0 || by1 < 0 {
            continue;
        }
        for yy in by0..=by1 as usize {
            for xx in bx0..=bx1 as usize {
                let (sx, sy) = (xx as f64 + 0.5, yy as f64 + 0.5);
                let e = |a: (f64, f64), b: (f64, f64)| (b.0 - a.0) * (sy - a.1) - (sx - a.0) * (b.1 - a.1);
                let l0 = e(px[1], px[2]) / area;
                let l1 = e(px[2], px[0]) / area;
                let l2 = 1.0 - l0 - l1;
                if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                    continue;
                }
                let z = l0 * d[0] + l1 * d[1] + l2 * d[2];
                let k = yy * w + xx;
                if z > depth[k] {
                    depth[k] = z;
                    buf[3 * k..3 * k + 3].copy_from_slice(&colour);
                }
            }
        }
    }
    canvas
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pixel(c: &Canvas, x: usize, y: usize) -> [u8; 3] {
        let k = 3 * (y * c.width() as usize + x);
        [c.pixels()[k], c.pixels()[k + 1], c.pixels()[k + 2]]
    }

    #[test]
    fn nearer_triangle_wins_and_shading_follows_the_normal() {
        // looking straight down (elevation 90°): two squares' worth of triangles covering the
        // centre, the red one higher (nearer) than the blue one; red must show at the centre
        let cam = Camera { azimuth: 0.0, elevation: std::f64::consts::FRAC_PI_2 };
        let big = |z: f64, c: [u8; 3]| Tri { p: [[-1.0, -1.0, z], [1.0, -1.0, z], [0.0, 1.0, z]], front: c, back: c };
        for order in [[0, 1], [1, 0]] {
            let tris = [big(0.0, [0, 0, 255]), big(0.5, [255, 0, 0])];
            let tris = [tris[order[0]], tris[order[1]]];
            let c = render(&tris, &cam, ([-1.0, -1.0, 0.0], [1.0, 1.0, 0.5]), 100, 128);
            let p = pixel(&c, 50, 28 + 50);
            assert!(p[0] > 0 && p[2] == 0, "order {order:?}: centre pixel {p:?}");
        }
        // a face seen edge-on is darker than one facing the light's direction less obliquely:
        // shade = 0.3 + 0.7·|n·ℓ| lies in [0.3, 1]; white stays ≥ 0.3·255
        let c = render(&[big(0.0, [255, 255, 255])], &cam, ([-1.0, -1.0, 0.0], [1.0, 1.0, 0.0]), 100, 128);
        let p = pixel(&c, 50, 28 + 50);
        assert!(p[0] >= 76 && p[0] < 255, "{p:?}");
    }
}
