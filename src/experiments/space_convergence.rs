//! `space-convergence`: how the spatial discretisations converge under refinement, each against an
//! independent reference, with the observed order and Roache's grid-convergence index (GCI,
//! ASME V&V 20) on the three finest levels (writes `OUT/space-convergence/`):
//!
//! - the self-weight sag of both strand kinds (5…80 elements; L = 0.01, 0.05, 0.1 m of real hair)
//!   against the inextensible elastica `EI·θ'' = −w·(L − s)·cos θ`, `θ(0) = 0`, `θ'(L) = 0`,
//!   solved here by shooting with RK4 ([`elastica_tip`]);
//! - the first bending frequency of a 2 cm strand (`g = 0`) against Euler–Bernoulli's
//!   `f₁ = 1.8751²/(2π)·√(EI/(ρA·L⁴))`;
//! - the natural helix at rest against the closed-form helix through the root;
//! - the hanging cloth (stretch only) against [`cloth::hanging_heights`], `n = 5…33`.
//!
//! A level whose static solve does not converge is recorded as NaN (CSV and `summary.json`), so a
//! failure shows in the tables instead of ending the main job.
//!
//! GCI with refinement ratio `r`, fine/medium/coarse values `f₁, f₂, f₃`:
//! `p = ln|(f₃ − f₂)/(f₂ − f₁)| / ln r`, `GCI = 1.25·|(f₂ − f₁)/f₁| / (rᵖ − 1)` (Roache 1994).

use super::{FigureEntry, Report};
use crate::analysis::modes;
use crate::analysis::statics::{self, StaticSettings};
use crate::error::Result;
use crate::io::output;
use crate::io::plot::{Figure, Series};
use crate::physics::models::{self, cloth, strand, strand_super_helix};
use crate::physics::super_helix::kinematics::centreline;
use serde::Serialize;
use std::f64::consts::PI;
use std::path::Path;

/// Sweep settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Element counts of the strand studies (each twice the last, for the GCI).
    pub elements: Vec<usize>,
    /// Strand lengths of the sag study (m).
    pub lengths: Vec<f64>,
    /// Strand length of the frequency study (m).
    pub frequency_length: f64,
    /// Natural curvature and torsion of the helix study (1/m), and its length (m).
    pub helix: (f64, f64, f64),
    /// Nodes per side of the hanging cloth (`n − 1` doubling).
    pub cloth: Vec<usize>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            elements: vec![5, 10, 20, 40, 80],
            lengths: vec![0.01, 0.05, 0.1],
            frequency_length: 0.02,
            helix: (20.0, 10.0, 0.1),
            cloth: vec![5, 9, 17, 33],
        }
    }
}

impl Options {
    /// The size the tests use.
    pub fn tiny() -> Self {
        Options { elements: vec![5, 10, 20], lengths: vec![0.05], cloth: vec![5, 9, 17], ..Options::default() }
    }
}

/// Real hair (r = 50 µm, E = 3 GPa, ρ = 1300 kg/m³, ν = 0.48): the strand model's defaults.
const RADIUS: f64 = 50e-6;
const YOUNG: f64 = 3e9;
const DENSITY: f64 = 1300.0;
const GRAVITY: f64 = 9.81;
/// First root of `1 + cos x·cosh x = 0` (the clamped–free beam's first mode).
const BETA1: f64 = 1.875_104_068_711_961;

/// The observed order and the grid-convergence index of the three finest levels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Gci {
    /// Observed order `p` from the three finest values.
    pub order: f64,
    /// `GCI_fine`, relative.
    pub gci: f64,
    /// Richardson extrapolation `f₁ + (f₁ − f₂)/(rᵖ − 1)`.
    pub extrapolated: f64,
}

/// Roache's GCI from `values` on levels refined by `ratio` each (the last three are used);
/// `None` if fewer than three or the differences do not converge monotonically.
pub fn gci(values: &[f64], ratio: f64) -> Option<Gci> {
    let k = values.len();
    if k < 3 {
        return None;
    }
    let (f3, f2, f1) = (values[k - 3], values[k - 2], values[k - 1]);
    let (d32, d21) = (f3 - f2, f2 - f1);
    if d21 == 0.0 || d32 == 0.0 || d32.signum() != d21.signum() {
        return None;
    }
    let order = (d32 / d21).abs().ln() / ratio.ln();
    let rp = ratio.powf(order);
    Some(Gci { order, gci: 1.25 * (d21 / f1).abs() / (rp - 1.0), extrapolated: f1 + (f1 - f2) / (rp - 1.0) })
}

