//! Shared pieces of the Baraff–Witkin cloth forces: the rest-state data of one triangle and the
//! block layout of per-element Jacobians.
//!
//! For a triangle with nodes `x₀, x₁, x₂` and rest coordinates `(uₘ, vₘ)`, Baraff & Witkin 1998 §4.1:
//!
//! ```text
//! [w_u w_v] = [Δx₁ Δx₂]·[Δu₁ Δu₂; Δv₁ Δv₂]⁻¹   ⇒   w_u = Σₘ αₘ·xₘ ,  w_v = Σₘ βₘ·xₘ
//! ```
//! with constant coefficients `αₘ = ∂λₘ/∂u`, `βₘ = ∂λₘ/∂v` (gradients of the linear hat functions).

use crate::model::assembly::SystemPart;
use nalgebra::{Matrix3, Vector3};

/// How the damping force's `∂d/∂x` is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DampingJacobian {
    /// The exact derivative (not symmetric when the damping is on).
    Exact,
    /// Baraff & Witkin 1998 §5: keep only `−k_d·(∂²C/∂x²)·Ċ`, drop `−k_d·(∂C/∂x)·(∂Ċ/∂x)ᵀ`
    /// (symmetric, but not the derivative of the force: excluded from exact checks).
    BaraffWitkin,
}

/// One triangle of the rest mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClothTriangle {
    /// `x` dof index of each node (`y[i..i + 3]` is its position).
    pub nodes: [usize; 3],
    /// `w_u = Σ αₘ·xₘ`.
    pub alpha: [f64; 3],
    /// `w_v = Σ βₘ·xₘ`.
    pub beta: [f64; 3],
    /// Rest area (m²).
    pub area: f64,
}

impl ClothTriangle {
    /// The triangle of nodes (dof indices) `nodes` with rest coordinates `uv`; `None` if degenerate.
    pub fn new(nodes: [usize; 3], uv: [[f64; 2]; 3]) -> Option<ClothTriangle> {
        let (du1, dv1) = (uv[1][0] - uv[0][0], uv[1][1] - uv[0][1]);
        let (du2, dv2) = (uv[2][0] - uv[0][0], uv[2][1] - uv[0][1]);
        let det = du1 * dv2 - du2 * dv1;
        if det.abs() <= f64::MIN_POSITIVE {
            return None;
        }
        // [Δu₁ Δu₂; Δv₁ Δv₂]⁻¹ = [Δv₂ −Δu₂; −Δv₁ Δu₁]/det
        let (a1, a2) = (dv2 / det, -dv1 / det);
        let (b1, b2) = (-du2 / det, du1 / det);
        Some(ClothTriangle { nodes, alpha: [-a1 - a2, a1, a2], beta: [-b1 - b2, b1, b2], area: 0.5 * det.abs() })
    }

    /// `(w_u, w_v)` of the positions (or velocities) `y`.
    pub fn w(&self, y: &[f64]) -> (Vector3<f64>, Vector3<f64>) {
        let mut wu = Vector3::zeros();
        let mut wv = Vector3::zeros();
        for m in 0..3 {
            let x = node(y, self.nodes[m]);
            wu += self.alpha[m] * x;
            wv += self.beta[m] * x;
        }
        (wu, wv)
    }
}

/// The 3-vector of node `i` (its `x` dof index).
#[inline(always)]
pub fn node(y: &[f64], i: usize) -> Vector3<f64> {
    let p = &y[i..i + 3];
    Vector3::new(p[0], p[1], p[2])
}

/// Declare the dense `3k×3k` block pattern of an element with nodes `nodes` (dof indices) in
/// both Jacobians: node pairs `(p, q)` in order, each block column-major.
pub fn push_element_pattern(nodes: &[usize], dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
    for &p in nodes {
        for &q in nodes {
            for c in 0..3 {
                for r in 0..3 {
                    dfdy.push((p + r, q + c));
                    dfdv.push((p + r, q + c));
                }
            }
        }
    }
}

