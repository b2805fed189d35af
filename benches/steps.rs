//! One integrator step on the chain (n = 1000 particles, 3,000 dofs): semi-implicit against
//! full-Newton backward Euler, assembly and linear solve included, and explicit Euler for scale.
//! Run: `cargo bench --bench steps`.
//!
//! Each timed step starts from a fresh clone of the same state, made untimed just before it
//! (`BatchSize::PerIteration`): with batches of clones (`SmallInput`) a batch of 120 KB states
//! evicted the workspace from the caches between timed steps, which a running simulation never does.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use pbm_testbed::integrators::{self, NewtonSettings, State, Workspace};
use pbm_testbed::models;
use std::hint::black_box;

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
        group.bench_function(format!("{name}/{solver}/h={h}"), |b| {
            b.iter_batched_ref(
                || start.clone(),
                |s| {
                    black_box(integ.step(&m, s, h, &mut ws).unwrap());
                },
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
    // how many Newton iterations (the linearised first one included) the backward-Euler steps take
    let be = integrators::by_name("backward-euler", NewtonSettings::default()).unwrap();
    for h in [0.01, 0.001] {
        let mut ws = Workspace::new(&m, "auto").unwrap();
        let st = be.step(&m, &mut start.clone(), h, &mut ws).unwrap();
        eprintln!("backward-euler on chain-1000 at h = {h}: {} Newton iterations, {} factorizations", st.newton_iterations, st.factorizations);
    }
}

criterion_group!(benches, bench_steps);
criterion_main!(benches);
