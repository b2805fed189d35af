//! Bending on each pair of adjacent triangles from the dihedral angle, with condition-based damping.
//!
//! Hinge with edge `x₁ → x₂` and opposite nodes `x₀` (triangle `x₁x₂x₀`) and `x₃` (triangle
//! `x₂x₁x₃`, same orientation): `e = x₂ − x₁`, `N₀ = e × (x₀ − x₁)`, `N₁ = (x₃ − x₁) × e`,
//!
//! ```text
//! θ = atan2((N₀ × N₁)·e/|e|, N₀·N₁)        (sin θ = (n₀ × n₁)·ê, cos θ = n₀·n₁; 0 when flat)
//! U = ½·k_b·w·θ² ,   w = 3·|ē|²/(Ā₀ + Ā₁)  (rest edge length and areas: discrete shells,
//!                                            Grinspun et al. 2003; k_b in N·m)
//! F = −w·(k_b·θ + k_d·θ̇)·∇θ ,   θ̇ = ∇θ·ẋ
//! ∂F/∂x = −w·[k_b·∇θ∇θᵀ + (k_b·θ + k_d·θ̇)·∇²θ + k_d·∇θ·(∇²θ·ẋ)ᵀ] ,   ∂F/∂ẋ = −w·k_d·∇θ∇θᵀ
//! ```
//! `∇θ` and `∇²θ` (12 × 12, symmetric) are exact: the chain rule through `θ(N₀, N₁, e)` and the
//! bilinear `N₀`, `N₁` (see [`dihedral_angle`]). [`DampingJacobian::BaraffWitkin`] drops the
//! non-symmetric last term of `∂F/∂x`. The rest angle is 0 (a flat rest shape).
//!
//! [`BendJacobian`] chooses the stiffness: exact; Gauss–Newton `−w·k_b·∇θ∇θᵀ` (positive
//! semi-definite: both `∇²θ` terms dropped, so `∇²θ` is not formed); or majorized, the
//! Gauss–Newton term plus `w·k_b·(g₀ − g₃)(g₀ − g₃)ᵀ` (`gₘ` the node blocks of `∇θ`), which
//! cancels the coupling of the two opposite nodes `x₀, x₃`:
//!
//! ```text
//! ∇θ∇θᵀ + (g₀ − g₃)(g₀ − g₃)ᵀ  =  ∇θ∇θᵀ with blocks (0,3), (3,0) → 0 and (0,0), (3,3) doubled  ≽  ∇θ∇θᵀ
//! ```
//!
//! so the implicit matrix keeps the triangles' one-ring pattern (each hinge as two triangles
//! `x₀x₁x₂`, `x₃x₁x₂`) and dominates the Gauss–Newton bend stiffness (and likewise its damping
//! `−w·k_d·∇θ∇θᵀ`): nested dissection then needs separators one node thick instead of two.

use super::cloth_triangle::{mix, node, push_element_pattern, BlockSink, DampingJacobian};
use crate::model::force::{Exactness, Force, Inexact, JacobianExactness};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// One hinge: dof indices of `[x₀, x₁, x₂, x₃]` (`x₁x₂` the shared edge) and its weight `w` (m⁰).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClothHinge {
    pub nodes: [usize; 4],
    pub weight: f64,
}

/// Dihedral-angle bending of a set of hinges.
#[derive(Debug, Clone, PartialEq)]
pub struct BwBend {
    pub hinges: Vec<ClothHinge>,
    /// Bending stiffness `k_b` (N·m).
    pub k: f64,
    /// Damping `k_d` (N·m·s).
    pub kd: f64,
    pub damping_jacobian: DampingJacobian,
    pub jacobian: BendJacobian,
}

/// The bend stiffness in the Jacobian (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BendJacobian {
    /// `−w·[k_b·∇θ∇θᵀ + (k_b·θ + k_d·θ̇)·∇²θ (+ k_d·∇θ·(∇²θ·ẋ)ᵀ with the exact damping Jacobian)]`.
    Exact,
    /// `−w·k_b·∇θ∇θᵀ` (damping `−w·k_d·∇θ∇θᵀ`).
    GaussNewton,
    /// `−w·k_b·[∇θ∇θᵀ + (g₀ − g₃)(g₀ − g₃)ᵀ]` (damping likewise): one-ring pattern.
    Majorized,
}

