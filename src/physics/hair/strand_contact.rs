//! Hair–hair contact between guide segments: a penalty that pushes overlapping segments apart,
//! with regularised Coulomb friction, over candidate pairs found by a sweep-and-prune broad phase.
//!
//! **Candidates, refreshed once per step (outside the solve).** At the start of every step
//! ([`StrandContact::refresh`], called from the model's kinematics hook) the sweep and prune of
//! [`overlapping_boxes`] lists segment
//! pairs of different strands; each pair closer than `d + margin` (`d` the contact distance, twice
//! the wisp radius) becomes a contact on *both* segments: for segment `a` the closest-point
//! parameter `u`, the partner's closest point `q`, its velocity `q̇` and the unit normal
//! `n = (p(u) − q)/|p(u) − q|`, all frozen for the step (at most `slots` per segment, the closest
//! kept).
//!
//! **Force on segment `a` from one contact** (`p = (1−u)·x₀ + u·x₁`, the frozen partner as an
//! obstacle): gap `g = n·(p − q) − d`; if `g < 0`, `f_n = −k·g`, tangential slip `w = P·(ṗ − q̇)`
//! (`P = I − nnᵀ`), `s = √(|w|² + ε²)`:
//!
//! ```text
//! F_p = f_n·n − μ·f_n·w/s ,  U = ½·k·g² ,  ∂F_p/∂p = −k·nnᵀ + μ·k·(w/s)·nᵀ ,  ∂F_p/∂ṗ = −μ·f_n·T·P
//! ```
//! `T = (I − wwᵀ/s²)/s`, spread to the nodes with weights `(1−u, u)` (`∂F/∂x = wᵢwⱼ·∂F_p/∂p`).
//! Both segments of a pair get opposite forces at the start of the step, so momentum is exchanged
//! to first order; within the step each sees the other frozen.
//!
//! **How it enters the implicit solve.** The Jacobian pattern is fixed for the run: one 6×6
//! block (the segment's two nodes) per segment in `∂F/∂y` and `∂F/∂ẏ`, holding the sum over its
//! current contacts, so changing contact pairs never change the sparsity (no re-analysis, no
//! allocation). The penalty stiffness and the friction damping of each segment are implicit;
//! the cross-strand coupling `∂F_a/∂x_b` is lagged by one step (the partner frozen), which is the
//! price of the fixed pattern.
//!
//! **Majorized Jacobian ([`StrandContact::majorized`], `hair_jacobian=majorized`).** The lag is a
//! Jacobi splitting of the pair's stiffness `k·ggᵀ` (`g` the gradient of the gap over both
//! segments); with `k·h²/m ≫ 1` its iteration ratio is −1 for one pair (an undamped period-2
//! swap) and exceeds 1 in magnitude when contacts chain. By Cauchy–Schwarz
//! `(g_a·δ_a + g_b·δ_b)² ≤ 2(g_a·δ_a)² + 2(g_b·δ_b)²`, so doubling each segment's own blocks gives a
//! block-diagonal matrix that dominates the pair's exact stiffness (likewise its friction damping).
//! Measured (80 crowded curly guides, h = 1/60): at `k_hair = 500` node speeds reach 3.4e3 m/s
//! lagged and 23 m/s majorized; at the default `k_hair = 5` both stay below 4 m/s, and the lagged
//! one lets guides overlap half as much (1.5 mm against 3.0 mm), so it stays the default.
//!
//! **Midpoint obstacle ([`StrandContact::midpoint`], `hair_obstacle=midpoint`).**
//! Against a frozen partner both sides of a pair take the whole overlap `o` within a step, so a
//! resting pair overshoots to `d + o`, falls back, and chatters with period 2 (100 guides
//! settling at h = 1/60, backward Euler with exact Jacobians: overlap 0.23 / 0.04 mm and 15 / 5
//! Newton iterations on alternate steps), and a pair pressed together acts as stiffness `2k`.
//! With the pair's midpoint `m` frozen instead (gap `n·(p − m) − d/2`, stiffness `2k`), each side
//! starts with the same force `k·o` and takes half of it, so the pair's stiffness is the stated
//! `k` (energy `½·k·o²`) and resting pairs are still (the same run: a steady 0.02–0.03 mm).
//! Shares follow the segments' mobilities ([`StrandContact::mobility`]): a free segment against
//! a driven root segment takes all of the overlap, at distance `d` and stiffness `k`.
//! It is not the default: it lets the hair press deeper into the head and into each other (the
//! head report's curly guides at h = 1/240: 0.15 → 4.0 mm into the head, 3.7 mm with `k_hair`
//! doubled; the crowded turn of the penetration test: 2.8 → 3.6 mm between wisps).

