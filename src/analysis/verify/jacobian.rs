//! Jacobians against central finite differences.
//!
//! For a force `F(y, ẏ, t)` (one [`Force`], evaluated alone into a zeroed buffer) and a state
//! `(y, ẏ, t)`, [`check_force`] compares, column by column,
//!
//! ```text
//! ∂F/∂y_j ≈ (F(y + ε_j e_j, ẏ, t) − F(y − ε_j e_j, ẏ, t)) / (2 ε_j),   ε_j = rel_step·max(1, |y_j|)
//! ```
//! (and the same in `ẏ`) with the analytic Jacobians, formed densely from the force's declared
//! `(row, col)` positions with duplicate positions summed. It also reports
//!
//! * entries the differences find but the declared pattern lacks (`outside_pattern`): the
//!   assembly would silently drop them;
//! * for forces with a potential, `F(y, 0, t) + ∇U(y)` with `∇U` by central differences of
//!   `potential` (`gradient_error`), and the asymmetry of `∂F/∂y` at `ẏ = 0`, which is `−∇²U`
//!   (`symmetry_error`);
//! * for forces that declare `symmetric()`, the asymmetry of both analytic Jacobians at the
//!   state (`declared_symmetry_error`): the solvers trust that flag to use Cholesky or CG;
//! * contract violations: `jacobians` must overwrite every slot (slots are pre-filled with NaN),
//!   `add_force` must add, not overwrite.
//!
//! **Deliberately inexact Jacobians** ([`Force::jacobian_exactness`]: a definiteness clamp, a
//! Gauss–Newton part, friction frozen as a viscous damping) are checked against their own
//! definition instead ([`InexactCheck`]): with finite differences only at the entries the force
//! marks exact at the state ([`Force::exact_slots`]: the elements whose clamp is inactive), and,
//! where the definition says `−J` is symmetric positive semi-definite, the asymmetry and the
//! largest eigenvalue of `J`'s symmetric part. The report names each such Jacobian, the reason
//! and the checks run; `pass` holds when they pass. Exact Jacobians are compared everywhere.
//!
//! [`check_model`] does this for every force of a model and for their sum (the model's total,
//! with the concatenated patterns the assembly uses); [`check_model_samples`] repeats it over the
//! initial state and random states from [`random_state`] and keeps the worst case of each number.
//!
//! Non-smooth forces (contact, friction) have kinks where the central difference straddles two
//! branches. When the central difference fails an entry but the forward and backward differences
//! disagree with each other (a kink within `ε` of the state), the entry is accepted if the analytic
//! value matches one of the one-sided derivatives (within 1000 times the entry tolerance: their
//! truncation error is `O(ε)`, not `O(ε²)`); such entries are counted in `nonsmooth_entries`.

use crate::error::{PbmError, Result};
use crate::model::force::{Exactness, Force, Inexact, JacobianExactness};
use crate::model::Model;
use serde::Serialize;
use std::collections::HashMap;
use std::fmt;

/// Unit round-off of `f64` (`2.2e-16`).
const UNIT_ROUNDOFF: f64 = f64::EPSILON;
/// Safety factor on the round-off estimate `u·|F|/h` of a difference quotient.
const NOISE_FACTOR: f64 = 64.0;
/// One-sided differences have truncation error `O(ε)` instead of `O(ε²)`: their tolerance.
const ONE_SIDED_FACTOR: f64 = 1e3;
/// Notes kept per report (the rest are counted).
const MAX_NOTES: usize = 20;

/// Tolerances and limits of the Jacobian check.
///
/// **Why these defaults.** A central difference with step `ε` has truncation error
/// `O(ε²·|F'''|)` and round-off error `O(u·|F|/ε)`, `u = 2.2e-16`. With
/// `ε = rel_step·max(1, |y_j|) = 1e-6·max(1, |y_j|)` both are about `1e-10` relative to the force
/// scale (`1e-12·|F'''|` and `2e-10·|F|`), so a correct Jacobian entry satisfies
///
/// ```text
/// |J − J_fd| ≤ abs_tol·S + rel_tol·max(|J|, |J_fd|) + noise_j
/// ```
///
/// with ample margin for `rel_tol = 1e-5` and `abs_tol = 1e-6`, where `S` is the force's Jacobian
/// scale (the largest `|entry|` of its analytic and finite-difference `∂F/∂y` and `∂F/∂ẏ` at the
/// state, or 1 if all are zero) and `noise_j = 64·u·max|F(y ± ε e_j)|/(2ε_j)` is the round-off
/// estimate of column `j` (it only matters when `|F|` is huge compared with `S·ε`). A wrong
/// Jacobian term (a dropped geometric stiffness, a sign, a missing coupling) is off by `O(1)`
/// relative to the entries it touches, far beyond `1e-5`; even a 0.1 % scaling error is caught.
///
/// The relative errors reported are `|J − J_fd| / max(|J|, |J_fd|, 1e-3·S)`: entries a thousand
/// times smaller than the force's largest do not produce meaningless huge ratios.
///
/// The gradient check compares `F(y, 0, t)` with `−∇U` by central differences of `U`; its error
/// is relative to `max(|F|∞, |∇U|∞, gradient_floor·S_y·max(1, |y|∞))` (`S_y` the largest
/// `|∂F/∂y|` entry, analytic at rest or any finite difference in `y`: forces below what the
/// stiffness produces over `1e-3` length units count as zero, so states at equilibrium do not
/// divide by round-off), and each component is allowed `grad_tol` of that plus round-off plus
/// `ε_j·S_y` (the truncation bound of a central difference of a function with Lipschitz gradient:
/// contact potentials are only `C¹`). Symmetry errors are relative to the largest analytic
/// `|∂F/∂y|` entry; analytic Jacobians of conservative forces are symmetric to round-off, so
/// `sym_tol = 1e-8` is generous.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct JacobianCheckOptions {
    /// Finite-difference step relative to `max(1, |x_j|)` (default `1e-6`).
    pub rel_step: f64,
    /// Absolute tolerance per entry, in units of the force's Jacobian scale `S` (default `1e-6`).
    pub abs_tol: f64,
    /// Relative tolerance per entry, of `max(|J|, |J_fd|)` (default `1e-5`).
    pub rel_tol: f64,
    /// Tolerance of `|F(y,0) + ∇U|` relative to the force scale (default `1e-5`).
    pub grad_tol: f64,
    /// Floor of the gradient check's force scale, in units of `S_y·max(1, |y|∞)` (default `1e-3`).
    pub gradient_floor: f64,
    /// Tolerance of `max|J − Jᵀ|` relative to the largest `|J|` entry (default `1e-8`).
    pub sym_tol: f64,
    /// Systems of more degrees of freedom than this are not checked (dense differences cost
    /// `O(n²)`; default 3000): [`check_force`] and [`check_model`] report `Check::Skipped`,
    /// [`check_model_samples`] returns an error.
    pub max_dofs: usize,
    /// At most this many `outside_pattern` entries are listed (default 20).
    pub max_listed: usize,
    /// Perturbation size of the random states of [`check_model_samples`], relative to the model's
    /// [`length_scale`] (default `0.2`).
    pub sample_scale: f64,
}

impl Default for JacobianCheckOptions {
    fn default() -> Self {
        JacobianCheckOptions {
            rel_step: 1e-6,
            abs_tol: 1e-6,
            rel_tol: 1e-5,
            grad_tol: 1e-5,
            gradient_floor: 1e-3,
            sym_tol: 1e-8,
            max_dofs: 3000,
            max_listed: 20,
            sample_scale: 0.2,
        }
    }
}

/// Which Jacobian an entry belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JacobianKind {
    /// `∂F/∂y`.
    Dfdy,
    /// `∂F/∂ẏ`.
    Dfdv,
}

impl JacobianKind {
    fn label(self) -> &'static str {
        match self {
            JacobianKind::Dfdy => "dF/dy",
            JacobianKind::Dfdv => "dF/dv",
        }
    }
}

/// One part of the check that failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Check {
    /// Some `∂F/∂y` entry is beyond tolerance.
    Dfdy,
    /// Some `∂F/∂ẏ` entry is beyond tolerance.
    Dfdv,
    /// The finite differences find entries where the declared pattern has no position.
    OutsidePattern,
    /// `F(y, 0, t) ≠ −∇U(y)`.
    Gradient,
    /// `∂F/∂y` is not symmetric at rest although the force has a potential.
    Symmetry,
    /// The force declares `symmetric()` but its Jacobians are not.
    DeclaredSymmetry,
    /// A deliberately inexact Jacobian breaks its own definition (`−J` not symmetric positive
    /// semi-definite although declared so).
    Definition,
    /// The force or its Jacobians are not finite at (or next to) the state.
    NotFinite,
    /// A `Force` contract is broken (`jacobians` left a slot unwritten, `add_force` overwrote).
    Contract,
    /// The input is inconsistent (vector lengths, pattern positions outside the system).
    Invalid,
    /// Not checked (too many degrees of freedom for dense differences).
    Skipped,
}

/// A Jacobian entry at a position the force did not declare.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Entry {
    pub matrix: JacobianKind,
    pub row: usize,
    pub col: usize,
    /// The finite-difference value found there.
    pub value: f64,
}

/// The entry with the largest `abs_error / tolerance` (passing or not), to start debugging from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WorstEntry {
    pub matrix: JacobianKind,
    pub row: usize,
    pub col: usize,
    /// The force's value (0 if the position is not in its pattern).
    pub analytic: f64,
    /// The finite-difference value it was compared with.
    pub fd: f64,
    pub abs_error: f64,
    pub tolerance: f64,
    /// `abs_error / tolerance`: above 1 fails.
    pub ratio: f64,
    /// Whether the position is in the declared pattern.
    pub in_pattern: bool,
    /// Whether `fd` is a one-sided difference (a kink of the force at the state).
    pub one_sided: bool,
    /// Which state of a sampled check (0: the initial or given state; `k`: [`sample_state`] `k`).
    pub state: usize,
}

