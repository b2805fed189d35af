//! Measured penetrations of a head-of-hair state: how far guide segments pass into the head
//! sphere, and how far segments of different guides come closer than the contact distance.

use super::broad_phase::{at, closest_points, cross, dot, lerp, overlapping_boxes, sub, SegmentGrid};
use crate::physics::hair::scene::HeadScene;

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

/// Distance from point `c` to segment `ab`.
fn point_segment(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let w = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let s = if dd > 0.0 { ((w[0] * d[0] + w[1] * d[1] + w[2] * d[2]) / dd).clamp(0.0, 1.0) } else { 0.0 };
    let p = [a[0] + s * d[0] - c[0], a[1] + s * d[1] - c[1], a[2] + s * d[2] - c[2]];
    (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
}

/// Measures a state at time `t`. The root segments (clamped at the scalp, so touching it) are left out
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

/// `(b − a) × (d − c) · (c − a)`: zero when the lines of segments `ab` and `cd` meet (or are parallel).
fn triple(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> f64 {
    dot(cross(sub(b, a), sub(d, c)), sub(c, a))
}

/// Sub-intervals of a step on which [`meeting_time`] looks for a sign change of the (cubic) coplanarity
/// function: a cubic has at most three roots, so 16 samples find every simple crossing whose
/// roots are more than 1/16 of the step apart.
const CROSSING_SAMPLES: usize = 16;

/// The first time `t ∈ [0, 1]` of the step at which segments `ab` and `cd` meet, their end points
/// moving on straight lines from `start = [a, b, c, d]` to `end` (`None` if they do not).
pub fn meeting_time(start: [[f64; 3]; 4], end: [[f64; 3]; 4]) -> Option<f64> {
    // a point of a segment moves at most as far as its farther end point, so segments farther
    // apart at the start than their two largest moves together cannot meet
    let moved = |k: usize| {
        let d = sub(end[k], start[k]);
        dot(d, d).sqrt()
    };
    let reach = moved(0).max(moved(1)) + moved(2).max(moved(3));
    // (first by the segments' bounding spheres, then by their closest points)
    let half = |a: [f64; 3], b: [f64; 3]| 0.5 * dot(sub(b, a), sub(b, a)).sqrt();
    let gap = sub(lerp(start[2], start[3], 0.5), lerp(start[0], start[1], 0.5));
    let spheres = half(start[0], start[1]) + half(start[2], start[3]) + reach;
    if dot(gap, gap) > spheres * spheres || closest_points(start[0], start[1], start[2], start[3]).2 > reach * reach {
        return None;
    }
    let at = |t: f64| -> [[f64; 3]; 4] { [0, 1, 2, 3].map(|k| lerp(start[k], end[k], t)) };
    let f = |t: f64| {
        let [a, b, c, d] = at(t);
        triple(a, b, c, d)
    };
    // the segments meet at a time where they are coplanar iff their closest points coincide
    let meet = |t: f64| {
        let [a, b, c, d] = at(t);
        let scale = dot(sub(b, a), sub(b, a)).max(dot(sub(d, c), sub(d, c)));
        closest_points(a, b, c, d).2 <= 1e-12 * scale
    };
    let (mut t_lo, mut f_lo) = (0.0, f(0.0));
    if f_lo == 0.0 && meet(0.0) {
        return Some(0.0);
    }
    for k in 1..=CROSSING_SAMPLES {
        let t_hi = k as f64 / CROSSING_SAMPLES as f64;
        let f_hi = f(t_hi);
        if f_hi == 0.0 {
            if meet(t_hi) {
                return Some(t_hi);
            }
            continue;
        }
        // (a zero at the start was checked above; look for a change after it)
        if f_lo * f_hi < 0.0 {
            let (mut lo, mut hi) = (t_lo, t_hi);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if f(mid) * f_lo > 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let t = 0.5 * (lo + hi);
            if meet(t) {
                return Some(t);
            }
        }
        (t_lo, f_lo) = (t_hi, f_hi);
    }
    None
}

/// Segments swept over a step, and the search for those that meet (buffers kept between calls:
/// nothing is allocated once they have grown to the number of segments).
#[derive(Debug, Clone, Default)]
pub struct Sweep {
    /// Per segment: its end points at the start and at the end of the step, and its swept box.
    start: Vec<[[f64; 3]; 2]>,
    end: Vec<[[f64; 3]; 2]>,
    boxes: Vec<[[f64; 3]; 2]>,
    /// The sweep-and-prune order.
    order: Vec<usize>,
}

impl Sweep {
    /// Call `meet(i, j, t)` for every pair of `segments` (node `x` dofs) of different strands whose
    /// centrelines meet at `t` of the step ([`meeting_time`]), every node moving on a straight line
    /// from `y0` to `y1`; candidates are the pairs whose swept boxes overlap
    /// ([`overlapping_boxes`]).
    pub fn for_each_meeting(
        &mut self,
        segments: &[[usize; 2]],
        strand: &[usize],
        y0: &[f64],
        y1: &[f64],
        mut meet: impl FnMut(usize, usize, f64),
    ) {
        let Sweep { start, end, boxes, order } = self;
        start.clear();
        end.clear();
        boxes.clear();
        for s in segments {
            let (a0, b0, a1, b1) = (at(y0, s[0]), at(y0, s[1]), at(y1, s[0]), at(y1, s[1]));
            start.push([a0, b0]);
            end.push([a1, b1]);
            boxes.push([
                std::array::from_fn(|i| a0[i].min(b0[i]).min(a1[i]).min(b1[i])),
                std::array::from_fn(|i| a0[i].max(b0[i]).max(a1[i]).max(b1[i])),
            ]);
        }
        let (start, end) = (&*start, &*end);
        overlapping_boxes(boxes, order, |i, j| {
            if strand[i] == strand[j] {
                return;
            }
            let (si, sj, ei, ej) = (start[i], start[j], end[i], end[j]);
            if let Some(t) = meeting_time([si[0], si[1], sj[0], sj[1]], [ei[0], ei[1], ej[0], ej[1]]) {
                meet(i, j, t);
            }
        });
    }
}

/// Segment pairs of different guides whose centrelines pass through each other between the states
/// `y0` and `y1`, every node moving on a straight line over the step (the edge–edge test of
/// continuous collision detection: a root `t*` of the cubic `(b − a) × (d − c) · (c − a)` at which
/// the closest points of the two segments meet, Provot 1997). Wisps that only overlap, as the
/// penalty lets them, are not counted: a crossing means one guide went through the other, which
/// sampled states alone cannot show when it happens within a step. All segments take part.
pub fn crossings(scene: &HeadScene, y0: &[f64], y1: &[f64]) -> usize {
    let (mut segments, mut strand) = (Vec::new(), Vec::new());
    for (k, g) in scene.guides.iter().enumerate() {
        for j in 0..g.elements {
            segments.push([g.node(j), g.node(j + 1)]);
            strand.push(k);
        }
    }
    let mut count = 0;
    Sweep::default().for_each_meeting(&segments, &strand, y0, y1, |_, _, _| count += 1);
    count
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
    /// Segment pairs of different guides that passed through each other between consecutive
    /// measured states ([`crossings`]), summed over the run.
    pub hair_crossings: usize,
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

#[cfg(test)]
mod tests {
    use super::meeting_time;

    /// Whether segment `ab` passes through segment `cd` (end points moving from `start` to `end`).
    fn segments_cross(start: [[f64; 3]; 4], end: [[f64; 3]; 4]) -> bool {
        meeting_time(start, end).is_some()
    }

    /// `cd` along y at height `z`, `ab` along x at height 0 moving from `z0` to `z1`.
    fn sweep(z0: f64, z1: f64, cd_x: f64) -> bool {
        let cd = [[cd_x, -1.0, 0.5], [cd_x, 1.0, 0.5]];
        let ab = |z: f64| [[-1.0, 0.0, z], [1.0, 0.0, z]];
        let (s, e) = (ab(z0), ab(z1));
        segments_cross([s[0], s[1], cd[0], cd[1]], [e[0], e[1], cd[0], cd[1]])
    }

    #[test]
    fn a_segment_moving_through_another_crosses_it_and_one_passing_beyond_its_end_does_not() {
        // through the other's middle, either way
        assert!(sweep(0.0, 1.0, 0.0));
        assert!(sweep(1.0, 0.0, 0.3));
        // the lines meet, but beyond ab's end (x = 1.5): no crossing
        assert!(!sweep(0.0, 1.0, 1.5));
        // stopping 1 mm short is no crossing
        assert!(!sweep(0.0, 0.499, 0.0));
        // cd tilted and moving down through the still ab (its midpoint, at y = 0, from z = 0.05 to −0.35)
        let (ab, cd0, cd1) = (
            [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
            [[-0.2, -1.0, -0.3], [0.1, 1.0, 0.4]],
            [[-0.2, -1.0, -0.4], [0.1, 1.0, -0.3]],
        );
        assert!(segments_cross([ab[0], ab[1], cd0[0], cd0[1]], [ab[0], ab[1], cd1[0], cd1[1]]));
        // parallel segments sliding past each other never meet
        let (p, q0, q1) = (
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
            [[0.0, 0.1, 0.0], [1.0, 0.1, 0.0]],
            [[0.5, 0.1, 0.0], [1.5, 0.1, 0.0]],
        );
        assert!(!segments_cross([p[0], p[1], q0[0], q0[1]], [p[0], p[1], q1[0], q1[1]]));
    }
}
