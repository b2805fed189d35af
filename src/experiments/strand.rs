//! `strand`: the Frenet frame of a Super-Helix strand at rest in its natural helix (tangent,
//! normal, binormal glyphs along the centreline; curvature and torsion against arc length versus
//! the closed forms `κ`, `τ`), the natural-helix errors for several element counts, and the
//! cantilever tip drop of both strand kinds against `w·L⁴/(8·EI)` (writes `OUT/strand/`).

use super::{FigureEntry, Report};
use crate::analysis::statics::{self, StaticSettings};
use crate::error::Result;
use crate::io::output;
use crate::io::plot::{palette, Canvas, Figure, Rgb, Series};
use crate::model::params::Params;
use crate::physics::frenet::frenet_frames;
use crate::physics::models::{self, strand, strand_super_helix};
use crate::physics::super_helix::kinematics::{centreline, Geometry};
use std::path::Path;

/// Sweep settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Natural curvature and torsion of the figure's helix (1/m).
    pub curvature: f64,
    pub torsion: f64,
    /// Elements of the figure's strand, and centreline samples per element.
    pub elements: usize,
    pub samples: usize,
    /// Element counts of the cantilever table.
    pub cantilever: Vec<usize>,
}

impl Default for Options {
    fn default() -> Self {
        Options { curvature: 40.0, torsion: 30.0, elements: 10, samples: 16, cantilever: vec![4, 8, 16, 32] }
    }
}

impl Options {
    /// The size the tests use.
    pub fn tiny() -> Self {
        Options { elements: 4, samples: 8, cantilever: vec![4, 8], ..Options::default() }
    }
}

fn pairs(set: &[(&str, String)]) -> Vec<(String, String)> {
    set.iter().map(|(k, v)| (k.to_string(), v.clone())).collect()
}

