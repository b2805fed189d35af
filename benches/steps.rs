//! One integrator step on the chain (n = 1000 particles, 3,000 dofs): semi-implicit against
//! full-Newton backward Euler, assembly and linear solve included, and explicit Euler for scale.
//! Run: `cargo bench --bench steps`.
//!
//! Each timed step starts from the same state, copied (untimed) into the same buffers just before
//! it, as a running simulation reuses its state: with batches of fresh clones a batch of 120 KB
//! states evicted the workspace from the caches between timed steps, and a fresh clone per step
//! put the state in newly allocated memory each time, which a running simulation never does.

use criterion::{criterion_group, criterion_main, Criterion};
use pbm_testbed::assembly::Product;
use pbm_testbed::integrators::{self, NewtonSettings, State, Workspace};
use pbm_testbed::models;
use std::hint::black_box;
use std::time::{Duration, Instant};

fn chain(n: usize) -> pbm_testbed::Model {
    models::build("chain", &[("n".to_string(), n.to_string())]).unwrap()
}

fn bench_steps(c: &mut Criterion) {
    let m = chain(1000);
    // a state in motion: 0.2 s of the falling chain, so springs are stretched and rotated
    let mut start = State::initial(&m);
    {
        let si = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
        let mut ws = Workspace::new(&m, "auto").unwrap();
        for _ in 0..20 {
            si.step(&m, &mut start, 0.01, &mut ws).unwrap();
        }
    }
    let mut group = c.benchmark_group("chain-1000");
    for (name, solver, h) in [
        ("semi-implicit", "auto", 0.01),
        ("semi-implicit", "block-tridiagonal", 0.01),
        ("semi-implicit", "banded-cholesky", 0.01),
        ("semi-implicit", "sparse-cholesky", 0.01),
        ("semi-implicit", "sparse-lu", 0.01),
        ("semi-implicit", "cg", 0.01),
        ("backward-euler", "auto", 0.01),
        ("backward-euler", "auto", 0.001),
        ("explicit-euler", "auto", 1e-4),
    ] {
        let integ = integrators::by_name(name, NewtonSettings::default()).unwrap();
        let mut ws = Workspace::new(&m, solver).unwrap();
        integ.prepare(&m, &mut ws).unwrap();
        let mut s = start.clone();
        group.bench_function(format!("{name}/{solver}/h={h}"), |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    s.clone_from(&start);
                    let t0 = Instant::now();
                    black_box(integ.step(&m, &mut s, h, &mut ws).unwrap());
                    total += t0.elapsed();
                }
                total
            })
        });
    }
    group.finish();
    // how many Newton iterations (the linearised first one included) the backward-Euler steps take
    let be = integrators::by_name("backward-euler", NewtonSettings::default()).unwrap();
    for h in [0.01, 0.001] {
        let mut ws = Workspace::new(&m, "auto").unwrap();
        let st = be.step(&m, &mut start.clone(), h, &mut ws).unwrap();
        eprintln!(
            "backward-euler on chain-1000 at h = {h}: {} Newton iterations, {} factorizations",
            st.newton_iterations, st.factorizations
        );
    }
}

/// One step on the damped chain (n = 1000, k = 100, m = 0.1, L = 0.1, c = 0.1: the exact damping
/// Jacobian is not symmetric) at h = 1e-3, as `pbm simulate` runs it: `auto` (the
/// block-tridiagonal LU) against sparse LU, and backward Euler with each `--newton-jacobian`.
fn bench_damped(c: &mut Criterion) {
    let p = [("n", "1000"), ("k", "100"), ("m", "0.1"), ("L", "0.1"), ("c", "0.1")];
    let m = models::build("chain", &p.map(|(k, v)| (k.to_string(), v.to_string()))).unwrap();
    let h = 1e-3;
    let mut start = State::initial(&m);
    {
        let si = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
        let mut ws = Workspace::new(&m, "auto").unwrap();
        for _ in 0..200 {
            si.step(&m, &mut start, h, &mut ws).unwrap();
        }
    }
    let mut group = c.benchmark_group("chain-1000-damped");
    for (name, solver, jacobian) in [
        ("semi-implicit", "auto", "every-iteration"),
        ("semi-implicit", "sparse-lu", "every-iteration"),
        ("backward-euler", "auto", "every-iteration"),
        ("backward-euler", "sparse-lu", "every-iteration"),
        ("backward-euler", "auto", "every-step"),
        ("backward-euler", "auto", "reuse"),
    ] {
        let settings = NewtonSettings {
            jacobian: integrators::JacobianPolicy::parse(jacobian).unwrap(),
            ..NewtonSettings::default()
        };
        let integ = integrators::by_name(name, settings).unwrap();
        let mut ws = Workspace::new(&m, solver).unwrap();
        integ.prepare(&m, &mut ws).unwrap();
        let mut s = start.clone();
        // a running simulation: each timed step continues from the last (reuse keeps its factor
        // across steps), restarted from the same state every 200 steps (untimed)
        let mut k = 0;
        group.bench_function(format!("{name}/{solver}/{jacobian}/h={h}"), |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    if k % 200 == 0 {
                        s.clone_from(&start);
                    }
                    k += 1;
                    let t0 = Instant::now();
                    black_box(integ.step(&m, &mut s, h, &mut ws).unwrap());
                    total += t0.elapsed();
                }
                total
            })
        });
    }
    group.finish();
}

/// The phases of one semi-implicit step on chain-1000 (`auto` = block-tridiagonal LDLᵀ with the
/// fused assembly), at the same moving state: force + system + right-hand-side product in one pass,
/// the factorisation, and the two triangular solves.
fn bench_phases(c: &mut Criterion) {
    let m = chain(1000);
    let mut s = State::initial(&m);
    let si = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let mut ws = Workspace::new(&m, "auto").unwrap();
    for _ in 0..20 {
        si.step(&m, &mut s, 0.01, &mut ws).unwrap();
    }
    let h = 0.01;
    let n = m.ndof();
    let (xy, xv) = (vec![0.5 * h; n], vec![0.0; n]);
    let mut out = vec![0.0; n];
    let mut f = vec![0.0; n];
    ws.asm.eval_mass(&m, &s.y);
    let mut group = c.benchmark_group("chain-1000-phases");
    group.bench_function("fused-force-system-product", |b| {
        b.iter(|| {
            let product = Product { s: h, xy: &xy, xv: &xv, out: &mut out };
            let target = ws.solver.direct_values();
            ws.asm.assemble_fused(
                &m,
                (black_box(&s.y), &s.v, s.t),
                Some(&mut f),
                (1.0, 0.0, h * h),
                Some(product),
                target,
            );
        })
    });
    group.bench_function("factorisation", |b| b.iter(|| black_box(ws.solver.factor_direct().unwrap())));
    let rhs: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
    let mut x = vec![0.0; n];
    group.bench_function("solve", |b| b.iter(|| ws.solver.solve(&ws.asm.system, black_box(&rhs), &mut x).unwrap()));
    group.finish();
}

criterion_group!(benches, bench_steps, bench_damped, bench_phases);
criterion_main!(benches);
