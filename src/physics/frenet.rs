//! The discrete Frenet frame of a polyline centreline, per interior node.
//!
//! At node `i` with `a = xᵢ − xᵢ₋₁`, `b = xᵢ₊₁ − xᵢ`: the circle through the three nodes gives
//! `κᵢ = 2|a×b|/(|a|·|b|·|a+b|)` (Menger curvature), binormal `Bᵢ = a×b/|a×b|`, normal `Nᵢ`
//! from `xᵢ` towards the circle's centre, tangent `Tᵢ = Nᵢ×Bᵢ`. Torsion from
//! `B′ = −τ·N`: `τᵢ = ∠(Bᵢ₋₁ → Bᵢ₊₁ about Tᵢ)/(sᵢ₊₁ − sᵢ₋₁)` (one-sided at the first and last
//! interior nodes). For smooth curves sampled at spacing `h` all are `O(h²)` accurate (uniform
//! sampling). Source: the Frenet–Serret formulas; Menger curvature of three points.

use nalgebra::Vector3;

/// The Frenet frame at one node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrenetFrame {
    /// Index of the node in the polyline.
    pub node: usize,
    pub tangent: Vector3<f64>,
    pub normal: Vector3<f64>,
    pub binormal: Vector3<f64>,
    /// `κ` (1/m); 0 where the polyline is straight.
    pub curvature: f64,
    /// `1/κ` (m); infinite where straight.
    pub radius: f64,
    /// `τ` (1/m); 0 where the binormal is undefined.
    pub torsion: f64,
}

/// Frenet frames at the interior nodes `1..n−1` of the polyline `points` (empty for fewer than 3
/// points). Where three nodes are collinear, normal and binormal are zero vectors and `κ = 0`.
pub fn frenet_frames(points: &[[f64; 3]]) -> Vec<FrenetFrame> {
    let n = points.len();
    if n < 3 {
        return Vec::new();
    }
    let p: Vec<Vector3<f64>> = points.iter().map(|&q| Vector3::from(q)).collect();
    // Arc length at the nodes, along the polyline.
    let mut s = vec![0.0; n];
    for i in 1..n {
        s[i] = s[i - 1] + (p[i] - p[i - 1]).norm();
    }
    let mut frames: Vec<FrenetFrame> = (1..n - 1)
        .map(|i| {
            let (a, b) = (p[i] - p[i - 1], p[i + 1] - p[i]);
            let ab = a.cross(&b);
            let chord = a + b;
            let (la, lb, lc, lx) = (a.norm(), b.norm(), chord.norm(), ab.norm());
            let kappa = 2.0 * lx / (la * lb * lc);
            if lx <= 1e-14 * la * lb {
                return FrenetFrame {
                    node: i,
                    tangent: chord / lc,
                    normal: Vector3::zeros(),
                    binormal: Vector3::zeros(),
                    curvature: 0.0,
                    radius: f64::INFINITY,
                    torsion: 0.0,
                };
            }
            let bin = ab / lx;
            let centre = p[i] + circle_centre_offset(a, b);
            let normal = (centre - p[i]).normalize();
            let tangent = normal.cross(&bin);
            FrenetFrame { node: i, tangent, normal, binormal: bin, curvature: kappa, radius: 1.0 / kappa, torsion: 0.0 }
        })
        .collect();
    let m = frames.len();
    for k in 0..m {
        let (lo, hi) = (k.saturating_sub(1), (k + 1).min(m - 1));
        if lo == hi {
            continue;
        }
        let (b0, b1, t) = (frames[lo].binormal, frames[hi].binormal, frames[k].tangent);
        if b0.norm() == 0.0 || b1.norm() == 0.0 {
            continue;
        }
        let angle = b0.cross(&b1).dot(&t).atan2(b0.dot(&b1));
        frames[k].torsion = angle / (s[frames[hi].node] - s[frames[lo].node]);
    }
    frames
}

/// The centre of the circle through `−a, 0, b` (points relative to the middle node).
fn circle_centre_offset(a: Vector3<f64>, b: Vector3<f64>) -> Vector3<f64> {
    // Circumcentre of the triangle (0, u, w) with u = −a, w = b:
    // c = ((|u|²w − |w|²u)×(u×w)) / (2|u×w|²).
    let (u, w) = (-a, b);
    let uxw = u.cross(&w);
    (u.norm_squared() * w - w.norm_squared() * u).cross(&uxw) / (2.0 * uxw.norm_squared())
}