type M12 = SMatrix<f64, 12, 12>;
type V12 = SVector<f64, 12>;
/// A 9×9 matrix as 3×3 blocks.
type Blocks3 = [[Matrix3<f64>; 3]; 3];

fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

fn set_block<const R: usize, const C: usize>(m: &mut SMatrix<f64, R, C>, a: usize, b: usize, x: &Matrix3<f64>) {
    m.fixed_view_mut::<3, 3>(3 * a, 3 * b).copy_from(x);
}

/// The dihedral angle `θ` of `x = [x₀, x₁, x₂, x₃]`, its gradient and Hessian (in that node
/// order), or `None` for a degenerate hinge (a zero-area triangle or zero-length edge).
///
/// With `z = (N₀, N₁, e)`, `S = (N₀ × N₁)·e/|e|`, `C = N₀·N₁`, `R = S² + C²`:
/// `∇_zθ = (C∇S − S∇C)/R`,
/// `∇²_zθ = (∇S∇Cᵀ − ∇C∇Sᵀ + C∇²S − S∇²C)/R − ∇_zθ·(2S∇S + 2C∇C)ᵀ/R`, then the chain rule to
/// `q = (e, a = x₀ − x₁, b = x₃ − x₁)` (`∇²_qθ = Jᵀ∇²_zθJ + Σ ∂θ/∂N·∇²N`, `N` bilinear) and the
/// linear map to `x` (`x₀ ↦ a`, `x₂ ↦ e`, `x₃ ↦ b`, `x₁ ↦ −(e + a + b)`). The products with
/// the block-sparse `J` (skew and identity blocks) and the ±1 map are formed block by block.
pub fn dihedral_angle(x: &[Vector3<f64>; 4]) -> Option<(f64, V12, M12)> {
    let mut h = HingeHessian::default();
    dihedral(x, Some(&mut h)).map(|(theta, g)| {
        let mut m = M12::zeros();
        for i in 0..4 {
            for j in 0..4 {
                set_block(&mut m, i, j, &h.block(i, j));
            }
        }
        (theta, stack(&g), m)
    })
}

/// `θ` and `∇θ` only (what the force needs), as in [`dihedral_angle`].
pub fn dihedral_angle_gradient(x: &[Vector3<f64>; 4]) -> Option<(f64, V12)> {
    dihedral(x, None).map(|(theta, g)| (theta, stack(&g)))
}

/// `∇²θ` in `q = (e, a, b)` (`q`), its block column for `x₁ ↦ −(e + a + b)` (`col`) and the
/// `(x₁, x₁)` block (`corner`): the 12×12 Hessian in `x` without forming it.
#[derive(Default)]
struct HingeHessian {
    q: Blocks3,
    col: [Matrix3<f64>; 3],
    corner: Matrix3<f64>,
}

impl HingeHessian {
    /// The `(xᵢ, xⱼ)` block of `∇²θ`.
    #[inline(always)]
    fn block(&self, i: usize, j: usize) -> Matrix3<f64> {
        const Q: [usize; 4] = [1, 3, 0, 2]; // x₀ → a, x₁ → −Σ, x₂ → e, x₃ → b
        match (Q[i], Q[j]) {
            (3, 3) => self.corner,
            (3, q) => self.col[q].transpose(),
            (p, 3) => self.col[p],
            (p, q) => self.q[p][q],
        }
    }
}

fn stack(g: &[Vector3<f64>; 4]) -> V12 {
    V12::from_fn(|i, _| g[i / 3][i % 3])
}