/// The check of one deliberately inexact Jacobian against its own definition ([`Inexact`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InexactCheck {
    pub matrix: JacobianKind,
    /// What the force drops or clamps, and why.
    pub reason: String,
    /// Where it equals the exact derivative.
    pub exact_where: String,
    /// The checks run: `finite differences where exact`, and `negative semidefinite` when the
    /// definition says so.
    pub checks: Vec<&'static str>,
    /// Entries compared with finite differences (the force marked them exact at the state),
    /// summed over the states checked; their errors are in the report's `max_*_error_*`.
    pub compared_entries: usize,
    /// Entries not compared: a clamp active there, or a position outside the declared pattern
    /// (summed over the states checked).
    pub skipped_entries: usize,
    /// Compared entries beyond tolerance (the most at any one state).
    pub failing_entries: usize,
    /// For a negative semi-definite definition: `max |J − Jᵀ|` relative to the largest `|J|`.
    pub asymmetry: Option<f64>,
    /// For a negative semi-definite definition: the largest eigenvalue of `(J + Jᵀ)/2` (`≤ 0`
    /// when `−J` is PSD) relative to the Gershgorin bound `max_i Σ_j |J_ij|` of its spectrum.
    pub max_eigenvalue: Option<f64>,
    pub pass: bool,
}

impl InexactCheck {
    fn merge(&mut self, other: &InexactCheck) {
        self.compared_entries += other.compared_entries;
        self.skipped_entries += other.skipped_entries;
        self.failing_entries = self.failing_entries.max(other.failing_entries);
        self.asymmetry = opt_max(self.asymmetry, other.asymmetry);
        self.max_eigenvalue = opt_max(self.max_eigenvalue, other.max_eigenvalue);
        self.pass &= other.pass;
    }

    /// One line: the Jacobian, the reason, the checks and their outcome.
    pub fn summary(&self, force: &str) -> String {
        let mut parts = vec![format!(
            "finite differences where exact ({}): {} entries compared ({} beyond tolerance), {} skipped",
            self.exact_where, self.compared_entries, self.failing_entries, self.skipped_entries
        )];
        if let (Some(a), Some(e)) = (self.asymmetry, self.max_eigenvalue) {
            parts.push(format!(
                "−J symmetric positive semi-definite: asymmetry {a:.1e}, largest eigenvalue of J {e:.1e} (relative)"
            ));
        }
        format!(
            "{force}: {} is deliberately inexact ({}); checked against its definition: {}: {}",
            self.matrix.label(),
            self.reason,
            parts.join("; "),
            if self.pass { "pass" } else { "FAIL" }
        )
    }
}

/// The result of checking one force (or a model's total) at one state or over several.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ForceReport {
    pub name: String,
    /// The Jacobian scale `S` the absolute tolerance is relative to (largest over states).
    pub jacobian_scale: f64,
    pub max_abs_error_dfdy: f64,
    /// `max |J − J_fd| / max(|J|, |J_fd|, 1e-3·S)` over `∂F/∂y`.
    pub max_rel_error_dfdy: f64,
    pub max_abs_error_dfdv: f64,
    /// `max |J − J_fd| / max(|J|, |J_fd|, 1e-3·S)` over `∂F/∂ẏ`.
    pub max_rel_error_dfdv: f64,
    /// Entries beyond tolerance (for merged reports: the most at any one state).
    pub failing_entries: usize,
    /// Entries accepted as one-sided derivatives at a kink (for merged reports: the most at any one state).
    pub nonsmooth_entries: usize,
    /// Entries beyond tolerance at positions the pattern does not declare (at most `max_listed`).
    pub outside_pattern: Vec<Entry>,
    /// For forces with a potential: `max_j |F_j(y, 0) + ∂U/∂y_j| / force scale`.
    pub gradient_error: Option<f64>,
    /// For forces with a potential: `max |∂F/∂y − ∂F/∂yᵀ|` at `ẏ = 0`, relative to its largest entry.
    pub symmetry_error: Option<f64>,
    /// For forces that declare `symmetric()`: asymmetry of `∂F/∂y` and `∂F/∂ẏ` at the state, relative.
    pub declared_symmetry_error: Option<f64>,
    pub worst_entry: Option<WorstEntry>,
    /// The deliberately inexact Jacobians of the force and their checks (empty: both exact).
    pub inexact: Vec<InexactCheck>,
    /// The parts that failed; empty iff `pass`.
    pub failed: Vec<Check>,
    /// Details: unwritten slots, kinks, skipped checks, ...
    pub notes: Vec<String>,
    pub pass: bool,
}

impl ForceReport {
    fn new(name: &str) -> ForceReport {
        ForceReport {
            name: name.to_string(),
            jacobian_scale: 0.0,
            max_abs_error_dfdy: 0.0,
            max_rel_error_dfdy: 0.0,
            max_abs_error_dfdv: 0.0,
            max_rel_error_dfdv: 0.0,
            failing_entries: 0,
            nonsmooth_entries: 0,
            outside_pattern: Vec::new(),
            gradient_error: None,
            symmetry_error: None,
            declared_symmetry_error: None,
            worst_entry: None,
            inexact: Vec::new(),
            failed: Vec::new(),
            notes: Vec::new(),
            pass: true,
        }
    }

    fn fail(&mut self, check: Check) {
        if !self.failed.contains(&check) {
            self.failed.push(check);
        }
        self.pass = false;
    }

    fn note(&mut self, note: String) {
        push_note(&mut self.notes, note);
    }

    /// Fold the report of the same force at another state into this one (worst case of each).
    fn merge(&mut self, other: ForceReport, max_listed: usize) {
        self.jacobian_scale = nanmax(self.jacobian_scale, other.jacobian_scale);
        self.max_abs_error_dfdy = nanmax(self.max_abs_error_dfdy, other.max_abs_error_dfdy);
        self.max_rel_error_dfdy = nanmax(self.max_rel_error_dfdy, other.max_rel_error_dfdy);
        self.max_abs_error_dfdv = nanmax(self.max_abs_error_dfdv, other.max_abs_error_dfdv);
        self.max_rel_error_dfdv = nanmax(self.max_rel_error_dfdv, other.max_rel_error_dfdv);
        self.failing_entries = self.failing_entries.max(other.failing_entries);
        self.nonsmooth_entries = self.nonsmooth_entries.max(other.nonsmooth_entries);
        for e in other.outside_pattern {
            let same = |x: &Entry| (x.matrix, x.row, x.col) == (e.matrix, e.row, e.col);
            match self.outside_pattern.iter().position(same) {
                Some(k) => {
                    let kept = &mut self.outside_pattern[k];
                    kept.value = if within(e.value.abs(), kept.value.abs()) { kept.value } else { e.value };
                }
                None if self.outside_pattern.len() < max_listed => self.outside_pattern.push(e),
                None => {}
            }
        }
        self.gradient_error = opt_max(self.gradient_error, other.gradient_error);
        self.symmetry_error = opt_max(self.symmetry_error, other.symmetry_error);
        self.declared_symmetry_error = opt_max(self.declared_symmetry_error, other.declared_symmetry_error);
        if let Some(w) = other.worst_entry {
            if self.worst_entry.is_none_or(|s| rank(w.ratio) > rank(s.ratio)) {
                self.worst_entry = Some(w);
            }
        }
        for (a, b) in self.inexact.iter_mut().zip(&other.inexact) {
            a.merge(b);
        }
        for c in other.failed {
            self.fail(c);
        }
        for n in other.notes {
            if !self.notes.contains(&n) {
                self.note(n);
            }
        }
        self.pass &= other.pass;
    }

    fn set_state(&mut self, state: usize) {
        if let Some(w) = &mut self.worst_entry {
            w.state = state;
        }
    }
}

/// The result of checking every force of a model (and their total).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JacobianReport {
    pub model: String,
    pub ndof: usize,
    /// Number of states checked (1 for [`check_model`]).
    pub states_checked: usize,
    /// The seed of the random states ([`check_model_samples`]).
    pub seed: Option<u64>,
    /// One report per force, in the model's order.
    pub forces: Vec<ForceReport>,
    /// The sum of all forces, with the concatenated patterns (as the assembly sees it).
    pub total: ForceReport,
    pub notes: Vec<String>,
    pub pass: bool,
}

impl JacobianReport {
    fn merge(&mut self, other: JacobianReport, max_listed: usize) {
        self.states_checked += other.states_checked;
        for (a, b) in self.forces.iter_mut().zip(other.forces) {
            a.merge(b, max_listed);
        }
        self.total.merge(other.total, max_listed);
        for n in other.notes {
            if !self.notes.contains(&n) {
                push_note(&mut self.notes, n);
            }
        }
        self.pass &= other.pass;
    }
}

impl fmt::Display for ForceReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:<24} {}  dF/dy abs {:.2e} rel {:.2e}  dF/dv abs {:.2e} rel {:.2e}",
            self.name,
            if self.pass { "pass" } else { "FAIL" },
            self.max_abs_error_dfdy,
            self.max_rel_error_dfdy,
            self.max_abs_error_dfdv,
            self.max_rel_error_dfdv
        )?;
        if let Some(g) = self.gradient_error {
            write!(f, "  grad {g:.2e}")?;
        }
        if let Some(s) = self.symmetry_error {
            write!(f, "  sym {s:.2e}")?;
        }
        if let Some(s) = self.declared_symmetry_error {
            write!(f, "  declared-sym {s:.2e}")?;
        }
        if !self.failed.is_empty() {
            let failed: Vec<String> = self.failed.iter().map(|c| format!("{c:?}")).collect();
            write!(f, "\n    failed: {}", failed.join(", "))?;
        }
        if let Some(w) = &self.worst_entry {
            if !self.pass {
                write!(
                    f,
                    "\n    worst: {} ({}, {}) analytic {:.6e} fd {:.6e} (error {:.2e}, tolerance {:.2e}{}{}, state {})",
                    w.matrix.label(),
                    w.row,
                    w.col,
                    w.analytic,
                    w.fd,
                    w.abs_error,
                    w.tolerance,
                    if w.in_pattern { "" } else { ", not in pattern" },
                    if w.one_sided { ", one-sided" } else { "" },
                    w.state
                )?;
            }
        }
        for e in &self.outside_pattern {
            write!(f, "\n    outside pattern: {} ({}, {}) = {:.6e}", e.matrix.label(), e.row, e.col, e.value)?;
        }
        for c in &self.inexact {
            write!(f, "\n    inexact: {}", c.summary(&self.name))?;
        }
        for n in &self.notes {
            write!(f, "\n    note: {n}")?;
        }
        Ok(())
    }
}

