//! `pbm simulate --obj-every K` writes each model's own geometry: per model, the first and the
//! last frame read back from the files and compared with positions computed independently of the
//! writer (closed forms of the start, the state layouts the model docs give, the Super-Helix
//! kinematics), and with no vertex that is not a position (twists, ghost nodes, curvatures).

use pbm_testbed::super_helix::kinematics::{tip, Geometry};
use std::path::{Path, PathBuf};
use std::process::Command;

/// One OBJ frame read back: vertices, polylines and triangles (0-based).
#[derive(Debug)]
struct Frame {
    v: Vec<[f64; 3]>,
    l: Vec<Vec<usize>>,
    f: Vec<[usize; 3]>,
}

fn read_frame(path: &Path) -> Frame {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut fr = Frame { v: Vec::new(), l: Vec::new(), f: Vec::new() };
    for line in text.lines() {
        let mut it = line.split(' ');
        let tag = it.next().unwrap();
        let idx = |s: &str| s.parse::<usize>().unwrap() - 1;
        match tag {
            "#" => {}
            "v" => {
                let x: Vec<f64> = it.map(|s| s.parse().unwrap()).collect();
                assert_eq!(x.len(), 3, "{line}");
                fr.v.push([x[0], x[1], x[2]]);
            }
            "l" => fr.l.push(it.map(idx).collect()),
            "f" => {
                let t: Vec<usize> = it.map(idx).collect();
                fr.f.push([t[0], t[1], t[2]]);
            }
            other => panic!("unexpected OBJ line '{other}': {line}"),
        }
    }
    let nv = fr.v.len();
    assert!(fr.l.iter().flatten().chain(fr.f.iter().flatten()).all(|&i| i < nv), "an element names a missing vertex");
    fr
}