/// Where the elements' Jacobian blocks go, in the order of [`push_element_pattern`].
pub enum BlockSink<'s, 'p> {
    /// Nowhere (a force evaluation).
    None,
    /// The force's triplet values of `∂F/∂y` and `∂F/∂ẏ`.
    Triplets(&'s mut [f64], &'s mut [f64]),
    /// Straight into the implicit system (and the right-hand-side product when it asks for one):
    /// `Force::add_force_and_system`, no triplet values written or read back. With `symmetric`
    /// (the force's blocks satisfy `block(b, a) = block(a, b)ᵀ`) and a solver that reads only
    /// the lower triangle, only the blocks it reads are formed.
    System { part: &'s mut SystemPart<'p>, symmetric: bool },
}

impl BlockSink<'_, '_> {
    /// Whether the blocks are wanted at all.
    pub fn wants_blocks(&self) -> bool {
        !matches!(self, BlockSink::None)
    }

    /// Element number `e` (each element `K` nodes, dof indices `nodes`): its blocks
    /// `(∂Fₐ/∂x_b, ∂Fₐ/∂ẋ_b) = block(a, b)`.
    #[inline(always)]
    pub fn element<const K: usize>(
        &mut self,
        e: usize,
        nodes: &[usize; K],
        mut block: impl FnMut(usize, usize) -> (Matrix3<f64>, Matrix3<f64>),
    ) {
        match self {
            BlockSink::None => {}
            BlockSink::Triplets(dfdy, dfdv) => {
                let d = 9 * K * K;
                let (ky, kv) = (&mut dfdy[e * d..(e + 1) * d], &mut dfdv[e * d..(e + 1) * d]);
                for (i, (ky, kv)) in ky.chunks_exact_mut(9).zip(kv.chunks_exact_mut(9)).enumerate() {
                    // nalgebra stores column-major: the pattern's order within a block
                    let (my, mv) = block(i / K, i % K);
                    ky.copy_from_slice(my.as_slice());
                    kv.copy_from_slice(mv.as_slice());
                }
            }
            BlockSink::System { part, symmetric } => {
                let first = e * K * K;
                let x = part.product.as_ref().map(|p| -> ([Vector3<f64>; K], [Vector3<f64>; K]) {
                    (std::array::from_fn(|b| node(p.xy, nodes[b])), std::array::from_fn(|b| node(p.xv, nodes[b])))
                });
                let mut w = [Vector3::zeros(); K];
                let add = |part: &mut SystemPart<'_>, a: usize, b: usize, my: &Matrix3<f64>, mv: &Matrix3<f64>| {
                    part.add_block_yv(
                        first + a * K + b,
                        my.as_slice().try_into().expect("3×3"),
                        mv.as_slice().try_into().expect("3×3"),
                    );
                };
                if *symmetric && part.lower_only {
                    // each node pair once: the block the solver reads (row node ≥ column node),
                    // its transpose for the other half of the product
                    for a in 0..K {
                        for b in 0..=a {
                            let (r, c) = if nodes[a] >= nodes[b] { (a, b) } else { (b, a) };
                            let (my, mv) = block(r, c);
                            if let Some((xy, xv)) = &x {
                                w[r] += my * xy[c] + mv * xv[c];
                                if r != c {
                                    w[c] += my.tr_mul(&xy[r]) + mv.tr_mul(&xv[r]);
                                }
                            }
                            add(part, r, c, &my, &mv);
                        }
                    }
                } else {
                    for (a, wa) in w.iter_mut().enumerate() {
                        for b in 0..K {
                            let (my, mv) = block(a, b);
                            if let Some((xy, xv)) = &x {
                                *wa += my * xy[b] + mv * xv[b];
                            }
                            add(part, a, b, &my, &mv);
                        }
                    }
                }
                if let Some(prod) = part.product.as_mut() {
                    add_node_vectors(prod, nodes, &w);
                }
            }
        }
    }
}

/// `cy·y + cv·v`, a term with a zero coefficient left out (so a non-finite Jacobian whose
/// scale is zero leaves no trace, as in the assembly).
#[inline(always)]
pub fn mix(cy: f64, y: f64, cv: f64, v: f64) -> f64 {
    (if cy == 0.0 { 0.0 } else { cy * y }) + (if cv == 0.0 { 0.0 } else { cv * v })
}