use crate::model::force::{Exactness, Force, Inexact, JacobianExactness};
use crate::physics::hair::broad_phase::{at, closest_points, dot, lerp, overlapping_boxes, sub};
use std::sync::{Arc, RwLock};

/// One frozen contact of a segment.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ContactSlot {
    pub u: f64,
    pub q: [f64; 3],
    pub qdot: [f64; 3],
    pub n: [f64; 3],
    pub dist: f64,
    /// The share `σ` of the overlap this side takes within the step (1 against the frozen partner;
    /// with [`StrandContact::midpoint`] its mobility's share of the pair's): the obstacle `q` is
    /// then the point `σ` of the way from `p` to the partner, at distance `σ·d`, stiffness `k/σ`.
    pub share: f64,
}

#[derive(Debug)]
struct Candidates {
    /// Per segment: its box grown by half the largest reach `d + 2·margin` (the broad phase's),
    /// and the sort order of the sweep.
    grown: Vec<[[f64; 3]; 2]>,
    order: Vec<usize>,
    /// Per segment: its bounding box `[min, max]` (a cheap rejection before the closest-point
    /// test: segments closer than the reach have boxes within the reach on every axis).
    boxes: Vec<[[f64; 3]; 2]>,
    /// Per segment: `h` times its largest node speed (the refresh's step).
    speed: Vec<f64>,
    count: Vec<usize>,
    slots: Vec<ContactSlot>,
    pairs: usize,
}

#[derive(Debug)]
struct Inner {
    /// `x` dofs of the two nodes of each segment.
    segments: Vec<[usize; 2]>,
    /// Strand of each segment (segments of one strand do not touch each other).
    strand: Vec<usize>,
    distance: f64,
    margin: f64,
    stiffness: f64,
    friction: f64,
    epsilon: f64,
    slots: usize,
    /// Factor on the segment's own Jacobian blocks: 1 (the exact Jacobian of the lagged force) or 2
    /// ([`StrandContact::majorized`]).
    jacobian_factor: f64,
    /// Friction linearised as a viscous damping with frozen coefficient, see [`StrandContact::viscous_friction`].
    viscous_friction: bool,
    /// Each side pushes against the pair's frozen midpoint, see [`StrandContact::midpoint`].
    midpoint: bool,
    /// Per segment: how far it can move with the step (1: both nodes free; 0: both driven).
    mobility: Vec<f64>,
    cand: RwLock<Candidates>,
}

/// Segment–segment penalty contact with friction between strands (cheap to clone: shared state).
#[derive(Debug, Clone)]
pub struct StrandContact {
    inner: Arc<Inner>,
}

/// The point the share `s` of the way from `a` to `b` (`b` itself, exactly, for `s = 1`).
fn toward(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    if s == 1.0 {
        b
    } else {
        lerp(a, b, s)
    }
}

