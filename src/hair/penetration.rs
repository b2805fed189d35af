//! Measured penetrations of a head-of-hair state: how far guide segments pass into the head
//! sphere, and how far segments of different guides come closer than the contact distance.

use super::broad_phase::{closest_points, SegmentGrid};
use crate::models::head::HeadScene;

/// Penetration depths of one state (m).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Penetration {
    /// Deepest point of any free segment inside the head sphere itself, `max(0, R − dist)`.
    pub head: f64,
    /// Deepest point of any free segment inside the contact sphere `R + wisp_radius`.
    pub head_contact: f64,
    /// Largest `max(0, d − dist)` over segment pairs of different guides, `d = 2·wisp_radius`.
    pub hair: f64,
    /// Segment pairs of different guides closer than `d` (active hair–hair contacts).
    pub hair_pairs: usize,
    /// Smallest distance between segments of different guides (m; infinite if none is near).
    pub hair_min_dist: f64,
}

fn at(y: &[f64], i: usize) -> [f64; 3] {
    [y[i], y[i + 1], y[i + 2]]
}

/// Distance from point `c` to segment `ab`.
fn point_segment(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let w = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let s = if dd > 0.0 { ((w[0] * d[0] + w[1] * d[1] + w[2] * d[2]) / dd).clamp(0.0, 1.0) } else { 0.0 };
    let p = [a[0] + s * d[0] - c[0], a[1] + s * d[1] - c[1], a[2] + s * d[2] - c[2]];
    (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
}

/// Measures a state at time `t`. The root edges (clamped, starting on the scalp) are left out
/// of the head check; every segment takes part in the hair check. `grid` is reused between calls.
pub fn measure(scene: &HeadScene, y: &[f64], t: f64, grid: &mut SegmentGrid) -> Penetration {
    let c = scene.head.centre(t);
    let r = scene.head.radius;
    let mut out = Penetration { hair_min_dist: f64::INFINITY, ..Penetration::default() };
    let mut segs: Vec<([f64; 3], [f64; 3], usize)> = Vec::new();
    for (k, g) in scene.guides.iter().enumerate() {
        for j in 0..g.elements {
            let (a, b) = (at(y, g.node(j)), at(y, g.node(j + 1)));
            segs.push((a, b, k));
            if j >= 1 {
                let d = point_segment(a, b, c);
                out.head = out.head.max(r - d);
                out.head_contact = out.head_contact.max(r + scene.wisp_radius - d);
            }
        }
    }
    let dc = 2.0 * scene.wisp_radius;
    grid.for_each_candidate(
        |i| (segs[i].0, segs[i].1),
        |i, j| {
            if segs[i].2 != segs[j].2 {
                let dist = closest_points(segs[i].0, segs[i].1, segs[j].0, segs[j].1).2.sqrt();
                out.hair = out.hair.max(dc - dist);
                out.hair_min_dist = out.hair_min_dist.min(dist);
                if dist < dc {
                    out.hair_pairs += 1;
                }
            }
        },
    );
    out.head = out.head.max(0.0);
    out.head_contact = out.head_contact.max(0.0);
    out.hair = out.hair.max(0.0);
    out
}

/// A grid sized for the scene's segments (cells for segments up to 1.5 element lengths).
pub fn grid_for(scene: &HeadScene) -> SegmentGrid {
    let n: usize = scene.guides.iter().map(|g| g.elements).sum();
    let dl = scene.length / scene.guides.first().map_or(1, |g| g.elements) as f64;
    SegmentGrid::new(n, 1.5 * dl + 2.0 * scene.wisp_radius)
}

/// Running maxima over a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct PenetrationMax {
    pub head: f64,
    pub head_contact: f64,
    pub hair: f64,
    /// Time of the deepest hair–hair overlap (s).
    pub hair_t: f64,
    /// Most active hair–hair contact pairs in one state.
    pub hair_pairs: usize,
    /// States measured, and how many of them had at least one active hair–hair contact.
    pub states: usize,
    pub states_in_contact: usize,
}

impl PenetrationMax {
    pub fn add(&mut self, p: &Penetration, t: f64) {
        self.head = self.head.max(p.head);
        self.head_contact = self.head_contact.max(p.head_contact);
        self.hair_pairs = self.hair_pairs.max(p.hair_pairs);
        self.states += 1;
        self.states_in_contact += usize::from(p.hair_pairs > 0);
        if p.hair > self.hair {
            self.hair = p.hair;
            self.hair_t = t;
        }
    }
}
