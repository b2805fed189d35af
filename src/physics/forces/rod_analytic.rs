//! Closed-form gradient and Hessian of one rod vertex's bending and twisting energy (the energy of
//! [`super::rod_bend_twist::bend_twist_energy`], Bergou et al. 2008), exact for any state and any
//! anchor of the time-parallel-transported reference frames; the dual-number evaluation stays as
//! the tests' reference (equal to round-off, tests below).
//!
//! **Coordinates.** The energy depends on the nodes only through the unit tangents `tⱼ = eⱼ/|eⱼ|`,
//! so it is differentiated on `S² × S² × ℝ²` in the material frames: a tangent variation is
//! `δtⱼ = αⱼ·m₁ʲ + βⱼ·m₂ʲ`, `ξ = (α₀, β₀, α₁, β₁, θ̇₀, θ̇₁)`. The material frame `(tⱼ, m₁ʲ, m₂ʲ)`
//! then turns with angular velocity `Ωⱼ = tⱼ×δtⱼ + φⱼ·tⱼ`, `φⱼ = δθⱼ + ψⱼ`, where
//! `ψⱼ = wⱼ·δtⱼ`, `wⱼ = −(t̄ⱼ×tⱼ)/(1 + t̄ⱼ·tⱼ)`, is the twist of the reference director transported
//! from the anchor `t̄ⱼ` (the holonomy of the thin geodesic triangle `t̄ⱼ, tⱼ, tⱼ + δtⱼ`; zero at the
//! anchor, but not its derivative). With `κb = 2·t₀×t₁/χ`, `χ = 1 + t₀·t₁`,
//! `κⱼ₁ = κb·m₂ʲ`, `κⱼ₂ = −κb·m₁ʲ`, twist `m = θ₁ − θ₀ + m_ref`:
//!
//! ```text
//! δκⱼ₁ = m₂ʲ·δκb + φⱼ·κⱼ₂,   δκⱼ₂ = −m₁ʲ·δκb − φⱼ·κⱼ₁,   δm = φ₁ − φ₀ + κb·(δt₀ + δt₁)/2
//! ```
//! (Bergou's `∂m/∂eⱼ = κb/(2|eⱼ|)` plus the transport terms). Second derivatives along geodesics
//! (`tⱼ'' = −|δtⱼ|²·tⱼ`, `θ'' = 0`) give the Riemannian Hessian `H_ξ` (6×6), using `κb·tⱼ ≡ 0`:
//!
//! ```text
//! κⱼ₁'' = βⱼ²κⱼ₁ − αⱼβⱼκⱼ₂ − φⱼ²κⱼ₁ − 2φⱼ·m₁ʲ·κb' + m₂ʲ·κb'' + φⱼ'·κⱼ₂
//! κⱼ₂'' = αⱼ²κⱼ₂ − αⱼβⱼκⱼ₁ − φⱼ²κⱼ₂ − 2φⱼ·m₂ʲ·κb' − m₁ʲ·κb'' − φⱼ'·κⱼ₁
//! m''   = φ₁' − φ₀' + κb'·(δt₀ + δt₁)/2,     φⱼ' = δtⱼᵀ·Dwⱼ·δtⱼ
//! N·κb'' = [−(N·κb)(|δt₀|² + |δt₁|² + 2δt₀·δt₁) + 4N·(δt₀×δt₁) − 2(N·κb')·χ']/χ
//! ```
//! and `E'' = Σ E_κ·κ'' + E_κκ·κ'² + E_m·m'' + E_mm·m'²`. Back to the edges through `t = e/|e|`:
//! `∇_e E = g/|e|` (`g` the tangent gradient) and `∇²_e E = Jᵀ·H_ξ·J − (t·gᵀ + g·tᵀ)/|e|²`,
//! `J = [m₁ m₂]ᵀ/|e|` (the second term is the curvature of the normalisation), then to the nodes by
//! `e₀ = x₁ − x₀`, `e₁ = x₂ − x₁`. About 2,000 flops per vertex, against ~100,000 for `Dual2<11>`.

use super::rod_elastic::{geometry, RodVertex, LOCAL};

