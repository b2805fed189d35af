//! The Super-Helix mass matrix `M(q)_ab = ∫ρS (∂r/∂q_a)·(∂r/∂q_b) ds` (Bertails et al. 2006,
//! eq. 9): dense per strand, block-diagonal over independent strands, and configuration dependent.
//! The last evaluation is cached by the exact bits of `q`, so the implicit stage's repeated
//! `M(y_lin)·x` products (M frozen at the step's start state) cost one build per step.

use super::kinematics::{mass_matrix, Geometry, MassBuf};
use crate::mass::Mass;
use std::sync::Mutex;

struct Cache {
    buf: MassBuf,
    q: Vec<f64>,
    m: Vec<f64>,
    valid: bool,
}

/// Identical strands, strand `s` on the dofs `s·3N .. (s+1)·3N`.
pub struct SuperHelixMass {
    pub geom: Geometry,
    pub strands: usize,
    cache: Mutex<Vec<Cache>>,
}

impl SuperHelixMass {
    pub fn new(geom: Geometry, strands: usize) -> Self {
        let n = geom.ndof();
        let cache = (0..strands).map(|_| Cache { buf: MassBuf::new(&geom), q: vec![0.0; n], m: vec![0.0; n * n], valid: false }).collect();
        SuperHelixMass { geom, strands, cache: Mutex::new(cache) }
    }

    /// Run `visit(strand, M_strand)` with each strand's mass matrix at `y` (column-major).
    fn with_blocks(&self, y: &[f64], mut visit: impl FnMut(usize, &[f64])) {
        let n = self.geom.ndof();
        let mut guard = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        for (s, c) in guard.iter_mut().enumerate() {
            let q = &y[s * n..(s + 1) * n];
            if !c.valid || c.q.iter().zip(q).any(|(a, b)| a.to_bits() != b.to_bits()) {
                mass_matrix(&self.geom, q, &mut c.buf, &mut c.m);
                c.q.copy_from_slice(q);
                c.valid = true;
            }
            visit(s, &c.m);
        }
    }
}

impl Mass for SuperHelixMass {
    fn pattern(&self, out: &mut Vec<(usize, usize)>) {
        let n = self.geom.ndof();
        for s in 0..self.strands {
            for c in 0..n {
                for r in 0..n {
                    out.push((s * n + r, s * n + c));
                }
            }
        }
    }
    fn fill(&self, y: &[f64], values: &mut [f64]) {
        let nn = self.geom.ndof().pow(2);
        self.with_blocks(y, |s, m| values[s * nn..(s + 1) * nn].copy_from_slice(m));
    }
    fn apply(&self, y: &[f64], x: &[f64], out: &mut [f64]) {
        let n = self.geom.ndof();
        self.with_blocks(y, |s, m| {
            let (xs, os) = (&x[s * n..(s + 1) * n], &mut out[s * n..(s + 1) * n]);
            os.iter_mut().for_each(|o| *o = 0.0);
            for (c, &xc) in xs.iter().enumerate() {
                for (o, &mrc) in os.iter_mut().zip(&m[c * n..(c + 1) * n]) {
                    *o += mrc * xc;
                }
            }
        });
    }
    fn kinetic_energy(&self, y: &[f64], v: &[f64]) -> f64 {
        let n = self.geom.ndof();
        let mut t = 0.0;
        self.with_blocks(y, |s, m| {
            let vs = &v[s * n..(s + 1) * n];
            for (c, &vc) in vs.iter().enumerate() {
                t += 0.5 * vc * m[c * n..(c + 1) * n].iter().zip(vs).map(|(a, b)| a * b).sum::<f64>();
            }
        });
        t
    }
    fn lumped(&self) -> Option<&[f64]> {
        None
    }
    fn depends_on_state(&self) -> bool {
        true
    }
}
