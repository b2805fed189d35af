//! One implicit step of Super-Helix strands (`strand kind=super-helix`): 100 independent strands ×
//! 10 elements (semi-implicit and backward Euler), the cost of one strand against the element count
//! (5, 10, 20, 40), and the split of one strand's step into frames pass, mass matrix (read off the
//! frames), Jacobians and factorisation at each count (the tested reference paths at 10 elements,
//! and sparse LU against `auto`'s block-lu, and the pass for a bundle of four strands side by
//! side). Run: `cargo bench --bench strands`. The fields of a strand share one
//! [`Frames`] pass per state `(q, q̇)`, so "forces" and "jacobians" repeat at one state measure
//! the sums and products after that pass; "frames-update" is the pass itself (once per state).
//! The step benches alternate between two states so that these per-state caches miss as in a run.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use pbm_testbed::integrators::{self, NewtonSettings, State, Workspace};
use pbm_testbed::models;
use pbm_testbed::super_helix::analytic::Frames;
use pbm_testbed::super_helix::kinematics::{mass_matrix, MassBuf};
use pbm_testbed::super_helix::mass::{mass_matrix_by_twists, TwistBuf};
use std::hint::black_box;

/// The natural helix of the bench strands (1/m).
const CURVATURE: f64 = 30.0;
const TORSION: f64 = 10.0;

fn strand(elements: usize, strands: usize) -> pbm_testbed::Model {
    let p = [
        ("kind", "super-helix".to_string()),
        ("elements", elements.to_string()),
        ("strands", strands.to_string()),
        ("curvature", CURVATURE.to_string()),
        ("torsion", TORSION.to_string()),
    ];
    models::build("strand", &p.map(|(k, v)| (k.to_string(), v))).unwrap()
}

/// A state in motion: the natural helix (the rest shape without gravity) released under gravity,
/// after 20 semi-implicit steps of 1 ms, each strand from its own shape (the natural helix's
/// curvature and torsion within ±5 %, its own per coordinate): no two strands share a state, as
/// on a head, so no strand's frames pass can be skipped for another's (they are cached by the
/// bits of the state). (Released from the straight start instead, the twist springs act on
/// coordinates with almost no inertia — a straight strand's centreline does not move when it
/// twists — and the linearised steps run away to |q| ~ 1e9: backward Euler's Newton then cannot
/// converge from that state.)
fn moving(m: &pbm_testbed::Model) -> State {
    let si = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let mut ws = Workspace::new(m, "auto").unwrap();
    let mut s = State::initial(m);
    for (i, y) in s.y.iter_mut().enumerate() {
        *y = [TORSION, 0.0, CURVATURE][i % 3] * (1.0 + 0.05 * (1.7 * i as f64).sin());
    }
    for _ in 0..20 {
        si.step(m, &mut s, 1e-3, &mut ws).unwrap();
    }
    s
}

/// Two consecutive states of [`moving`]: the step benches alternate between them, because the
/// frames and the mass matrix are cached by the bits of the last state — stepping from one state
/// over and over would measure a step that never rebuilds them (real runs rebuild every step).
fn moving_pair(m: &pbm_testbed::Model) -> [State; 2] {
    let si = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let mut ws = Workspace::new(m, "auto").unwrap();
    let a = moving(m);
    let mut b = a.clone();
    si.step(m, &mut b, 1e-3, &mut ws).unwrap();
    [a, b]
}