/// Run the experiment into `out/strand/`.
pub fn run(o: &Options, out: &Path) -> Result<Report> {
    let dir = out.join("strand");
    output::ensure_dir(&dir)?;
    let (kappa, tau, length) = (o.curvature, o.torsion, 0.3);
    let om2 = kappa * kappa + tau * tau;
    let set = [
        ("kind", "super-helix".to_string()),
        ("elements", o.elements.to_string()),
        ("length", length.to_string()),
        ("g", "0".into()),
        ("curvature", kappa.to_string()),
        ("torsion", tau.to_string()),
    ];
    let m = models::build("strand", &pairs(&set))?;
    let eq = statics::solve(&m, &StaticSettings { abs_tol: 1e-14, rel_tol: 1e-12, max_iterations: 50 })?;
    let geom = strand_super_helix::geometry_of(&m).expect("a super-helix strand");
    let line = centreline(&geom, &eq.x, o.samples);
    let pts: Vec<[f64; 3]> = line.iter().map(|(x, _)| *x).collect();
    let frames = frenet_frames(&pts);
    let ds = geom.ell / o.samples as f64;

    // Curvature and torsion against arc length.
    let (exact_k, exact_t) = (kappa, tau);
    let k_pts: Vec<(f64, f64)> = frames.iter().map(|f| (f.node as f64 * ds, f.curvature)).collect();
    let t_pts: Vec<(f64, f64)> = frames.iter().map(|f| (f.node as f64 * ds, f.torsion)).collect();
    let ek = frames.iter().fold(0.0f64, |a, f| a.max((f.curvature - exact_k).abs() / exact_k));
    let et = frames.iter().fold(0.0f64, |a, f| a.max((f.torsion - exact_t).abs() / exact_t));
    let mut fig = Figure::new(
        format!("Frenet curvature and torsion of a Super-Helix (N = {}, κ = {kappa}, τ = {tau} 1/m)", o.elements),
        "arc length s [m]",
        "κ, τ [1/m]",
    );
    fig.series.push(Series::points("discrete κ (frenet.rs)", k_pts));
    fig.series.push(Series::dashed(format!("κ = {kappa}"), vec![(0.0, exact_k), (length, exact_k)]));
    fig.series.push(Series::points("discrete τ (frenet.rs)", t_pts));
    fig.series.push(Series::dashed(format!("τ = {tau}"), vec![(0.0, exact_t), (length, exact_t)]));
    fig.y_range = Some((0.0, 1.25 * exact_k.max(exact_t)));
    fig.save(&dir.join("curvature_torsion"))?;
    let rows = frames.iter().map(|f| vec![f.node as f64 * ds, f.curvature, f.radius, f.torsion]);
    output::write_atomic(
        &dir.join("frenet.csv"),
        output::csv_string(&["s", "curvature", "radius", "torsion"], rows).as_bytes(),
    )?;

    // Glyphs: an orthographic view with the helix axis ω = (τ, 0, κ)/|Ω| up, tilted by 0.3 rad.
    let om = om2.sqrt();
    let up = [tau / om, 0.0, kappa / om];
    let side = [up[2], 0.0, -up[0]]; // ŷ × ω (horizontal, ⊥ axis)
    let (ct, st) = (0.3f64.cos(), 0.3f64.sin());
    let right = [st * side[0], ct, st * side[2]];
    let up2 = [ct * up[0], -st * 0.0, ct * up[2]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let view = |p: [f64; 3]| (dot(p, right), dot(p, up2) + 0.25 * dot(p, side));
    let (mut lo, mut hi) = ((f64::MAX, f64::MAX), (f64::MIN, f64::MIN));
    for &p in &pts {
        let (a, b) = view(p);
        lo = (lo.0.min(a), lo.1.min(b));
        hi = (hi.0.max(a), hi.1.max(b));
    }
    let pad = 0.15 * (hi.0 - lo.0).max(hi.1 - lo.1);
    let mut canvas = Canvas::new(1024, 768, (lo.0 - pad, hi.0 + pad), (lo.1 - pad, hi.1 + pad));
    for w in pts.windows(2) {
        canvas.line(view(w[0]), view(w[1]), Rgb(60, 60, 60), 2);
    }
    let glyph = 0.6 * kappa / om2;
    for f in frames.iter().step_by((o.samples / 2).max(1)) {
        let p = pts[f.node];
        for (i, d) in [f.tangent, f.normal, f.binormal].iter().enumerate() {
            let q = [p[0] + glyph * d[0], p[1] + glyph * d[1], p[2] + glyph * d[2]];
            canvas.line(view(p), view(q), palette(i), 3);
        }
        canvas.disc(view(p), 3, Rgb(0, 0, 0));
    }
    canvas.caption("Frenet frames on a Super-Helix at rest: tangent blue, normal orange, binormal green")?;
    canvas.save_png(&dir.join("frenet_frames.png"))?;

    // Natural helix for several element counts: tip against the screw motion of the closed form.
    let mut helix_rows = Vec::new();
    for n in [1usize, 2, 5, 10, 40] {
        let g = Geometry { elements: n, ell: length / n as f64, line_mass: 1.0, section: 0.0 };
        let q: Vec<f64> = (0..n).flat_map(|_| [tau, 0.0, kappa]).collect();
        let radius = kappa / om2;
        let w = [tau / om2.sqrt(), 0.0, kappa / om2.sqrt()];
        let worst = centreline(&g, &q, 4).iter().fold(0.0f64, |a, (x, _)| {
            let d = [x[0], x[1] - radius, x[2]];
            let ax = d[0] * w[0] + d[1] * w[1] + d[2] * w[2];
            let r = ((d[0] - ax * w[0]).powi(2) + (d[1] - ax * w[1]).powi(2) + (d[2] - ax * w[2]).powi(2)).sqrt();
            a.max((r - radius).abs() / radius)
        });
        helix_rows.push(vec![n as f64, worst]);
    }
    output::write_atomic(
        &dir.join("natural_helix.csv"),
        output::csv_string(&["elements", "max_rel_radius_error"], helix_rows.clone()).as_bytes(),
    )?;

    // Cantilever (L = 1 cm, small deflection): both kinds against w·L⁴/(8·EI).
    let mut cant = Vec::new();
    for &n in &o.cantilever {
        let mut row = vec![n as f64];
        for kind in ["rod", "super-helix"] {
            let set = [("kind", kind.to_string()), ("elements", n.to_string()), ("length", "0.01".into())];
            let m = models::build("strand", &pairs(&set))?;
            let c = strand::constants(&Params::resolve("strand", models::info("strand")?.params, &pairs(&set))?)?;
            // the default stopping test is relative to the forces' scale (and the rod's round-off)
            let eq = statics::solve(&m, &StaticSettings { max_iterations: 200, ..StaticSettings::default() })?;
            let drop = -strand::tip(&m, &eq.x).expect("strand tip")[2];
            let exact = c.weight * c.length.powi(4) / (8.0 * c.bend);
            row.push((drop - exact).abs() / exact);
        }
        cant.push(row);
    }
    output::write_atomic(
        &dir.join("cantilever.csv"),
        output::csv_string(&["elements", "rod_rel_err", "super_helix_rel_err"], cant.clone()).as_bytes(),
    )?;
    let order = |col: usize| {
        let (a, b) = (&cant[0], &cant[cant.len() - 1]);
        (a[col] / b[col]).ln() / (b[0] / a[0]).ln()
    };
    let worst_helix = helix_rows.iter().fold(0.0f64, |a, r| a.max(r[1]));
    let last = &cant[cant.len() - 1];
    Ok(Report {
        experiment: "strand".into(),
        figures: vec![
            FigureEntry {
                file: "strand/curvature_torsion".into(),
                title: fig.title.clone(),
                caption: format!(
                    "Discrete Frenet curvature and torsion (frenet.rs, {} samples per element) of the Super-Helix's rest shape against the closed forms: worst relative error κ {ek:.1e}, τ {et:.1e} (second order in the sampling). The centreline is the exact helix for any element count: worst radius error {worst_helix:.1e} over N = 1…40 (strand/natural_helix.csv).",
                    o.samples
                ),
            },
            FigureEntry {
                file: "strand/frenet_frames".into(),
                title: "Frenet frames along a Super-Helix".into(),
                caption: format!(
                    "Tangent (blue), normal (orange, towards the axis) and binormal (green) from frenet.rs along the Super-Helix at rest (L = {length} m, axis vertical). Cantilever tip drop against w·L⁴/8EI (strand/cantilever.csv): at N = {} the rod is off by {:.2e} (order {:.2}; its clamp at the root node with a ghost edge is second order, see the strand model's docs), the Super-Helix by {:.2e} (order {:.2}).",
                    last[0], last[1], order(1), last[2], order(2), length = length
                ),
            },
        ],
        data: vec!["strand/frenet.csv".into(), "strand/natural_helix.csv".into(), "strand/cantilever.csv".into()],
    })
}
