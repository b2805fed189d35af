//! Mass matrices `M(y)`: lumped (diagonal, constant) for particle models; the trait leaves room
//! for configuration-dependent mass matrices of reduced-coordinate models (Super-Helices).

/// The mass matrix of a model. Integrators evaluate it at the start of each step (implicit
/// midpoint and BDF2 also at their stage's configuration).
pub trait Mass: Send + Sync {
    /// Append the `(row, col)` positions of the stored entries, in the order `fill` writes them.
    fn pattern(&self, out: &mut Vec<(usize, usize)>);
    /// Overwrite `values` (as long as the pattern) with `M(y)`.
    fn fill(&self, y: &[f64], values: &mut [f64]);
    /// [`Mass::fill`] at a state `(y, ẏ)` whose forces are evaluated next: a mass that shares a
    /// pass with its model's forces (Super-Helices: one frames pass per state) uses `ẏ` to run
    /// that pass once. The default ignores `ẏ`.
    fn fill_at(&self, y: &[f64], _v: &[f64], values: &mut [f64]) {
        self.fill(y, values);
    }
    /// `out = M(y)·x`.
    fn apply(&self, y: &[f64], x: &[f64], out: &mut [f64]);
    /// [`Mass::apply`] at a state `(y, ẏ)` whose forces were just evaluated: a mass that shares
    /// a pass with its model's forces reads `M(y)` off that pass. The default ignores `ẏ`.
    fn apply_at(&self, y: &[f64], _v: &[f64], x: &[f64], out: &mut [f64]) {
        self.apply(y, x, out);
    }
    /// `values += s·∂(M(y)·u)/∂y` (`(∂(M·u)/∂y)_ab = Σ_c ∂M_ac/∂y_b·u_c`) on the pattern of
    /// [`Mass::pattern`]: the tangent of the momentum `M(y)·u` for fixed `u`, which Newton's
    /// matrix needs when an implicit stage takes `M` at its own configuration. Zero, and the
    /// default (nothing added), for a mass that does not depend on `y`.
    fn add_momentum_jacobian(&self, _y: &[f64], _u: &[f64], _s: f64, _values: &mut [f64]) {}
    /// `½·ẏᵀ·M(y)·ẏ`.
    fn kinetic_energy(&self, y: &[f64], v: &[f64]) -> f64;
    /// The diagonal, when `M` is diagonal and does not depend on `y` (enables `M⁻¹` by division).
    fn lumped(&self) -> Option<&[f64]>;
    /// Whether `M` changes with the configuration `y`.
    fn depends_on_state(&self) -> bool {
        false
    }
    /// Whether the forces that share their pass with this mass add `α·M` of their strands
    /// themselves when the system is assembled into dense blocks ([`crate::model::force::Force::mass_block`],
    /// [`crate::model::assembly::Assembly::assemble_fused_with_mass`]): every entry of `M` is then
    /// covered by exactly one such force.
    fn added_by_forces(&self) -> bool {
        false
    }
}

/// Diagonal mass matrix: one mass per degree of freedom.
#[derive(Debug, Clone, PartialEq)]
pub struct LumpedMass {
    pub diagonal: Vec<f64>,
}

impl LumpedMass {
    /// Particles of the given masses, each with three degrees of freedom.
    pub fn particles3(masses: &[f64]) -> LumpedMass {
        LumpedMass { diagonal: masses.iter().flat_map(|&m| [m, m, m]).collect() }
    }
}

impl Mass for LumpedMass {
    fn pattern(&self, out: &mut Vec<(usize, usize)>) {
        out.extend((0..self.diagonal.len()).map(|i| (i, i)));
    }
    fn fill(&self, _y: &[f64], values: &mut [f64]) {
        values.copy_from_slice(&self.diagonal);
    }
    fn apply(&self, _y: &[f64], x: &[f64], out: &mut [f64]) {
        for ((o, &m), &xi) in out.iter_mut().zip(&self.diagonal).zip(x) {
            *o = m * xi;
        }
    }
    fn kinetic_energy(&self, _y: &[f64], v: &[f64]) -> f64 {
        0.5 * self.diagonal.iter().zip(v).map(|(&m, &vi)| m * vi * vi).sum::<f64>()
    }
    fn lumped(&self) -> Option<&[f64]> {
        Some(&self.diagonal)
    }
}