/// The first and last frames and `x_end` of `pbm simulate` with `args`, `steps` steps and a frame
/// every `every` (`every` divides `steps`, so the last frame is the final state).
fn run(name: &str, args: &[&str], steps: usize, every: usize) -> (Frame, Frame, Vec<f64>) {
    assert_eq!(steps % every, 0);
    let dir: PathBuf = std::env::temp_dir().join(format!("pbm-obj-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (s, k) = (steps.to_string(), every.to_string());
    let mut a: Vec<&str> = vec!["simulate"];
    a.extend_from_slice(args);
    a.extend_from_slice(&["--steps", &s, "--obj-every", &k, "--out", dir.to_str().unwrap()]);
    let out = Command::new(env!("CARGO_BIN_EXE_pbm")).args(&a).output().expect("pbm runs");
    assert!(out.status.success(), "{a:?}: {}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let frames = steps / every + 1;
    assert_eq!(summary["frames"].as_u64(), Some(frames as u64));
    let first = read_frame(&dir.join("frames/frame_00000.obj"));
    let last = read_frame(&dir.join(format!("frames/frame_{:05}.obj", frames - 1)));
    let x_end = exact_array(&std::fs::read_to_string(dir.join("summary.json")).unwrap(), "x_end");
    assert_eq!(x_end.len(), summary["x_end"].as_array().unwrap().len());
    let _ = std::fs::remove_dir_all(&dir);
    (first, last, x_end)
}

/// The numbers of the JSON array `key` in `text`, parsed exactly (`str::parse`; serde_json's
/// default float parsing may miss the nearest double by an ulp).
fn exact_array(text: &str, key: &str) -> Vec<f64> {
    let start = text.find(&format!("\"{key}\": [")).expect("the key") + key.len() + 5;
    let end = start + text[start..].find(']').expect("the array's end");
    text[start..end].split(',').map(|s| s.trim()).filter(|s| !s.is_empty()).map(|s| s.parse().unwrap()).collect()
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Vertex `v` equals state entries `y[d..d+3]` exactly: both are the same f64 printed in
/// shortest round-trip form (`summary.json` and the OBJ writer).
fn assert_reads(v: &[f64; 3], y: &[f64], d: usize, what: &str) {
    assert_eq!(v, &[y[d], y[d + 1], y[d + 2]], "{what} (dof {d})");
}

#[test]
fn oscillator_frame_is_its_mass_on_the_x_axis_and_its_anchor_joined_by_a_line() {
    let (first, last, x) = run(
        "osc",
        &["--model", "oscillator", "--param", "x0=0.7", "--integrator", "symplectic-euler", "--h", "0.01"],
        20,
        5,
    );
    for (fr, xm) in [(&first, 0.7), (&last, x[0])] {
        assert_eq!(fr.v, vec![[0.0, 0.0, 0.0], [xm, 0.0, 0.0]]);
        assert_eq!((fr.l.clone(), fr.f.len()), (vec![vec![0, 1]], 0));
    }
    assert!(x[0] != 0.7, "the mass moved");
}

#[test]
fn chain_frame_is_the_pin_and_the_particles_as_one_polyline() {
    let (n, l) = (5, 0.1);
    let (first, last, x) =
        run("chain", &["--model", "chain", "--param", "n=5", "--integrator", "backward-euler", "--h", "0.01"], 10, 5);
    // the start: particle i at (i·L, 0, 0), the pin at the origin
    let start: Vec<[f64; 3]> = (0..=n).map(|i| [i as f64 * l, 0.0, 0.0]).collect();
    assert_eq!(first.v.len(), n + 1);
    for (v, w) in first.v.iter().zip(&start) {
        assert!(dist(v, w) <= 1e-16, "{v:?} vs {w:?}");
    }
    assert_eq!(first.l, vec![(0..=n).collect::<Vec<_>>()]);
    assert_eq!(last.v[0], [0.0; 3]);
    for i in 0..n {
        assert_reads(&last.v[i + 1], &x, 3 * i, "chain particle");
    }
}

#[test]
fn cube_frame_is_its_particles_and_every_spring_as_a_line() {
    let (first, last, x) =
        run("cube", &["--model", "cube", "--param", "n=3", "--integrator", "semi-implicit", "--h", "0.005"], 10, 10);
    let m = pbm_testbed::models::build("cube", &[("n".into(), "3".into())]).unwrap();
    assert_eq!(first.v.len(), 27);
    for (p, v) in first.v.iter().enumerate() {
        assert_reads(v, &m.y0, 3 * p, "cube start");
    }
    // 54 structural + 104 shear + 27 bend springs (hand count in models::cube), each a 2-point
    // line whose length at the undeformed start is a rest length a·{1, √2, √3, 2}, a = 0.25 m
    assert_eq!(first.l.len(), 54 + 104 + 27);
    let a = 0.25;
    let rests = [a, a * 2f64.sqrt(), a * 3f64.sqrt(), 2.0 * a];
    let mut per_rest = [0usize; 4];
    for line in &first.l {
        assert_eq!(line.len(), 2);
        let len = dist(&first.v[line[0]], &first.v[line[1]]);
        let k = rests.iter().position(|r| (len - r).abs() < 1e-15).unwrap_or_else(|| panic!("a line of length {len}"));
        per_rest[k] += 1;
    }
    // axis neighbours 54; face diagonals 72; body diagonals 32; two apart 27
    assert_eq!(per_rest, [54, 72, 32, 27]);
    for (p, v) in last.v.iter().enumerate() {
        assert_reads(v, &x, 3 * p, "cube end");
    }
    assert_eq!(first.l, last.l);
}

#[test]
fn cloth_frame_is_its_nodes_and_triangles() {
    let n = 5;
    let (first, last, x) =
        run("cloth", &["--model", "cloth", "--param", "n=5", "--integrator", "semi-implicit", "--h", "0.01"], 6, 3);
    // hang scene at rest: node (r, c) at (c·l − ½, 0, −r·l), l = 1/4
    let l = 0.25;
    assert_eq!(first.v.len(), n * n);
    for (i, v) in first.v.iter().enumerate() {
        let (r, c) = (i / n, i % n);
        assert!(dist(v, &[c as f64 * l - 0.5, 0.0, -(r as f64) * l]) <= 1e-16, "node {i}: {v:?}");
    }
    // 2(n−1)² triangles of area l²/2, each corner a node, no polylines
    assert_eq!((first.f.len(), first.l.len()), (2 * (n - 1) * (n - 1), 0));
    for t in &first.f {
        let (p, q, s) = (first.v[t[0]], first.v[t[1]], first.v[t[2]]);
        let (u, w) = ([q[0] - p[0], q[2] - p[2]], [s[0] - p[0], s[2] - p[2]]);
        assert!((0.5 * (u[0] * w[1] - u[1] * w[0]).abs() - 0.5 * l * l).abs() < 1e-16, "{t:?}");
    }
    for (i, v) in last.v.iter().enumerate() {
        assert_reads(v, &x, 3 * i, "cloth end");
    }
    assert_eq!(first.f, last.f);
}

#[test]
fn rod_strand_frame_is_its_centreline_nodes_without_twists_or_the_ghost() {
    let ne = 6;
    let (first, last, x) = run(
        "rod",
        &[
            "--model",
            "strand",
            "--param",
            "elements=6",
            "--param",
            "start=straight",
            "--integrator",
            "backward-euler",
            "--h",
            "0.001",
        ],
        4,
        2,
    );
    // straight start: x_j = (j·Δl, 0, 0), Δl = 0.1/6; N + 1 vertices, one polyline root → tip
    let dl = 0.1 / ne as f64;
    assert_eq!(first.v.len(), ne + 1, "no twist angles or ghost node as vertices");
    for (j, v) in first.v.iter().enumerate() {
        assert!(dist(v, &[j as f64 * dl, 0.0, 0.0]) <= 1e-17, "node {j}: {v:?}");
    }
    assert_eq!(first.l, vec![(0..=ne).collect::<Vec<_>>()]);
    // the end: the nodes of the layout [x₀ … x_N, θ₀ … θ_{N−1}, x₋₁, θ₋₁]
    assert_eq!(x.len(), 4 * ne + 7);
    for (j, v) in last.v.iter().enumerate() {
        assert_reads(v, &x, 3 * j, "rod node");
    }
    assert!(last.v[ne][2] < 0.0, "the tip sags");
}

/// The point at arc length `s` of the helix leaving the origin along `+x` with Darboux vector
/// `Ω = (τ, 0, κ)` in the root frame: `r(s) = (a·e₀)s·a + sin(ωs)/ω·(e₀ − (a·e₀)a) +
/// (1 − cos ωs)/ω·a × e₀`, `ω = |Ω|`, `a = Ω/ω` (the tangent turns about `a` at rate `ω`).
fn helix(tau: f64, kappa: f64, s: f64) -> [f64; 3] {
    let w = (tau * tau + kappa * kappa).sqrt();
    let a = [tau / w, 0.0, kappa / w];
    let c = a[0];
    let axe0 = [0.0, a[2], -a[1]];
    let (sn, cs) = (w * s).sin_cos();
    [0, 1, 2].map(|i| c * s * a[i] + sn / w * ((i == 0) as u8 as f64 - c * a[i]) + (1.0 - cs) / w * axe0[i])
}

#[test]
fn super_helix_frame_is_each_strands_centreline_at_element_ends() {
    let (ne, strands, len, tau, kappa) = (5, 2, 0.1, 8.0, 20.0);
    let args = [
        "--model",
        "strand",
        "--param",
        "kind=super-helix",
        "--param",
        "elements=5",
        "--param",
        "strands=2",
        "--param",
        "curvature=20",
        "--param",
        "torsion=8",
        "--integrator",
        "backward-euler",
        "--h",
        "0.001",
    ];
    let (first, last, x) = run("sh", &args, 4, 2);
    let ell = len / ne as f64;
    // the start is the natural helix: element ends on its closed form (1e-15 m: ~100 ulps of
    // the 0.1 m strand, the chained products of five 3×3 rotations)
    assert_eq!(first.v.len(), strands * (ne + 1), "no curvatures as vertices");
    assert_eq!(
        first.l,
        (0..strands).map(|s| (s * (ne + 1)..(s + 1) * (ne + 1)).collect::<Vec<_>>()).collect::<Vec<_>>()
    );
    for s in 0..strands {
        for j in 0..=ne {
            let want = helix(tau, kappa, j as f64 * ell);
            let got = first.v[s * (ne + 1) + j];
            assert!(dist(&got, &want) <= 1e-15, "strand {s} end {j}: {got:?} vs {want:?}");
        }
        // the chord to the tip against its closed form: (c·L)² + (2·sin(ωL/2)/ω)²·(1 − c²)
        let w = (tau * tau + kappa * kappa).sqrt();
        let c = tau / w;
        let chord = ((c * len).powi(2) + (2.0 * (0.5 * w * len).sin() / w).powi(2) * (1.0 - c * c)).sqrt();
        assert!((dist(&first.v[s * (ne + 1) + ne], &[0.0; 3]) - chord).abs() <= 1e-15);
    }
    // the end: vertex j of strand s is the tip of that strand cut after j elements
    let geom = Geometry::disc(ne, ell, 1300.0, 50e-6, true);
    assert_eq!(x.len(), strands * geom.ndof());
    for s in 0..strands {
        let q = &x[s * geom.ndof()..(s + 1) * geom.ndof()];
        for j in 0..=ne {
            let cut = Geometry { elements: j, ..geom };
            let want = tip(&cut, &q[..3 * j]);
            let got = last.v[s * (ne + 1) + j];
            assert!(dist(&got, &want) <= 1e-15, "strand {s} end {j}: {got:?} vs {want:?}");
        }
    }
    assert!(dist(&last.v[ne], &first.v[ne]) > 1e-9, "the strand moved");
}

#[test]
fn head_frame_is_one_centreline_polyline_per_guide_rooted_on_the_scalp() {
    let (guides, ne, r_head) = (4, 4, 0.1);
    let args = [
        "--model",
        "head",
        "--param",
        "guides=4",
        "--param",
        "elements=4",
        "--param",
        "t_start=0",
        "--integrator",
        "semi-implicit",
        "--h",
        "0.016666666666666666",
    ];
    let (first, last, x) = run("head", &args, 6, 3);
    let stride = 4 * ne + 7; // a guide's dofs [x₀ … x_N, θ₀ … θ_{N−1}, x₋₁, θ₋₁]
    assert_eq!(x.len(), guides * stride);
    let m = pbm_testbed::models::build(
        "head",
        &[("guides".into(), "4".into()), ("elements".into(), "4".into()), ("t_start".into(), "0".into())],
    )
    .unwrap();
    for (fr, y) in [(&first, &m.y0), (&last, &x)] {
        assert_eq!(fr.v.len(), guides * (ne + 1), "no twists or ghost nodes as vertices");
        assert_eq!(fr.l.len(), guides);
        for k in 0..guides {
            assert_eq!(fr.l[k], (k * (ne + 1)..(k + 1) * (ne + 1)).collect::<Vec<_>>());
            for j in 0..=ne {
                assert_reads(&fr.v[k * (ne + 1) + j], y, k * stride + 3 * j, "guide node");
            }
            // the root on the scalp sphere (the head turns about its centre)
            let root = dist(&fr.v[k * (ne + 1)], &[0.0; 3]);
            assert!((root - r_head).abs() <= 1e-15, "guide {k}: |x₀| = {root}");
        }
    }
}

#[test]
fn a_model_without_a_drawing_has_no_obj_frames() {
    let mut m = pbm_testbed::models::build("chain", &[("n".into(), "2".into())]).unwrap();
    assert!(pbm_testbed::obj::drawing_of(&m).is_ok());
    m.drawing = None;
    let e = pbm_testbed::obj::drawing_of(&m).unwrap_err().to_string();
    assert!(e.contains("--obj-every") && e.contains("chain"), "{e}");
}