fn step_bench(c: &mut Criterion, group: &str, m: &pbm_testbed::Model, methods: &[&str]) {
    let starts = moving_pair(m);
    let mut g = c.benchmark_group(group);
    g.sample_size(20);
    for &name in methods {
        let integ = integrators::by_name(name, NewtonSettings::default()).unwrap();
        let mut ws = Workspace::new(m, "auto").unwrap();
        integ.prepare(m, &mut ws).unwrap();
        let mut k = 0usize;
        g.bench_function(format!("{name}/h=1e-3"), |b| {
            b.iter_batched_ref(
                || {
                    k += 1;
                    starts[k % 2].clone()
                },
                |s| black_box(integ.step(m, s, 1e-3, &mut ws).unwrap()),
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

fn bench_strands(c: &mut Criterion) {
    step_bench(c, "super-helix-100x10", &strand(10, 100), &["semi-implicit", "backward-euler"]);
    for n in [5, 10, 20, 40] {
        step_bench(c, &format!("super-helix-1x{n}"), &strand(n, 1), &["semi-implicit"]);
    }
    for n in [5, 10, 20, 40] {
        split(c, n, n == 10);
    }
}

/// The split of one semi-implicit step of one strand of `elements`; with `references`, the
/// tested reference paths too (A/B under the same load).
fn split(c: &mut Criterion, elements: usize, references: bool) {
    let m = strand(elements, 1);
    let s = moving(&m);
    let n = m.ndof();
    let mut ws = Workspace::new(&m, "auto").unwrap();
    let mut g = c.benchmark_group(format!("super-helix-1x{elements}-split"));
    let geom = models::strand_super_helix::geometry_of(&m).unwrap();
    let mut values = vec![0.0; n * n];
    // The frames pass (once per state, shared by mass, forces and Jacobians), and the model's
    // O(N²) mass matrix read off it.
    let mut frames = Frames::<1>::new(&geom);
    g.bench_function("frames-update", |b| b.iter(|| frames.update(black_box(&[&s.y]), &[&s.v])));
    frames.update(&[&s.y], &[&s.v]);
    g.bench_function("mass-matrix-from-frames", |b| b.iter(|| frames.mass_matrix(0, black_box(&mut values))));
    // The mass matrix by its own pass of the twists (when no velocity is known: explicit steps).
    let mut tw = TwistBuf::new(&geom);
    g.bench_function("mass-matrix-by-twists", |b| {
        b.iter(|| mass_matrix_by_twists(&geom, black_box(&s.y), &mut tw, &mut values))
    });
    if references {
        // The same pass for a bundle of four strands side by side (lanes, wide registers when
        // the processor has them): per strand a quarter of this.
        let mut bundle = Frames::<4>::new(&geom);
        let (q4, v4) = ([&s.y[..]; 4], [&s.v[..]; 4]);
        g.bench_function("frames-update-bundle-of-4", |b| {
            b.iter(|| pbm_testbed::super_helix::lanes::with_wide_registers(|| bundle.update(black_box(&q4), &v4)))
        });
        // The O(N³) quadrature per point, the frames on nested dual numbers.
        let mut buf = MassBuf::new(&geom);
        g.bench_function("mass-matrix", |b| b.iter(|| mass_matrix(&geom, black_box(&s.y), &mut buf, &mut values)));
        g.bench_function("frames-update-by-duals", |b| b.iter(|| frames.update_by_duals(black_box(&s.y), &s.v)));
        let mut f = vec![0.0; n];
        g.bench_function("forces", |b| b.iter(|| m.force(black_box(&s.y), &s.v, 0.0, &mut f)));
    }
    g.bench_function("jacobians", |b| b.iter(|| ws.asm.eval_jacobians(&m, black_box(&s.y), &s.v, 0.0)));
    ws.asm.eval_mass(&m, &s.y);
    ws.asm.eval_jacobians(&m, &s.y, &s.v, 0.0);
    ws.asm.assemble(1.0, 1e-3, 1e-6);
    g.bench_function("factorisation", |b| b.iter(|| ws.solver.factor(black_box(&ws.asm.system)).unwrap()));
    if references {
        // The same factorisation by sparse LU (the automatic choice before block-lu).
        let mut lu = pbm_testbed::solvers::by_name("sparse-lu", false).unwrap();
        lu.analyze(&ws.asm.system).unwrap();
        g.bench_function("factorisation-sparse-lu", |b| b.iter(|| lu.factor(black_box(&ws.asm.system)).unwrap()));
    }
    g.finish();
}

criterion_group!(benches, bench_strands);
criterion_main!(benches);