#[inline(always)]
fn dihedral(x: &[Vector3<f64>; 4], hessian: Option<&mut HingeHessian>) -> Option<(f64, [Vector3<f64>; 4])> {
    let e = x[2] - x[1];
    let a = x[0] - x[1];
    let b = x[3] - x[1];
    let n0 = e.cross(&a);
    let n1 = b.cross(&e);
    let l = e.norm();
    let t = n0.cross(&n1).dot(&e);
    let c = n0.dot(&n1);
    let s = t / l;
    let r = s * s + c * c; // = |N₀|²·|N₁|²
    let regular = l > 0.0 && r > f64::MIN_POSITIVE && n0.norm_squared() * n1.norm_squared() > 1e-300;
    if !regular {
        return None; // also for NaN input
    }
    let theta = s.atan2(c);
    let eh = e / l;
    // derivatives in z = (N₀, N₁, e), as three 3-blocks each: ∇C, ∇T (T = (N₀ × N₁)·e), ∇|e|
    let z3 = Vector3::zeros();
    let dc = [n1, n0, z3];
    let dt = [n1.cross(&e), e.cross(&n0), n0.cross(&n1)];
    let dl = [z3, z3, eh];
    let ds: [Vector3<f64>; 3] = std::array::from_fn(|i| dt[i] / l - (t / (l * l)) * dl[i]);
    let gz: [Vector3<f64>; 3] = std::array::from_fn(|i| (c * ds[i] - s * dc[i]) / r);
    let [lam, mu, ge] = gz;
    // ∇_qθ = Jᵀ∇_zθ with ∂N₀/∂e = −[a]×, ∂N₀/∂a = [e]×, ∂N₁/∂e = [b]×, ∂N₁/∂b = −[e]×
    let gq_e = a.cross(&lam) - b.cross(&mu) + ge;
    let gq_a = -e.cross(&lam);
    let gq_b = e.cross(&mu);
    let g = [gq_a, -(gq_e + gq_a + gq_b), gq_e, gq_b];
    let Some(out) = hessian else {
        return Some((theta, g));
    };
    // ∇²T: (N₀,N₁) −[e]×, (N₁,N₀) [e]×, (N₀,e) [N₁]×, (e,N₀) −[N₁]×, (N₁,e) −[N₀]×, (e,N₁) [N₀]×
    // ∇²C: (N₀,N₁) = (N₁,N₀) = I;  ∇²|e|: (e,e) = (I − êêᵀ)/|e|
    let (sk_e, sk_n0, sk_n1) = (skew(&e), skew(&n0), skew(&n1));
    let ht = |i: usize, j: usize| match (i, j) {
        (0, 1) => -sk_e,
        (1, 0) => sk_e,
        (0, 2) => sk_n1,
        (2, 0) => -sk_n1,
        (1, 2) => -sk_n0,
        (2, 1) => sk_n0,
        _ => Matrix3::zeros(),
    };
    let hl = (Matrix3::identity() - eh * eh.transpose()) / l;
    // ∇²S = ∇²T/|e| − (∇T∇|e|ᵀ + ∇|e|∇Tᵀ)/|e|² + 2T/|e|³·∇|e|∇|e|ᵀ − T/|e|²·∇²|e|
    // ∇²_zθ = (∇S∇Cᵀ − ∇C∇Sᵀ + C∇²S − S∇²C)/R − ∇_zθ·(2S∇S + 2C∇C)ᵀ/R
    let (il2, cr, sr) = (1.0 / (l * l), c / r, s / r);
    let pc: [Vector3<f64>; 3] = std::array::from_fn(|j| dc[j] / r);
    let ps: [Vector3<f64>; 3] = std::array::from_fn(|j| ds[j] / r);
    let pg: [Vector3<f64>; 3] = std::array::from_fn(|j| (2.0 * s * ds[j] + 2.0 * c * dc[j]) / r);
    let hz = |i: usize, j: usize| {
        let mut m = ds[i] * pc[j].transpose() - dc[i] * ps[j].transpose() - gz[i] * pg[j].transpose();
        let mut hs = ht(i, j) / l;
        if j == 2 {
            hs -= dt[i] * (il2 * eh).transpose();
        }
        if i == 2 {
            hs -= eh * (il2 * dt[j]).transpose();
        }
        if i == 2 && j == 2 {
            hs += (2.0 * t * il2 / l) * eh * eh.transpose() - (t * il2) * hl;
        }
        m += cr * hs;
        if (i, j) == (0, 1) || (i, j) == (1, 0) {
            m[(0, 0)] -= sr;
            m[(1, 1)] -= sr;
            m[(2, 2)] -= sr;
        }
        m
    };
    // W = ∇²_zθ·J (rows z, columns q = e, a, b), then hq = Jᵀ·W, block by block
    let (sa, sb, se) = (skew(&a), skew(&b), skew(&e));
    // (plain loops into place: building these arrays with `from_fn` copied them through memcpy)
    let mut w: Blocks3 = [[Matrix3::zeros(); 3]; 3];
    for (i, wi) in w.iter_mut().enumerate() {
        let (z0, z1, z2) = (hz(i, 0), hz(i, 1), hz(i, 2));
        *wi = [z1 * sb - z0 * sa + z2, z0 * se, -(z1 * se)];
    }
    // hq = Jᵀ·W: block (i, j) from the column blocks w[·][j]
    let hq = &mut out.q;
    for j in 0..3 {
        hq[0][j] = sa * w[0][j] - sb * w[1][j] + w[2][j];
        hq[1][j] = -(se * w[0][j]);
        hq[2][j] = se * w[1][j];
    }
    // λ·(e × a) = e·(a × λ): ∂²/∂e∂a = −[λ]×;  μ·(b × e) = e·(μ × b): ∂²/∂e∂b = [μ]×
    let (sl, sm) = (skew(&lam), skew(&mu));
    hq[0][1] -= sl;
    hq[1][0] += sl;
    hq[0][2] += sm;
    hq[2][0] -= sm;
    // exact symmetry (equal in exact arithmetic; removes round-off asymmetry)
    for i in 0..3 {
        hq[i][i] = 0.5 * (hq[i][i] + hq[i][i].transpose());
        for j in 0..i {
            let m = 0.5 * (hq[i][j] + hq[j][i].transpose());
            hq[i][j] = m;
            hq[j][i] = m.transpose();
        }
    }
    // to x: index 3 stands for x₁ ↦ −(e + a + b); these sums transpose exactly
    for p in 0..3 {
        out.col[p] = -(hq[p][0] + hq[p][1] + hq[p][2]);
    }
    let corner = -(out.col[0] + out.col[1] + out.col[2]);
    out.corner = 0.5 * (corner + corner.transpose());
    Some((theta, g))
}

