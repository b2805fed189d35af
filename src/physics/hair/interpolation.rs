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
use crate::physics::hair::scene::HeadScene;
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

/// Hairs per rayon task in [`HairSet::interpolate`] (512 hairs × 32 points = 196 kB of output).
pub const HAIRS_PER_TASK: usize = 512;

/// Points of one hair interpolated together in [`HairSet::interpolate`] (stack arrays).
pub const BLOCK: usize = 32;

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
    /// Guide samples, structure of arrays per guide: coordinate `d` of point `i` of guide `k`
    /// at `(3k + d)·P + i` (so the blend over a hair's points runs over contiguous `f32`s).
    guide_samples: Vec<f32>,
}

/// Catmull–Rom point at parameter `s ∈ [0, N]` through the `N + 1` points `node(0..=N)` (ends clamped).
fn catmull_rom(node: impl Fn(usize) -> [f64; 3], n: usize, s: f64) -> [f64; 3] {
    let i = (s.floor() as usize).min(n.saturating_sub(1));
    let u = s - i as f64;
    let p = |k: isize| node(k.clamp(0, n as isize) as usize);
    let (p0, p1, p2, p3) = (p(i as isize - 1), p(i as isize), p(i as isize + 1), p(i as isize + 2));
    let (u2, u3) = (u * u, u * u * u);
    std::array::from_fn(|d| {
        0.5 * (2.0 * p1[d]
            + (-p0[d] + p2[d]) * u
            + (2.0 * p0[d] - 5.0 * p1[d] + 4.0 * p2[d] - p3[d]) * u2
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
            guide_samples: vec![0.0; 3 * scene.guides.len() * points.max(2)],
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
    /// Allocates nothing.
    pub fn sample_guides(&mut self, scene: &HeadScene, y: &[f64]) {
        let p = self.points;
        for (k, g) in scene.guides.iter().enumerate() {
            let node = |j: usize| [y[g.node(j)], y[g.node(j) + 1], y[g.node(j) + 2]];
            for i in 0..p {
                let s = i as f64 * g.elements as f64 / (p - 1) as f64;
                let q = catmull_rom(node, g.elements, s);
                for d in 0..3 {
                    self.guide_samples[(3 * k + d) * p + i] = q[d] as f32;
                }
            }
        }
    }

    /// Write every hair's `P` points into `out` (length `count·P`) for the head pose at `t`.
    ///
    /// Allocates nothing. Rayon gets [`HAIRS_PER_TASK`] hairs per task (one task per hair costs
    /// more in scheduling than its points) and each task writes its own slice of `out`. Per hair,
    /// points are done in blocks of [`BLOCK`]: the blend runs per coordinate over contiguous
    /// guide samples into stack arrays (vectorised), a vectorised test whether any point is inside
    /// the keep-out sphere (then those are pushed out), and the interleaved store.
    pub fn interpolate(&self, head: &Head, t: f64, out: &mut [[f32; 3]]) {
        let p = self.points;
        let rot = head.rotation(t);
        let c = head.centre(t);
        let cf = [c[0] as f32, c[1] as f32, c[2] as f32];
        let keep = (head.radius * 1.01) as f32;
        let keep2 = keep * keep;
        let g = &self.guide_samples;
        let ds = self.spread as f32 / (p - 1) as f32;
        out.par_chunks_mut(p * HAIRS_PER_TASK).enumerate().for_each(|(chunk, hairs)| {
            // blended points of one block, per coordinate (zeroed once per task)
            let mut q = [[0.0f32; BLOCK]; 3];
            for (j, pts) in hairs.chunks_exact_mut(p).enumerate() {
                let h = chunk * HAIRS_PER_TASK + j;
                let t3 = self.tri[h];
                let b = self.bary[h];
                let r = head.transform(&rot, self.root[h]);
                let o = self.offset[h];
                let coord = |i: u32, d: usize| &g[(3 * i as usize + d) * p..(3 * i as usize + d + 1) * p];
                // the blend at the root, so the hair starts on its own scalp point
                let shift: [f32; 3] = std::array::from_fn(|d| {
                    r[d] as f32 - (b[0] * coord(t3[0], d)[0] + b[1] * coord(t3[1], d)[0] + b[2] * coord(t3[2], d)[0])
                });
                let mut k0 = 0;
                while k0 < p {
                    let n = BLOCK.min(p - k0);
                    for (d, qd) in q.iter_mut().enumerate() {
                        let (a0, a1, a2) =
                            (&coord(t3[0], d)[k0..k0 + n], &coord(t3[1], d)[k0..k0 + n], &coord(t3[2], d)[k0..k0 + n]);
                        let (base, step) = (shift[d], ds * o[d]);
                        for (k, (x, ((u0, u1), u2))) in qd[..n].iter_mut().zip(a0.iter().zip(a1).zip(a2)).enumerate() {
                            *x = b[0] * u0 + b[1] * u1 + b[2] * u2 + base + step * (k0 + k) as f32;
                        }
                    }
                    // any point of the block inside the keep-out sphere? (rare: fix those up)
                    let mut inside = false;
                    for k in 0..n {
                        let dv = [q[0][k] - cf[0], q[1][k] - cf[1], q[2][k] - cf[2]];
                        inside |= dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2] < keep2;
                    }
                    if inside {
                        for k in usize::from(k0 == 0)..n {
                            let dv = [q[0][k] - cf[0], q[1][k] - cf[1], q[2][k] - cf[2]];
                            let dist2 = dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2];
                            if dist2 < keep2 && dist2 > 0.0 {
                                let f = keep / dist2.sqrt();
                                (0..3).for_each(|d| q[d][k] = cf[d] + dv[d] * f);
                            }
                        }
                    }
                    for (out, ((x, y), z)) in
                        pts[k0..k0 + n].iter_mut().zip(q[0][..n].iter().zip(&q[1][..n]).zip(&q[2][..n]))
                    {
                        *out = [*x, *y, *z];
                    }
                    k0 += n;
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::Params;
    use crate::physics::models::head::{build_scene, SPECS};

    /// With `P = N + 1` points the Catmull–Rom samples are the guide nodes, so every hair point is
    /// `Σ bᵢ·xᵢ(k) + (root − Σ bᵢ·xᵢ(0)) + σ·k/N·ξ` (checked in f64 against the f32 result), or,
    /// where that is inside the keep-out sphere `1.01·R`, on it. Hairs whose count is not a
    /// multiple of the task size and a moved head are included; the combed start bends hairs
    /// toward the scalp, so the keep-out branch is exercised.
    #[test]
    fn hair_points_are_the_barycentric_blend_of_guide_nodes_shifted_to_the_root() {
        let o: Vec<(String, String)> =
            [("guides", "20"), ("elements", "5"), ("motion", "turn"), ("t_start", "0"), ("start", "combed")]
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
        let (m, sc) = build_scene(&Params::resolve("head", &SPECS, &o).unwrap()).unwrap();
        let (count, p, t) = (HAIRS_PER_TASK + 37, 6, 0.7);
        let mut hairs = HairSet::new(&sc, count, p, 0.006, 11);
        hairs.sample_guides(&sc, &m.y0);
        let mut out = vec![[0.0f32; 3]; count * p];
        hairs.interpolate(&sc.head, t, &mut out);
        let node = |k: u32, j: usize| -> [f64; 3] { std::array::from_fn(|d| m.y0[sc.guides[k as usize].node(j) + d]) };
        let rot = sc.head.rotation(t);
        let c = sc.head.centre(t);
        let keep = 1.01 * sc.head.radius;
        let (mut pushed, mut worst) = (0, 0.0f64);
        for h in 0..count {
            let (tri, b) = (hairs.tri[h], hairs.bary[h].map(f64::from));
            let r = sc.head.transform(&rot, hairs.root[h]);
            let blend =
                |j: usize| -> [f64; 3] { std::array::from_fn(|d| (0..3).map(|i| b[i] * node(tri[i], j)[d]).sum()) };
            for k in 0..p {
                let want: [f64; 3] = std::array::from_fn(|d| {
                    blend(k)[d] + r[d] - blend(0)[d] + 0.006 * k as f64 / (p - 1) as f64 * hairs.offset[h][d] as f64
                });
                let dist = (0..3).map(|d| (want[d] - c[d]).powi(2)).sum::<f64>().sqrt();
                let want = if k > 0 && dist < keep {
                    pushed += 1;
                    std::array::from_fn(|d| c[d] + (want[d] - c[d]) * keep / dist)
                } else {
                    want
                };
                for d in 0..3 {
                    worst = worst.max((out[h * p + k][d] as f64 - want[d]).abs());
                }
            }
        }
        // f32 arithmetic on coordinates ≲ 0.3 m: a few ulps of 0.3 (1.8e-8 each) plus the f32
        // rounding of weights and samples; 1e-6 m is 50 ulps. An indexing error would be ≥ 1 mm.
        assert!(worst < 1e-6, "worst {worst:.3e} m ({pushed} pushed out)");
        assert!(pushed > 0, "the keep-out branch was exercised");
    }
}