/// [`mix`] of two 3×3 matrices.
#[inline(always)]
pub fn mix3(cy: f64, y: &Matrix3<f64>, cv: f64, v: &Matrix3<f64>) -> Matrix3<f64> {
    match (cy == 0.0, cv == 0.0) {
        (true, true) => Matrix3::zeros(),
        (false, true) => cy * y,
        (true, false) => cv * v,
        (false, false) => cy * y + cv * v,
    }
}

impl BlockSink<'_, '_> {
    /// [`element`](Self::element) for an element whose blocks are cheap to form in any
    /// combination (the Baraff–Witkin forces: rank-one and scaled-identity blocks), with its
    /// part of the right-hand-side product left to [`product`](Self::product):
    ///
    /// - `prepare(cy, cv)` returns what the blocks of `cy·∂F/∂x + cv·∂F/∂ẋ` need (formed once
    ///   per element and combination);
    /// - `block(&prepared, a, b)` is block `(a, b)` of that combination, `None` if it is zero.
    ///
    /// Into the system, each block is formed once, already scaled (`cy = −γ`, `cv = −β`); the
    /// triplet values are the two combinations `(1, 0)` and `(0, 1)`.
    #[inline(always)]
    pub fn element_mixed<const K: usize, P>(
        &mut self,
        e: usize,
        nodes: &[usize; K],
        prepare: impl Fn(f64, f64) -> P,
        block: impl Fn(&P, usize, usize) -> Option<Matrix3<f64>>,
    ) {
        let as9 = |m: &Matrix3<f64>| -> [f64; 9] { m.as_slice().try_into().expect("3×3") };
        match self {
            BlockSink::None => {}
            BlockSink::Triplets(..) => {
                let (py, pv) = (prepare(1.0, 0.0), prepare(0.0, 1.0));
                self.element::<K>(e, nodes, |a, b| {
                    (block(&py, a, b).unwrap_or_else(Matrix3::zeros), block(&pv, a, b).unwrap_or_else(Matrix3::zeros))
                });
            }
            BlockSink::System { part, symmetric } => {
                let first = e * K * K;
                let (sy, sv, same) = part.scales();
                let lower = *symmetric && part.lower_only;
                // each block once: the lower one when the solver reads only those
                let (py, pv) =
                    if same { (prepare(sy, sv), None) } else { (prepare(1.0, 0.0), Some(prepare(0.0, 1.0))) };
                for a in 0..K {
                    for b in 0..if lower { a + 1 } else { K } {
                        let (r, c) = if lower && nodes[a] < nodes[b] { (b, a) } else { (a, b) };
                        let k = first + r * K + c;
                        match &pv {
                            None => block(&py, r, c).inspect(|m| part.add_block_scaled(k, &as9(m))),
                            Some(pv) => {
                                block(&py, r, c).inspect(|m| part.add_block_y(k, &as9(m), 1.0));
                                block(pv, r, c).inspect(|m| part.add_block_v(k, &as9(m), 1.0))
                            }
                        };
                    }
                }
            }
        }
    }

    /// The right-hand-side product's part of the nodes `nodes` (dof indices), when the system
    /// sink asks for one: `out[a] += s·w[a]` with `w = product(xy, xv)` from the node vectors,
    /// `product(xy, xv)[a] = Σ_b ∂Fₐ/∂x_b·xy[b] + ∂Fₐ/∂ẋ_b·xv[b]` in closed form (see
    /// [`element_mixed`](Self::element_mixed)).
    #[inline(always)]
    pub fn product<const K: usize>(
        &mut self,
        nodes: &[usize; K],
        product: impl FnOnce(&[Vector3<f64>; K], &[Vector3<f64>; K]) -> [Vector3<f64>; K],
    ) {
        let BlockSink::System { part, .. } = self else { return };
        let Some(prod) = part.product.as_mut() else { return };
        let xy = std::array::from_fn(|b| node(prod.xy, nodes[b]));
        let xv = std::array::from_fn(|b| node(prod.xv, nodes[b]));
        add_node_vectors(prod, nodes, &product(&xy, &xv));
    }
}