/// A hinge `[x₀, x₁, x₂, x₃]` as its two triangles `[x₀, x₁, x₂]`, `[x₃, x₁, x₂]` (the majorized
/// Jacobian's elements).
fn split(nodes: &[usize; 4]) -> [[usize; 3]; 2] {
    [[nodes[0], nodes[1], nodes[2]], [nodes[3], nodes[1], nodes[2]]]
}

impl BwBend {
    fn positions(h: &ClothHinge, y: &[f64]) -> [Vector3<f64>; 4] {
        std::array::from_fn(|m| node(y, h.nodes[m]))
    }

    /// `(flat, moving)` of a hinge: `k_b·θ + k_d·θ̇ = 0` (within `1e-9·k_b`: the dropped
    /// `∇²θ` term is then far below any check's tolerance), and some node velocity nonzero;
    /// `None` for a degenerate hinge.
    fn hinge_state(&self, h: &ClothHinge, y: &[f64], v: &[f64]) -> Option<(bool, bool)> {
        let (theta, g) = dihedral_angle_gradient(&Self::positions(h, y))?;
        let vel = Self::positions(h, v);
        let rate: f64 = (0..4).map(|m| g.fixed_rows::<3>(3 * m).dot(&vel[m])).sum();
        let flat = (self.k * theta + self.kd * rate).abs() <= 1e-9 * self.k;
        Some((flat, self.kd != 0.0 && vel.iter().any(|x| x.norm() > 0.0)))
    }