impl fmt::Display for JacobianReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "Jacobian check of model '{}' ({} dofs, {} state{}): {}",
            self.model,
            self.ndof,
            self.states_checked,
            if self.states_checked == 1 { "" } else { "s" },
            if self.pass { "PASS" } else { "FAIL" }
        )?;
        for r in self.forces.iter().chain(std::iter::once(&self.total)) {
            writeln!(f, "  {r}")?;
        }
        for n in &self.notes {
            writeln!(f, "  note: {n}")?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// small numerical helpers

fn push_note(notes: &mut Vec<String>, note: String) {
    if notes.len() < MAX_NOTES {
        notes.push(note);
    } else if notes.len() == MAX_NOTES {
        notes.push("(further notes omitted)".to_string());
    }
}

/// `x ≤ tol`, false for NaN: a NaN error never passes.
fn within(x: f64, tol: f64) -> bool {
    x <= tol
}

/// `max` that propagates NaN (a NaN error must not disappear from a report).
fn nanmax(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

fn opt_max(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(nanmax(x, y)),
        (x, None) => x,
        (None, y) => y,
    }
}

/// Order ratios with NaN as the worst.
fn rank(r: f64) -> f64 {
    if r.is_nan() {
        f64::INFINITY
    } else {
        r
    }
}

fn norm_inf(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |m, v| nanmax(m, v.abs()))
}

/// `f = F(y, ẏ, t)` of this force alone.
fn eval(force: &dyn Force, y: &[f64], v: &[f64], t: f64, f: &mut [f64]) {
    f.iter_mut().for_each(|x| *x = 0.0);
    force.add_force(y, v, t, f);
}

/// The step for a variable of value `x` and the exactly representable difference `x₊ − x₋`.
fn steps(x: f64, rel_step: f64) -> (f64, f64, f64) {
    let eps = rel_step * x.abs().max(1.0);
    let (xp, xm) = (x + eps, x - eps);
    (xp, xm, xp - xm)
}

/// Analytic Jacobian as sorted columns `(row, value, exact)`, duplicate positions summed (and
/// their `exact` flags, from the slots' mask, combined: exact only if every slot is).
fn analytic_columns(
    n: usize,
    pattern: &[(usize, usize)],
    values: &[f64],
    exact: &[bool],
) -> Vec<Vec<(usize, f64, bool)>> {
    let mut cols: Vec<Vec<(usize, f64, bool)>> = vec![Vec::new(); n];
    for ((&(r, c), &x), &e) in pattern.iter().zip(values).zip(exact) {
        cols[c].push((r, x, e));
    }
    for col in &mut cols {
        col.sort_by_key(|e| e.0);
        col.dedup_by(|later, first| {
            if later.0 == first.0 {
                first.1 += later.1;
                first.2 &= later.2;
                true
            } else {
                false
            }
        });
    }
    cols
}

/// For a Jacobian whose definition says `−J` is symmetric positive semi-definite: its
/// asymmetry relative to its largest entry, and the largest eigenvalue of `(J + Jᵀ)/2` over the
/// rows and columns the pattern touches, relative to the Gershgorin bound `max_i Σ_j |J_ij|`.
fn semidefinite_check(pattern: &[(usize, usize)], values: &[f64]) -> (f64, f64) {
    let (asym, scale) = asymmetry(pattern, values);
    let mut index: HashMap<usize, usize> = HashMap::new();
    for &(r, c) in pattern {
        let k = index.len();
        index.entry(r).or_insert(k);
        let k = index.len();
        index.entry(c).or_insert(k);
    }
    let m = index.len();
    if m == 0 {
        return (0.0, 0.0);
    }
    let mut a = nalgebra::DMatrix::<f64>::zeros(m, m);
    for (&(r, c), &x) in pattern.iter().zip(values) {
        a[(index[&r], index[&c])] += x;
    }
    let bound = (0..m).map(|i| a.row(i).iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, nanmax);
    if !bound.is_finite() {
        return (f64::NAN, f64::NAN);
    }
    let sym = 0.5 * (&a + a.transpose());
    let largest = nalgebra::SymmetricEigen::new(sym).eigenvalues.iter().fold(f64::NEG_INFINITY, |m, &l| nanmax(m, l));
    (relative(asym, scale), relative(largest, bound))
}

/// Largest `|A_rc − A_cr|` and largest `|A_rc|` of a pattern with values (duplicates summed).
fn asymmetry(pattern: &[(usize, usize)], values: &[f64]) -> (f64, f64) {
    let mut map: HashMap<(usize, usize), f64> = HashMap::with_capacity(pattern.len());
    for (&p, &x) in pattern.iter().zip(values) {
        *map.entry(p).or_insert(0.0) += x;
    }
    let mut worst = 0.0f64;
    let mut scale = 0.0f64;
    for (&(r, c), &x) in &map {
        scale = nanmax(scale, x.abs());
        let xt = map.get(&(c, r)).copied().unwrap_or(0.0);
        worst = nanmax(worst, (x - xt).abs());
    }
    (worst, scale)
}

fn relative(err: f64, scale: f64) -> f64 {
    if scale > 0.0 {
        err / scale
    } else {
        err
    }
}

// ---------------------------------------------------------------------------------------------
// finite differences

struct FdEntry {
    row: usize,
    central: f64,
    forward: f64,
    backward: f64,
}

/// Set component `j` of `y` or of `ẏ`.
fn perturb(kind: JacobianKind, y: &mut [f64], v: &mut [f64], j: usize, value: f64) {
    match kind {
        JacobianKind::Dfdy => y[j] = value,
        JacobianKind::Dfdv => v[j] = value,
    }
}

/// One column of a finite-difference Jacobian: its nonzero entries and its round-off estimate.
struct FdColumn {
    entries: Vec<FdEntry>,
    noise: f64,
}

/// Dense central (and one-sided) differences of `F` in `y` or in `ẏ`, stored by nonzero entries.
/// `f_mid` is `F(y, ẏ, t)`. Sets `nonfinite` if `F` is not finite at a perturbed state.
#[allow(clippy::too_many_arguments)]
fn fd_jacobian(
    force: &dyn Force,
    y: &[f64],
    v: &[f64],
    t: f64,
    f_mid: &[f64],
    kind: JacobianKind,
    rel_step: f64,
    nonfinite: &mut bool,
) -> Vec<FdColumn> {
    let n = y.len();
    let mut yp = y.to_vec();
    let mut vp = v.to_vec();
    let mut fp = vec![0.0; n];
    let mut fm = vec![0.0; n];
    let mid_norm = norm_inf(f_mid);
    let mut cols = Vec::with_capacity(n);
    for j in 0..n {
        let x = match kind {
            JacobianKind::Dfdy => y[j],
            JacobianKind::Dfdv => v[j],
        };
        let (xp, xm, h) = steps(x, rel_step);
        perturb(kind, &mut yp, &mut vp, j, xp);
        eval(force, &yp, &vp, t, &mut fp);
        perturb(kind, &mut yp, &mut vp, j, xm);
        eval(force, &yp, &vp, t, &mut fm);
        perturb(kind, &mut yp, &mut vp, j, x);
        let fmax = nanmax(nanmax(norm_inf(&fp), norm_inf(&fm)), mid_norm);
        if !fmax.is_finite() {
            *nonfinite = true;
        }
        let (hp, hm) = (xp - x, x - xm);
        let entries = (0..n)
            .filter_map(|i| {
                let (dc, df, db) = (fp[i] - fm[i], fp[i] - f_mid[i], f_mid[i] - fm[i]);
                (dc != 0.0 || df != 0.0 || db != 0.0).then(|| FdEntry {
                    row: i,
                    central: dc / h,
                    forward: df / hp,
                    backward: db / hm,
                })
            })
            .collect();
        cols.push(FdColumn { entries, noise: NOISE_FACTOR * UNIT_ROUNDOFF * fmax / h });
    }
    cols
}

/// The comparison of one analytic Jacobian with its finite differences.
#[derive(Default)]
struct MatrixCheck {
    max_abs: f64,
    max_rel: f64,
    /// Entries compared, and entries skipped (an inexact Jacobian: not exact there).
    compared: usize,
    skipped: usize,
    failing: usize,
    nonsmooth: usize,
    outside: Vec<Entry>,
    worst: Option<WorstEntry>,
}

/// Compare an analytic Jacobian with its finite differences entry by entry; for a deliberately
/// inexact one (`inexact`), only at the positions marked exact (outside its pattern: skipped).
fn compare(
    kind: JacobianKind,
    analytic: &[Vec<(usize, f64, bool)>],
    fd: &[FdColumn],
    scale: f64,
    opts: &JacobianCheckOptions,
    inexact: bool,
) -> MatrixCheck {
    let mut mc = MatrixCheck::default();
    for (col, (acol, fcol)) in analytic.iter().zip(fd).enumerate() {
        let (mut a, mut b) = (0, 0);
        while a < acol.len() || b < fcol.entries.len() {
            let ra = acol.get(a).map_or(usize::MAX, |e| e.0);
            let rb = fcol.entries.get(b).map_or(usize::MAX, |e| e.row);
            let row = ra.min(rb);
            let (j, in_pattern, exact) = if ra == row {
                a += 1;
                (acol[a - 1].1, true, acol[a - 1].2)
            } else {
                (0.0, false, !inexact)
            };
            let (c, fw, bw) = if rb == row {
                b += 1;
                let e = &fcol.entries[b - 1];
                (e.central, e.forward, e.backward)
            } else {
                (0.0, 0.0, 0.0)
            };
            if !exact {
                mc.skipped += 1;
                continue;
            }
            mc.compared += 1;

            let err = (j - c).abs();
            let tol = opts.abs_tol * scale + opts.rel_tol * j.abs().max(c.abs()) + fcol.noise;
            let (mut used_fd, mut used_err, mut used_tol, mut one_sided) = (c, err, tol, false);
            let mut ok = err <= tol;
            if !ok && err.is_finite() {
                // a kink within ε of the state: the one-sided derivatives differ
                let tol1 = ONE_SIDED_FACTOR * tol;
                if (fw - bw).abs() > tol1 {
                    let (ef, eb) = ((j - fw).abs(), (j - bw).abs());
                    let (e1, f1) = if ef <= eb { (ef, fw) } else { (eb, bw) };
                    if e1 <= tol1 {
                        ok = true;
                        mc.nonsmooth += 1;
                        (used_fd, used_err, used_tol, one_sided) = (f1, e1, tol1, true);
                    }
                }
            }
            let denom = j.abs().max(used_fd.abs()).max(1e-3 * scale);
            let rel = if used_err == 0.0 { 0.0 } else { used_err / denom };
            mc.max_abs = nanmax(mc.max_abs, used_err);
            mc.max_rel = nanmax(mc.max_rel, rel);
            if !ok {
                mc.failing += 1;
                if !in_pattern && mc.outside.len() < opts.max_listed {
                    mc.outside.push(Entry { matrix: kind, row, col, value: c });
                }
            }
            let ratio = if used_err == 0.0 {
                0.0
            } else if used_tol > 0.0 {
                used_err / used_tol
            } else {
                f64::INFINITY
            };
            if ratio > 0.0 && mc.worst.is_none_or(|w| rank(ratio) > rank(w.ratio)) {
                mc.worst = Some(WorstEntry {
                    matrix: kind,
                    row,
                    col,
                    analytic: j,
                    fd: used_fd,
                    abs_error: used_err,
                    tolerance: used_tol,
                    ratio,
                    in_pattern,
                    one_sided,
                    state: 0,
                });
            }
        }
    }
    mc
}

