//! How a model is drawn: its points in space at a state `y`, fixed anchor points, polylines and
//! triangles. Each model's `build` sets its own [`Drawing`] ([`crate::model::Model::drawing`]),
//! so the OBJ frames ([`crate::io::obj`]) and mesh checks ([`crate::time::adaptive`]) never guess a state
//! layout: a rod's twist angles or a Super-Helix's curvatures are never taken for positions.
//!
//! **Vertex numbering:** the anchors first (`0 … A−1`), then the points (`A … A+P−1`); polylines
//! and triangles index that list (0-based; the OBJ writer adds 1).

use crate::error::{PbmError, Result};

/// Computes `out.len()` points from a state `y` into `out` (must not allocate).
pub type PointsFn = Box<dyn Fn(&[f64], &mut [[f64; 3]]) + Send + Sync>;

/// Where a drawing's points come from.
pub enum Points {
    /// Point `k` is read from the state: `(y[d], y[d+1], y[d+2])` with `d = dofs[k]`.
    Dofs(Vec<usize>),
    /// `count` points computed from the state (e.g. a centreline from reduced coordinates).
    Computed { count: usize, fill: PointsFn },
}

/// A model's drawing (see the module docs for the vertex numbering).
pub struct Drawing {
    /// Fixed points (a pin, a spring's anchor), vertices `0 … A−1`.
    pub anchors: Vec<[f64; 3]>,
    /// The moving points, vertices `A …`.
    pub points: Points,
    /// Polylines (OBJ `l` elements) through vertices.
    pub polylines: Vec<Vec<usize>>,
    /// Triangles (OBJ `f` elements), consistently oriented.
    pub triangles: Vec<[usize; 3]>,
}

impl Drawing {
    /// A drawing of particles read from the state at `dofs` (first dof of each), no elements.
    pub fn particles(dofs: Vec<usize>) -> Drawing {
        Drawing { anchors: Vec::new(), points: Points::Dofs(dofs), polylines: Vec::new(), triangles: Vec::new() }
    }

    /// Number of moving points.
    pub fn point_count(&self) -> usize {
        match &self.points {
            Points::Dofs(d) => d.len(),
            Points::Computed { count, .. } => *count,
        }
    }

    /// Number of vertices (anchors and points).
    pub fn vertex_count(&self) -> usize {
        self.anchors.len() + self.point_count()
    }

    /// The points at state `y` into `out` (`out.len() == point_count()`); no allocation.
    pub fn points_into(&self, y: &[f64], out: &mut [[f64; 3]]) {
        match &self.points {
            Points::Dofs(dofs) => {
                for (o, &d) in out.iter_mut().zip(dofs) {
                    *o = [y[d], y[d + 1], y[d + 2]];
                }
            }
            Points::Computed { fill, .. } => fill(y, out),
        }
    }

    /// The state dof of vertex `v` when it is a point read from the state (`None` for anchors
    /// and computed points).
    pub fn vertex_dof(&self, v: usize) -> Option<usize> {
        match &self.points {
            Points::Dofs(dofs) => v.checked_sub(self.anchors.len()).and_then(|k| dofs.get(k).copied()),
            Points::Computed { .. } => None,
        }
    }

    /// The edges of the triangles as pairs of first dofs `(a, b)`, `a < b`, sorted, each once
    /// (only edges whose both ends are read from the state).
    pub fn triangle_edges(&self) -> Vec<(usize, usize)> {
        let mut e: Vec<(usize, usize)> = self
            .triangles
            .iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
            .filter_map(|(a, b)| Some((self.vertex_dof(a)?, self.vertex_dof(b)?)))
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect();
        e.sort_unstable();
        e.dedup();
        e
    }

    /// The triangles as first dofs of their corners (those read from the state), for renderers
    /// that take positions straight from `y`.
    pub fn triangle_dofs(&self) -> Vec<[usize; 3]> {
        self.triangles
            .iter()
            .filter_map(|t| Some([self.vertex_dof(t[0])?, self.vertex_dof(t[1])?, self.vertex_dof(t[2])?]))
            .collect()
    }

    /// An error unless every point's dofs lie within `ndof` and every element's vertex exists.
    pub fn check(&self, ndof: usize) -> Result<()> {
        let bad = |value: String| PbmError::InvalidSetting {
            what: "drawing",
            requirement: "points within the state and elements on existing vertices",
            value,
        };
        if let Points::Dofs(dofs) = &self.points {
            if let Some(d) = dofs.iter().find(|&&d| d + 3 > ndof) {
                return Err(bad(format!("point at dof {d} of {ndof}")));
            }
        }
        let nv = self.vertex_count();
        let used = self.polylines.iter().flatten().chain(self.triangles.iter().flatten());
        if let Some(v) = used.copied().find(|&v| v >= nv) {
            return Err(bad(format!("vertex {v} of {nv}")));
        }
        if let Some(p) = self.polylines.iter().find(|p| p.len() < 2) {
            return Err(bad(format!("a polyline of {} vertices", p.len())));
        }
        Ok(())
    }
}

impl std::fmt::Debug for Drawing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Drawing")
            .field("anchors", &self.anchors.len())
            .field("points", &self.point_count())
            .field("polylines", &self.polylines.len())
            .field("triangles", &self.triangles.len())
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_catalogue_drawing_fits_its_state() {
        for info in crate::physics::models::CATALOGUE {
            let m = crate::physics::models::build_small(info).unwrap();
            let d = m.drawing.as_ref().unwrap_or_else(|| panic!("{} has no drawing", info.name));
            d.check(m.ndof()).unwrap_or_else(|e| panic!("{}: {e}", info.name));
            let mut pts = vec![[f64::NAN; 3]; d.point_count()];
            d.points_into(&m.y0, &mut pts);
            assert!(pts.iter().flatten().all(|x| x.is_finite()), "{}", info.name);
        }
    }

    #[test]
    fn anchors_come_before_points_in_the_vertex_numbering() {
        let d = Drawing {
            anchors: vec![[0.0; 3]],
            points: Points::Dofs(vec![0, 3]),
            polylines: vec![vec![0, 1, 2]],
            triangles: vec![[0, 1, 2]],
        };
        assert_eq!(
            (d.vertex_dof(0), d.vertex_dof(1), d.vertex_dof(2), d.vertex_dof(3)),
            (None, Some(0), Some(3), None)
        );
        assert_eq!(d.triangle_edges(), vec![(0, 3)]);
        assert!(d.check(6).is_ok() && d.check(5).is_err());
    }
}