    /// Force (if `f` is given) and Jacobian blocks (into `sink`) of every hinge, one pass.
    fn eval(&self, y: &[f64], v: &[f64], mut f: Option<&mut [f64]>, mut sink: BlockSink<'_, '_>) {
        let want_jac = sink.wants_blocks();
        let want_hess = want_jac && self.jacobian == BendJacobian::Exact;
        let exact = self.damping_jacobian == DampingJacobian::Exact && self.jacobian == BendJacobian::Exact;
        let mut hess = HingeHessian::default();
        for (e, h) in self.hinges.iter().enumerate() {
            let Some((theta, g)) = dihedral(&Self::positions(h, y), if want_hess { Some(&mut hess) } else { None })
            else {
                // a degenerate hinge (a triangle of zero area): no force, zero blocks
                if self.jacobian == BendJacobian::Majorized {
                    for (k, tri) in split(&h.nodes).iter().enumerate() {
                        sink.element::<3>(2 * e + k, tri, |_, _| (Matrix3::zeros(), Matrix3::zeros()));
                    }
                } else {
                    sink.element::<4>(e, &h.nodes, |_, _| (Matrix3::zeros(), Matrix3::zeros()));
                }
                continue;
            };
            let vel = Self::positions(h, v);
            let rate: f64 = g.iter().zip(&vel).map(|(gm, vm)| gm.dot(vm)).sum();
            let coef = self.k * theta + self.kd * rate;
            if let Some(f) = f.as_deref_mut() {
                for (gm, &p) in g.iter().zip(&h.nodes) {
                    let o = &mut f[p..p + 3];
                    let s = -h.weight * coef;
                    o[0] += s * gm.x;
                    o[1] += s * gm.y;
                    o[2] += s * gm.z;
                }
            }
            if !want_jac {
                continue;
            }
            let wk = -h.weight * self.k;
            let wc = -h.weight * coef;
            let wd = -h.weight * self.kd;
            // (∇²θ·ẋ) per node, for the exact damping term −w·k_d·∇θ·(∇²θ·ẋ)ᵀ
            let hv: [Vector3<f64>; 4] = if exact {
                std::array::from_fn(|j| (0..4).map(|m| hess.block(j, m) * vel[m]).sum())
            } else {
                [Vector3::zeros(); 4]
            };
            match self.jacobian {
                BendJacobian::GaussNewton => {
                    // blocks c·gᵢgⱼᵀ; product ∇θ·(∇θ·(w·k_b·xy + w·k_d·xv))
                    sink.element_mixed::<4, f64>(
                        e,
                        &h.nodes,
                        |cy, cv| mix(cy, wk, cv, wd),
                        |&c, i, j| Some(g[i] * (c * g[j]).transpose()),
                    );
                    sink.product::<4>(&h.nodes, |xy, xv| {
                        let p: f64 = (0..4).map(|b| g[b].dot(&(wk * xy[b] + wd * xv[b]))).sum();
                        std::array::from_fn(|a| p * g[a])
                    });
                    continue;
                }
                BendJacobian::Majorized => {
                    // c·[∇θ∇θᵀ + ddᵀ], d = (g₀, 0, 0, −g₃): x₀x₁x₂ carries the x₁x₂ blocks, x₃x₁x₂
                    // only its x₃ row and column
                    let [ta, tb] = split(&h.nodes);
                    let (ga, gb) = ([g[0], g[1], g[2]], [g[3], g[1], g[2]]);
                    let twice = |i: usize, j: usize| if i == 0 && j == 0 { 2.0 } else { 1.0 };
                    sink.element_mixed::<3, f64>(
                        2 * e,
                        &ta,
                        |cy, cv| mix(cy, wk, cv, wd),
                        |&c, i, j| Some(ga[i] * (twice(i, j) * c * ga[j]).transpose()),
                    );
                    sink.element_mixed::<3, f64>(
                        2 * e + 1,
                        &tb,
                        |cy, cv| mix(cy, wk, cv, wd),
                        |&c, i, j| (i == 0 || j == 0).then(|| gb[i] * (twice(i, j) * c * gb[j]).transpose()),
                    );
                    // the product ∇θ·p + d·q, p = ∇θ·x̃, q = d·x̃, x̃ = w·k_b·xy + w·k_d·xv
                    sink.product::<4>(&h.nodes, |xy, xv| {
                        let xt: [Vector3<f64>; 4] = std::array::from_fn(|b| wk * xy[b] + wd * xv[b]);
                        let p: f64 = (0..4).map(|b| g[b].dot(&xt[b])).sum();
                        let q = g[0].dot(&xt[0]) - g[3].dot(&xt[3]);
                        [(p + q) * g[0], p * g[1], p * g[2], (p - q) * g[3]]
                    });
                    continue;
                }
                BendJacobian::Exact => {}
            }
            sink.element::<4>(e, &h.nodes, |i, j| {
                let mut m = g[i] * (wk * g[j] + wd * hv[j]).transpose();
                m += wc * hess.block(i, j);
                (m, g[i] * (wd * g[j]).transpose())
            });
        }
    }
}

