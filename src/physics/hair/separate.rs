//! Untangling the draped guides before a run starts.
//!
//! [`super::guide::drape`] lays each guide down the head on its own, all on the same shell just
//! outside the scalp, so neighbouring guides cross and overlap: with the default 100 guides, 75
//! segment pairs of different guides start closer than the contact distance `d = 2·wisp_radius`,
//! the deepest by 5.6 of its 6 mm. The first steps then spend their work pushing them apart
//! (backward Euler: 38 Newton iterations at the first step with every Jacobian exact, against 9
//! with hair–hair contact off), and the penalty turns the overlap into a kick.
//!
//! [`separate`] removes the overlaps by sweeps of a position-based projection (as in
//! position-based dynamics, Müller et al. 2007): each pair of segments of different guides closer
//! than `d` is pushed apart along the line of its closest points, each side by half the deficit
//! (spread over the segment's two nodes by the closest-point weights); then each guide is put back
//! together from its root by follow-the-leader (every edge back to its length `Δl`, nodes kept
//! `clearance` outside the head), the clamped root edge never moving. Deterministic: fixed order.

use super::broad_phase::{closest_points, cross, dot, lerp, sub};

/// What [`separate`] did: segment pairs of different guides closer than the contact distance
/// and the deepest such overlap (m), before and after its sweeps.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Separation {
    pub sweeps: usize,
    pub overlapping_pairs_before: usize,
    pub deepest_before: f64,
    pub overlapping_pairs: usize,
    pub deepest: f64,
}

/// Push apart the guides' polylines `guides` (each from its root: nodes 0 and 1 are clamped) until
/// no two segments of different guides are closer than `distance` (with 2 % to spare), for at
/// most `max_sweeps` sweeps. `head_r`, `clearance`: the head sphere at the origin and the gap kept
/// outside it; `dl`: the edge length.
pub fn separate(
    guides: &mut [Vec<[f64; 3]>],
    head_r: f64,
    clearance: f64,
    distance: f64,
    dl: f64,
    max_sweeps: usize,
) -> Separation {
    let target = 1.02 * distance;
    let (pairs, deepest) = overlaps(guides, distance, dl);
    let mut out = Separation {
        sweeps: 0,
        overlapping_pairs_before: pairs,
        deepest_before: deepest,
        overlapping_pairs: pairs,
        deepest,
    };
    for sweep in 0..=max_sweeps {
        if sweep > 0 {
            (out.overlapping_pairs, out.deepest) = overlaps(guides, distance, dl);
            out.sweeps = sweep;
        }
        let pairs = out.overlapping_pairs;
        if pairs == 0 || sweep == max_sweeps {
            break;
        }
        push_apart(guides, target, dl);
        for g in guides.iter_mut() {
            follow_the_leader(g, head_r + clearance, dl);
        }
    }
    out
}

/// A cheap rejection: segments `i` of `a` and `j` of `b` (each of length `Δl`) can only be closer
/// than `reach − Δl` if their midpoints are within `reach`.
fn near(a: &[[f64; 3]], i: usize, b: &[[f64; 3]], j: usize, reach: f64) -> bool {
    let m = |p: &[[f64; 3]], k: usize| {
        [0.5 * (p[k][0] + p[k + 1][0]), 0.5 * (p[k][1] + p[k + 1][1]), 0.5 * (p[k][2] + p[k + 1][2])]
    };
    let (ma, mb) = (m(a, i), m(b, j));
    let d2 = (ma[0] - mb[0]).powi(2) + (ma[1] - mb[1]).powi(2) + (ma[2] - mb[2]).powi(2);
    d2 <= reach * reach
}

/// Count the pairs closer than `distance` and the deepest overlap.
fn overlaps(guides: &[Vec<[f64; 3]>], distance: f64, dl: f64) -> (usize, f64) {
    let (mut pairs, mut deepest) = (0, 0.0f64);
    for (ga, a) in guides.iter().enumerate() {
        for b in &guides[ga + 1..] {
            for i in 0..a.len() - 1 {
                for j in 0..b.len() - 1 {
                    if !near(a, i, b, j, dl + distance) {
                        continue;
                    }
                    let (_, _, d2) = closest_points(a[i], a[i + 1], b[j], b[j + 1]);
                    if d2 < distance * distance {
                        pairs += 1;
                        deepest = deepest.max(distance - d2.sqrt());
                    }
                }
            }
        }
    }
    (pairs, deepest)
}

/// One Gauss–Seidel sweep over the close pairs: move the free nodes of both segments apart.
fn push_apart(guides: &mut [Vec<[f64; 3]>], target: f64, dl: f64) {
    for ga in 0..guides.len() {
        let (left, right) = guides.split_at_mut(ga + 1);
        let a = &mut left[ga];
        for b in right.iter_mut() {
            for i in 0..a.len() - 1 {
                for j in 0..b.len() - 1 {
                    if !near(a, i, b, j, dl + target) {
                        continue;
                    }
                    let (s, t, d2) = closest_points(a[i], a[i + 1], b[j], b[j + 1]);
                    if d2 >= target * target {
                        continue;
                    }
                    let pa = lerp(a[i], a[i + 1], s);
                    let pb = lerp(b[j], b[j + 1], t);
                    let d = d2.sqrt();
                    let n = if d > 1e-9 * target {
                        [(pa[0] - pb[0]) / d, (pa[1] - pb[1]) / d, (pa[2] - pb[2]) / d]
                    } else {
                        crossing_normal(a[i], a[i + 1], b[j], b[j + 1])
                    };
                    let half = 0.5 * (target - d);
                    shift(a, i, s, half, n);
                    shift(b, j, t, -half, n);
                }
            }
        }
    }
}