/// `F(y, 0, t) + ∇U(y)` with `∇U` by central differences: `(relative error, pass)`.
fn gradient_check(
    force: &dyn Force,
    y: &[f64],
    t: f64,
    s_y0: f64,
    opts: &JacobianCheckOptions,
) -> std::result::Result<(f64, bool), String> {
    let n = y.len();
    let zeros = vec![0.0; n];
    let mut f0 = vec![0.0; n];
    eval(force, y, &zeros, t, &mut f0);
    let mut yp = y.to_vec();
    let mut g = vec![0.0; n];
    let mut allowance = vec![0.0; n];
    for j in 0..n {
        let x = y[j];
        let (xp, xm, h) = steps(x, opts.rel_step);
        yp[j] = xp;
        let up = force.potential(&yp);
        yp[j] = xm;
        let um = force.potential(&yp);
        yp[j] = x;
        let (Some(up), Some(um)) = (up, um) else {
            return Err(format!("potential is defined at the state but not at y ± ε·e_{j}"));
        };
        g[j] = (up - um) / h;
        allowance[j] = NOISE_FACTOR * UNIT_ROUNDOFF * up.abs().max(um.abs()) / h + 0.5 * h * s_y0;
    }
    let floor = opts.gradient_floor * s_y0 * norm_inf(y).max(1.0);
    let mut fscale = nanmax(nanmax(norm_inf(&f0), norm_inf(&g)), floor);
    if fscale == 0.0 {
        fscale = 1.0;
    }
    let mut worst = 0.0f64;
    let mut pass = true;
    for j in 0..n {
        let e = (f0[j] + g[j]).abs();
        worst = nanmax(worst, e);
        pass &= e <= opts.grad_tol * fscale + allowance[j];
    }
    Ok((worst / fscale, pass))
}

// ---------------------------------------------------------------------------------------------
// the checks

fn inexact_part(e: &Exactness) -> Option<&Inexact> {
    match e {
        Exactness::Exact => None,
        Exactness::Inexact(d) => Some(d),
    }
}

/// Check one force's Jacobians (and potential, and symmetry) at `(y, ẏ, t)` in a system of `n`
/// degrees of freedom. Never panics on a wrong force: every problem is in the report.
pub fn check_force(
    force: &dyn Force,
    n: usize,
    y: &[f64],
    v: &[f64],
    t: f64,
    opts: &JacobianCheckOptions,
) -> ForceReport {
    let mut r = ForceReport::new(force.name());
    if y.len() != n || v.len() != n {
        r.fail(Check::Invalid);
        r.note(format!("state lengths y {} and v {} differ from the {n} degrees of freedom", y.len(), v.len()));
        return r;
    }
    if n > opts.max_dofs {
        r.fail(Check::Skipped);
        r.note(format!(
            "not checked: {n} degrees of freedom exceed the dense finite-difference limit max_dofs = {}",
            opts.max_dofs
        ));
        return r;
    }

    let (mut py, mut pv) = (Vec::new(), Vec::new());
    force.jacobian_pattern(&mut py, &mut pv);
    for (kind, p) in [(JacobianKind::Dfdy, &py), (JacobianKind::Dfdv, &pv)] {
        if let Some(&(row, col)) = p.iter().find(|&&(row, col)| row >= n || col >= n) {
            r.fail(Check::Invalid);
            r.note(format!("{} pattern position ({row}, {col}) lies outside the {n}×{n} system", kind.label()));
        }
    }
    if !r.pass {
        return r;
    }

    // analytic Jacobians; NaN pre-fill exposes slots `jacobians` does not write
    let (mut jy, mut jv) = (vec![f64::NAN; py.len()], vec![f64::NAN; pv.len()]);
    force.jacobians(y, v, t, &mut jy, &mut jv);
    for (kind, p, vals) in [(JacobianKind::Dfdy, &py, &jy), (JacobianKind::Dfdv, &pv, &jv)] {
        let bad: Vec<usize> = (0..vals.len()).filter(|&k| !vals[k].is_finite()).collect();
        if let Some(&k) = bad.first() {
            r.fail(Check::NotFinite);
            r.note(format!(
                "{}: {} of {} values not finite after jacobians() (first: slot {k}, position {:?}); unwritten slots show as NaN",
                kind.label(),
                bad.len(),
                vals.len(),
                p[k]
            ));
        }
    }

    // the force at the state, and the `add_force` adds-not-overwrites contract
    let mut f_mid = vec![0.0; n];
    eval(force, y, v, t, &mut f_mid);
    let mut shifted = vec![1.0; n];
    force.add_force(y, v, t, &mut shifted);
    let fnorm = norm_inf(&f_mid);
    if let Some(i) = (0..n).find(|&i| !within((shifted[i] - 1.0 - f_mid[i]).abs(), 1e-8 * (1.0 + fnorm))) {
        if fnorm.is_finite() {
            r.fail(Check::Contract);
            r.note(format!(
                "add_force must add into f: with f = 1 beforehand, f[{i}] became {:e} instead of 1 + {:e}",
                shifted[i], f_mid[i]
            ));
        }
    }

    let mut nonfinite = !fnorm.is_finite();
    let fdy = fd_jacobian(force, y, v, t, &f_mid, JacobianKind::Dfdy, opts.rel_step, &mut nonfinite);
    let fdv = fd_jacobian(force, y, v, t, &f_mid, JacobianKind::Dfdv, opts.rel_step, &mut nonfinite);
    if nonfinite {
        r.fail(Check::NotFinite);
        r.note("the force is not finite at or next to the state".to_string());
    }

    // deliberately inexact Jacobians: compared only where the force marks them exact
    let exactness = force.jacobian_exactness();
    let (mut my, mut mv) = (vec![true; py.len()], vec![true; pv.len()]);
    if !exactness.is_exact() {
        force.exact_slots(y, v, t, &mut my, &mut mv);
    }
    let (iy, iv) = (inexact_part(&exactness.dfdy), inexact_part(&exactness.dfdv));
    if iy.is_none() {
        my.fill(true);
    }
    if iv.is_none() {
        mv.fill(true);
    }
    let ay = analytic_columns(n, &py, &jy, &my);
    let av = analytic_columns(n, &pv, &jv, &mv);
    let mut scale = 0.0f64;
    for col in ay.iter().chain(&av) {
        scale = col.iter().fold(scale, |s, e| s.max(e.1.abs()));
    }
    for col in fdy.iter().chain(&fdv) {
        scale = col.entries.iter().fold(scale, |s, e| s.max(e.central.abs()));
    }
    if scale == 0.0 || !scale.is_finite() {
        scale = 1.0;
    }
    r.jacobian_scale = scale;

    let cy = compare(JacobianKind::Dfdy, &ay, &fdy, scale, opts, iy.is_some());
    let cv = compare(JacobianKind::Dfdv, &av, &fdv, scale, opts, iv.is_some());
    for (kind, def, mc, p, vals) in [(JacobianKind::Dfdy, iy, &cy, &py, &jy), (JacobianKind::Dfdv, iv, &cv, &pv, &jv)] {
        let Some(def) = def else { continue };
        let mut check = InexactCheck {
            matrix: kind,
            reason: def.reason.clone(),
            exact_where: def.exact_where.clone(),
            checks: vec!["finite differences where exact"],
            compared_entries: mc.compared,
            skipped_entries: mc.skipped,
            failing_entries: mc.failing,
            asymmetry: None,
            max_eigenvalue: None,
            pass: mc.failing == 0,
        };
        if def.negative_semidefinite {
            check.checks.push("negative semidefinite");
            let (asym, largest) = semidefinite_check(p, vals);
            check.asymmetry = Some(asym);
            check.max_eigenvalue = Some(largest);
            if !(within(asym, opts.sym_tol) && within(largest, opts.sym_tol)) {
                check.pass = false;
                r.fail(Check::Definition);
            }
        }
        r.inexact.push(check);
    }
    r.max_abs_error_dfdy = cy.max_abs;
    r.max_rel_error_dfdy = cy.max_rel;
    r.max_abs_error_dfdv = cv.max_abs;
    r.max_rel_error_dfdv = cv.max_rel;
    r.failing_entries = cy.failing + cv.failing;
    r.nonsmooth_entries = cy.nonsmooth + cv.nonsmooth;
    if cy.failing > 0 {
        r.fail(Check::Dfdy);
    }
    if cv.failing > 0 {
        r.fail(Check::Dfdv);
    }
    r.worst_entry = match (cy.worst, cv.worst) {
        (Some(a), Some(b)) => Some(if rank(b.ratio) > rank(a.ratio) { b } else { a }),
        (a, b) => a.or(b),
    };
    r.outside_pattern = cy.outside;
    r.outside_pattern.extend(cv.outside);
    r.outside_pattern.truncate(opts.max_listed);
    if !r.outside_pattern.is_empty() {
        r.fail(Check::OutsidePattern);
    }
    if r.nonsmooth_entries > 0 {
        r.note(format!(
            "{} entries match a one-sided derivative only (the force has a kink within ε of the state)",
            r.nonsmooth_entries
        ));
    }

    // conservative forces: F(y, 0) = −∇U and a symmetric ∂F/∂y at rest
    if force.potential(y).is_some() {
        let zeros = vec![0.0; n];
        let (mut jy0, mut jv0) = (vec![f64::NAN; py.len()], vec![f64::NAN; pv.len()]);
        force.jacobians(y, &zeros, t, &mut jy0, &mut jv0);
        let (asym, s_y0) = asymmetry(&py, &jy0);
        let sym = relative(asym, s_y0);
        r.symmetry_error = Some(sym);
        if !within(sym, opts.sym_tol) {
            r.fail(Check::Symmetry);
        }
        // the stiffness scale around y: analytic at rest and all differences in y (one-sided
        // ones included, so a kink at y does not hide the stiffness on its other side)
        let mut s_y = if s_y0.is_finite() { s_y0 } else { 0.0 };
        for col in &fdy {
            for e in &col.entries {
                for x in [e.central, e.forward, e.backward] {
                    if x.is_finite() {
                        s_y = s_y.max(x.abs());
                    }
                }
            }
        }
        match gradient_check(force, y, t, s_y, opts) {
            Ok((err, pass)) => {
                r.gradient_error = Some(err);
                if !pass {
                    r.fail(Check::Gradient);
                }
            }
            Err(why) => {
                r.fail(Check::Gradient);
                r.note(why);
            }
        }
    }

    // forces that let the solvers assume symmetry
    if force.symmetric() {
        let (ay_asym, ay_scale) = asymmetry(&py, &jy);
        let (av_asym, av_scale) = asymmetry(&pv, &jv);
        let e = nanmax(relative(ay_asym, ay_scale), relative(av_asym, av_scale));
        r.declared_symmetry_error = Some(e);
        if !within(e, opts.sym_tol) {
            r.fail(Check::DeclaredSymmetry);
        }
    }
    r
}

