//! Factor + solve time of each linear solver on the implicit-Euler system `A = M + h²·K` of a
//! 3-D chain of particles joined by springs (3×3 block-tridiagonal, SPD).

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, SamplingMode};
use pbm_testbed::solvers::{
    cg::JacobiCg, dense_lu::DenseLu, sparse_cholesky::SparseCholesky, sparse_lu::SparseLu, LinearSolver,
};
use pbm_testbed::sparse::CscMatrix;

/// `M + h²·K` for `particles` particles on a stretched helix, consecutive ones joined by
/// springs of stiffness `k` (mass 0.01, `k = 1000`, `h = 0.01`, springs 10 % over rest length).
fn chain_system(particles: usize) -> CscMatrix {
    let (mass, k, h) = (0.01, 1000.0, 0.01);
    let pos: Vec<[f64; 3]> = (0..particles)
        .map(|i| {
            let t = i as f64 * 0.7;
            [t.cos(), t.sin(), 0.2 * i as f64]
        })
        .collect();
    let block = |p: usize, q: usize| (0..3).flat_map(move |a| (0..3).map(move |b| (3 * p + a, 3 * q + b)));
    let mut entries = Vec::new();
    for p in 0..particles {
        entries.extend(block(p, p));
        if p + 1 < particles {
            entries.extend(block(p, p + 1));
            entries.extend(block(p + 1, p));
        }
    }
    let mut a = CscMatrix::from_pattern(3 * particles, &entries);
    for i in 0..3 * particles {
        a.values[a.diag_idx[i]] += mass;
    }
    for p in 0..particles - 1 {
        let d: Vec<f64> = (0..3).map(|c| pos[p + 1][c] - pos[p][c]).collect();
        let len = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        let rest = len / 1.1;
        // Spring Jacobian block: k·d̂d̂ᵀ + k·(1 − rest/len)·(I − d̂d̂ᵀ), positive definite when stretched.
        for r in 0..3 {
            for c in 0..3 {
                let dd = d[r] * d[c] / (len * len);
                let eye = if r == c { 1.0 } else { 0.0 };
                let kb = h * h * k * (dd + (1.0 - rest / len) * (eye - dd));
                for (pi, qi, sign) in [(p, p, 1.0), (p + 1, p + 1, 1.0), (p, p + 1, -1.0), (p + 1, p, -1.0)] {
                    let idx = a.index_of(3 * pi + r, 3 * qi + c).unwrap();
                    a.values[idx] += sign * kb;
                }
            }
        }
    }
    a
}

fn bench_on(c: &mut Criterion, particles: usize, solvers: Vec<Box<dyn LinearSolver>>) {
    let a = chain_system(particles);
    let b: Vec<f64> = (0..a.n).map(|i| (0.37 * i as f64).sin()).collect();
    let mut group = c.benchmark_group(format!("factor_solve/chain_{}_unknowns", a.n));
    for mut s in solvers {
        s.analyze(&a).unwrap();
        let mut x = vec![0.0; a.n];
        if s.name() == "dense-lu" && a.n > 1000 {
            group.sample_size(10).sampling_mode(SamplingMode::Flat).measurement_time(Duration::from_secs(20));
        }
        group.bench_function(s.name(), |bench| {
            bench.iter(|| {
                x.fill(0.0); // CG starts cold
                s.factor(black_box(&a)).unwrap();
                s.solve(&a, black_box(&b), &mut x).unwrap();
                black_box(&x);
            })
        });
    }
    group.finish();
}

fn solvers(c: &mut Criterion) {
    let all = || -> Vec<Box<dyn LinearSolver>> {
        vec![
            Box::new(SparseCholesky::default()),
            Box::new(SparseLu::default()),
            Box::new(JacobiCg::default()),
            Box::new(DenseLu::default()),
        ]
    };
    bench_on(c, 1000, all()); // 3,000 unknowns
    bench_on(c, 21, all()); // 63 unknowns: where `auto` picks dense LU
}

criterion_group!(benches, solvers);
criterion_main!(benches);