impl Force for BwBend {
    fn name(&self) -> &str {
        "cloth bend"
    }

    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        for h in &self.hinges {
            if self.jacobian == BendJacobian::Majorized {
                for tri in split(&h.nodes) {
                    push_element_pattern(&tri, dfdy, dfdv);
                }
            } else {
                push_element_pattern(&h.nodes, dfdy, dfdv);
            }
        }
    }

    fn add_force(&self, y: &[f64], v: &[f64], _t: f64, f: &mut [f64]) {
        self.eval(y, v, Some(f), BlockSink::None);
    }

    fn jacobians(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        self.eval(y, v, None, BlockSink::Triplets(dfdy, dfdv));
    }

    fn add_force_and_jacobians(
        &self,
        y: &[f64],
        v: &[f64],
        _t: f64,
        f: &mut [f64],
        dfdy: &mut [f64],
        dfdv: &mut [f64],
    ) {
        self.eval(y, v, Some(f), BlockSink::Triplets(dfdy, dfdv));
    }

    fn add_force_and_system(
        &self,
        y: &[f64],
        v: &[f64],
        _t: f64,
        f: Option<&mut [f64]>,
        part: &mut crate::model::assembly::SystemPart<'_>,
    ) -> bool {
        self.eval(y, v, f, BlockSink::System { part, symmetric: self.symmetric() });
        true
    }

    fn add_jacobian_product(
        &self,
        dfdy: crate::linalg::sparse::TripletsRef<'_>,
        dfdv: crate::linalg::sparse::TripletsRef<'_>,
        s: f64,
        xy: &[f64],
        xv: &[f64],
        out: &mut [f64],
    ) {
        if self.jacobian == BendJacobian::Majorized {
            let tris = self.hinges.iter().flat_map(|h| split(&h.nodes));
            super::cloth_triangle::add_element_products::<3>(tris, dfdy.values, dfdv.values, s, xy, xv, out);
        } else {
            super::cloth_triangle::add_element_products::<4>(
                self.hinges.iter().map(|h| h.nodes),
                dfdy.values,
                dfdv.values,
                s,
                xy,
                xv,
                out,
            );
        }
    }

    fn potential(&self, y: &[f64]) -> Option<f64> {
        Some(
            self.hinges
                .iter()
                .map(|h| {
                    dihedral_angle_gradient(&Self::positions(h, y))
                        .map_or(0.0, |(theta, _)| 0.5 * self.k * h.weight * theta * theta)
                })
                .sum(),
        )
    }

    fn symmetric(&self) -> bool {
        self.kd == 0.0 || self.damping_jacobian == DampingJacobian::BaraffWitkin || self.jacobian != BendJacobian::Exact
    }

    /// Gauss–Newton and majorized bend stiffnesses are inexact (and `−∂F/∂y` PSD); the
    /// majorized damping too; the exact stiffness with Baraff–Witkin damping drops a term.
    fn jacobian_exactness(&self) -> JacobianExactness {
        let dfdy = match self.jacobian {
            BendJacobian::GaussNewton => Inexact::exactness(
                "bend_jacobian=gauss-newton: only −w·k_b·∇θ∇θᵀ kept (the (k_b·θ + k_d·θ̇)·∇²θ and −w·k_d·∇θ·(∇²θ·ẋ)ᵀ terms dropped)",
                true,
                "flat hinges at rest (k_b·θ + k_d·θ̇ = 0, ẋ = 0)",
            ),
            BendJacobian::Majorized => Inexact::exactness(
                "bend_jacobian=majorized: −w·k_b·[∇θ∇θᵀ + (g₀ − g₃)(g₀ − g₃)ᵀ], the Gauss–Newton part with the opposite nodes' coupling moved onto their diagonal blocks (one-ring pattern)",
                true,
                "flat hinges at rest, all blocks but the opposite nodes' diagonal ones (x₀, x₀), (x₃, x₃) (the (x₀, x₃) coupling is outside the pattern)",
            ),
            BendJacobian::Exact if self.kd != 0.0 && self.damping_jacobian == DampingJacobian::BaraffWitkin => Inexact::exactness(
                "damping_jacobian=bw: the non-symmetric damping term −w·k_d·∇θ·(∇²θ·ẋ)ᵀ dropped (Baraff & Witkin 1998 §5)",
                false,
                "hinges at rest (ẋ = 0)",
            ),
            BendJacobian::Exact => Exactness::Exact,
        };
        let dfdv = if self.jacobian == BendJacobian::Majorized {
            Inexact::exactness(
                "bend_jacobian=majorized: −w·k_d·[∇θ∇θᵀ + (g₀ − g₃)(g₀ − g₃)ᵀ], dominating the exact −w·k_d·∇θ∇θᵀ",
                true,
                "all blocks but the opposite nodes' diagonal ones (x₀, x₀), (x₃, x₃)",
            )
        } else {
            Exactness::Exact
        };
        JacobianExactness { dfdy, dfdv }
    }

    fn exact_slots(&self, y: &[f64], v: &[f64], _t: f64, dfdy: &mut [bool], dfdv: &mut [bool]) {
        let majorized = self.jacobian == BendJacobian::Majorized;
        let per_hinge = if majorized { 162 } else { 144 };
        for (e, h) in self.hinges.iter().enumerate() {
            let first = per_hinge * e;
            let slots = first..first + per_hinge;
            let Some((flat, moving)) = self.hinge_state(h, y, v) else {
                dfdy[slots.clone()].fill(false);
                dfdv[slots].fill(false);
                continue;
            };
            let exact = match self.jacobian {
                BendJacobian::Exact => !moving || self.damping_jacobian == DampingJacobian::Exact,
                _ => flat && !moving,
            };
            if !exact {
                dfdy[slots].fill(false);
            } else if majorized {
                // block (0, 0) of each triangle (x₀x₁x₂, x₃x₁x₂): the doubled diagonal
                dfdy[first..first + 9].fill(false);
                dfdy[first + 81..first + 90].fill(false);
            }
            if majorized && self.kd != 0.0 {
                dfdv[first..first + 9].fill(false);
                dfdv[first + 81..first + 90].fill(false);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn theta_of(x: &[Vector3<f64>; 4]) -> f64 {
        dihedral_angle(x).unwrap().0
    }

    #[test]
    fn angle_gradient_and_hessian_match_central_differences() {
        // a folded, skewed hinge (θ ≈ 1 rad) and a nearly flat one
        let cases = [
            [
                Vector3::new(0.3, 0.9, 0.2),
                Vector3::new(0.0, 0.0, 0.0),
                Vector3::new(1.0, 0.1, -0.1),
                Vector3::new(0.6, -0.5, 0.8),
            ],
            [
                Vector3::new(0.5, 1.0, 0.01),
                Vector3::new(0.0, 0.0, 0.0),
                Vector3::new(1.0, 0.0, 0.0),
                Vector3::new(0.4, -1.0, 0.02),
            ],
        ];
        for x in cases {
            let (th, g, h) = dihedral_angle(&x).unwrap();
            let d = 1e-5;
            for j in 0..12 {
                let (mut xp, mut xm) = (x, x);
                xp[j / 3][j % 3] += d;
                xm[j / 3][j % 3] -= d;
                let fd = (theta_of(&xp) - theta_of(&xm)) / (2.0 * d);
                assert!((fd - g[j]).abs() < 1e-8, "dθ/dx_{j}: {} vs {fd} (θ = {th})", g[j]);
                let gp = dihedral_angle(&xp).unwrap().1;
                let gm = dihedral_angle(&xm).unwrap().1;
                for i in 0..12 {
                    let fd = (gp[i] - gm[i]) / (2.0 * d);
                    assert!((fd - h[(i, j)]).abs() < 1e-6, "d²θ/dx_{i}dx_{j}: {} vs {fd}", h[(i, j)]);
                }
            }
        }
    }

    #[test]
    fn angle_sign_and_value() {
        // flat: 0; opposite vertex x₃ lifted by 45° about the edge (x axis): |θ| = π/4
        let x =
            [Vector3::new(0.5, 1.0, 0.0), Vector3::zeros(), Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.5, -1.0, 0.0)];
        assert!(theta_of(&x).abs() < 1e-15);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let y = [x[0], x[1], x[2], Vector3::new(0.5, -s, s)];
        assert!((theta_of(&y).abs() - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    }
}