/// All forces of a model, summed, with their patterns concatenated (the assembly's view).
struct Total<'a> {
    forces: &'a [Box<dyn Force>],
    lens: Vec<(usize, usize)>,
}

impl<'a> Total<'a> {
    fn new(forces: &'a [Box<dyn Force>]) -> Total<'a> {
        let lens = forces
            .iter()
            .map(|f| {
                let (mut a, mut b) = (Vec::new(), Vec::new());
                f.jacobian_pattern(&mut a, &mut b);
                (a.len(), b.len())
            })
            .collect();
        Total { forces, lens }
    }
}

impl Force for Total<'_> {
    fn name(&self) -> &str {
        "total"
    }
    fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
        for f in self.forces {
            f.jacobian_pattern(dfdy, dfdv);
        }
    }
    fn add_force(&self, y: &[f64], v: &[f64], t: f64, f: &mut [f64]) {
        for force in self.forces {
            force.add_force(y, v, t, f);
        }
    }
    fn jacobians(&self, y: &[f64], v: &[f64], t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
        let (mut oy, mut ov) = (0, 0);
        for (force, &(ly, lv)) in self.forces.iter().zip(&self.lens) {
            force.jacobians(y, v, t, &mut dfdy[oy..oy + ly], &mut dfdv[ov..ov + lv]);
            oy += ly;
            ov += lv;
        }
    }
    fn potential(&self, y: &[f64]) -> Option<f64> {
        self.forces.iter().map(|f| f.potential(y)).sum()
    }
    fn symmetric(&self) -> bool {
        self.forces.iter().all(|f| f.symmetric())
    }
    /// Inexact where some force's is (no definiteness claimed for the sum); exact where every
    /// force's entries are.
    fn jacobian_exactness(&self) -> JacobianExactness {
        let sum = |pick: fn(&JacobianExactness) -> &Exactness| {
            let names: Vec<&str> = self
                .forces
                .iter()
                .filter(|f| *pick(&f.jacobian_exactness()) != Exactness::Exact)
                .map(|f| f.name())
                .collect();
            if names.is_empty() {
                Exactness::Exact
            } else {
                Inexact::exactness(
                    &format!("the sum holds the inexact Jacobians of: {}", names.join(", ")),
                    false,
                    "where every force's is",
                )
            }
        };
        JacobianExactness { dfdy: sum(|e| &e.dfdy), dfdv: sum(|e| &e.dfdv) }
    }
    fn exact_slots(&self, y: &[f64], v: &[f64], t: f64, dfdy: &mut [bool], dfdv: &mut [bool]) {
        let (mut oy, mut ov) = (0, 0);
        for (force, &(ly, lv)) in self.forces.iter().zip(&self.lens) {
            let e = force.jacobian_exactness();
            let (my, mv) = (&mut dfdy[oy..oy + ly], &mut dfdv[ov..ov + lv]);
            if !e.is_exact() {
                force.exact_slots(y, v, t, my, mv);
            }
            if e.dfdy == Exactness::Exact {
                my.fill(true);
            }
            if e.dfdv == Exactness::Exact {
                mv.fill(true);
            }
            oy += ly;
            ov += lv;
        }
    }
}

/// One note per deliberately inexact Jacobian of the model's forces: which, why, and how its
/// definition was checked.
fn add_inexact_notes(report: &mut JacobianReport) {
    for f in &report.forces {
        for c in &f.inexact {
            push_note(&mut report.notes, c.summary(&f.name));
        }
    }
}

/// Check every force of `model` and their total at `(y, ẏ, t)`.
pub fn check_model(model: &Model, y: &[f64], v: &[f64], t: f64, opts: &JacobianCheckOptions) -> JacobianReport {
    let mut report = check_model_at(model, y, v, t, opts);
    add_inexact_notes(&mut report);
    report
}

fn check_model_at(model: &Model, y: &[f64], v: &[f64], t: f64, opts: &JacobianCheckOptions) -> JacobianReport {
    let n = model.ndof();
    let mut notes = Vec::new();
    if n > opts.max_dofs {
        notes.push(format!(
            "model has {n} degrees of freedom, above the dense finite-difference limit max_dofs = {}: not checked",
            opts.max_dofs
        ));
    }
    let forces: Vec<ForceReport> = model.forces.iter().map(|f| check_force(f.as_ref(), n, y, v, t, opts)).collect();
    let total = check_force(&Total::new(&model.forces), n, y, v, t, opts);
    let pass = forces.iter().all(|r| r.pass) && total.pass;
    JacobianReport { model: model.name.clone(), ndof: n, states_checked: 1, seed: None, forces, total, notes, pass }
}

// ---------------------------------------------------------------------------------------------
// random states

/// SplitMix64 (Steele, Lea & Flood 2014): tiny, fast, and good enough to pick test states.
#[derive(Debug, Clone)]
pub(crate) struct SplitMix64(u64);

