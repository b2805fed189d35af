//! Semi-implicit steps of `S` Super-Helix strands × `N` elements for instruction counts under
//! callgrind (the bench's moving states, alternating so the per-state caches miss as in a run):
//!
//! ```text
//! cargo build --release --example strand_profile
//! valgrind --tool=callgrind --dump-instr=no --toggle-collect='*measured*' \
//!     target/release/examples/strand_profile 100 10 4
//! callgrind_annotate callgrind.out.<pid>
//! ```
//!
//! Arguments: strands (100), elements (10), steps (4). Instructions per step = total / steps.
//! Outside callgrind the steps' fastest and median wall-clock times are a quick A/B check (criterion's
//! `benches/strands.rs` is the measurement).

use pbm_testbed::integrators::{self, NewtonSettings, State, Workspace};
use pbm_testbed::models;

fn main() {
    let arg = |i: usize, d: usize| std::env::args().nth(i).and_then(|a| a.parse().ok()).unwrap_or(d);
    let (strands, elements, steps) = (arg(1, 100), arg(2, 10), arg(3, 4));
    let p = [
        ("kind", "super-helix".to_string()),
        ("elements", elements.to_string()),
        ("strands", strands.to_string()),
        ("curvature", "30".to_string()),
        ("torsion", "10".to_string()),
    ];
    let m = models::build("strand", &p.map(|(k, v)| (k.to_string(), v))).unwrap();
    let si = integrators::by_name("semi-implicit", NewtonSettings::default()).unwrap();
    let mut ws = Workspace::new(&m, "auto").unwrap();
    let mut s = State::initial(&m);
    // (each strand its own shape, as in `benches/strands.rs`: no frames pass is skipped for
    // another strand's)
    for (i, y) in s.y.iter_mut().enumerate() {
        *y = [10.0, 0.0, 30.0][i % 3] * (1.0 + 0.05 * (1.7 * i as f64).sin());
    }
    for _ in 0..20 {
        si.step(&m, &mut s, 1e-3, &mut ws).unwrap();
    }
    let mut b = s.clone();
    si.step(&m, &mut b, 1e-3, &mut ws).unwrap();
    let starts = [s, b];
    let mut ws = Workspace::new(&m, "auto").unwrap();
    si.prepare(&m, &mut ws).unwrap();
    let mut sum = 0.0;
    let mut times = Vec::with_capacity(steps);
    for k in 0..steps {
        let mut st = starts[k % 2].clone();
        let clock = std::time::Instant::now();
        measured(si.as_ref(), &m, &mut st, &mut ws);
        times.push(clock.elapsed().as_secs_f64());
        sum += st.y.iter().sum::<f64>();
    }
    times.sort_by(f64::total_cmp);
    let (fastest, median) = (times[0], times[times.len() / 2]);
    println!("{strands} strands x {elements} elements, {steps} steps: checksum {sum:.17e}, step fastest {:.3} ms, median {:.3} ms", 1e3 * fastest, 1e3 * median);
}

/// The measured step (callgrind collects inside this function only).
#[inline(never)]
fn measured(si: &dyn integrators::Integrator, m: &pbm_testbed::Model, s: &mut State, ws: &mut Workspace) {
    si.step(m, s, 1e-3, ws).unwrap();
}
