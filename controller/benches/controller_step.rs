//! One controller sample on the default config: observer update, DSMC and
//! computed torque (`Controller::step`), the controller's per-tick compute.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use rrr_common::{Config, Reference};
use rrr_controller::Controller;

fn controller_step(c: &mut Criterion) {
    let cfg = Config::paper();
    let mut ctl = Controller::new(&cfg).unwrap_or_else(|e| panic!("Controller::new: {e}"));
    let reference = Reference::from_config(&cfg.reference);
    let (ts, p) = (cfg.timing.ts, cfg.observer.p as i64);
    // Measurements y(k) = q_r(k − p) over the move (k = 500 … 3500), so the
    // quintic, the RNEA and the sliding-mode law all see mid-motion values.
    let (k0, k1) = (
        (cfg.reference.dwell_before / ts) as u64,
        ((cfg.reference.dwell_before + cfg.reference.duration) / ts) as u64,
    );
    let ys: Vec<[f64; 3]> = (k0..k1)
        .map(|k| {
            let q = reference.at_sample(k as i64 - p, ts).q;
            [q[0], q[1], q[2]]
        })
        .collect();
    let mut i = 0usize;
    c.bench_function("controller_step", |b| {
        b.iter(|| {
            i = if i + 1 == ys.len() { 0 } else { i + 1 };
            black_box(ctl.step(black_box(k0 + i as u64), black_box(&ys[i])))
        })
    });
}

criterion_group!(benches, controller_step);
criterion_main!(benches);
