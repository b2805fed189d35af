//! Render hairs interpolated from the guides, every frame.
//!
//! Each hair gets, once and from a seeded generator (splitmix64), a scalp triangle of guide roots
//! (chosen with probability ∝ its area), barycentric weights `b = (1 − √r₁, √r₁(1 − r₂), √r₁r₂)`
//! (uniform over the triangle; Osada et al., *Shape distributions*, 2002), its root on the sphere
//! (the normalised barycentric point) and a random offset direction `ξ`. Per frame each guide
//! is resampled to `P` points (Catmull–Rom through its nodes), and hair point `k` is
//!
//! ```text
//! hₖ = Σᵢ bᵢ·gᵢ(sₖ) + (r_hair − Σᵢ bᵢ·gᵢ(0)) + σ·sₖ·ξ ,   sₖ = k/(P − 1)
//! ```
//! (the barycentric blend of the guides, shifted so the hair starts on its own scalp point, fanned
//! out by `σ` towards the tip), then pushed out of the head sphere if the blend cut through it.
//! Rayon splits the hairs over the cores; the result does not depend on the thread count.

use super::head::Head;
use super::scalp::triangulate;
use crate::models::head::HeadScene;
use rayon::prelude::*;

/// A small deterministic generator (splitmix64; Steele, Lea & Flood, OOPSLA 2014).
#[derive(Debug, Clone)]
pub struct SplitMix(pub u64);

impl SplitMix {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The render hairs' fixed data and the per-frame guide samples.
#[derive(Debug, Clone)]
pub struct HairSet {
    pub count: usize,
    /// Points per hair `P`.
    pub points: usize,
    tri: Vec<[u32; 3]>,
    bary: Vec<[f32; 3]>,
    /// Root on the scalp at rest.
    root: Vec<[f64; 3]>,
    offset: Vec<[f32; 3]>,
    /// Per-hair brightness factor for shading.
    pub tone: Vec<f32>,
    /// Fan-out `σ` at the tip (m).
    pub spread: f64,
    guide_samples: Vec<[f32; 3]>,
    guide_roots: Vec<[f32; 3]>,
}

/// Catmull–Rom point at parameter `s ∈ [0, N]` through `nodes` (ends clamped).
fn catmull_rom(nodes: &[[f64; 3]], s: f64) -> [f64; 3] {
    let n = nodes.len() - 1;
    let i = (s.floor() as usize).min(n.saturating_sub(1));
    let u = s - i as f64;
    let p = |k: isize| nodes[k.clamp(0, n as isize) as usize];
    let (p0, p1, p2, p3) = (p(i as isize - 1), p(i as isize), p(i as isize + 1), p(i as isize + 2));
    let (u2, u3) = (u * u, u * u * u);
    std::array::from_fn(|d| {
        0.5 * (2.0 * p1[d] + (-p0[d] + p2[d]) * u + (2.0 * p0[d] - 5.0 * p1[d] + 4.0 * p2[d] - p3[d]) * u2
            + (-p0[d] + 3.0 * p1[d] - 3.0 * p2[d] + p3[d]) * u3)
    })
}

impl HairSet {
    /// `count` hairs of `points` points over the scene's scalp triangulation, from `seed`.
    pub fn new(scene: &HeadScene, count: usize, points: usize, spread: f64, seed: u64) -> HairSet {
        let tris = triangulate(&scene.roots);
        let u = &scene.roots;
        let area = |t: &[usize; 3]| {
            let (a, b, c) = (u[t[0]], u[t[1]], u[t[2]]);
            let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let x = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
            0.5 * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
        };
        let mut cdf = Vec::with_capacity(tris.len());
        let mut acc = 0.0;
        for t in &tris {
            acc += area(t);
            cdf.push(acc);
        }
        let mut rng = SplitMix(seed);
        let mut set = HairSet {
            count,
            points: points.max(2),
            tri: Vec::with_capacity(count),
            bary: Vec::with_capacity(count),
            root: Vec::with_capacity(count),
            offset: Vec::with_capacity(count),
            tone: Vec::with_capacity(count),
            spread,
            guide_samples: vec![[0.0; 3]; scene.guides.len() * points.max(2)],
            guide_roots: vec![[0.0; 3]; scene.guides.len()],
        };
        for _ in 0..count {
            let pick = rng.uniform() * acc;
            let k = cdf.partition_point(|&c| c < pick).min(tris.len().saturating_sub(1));
            let t = tris.get(k).copied().unwrap_or([0, 0, 0]);
            let (r1, r2) = (rng.uniform().sqrt(), rng.uniform());
            let b = [1.0 - r1, r1 * (1.0 - r2), r1 * r2];
            let p: [f64; 3] = std::array::from_fn(|d| b[0] * u[t[0]][d] + b[1] * u[t[1]][d] + b[2] * u[t[2]][d]);
            let norm = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt().max(1e-12);
            set.tri.push([t[0] as u32, t[1] as u32, t[2] as u32]);
            set.bary.push([b[0] as f32, b[1] as f32, b[2] as f32]);
            set.root.push(std::array::from_fn(|d| scene.head.radius * p[d] / norm));
            // a direction in the unit ball (rejection sampling)
            let xi = loop {
                let x = [2.0 * rng.uniform() - 1.0, 2.0 * rng.uniform() - 1.0, 2.0 * rng.uniform() - 1.0];
                if x[0] * x[0] + x[1] * x[1] + x[2] * x[2] <= 1.0 {
                    break x;
                }
            };
            set.offset.push([xi[0] as f32, xi[1] as f32, xi[2] as f32]);
            set.tone.push((0.75 + 0.5 * rng.uniform()) as f32);
        }
        set
    }