impl StrandContact {
    /// Contact between `segments` (node `x` dofs, with the strand each belongs to), contact
    /// distance `d`, candidates kept up to `d + margin`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        segments: Vec<[usize; 2]>,
        strand: Vec<usize>,
        distance: f64,
        margin: f64,
        stiffness: f64,
        friction: f64,
        epsilon: f64,
        slots: usize,
    ) -> StrandContact {
        let n = segments.len();
        let cand = Candidates {
            grown: vec![[[0.0; 3]; 2]; n],
            order: Vec::with_capacity(n),
            boxes: vec![[[0.0; 3]; 2]; n],
            speed: vec![0.0; n],
            count: vec![0; n],
            slots: vec![ContactSlot::default(); n * slots],
            pairs: 0,
        };
        let mobility = vec![1.0; n];
        StrandContact {
            inner: Arc::new(Inner {
                segments,
                strand,
                distance,
                margin,
                stiffness,
                friction,
                epsilon,
                slots,
                jacobian_factor: 1.0,
                viscous_friction: false,
                midpoint: false,
                mobility,
                cand: RwLock::new(cand),
            }),
        }
    }

    /// The same contact with its Jacobian blocks doubled (`majorize = true`), see the module docs.
    pub fn majorized(mut self, majorize: bool) -> StrandContact {
        let inner = Arc::get_mut(&mut self.inner).expect("majorized is called before the contact is shared");
        inner.jacobian_factor = if majorize { 2.0 } else { 1.0 };
        self
    }

    /// The same contact with each segment of a pair pushing against the pair's midpoint
    /// `m = (p + q)/2` frozen at the start of the step, at half the distance and twice the
    /// stiffness: gap `g = n·(p − m) − d/2`, `f_n = −2k·g` (see the module docs).
    pub fn midpoint(mut self, midpoint: bool) -> StrandContact {
        let inner = Arc::get_mut(&mut self.inner).expect("midpoint is called before the contact is shared");
        inner.midpoint = midpoint;
        self
    }

    /// The same contact with per-segment mobilities (`0 ≤ mᵢ ≤ 1`, default 1; a segment whose nodes
    /// are driven has 0): with [`StrandContact::midpoint`], side `i` of a pair takes the share
    /// `mᵢ/(mᵢ + mⱼ)` of the overlap, so a free segment against a driven one takes all of it.
    pub fn mobility(mut self, mobility: Vec<f64>) -> StrandContact {
        let inner = Arc::get_mut(&mut self.inner).expect("mobility is called before the contact is shared");
        assert_eq!(mobility.len(), inner.segments.len(), "one mobility per segment");
        inner.mobility = mobility;
        self
    }

    /// The same contact with friction linearised as a viscous damping with its coefficient frozen
    /// at the current slip, `∂F/∂ṗ = −μ·f_n·P/s`, and without the friction term of `∂F/∂p`
    /// (as [`super::head_contact::HeadContact::viscous_friction`]): the Jacobians are then symmetric.
    pub fn viscous_friction(mut self, viscous: bool) -> StrandContact {
        let inner = Arc::get_mut(&mut self.inner).expect("viscous_friction is called before the contact is shared");
        inner.viscous_friction = viscous;
        self
    }

    /// The contact distance `d` (m).
    pub fn distance(&self) -> f64 {
        self.inner.distance
    }

    /// Candidate pairs found by the last refresh.
    pub fn pairs(&self) -> usize {
        self.inner.cand.read().expect("not poisoned").pairs
    }

    /// Rebuild the candidate contacts from the state `(y, ẏ)` (start of a step). Allocates nothing.
    pub fn refresh(&self, y: &[f64], v: &[f64]) {
        self.refresh_for_step(y, v, 0.0);
    }

    /// [`StrandContact::refresh`] for a step of length `h`: a pair is also kept while it may close
    /// the gap within the step, `dist < d + margin + h·(sᵢ + sⱼ)` with `sᵢ` the largest node speed of
    /// segment `i` (the extra reach capped at one more `margin`, which the broad phase includes). A
    /// pair closing faster than `margin/h` was otherwise missed and met at full depth a step later.
    pub fn refresh_for_step(&self, y: &[f64], v: &[f64], h: f64) {
        let me = &*self.inner;
        let mut guard = me.cand.write().expect("not poisoned");
        let Candidates { grown, order, boxes, speed, count, slots, pairs } = &mut *guard;
        count.iter_mut().for_each(|c| *c = 0);
        *pairs = 0;
        let reach = me.distance + me.margin;
        let k = me.slots;
        let mut insert = |seg: usize, slot: ContactSlot| {
            let base = seg * k;
            if count[seg] < k {
                slots[base + count[seg]] = slot;
                count[seg] += 1;
            } else {
                let (worst, _) = (0..k).fold((0, f64::NEG_INFINITY), |(bi, bd), i| {
                    if slots[base + i].dist > bd {
                        (i, slots[base + i].dist)
                    } else {
                        (bi, bd)
                    }
                });
                if slot.dist < slots[base + worst].dist {
                    slots[base + worst] = slot;
                }
            }
        };
        let segs = &me.segments;
        for ((b, sp), s) in boxes.iter_mut().zip(speed.iter_mut()).zip(segs) {
            let (p, q) = (at(y, s[0]), at(y, s[1]));
            *b = [std::array::from_fn(|k| p[k].min(q[k])), std::array::from_fn(|k| p[k].max(q[k]))];
            let (a, c) = (at(v, s[0]), at(v, s[1]));
            *sp = h * dot(a, a).max(dot(c, c)).sqrt();
        }
        let far = reach + me.margin;
        // boxes within `far` of each other on every axis overlap once each grows by far/2
        for (g, b) in grown.iter_mut().zip(boxes.iter()) {
            *g = [b[0].map(|x| x - 0.5 * far), b[1].map(|x| x + 0.5 * far)];
        }
        let speed = &*speed;
        let boxes = &*boxes;
        overlapping_boxes(grown, order, |i, j| {
            // same strand, or boxes farther apart than the reach on some axis
            let (bi, bj) = (&boxes[i], &boxes[j]);
            let r = far.min(reach + speed[i] + speed[j]);
            if me.strand[i] == me.strand[j] || (0..3).any(|k| bi[0][k] > bj[1][k] + r || bj[0][k] > bi[1][k] + r) {
                return;
            }
            let (p0, p1, q0, q1) = (at(y, segs[i][0]), at(y, segs[i][1]), at(y, segs[j][0]), at(y, segs[j][1]));
            let (s, t, d2) = closest_points(p0, p1, q0, q1);
            if d2 >= r * r || d2 < 1e-24 {
                return;
            }
            let d = d2.sqrt();
            let (p, q) = (lerp(p0, p1, s), lerp(q0, q1, t));
            let nrm = sub(p, q);
            let n = [nrm[0] / d, nrm[1] / d, nrm[2] / d];
            let pv = lerp(at(v, segs[i][0]), at(v, segs[i][1]), s);
            let qv = lerp(at(v, segs[j][0]), at(v, segs[j][1]), t);
            *pairs += 1;
            let (si, sj) = if me.midpoint {
                let (mi, mj) = (me.mobility[i], me.mobility[j]);
                if mi + mj > 0.0 {
                    (mi / (mi + mj), mj / (mi + mj))
                } else {
                    (0.0, 0.0)
                }
            } else {
                (1.0, 1.0)
            };
            if si > 0.0 {
                insert(i, ContactSlot { u: s, q: toward(p, q, si), qdot: qv, n, dist: d, share: si });
            }
            if sj > 0.0 {
                insert(
                    j,
                    ContactSlot { u: t, q: toward(q, p, sj), qdot: pv, n: [-n[0], -n[1], -n[2]], dist: d, share: sj },
                );
            }
        });
    }

    /// Force on the contact point and `∂F/∂p`, `∂F/∂ṗ` (row-major) for one slot, if in contact.
    #[allow(clippy::type_complexity)]
    fn terms(&self, c: &ContactSlot, p: [f64; 3], pv: [f64; 3]) -> Option<([f64; 3], [[f64; 3]; 3], [[f64; 3]; 3])> {
        let me = &*self.inner;
        let (reach, k) = (c.share * me.distance, me.stiffness / c.share);
        let g = dot(c.n, sub(p, c.q)) - reach;
        if g >= 0.0 {
            return None;
        }
        let (mu, n) = (me.friction, c.n);
        let fnorm = -k * g;
        let rel = sub(pv, c.qdot);
        let rn = dot(rel, n);
        let w = [rel[0] - rn * n[0], rel[1] - rn * n[1], rel[2] - rn * n[2]];
        let s2 = dot(w, w) + me.epsilon * me.epsilon;
        let s = s2.sqrt();
        let f = std::array::from_fn(|r| fnorm * n[r] - mu * fnorm * w[r] / s);
        let mut kx = [[0.0; 3]; 3];
        let mut kv = [[0.0; 3]; 3];
        for r in 0..3 {
            for col in 0..3 {
                kx[r][col] = -k * n[r] * n[col] + if me.viscous_friction { 0.0 } else { mu * k * w[r] / s * n[col] };
                // T·P = P/s − wwᵀ/s³ (since P·w = w)
                let pr = if r == col { 1.0 } else { 0.0 } - n[r] * n[col];
                kv[r][col] = if me.viscous_friction {
                    -mu * fnorm * pr / s
                } else {
                    -mu * fnorm * (pr / s - w[r] * w[col] / (s2 * s))
                };
            }
        }
        Some((f, kx, kv))
    }
}