/// Least-squares slope of `log e` against `log n`, negated: the observed order in `1/n`.
pub fn fitted_order(n: &[f64], e: &[f64]) -> f64 {
    let pts: Vec<(f64, f64)> =
        n.iter().zip(e).filter(|(_, &e)| e > 0.0 && e.is_finite()).map(|(a, b)| (a.ln(), b.ln())).collect();
    let m = pts.len() as f64;
    if pts.len() < 2 {
        return f64::NAN;
    }
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / m, pts.iter().map(|p| p.1).sum::<f64>() / m);
    let sxy: f64 = pts.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = pts.iter().map(|(x, _)| (x - mx).powi(2)).sum();
    -sxy / sxx
}

/// Tip `(x, z)` of the inextensible elastica clamped horizontally at the origin under its own
/// weight `w` per length (bending stiffness `ei`, length `l`, gravity along −z): shooting on
/// `θ'(0)` for `EI·θ'' = −w·(L − s)·cos θ`, `θ'(L) = 0` (θ the angle below the horizontal), with
/// `x' = cos θ`, `z' = −sin θ`, RK4 in `steps` steps, the root bracketed in `[0, wL²/(2EI)]`.
pub fn elastica_tip(w: f64, ei: f64, l: f64, steps: usize) -> [f64; 2] {
    let c = w / ei;
    let shoot = |slope0: f64| {
        let h = l / steps as f64;
        let rhs = |s: f64, u: [f64; 4]| [u[1], -c * (l - s) * u[0].cos(), u[0].cos(), -u[0].sin()];
        let mut u = [0.0, slope0, 0.0, 0.0];
        for i in 0..steps {
            let s = i as f64 * h;
            let k1 = rhs(s, u);
            let k2 = rhs(s + 0.5 * h, std::array::from_fn(|j| u[j] + 0.5 * h * k1[j]));
            let k3 = rhs(s + 0.5 * h, std::array::from_fn(|j| u[j] + 0.5 * h * k2[j]));
            let k4 = rhs(s + h, std::array::from_fn(|j| u[j] + h * k3[j]));
            u = std::array::from_fn(|j| u[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]));
        }
        u
    };
    let (mut lo, mut hi) = (0.0, c * l * l / 2.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if shoot(mid)[1] < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let u = shoot(0.5 * (lo + hi));
    [u[2], u[3]]
}

fn pairs(set: &[(&str, String)]) -> Vec<(String, String)> {
    set.iter().map(|(k, v)| (k.to_string(), v.clone())).collect()
}

fn strand_set(kind: &str, n: usize, l: f64, g: f64) -> Vec<(String, String)> {
    pairs(&[
        ("kind", kind.into()),
        ("elements", n.to_string()),
        ("length", l.to_string()),
        ("radius", RADIUS.to_string()),
        ("E", YOUNG.to_string()),
        ("rho", DENSITY.to_string()),
        ("g", g.to_string()),
    ])
}

/// One refinement study: its levels, values, errors against the reference, order and GCI.
#[derive(Debug, Clone, Serialize)]
pub struct Study {
    pub name: String,
    /// `elements`, or cloth nodes per side.
    pub levels: Vec<usize>,
    pub values: Vec<f64>,
    pub reference: f64,
    /// `|value − reference| / |reference|` (or the study's own relative error measure).
    pub errors: Vec<f64>,
    pub fitted_order: f64,
    pub gci: Option<Gci>,
}

impl Study {
    fn new(name: String, levels: Vec<usize>, values: Vec<f64>, reference: f64, errors: Vec<f64>) -> Study {
        let lv: Vec<f64> = levels.iter().map(|&n| n as f64).collect();
        let fitted_order = fitted_order(&lv, &errors);
        let gci = gci(&values, 2.0);
        Study { name, levels, values, reference, errors, fitted_order, gci }
    }
}

/// Everything the experiment measured (`summary.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub sag: Vec<Study>,
    pub frequency: Vec<Study>,
    pub helix: Vec<Study>,
    pub cloth: Study,
    pub frequency_reference_hz: f64,
}

