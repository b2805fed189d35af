//! Broad phase for segment–segment proximity: a uniform spatial grid, hashed into a fixed table
//! (counting sort, buffers allocated once), so one query costs `O(segments + candidate pairs)`.
//!
//! Segments are binned by their midpoint into cubic cells of side `cell ≥ ℓ_max + d`, with
//! `ℓ_max` the longest segment and `d` the query distance: two segments closer than `d` have
//! midpoints closer than `ℓ_max + d`, so they are in the same or neighbouring cells (the 27-cell
//! neighbourhood). Hash collisions only add candidates (the narrow phase rejects them); a stamp per
//! segment drops the duplicates that collisions would produce. (Teschner et al., *Optimized
//! Spatial Hashing for Collision Detection of Deformable Objects*, VMV 2003.) The untangled start
//! and the penetration measure use it.
//!
//! [`overlapping_boxes`] is the other broad phase, sweep and prune over boxes of any size: the
//! hair–hair contact refresh (boxes grown by the reach) and the post-step impacts (boxes swept
//! over the step) use it, since in dense curly hair the grid's cells, sized for the largest
//! reach, held ~340 candidates a segment.

/// A spatial hash grid over segments, reused query after query.
#[derive(Debug, Clone)]
pub struct SegmentGrid {
    pub cell: f64,
    mask: usize,
    /// Bucket of each segment.
    bucket: Vec<usize>,
    /// Start of each bucket in `sorted` (length `table + 1`).
    start: Vec<usize>,
    /// Segment indices ordered by bucket.
    sorted: Vec<usize>,
    cursor: Vec<usize>,
    stamp: Vec<usize>,
}