type V = [f64; 3];

fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V, b: V) -> V {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn lin(a: f64, x: V, b: f64, y: V) -> V {
    [a * x[0] + b * y[0], a * x[1] + b * y[1], a * x[2] + b * y[2]]
}
fn scale(a: f64, x: V) -> V {
    [a * x[0], a * x[1], a * x[2]]
}

/// Which second derivative [`bend_twist_derivatives`] forms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Second {
    /// None (gradient only).
    Skip,
    /// The exact Hessian.
    Exact,
    /// Gauss–Newton: `Jᵀ·(E_κκ·Σ∇κ∇κᵀ + E_mm·∇m∇mᵀ)·J`, positive semi-definite by construction
    /// (drops the `E_κ·κ''`, `E_m·m''` and normalisation terms, which carry the indefiniteness).
    GaussNewton,
    /// Positive semi-definite in the frame coordinates: the 6×6 `H_ξ` clamped to its PSD part
    /// (eigen-decomposition), and the normalisation term `−(t·gᵀ + g·tᵀ)/r²` (eigenvalues
    /// `±|g|/r²` on `(t ∓ ĝ)/√2`) replaced by its positive part `|g|·(t − ĝ)(t − ĝ)ᵀ/(2r²)`.
    FrameProjected,
}

/// Energy, gradient and (per `second`) Hessian of vertex `v`'s bend–twist energy at local unknowns `q`.
pub fn bend_twist_derivatives(
    q: &[f64; LOCAL],
    v: &RodVertex,
    bend: f64,
    twist: f64,
    second: Second,
    grad: &mut [f64; LOCAL],
    hess: &mut [[f64; LOCAL]; LOCAL],
) -> f64 {
    let g = geometry(q, v);
    let t = [g.tangent[0].0, g.tangent[1].0];
    let m1 = [g.m1[0].0, g.m1[1].0];
    let m2 = [g.m2[0].0, g.m2[1].0];
    let kb = g.kb.0;
    let e = [[q[3] - q[0], q[4] - q[1], q[5] - q[2]], [q[6] - q[3], q[7] - q[4], q[8] - q[5]]];
    let r = [dot(e[0], e[0]).sqrt(), dot(e[1], e[1]).sqrt()];
    let chi = 1.0 + dot(t[0], t[1]);
    let kappa = [[dot(kb, m2[0]), -dot(kb, m1[0])], [dot(kb, m2[1]), -dot(kb, m1[1])]];
    let (cb, ct) = (0.5 * bend / v.voronoi, twist / v.voronoi);
    let lam = [
        [cb * (kappa[0][0] - v.omega_bar[0][0]), cb * (kappa[0][1] - v.omega_bar[0][1])],
        [cb * (kappa[1][0] - v.omega_bar[1][0]), cb * (kappa[1][1] - v.omega_bar[1][1])],
    ];
    let dm = g.twist - v.twist_bar;
    let mu = ct * dm;
    let energy = 0.5
        * cb
        * ((kappa[0][0] - v.omega_bar[0][0]).powi(2)
            + (kappa[0][1] - v.omega_bar[0][1]).powi(2)
            + (kappa[1][0] - v.omega_bar[1][0]).powi(2)
            + (kappa[1][1] - v.omega_bar[1][1]).powi(2))
        + 0.5 * ct * dm * dm;
    // tangent basis s_b (b = 0..4: α₀, β₀, α₁, β₁) and its edge
    let s = [m1[0], m2[0], m1[1], m2[1]];
    // transport twist 1-forms wⱼ and their (α, β) components
    let mut w = [[0.0; 3]; 2];
    let mut cw = [0.0; 2];
    for j in 0..2 {
        let tb = v.anchor_tangent[j];
        cw[j] = 1.0 + dot(tb, t[j]);
        let n = cross(tb, t[j]);
        w[j] = scale(-1.0 / cw[j], n);
    }
    let wab = [[dot(w[0], m1[0]), dot(w[0], m2[0])], [dot(w[1], m1[1]), dot(w[1], m2[1])]];
    // κb' along each basis direction and χ'
    let mut kbp = [[0.0; 3]; 4];
    let mut chip = [0.0; 4];
    for b in 0..4 {
        let (c, x) = if b < 2 { (cross(s[b], t[1]), dot(s[b], t[1])) } else { (cross(t[0], s[b]), dot(t[0], s[b])) };
        chip[b] = x;
        kbp[b] = lin(2.0 / chi, c, -x / chi, kb);
    }
    // linear forms of the first variations over ξ (6)
    let mut lphi = [[0.0; 6]; 2];
    for j in 0..2 {
        lphi[j][2 * j] = wab[j][0];
        lphi[j][2 * j + 1] = wab[j][1];
        lphi[j][4 + j] = 1.0;
    }
    let mut lk = [[[0.0; 6]; 2]; 2];
    for j in 0..2 {
        for b in 0..6 {
            let (d2, d1) = if b < 4 { (dot(m2[j], kbp[b]), dot(m1[j], kbp[b])) } else { (0.0, 0.0) };
            lk[j][0][b] = d2 + kappa[j][1] * lphi[j][b];
            lk[j][1][b] = -d1 - kappa[j][0] * lphi[j][b];
        }
    }
    let mut lm = [0.0; 6];
    for b in 0..6 {
        lm[b] = lphi[1][b] - lphi[0][b] + if b < 4 { 0.5 * dot(kb, s[b]) } else { 0.0 };
    }
    let mut gx = [0.0; 6];
    for b in 0..6 {
        gx[b] = lam[0][0] * lk[0][0][b]
            + lam[0][1] * lk[0][1][b]
            + lam[1][0] * lk[1][0][b]
            + lam[1][1] * lk[1][1][b]
            + mu * lm[b];
    }
    // tangent gradients gⱼ and the gradient over the local unknowns
    let gt = [lin(gx[0], s[0], gx[1], s[1]), lin(gx[2], s[2], gx[3], s[3])];
    let ge = [scale(1.0 / r[0], gt[0]), scale(1.0 / r[1], gt[1])];
    for k in 0..3 {
        grad[k] = -ge[0][k];
        grad[3 + k] = ge[0][k] - ge[1][k];
        grad[6 + k] = ge[1][k];
    }
    grad[9] = gx[4];
    grad[10] = gx[5];
    if second == Second::Skip {
        return energy;
    }
    let exact = second != Second::GaussNewton;

    // H_ξ: Gauss–Newton part, then the second variations (quadratic forms, symmetrised)
    let mut hx = [[0.0; 6]; 6];
    for a in 0..6 {
        for b in 0..6 {
            hx[a][b] = cb
                * (lk[0][0][a] * lk[0][0][b]
                    + lk[0][1][a] * lk[0][1][b]
                    + lk[1][0][a] * lk[1][0][b]
                    + lk[1][1][a] * lk[1][1][b])
                + ct * lm[a] * lm[b];
        }
    }
    let lam = if exact { lam } else { [[0.0; 2]; 2] };
    let (mu, gt) = if exact { (mu, gt) } else { (0.0, [[0.0; 3]; 2]) };
    // N = Σⱼ (λⱼ₁·m₂ʲ − λⱼ₂·m₁ʲ), so that Σ λ·κ'' carries N·κb''
    let (n0, n1) = (lin(lam[0][0], m2[0], -lam[0][1], m1[0]), lin(lam[1][0], m2[1], -lam[1][1], m1[1]));
    let nvec = [n0[0] + n1[0], n0[1] + n1[1], n0[2] + n1[2]];
    let nkb = dot(nvec, kb);
    let mut nkbp = [0.0; 4];
    for b in 0..4 {
        nkbp[b] = dot(nvec, kbp[b]);
    }
    for j in 0..2 {
        let (l1, l2) = (lam[j][0], lam[j][1]);
        let (k1, k2) = (kappa[j][0], kappa[j][1]);
        let (ia, ib) = (2 * j, 2 * j + 1);
        // λ₁κ₁β² + λ₂κ₂α² − (λ₁κ₂ + λ₂κ₁)αβ
        hx[ib][ib] += l1 * k1;
        hx[ia][ia] += l2 * k2;
        hx[ia][ib] -= 0.5 * (l1 * k2 + l2 * k1);
        hx[ib][ia] -= 0.5 * (l1 * k2 + l2 * k1);
        // −(λ₁κ₁ + λ₂κ₂)φ² − 2φ·(Pⱼ·κb'),  Pⱼ = λ₁m₁ + λ₂m₂
        let pj = lin(l1, m1[j], l2, m2[j]);
        let sq = l1 * k1 + l2 * k2;
        for a in 0..6 {
            let pa = if a < 4 { dot(pj, kbp[a]) } else { 0.0 };
            for b in 0..6 {
                let pb = if b < 4 { dot(pj, kbp[b]) } else { 0.0 };
                hx[a][b] -= sq * lphi[j][a] * lphi[j][b] + lphi[j][a] * pb + pa * lphi[j][b];
            }
        }
        // (λ₁κ₂ − λ₂κ₁ ± μ)·φⱼ',  φⱼ' = δtᵀDwⱼδt = (δt·nⱼ)(δt·t̄ⱼ)/cⱼ²  (nⱼ = t̄ⱼ×tⱼ)
        let cphi = l1 * k2 - l2 * k1 + if j == 1 { mu } else { -mu };
        let tb = v.anchor_tangent[j];
        let nj = cross(tb, t[j]);
        let f = cphi / (cw[j] * cw[j]);
        let (sa, sb) = (s[ia], s[ib]);
        let (an, at, bn, bt) = (dot(sa, nj), dot(sa, tb), dot(sb, nj), dot(sb, tb));
        hx[ia][ia] += f * an * at;
        hx[ib][ib] += f * bn * bt;
        hx[ia][ib] += 0.5 * f * (an * bt + bn * at);
        hx[ib][ia] += 0.5 * f * (an * bt + bn * at);
    }
    // N·κb'' and μ·κb'·(δt₀ + δt₁)/2
    for a in 0..4 {
        for b in 0..4 {
            let (ea, eb) = (a / 2, b / 2);
            let mut x = 0.0;
            if ea == eb && a == b {
                x -= nkb;
            }
            if ea != eb {
                let (p, qv) = if ea == 0 { (s[a], s[b]) } else { (s[b], s[a]) };
                x -= nkb * dot(p, qv);
                x += 2.0 * dot(nvec, cross(p, qv));
            }
            x -= nkbp[a] * chip[b] + chip[a] * nkbp[b];
            hx[a][b] += x / chi + 0.25 * mu * (dot(kbp[a], s[b]) + dot(kbp[b], s[a]));
        }
    }

    if second == Second::FrameProjected {
        let m = nalgebra::SMatrix::<f64, 6, 6>::from_fn(|a, b| 0.5 * (hx[a][b] + hx[b][a]));
        let mut eig = nalgebra::SymmetricEigen::new(m);
        if eig.eigenvalues.iter().any(|&l| l < 0.0) {
            eig.eigenvalues.iter_mut().for_each(|l| *l = l.max(0.0));
            let p = eig.recompose();
            for (a, row) in hx.iter_mut().enumerate() {
                for (b, x) in row.iter_mut().enumerate() {
                    *x = p[(a, b)];
                }
            }
        }
    }
    // back to edges and twists: He = Jᵀ·H_ξ·J − (t·gᵀ + g·tᵀ)/r², then to the nodes
    let mut he = [[[[0.0; 3]; 3]; 2]; 2]; // he[j][k][r][c]: ∂²E/∂eⱼ∂eₖ
    for j in 0..2 {
        for k in 0..2 {
            let f = 1.0 / (r[j] * r[k]);
            for rr in 0..3 {
                for cc in 0..3 {
                    let mut x = 0.0;
                    for a in 0..2 {
                        for b in 0..2 {
                            x += hx[2 * j + a][2 * k + b] * s[2 * j + a][rr] * s[2 * k + b][cc];
                        }
                    }
                    he[j][k][rr][cc] = f * x;
                }
            }
        }
        let f = 1.0 / (r[j] * r[j]);
        if second == Second::FrameProjected {
            let gn = dot(gt[j], gt[j]).sqrt();
            if gn > 0.0 {
                let d = lin(1.0, t[j], -1.0 / gn, gt[j]);
                for rr in 0..3 {
                    for cc in 0..3 {
                        he[j][j][rr][cc] += 0.5 * f * gn * d[rr] * d[cc];
                    }
                }
            }
        } else {
            for rr in 0..3 {
                for cc in 0..3 {
                    he[j][j][rr][cc] -= f * (t[j][rr] * gt[j][cc] + gt[j][rr] * t[j][cc]);
                }
            }
        }
    }
    let mut hte = [[[0.0; 3]; 2]; 2]; // hte[i][j][c]: ∂²E/∂θᵢ∂eⱼ
    for i in 0..2 {
        for j in 0..2 {
            for cc in 0..3 {
                hte[i][j][cc] = (hx[4 + i][2 * j] * s[2 * j][cc] + hx[4 + i][2 * j + 1] * s[2 * j + 1][cc]) / r[j];
            }
        }
    }
    // node p = Σⱼ A[j][p]·eⱼ-derivative, A = [[−1, 1, 0], [0, −1, 1]]
    const A: [[f64; 3]; 2] = [[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]];
    for p in 0..3 {
        for qn in 0..3 {
            for rr in 0..3 {
                for cc in 0..3 {
                    let mut x = 0.0;
                    for j in 0..2 {
                        for k in 0..2 {
                            x += A[j][p] * A[k][qn] * he[j][k][rr][cc];
                        }
                    }
                    hess[3 * p + rr][3 * qn + cc] = x;
                }
            }
        }
        for i in 0..2 {
            for cc in 0..3 {
                let x = A[0][p] * hte[i][0][cc] + A[1][p] * hte[i][1][cc];
                hess[9 + i][3 * p + cc] = x;
                hess[3 * p + cc][9 + i] = x;
            }
        }
    }
    for i in 0..2 {
        for k in 0..2 {
            hess[9 + i][9 + k] = hx[4 + i][4 + k];
        }
    }
    // exactly symmetric (the sums above meet the two triangles in different orders)
    for r in 0..LOCAL {
        for c in 0..r {
            let x = 0.5 * (hess[r][c] + hess[c][r]);
            hess[r][c] = x;
            hess[c][r] = x;
        }
    }
    energy
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::dual::Dual2;
    use crate::physics::forces::rod_bend_twist::bend_twist_energy;

    fn vertex() -> RodVertex {
        RodVertex {
            nodes: [0, 3, 6],
            twists: [9, 10],
            anchor_tangent: [[1.0, 0.0, 0.0], [0.8, 0.6, 0.0]],
            anchor_director: [[0.0, 1.0, 0.0], [-0.6, 0.8, 0.0]],
            omega_bar: [[1.0, 0.2], [1.0, -0.2]],
            twist_bar: 0.4,
            voronoi: 0.02,
            ref_twist: 0.0,
        }
    }

    fn compare(q: [f64; LOCAL], v: &RodVertex, what: &str) -> (f64, f64) {
        let qd: [Dual2<LOCAL>; LOCAL] = std::array::from_fn(|k| Dual2::var(q[k], k));
        let d = bend_twist_energy(&qd, v, 2.4e-7, 1.6e-7);
        let (mut g, mut h) = ([0.0; LOCAL], [[0.0; LOCAL]; LOCAL]);
        let e = bend_twist_derivatives(&q, v, 2.4e-7, 1.6e-7, Second::Exact, &mut g, &mut h);
        assert!((e - d.v).abs() <= 1e-14 * d.v.abs().max(1e-300), "{what}: energy {e} {}", d.v);
        let gs = d.g.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        let hs = d.h.iter().flatten().fold(0.0f64, |a, x| a.max(x.abs()));
        let ge = (0..LOCAL).map(|k| (g[k] - d.g[k]).abs()).fold(0.0, f64::max) / gs;
        let he = (0..LOCAL)
            .flat_map(|r| (0..LOCAL).map(move |c| (r, c)))
            .map(|(r, c)| (h[r][c] - d.h[r][c]).abs())
            .fold(0.0, f64::max)
            / hs;
        if ge > 1e-9 || he > 1e-9 {
            eprintln!("{what}: grad err {ge:.2e}, hess err {he:.2e}");
            for r in 0..LOCAL {
                eprintln!(
                    "{:?}",
                    (0..LOCAL).map(|c| format!("{:+.3e}", (h[r][c] - d.h[r][c]) / hs)).collect::<Vec<_>>()
                );
            }
            eprintln!("g an {:?}\ng du {:?}", g, d.g);
        }
        (ge, he)
    }

    /// A small deterministic generator (xorshift) for the random states.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
        fn unit(&mut self) -> [f64; 3] {
            let a = [self.next(), self.next(), self.next()];
            let n = dot(a, a).sqrt();
            [a[0] / n, a[1] / n, a[2] / n]
        }
    }

    /// A random vertex: edges of about 2 cm turning by `bend` (rad) and the anchors `spread` (rad)
    /// away from the current tangents, random natural curvature and twist, twist angles, branch.
    fn random_state(rng: &mut Rng, bend: f64, spread: f64) -> ([f64; LOCAL], RodVertex) {
        let t0 = rng.unit();
        let perp = |t: [f64; 3], rng: &mut Rng| {
            let a = rng.unit();
            let c = cross(t, a);
            let n = dot(c, c).sqrt();
            [c[0] / n, c[1] / n, c[2] / n]
        };
        let p = perp(t0, rng);
        let t1 = lin(bend.cos(), t0, bend.sin(), p);
        let (l0, l1) = (0.02 * (1.0 + 0.3 * rng.next()), 0.02 * (1.0 + 0.3 * rng.next()));
        let x0 = [0.01 * rng.next(), 0.01 * rng.next(), 0.01 * rng.next()];
        let x1 = lin(1.0, x0, l0, t0);
        let x2 = lin(1.0, x1, l1, t1);
        let q = [x0[0], x0[1], x0[2], x1[0], x1[1], x1[2], x2[0], x2[1], x2[2], 3.0 * rng.next(), 3.0 * rng.next()];
        let tilt = |t: [f64; 3], rng: &mut Rng| {
            let a = spread * (0.5 + 0.5 * rng.next().abs());
            let pp = perp(t, rng);
            lin(a.cos(), t, a.sin(), pp)
        };
        let tb = [tilt(t0, rng), tilt(t1, rng)];
        let ub = [perp(tb[0], rng), perp(tb[1], rng)];
        let v = RodVertex {
            nodes: [0, 3, 6],
            twists: [9, 10],
            anchor_tangent: tb,
            anchor_director: ub,
            omega_bar: [[rng.next(), rng.next()], [rng.next(), rng.next()]],
            twist_bar: rng.next(),
            voronoi: 0.02,
            ref_twist: 0.0,
        };
        // the branch of the current reference twist (as update_anchors keeps it)
        let mut v = v;
        let m = geometry(&q, &v).twist - q[10] + q[9];
        v.ref_twist = m + 2.0 * std::f64::consts::TAU * rng.next().round();
        (q, v)
    }

    /// The analytic gradient and Hessian equal the dual-number ones to round-off: straight
    /// (bend 1e-9), curved (0.3 and 1.5 rad), near-degenerate (edges nearly reversed, 3.1 rad),
    /// with the anchors at the tangents (the semi-implicit state), near them or far off (1.2 rad).
    /// Tolerance: relative to the largest entry, 1e-11 (measured ≤ 6e-14: the dual path forms the
    /// same quantities through other sums; near the reversed edges χ = 1 + t₀·t₁ ≈ 1e-3).
    #[test]
    fn equals_the_dual_numbers_on_random_states() {
        let mut rng = Rng(0x9e3779b97f4a7c15);
        let mut worst = (0.0f64, 0.0f64);
        for &bend in &[1e-9, 0.3, 1.5, 3.1] {
            for &spread in &[0.0, 1e-3, 0.3, 1.2] {
                for _ in 0..8 {
                    let (q, v) = random_state(&mut rng, bend, spread);
                    let (ge, he) = compare(q, &v, &format!("bend {bend}, anchors {spread}"));
                    worst = (worst.0.max(ge), worst.1.max(he));
                    assert!(
                        ge < 1e-11 && he < 1e-11,
                        "bend {bend}, anchors {spread}: gradient {ge:.1e}, Hessian {he:.1e}"
                    );
                }
            }
        }
        eprintln!("analytic vs dual: worst relative gradient error {:.1e}, Hessian {:.1e}", worst.0, worst.1);
    }

    fn derivatives(q: &[f64; LOCAL], v: &RodVertex, second: Second) -> [[f64; LOCAL]; LOCAL] {
        let (mut g, mut h) = ([0.0; LOCAL], [[0.0; LOCAL]; LOCAL]);
        bend_twist_derivatives(q, v, 2.4e-7, 1.6e-7, second, &mut g, &mut h);
        h
    }

    fn eigenvalues(h: &[[f64; LOCAL]; LOCAL]) -> nalgebra::SVector<f64, LOCAL> {
        nalgebra::SymmetricEigen::new(nalgebra::SMatrix::<f64, LOCAL, LOCAL>::from_fn(|r, c| h[r][c])).eigenvalues
    }

    /// The definite variants are positive semi-definite where the exact Hessian is not, and equal
    /// to it (to round-off) at a natural shape, where the residuals `E_κ`, `E_m` and the gradient
    /// vanish so that only the Gauss–Newton part is left.
    #[test]
    fn gauss_newton_and_frame_projected_hessians_are_definite_and_exact_at_rest() {
        let mut rng = Rng(0x2545f4914f6cdd1d);
        let mut saddles = 0;
        for &bend in &[1e-9, 0.3, 1.5] {
            for &spread in &[0.0, 0.3] {
                for _ in 0..8 {
                    let (q, mut v) = random_state(&mut rng, bend, spread);
                    let exact = derivatives(&q, &v, Second::Exact);
                    let scale = eigenvalues(&exact).iter().fold(0.0f64, |a, l| a.max(l.abs()));
                    if eigenvalues(&exact).min() < -1e-6 * scale {
                        saddles += 1;
                    }
                    for second in [Second::GaussNewton, Second::FrameProjected] {
                        let h = derivatives(&q, &v, second);
                        // PSD up to the round-off of forming it (entries ~ scale, 11×11 sums)
                        assert!(eigenvalues(&h).min() > -1e-12 * scale, "{second:?}: {:?}", eigenvalues(&h));
                        for r in 0..LOCAL {
                            for c in 0..LOCAL {
                                assert_eq!(h[r][c], h[c][r], "{second:?} exactly symmetric");
                            }
                        }
                    }
                    // the same vertex made natural at q: ω̄ = κ(q), m̄ = m(q)
                    let g = geometry(&q, &v);
                    for j in 0..2 {
                        v.omega_bar[j] = [dot(g.kb.0, g.m2[j].0), -dot(g.kb.0, g.m1[j].0)];
                    }
                    v.twist_bar = g.twist;
                    let exact = derivatives(&q, &v, Second::Exact);
                    let scale = exact.iter().flatten().fold(0.0f64, |a, x| a.max(x.abs()));
                    for second in [Second::GaussNewton, Second::FrameProjected] {
                        let h = derivatives(&q, &v, second);
                        let err = (0..LOCAL)
                            .flat_map(|r| (0..LOCAL).map(move |c| (r, c)))
                            .map(|(r, c)| (h[r][c] - exact[r][c]).abs())
                            .fold(0.0, f64::max);
                        assert!(err <= 1e-12 * scale, "{second:?} at rest: {err:.1e} of {scale:.1e}");
                    }
                }
            }
        }
        assert!(saddles >= 8, "the random states must include saddles ({saddles})");
    }

    #[test]
    fn equals_dual_numbers_on_one_state() {
        let q = [0.0, 0.0, 0.0, 0.02, 0.001, -0.002, 0.035, 0.012, 0.003, 0.3, -0.5];
        let (ge, he) = compare(q, &vertex(), "one");
        assert!(ge < 1e-12 && he < 1e-12, "{ge} {he}");
    }
}
