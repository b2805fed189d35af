//! The scalp: guide roots placed deterministically on the head sphere, and a triangulation of
//! them for interpolating render hairs.
//!
//! **Roots.** A Fibonacci sphere of `M` points, `zᵢ = 1 − (2i + 1)/M`, `φᵢ = i·π(3 − √5)`
//! (González, *Measurement of areas on a sphere using Fibonacci and latitude–longitude lattices*,
//! 2010), restricted to the scalp cap: `z ≥ 0.3 + 0.5·max(x, 0)` (top, back and sides down to
//! 73° from `+z`, the hairline rising towards the face at `+x`); `M` is the smallest count giving exactly the requested number of roots (or,
//! if a jump skips it, the first that many of the next count).
//!
//! **Triangulation.** The Delaunay triangulation of the roots on the sphere is the Delaunay
//! triangulation of their stereographic projection from the south pole (circles map to circles),
//! computed by Bowyer–Watson insertion; triangles with an edge longer than 2.5 times the mean
//! root spacing (those bridging the face) are dropped.

/// Unit direction of each scalp root (its point on the unit sphere), deterministic.
pub fn fibonacci_roots(count: usize) -> Vec<[f64; 3]> {
    let on_scalp = |u: [f64; 3]| u[2] >= 0.3 + 0.5 * u[0].max(0.0);
    let lattice = |m: usize| -> Vec<[f64; 3]> {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..m)
            .map(|i| {
                let z = 1.0 - (2 * i + 1) as f64 / m as f64;
                let r = (1.0 - z * z).max(0.0).sqrt();
                let phi = i as f64 * golden;
                [r * phi.cos(), r * phi.sin(), z]
            })
            .filter(|&u| on_scalp(u))
            .collect()
    };
    let mut m = count.max(1);
    loop {
        let pts = lattice(m);
        if pts.len() >= count {
            return pts.into_iter().take(count).collect();
        }
        m += 1;
    }
}

/// Circumcircle test: whether `p` is strictly inside the circumcircle of the counter-clockwise
/// triangle `a, b, c` (the in-circle determinant).
fn in_circle(a: [f64; 2], b: [f64; 2], c: [f64; 2], p: [f64; 2]) -> bool {
    let (ax, ay) = (a[0] - p[0], a[1] - p[1]);
    let (bx, by) = (b[0] - p[0], b[1] - p[1]);
    let (cx, cy) = (c[0] - p[0], c[1] - p[1]);
    let det = (ax * ax + ay * ay) * (bx * cy - cx * by) - (bx * bx + by * by) * (ax * cy - cx * ay)
        + (cx * cx + cy * cy) * (ax * by - bx * ay);
    det > 0.0
}

fn orient(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

/// Delaunay triangulation of planar points (Bowyer–Watson, `O(n²)`, for the ~10² roots), as
/// counter-clockwise index triples.
pub fn delaunay(points: &[[f64; 2]]) -> Vec<[usize; 3]> {
    let n = points.len();
    if n < 3 {
        return Vec::new();
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-12);
    let mid = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    let mut pts = points.to_vec();
    pts.push([mid[0] - 20.0 * span, mid[1] - 10.0 * span]);
    pts.push([mid[0] + 20.0 * span, mid[1] - 10.0 * span]);
    pts.push([mid[0], mid[1] + 20.0 * span]);
    let mut tris: Vec<[usize; 3]> = vec![[n, n + 1, n + 2]];
    for i in 0..n {
        let p = pts[i];
        let (bad, good): (Vec<[usize; 3]>, Vec<[usize; 3]>) =
            tris.iter().partition(|t| in_circle(pts[t[0]], pts[t[1]], pts[t[2]], p));
        // boundary of the cavity: edges of bad triangles not shared by another bad triangle
        let mut edges: Vec<[usize; 2]> = Vec::new();
        for t in &bad {
            for e in [[t[0], t[1]], [t[1], t[2]], [t[2], t[0]]] {
                if let Some(k) = edges.iter().position(|f| f[0] == e[1] && f[1] == e[0]) {
                    edges.swap_remove(k);
                } else {
                    edges.push(e);
                }
            }
        }
        tris = good;
        for e in edges {
            tris.push([e[0], e[1], i]);
        }
    }
    tris.retain(|t| t.iter().all(|&k| k < n) && orient(pts[t[0]], pts[t[1]], pts[t[2]]) > 0.0);
    tris.sort();
    tris
}

/// Triangles over the unit root directions `u` (stereographic Delaunay, long bridging
/// triangles dropped).
pub fn triangulate(u: &[[f64; 3]]) -> Vec<[usize; 3]> {
    let proj: Vec<[f64; 2]> = u.iter().map(|p| [p[0] / (1.0 + p[2]), p[1] / (1.0 + p[2])]).collect();
    let tris = delaunay(&proj);
    let dist = |a: usize, b: usize| {
        ((u[a][0] - u[b][0]).powi(2) + (u[a][1] - u[b][1]).powi(2) + (u[a][2] - u[b][2]).powi(2)).sqrt()
    };
    let edges: Vec<f64> = tris.iter().flat_map(|t| [dist(t[0], t[1]), dist(t[1], t[2]), dist(t[2], t[0])]).collect();
    if edges.is_empty() {
        return tris;
    }
    let mut sorted = edges.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    tris.into_iter().filter(|t| dist(t[0], t[1]).max(dist(t[1], t[2])).max(dist(t[2], t[0])) <= 2.5 * median).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_are_on_the_scalp_and_triangles_are_delaunay() {
        let u = fibonacci_roots(100);
        assert_eq!(u.len(), 100);
        assert!(u.iter().all(|p| ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0).abs() < 1e-12));
        assert!(u.iter().all(|p| !(p[0] > 0.35 && p[2] < 0.45)));
        let proj: Vec<[f64; 2]> = u.iter().map(|p| [p[0] / (1.0 + p[2]), p[1] / (1.0 + p[2])]).collect();
        let tris = delaunay(&proj);
        // Euler: a triangulation of n points with h on the hull has 2n − 2 − h triangles
        assert!(tris.len() > 150 && tris.len() < 2 * 100);
        for t in &tris {
            for (i, p) in proj.iter().enumerate() {
                if !t.contains(&i) {
                    assert!(!in_circle(proj[t[0]], proj[t[1]], proj[t[2]], *p), "point {i} in circle of {t:?}");
                }
            }
        }
        let kept = triangulate(&u);
        assert!(kept.len() > 140 && kept.len() <= tris.len());
    }
}