fn cell_of(p: [f64; 3], cell: f64) -> [i64; 3] {
    [(p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64, (p[2] / cell).floor() as i64]
}

fn hash(c: [i64; 3], mask: usize) -> usize {
    let h = (c[0].wrapping_mul(73_856_093)) ^ (c[1].wrapping_mul(19_349_663)) ^ (c[2].wrapping_mul(83_492_791));
    (h as u64 as usize) & mask
}

impl SegmentGrid {
    /// A grid for `segments` segments with cells of side `cell` (m).
    pub fn new(segments: usize, cell: f64) -> SegmentGrid {
        let table = (2 * segments.max(1)).next_power_of_two();
        SegmentGrid {
            cell,
            mask: table - 1,
            bucket: vec![0; segments],
            start: vec![0; table + 1],
            sorted: vec![0; segments],
            cursor: vec![0; table],
            stamp: vec![usize::MAX; segments],
        }
    }

    /// Bin the segments `(a, b)` given by `endpoints(i)`, then call `pair(i, j)` once for every
    /// candidate pair `i < j` in neighbouring cells. Allocates nothing.
    pub fn for_each_candidate(
        &mut self,
        endpoints: impl Fn(usize) -> ([f64; 3], [f64; 3]),
        mut pair: impl FnMut(usize, usize),
    ) {
        let n = self.bucket.len();
        let mid = |i: usize| {
            let (a, b) = endpoints(i);
            [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])]
        };
        self.start.iter_mut().for_each(|s| *s = 0);
        for i in 0..n {
            let b = hash(cell_of(mid(i), self.cell), self.mask);
            self.bucket[i] = b;
            self.start[b + 1] += 1;
        }
        for k in 0..self.mask + 1 {
            self.start[k + 1] += self.start[k];
        }
        self.cursor.copy_from_slice(&self.start[..self.mask + 1]);
        for i in 0..n {
            let b = self.bucket[i];
            self.sorted[self.cursor[b]] = i;
            self.cursor[b] += 1;
        }
        self.stamp.iter_mut().for_each(|s| *s = usize::MAX);
        for i in 0..n {
            let c = cell_of(mid(i), self.cell);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let b = hash([c[0] + dx, c[1] + dy, c[2] + dz], self.mask);
                        for k in self.start[b]..self.start[b + 1] {
                            let j = self.sorted[k];
                            if j > i && self.stamp[j] != i {
                                self.stamp[j] = i;
                                pair(i, j);
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Sweep and prune (Cohen, Lin, Manocha & Ponamgi, *I-COLLIDE*, 1995): every pair `i < j` of
/// axis-aligned boxes `[lo, hi]` that overlap, found by sorting them along the axis on which their
/// centres spread most (`order` is the reused sort buffer) and sweeping; `O(n log n + pairs
/// overlapping on that axis)`, whatever the boxes' sizes (a grid's cells must fit the largest).
/// Allocates nothing once `order` has `n` slots.
pub fn overlapping_boxes(boxes: &[[[f64; 3]; 2]], order: &mut Vec<usize>, mut pair: impl FnMut(usize, usize)) {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for b in boxes {
        for d in 0..3 {
            let c = b[0][d] + b[1][d];
            lo[d] = lo[d].min(c);
            hi[d] = hi[d].max(c);
        }
    }
    let ax = (0..3).fold(0, |best, d| if hi[d] - lo[d] > hi[best] - lo[best] { d } else { best });
    let (o1, o2) = ((ax + 1) % 3, (ax + 2) % 3);
    order.clear();
    order.extend(0..boxes.len());
    order.sort_unstable_by(|&a, &b| boxes[a][0][ax].total_cmp(&boxes[b][0][ax]).then(a.cmp(&b)));
    for (k, &i) in order.iter().enumerate() {
        let bi = &boxes[i];
        for &j in &order[k + 1..] {
            let bj = &boxes[j];
            if bj[0][ax] > bi[1][ax] {
                break;
            }
            if bi[1][o1] >= bj[0][o1] && bj[1][o1] >= bi[0][o1] && bi[1][o2] >= bj[0][o2] && bj[1][o2] >= bi[0][o2] {
                pair(i.min(j), i.max(j));
            }
        }
    }
}

/// `a − b` of 3-vectors.
pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
/// `a·b` of 3-vectors.
pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
/// `a × b` of 3-vectors.
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
/// The 3-vector of a state `y` starting at index `i` (a node's `x, y, z`).
pub fn at(y: &[f64], i: usize) -> [f64; 3] {
    [y[i], y[i + 1], y[i + 2]]
}
/// The point `a + u·(b − a)` of segment `ab`.
pub fn lerp(a: [f64; 3], b: [f64; 3], u: f64) -> [f64; 3] {
    [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]), a[2] + u * (b[2] - a[2])]
}

/// Closest points of segments `p0p1` and `q0q1`: parameters `(s, t) ∈ [0, 1]²` of
/// `p(s) = p0 + s·(p1 − p0)`, `q(t) = q0 + t·(q1 − q0)` (Ericson, *Real-Time Collision Detection*,
/// §5.1.9), and the squared distance.
pub fn closest_points(p0: [f64; 3], p1: [f64; 3], q0: [f64; 3], q1: [f64; 3]) -> (f64, f64, f64) {
    let d1 = sub(p1, p0);
    let d2 = sub(q1, q0);
    let r = sub(p0, q0);
    let (a, e, f) = (dot(d1, d1), dot(d2, d2), dot(d2, r));
    let eps = 1e-30;
    let (s, t);
    if a <= eps && e <= eps {
        s = 0.0;
        t = 0.0;
    } else if a <= eps {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = dot(d1, r);
        if e <= eps {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = dot(d1, d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > 1e-14 * a * e { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    let ps = [p0[0] + s * d1[0], p0[1] + s * d1[1], p0[2] + s * d1[2]];
    let qt = [q0[0] + t * d2[0], q0[1] + t * d2[1], q0[2] + t * d2[2]];
    let d = sub(ps, qt);
    (s, t, dot(d, d))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tiny deterministic generator for the tests.
    fn lcg(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn closest_points_beat_a_dense_search() {
        let mut st = 7u64;
        for _ in 0..200 {
            let mut p = || [lcg(&mut st), lcg(&mut st), lcg(&mut st)];
            let (p0, p1, q0, q1) = (p(), p(), p(), p());
            let (_, _, d2) = closest_points(p0, p1, q0, q1);
            let mut best = f64::INFINITY;
            for i in 0..=200 {
                for j in 0..=200 {
                    let (s, t) = (i as f64 / 200.0, j as f64 / 200.0);
                    let a: [f64; 3] =
                        std::array::from_fn(|k| p0[k] + s * (p1[k] - p0[k]) - q0[k] - t * (q1[k] - q0[k]));
                    best = best.min(dot(a, a));
                }
            }
            // the grid search is an upper bound within (grid spacing · segment length)² of the optimum
            assert!(d2 <= best + 1e-12, "{d2} > {best}");
            assert!(best.sqrt() - d2.sqrt() < 2.0 * 1.8 / 200.0);
        }
    }

    #[test]
    fn sweep_and_prune_finds_every_overlapping_box_pair_once() {
        let mut st = 5u64;
        let boxes: Vec<[[f64; 3]; 2]> = (0..300)
            .map(|_| {
                let lo = [lcg(&mut st), lcg(&mut st), lcg(&mut st)];
                let size = 0.2 * lcg(&mut st);
                [lo, [lo[0] + size, lo[1] + 0.1 * lcg(&mut st), lo[2] + size]]
            })
            .collect();
        let mut found = Vec::new();
        overlapping_boxes(&boxes, &mut Vec::new(), |i, j| found.push((i, j)));
        let overlap = |a: &[[f64; 3]; 2], b: &[[f64; 3]; 2]| (0..3).all(|d| a[1][d] >= b[0][d] && b[1][d] >= a[0][d]);
        let mut brute = Vec::new();
        for i in 0..boxes.len() {
            for j in i + 1..boxes.len() {
                if overlap(&boxes[i], &boxes[j]) {
                    brute.push((i, j));
                }
            }
        }
        found.sort();
        assert!(!brute.is_empty());
        assert_eq!(found, brute);
    }

    #[test]
    fn grid_finds_every_close_pair_once() {
        let mut st = 3u64;
        let n = 300;
        let segs: Vec<([f64; 3], [f64; 3])> = (0..n)
            .map(|_| {
                let a = [lcg(&mut st), lcg(&mut st), lcg(&mut st)];
                let b = [
                    a[0] + 0.05 * (lcg(&mut st) - 0.5),
                    a[1] + 0.05 * (lcg(&mut st) - 0.5),
                    a[2] + 0.05 * (lcg(&mut st) - 0.5),
                ];
                (a, b)
            })
            .collect();
        let d = 0.03;
        let lmax = segs.iter().map(|(a, b)| dot(sub(*a, *b), sub(*a, *b)).sqrt()).fold(0.0, f64::max);
        let mut grid = SegmentGrid::new(n, lmax + d);
        let mut found = Vec::new();
        grid.for_each_candidate(
            |i| segs[i],
            |i, j| {
                let (_, _, d2) = closest_points(segs[i].0, segs[i].1, segs[j].0, segs[j].1);
                if d2 < d * d {
                    found.push((i, j));
                }
            },
        );
        let mut brute = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                if closest_points(segs[i].0, segs[i].1, segs[j].0, segs[j].1).2 < d * d {
                    brute.push((i, j));
                }
            }
        }
        found.sort();
        assert!(!brute.is_empty());
        assert_eq!(found, brute);
    }
}