    /// Resample the guides of state `y` (call once per frame before [`HairSet::interpolate`]).
    pub fn sample_guides(&mut self, scene: &HeadScene, y: &[f64]) {
        let p = self.points;
        let mut nodes = Vec::new();
        for (k, g) in scene.guides.iter().enumerate() {
            nodes.clear();
            nodes.extend((0..=g.elements).map(|j| [y[g.node(j)], y[g.node(j) + 1], y[g.node(j) + 2]]));
            for i in 0..p {
                let s = i as f64 * g.elements as f64 / (p - 1) as f64;
                let q = catmull_rom(&nodes, s);
                self.guide_samples[k * p + i] = [q[0] as f32, q[1] as f32, q[2] as f32];
            }
            self.guide_roots[k] = self.guide_samples[k * p];
        }
    }

    /// Write every hair's `P` points into `out` (length `count·P`) for the head pose at `t`.
    pub fn interpolate(&self, head: &Head, t: f64, out: &mut [[f32; 3]]) {
        let p = self.points;
        let rot = head.rotation(t);
        let c = head.centre(t);
        let cf = [c[0] as f32, c[1] as f32, c[2] as f32];
        let keep = (head.radius * 1.01) as f32;
        let g = &self.guide_samples;
        out.par_chunks_mut(p).enumerate().for_each(|(h, pts)| {
            let t3 = self.tri[h];
            let b = self.bary[h];
            let (i0, i1, i2) = (t3[0] as usize * p, t3[1] as usize * p, t3[2] as usize * p);
            let r = head.transform(&rot, self.root[h]);
            let shift: [f32; 3] = std::array::from_fn(|d| r[d] as f32 - (b[0] * g[i0][d] + b[1] * g[i1][d] + b[2] * g[i2][d]));
            let o = self.offset[h];
            let sigma = self.spread as f32;
            for (k, out) in pts.iter_mut().enumerate() {
                let s = k as f32 / (p - 1) as f32;
                let mut q: [f32; 3] = std::array::from_fn(|d| {
                    b[0] * g[i0 + k][d] + b[1] * g[i1 + k][d] + b[2] * g[i2 + k][d] + shift[d] + sigma * s * o[d]
                });
                let dv = [q[0] - cf[0], q[1] - cf[1], q[2] - cf[2]];
                let dist = (dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]).sqrt();
                if k > 0 && dist < keep && dist > 0.0 {
                    q = std::array::from_fn(|d| cf[d] + dv[d] * keep / dist);
                }
                *out = q;
            }
        });
    }
}