/// Move the point at parameter `u` of segment `k` of `g` by `amount·n`, through its two nodes
/// (the least-norm node moves for weights `1−u`, `u`); clamped nodes 0 and 1 stay, and a point
/// next to one moves only part of the way.
fn shift(g: &mut [[f64; 3]], k: usize, u: f64, amount: f64, n: [f64; 3]) {
    let w = [1.0 - u, u];
    let free: [f64; 2] = std::array::from_fn(|m| if k + m >= 2 { w[m] } else { 0.0 });
    let norm2 = free[0] * w[0] + free[1] * w[1];
    if norm2 == 0.0 {
        return;
    }
    // next to a clamped node only part of the move (the next sweeps go on)
    let norm2 = norm2.max(0.25);
    for m in 0..2 {
        let c = amount * free[m] / norm2;
        for r in 0..3 {
            g[k + m][r] += c * n[r];
        }
    }
}

/// A unit normal of two segments whose closest points coincide: across both, else any ⊥ to the first.
fn crossing_normal(p0: [f64; 3], p1: [f64; 3], q0: [f64; 3], q1: [f64; 3]) -> [f64; 3] {
    let (a, b) = (sub(p1, p0), sub(q1, q0));
    let c = cross(a, b);
    let n = dot(c, c).sqrt();
    if n > 1e-12 {
        return [c[0] / n, c[1] / n, c[2] / n];
    }
    let e = if a[0].abs() < a[1].abs().max(a[2].abs()) { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let c = cross(a, e);
    let n = dot(c, c).sqrt();
    [c[0] / n, c[1] / n, c[2] / n]
}

/// Rebuild `g` from its clamped root edge: each next node at distance `dl` along its current
/// direction, pushed out to radius `keep` if inside it (three corrections, as the drape).
fn follow_the_leader(g: &mut [[f64; 3]], keep: f64, dl: f64) {
    for j in 2..g.len() {
        let last = g[j - 1];
        let mut cand = g[j];
        for _ in 0..3 {
            let d = sub(cand, last);
            let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            cand = std::array::from_fn(|r| last[r] + dl * d[r] / len);
            let rad = (cand[0] * cand[0] + cand[1] * cand[1] + cand[2] * cand[2]).sqrt();
            if rad >= keep {
                break;
            }
            cand = std::array::from_fn(|r| cand[r] * keep / rad);
        }
        let d = sub(cand, last);
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        g[j] = std::array::from_fn(|r| last[r] + dl * d[r] / len);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two guides crossing 1 mm apart at 6 mm contact distance end ≥ 6 mm apart, edges still `Δl`
    /// long, root edges unmoved, nodes outside the head.
    #[test]
    fn separates_two_crossing_guides_and_keeps_lengths_roots_and_clearance() {
        let dl = 0.02;
        let (head_r, clearance, d) = (0.1, 0.006, 0.006);
        let guide = |y0: f64, dz: f64| -> Vec<[f64; 3]> {
            (0..6).map(|j| [0.0, y0 + dl * j as f64, 0.2 + dz * j as f64]).collect()
        };
        let a = guide(0.0, 0.0);
        // b crosses a near its fourth node (y ≈ 0.06), 1 mm above it
        let dir = [-0.8998, 0.4363, 0.0];
        let b: Vec<[f64; 3]> =
            (0..6).map(|j| [0.05 + dl * j as f64 * dir[0], 0.036 + dl * j as f64 * dir[1], 0.201]).collect();
        let b = {
            let mut b = b;
            let n = (dir[0] * dir[0] + dir[1] * dir[1]).sqrt();
            b[1] = [b[0][0] + dl * dir[0] / n, b[0][1] + dl * dir[1] / n, 0.201];
            follow_the_leader(&mut b, head_r + clearance, dl);
            b
        };
        let mut g = vec![a.clone(), b.clone()];
        let before = overlaps(&g, d, dl);
        assert!(before.0 > 0 && before.1 > 0.004, "the test guides must overlap: {before:?}");
        let s = separate(&mut g, head_r, clearance, d, dl, 50);
        assert_eq!(s.overlapping_pairs, 0, "{s:?}");
        for (k, gk) in g.iter().enumerate() {
            let orig = if k == 0 { &a } else { &b };
            assert_eq!(gk[0], orig[0]);
            assert_eq!(gk[1], orig[1]);
            for j in 1..gk.len() {
                let e = sub(gk[j], gk[j - 1]);
                let len = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
                assert!((len - dl).abs() < 1e-12, "edge {j} of guide {k}: {len}");
                let r = (gk[j][0].powi(2) + gk[j][1].powi(2) + gk[j][2].powi(2)).sqrt();
                assert!(r >= head_r + clearance - 1e-12);
            }
        }
    }
}
