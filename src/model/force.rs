//! The force trait: what one force type gives the model (its part of `F(y, ẏ, t)`, its
//! Jacobians as values in a declared pattern, its potential, its exactness), the contract every
//! file in [`crate::physics::forces`] implements.

use crate::linalg::sparse::TripletsRef;
use crate::model::assembly::SystemPart;
use serde::Serialize;

/// How one of a force's analytic Jacobians relates to the derivative of its force.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Exactness {
    /// The derivative of `add_force` (checked against central finite differences).
    Exact,
    /// Deliberately not the derivative (a definiteness clamp, a Gauss–Newton part, a frozen
    /// friction coefficient): checked against its own definition instead.
    Inexact(Inexact),
}

/// What a deliberately inexact Jacobian `J` is, in the terms the Jacobian check verifies
/// ([`crate::analysis::verify::check_force`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Inexact {
    /// What is dropped or clamped, and why.
    pub reason: String,
    /// `−J` (the stiffness `−∂F/∂y`, the damping `−∂F/∂ẏ`) is symmetric positive semi-definite
    /// at every state: checked through the eigenvalues of `J`'s symmetric part.
    pub negative_semidefinite: bool,
    /// Where `J` equals the exact derivative (its clamp inactive), in words; the entries there
    /// are the ones [`Force::exact_slots`] marks, and they are compared with finite differences.
    pub exact_where: String,
}

/// [`Exactness`] of both Jacobians of a force.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JacobianExactness {
    pub dfdy: Exactness,
    pub dfdv: Exactness,
}

impl JacobianExactness {
    /// Both Jacobians exact.
    pub fn exact() -> JacobianExactness {
        JacobianExactness { dfdy: Exactness::Exact, dfdv: Exactness::Exact }
    }

    /// Whether both are exact.
    pub fn is_exact(&self) -> bool {
        self.dfdy == Exactness::Exact && self.dfdv == Exactness::Exact
    }
}

impl Inexact {
    /// `Exactness::Inexact` with these fields.
    pub fn exactness(reason: &str, negative_semidefinite: bool, exact_where: &str) -> Exactness {
        Exactness::Inexact(Inexact {
            reason: reason.to_string(),
            negative_semidefinite,
            exact_where: exact_where.to_string(),
        })
    }
}

/// One force term of a model. Works on the global vectors `y`, `ẏ` (its own dof indices inside).
pub trait Force: Send + Sync {
    /// A short name for reports ("spring", "gravity", ...).
    fn name(&self) -> &str;

