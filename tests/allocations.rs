//! A step allocates nothing once a run has started: a counting global allocator around steps of
//! every integrator and solver on the chain and on every catalogue model.

use pbm_testbed::integrators::{self, NewtonSettings, State, Workspace};
use pbm_testbed::models;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Set on the test's own thread: the harness's threads (its timer prints "running for over
    /// 60 seconds" on a slow machine) allocate too, and must not count against a step.
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTED.try_with(Cell::get).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Model × integrator × solver combinations whose steps fail at the test's step sizes (each
/// with the reason): their allocations cannot be counted. Every other combination that is not
/// refused up front (a lower-triangle solver on non-symmetric Jacobians, the first-order form on a
/// non-diagonal mass) must run all its steps, and an entry here whose steps do run fails the test,
/// so the list stays exact.
const STEP_FAILS: &[(&str, &str, &str, &str)] = &[
    // the Super-Helix system (dense M(q), damped fields that are not symmetric) is not SPD: CG
    // stalls (from the natural shape the other CG and filtered-PCG combinations do converge)
    ("strand kind=super-helix", "backward-euler", "cg", "CG does not converge"),
    ("strand kind=super-helix", "bdf2", "cg", "CG does not converge"),
];

#[test]
fn steps_allocate_nothing_after_the_first() {
    COUNTED.with(|c| c.set(true));
    // one test function: the counter is global, so no other test may run concurrently
    let mut failures = Vec::new();
    // combinations whose 13 steps ran (and whose allocations were counted), and listed failures
    let (mut ran, mut failed_as_listed) = (0usize, 0usize);
    // Every catalogue model's small instance, plus the Super-Helix strand (not the default kind)
    // released from its natural curl to sag, so that M(q) moves (implicit midpoint and BDF2 take
    // it at their stage, with its tangent). Not from the far-from-rest q = (10, 20, 30) per
    // element used before: from there the stage with M at the stage's configuration does not
    // converge at h = 1e-3 (the released twist rings at h·ω ≈ 30; tests/super_helix.rs).
    let mut cases: Vec<(String, pbm_testbed::Model)> =
        models::CATALOGUE.iter().map(|info| (info.name.to_string(), models::build_small(info).unwrap())).collect();
    let sh = [("kind", "super-helix"), ("elements", "3"), ("strands", "2"), ("damping", "0.3"), ("curvature", "30")];
    let m = models::build("strand", &sh.map(|(k, v)| (k.to_string(), v.to_string()))).unwrap();
    cases.push(("strand kind=super-helix".into(), m));
    // the head with its default (definite, approximate) Jacobians, which the catalogue's small
    // instance replaces by the exact ones for the Jacobian checks
    let hd = [("guides", "4"), ("elements", "4"), ("start", "combed")];
    cases.push((
        "head (default Jacobians)".into(),
        models::build("head", &hd.map(|(k, v)| (k.to_string(), v.to_string()))).unwrap(),
    ));
    // the other starts, with the default Jacobians: curly natural helices (crossing their
    // neighbours, so contact is active from the first step) and straight guides along the normals
    // (curly straight guides are stressed: there the default Jacobians leave Newton's tail linear,
    // NEWTON_HINT, and implicit midpoint fails with the exact ones)
    for (start, curl) in [("rest", "curly"), ("straight", "straight")] {
        let p = [("guides", "4"), ("elements", "4"), ("start", start), ("curl", curl)];
        cases.push((
            format!("head start={start} curl={curl}"),
            models::build("head", &p.map(|(k, v)| (k.to_string(), v.to_string()))).unwrap(),
        ));
    }
    for rh in ["frame-projected", "projected"] {
        let p = [("guides", "4"), ("elements", "4"), ("rod_hessian", rh), ("start", "combed")];
        cases.push((
            format!("head rod_hessian={rh}"),
            models::build("head", &p.map(|(k, v)| (k.to_string(), v.to_string()))).unwrap(),
        ));
    }
    for (label, m) in &cases {
        let m = &*m;
        for &name in &integrators::NAMES {
            for solver in [
                "auto",
                "dense-lu",
                "block-lu",
                "sparse-cholesky",
                "sparse-lu",
                "cg",
                "filtered-pcg",
                "lagged-cholesky",
            ] {
                if m.ndof() > 300 && (solver == "dense-lu" || solver == "block-lu") {
                    continue;
                }
                let integ = integrators::by_name(name, NewtonSettings::default()).unwrap();
                let mut ws = match Workspace::new(m, solver) {
                    Ok(ws) => ws,
                    // a lower-triangle solver refused for a model whose Jacobians are not symmetric
                    Err(e) if !m.symmetric() && pbm_testbed::solvers::SYMMETRIC_ONLY.contains(&solver) => {
                        assert!(e.to_string().contains("not symmetric"), "{label}/{solver}: {e}");
                        continue;
                    }
                    Err(e) => panic!("{label}/{solver}: {e}"),
                };
                if integ.prepare(m, &mut ws).is_err() {
                    // a typed refusal (the first-order form needs a diagonal mass): nothing runs
                    assert!(m.mass.lumped().is_none(), "{label}/{name}: only non-diagonal masses are refused");
                    continue;
                }
                let mut s = State::initial(&m);
                let h = if integ.implicit() { 1e-3 } else { 1e-4 };
                // the first steps may build lazily (e.g. a Cholesky → LU fallback); then none
                let mut error = None;
                for _ in 0..3 {
                    if let Err(e) = integ.step(&m, &mut s, h, &mut ws) {
                        error.get_or_insert(e.to_string());
                    }
                }
                let before = ALLOCATIONS.load(Ordering::Relaxed);
                for _ in 0..10 {
                    if let Err(e) = integ.step(&m, &mut s, h, &mut ws) {
                        error.get_or_insert(e.to_string());
                    }
                }
                let allocated = ALLOCATIONS.load(Ordering::Relaxed) - before;
                let listed = STEP_FAILS.iter().any(|&(l, n, so, _)| l == label && n == name && so == solver);
                match error {
                    None if allocated > 0 => {
                        failures.push(format!("{label}/{name}/{solver}: {allocated} allocations in 10 steps"))
                    }
                    None if listed => failures.push(format!(
                        "{label}/{name}/{solver}: listed in STEP_FAILS but its steps ran: take it off the list"
                    )),
                    None => ran += 1,
                    // a step that fails returns early, so its allocations were not counted
                    Some(e) if !listed => failures.push(format!(
                        "{label}/{name}/{solver}: a step failed, so its allocations went unchecked: {e}"
                    )),
                    Some(_) => failed_as_listed += 1,
                }
            }
        }
    }
    assert_eq!(
        failed_as_listed + failures.iter().filter(|f| f.contains("listed in STEP_FAILS")).count(),
        STEP_FAILS.len(),
        "every STEP_FAILS entry names a combination that is tried"
    );
    eprintln!("allocations: {ran} model × integrator × solver combinations ran and were counted, {failed_as_listed} failed their steps as listed");
    // the filter path: sliding constraints through filtered PCG (symmetric, definite cloth), and
    // the multigrid-preconditioned CG on a cloth grid (17² nodes: two levels below the finest)
    let cases = [
        (
            "cloth top-edge-sliding",
            &[("n", "6"), ("pins", "top-edge-sliding"), ("definite", "true"), ("damping_jacobian", "bw")][..],
            "filtered-pcg",
        ),
        ("cloth", &[("n", "17"), ("definite", "true"), ("damping_jacobian", "bw")][..], "pcg-multigrid"),
        ("cloth", &[("n", "17"), ("definite", "true"), ("damping_jacobian", "bw")][..], "lagged-cholesky"),
    ];
    for (label, params, solver) in cases {
        let params: Vec<(String, String)> = params.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        let m = models::build("cloth", &params).unwrap();
        for name in ["semi-implicit", "backward-euler"] {
            let integ = integrators::by_name(name, NewtonSettings::default()).unwrap();
            let mut ws = Workspace::new(&m, solver).unwrap();
            let mut s = State::initial(&m);
            integ.step(&m, &mut s, 1.0 / 60.0, &mut ws).unwrap();
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            for _ in 0..10 {
                integ.step(&m, &mut s, 1.0 / 60.0, &mut ws).unwrap();
            }
            let allocated = ALLOCATIONS.load(Ordering::Relaxed) - before;
            if allocated > 0 {
                failures.push(format!("{label}/{name}/{solver}: {allocated} allocations in 10 steps"));
            }
        }
    }
    // the non-symmetric paths users take: the damped chain (block-tridiagonal LU, by name and as
    // `auto` picks it) and the default cloth (exact damping Jacobian) with the GMRES solvers, with
    // each Newton Jacobian policy
    let cases = [
        ("chain", &[("n", "30"), ("c", "0.1")][..], "block-tridiagonal-lu"),
        ("chain", &[("n", "30"), ("c", "0.1")][..], "auto"),
        ("cloth", &[("n", "8")][..], "gmres-cholesky"),
        ("cloth", &[("n", "8")][..], "gmres-lagged-cholesky"),
        ("cloth", &[("n", "8")][..], "auto"),
    ];
    for (label, params, solver) in cases {
        let params: Vec<(String, String)> = params.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        let m = models::build(label, &params).unwrap();
        for name in ["semi-implicit", "backward-euler", "implicit-midpoint", "bdf2"] {
            for policy in pbm_testbed::integrators::JacobianPolicy::NAMES {
                let settings = NewtonSettings {
                    jacobian: pbm_testbed::integrators::JacobianPolicy::parse(policy).unwrap(),
                    ..NewtonSettings::default()
                };
                let integ = integrators::by_name(name, settings).unwrap();
                let mut ws = Workspace::new(&m, solver).unwrap();
                let mut s = State::initial(&m);
                let h = if label == "cloth" { 1.0 / 60.0 } else { 1e-3 };
                for _ in 0..3 {
                    integ.step(&m, &mut s, h, &mut ws).unwrap();
                }
                let before = ALLOCATIONS.load(Ordering::Relaxed);
                for _ in 0..10 {
                    integ.step(&m, &mut s, h, &mut ws).unwrap();
                }
                let allocated = ALLOCATIONS.load(Ordering::Relaxed) - before;
                if allocated > 0 {
                    failures.push(format!(
                        "{label} {params:?}/{name}/{solver}/{policy}: {allocated} allocations in 10 steps"
                    ));
                }
            }
        }
    }
    // solvers that allocate in every factorisation, by design, each with the reason; an entry
    // whose steps stop allocating fails the test, so the list stays exact
    const ALLOCATES: &[(&str, &str)] = &[(
        "sparse-lu-supernodal",
        "faer's supernodal numeric LU allocates its update blocks on every call (measured cheaper on the cloth than the simplicial LU that does not)",
    )];
    for (solver, _why) in ALLOCATES {
        // (32² nodes: on much smaller grids faer's flop ratio picks its simplicial LU)
        let m = models::build("cloth", &[("n".to_string(), "32".to_string())]).unwrap();
        let integ = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
        let mut ws = Workspace::new(&m, solver).unwrap();
        let mut s = State::initial(&m);
        integ.step(&m, &mut s, 1.0 / 60.0, &mut ws).unwrap();
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        integ.step(&m, &mut s, 1.0 / 60.0, &mut ws).unwrap();
        if ALLOCATIONS.load(Ordering::Relaxed) == before {
            failures.push(format!("{solver}: listed in ALLOCATES but a step allocated nothing: take it off the list"));
        }
    }
    // the head's per-step hooks as the driver calls them (scripted motion and contact refresh
    // before the step, the impulses between guides after it), on curly guides that do collide
    let params: Vec<(String, String)> = [("guides", "100"), ("elements", "6"), ("curl", "curly"), ("start", "combed")]
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    let (m, scene) = models::head::build_scene(
        &pbm_testbed::params::Params::resolve("head", &models::head::SPECS, &params).unwrap(),
    )
    .unwrap();
    let integ = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let mut ws = Workspace::new(&m, "auto").unwrap();
    let mut s = State::initial(&m);
    let h = 1.0 / 60.0;
    let mut step = |s: &mut State| {
        m.begin_step(s.t, h, &mut s.y, &mut s.v);
        integ.step(&m, s, h, &mut ws).unwrap();
        m.end_step(s.t, h, &mut s.y, &mut s.v);
    };
    for _ in 0..3 {
        step(&mut s);
    }
    let impulses = || scene.impacts.as_ref().expect("on by default").stats().impulses;
    let (before, impulses_before) = (ALLOCATIONS.load(Ordering::Relaxed), impulses());
    for _ in 0..10 {
        step(&mut s);
    }
    let allocated = ALLOCATIONS.load(Ordering::Relaxed) - before;
    assert!(
        impulses() > impulses_before,
        "no impulses between the curly guides in the counted steps: the hook check would be vacuous"
    );
    if allocated > 0 {
        failures.push(format!("head hooks (begin_step, step, end_step): {allocated} allocations in 10 steps"));
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