impl Force for StrandContact {
    fn name(&self) -> &str {
        "strand contact"
    }

    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        for s in &self.inner.segments {
            for &cn in s {
                for c in 0..3 {
                    for &rn in s {
                        for r in 0..3 {
                            dfdy.push((rn + r, cn + c));
                            dfdv.push((rn + r, cn + c));
                        }
                    }
                }
            }
        }
    }

    fn add_force(&self, y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        let me = &*self.inner;
        let cand = me.cand.read().expect("not poisoned");
        for (i, s) in me.segments.iter().enumerate() {
            for c in &cand.slots[i * me.slots..i * me.slots + cand.count[i]] {
                let p = lerp(at(y, s[0]), at(y, s[1]), c.u);
                let pv = lerp(at(v, s[0]), at(v, s[1]), c.u);
                if let Some((fp, _, _)) = self.terms(c, p, pv) {
                    for r in 0..3 {
                        f[s[0] + r] += (1.0 - c.u) * fp[r];
                        f[s[1] + r] += c.u * fp[r];
                    }
                }
            }
        }
    }

    fn jacobians(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        let me = &*self.inner;
        let cand = me.cand.read().expect("not poisoned");
        for (i, s) in me.segments.iter().enumerate() {
            // local 6×6 blocks, [node][row] × [node][col]
            let mut jy = [[0.0; 6]; 6];
            let mut jv = [[0.0; 6]; 6];
            for c in &cand.slots[i * me.slots..i * me.slots + cand.count[i]] {
                let p = lerp(at(y, s[0]), at(y, s[1]), c.u);
                let pv = lerp(at(v, s[0]), at(v, s[1]), c.u);
                if let Some((_, kx, kv)) = self.terms(c, p, pv) {
                    let wts = [1.0 - c.u, c.u];
                    for a in 0..2 {
                        for b in 0..2 {
                            let ww = me.jacobian_factor * wts[a] * wts[b];
                            for r in 0..3 {
                                for col in 0..3 {
                                    jy[3 * a + r][3 * b + col] += ww * kx[r][col];
                                    jv[3 * a + r][3 * b + col] += ww * kv[r][col];
                                }
                            }
                        }
                    }
                }
            }
            let base = 36 * i;
            let mut k = 0;
            for cn in 0..2 {
                for c in 0..3 {
                    for rn in 0..2 {
                        for r in 0..3 {
                            dfdy[base + k] = jy[3 * rn + r][3 * cn + c];
                            dfdv[base + k] = jv[3 * rn + r][3 * cn + c];
                            k += 1;
                        }
                    }
                }
            }
        }
    }

    /// `None`: the force depends on contact data frozen at the start of the step (partner points,
    /// normals and velocities, so friction is not zero at `ẏ = 0`); it is not a function of `y` alone.
    fn potential(&self, _y: &[f64]) -> Option<f64> {
        None
    }

    fn symmetric(&self) -> bool {
        self.inner.friction == 0.0 || self.inner.viscous_friction
    }

    /// Viscous friction and the majorized blocks change the Jacobians of the segments in contact.
    fn jacobian_exactness(&self) -> JacobianExactness {
        let me = &*self.inner;
        let viscous = me.viscous_friction && me.friction != 0.0;
        let majorized = me.jacobian_factor != 1.0;
        let why = |viscous_part: &str| {
            match (viscous, majorized) {
            (true, true) => format!("{viscous_part}; hair_jacobian=majorized: each segment's blocks doubled (dominating the pair's exact stiffness)"),
            (true, false) => viscous_part.to_string(),
            _ => "hair_jacobian=majorized: each segment's blocks doubled (dominating the pair's exact stiffness)".to_string(),
        }
        };
        let exact_where = "segments without a contact";
        let (dfdy, dfdv) = if viscous || majorized {
            (
                Inexact::exactness(&why("friction_jacobian=viscous: friction's μ·k·(w/s)·nᵀ dropped from ∂F/∂x"), viscous || me.friction == 0.0, exact_where),
                Inexact::exactness(&why("friction_jacobian=viscous: −μ·f_n·P/s, a viscous damping frozen at the current slip, instead of −μ·f_n·T·P"), true, exact_where),
            )
        } else {
            (Exactness::Exact, Exactness::Exact)
        };
        JacobianExactness { dfdy, dfdv }
    }

    fn exact_slots(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [bool], dfdv: &mut [bool]) {
        let me = &*self.inner;
        let cand = me.cand.read().expect("not poisoned");
        for (i, s) in me.segments.iter().enumerate() {
            let touching = cand.slots[i * me.slots..i * me.slots + cand.count[i]].iter().any(|c| {
                let p = lerp(at(y, s[0]), at(y, s[1]), c.u);
                let pv = lerp(at(v, s[0]), at(v, s[1]), c.u);
                self.terms(c, p, pv).is_some()
            });
            if touching {
                dfdy[36 * i..36 * i + 36].fill(false);
                dfdv[36 * i..36 * i + 36].fill(false);
            }
        }
    }

    /// The exact friction Jacobian is not symmetric only through `f_n`'s dependence on the
    /// penetration (`μ·k·(w/s)·nᵀ`): the penalty is a potential and the friction a dissipation
    /// potential at frozen `f_n`, so the energy merit applies (measured on the head: with Armijo
    /// on `‖r‖` the exact Jacobians stall, with the energy merit they converge quadratically).
    fn energy_merit(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::verify::{check_force, JacobianCheckOptions};

    /// Two crossing strands of two segments each (nodes 0-1-2 and 3-4-5), 2 mm apart at the crossing.
    fn crossing() -> (StrandContact, Vec<f64>, Vec<f64>) {
        let y = vec![
            -0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, // strand 0 along x
            0.002, -0.01, 0.002, 0.002, 0.0, 0.002, 0.002, 0.01, 0.002, // strand 1 along y, above
        ];
        let v = vec![0.0, 0.01, 0.0, 0.02, 0.0, -0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.03, 0.0, 0.001, 0.0, 0.0, 0.0];
        let segs = vec![[0, 3], [3, 6], [9, 12], [12, 15]];
        let c = StrandContact::new(segs, vec![0, 0, 1, 1], 0.004, 0.002, 10.0, 0.3, 1e-2, 4);
        c.refresh(&y, &v);
        (c, y, v)
    }

    #[test]
    fn overlapping_segments_are_pushed_apart_with_opposite_forces() {
        let (c, y, v) = crossing();
        // strand 1's second segment is 2 mm above strand 0's second one, and its first segment
        // touches too (they share the node above the crossing): 4 pairs within d + margin
        assert_eq!(c.pairs(), 4);
        c.refresh(&y, &[0.0; 18]);
        let mut f = vec![0.0; 18];
        c.add_force(&y, &[0.0; 18], 0.0, &mut f);
        let fz0: f64 = (0..3).map(|j| f[3 * j + 2]).sum();
        let fz1: f64 = (3..6).map(|j| f[3 * j + 2]).sum();
        // at least the 2-mm pair's full penalty k·(d − 2 mm) pushes strand 1 up, strand 0 down
        assert!(fz1 >= 10.0 * (0.004 - 0.002) && fz0 < 0.0, "{fz0} {fz1}");
        let total: Vec<f64> = (0..3).map(|r| (0..6).map(|j| f[3 * j + r]).sum()).collect();
        assert!(total.iter().all(|x| x.abs() < 1e-15), "{total:?}");
        let (c, y, v) = (c, y, v);
        c.refresh(&y, &v);
        let rep = check_force(&c, 18, &y, &v, 0.0, &JacobianCheckOptions::default());
        assert!(rep.pass, "{rep:#?}");
    }

    /// Two parallel one-segment strands `gap` apart along z, approaching at `speed` each.
    fn approaching(gap: f64, speed: f64) -> (StrandContact, Vec<f64>, Vec<f64>) {
        let y = vec![-0.01, 0.0, 0.0, 0.01, 0.0, 0.0, -0.01, 0.0, gap, 0.01, 0.0, gap];
        let v = vec![0.0, 0.0, speed, 0.0, 0.0, speed, 0.0, 0.0, -speed, 0.0, 0.0, -speed];
        // d = 4 mm, margin 2 mm: candidates up to 6 mm, or 8 mm for pairs closing fast
        let c = StrandContact::new(vec![[0, 3], [6, 9]], vec![0, 1], 0.004, 0.002, 10.0, 0.3, 1e-2, 4);
        (c, y, v)
    }

    #[test]
    fn pairs_that_close_within_the_step_are_kept_up_to_one_more_margin() {
        let h = 1.0 / 60.0;
        // 7 mm apart, closing at 2 × 0.1 m/s: 3.3 mm within the step
        let (c, y, v) = approaching(0.007, 0.1);
        c.refresh(&y, &v);
        assert_eq!(c.pairs(), 0, "beyond d + margin at rest");
        c.refresh_for_step(&y, &v, h);
        assert_eq!(c.pairs(), 1, "kept: it may close the gap within the step");
        // slower (2 × 0.02 m/s: 0.7 mm within the step): not kept
        let (c, y, v) = approaching(0.007, 0.02);
        c.refresh_for_step(&y, &v, h);
        assert_eq!(c.pairs(), 0);
        // however fast, not beyond d + 2·margin = 8 mm (the broad phase includes no more)
        let (c, y, v) = approaching(0.0085, 10.0);
        c.refresh_for_step(&y, &v, h);
        assert_eq!(c.pairs(), 0);
    }
    /// `midpoint`: at the step's start each side feels the same force as against the partner
    /// (`2k` times half the overlap), its Jacobians pass the finite-difference check, a side that
    /// has moved by half the overlap feels none (against the partner it still would), and against
    /// a driven segment the free side takes all of it.
    #[test]
    fn a_midpoint_obstacle_starts_with_the_partner_force_and_each_side_takes_its_share_of_the_overlap() {
        let (partner, y, v) = crossing();
        let mid = crossing().0.midpoint(true);
        mid.refresh(&y, &v);
        let (mut fp, mut fm) = (vec![0.0; 18], vec![0.0; 18]);
        partner.add_force(&y, &v, 0.0, &mut fp);
        mid.add_force(&y, &v, 0.0, &mut fm);
        for (a, b) in fp.iter().zip(&fm) {
            assert!((a - b).abs() <= 1e-12 * a.abs().max(1e-6), "{fp:?}\n{fm:?}");
        }
        let rep = check_force(&mid, 18, &y, &v, 0.0, &JacobianCheckOptions::default());
        assert!(rep.pass, "{rep:#?}");
        // 2 mm apart at d = 4 mm; the lower segment moves down by half the 2-mm overlap
        let (c, y, _) = approaching(0.002, 0.0);
        let c = c.midpoint(true);
        let rest = vec![0.0; 12];
        c.refresh(&y, &rest);
        let mut moved = y.clone();
        moved[2] -= 0.001;
        moved[5] -= 0.001;
        let mut f = vec![0.0; 12];
        c.add_force(&moved, &rest, 0.0, &mut f);
        assert_eq!(f[2] + f[5], 0.0, "the lower side has taken its half: {f:?}");
        let (p, y, _) = approaching(0.002, 0.0);
        p.refresh(&y, &rest);
        let mut f = vec![0.0; 12];
        p.add_force(&moved, &rest, 0.0, &mut f);
        assert!((f[2] + f[5] + 10.0 * 0.001).abs() < 1e-12, "against the partner it still feels k·1 mm: {f:?}");
        // the lower segment driven (mobility 0): the upper one takes all of the overlap
        let (c, y, _) = approaching(0.002, 0.0);
        let c = c.midpoint(true).mobility(vec![0.0, 1.0]);
        c.refresh(&y, &rest);
        let mut up = y.clone();
        up[8] += 0.001;
        up[11] += 0.001;
        let mut f = vec![0.0; 12];
        c.add_force(&up, &rest, 0.0, &mut f);
        assert!((f[8] + f[11] - 10.0 * 0.001).abs() < 1e-12, "the free side still feels k·1 mm: {f:?}");
        assert!(f[..6].iter().all(|&x| x == 0.0), "the driven side gets no contact: {f:?}");
    }
}
