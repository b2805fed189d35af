//! Impacts between guides: after each step, inelastic impulses stop segments of different guides
//! from passing through each other within the step (Bridson, Fedkiw & Anderson, *Robust Treatment
//! of Collisions, Contact and Friction for Cloth Animation*, SIGGRAPH 2002, §7.2; the edge–edge
//! test of Provot 1997).
//!
//! The penalty of [`crate::physics::hair::strand_contact`] acts only where wisps overlap at the step's
//! iterates, and a node moving faster than the contact distance per step (curls snapping at
//! h = 1/60 move ~3 cm) can jump over it. So, with every node moving on a straight line from the
//! step's start `x₀` to its end `x₁`, each pair of segments of different guides that meets at `t*`
//! ([`super::penetration::Sweep`]: swept boxes, then the edge–edge test) gets an impulse along the normal `n̂ = ê_a × ê_b` at `t*`, oriented
//! from `a` to `b` at the start: with the contact points `p(s)` on `a` and `q(u)` on `b`, weights
//! `w = (1 − s, s, 1 − u, u)`, inverse masses `m⁻¹` (zero on driven nodes) and the separation at
//! the end `g₁ = n̂·(q₁ − p₁)`, the end positions move by
//!
//! ```text
//! Δx_i = ∓ w_i·m_i⁻¹·J·n̂ ,   J = (g* − g₁) / Σ w_i²·m_i⁻¹ ,   g* = min(g₀, δ)
//! ```
//!
//! (`−` on `a`, `+` on `b`; `g₀` the separation at the start, `δ` a tenth of the contact distance),
//! and the end velocities by `Δx_i/h`: momentum is kept, the relative normal motion is what
//! is removed. Passes repeat until no pair crosses (at most [`MAX_PASSES`]; the counts say if any
//! were left).
//!
//! **The head** (if given): the hair–head penalty is linearised at the step's start in the
//! semi-implicit step, so a node outside the contact sphere there gets no stiffness and a fast
//! one can end the step deep inside the head. Such a node (`r = |x − c| < R`, the head itself,
//! not the contact sphere around it) is put back on the head's surface along its radius, and its
//! inward velocity relative to the moving scalp, `(ẋ − ω × (x − o))·n̂ < 0`, is removed.

use super::broad_phase::{at, closest_points, cross, dot, lerp, sub};
use super::head::Head;
use super::penetration::Sweep;
use std::sync::{Arc, Mutex};

/// Most passes of detection and impulses per step.
pub const MAX_PASSES: usize = 20;

/// What the filter did over a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct ImpactStats {
    /// Impulses applied (one per crossing pair per pass).
    pub impulses: usize,
    /// Steps that needed at least one impulse.
    pub steps_with_impacts: usize,
    /// Most passes one step took.
    pub max_passes: usize,
    /// Crossings still found after the last pass, summed over steps (0 when every step resolved).
    pub unresolved: usize,
    /// Nodes put back on the head's surface.
    pub head_projections: usize,
}

#[derive(Debug)]
struct Buffers {
    /// Positions at the step's start (set by [`ImpactFilter::begin`]).
    y0: Vec<f64>,
    /// The segments swept over the step, and the crossing pairs of one pass.
    sweep: Sweep,
    hits: Vec<(usize, usize, f64)>,
    stats: ImpactStats,
}

#[derive(Debug)]
struct Inner {
    /// Node `x` dofs of each segment, and the guide it belongs to.
    segments: Vec<[usize; 2]>,
    strand: Vec<usize>,
    /// Inverse mass of each node by its `x` dof (0 on driven nodes).
    inv_mass: Vec<f64>,
    /// `δ`: the separation an impulse restores at most (m).
    target: f64,
    /// The head sphere and the free nodes (`x` dofs) kept out of it.
    head: Option<(Head, Vec<usize>)>,
    buf: Mutex<Buffers>,
}

/// The post-step impulse filter of a head's guides (shared: the model's per-step hook applies it,
/// the scene reads its counts).
#[derive(Debug, Clone)]
pub struct ImpactFilter {
    inner: Arc<Inner>,
}

impl ImpactFilter {
    /// A filter over `segments` (node `x` dofs) of guides `strand`, nodes of inverse mass
    /// `inv_mass[x dof]`, restoring separations up to `target` (m), for states of `ndof` entries.
    pub fn new(
        segments: Vec<[usize; 2]>,
        strand: Vec<usize>,
        inv_mass: Vec<f64>,
        target: f64,
        ndof: usize,
    ) -> ImpactFilter {
        let n = segments.len();
        let buf = Buffers {
            y0: vec![0.0; ndof],
            sweep: Sweep::default(),
            hits: Vec::with_capacity(4 * n),
            stats: ImpactStats::default(),
        };
        ImpactFilter { inner: Arc::new(Inner { segments, strand, inv_mass, target, head: None, buf: Mutex::new(buf) }) }
    }

    /// Also keep `nodes` (`x` dofs) out of `head` (see the module docs).
    pub fn with_head(self, head: Head, nodes: Vec<usize>) -> ImpactFilter {
        let inner = Arc::try_unwrap(self.inner).expect("not shared yet");
        ImpactFilter { inner: Arc::new(Inner { head: Some((head, nodes)), ..inner }) }
    }

