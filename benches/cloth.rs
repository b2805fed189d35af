//! One semi-implicit Baraff–Witkin step (Jacobians, assembly, factorisation or PCG, update) on
//! the cloth with stretch, shear and bend (`definite=true damping_jacobian=bw`: SPD system),
//! 16² … 128² nodes, per linear-solver choice; and the factor+solve alone at 64².
//! Run: `cargo bench --bench cloth` (criterion medians; `reports/cloth-perf/` has the phases).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use pbm_testbed::experiments::cloth_perf::{moving_state, perf_cloth, solver_of};
use pbm_testbed::integrators::semi_implicit::SemiImplicit;
use pbm_testbed::integrators::{Integrator, Workspace};
use std::hint::black_box;
use std::time::Duration;

const H: f64 = 1.0 / 60.0;

fn bench_steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("cloth-step");
    group.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(4));
    for n in [16, 32, 64, 128] {
        let m = perf_cloth(n).unwrap();
        let start = moving_state(&m, H, 10).unwrap();
        let choices: &[&str] = if n <= 64 {
            &["auto", "amd-supernodal", "nd-supernodal", "pcg-block-jacobi", "pcg-multigrid", "lagged-cholesky"]
        } else {
            &["auto", "amd-supernodal", "pcg-multigrid", "lagged-cholesky"]
        };
        for &choice in choices {
            let mut ws = Workspace::new(&m, "auto").unwrap();
            if choice != "auto" {
                ws.replace_solver(&m, solver_of(choice)).unwrap();
            }
            // consecutive steps (PCG warm-starts from the previous Δv as in a run)
            let mut s = start.clone();
            group.bench_function(format!("{n}x{n}/{choice}"), |b| {
                b.iter(|| black_box(SemiImplicit.step(&m, &mut s, H, &mut ws).unwrap()))
            });
        }
    }
    group.finish();
}

/// 20 consecutive steps from the same moving start with a fresh solver each time (analysis
/// untimed): for `lagged-cholesky` the run's first factorisation and every refactorisation are
/// in the time, as in a run of 20 steps (divide by 20 for the time per step).
fn bench_runs(c: &mut Criterion) {
    let mut group = c.benchmark_group("cloth-run-20-steps");
    group.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(6));
    for n in [32, 64, 128] {
        let m = perf_cloth(n).unwrap();
        let start = moving_state(&m, H, 10).unwrap();
        for choice in ["auto", "lagged-cholesky"] {
            group.bench_function(format!("{n}x{n}/{choice}"), |b| {
                b.iter_batched(
                    || {
                        let mut ws = Workspace::new(&m, "auto").unwrap();
                        if choice != "auto" {
                            ws.replace_solver(&m, solver_of(choice)).unwrap();
                        }
                        (start.clone(), ws)
                    },
                    |(mut s, mut ws)| {
                        for _ in 0..20 {
                            black_box(SemiImplicit.step(&m, &mut s, H, &mut ws).unwrap());
                        }
                    },
                    BatchSize::PerIteration,
                )
            });
        }
    }
    group.finish();
}

fn bench_factor(c: &mut Criterion) {
    let m = perf_cloth(64).unwrap();
    let s = moving_state(&m, H, 10).unwrap();
    let mut ws = Workspace::new(&m, "auto").unwrap();
    ws.asm.eval_jacobians(&m, &s.y, &s.v, s.t);
    ws.asm.eval_mass(&m, &s.y);
    ws.asm.assemble(1.0, H, H * H);
    let a = ws.asm.system.clone();
    let b: Vec<f64> = (0..a.n).map(|i| (0.37 * i as f64).sin()).collect();
    let mut group = c.benchmark_group("cloth-64x64-factor-solve");
    group.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(4));
    for choice in ["amd-supernodal", "amd-simplicial", "nd-supernodal", "nd-simplicial"] {
        let mut solver = solver_of(choice);
        solver.analyze(&a).unwrap();
        let mut x = vec![0.0; a.n];
        group.bench_function(choice, |bch| {
            bch.iter(|| {
                solver.factor(&a).unwrap();
                black_box(solver.solve(&a, &b, &mut x).unwrap());
            })
        });
    }
    group.bench_function("jacobians", |bch| bch.iter(|| ws.asm.eval_jacobians(&m, &s.y, &s.v, s.t)));
    group.bench_function("assembly", |bch| bch.iter(|| ws.asm.assemble(1.0, H, H * H)));
    group.finish();
}

/// The default cloth (`definite=false damping_jacobian=exact`: a non-symmetric system), one
/// semi-implicit step at h = 1/60 as `pbm simulate` runs it, per solver; 64² also with the stiff
/// `k_stretch=5000 k_shear=500`. Run: `cargo bench --bench cloth -- cloth-default`.
fn bench_default(c: &mut Criterion) {
    let mut group = c.benchmark_group("cloth-default-step");
    group.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(4));
    for (n, stiff) in [(32, false), (64, false), (64, true)] {
        let mut p = vec![("n".to_string(), n.to_string())];
        if stiff {
            p.extend([("k_stretch".to_string(), "5000".to_string()), ("k_shear".to_string(), "500".to_string())]);
        }
        let m = pbm_testbed::models::build("cloth", &p).unwrap();
        let mut start = pbm_testbed::integrators::State::initial(&m);
        {
            let mut ws = Workspace::new(&m, "auto").unwrap();
            for _ in 0..10 {
                SemiImplicit.step(&m, &mut start, H, &mut ws).unwrap();
            }
        }
        let solvers: &[&str] = if n <= 32 {
            &["auto", "gmres-cholesky", "gmres-lagged-cholesky", "sparse-lu-supernodal", "sparse-lu"]
        } else {
            &["auto", "gmres-cholesky", "gmres-lagged-cholesky", "sparse-lu-supernodal"]
        };
        for &solver in solvers {
            let mut ws = Workspace::new(&m, solver).unwrap();
            let mut s = start.clone();
            let label = if stiff { format!("{n}x{n}-stiff/{solver}") } else { format!("{n}x{n}/{solver}") };
            group.bench_function(label, |b| b.iter(|| black_box(SemiImplicit.step(&m, &mut s, H, &mut ws).unwrap())));
        }
    }
    group.finish();
}

criterion_group!(benches, bench_steps, bench_runs, bench_factor, bench_default);
criterion_main!(benches);