/// The tip drop of a strand at its static equilibrium.
fn sag(kind: &str, n: usize, l: f64) -> Result<f64> {
    let m = models::build("strand", &strand_set(kind, n, l, GRAVITY))?;
    let eq = statics::solve(&m, &StaticSettings { max_iterations: 5000, ..StaticSettings::default() })?;
    Ok(-strand::tip(&m, &eq.x).expect("a strand")[2])
}

/// The lowest positive natural frequency of a straight strand without gravity (Hz).
fn first_frequency(kind: &str, n: usize, l: f64) -> Result<f64> {
    let m = models::build("strand", &strand_set(kind, n, l, 0.0))?;
    let f = modes::natural_frequencies(&m, &m.y0)?;
    let top = f.iter().cloned().fold(0.0, f64::max);
    Ok(f.into_iter().find(|&x| x > 1e-9 * top).unwrap_or(f64::NAN))
}

/// Worst distance (relative to L) of the strand at rest (`g = 0`) from the closed-form helix of
/// curvature `κ`, torsion `τ` through the root with tangent `+x` and principal normal `+y`.
fn helix_error(kind: &str, n: usize, (kappa, tau, l): (f64, f64, f64)) -> Result<f64> {
    let mut set = strand_set(kind, n, l, 0.0);
    set.extend(pairs(&[("curvature", kappa.to_string()), ("torsion", tau.to_string())]));
    let m = models::build("strand", &set)?;
    let eq = statics::solve(&m, &StaticSettings { max_iterations: 5000, ..StaticSettings::default() })?;
    let om = (kappa * kappa + tau * tau).sqrt();
    let w = [tau / om, 0.0, kappa / om];
    // t₀ = (1, 0, 0) = t∥ + t⊥, t∥ = (τ/Ω)·ω̂; r(s) = t∥·s + t⊥·sin(Ωs)/Ω + (ω̂×t⊥)·(1 − cos Ωs)/Ω
    let par = [w[0] * tau / om, 0.0, w[2] * tau / om];
    let perp = [1.0 - par[0], 0.0, -par[2]];
    let wxp = [w[1] * perp[2] - w[2] * perp[1], w[2] * perp[0] - w[0] * perp[2], w[0] * perp[1] - w[1] * perp[0]];
    let exact = |s: f64| -> [f64; 3] {
        let (a, b) = ((om * s).sin() / om, (1.0 - (om * s).cos()) / om);
        std::array::from_fn(|i| par[i] * s + perp[i] * a + wxp[i] * b)
    };
    let points: Vec<(f64, [f64; 3])> = if let Some(geom) = strand_super_helix::geometry_of(&m) {
        let per = 4;
        centreline(&geom, &eq.x[..geom.ndof()], per)
            .into_iter()
            .enumerate()
            .map(|(i, (x, _))| (i as f64 * geom.ell / per as f64, x))
            .collect()
    } else {
        let dl = l / n as f64;
        (0..=n).map(|j| (j as f64 * dl, [eq.x[3 * j], eq.x[3 * j + 1], eq.x[3 * j + 2]])).collect()
    };
    Ok(points.iter().fold(0.0f64, |worst, (s, x)| {
        let e = exact(*s);
        worst.max(((x[0] - e[0]).powi(2) + (x[1] - e[1]).powi(2) + (x[2] - e[2]).powi(2)).sqrt() / l)
    }))
}

/// The hanging cloth's bottom-row mean elongation and its worst relative row error.
fn cloth_hanging(n: usize) -> Result<(f64, f64)> {
    let (size, rho, g, k) = (1.0, 0.1, 9.81, 2.0);
    let set = pairs(&[
        ("n", n.to_string()),
        ("pins", "top-edge".into()),
        ("k_stretch", k.to_string()),
        ("k_shear", (0.1 * k).to_string()),
        ("k_bend", "0".into()),
        ("drag", "0".into()),
        ("damping_time", "0".into()),
    ]);
    let m = models::build("cloth", &set)?;
    let eq = statics::solve(&m, &StaticSettings::default())?;
    let want = cloth::hanging_heights(n, size, rho, g, k);
    let l = size / (n - 1) as f64;
    let (mut worst, mut bottom) = (0.0f64, 0.0);
    for (r, &zr) in want.iter().enumerate().skip(1) {
        let mean = (0..n).map(|c| eq.x[3 * (r * n + c) + 2]).sum::<f64>() / n as f64;
        let rest = -(r as f64) * l;
        let (got, exp) = (rest - mean, rest - zr);
        worst = worst.max((got - exp).abs() / exp);
        bottom = got;
    }
    Ok((bottom, worst))
}