    /// Record the step's start positions.
    pub fn begin(&self, y: &[f64]) {
        let mut b = self.inner.buf.lock().expect("not poisoned");
        b.y0.copy_from_slice(y);
    }

    /// The counts so far.
    pub fn stats(&self) -> ImpactStats {
        self.inner.buf.lock().expect("not poisoned").stats
    }

    /// Keep the nodes out of the head and apply the impulses to the end state `(y, v)` at time `t`
    /// of a step of size `h`, pass after pass (see the module docs). Allocates nothing once the pair buffer
    /// and the sweep's buffers have grown to their largest pass.
    pub fn apply(&self, t: f64, h: f64, y: &mut [f64], v: &mut [f64]) {
        let me = &*self.inner;
        let mut guard = me.buf.lock().expect("not poisoned");
        let Buffers { y0, sweep, hits, stats } = &mut *guard;
        let mut passes = 0;
        let mut resolved = false;
        let mut any = false;
        while passes < MAX_PASSES {
            // off the head first, so that the last detection sees the final positions
            stats.head_projections += self.keep_out_of_head(t, y, v);
            hits.clear();
            sweep.for_each_meeting(&me.segments, &me.strand, y0, y, |i, j, t| hits.push((i, j, t)));
            if hits.is_empty() {
                resolved = true;
                break;
            }
            any = true;
            passes += 1;
            for &(i, j, t_meet) in hits.iter() {
                if self.impulse(i, j, t_meet, h, y0, y, v) {
                    stats.impulses += 1;
                }
            }
        }
        if any {
            stats.steps_with_impacts += 1;
        }
        stats.max_passes = stats.max_passes.max(passes);
        if !resolved {
            stats.unresolved += hits.len();
            stats.head_projections += self.keep_out_of_head(t, y, v);
        }
    }

    /// Put the nodes that are inside the head back on its surface, without their inward speed
    /// relative to the scalp (see the module docs); returns how many.
    fn keep_out_of_head(&self, t: f64, y: &mut [f64], v: &mut [f64]) -> usize {
        let Some((head, nodes)) = &self.inner.head else { return 0 };
        let (c, om, o) = (head.centre(t), head.omega(t), head.pivot());
        let mut moved = 0;
        for &i in nodes {
            let d = sub(at(y, i), c);
            let r = dot(d, d).sqrt();
            if r >= head.radius || r == 0.0 {
                continue;
            }
            let n = d.map(|x| x / r);
            let x = [0, 1, 2].map(|k| c[k] + head.radius * n[k]);
            let surface = cross(om, sub(x, o));
            let wn = dot(sub(at(v, i), surface), n);
            for k in 0..3 {
                y[i + k] = x[k];
                if wn < 0.0 {
                    v[i + k] -= wn * n[k];
                }
            }
            moved += 1;
        }
        moved
    }

    /// One impulse on the pair `(i, j)` (segments `a`, `b`) that met at `t` of the step, from its
    /// current end positions; false if both are driven or the pair no longer closes (see the
    /// module docs).
    #[allow(clippy::too_many_arguments)]
    fn impulse(&self, i: usize, j: usize, t: f64, h: f64, y0: &[f64], y: &mut [f64], v: &mut [f64]) -> bool {
        let me = &*self.inner;
        let (sa, sb) = (me.segments[i], me.segments[j]);
        let nodes = [sa[0], sa[1], sb[0], sb[1]];
        let p0 = nodes.map(|k| at(y0, k));
        let p1 = nodes.map(|k| at(y, k));
        let pt = [0, 1, 2, 3].map(|k| lerp(p0[k], p1[k], t));
        let (s, u, _) = closest_points(pt[0], pt[1], pt[2], pt[3]);
        let mut n = cross(sub(pt[1], pt[0]), sub(pt[3], pt[2]));
        let nn = dot(n, n).sqrt();
        if nn == 0.0 {
            return false;
        }
        n = n.map(|c| c / nn);
        let gap = |n: [f64; 3], p: &[[f64; 3]; 4]| dot(n, sub(lerp(p[2], p[3], u), lerp(p[0], p[1], s)));
        let mut g0 = gap(n, &p0);
        if g0 < 0.0 {
            n = n.map(|c| -c);
            g0 = -g0;
        }
        let g1 = gap(n, &p1);
        let target = g0.min(me.target);
        let w = [1.0 - s, s, 1.0 - u, u];
        let sign = [-1.0, -1.0, 1.0, 1.0];
        let inv = nodes.map(|k| me.inv_mass[k]);
        let wsum: f64 = (0..4).map(|k| w[k] * w[k] * inv[k]).sum();
        if wsum == 0.0 || g1 >= target {
            return false;
        }
        let jn = (target - g1) / wsum;
        for k in 0..4 {
            let dx = sign[k] * w[k] * inv[k] * jn;
            for r in 0..3 {
                y[nodes[k] + r] += dx * n[r];
                v[nodes[k] + r] += dx * n[r] / h;
            }
        }
        true
    }
}
