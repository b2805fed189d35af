//! Constraints the solvers enforce by filtering (Baraff & Witkin 1998 §5.1): a particle that
//! may slide on a plane or a line. A solver-level type: the models fill it, the filtered solvers
//! project with it, and neither knows the other.

use crate::error::{PbmError, Result};

/// A particle that may move only perpendicular to `normals` (one normal: on a plane; two: on
/// a line): its velocity has no component along them. Baraff & Witkin 1998 §5.1: the filter of
/// its 3×3 block is `S = I − Σ n·nᵀ` over the (orthonormal) normals.
#[derive(Debug, Clone, PartialEq)]
pub struct SlidingConstraint {
    /// Index of the particle's `x` dof.
    pub node: usize,
    /// One or two orthonormal directions the particle may not move along.
    pub normals: Vec<[f64; 3]>,
}

impl SlidingConstraint {
    /// `x ← S·x` on the particle's three entries.
    pub fn project(&self, x: &mut [f64]) {
        let i = self.node;
        for n in &self.normals {
            let d = n[0] * x[i] + n[1] * x[i + 1] + n[2] * x[i + 2];
            for r in 0..3 {
                x[i + r] -= d * n[r];
            }
        }
    }

    /// An error unless the node is in range and the normals are one or two orthonormal vectors.
    pub fn check(&self, ndof: usize) -> Result<()> {
        let bad = |value: String| PbmError::InvalidSetting {
            what: "sliding constraint",
            requirement: "a particle index below ndof − 2 and one or two orthonormal normals",
            value,
        };
        if self.node + 3 > ndof || self.normals.is_empty() || self.normals.len() > 2 {
            return Err(bad(format!("node {} with {} normals", self.node, self.normals.len())));
        }
        let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        for (k, a) in self.normals.iter().enumerate() {
            for (l, b) in self.normals.iter().enumerate() {
                let want = if k == l { 1.0 } else { 0.0 };
                if (dot(a, b) - want).abs() > 1e-12 {
                    return Err(bad(format!("normals {:?}", self.normals)));
                }
            }
        }
        Ok(())
    }
}