/// `Σ_b c_b·x_b`: a triangle's node vectors weighted by its coefficients (`α` or `β`), the
/// product closures' counterpart of [`ClothTriangle::w`].
#[inline(always)]
pub fn combine(c: &[f64; 3], x: &[Vector3<f64>; 3]) -> Vector3<f64> {
    c[0] * x[0] + c[1] * x[1] + c[2] * x[2]
}

/// `out[nodes[a]] += s·w[a]` (3-vectors) into the product's output.
#[inline(always)]
fn add_node_vectors(prod: &mut crate::model::assembly::Product<'_>, nodes: &[usize], w: &[Vector3<f64>]) {
    for (wa, &p) in w.iter().zip(nodes) {
        let o = &mut prod.out[p..p + 3];
        o[0] += prod.s * wa.x;
        o[1] += prod.s * wa.y;
        o[2] += prod.s * wa.z;
    }
}

/// Add `s·(Ky·xy + Kv·xv)` into `out` for elements of `K` nodes whose Jacobian values
/// (`ky`, `kv`) were written by `write_blocks` in element order (`nodes` of each element):
/// the product read block by block instead of entry by entry through the triplet pattern.
pub fn add_element_products<const K: usize>(
    elements: impl Iterator<Item = [usize; K]>,
    ky: &[f64],
    kv: &[f64],
    s: f64,
    xy: &[f64],
    xv: &[f64],
    out: &mut [f64],
) {
    let d = 9 * K * K;
    for ((nodes, ky), kv) in elements.zip(ky.chunks_exact(d)).zip(kv.chunks_exact(d)) {
        let (py, pv): ([Vector3<f64>; K], [Vector3<f64>; K]) =
            (std::array::from_fn(|b| node(xy, nodes[b])), std::array::from_fn(|b| node(xv, nodes[b])));
        for (a, &p) in nodes.iter().enumerate() {
            let mut w = Vector3::zeros();
            for b in 0..K {
                let i = 9 * (a * K + b);
                w += Matrix3::from_column_slice(&ky[i..i + 9]) * py[b]
                    + Matrix3::from_column_slice(&kv[i..i + 9]) * pv[b];
            }
            let o = &mut out[p..p + 3];
            o[0] += s * w.x;
            o[1] += s * w.y;
            o[2] += s * w.z;
        }
    }
}

/// Add `c[m]·f` into the global vector at node `m` of an element (dof indices `nodes`).
#[inline(always)]
pub fn scatter_scaled(nodes: &[usize], c: &[f64], f: &Vector3<f64>, out: &mut [f64]) {
    for (&p, &cm) in nodes.iter().zip(c) {
        let o = &mut out[p..p + 3];
        o[0] += cm * f.x;
        o[1] += cm * f.y;
        o[2] += cm * f.z;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficients_reproduce_an_affine_map() {
        // x = A·(u, v) + t for a 3×2 matrix A: w_u, w_v are A's columns.
        let uv = [[0.1, 0.2], [0.5, 0.25], [0.2, 0.7]];
        let t = ClothTriangle::new([0, 3, 6], uv).unwrap();
        let a = [[1.1, -0.3], [0.2, 0.9], [0.4, 0.5]];
        let mut y = vec![0.0; 9];
        for m in 0..3 {
            for r in 0..3 {
                y[3 * m + r] = a[r][0] * uv[m][0] + a[r][1] * uv[m][1] + 0.3 * r as f64;
            }
        }
        let (wu, wv) = t.w(&y);
        for r in 0..3 {
            assert!((wu[r] - a[r][0]).abs() < 1e-12 && (wv[r] - a[r][1]).abs() < 1e-12);
        }
        let area = 0.5 * ((0.4 * 0.5) - (0.1 * 0.05));
        assert!((t.area - area).abs() < 1e-14);
    }
}
