//! The head of hair: one semi-implicit step of 100 guides with contact (h = 1/60, after 0.5 s of
//! settling; with the driver's per-step hooks: scripted motion and contact refresh before, the
//! impulses between guides and off the head after), interpolation of 10⁵ hairs × 32 points (both cores), and a 1024×1024 render of them.
//! Run: `cargo bench --bench head`.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use pbm_testbed::driver::{self, RunConfig};
use pbm_testbed::hair::interpolation::HairSet;
use pbm_testbed::hair::render::{render, Camera};
use pbm_testbed::integrators::{self, NewtonSettings, Workspace};
use pbm_testbed::models::head::{build_scene, SPECS};
use pbm_testbed::params::Params;
use std::hint::black_box;

fn bench_head(c: &mut Criterion) {
    let (m, sc) = build_scene(&Params::resolve("head", &SPECS, &[("start".into(), "combed".into())]).unwrap()).unwrap();
    let h = 1.0 / 60.0;
    let si = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let start = driver::run(&m, si.as_ref(), &RunConfig::new(h, 30), &mut []).unwrap().state;
    let mut ws = Workspace::new(&m, "auto").unwrap();
    si.prepare(&m, &mut ws).unwrap();
    let mut g = c.benchmark_group("head");
    g.sample_size(20);
    g.bench_function("step/100-guides/semi-implicit", |b| {
        b.iter_batched_ref(
            || start.clone(),
            |s| {
                m.begin_step(s.t, h, &mut s.y, &mut s.v);
                black_box(si.step(&m, s, h, &mut ws).unwrap());
                m.end_step(s.t, h, &mut s.y, &mut s.v);
            },
            BatchSize::SmallInput,
        )
    });
    // the same step with the other definite rod Jacobians (from the same start state)
    for rh in ["frame-projected", "projected"] {
        let (m2, _) = build_scene(
            &Params::resolve("head", &SPECS, &[("rod_hessian".into(), rh.into()), ("start".into(), "combed".into())])
                .unwrap(),
        )
        .unwrap();
        let mut ws2 = Workspace::new(&m2, "auto").unwrap();
        si.prepare(&m2, &mut ws2).unwrap();
        g.bench_function(format!("step/100-guides/semi-implicit/rod_hessian={rh}"), |b| {
            b.iter_batched_ref(
                || start.clone(),
                |s| {
                    m2.begin_step(s.t, h, &mut s.y, &mut s.v);
                    black_box(si.step(&m2, s, h, &mut ws2).unwrap());
                    m2.end_step(s.t, h, &mut s.y, &mut s.v);
                },
                BatchSize::SmallInput,
            )
        });
    }
    let mut hairs = HairSet::new(&sc, 100_000, 32, 0.006, 2024);
    let mut buf = vec![[0.0f32; 3]; 100_000 * 32];
    hairs.sample_guides(&sc, &start.y);
    g.bench_function("interpolate/100000x32", |b| b.iter(|| hairs.interpolate(&sc.head, start.t, black_box(&mut buf))));
    let cam = Camera::head_view(1024, 1024, sc.head.radius, sc.length);
    g.sample_size(10);
    g.bench_function("render/1024/100000-hairs", |b| {
        b.iter(|| black_box(render(&buf, 32, &hairs.tone, &sc.head, start.t, &cam)))
    });
    g.finish();
}

criterion_group!(benches, bench_head);
criterion_main!(benches);