    /// Append the `(row, col)` positions of this force's entries of `∂F/∂y` and of `∂F/∂ẏ`,
    /// in the order `jacobians` writes them. Duplicates are allowed (they add up).
    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>);

    /// Add `F(y, ẏ, t)` into `f`.
    fn add_force(&self, y: &[f64], v: &[f64], t: f64, f: &mut [f64]);

    /// Overwrite `dfdy` and `dfdv` (exactly as long as the declared patterns) with the values of
    /// `∂F/∂y` and `∂F/∂ẏ` at `(y, ẏ, t)`.
    fn jacobians(&self, y: &[f64], v: &[f64], t: f64, dfdy: &mut [f64], dfdv: &mut [f64]);

    /// The potential energy `U(y)` if the force at rest derives from one, `F(y, 0, t) = −∇U(y)`;
    /// `None` for forces that have none (drag, driving forces). Energy reports sum these.
    fn potential(&self, y: &[f64]) -> Option<f64>;

    /// Whether `∂F/∂y` and `∂F/∂ẏ` are symmetric (lets the solvers use Cholesky or CG, and
    /// `auto` pick them). `false` unless the force says so: a lower-triangle solver reads half of
    /// the matrix, so a force must not reach one by default (the Jacobian check verifies the
    /// claim: `declared_symmetry_error`).
    fn symmetric(&self) -> bool {
        false
    }

    /// Whether `∂F/∂y` and `∂F/∂ẏ` are the derivatives of the force (the default) or, for options
    /// that trade exactness for a definite or symmetric system, deliberately not: then which
    /// one, why, and what it is instead. The Jacobian check compares an exact Jacobian with
    /// finite differences everywhere; an inexact one against its definition (see [`Inexact`]).
    fn jacobian_exactness(&self) -> JacobianExactness {
        JacobianExactness::exact()
    }

    /// For a force with an inexact Jacobian ([`Force::jacobian_exactness`]): clear the slots (in
    /// the order of the declared patterns) whose values at `(y, ẏ, t)` differ from the exact
    /// derivative, the elements whose clamp is active; both masks arrive all `true`. The check
    /// compares the remaining slots' positions with finite differences. The default clears
    /// nothing, so a force that declares an inexact Jacobian without saying where fails there.
    /// Slots of an exact Jacobian are compared whatever this says.
    fn exact_slots(&self, _y: &[f64], _v: &[f64], _t: f64, _dfdy: &mut [bool], _dfdv: &mut [bool]) {}

    /// Whether Newton's `auto` merit may treat this force as the gradient of a potential (plus a
    /// dissipation potential) and backtrack on the stage's incremental potential (see
    /// [`crate::time::integrators::Merit`]). The default: when its Jacobians are symmetric. Penalty
    /// contacts whose only asymmetry is friction's dependence on the frozen contact (its normal
    /// force and normal) override it.
    fn energy_merit(&self) -> bool {
        self.symmetric()
    }

    /// `add_force` and `jacobians` at the same `(y, ẏ, t)` in one call. Forces whose force and
    /// Jacobians share work (lengths, directions) override it to make one pass.
    fn add_force_and_jacobians(&self, y: &[f64], v: &[f64], t: f64, f: &mut [f64], dfdy: &mut [f64], dfdv: &mut [f64]) {
        self.add_force(y, v, t, f);
        self.jacobians(y, v, t, dfdy, dfdv);
    }

    /// Add `s·(∂F/∂y·xy + ∂F/∂ẏ·xv)` into `out`, from this force's Jacobian values as
    /// `jacobians` wrote them (`dfdy`, `dfdv`: its declared patterns and those values). The
    /// default multiplies the triplets; forces made of repeated blocks override it to read each
    /// block once.
    #[allow(clippy::too_many_arguments)]
    fn add_jacobian_product(
        &self,
        dfdy: TripletsRef<'_>,
        dfdv: TripletsRef<'_>,
        s: f64,
        xy: &[f64],
        xv: &[f64],
        out: &mut [f64],
    ) {
        dfdy.mul_vec_add(s, xy, out);
        dfdv.mul_vec_add(s, xv, out);
    }

    /// Optional fast path of the implicit step: in one pass, add `F` into `f` (when given), add
    /// this force's part of `A = α·M − β·∂F/∂ẏ − γ·∂F/∂y` straight into the solver's storage
    /// (`part.add_y`, `part.add_v`: entry `k` of the declared patterns, as `jacobians` would
    /// write it) and the right-hand-side product `s·(∂F/∂y·xy + ∂F/∂ẏ·xv)` into `part.product`
    /// (when given). Returns `false` (the default: nothing written) for forces without one; the
    /// assembly then goes through `add_force_and_jacobians`, `add_jacobian_product` and its scatter
    /// maps, which must give the same sums (tested on every catalogue model).
    fn add_force_and_system(
        &self,
        _y: &[f64],
        _v: &[f64],
        _t: f64,
        _f: Option<&mut [f64]>,
        _part: &mut SystemPart<'_>,
    ) -> bool {
        false
    }

    /// `Some((n, with_v))` for a force that adds its strands' `α·M` in its
    /// `add_force_and_system` through `part.dense_block(n, with_v)` (the scale `DenseBlock::scale_m`),
    /// sharing its pass with a mass whose `Mass::added_by_forces` holds; `None` (the default) for
    /// all others.
    fn mass_block(&self) -> Option<(usize, bool)> {
        None
    }
}

/// Declare one 3×3 block on the diagonal of both Jacobians for each particle (given by the index
/// of its `x` dof), column by column: the pattern of forces that act on each particle alone.
pub fn particle_block_pattern(particles: &[usize], dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
    for &i in particles {
        for c in 0..3 {
            for r in 0..3 {
                dfdy.push((i + r, i + c));
                dfdv.push((i + r, i + c));
            }
        }
    }
}
