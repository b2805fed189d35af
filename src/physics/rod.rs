//! The discrete elastic rod's strand constants and dof layout (`y = [x₀, …, x_N, θ₀, …,
//! θ_{N−1}, x₋₁, θ₋₁]`, see [`crate::physics::models::strand`]): what the strand model and the
//! hair guides share. Imports only from the model layer and below.

use crate::error::{PbmError, Result};
use crate::model::params::Params;
use std::f64::consts::PI;

/// Material constants of a strand built from `p`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrandConstants {
    pub elements: usize,
    pub length: f64,
    /// `Δl = L/N`.
    pub dl: f64,
    /// Stretch stiffness `k_s = E·π·r²` (N).
    pub ks: f64,
    /// Bending stiffness `B = E·I`, `I = π·r⁴/4` (N·m²).
    pub bend: f64,
    /// Twist stiffness `k_t = G·J`, `J = π·r⁴/2` (N·m²).
    pub twist: f64,
    /// Weight per unit length `w = ρ·π·r²·g` (N/m).
    pub weight: f64,
}

/// Read and check the parameters (shared by the builder and by tests).
pub fn constants(p: &Params) -> Result<StrandConstants> {
    let nu = p.real("nu");
    if !(nu > -1.0 && nu < 0.5) {
        return Err(PbmError::InvalidParameter {
            model: "strand".into(),
            key: "nu".into(),
            value: p.choice("nu").to_string(),
            reason: "must satisfy −1 < ν < 0.5".into(),
        });
    }
    let (n, l, r, e, rho, g) =
        (p.count("elements"), p.real("length"), p.real("radius"), p.real("E"), p.real("rho"), p.real("g"));
    let area = PI * r * r;
    let i = PI * r.powi(4) / 4.0;
    let gmod = e / (2.0 * (1.0 + nu));
    Ok(StrandConstants {
        elements: n,
        length: l,
        dl: l / n as f64,
        ks: e * area,
        bend: e * i,
        twist: gmod * 2.0 * i,
        weight: rho * area * g,
    })
}

/// Dof index of the first twist angle for `n` elements (`3(n+1)`).
pub fn twist_offset(n: usize) -> usize {
    3 * (n + 1)
}

/// Dof index of the clamp's ghost node `x₋₁` for `n` elements (`4n + 3`); the ghost edge's
/// twist `θ₋₁` follows at `4n + 6`.
pub fn ghost_offset(n: usize) -> usize {
    4 * n + 3
}

/// The rest data of vertex `i` (`0 ≤ i < N`) of a rod with `N` elements, edge length `dl` and
/// natural curvature `kappa` and torsion `tau`: its Voronoi length (`Δl/2` at the clamp's vertex
/// 0, `Δl` inside), natural twist `m̄ = τ·ℓ̄` and curvatures `ω̄ʲ = κℓ̄·(cos(m̄/2), ±sin(m̄/2))`.
pub fn rest_curvature(i: usize, dl: f64, kappa: f64, tau: f64) -> (f64, f64, [[f64; 2]; 2]) {
    let voronoi = if i == 0 { 0.5 * dl } else { dl };
    let twist_bar = tau * voronoi;
    let (hs, hc) = (0.5 * twist_bar).sin_cos();
    let w = kappa * voronoi;
    (voronoi, twist_bar, [[w * hc, w * hs], [w * hc, -w * hs]])
}
