//! One controller sample on the default config, for every registered law:
//! observer update, the law and computed torque (`Controller::step`), the
//! controller's per-tick compute. Besides criterion's estimate of the mean,
//! it prints each law's p50 and p99 over 100 passes of the move, one step
//! timed at a time (the issue-30 target: p99 ≤ 5 µs).

use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use rrr_common::{Config, Reference};
use rrr_controller::laws::LAWS;
use rrr_controller::Controller;

fn config(law: &str) -> Config {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/default.toml");
    let mut cfg = Config::load(std::path::Path::new(path)).unwrap_or_else(|e| panic!("{e}"));
    cfg.controller.law = law.into();
    cfg
}

/// Measurements y(k) = q_r(k − p) over the move, so the quintic, the RNEA
/// and the law all see mid-motion values; and the k they belong to.
fn measurements(cfg: &Config) -> (u64, Vec<[f64; 3]>) {
    let reference = Reference::from_config(&cfg.reference);
    let (ts, p) = (cfg.timing.ts, cfg.observer.p as i64);
    let (k0, k1) = (
        (cfg.reference.dwell_before / ts) as u64,
        ((cfg.reference.dwell_before + cfg.reference.duration) / ts) as u64,
    );
    let ys = (k0..k1)
        .map(|k| {
            let q = reference.at_sample(k as i64 - p, ts).q;
            [q[0], q[1], q[2]]
        })
        .collect();
    (k0, ys)
}

fn percentiles(law: &str, cfg: &Config) {
    let (k0, ys) = measurements(cfg);
    let mut ctl = Controller::new(cfg).unwrap_or_else(|e| panic!("{law}: {e}"));
    let mut ns: Vec<u64> = Vec::with_capacity(100 * ys.len());
    for _ in 0..100 {
        for (i, y) in ys.iter().enumerate() {
            let t = Instant::now();
            black_box(ctl.step(black_box(k0 + i as u64), black_box(y)));
            ns.push(t.elapsed().as_nanos() as u64);
        }
    }
    ns.sort_unstable();
    let at = |q: f64| ns[((ns.len() - 1) as f64 * q) as usize];
    println!(
        "controller_step/{law}: p50 {} ns, p99 {} ns, max {} ns over {} steps",
        at(0.5),
        at(0.99),
        ns[ns.len() - 1],
        ns.len()
    );
}

fn controller_step(c: &mut Criterion) {
    for law in LAWS {
        let cfg = config(law.name);
        let (k0, ys) = measurements(&cfg);
        let mut ctl = Controller::new(&cfg).unwrap_or_else(|e| panic!("{}: {e}", law.name));
        let mut i = 0usize;
        c.bench_function(&format!("controller_step/{}", law.name), |b| {
            b.iter(|| {
                i = if i + 1 == ys.len() { 0 } else { i + 1 };
                black_box(ctl.step(black_box(k0 + i as u64), black_box(&ys[i])))
            })
        });
        percentiles(law.name, &cfg);
    }
}

criterion_group!(benches, controller_step);
criterion_main!(benches);