fn fmt_order(s: &Study) -> String {
    match s.gci {
        Some(g) => format!("order {:.2} (fitted {:.2}), GCI {:.1e}", g.order, s.fitted_order, g.gci),
        None => format!("fitted order {:.2}", s.fitted_order),
    }
}

/// Run the experiment into `out/space-convergence/`.
pub fn run(o: &Options, out: &Path) -> Result<Report> {
    let dir = out.join("space-convergence");
    output::ensure_dir(&dir)?;
    let kinds = ["rod", "super-helix"];
    let ns: Vec<f64> = o.elements.iter().map(|&n| n as f64).collect();
    let area = PI * RADIUS * RADIUS;
    let ei = YOUNG * PI * RADIUS.powi(4) / 4.0;
    let w = DENSITY * area * GRAVITY;

    // Self-weight sag.
    let mut sag_studies = Vec::new();
    let mut rows = Vec::new();
    for &l in &o.lengths {
        // RK4 at 20000 steps: the reference's own error is below 1e-12 (checked in the tests)
        let reference = -elastica_tip(w, ei, l, 20_000)[1];
        for kind in kinds {
            let values: Vec<f64> = o.elements.iter().map(|&n| sag(kind, n, l).unwrap_or(f64::NAN)).collect();
            let errors: Vec<f64> = values.iter().map(|v| (v - reference).abs() / reference).collect();
            for (k, &n) in o.elements.iter().enumerate() {
                rows.push(vec![if kind == "rod" { 0.0 } else { 1.0 }, l, n as f64, values[k], reference, errors[k]]);
            }
            sag_studies.push(Study::new(format!("{kind} L = {l} m"), o.elements.clone(), values, reference, errors));
        }
    }
    output::write_atomic(
        &dir.join("sag.csv"),
        output::csv_string(&["super_helix", "length_m", "elements", "tip_drop_m", "elastica_m", "rel_error"], rows)
            .as_bytes(),
    )?;

    // First bending frequency.
    let lf = o.frequency_length;
    let f_ref = BETA1 * BETA1 / (2.0 * PI) * (ei / (DENSITY * area * lf.powi(4))).sqrt();
    let mut freq_studies = Vec::new();
    let mut rows = Vec::new();
    for kind in kinds {
        let values: Vec<f64> = o.elements.iter().map(|&n| first_frequency(kind, n, lf).unwrap_or(f64::NAN)).collect();
        let errors: Vec<f64> = values.iter().map(|v| (v - f_ref).abs() / f_ref).collect();
        for (k, &n) in o.elements.iter().enumerate() {
            rows.push(vec![if kind == "rod" { 0.0 } else { 1.0 }, n as f64, values[k], f_ref, errors[k]]);
        }
        freq_studies.push(Study::new(kind.to_string(), o.elements.clone(), values, f_ref, errors));
    }
    output::write_atomic(
        &dir.join("frequency.csv"),
        output::csv_string(&["super_helix", "elements", "f1_hz", "euler_bernoulli_hz", "rel_error"], rows).as_bytes(),
    )?;

    // Natural helix.
    let mut helix_studies = Vec::new();
    let mut rows = Vec::new();
    for kind in kinds {
        let errors: Vec<f64> = o.elements.iter().map(|&n| helix_error(kind, n, o.helix).unwrap_or(f64::NAN)).collect();
        for (k, &n) in o.elements.iter().enumerate() {
            rows.push(vec![if kind == "rod" { 0.0 } else { 1.0 }, n as f64, errors[k]]);
        }
        let mut s = Study::new(kind.to_string(), o.elements.clone(), errors.clone(), 0.0, errors);
        s.gci = None; // the values are errors themselves
        helix_studies.push(s);
    }
    output::write_atomic(
        &dir.join("helix.csv"),
        output::csv_string(&["super_helix", "elements", "max_distance_over_L"], rows).as_bytes(),
    )?;

    // Hanging cloth.
    let measured: Vec<(f64, f64)> = o.cloth.iter().map(|&n| cloth_hanging(n).unwrap_or((f64::NAN, f64::NAN))).collect();
    let bottom_exact = {
        let (size, rho, g, k) = (1.0, 0.1, 9.81, 2.0);
        rho * g * size * size / (2.0 * k)
    };
    let cloth_levels: Vec<usize> = o.cloth.iter().map(|&n| n - 1).collect();
    let cloth_study = Study::new(
        "hanging cloth (cells per side)".into(),
        cloth_levels.clone(),
        measured.iter().map(|m| m.0).collect(),
        bottom_exact,
        measured.iter().map(|m| m.1).collect(),
    );
    let rows = o.cloth.iter().zip(&measured).map(|(&n, m)| vec![n as f64, m.0, bottom_exact, m.1]);
    output::write_atomic(
        &dir.join("cloth.csv"),
        output::csv_string(&["nodes_per_side", "bottom_elongation_m", "closed_form_m", "worst_row_rel_error"], rows)
            .as_bytes(),
    )?;

    let summary = Summary {
        sag: sag_studies,
        frequency: freq_studies,
        helix: helix_studies,
        cloth: cloth_study,
        frequency_reference_hz: f_ref,
    };
    output::write_json(&dir.join("summary.json"), &summary)?;

    // Figures.
    let slope =
        |label: &str, x0: f64, e0: f64, p: f64| Series::dashed(label, vec![(x0, e0), (x0 * 16.0, e0 / 16f64.powf(p))]);
    let mut fig = Figure::new("Strand self-weight sag against the elastica", "elements N", "relative tip-drop error");
    fig.x_log = true;
    fig.y_log = true;
    for s in &summary.sag {
        fig.series
            .push(Series::line_and_points(s.name.clone(), ns.iter().cloned().zip(s.errors.iter().cloned()).collect()));
    }
    let e0 = summary.sag.iter().map(|s| s.errors[0]).fold(0.0f64, f64::max);
    fig.series.push(slope("order 2", ns[0], e0, 2.0));
    fig.save(&dir.join("sag"))?;

    let mut ffig = Figure::new(
        format!("First bending frequency of a {} cm strand", lf * 100.0),
        "elements N",
        "|f₁ − f₁(Euler–Bernoulli)| / f₁",
    );
    ffig.x_log = true;
    ffig.y_log = true;
    for s in &summary.frequency {
        ffig.series
            .push(Series::line_and_points(s.name.clone(), ns.iter().cloned().zip(s.errors.iter().cloned()).collect()));
    }
    let e0 = summary.frequency.iter().map(|s| s.errors[0]).filter(|e| e.is_finite()).fold(0.0f64, f64::max);
    ffig.series.push(slope("order 2", ns[0], e0.max(1e-12), 2.0));
    ffig.save(&dir.join("frequency"))?;

    let mut hfig = Figure::new(
        format!("Natural helix (κ = {}, τ = {} 1/m) against the closed form", o.helix.0, o.helix.1),
        "elements N",
        "max distance / L",
    );
    hfig.x_log = true;
    hfig.y_log = true;
    for s in &summary.helix {
        hfig.series.push(Series::line_and_points(
            s.name.clone(),
            ns.iter().cloned().zip(s.errors.iter().map(|&e| e.max(1e-17))).collect(),
        ));
    }
    hfig.save(&dir.join("helix"))?;

    let cx: Vec<f64> = cloth_levels.iter().map(|&c| c as f64).collect();
    let mut cfig = Figure::new(
        "Hanging cloth (stretch only) against its closed form",
        "cells per side",
        "worst relative row-elongation error",
    );
    cfig.x_log = true;
    cfig.y_log = true;
    cfig.series
        .push(Series::line_and_points("cloth", cx.iter().cloned().zip(summary.cloth.errors.iter().cloned()).collect()));
    cfig.save(&dir.join("cloth"))?;

    let describe = |studies: &[Study]| {
        studies
            .iter()
            .map(|s| {
                format!(
                    "{}: {:.2e} at N = {}, {}",
                    s.name,
                    s.errors[s.errors.len() - 1],
                    s.levels[s.levels.len() - 1],
                    fmt_order(s)
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    };
    let fr = &summary.frequency;
    Ok(Report {
        experiment: "space-convergence".into(),
        figures: vec![
            FigureEntry {
                file: "space-convergence/sag".into(),
                title: fig.title.clone(),
                caption: format!(
                    "Tip drop of a real hair (r = 50 µm, E = 3 GPa, ρ = 1300 kg/m³) under its weight against the inextensible elastica (shooting, RK4): {}.",
                    describe(&summary.sag)
                ),
            },
            FigureEntry {
                file: "space-convergence/frequency".into(),
                title: ffig.title.clone(),
                caption: format!(
                    "Lowest natural frequency (modes.rs, K·φ = ω²·M·φ about the straight rest, g = 0) against f₁ = {:.4} Hz: {}. Final values: {}.",
                    f_ref,
                    describe(fr),
                    fr.iter().map(|s| format!("{} {:.4} Hz", s.name, s.values[s.values.len() - 1])).collect::<Vec<_>>().join(", ")
                ),
            },
            FigureEntry {
                file: "space-convergence/helix".into(),
                title: hfig.title.clone(),
                caption: format!(
                    "Worst distance of the strand at rest from the closed-form helix through the root (L = {} m): {}.",
                    o.helix.2,
                    summary.helix.iter().map(|s| format!("{}: {:.1e} at N = {} (fitted order {:.2})", s.name, s.errors[s.errors.len() - 1], s.levels[s.levels.len() - 1], s.fitted_order)).collect::<Vec<_>>().join("; ")
                ),
            },
            FigureEntry {
                file: "space-convergence/cloth".into(),
                title: cfig.title.clone(),
                caption: format!(
                    "Hanging cloth pinned along its top edge, stretch only, against z(v) = −v − (ρg/k)(size·v − v²/2): worst row error {:.2e} at {} cells per side, {}; bottom-row elongation {:.6} m against {:.6} m.",
                    summary.cloth.errors[summary.cloth.errors.len() - 1],
                    cloth_levels[cloth_levels.len() - 1],
                    fmt_order(&summary.cloth),
                    summary.cloth.values[summary.cloth.values.len() - 1],
                    bottom_exact
                ),
            },
        ],
        data: ["sag.csv", "frequency.csv", "helix.csv", "cloth.csv", "summary.json"].iter().map(|f| format!("space-convergence/{f}")).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Small loads give the linear cantilever `w·L⁴/(8·EI)`, and the RK4 reference is converged:
    /// doubling its steps changes the tip by less than 1e-12 of L.
    #[test]
    fn elastica_reference_meets_the_linear_cantilever_and_is_converged() {
        let (w, ei, l) = (1e-4, 1.47e-8, 0.01);
        let tip = elastica_tip(w, ei, l, 20_000);
        let linear = w * l.powi(4) / (8.0 * ei);
        let r = w * l.powi(3) / ei;
        assert!(((-tip[1]) - linear).abs() <= 0.05 * r * linear, "{} against {linear}", -tip[1]);
        for l in [0.01, 0.05, 0.1] {
            let (a, b) = (elastica_tip(w, ei, l, 10_000), elastica_tip(w, ei, l, 20_000));
            assert!((a[0] - b[0]).abs().max((a[1] - b[1]).abs()) < 1e-12 * l, "L = {l}: {a:?} against {b:?}");
        }
    }

    /// The GCI formulas on a sequence with a known order: `f(h) = 1 + h²` at `h = 1/4, 1/8, 1/16`.
    #[test]
    fn gci_recovers_the_order_and_the_limit_of_a_second_order_sequence() {
        let v: Vec<f64> = [4.0f64, 8.0, 16.0].iter().map(|n| 1.0 + 1.0 / (n * n)).collect();
        let g = gci(&v, 2.0).unwrap();
        assert!((g.order - 2.0).abs() < 1e-9 && (g.extrapolated - 1.0).abs() < 1e-12, "{g:?}");
        // GCI_fine = 1.25·|f₂ − f₁|/f₁/(r² − 1)
        let want = 1.25 * (v[1] - v[2]) / v[2] / 3.0;
        assert!((g.gci - want).abs() < 1e-15);
    }
}