impl SplitMix64 {
    pub(crate) fn new(seed: u64) -> SplitMix64 {
        SplitMix64(seed)
    }
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[0, 1)`.
    pub(crate) fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Uniform in `[−1, 1)`.
    pub(crate) fn symmetric(&mut self) -> f64 {
        2.0 * self.uniform() - 1.0
    }
}

/// The model's length scale: the shortest distance, in the initial state, between two distinct
/// nodes that some force couples (an off-diagonal `∂F/∂y` position); if there is none (one-dof
/// models, forces on single nodes), the largest `|y0_i|`, or 1 if that is zero.
pub fn length_scale(model: &Model) -> f64 {
    let d = model.dofs_per_node.max(1);
    let y0 = &model.y0;
    let nodes = y0.len() / d;
    let (mut py, mut pv) = (Vec::new(), Vec::new());
    for f in &model.forces {
        f.jacobian_pattern(&mut py, &mut pv);
    }
    let mut shortest = f64::INFINITY;
    for &(r, c) in &py {
        let (a, b) = (r / d, c / d);
        if a == b || a >= nodes || b >= nodes {
            continue;
        }
        let dist = (0..d).map(|k| (y0[a * d + k] - y0[b * d + k]).powi(2)).sum::<f64>().sqrt();
        if dist > 0.0 && dist < shortest {
            shortest = dist;
        }
    }
    if shortest.is_finite() {
        return shortest;
    }
    let m = norm_inf(y0);
    if m > 0.0 && m.is_finite() {
        m
    } else {
        1.0
    }
}

/// A random state near the initial one: `y = y0 + scale·ℓ·ξ`, `ẏ = ẏ0 + ℓ·η` (per second) with
/// `ℓ` the model's [`length_scale`] and `ξ, η` uniform in `[−1, 1)` per component. Fixed degrees
/// of freedom keep their initial value and velocity (as in any integrated state). Deterministic
/// for a seed.
pub fn random_state(model: &Model, seed: u64, scale: f64) -> (Vec<f64>, Vec<f64>) {
    let l = length_scale(model);
    let mut rng = SplitMix64::new(seed);
    let n = model.ndof();
    let mut y = model.y0.clone();
    let mut v = model.v0.clone();
    for i in 0..n {
        let (xi, eta) = (rng.symmetric(), rng.symmetric());
        if !model.fixed.get(i).copied().unwrap_or(false) {
            y[i] += scale * l * xi;
            v[i] += l * eta;
        }
    }
    (y, v)
}

/// State `k` of [`check_model_samples`]: `k = 0` is the initial state at `t = 0`; `k ≥ 1` is a
/// [`random_state`] with a seed derived from `(seed, k)` at a random time in `[0, 1)`.
pub fn sample_state(model: &Model, seed: u64, k: usize, scale: f64) -> (Vec<f64>, Vec<f64>, f64) {
    if k == 0 {
        return (model.y0.clone(), model.v0.clone(), 0.0);
    }
    let mut mix = SplitMix64::new(seed ^ (k as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
    let state_seed = mix.next_u64();
    let t = mix.uniform();
    let (y, v) = random_state(model, state_seed, scale);
    (y, v, t)
}

/// [`check_model`] at the initial state and at `samples` random states ([`sample_state`] with
/// `opts.sample_scale`), keeping the worst case of every number (`worst_entry.state` tells which
/// state it came from). This backs `pbm check-jacobian --samples N`.
///
/// Refuses (with [`PbmError::InvalidSetting`]) models of more than `opts.max_dofs` degrees of
/// freedom, for which dense differences are too slow, and options that are not positive and
/// finite where they must be. A check that runs and finds errors is `Ok` with `pass == false`.
pub fn check_model_samples(
    model: &Model,
    samples: usize,
    seed: u64,
    opts: &JacobianCheckOptions,
) -> Result<JacobianReport> {
    validate(opts)?;
    let n = model.ndof();
    if n > opts.max_dofs {
        return Err(PbmError::InvalidSetting {
            what: "the model size for a dense finite-difference Jacobian check",
            requirement: "at most JacobianCheckOptions::max_dofs degrees of freedom",
            value: format!(
                "{n} dofs, max_dofs = {}; check a smaller instance, e.g. --param n=4: the physics per element is the same",
                opts.max_dofs
            ),
        });
    }
    let mut merged: Option<JacobianReport> = None;
    for k in 0..=samples {
        let (y, v, t) = sample_state(model, seed, k, opts.sample_scale);
        let mut rep = check_model_at(model, &y, &v, t, opts);
        rep.forces.iter_mut().for_each(|r| r.set_state(k));
        rep.total.set_state(k);
        match &mut merged {
            None => merged = Some(rep),
            Some(m) => m.merge(rep, opts.max_listed),
        }
    }
    let mut rep = merged.expect("at least the initial state is checked");
    rep.seed = Some(seed);
    add_inexact_notes(&mut rep);
    Ok(rep)
}

fn validate(opts: &JacobianCheckOptions) -> Result<()> {
    let positive = [("the finite-difference step rel_step", opts.rel_step)];
    for (what, x) in positive {
        if !x.is_finite() || x <= 0.0 {
            return Err(PbmError::InvalidSetting { what, requirement: "positive and finite", value: x.to_string() });
        }
    }
    let nonneg = [
        ("the tolerance abs_tol", opts.abs_tol),
        ("the tolerance rel_tol", opts.rel_tol),
        ("the tolerance grad_tol", opts.grad_tol),
        ("the tolerance sym_tol", opts.sym_tol),
        ("the gradient floor", opts.gradient_floor),
        ("the sample scale", opts.sample_scale),
    ];
    for (what, x) in nonneg {
        if !x.is_finite() || x < 0.0 {
            return Err(PbmError::InvalidSetting {
                what,
                requirement: "non-negative and finite",
                value: x.to_string(),
            });
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::mass::LumpedMass;
    use crate::physics::forces::gravity::Gravity;
    use crate::physics::forces::linear::LinearSpring;
    use crate::physics::forces::spring::{End, Spring, Springs};
    use nalgebra::{Matrix3, Vector3};

    fn opts() -> JacobianCheckOptions {
        JacobianCheckOptions::default()
    }

    /// Two free particles and a fixed anchor, joined by two springs, in a generic (non-axis-aligned)
    /// configuration; with damping `c`.
    fn two_springs(k: f64, c: f64) -> Springs {
        Springs::new(
            "springs",
            vec![
                Spring { a: End::Particle(0), b: End::Fixed([0.05, -0.02, 0.01]), k, rest: 0.1, damping: c },
                Spring { a: End::Particle(3), b: End::Particle(0), k: 2.0 * k, rest: 0.12, damping: 0.5 * c },
            ],
        )
    }

    fn generic_state(seed: u64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = SplitMix64::new(seed);
        let base = [0.11, 0.03, -0.04, 0.2, 0.09, -0.1];
        let y = base.iter().map(|b| b + 0.03 * rng.symmetric()).collect();
        let v = (0..6).map(|_| rng.symmetric()).collect();
        (y, v)
    }

    /// Springs whose `∂F/∂x` keeps only the material term `−k·d̂d̂ᵀ` (drops the geometric
    /// stiffness `−k·(1 − L/ℓ)·(I − d̂d̂ᵀ)` and the damping term): a classic bug.
    struct NoGeometricStiffness(Springs);

    impl Force for NoGeometricStiffness {
        fn name(&self) -> &str {
            "springs without geometric stiffness"
        }
        fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
            self.0.jacobian_pattern(dfdy, dfdv)
        }
        fn add_force(&self, y: &[f64], v: &[f64], t: f64, f: &mut [f64]) {
            self.0.add_force(y, v, t, f)
        }
        fn jacobians(&self, y: &[f64], v: &[f64], t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
            self.0.jacobians(y, v, t, dfdy, dfdv); // for ∂F/∂ẏ; ∂F/∂y is overwritten below
            let pos = |e: End| match e {
                End::Particle(i) => Vector3::new(y[i], y[i + 1], y[i + 2]),
                End::Fixed(p) => Vector3::from(p),
            };
            let mut k = 0;
            for s in self.0.springs() {
                let d = pos(s.a) - pos(s.b);
                let n = d / d.norm();
                let kx: Matrix3<f64> = -s.k * n * n.transpose();
                let ends: Vec<f64> = [(s.a, 1.0), (s.b, -1.0)]
                    .iter()
                    .filter(|(e, _)| matches!(e, End::Particle(_)))
                    .map(|&(_, sg)| sg)
                    .collect();
                for &sp in &ends {
                    for &sq in &ends {
                        for c in 0..3 {
                            for r in 0..3 {
                                dfdy[k] = sp * sq * kx[(r, c)];
                                k += 1;
                            }
                        }
                    }
                }
            }
        }
        fn potential(&self, y: &[f64]) -> Option<f64> {
            self.0.potential(y)
        }
        fn symmetric(&self) -> bool {
            self.0.symmetric()
        }
    }

    /// Correct values, but the pattern (and the values) omit one position.
    struct OmitsEntry {
        inner: Springs,
        omit: (usize, usize),
    }

    impl Force for OmitsEntry {
        fn name(&self) -> &str {
            "springs with an entry missing"
        }
        fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
            let (mut py, mut pv) = (Vec::new(), Vec::new());
            self.inner.jacobian_pattern(&mut py, &mut pv);
            dfdy.extend(py.into_iter().filter(|&p| p != self.omit));
            dfdv.extend(pv);
        }
        fn add_force(&self, y: &[f64], v: &[f64], t: f64, f: &mut [f64]) {
            self.inner.add_force(y, v, t, f)
        }
        fn jacobians(&self, y: &[f64], v: &[f64], t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
            let (mut py, mut pv) = (Vec::new(), Vec::new());
            self.inner.jacobian_pattern(&mut py, &mut pv);
            let mut full = vec![0.0; py.len()];
            self.inner.jacobians(y, v, t, &mut full, dfdv);
            let kept: Vec<f64> = py.iter().zip(&full).filter(|(p, _)| **p != self.omit).map(|(_, &x)| x).collect();
            dfdy.copy_from_slice(&kept);
        }
        fn potential(&self, y: &[f64]) -> Option<f64> {
            self.inner.potential(y)
        }
    }

    /// `F = −k·y + a·(−y₁, y₀)`: a restoring force plus a circulating (non-conservative) part,
    /// with correct Jacobians but claiming the potential `½k|y|²` of the restoring part only.
    struct Swirl {
        k: f64,
        a: f64,
        claims_symmetric: bool,
    }

    impl Force for Swirl {
        fn name(&self) -> &str {
            "swirl"
        }
        fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, _dfdv: &mut Vec<(usize, usize)>) {
            dfdy.extend([(0, 0), (1, 0), (0, 1), (1, 1)]);
        }
        fn add_force(&self, y: &[f64], _v: &[f64], _t: f64, f: &mut [f64]) {
            f[0] += -self.k * y[0] - self.a * y[1];
            f[1] += -self.k * y[1] + self.a * y[0];
        }
        fn jacobians(&self, _y: &[f64], _v: &[f64], _t: f64, dfdy: &mut [f64], _dfdv: &mut [f64]) {
            dfdy.copy_from_slice(&[-self.k, self.a, -self.a, -self.k]);
        }
        fn potential(&self, y: &[f64]) -> Option<f64> {
            Some(0.5 * self.k * (y[0] * y[0] + y[1] * y[1]))
        }
        fn symmetric(&self) -> bool {
            self.claims_symmetric
        }
    }

    /// A linear spring with a configurable defect.
    struct Faulty {
        k: f64,
        jacobian_factor: f64,
        potential_factor: f64,
        duplicate: bool,
        skip_slot: bool,
        overwrite: bool,
    }

    impl Faulty {
        fn correct(k: f64) -> Faulty {
            Faulty {
                k,
                jacobian_factor: 1.0,
                potential_factor: 1.0,
                duplicate: false,
                skip_slot: false,
                overwrite: false,
            }
        }
    }

    impl Force for Faulty {
        fn name(&self) -> &str {
            "faulty"
        }
        fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, _dfdv: &mut Vec<(usize, usize)>) {
            dfdy.push((0, 0));
            if self.duplicate || self.skip_slot {
                dfdy.push((0, 0));
            }
        }
        fn add_force(&self, y: &[f64], _v: &[f64], _t: f64, f: &mut [f64]) {
            let x = -self.k * y[0];
            if self.overwrite {
                f[0] = x;
            } else {
                f[0] += x;
            }
        }
        fn jacobians(&self, _y: &[f64], _v: &[f64], _t: f64, dfdy: &mut [f64], _dfdv: &mut [f64]) {
            let j = -self.k * self.jacobian_factor;
            if self.duplicate {
                dfdy[0] = 0.25 * j;
                dfdy[1] = 0.75 * j;
            } else {
                dfdy[0] = j; // with skip_slot, slot 1 is left unwritten
            }
        }
        fn potential(&self, y: &[f64]) -> Option<f64> {
            Some(0.5 * self.k * self.potential_factor * y[0] * y[0])
        }
    }

    /// A one-sided penalty `F = k·max(0, −y₀)` (ground contact on one coordinate).
    struct Penalty {
        k: f64,
        jacobian_inside: f64,
        /// whether `y₀ = 0` counts as inside
        inclusive: bool,
    }

    impl Force for Penalty {
        fn name(&self) -> &str {
            "penalty"
        }
        fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, _dfdv: &mut Vec<(usize, usize)>) {
            dfdy.push((0, 0));
        }
        fn add_force(&self, y: &[f64], _v: &[f64], _t: f64, f: &mut [f64]) {
            f[0] += self.k * (-y[0]).max(0.0);
        }
        fn jacobians(&self, y: &[f64], _v: &[f64], _t: f64, dfdy: &mut [f64], _dfdv: &mut [f64]) {
            let inside = y[0] < 0.0 || (self.inclusive && y[0] == 0.0);
            dfdy[0] = if inside { self.jacobian_inside } else { 0.0 };
        }
        fn potential(&self, y: &[f64]) -> Option<f64> {
            let p = (-y[0]).max(0.0);
            Some(0.5 * self.k * p * p)
        }
    }

    fn model_with(forces: Vec<Box<dyn Force>>, y0: Vec<f64>) -> Model {
        let n = y0.len();
        Model::new(
            "test",
            vec![],
            y0,
            vec![0.0; n],
            Box::new(LumpedMass { diagonal: vec![1.0; n] }),
            forces,
            vec![false; n],
            3,
        )
        .unwrap()
    }

    #[test]
    fn correct_springs_pass_at_many_states_damped_or_not_soft_or_stiff() {
        for &(k, c) in &[(100.0, 0.0), (100.0, 0.3), (1e5, 2.0), (1.0, 1e-3)] {
            let s = two_springs(k, c);
            for seed in 0..20 {
                let (y, v) = generic_state(seed);
                let r = check_force(&s, 6, &y, &v, 0.0, &opts());
                assert!(r.pass, "k={k} c={c} seed={seed}\n{r}");
                assert!(r.outside_pattern.is_empty());
                assert!(r.gradient_error.unwrap() < 1e-6, "{r}");
                assert!(r.symmetry_error.unwrap() < 1e-12, "{r}");
                assert_eq!(r.declared_symmetry_error.is_some(), c == 0.0);
                assert!(r.max_rel_error_dfdy < 1e-5 && r.max_rel_error_dfdv < 1e-5, "{r}");
            }
        }
    }

    #[test]
    fn a_spring_without_geometric_stiffness_fails_in_dfdy() {
        let f = NoGeometricStiffness(two_springs(100.0, 0.0));
        let (y, v) = generic_state(7);
        let r = check_force(&f, 6, &y, &v, 0.0, &opts());
        assert!(!r.pass);
        assert!(r.failed.contains(&Check::Dfdy), "{r}");
        assert!(!r.failed.contains(&Check::Dfdv), "{r}");
        assert!(r.outside_pattern.is_empty(), "the pattern is complete: {r}");
        assert!(r.max_rel_error_dfdy > 1e-2, "{r}");
        let w = r.worst_entry.unwrap();
        assert_eq!(w.matrix, JacobianKind::Dfdy);
        assert!(w.ratio > 1.0 && w.in_pattern);
        // F and U are still right
        assert!(!r.failed.contains(&Check::Gradient) && !r.failed.contains(&Check::Symmetry), "{r}");
    }

    #[test]
    fn a_spring_without_its_damping_jacobian_fails_in_dfdv_and_dfdy() {
        // NoGeometricStiffness keeps Springs' ∂F/∂ẏ, so build the defect directly: zero damping
        // Jacobians in a damped spring by reusing the undamped spring's values.
        struct NoDampingJacobian(Springs, Springs);
        impl Force for NoDampingJacobian {
            fn name(&self) -> &str {
                "springs without damping Jacobians"
            }
            fn jacobian_pattern(&self, a: &mut Vec<(usize, usize)>, b: &mut Vec<(usize, usize)>) {
                self.0.jacobian_pattern(a, b)
            }
            fn add_force(&self, y: &[f64], v: &[f64], t: f64, f: &mut [f64]) {
                self.0.add_force(y, v, t, f)
            }
            fn jacobians(&self, y: &[f64], v: &[f64], t: f64, a: &mut [f64], b: &mut [f64]) {
                self.1.jacobians(y, v, t, a, b)
            }
            fn potential(&self, y: &[f64]) -> Option<f64> {
                self.0.potential(y)
            }
            fn symmetric(&self) -> bool {
                false
            }
        }
        let f = NoDampingJacobian(two_springs(100.0, 5.0), two_springs(100.0, 0.0));
        let (y, v) = generic_state(3);
        let r = check_force(&f, 6, &y, &v, 0.0, &opts());
        assert!(r.failed.contains(&Check::Dfdv) && r.failed.contains(&Check::Dfdy), "{r}");
        assert!(r.outside_pattern.is_empty());
    }

    #[test]
    fn an_entry_missing_from_the_pattern_is_flagged_outside_the_pattern() {
        let f = OmitsEntry { inner: two_springs(100.0, 0.0), omit: (0, 4) };
        let (y, v) = generic_state(11);
        let r = check_force(&f, 6, &y, &v, 0.0, &opts());
        assert!(!r.pass);
        assert!(r.failed.contains(&Check::OutsidePattern) && r.failed.contains(&Check::Dfdy), "{r}");
        assert_eq!(r.outside_pattern.len(), 1, "{r}");
        let e = r.outside_pattern[0];
        assert_eq!((e.matrix, e.row, e.col), (JacobianKind::Dfdy, 0, 4));
        assert!(e.value.abs() > 1.0, "{r}");
        let w = r.worst_entry.unwrap();
        assert_eq!((w.row, w.col, w.in_pattern, w.analytic), (0, 4, false, 0.0));
    }

    #[test]
    fn a_non_conservative_force_with_a_mismatched_potential_fails_the_gradient_and_symmetry_checks() {
        let f = Swirl { k: 10.0, a: 3.0, claims_symmetric: false };
        let r = check_force(&f, 2, &[0.3, -0.7], &[0.0, 0.0], 0.0, &opts());
        // its Jacobians are right ...
        assert!(!r.failed.contains(&Check::Dfdy) && !r.failed.contains(&Check::Dfdv), "{r}");
        // ... but F ≠ −∇U and ∂F/∂y is not symmetric
        assert!(r.failed.contains(&Check::Gradient) && r.failed.contains(&Check::Symmetry), "{r}");
        assert!(r.gradient_error.unwrap() > 0.1, "{r}");
        assert!(r.symmetry_error.unwrap() > 0.1, "{r}");
        assert!(r.declared_symmetry_error.is_none());
        assert!(!r.pass);
    }

    #[test]
    fn a_force_claiming_symmetric_jacobians_that_are_not_fails_the_declared_symmetry_check() {
        let f = Swirl { k: 10.0, a: 3.0, claims_symmetric: true };
        let r = check_force(&f, 2, &[0.3, -0.7], &[0.0, 0.0], 0.0, &opts());
        assert!(r.failed.contains(&Check::DeclaredSymmetry), "{r}");
        let honest = Swirl { k: 10.0, a: 0.0, claims_symmetric: true };
        let r = check_force(&honest, 2, &[0.3, -0.7], &[0.0, 0.0], 0.0, &opts());
        assert!(r.pass, "{r}");
    }

    #[test]
    fn a_conservative_force_with_the_wrong_potential_fails_only_the_gradient_check() {
        let f = Faulty { potential_factor: 1.5, ..Faulty::correct(50.0) };
        let r = check_force(&f, 1, &[0.2], &[0.0], 0.0, &opts());
        assert_eq!(r.failed, vec![Check::Gradient], "{r}");
        assert!((r.gradient_error.unwrap() - 0.5 / 1.5).abs() < 1e-6, "{r}");
    }

    #[test]
    fn a_jacobian_off_by_a_tenth_of_a_percent_is_caught() {
        let f = Faulty { jacobian_factor: 1.001, ..Faulty::correct(50.0) };
        let r = check_force(&f, 1, &[0.2], &[0.0], 0.0, &opts());
        assert!(r.failed.contains(&Check::Dfdy), "{r}");
        assert!(check_force(&Faulty::correct(50.0), 1, &[0.2], &[0.0], 0.0, &opts()).pass);
    }

    #[test]
    fn duplicate_pattern_positions_add_up() {
        let f = Faulty { duplicate: true, ..Faulty::correct(50.0) };
        let r = check_force(&f, 1, &[0.2], &[0.0], 0.0, &opts());
        assert!(r.pass, "{r}");
    }

    #[test]
    fn unwritten_jacobian_slots_and_overwriting_add_force_break_the_contract() {
        let f = Faulty { skip_slot: true, ..Faulty::correct(50.0) };
        let r = check_force(&f, 1, &[0.2], &[0.0], 0.0, &opts());
        assert!(r.failed.contains(&Check::NotFinite), "{r}");
        assert!(r.notes.iter().any(|n| n.contains("slot 1")), "{r}");
        let f = Faulty { overwrite: true, ..Faulty::correct(50.0) };
        let r = check_force(&f, 1, &[0.2], &[0.0], 0.0, &opts());
        assert!(r.failed.contains(&Check::Contract), "{r}");
    }

    #[test]
    fn a_kink_at_the_state_accepts_either_one_sided_derivative_but_nothing_else() {
        let cases = [
            (0.0, -40.0, false, true), // J = 0 at the kink: the outside branch
            (0.0, -40.0, true, true),  // J = −k at the kink: the inside branch
            (0.0, -80.0, true, false), // neither branch
            (-0.1, -40.0, false, true),
            (-0.1, -80.0, false, false),
            (0.1, -80.0, false, true),
        ];
        for (at, inside, inclusive, pass) in cases {
            let f = Penalty { k: 40.0, jacobian_inside: inside, inclusive };
            let r = check_force(&f, 1, &[at], &[0.0], 0.0, &opts());
            assert_eq!(r.pass, pass, "y = {at}, J inside = {inside}, inclusive = {inclusive}\n{r}");
        }
        let r = check_force(
            &Penalty { k: 40.0, jacobian_inside: -40.0, inclusive: false },
            1,
            &[0.0],
            &[0.0],
            0.0,
            &opts(),
        );
        assert_eq!(r.nonsmooth_entries, 1, "{r}");
        assert!(r.worst_entry.is_none_or(|w| w.one_sided), "{r}");
    }

    #[test]
    fn malformed_inputs_and_oversized_systems_are_reported_not_checked() {
        let s = two_springs(100.0, 0.0);
        let r = check_force(&s, 6, &[0.0; 5], &[0.0; 6], 0.0, &opts());
        assert_eq!(r.failed, vec![Check::Invalid]);
        let r = check_force(&s, 3, &[0.0; 3], &[0.0; 3], 0.0, &opts());
        assert_eq!(r.failed, vec![Check::Invalid], "pattern beyond n: {r}");
        let small = JacobianCheckOptions { max_dofs: 5, ..opts() };
        let (y, v) = generic_state(0);
        let r = check_force(&s, 6, &y, &v, 0.0, &small);
        assert_eq!(r.failed, vec![Check::Skipped]);
        assert!(!r.pass);
        let m = model_with(vec![Box::new(two_springs(100.0, 0.0))], y.clone());
        let rep = check_model(&m, &y, &v, 0.0, &small);
        assert!(!rep.pass && !rep.notes.is_empty());
        assert!(matches!(check_model_samples(&m, 2, 0, &small), Err(PbmError::InvalidSetting { .. })));
        let bad_step = JacobianCheckOptions { rel_step: 0.0, ..opts() };
        assert!(check_model_samples(&m, 2, 0, &bad_step).is_err());
    }

    #[test]
    fn a_model_with_one_wrong_force_fails_and_names_it() {
        let (y, _) = generic_state(5);
        let m = model_with(
            vec![
                Box::new(NoGeometricStiffness(two_springs(100.0, 0.0))),
                Box::new(Gravity::loads(vec![(2, -0.981), (5, -0.981)])),
            ],
            y,
        );
        let rep = check_model_samples(&m, 3, 42, &opts()).unwrap();
        assert!(!rep.pass);
        assert_eq!(rep.states_checked, 4);
        assert!(!rep.forces[0].pass && rep.forces[1].pass && !rep.total.pass, "{rep}");
        let right = model_with(
            vec![Box::new(two_springs(100.0, 0.4)), Box::new(Gravity::loads(vec![(2, -0.981), (5, -0.981)]))],
            m.y0.clone(),
        );
        let rep = check_model_samples(&right, 5, 42, &opts()).unwrap();
        assert!(rep.pass, "{rep}");
    }

    #[test]
    fn the_chain_passes_and_the_report_serializes_to_json() {
        let m =
            crate::physics::models::build("chain", &[("n".into(), "4".into()), ("c".into(), "0.3".into())]).unwrap();
        let rep = check_model_samples(&m, 8, 1, &opts()).unwrap();
        assert!(rep.pass, "{rep}");
        assert_eq!(rep.forces.len(), m.forces.len());
        let json = serde_json::to_value(&rep).unwrap();
        assert_eq!(json["pass"], serde_json::Value::Bool(true));
        assert_eq!(json["states_checked"], 9);
        assert!(json["forces"][0]["max_rel_error_dfdy"].is_number());
    }

    #[test]
    fn random_states_are_deterministic_per_seed_and_keep_fixed_dofs() {
        let mut m = crate::physics::models::build("chain", &[("n".into(), "3".into())]).unwrap();
        assert!((length_scale(&m) - 0.1).abs() < 1e-12);
        m.fixed[4] = true;
        let a = random_state(&m, 9, 0.2);
        assert_eq!(a, random_state(&m, 9, 0.2));
        assert_ne!(a, random_state(&m, 10, 0.2));
        assert_eq!((a.0[4], a.1[4]), (m.y0[4], m.v0[4]));
        for i in 0..m.ndof() {
            assert!((a.0[i] - m.y0[i]).abs() <= 0.2 * 0.1);
        }
        assert_eq!(random_state(&m, 9, 0.0).0, m.y0);
        let osc = crate::physics::models::build("oscillator", &[]).unwrap();
        assert_eq!(length_scale(&osc), 1.0);
        assert_eq!(sample_state(&m, 3, 0, 0.2), (m.y0.clone(), m.v0.clone(), 0.0));
        assert_eq!(sample_state(&m, 3, 2, 0.2), sample_state(&m, 3, 2, 0.2));
    }

    /// A force with the Jacobians of `inner` and the declared exactness `exactness`; with `clear`,
    /// it marks no slot exact.
    struct Declared<F: Force> {
        inner: F,
        exactness: JacobianExactness,
        clear: bool,
    }

    impl<F: Force> Force for Declared<F> {
        fn name(&self) -> &str {
            "declared"
        }
        fn jacobian_pattern(&self, dfdy: &mut Vec<(usize, usize)>, dfdv: &mut Vec<(usize, usize)>) {
            self.inner.jacobian_pattern(dfdy, dfdv)
        }
        fn add_force(&self, y: &[f64], v: &[f64], t: f64, f: &mut [f64]) {
            self.inner.add_force(y, v, t, f)
        }
        fn jacobians(&self, y: &[f64], v: &[f64], t: f64, dfdy: &mut [f64], dfdv: &mut [f64]) {
            self.inner.jacobians(y, v, t, dfdy, dfdv)
        }
        fn potential(&self, y: &[f64]) -> Option<f64> {
            self.inner.potential(y)
        }
        fn jacobian_exactness(&self) -> JacobianExactness {
            self.exactness.clone()
        }
        fn exact_slots(&self, y: &[f64], v: &[f64], t: f64, dfdy: &mut [bool], dfdv: &mut [bool]) {
            if self.clear {
                dfdy.fill(false);
                dfdv.fill(false);
            } else {
                self.inner.exact_slots(y, v, t, dfdy, dfdv);
            }
        }
    }

    /// Spring 0 compressed to 37 % of its rest length (its transverse stiffness −k·(1 − L/ℓ)
    /// = +1.7·k: indefinite), spring 1 stretched to 1.8 times its rest length.
    fn one_compressed_one_stretched() -> (Vec<f64>, Vec<f64>) {
        (vec![0.08, 0.0, 0.02, 0.28, 0.05, -0.01], vec![0.0; 6])
    }

    fn inexact_nsd(negative_semidefinite: bool) -> JacobianExactness {
        JacobianExactness {
            dfdy: Inexact::exactness("a test", negative_semidefinite, "nowhere"),
            dfdv: Exactness::Exact,
        }
    }

    #[test]
    fn definite_springs_pass_their_definition_compared_with_differences_only_in_tension() {
        let (y, v) = one_compressed_one_stretched();
        let f = two_springs(100.0, 0.0).definite(true);
        let r = check_force(&f, 6, &y, &v, 0.0, &opts());
        assert!(r.pass, "{r}");
        assert_eq!(r.inexact.len(), 1, "{r}");
        let c = &r.inexact[0];
        assert_eq!(c.matrix, JacobianKind::Dfdy);
        assert_eq!(c.checks, vec!["finite differences where exact", "negative semidefinite"]);
        // spring 1 (4 blocks, 36 entries) in tension is compared, spring 0 (1 block) skipped;
        // where they share node 0 the position is skipped
        assert_eq!((c.compared_entries, c.skipped_entries), (27, 9), "{r}");
        assert!(c.max_eigenvalue.unwrap() <= 1e-12 && c.asymmetry.unwrap() <= 1e-12, "{r}");
        // the clamp is active: declared exact, the same Jacobian fails at the compressed spring
        let liar = Declared {
            inner: two_springs(100.0, 0.0).definite(true),
            exactness: JacobianExactness::exact(),
            clear: false,
        };
        let r = check_force(&liar, 6, &y, &v, 0.0, &opts());
        assert!(r.failed.contains(&Check::Dfdy) && r.inexact.is_empty(), "{r}");
        // and the exact springs pass as exact, every entry compared
        let r = check_force(&two_springs(100.0, 0.0), 6, &y, &v, 0.0, &opts());
        assert!(r.pass && r.inexact.is_empty(), "{r}");
    }

    #[test]
    fn an_inexact_jacobian_that_is_not_negative_semidefinite_as_declared_fails_its_definition() {
        let (y, v) = one_compressed_one_stretched();
        // the exact springs' compressed block is indefinite: declared NSD, it must fail
        let f = Declared { inner: two_springs(100.0, 0.0), exactness: inexact_nsd(true), clear: true };
        let r = check_force(&f, 6, &y, &v, 0.0, &opts());
        assert!(!r.pass && r.failed.contains(&Check::Definition), "{r}");
        let c = &r.inexact[0];
        assert!(c.max_eigenvalue.unwrap() > 0.1, "{r}");
        assert_eq!(c.compared_entries, 0);
        // without the claim, nothing is checked against differences (all slots cleared): it passes
        let f = Declared { inner: two_springs(100.0, 0.0), exactness: inexact_nsd(false), clear: true };
        assert!(check_force(&f, 6, &y, &v, 0.0, &opts()).pass);
        // a damped exact spring set is not symmetric: declared NSD, it fails on the asymmetry
        let (y2, v2) = generic_state(4);
        let f = Declared { inner: two_springs(100.0, 2.0), exactness: inexact_nsd(true), clear: true };
        let r = check_force(&f, 6, &y2, &v2, 0.0, &opts());
        assert!(r.failed.contains(&Check::Definition) && r.inexact[0].asymmetry.unwrap() > 1e-3, "{r}");
    }

    #[test]
    fn an_inexact_jacobian_is_compared_with_differences_where_it_marks_itself_exact() {
        // a wrong Jacobian (no geometric stiffness) declared inexact but marking every slot exact
        let (y, v) = generic_state(7);
        let f = Declared {
            inner: NoGeometricStiffness(two_springs(100.0, 0.0)),
            exactness: inexact_nsd(false),
            clear: false,
        };
        let r = check_force(&f, 6, &y, &v, 0.0, &opts());
        assert!(!r.pass && r.failed.contains(&Check::Dfdy), "{r}");
        assert!(!r.inexact[0].pass && r.inexact[0].failing_entries > 0, "{r}");
    }

    #[test]
    fn an_exact_jacobian_is_compared_everywhere_whatever_its_slots_say() {
        // a deliberately wrong exact Jacobian (off by 0.1 %) that clears all its slots still fails
        let f = Declared {
            inner: Faulty { jacobian_factor: 1.001, ..Faulty::correct(50.0) },
            exactness: JacobianExactness::exact(),
            clear: true,
        };
        let r = check_force(&f, 1, &[0.2], &[0.0], 0.0, &opts());
        assert!(r.failed.contains(&Check::Dfdy) && r.inexact.is_empty(), "{r}");
        let f = Declared {
            inner: NoGeometricStiffness(two_springs(100.0, 0.0)),
            exactness: JacobianExactness::exact(),
            clear: true,
        };
        let (y, v) = generic_state(7);
        assert!(check_force(&f, 6, &y, &v, 0.0, &opts()).failed.contains(&Check::Dfdy));
    }

    #[test]
    fn a_model_report_notes_each_inexact_jacobian_and_the_total_compares_only_exact_entries() {
        let (y, v) = one_compressed_one_stretched();
        let m = model_with(
            vec![
                Box::new(two_springs(100.0, 0.0).definite(true)),
                Box::new(Gravity::loads(vec![(2, -0.981), (5, -0.981)])),
            ],
            y.clone(),
        );
        let rep = check_model(&m, &y, &v, 0.0, &opts());
        assert!(rep.pass, "{rep}");
        assert_eq!(rep.notes.len(), 1, "{rep}");
        assert!(
            rep.notes[0].starts_with("springs: dF/dy is deliberately inexact (definite: ")
                && rep.notes[0].ends_with(": pass"),
            "{rep}"
        );
        assert_eq!(rep.total.inexact.len(), 1, "{rep}");
        assert!(rep.total.inexact[0].skipped_entries > 0 && rep.total.inexact[0].compared_entries > 0, "{rep}");
        let json = serde_json::to_value(&rep).unwrap();
        assert_eq!(json["forces"][0]["inexact"][0]["matrix"], "dfdy");
        assert!(json["forces"][0]["inexact"][0]["reason"].as_str().unwrap().contains("compressed"));
        // merged over states: the counts add up, and one note per Jacobian
        let rep = check_model_samples(&m, 3, 5, &opts()).unwrap();
        assert!(rep.pass, "{rep}");
        assert_eq!(rep.notes.len(), 1, "{rep}");
    }

    #[test]
    fn linear_spring_passes_every_check() {
        let f = LinearSpring { dof: 0, k: 100.0, c: 2.0, rest: 0.1 };
        let r = check_force(&f, 1, &[0.4], &[-3.0], 0.0, &opts());
        assert!(r.pass, "{r}");
    }
}
