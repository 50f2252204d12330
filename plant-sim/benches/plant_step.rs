//! One plant sample on the default config: saturation, RK4 over Ts with the
//! configured sub-steps (7), the elastic chain (three passive base joints),
//! cogging and the encoder.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use rrr_common::{Config, Reference, Robot};
use rrr_plant_sim::Plant;

fn plant_step(c: &mut Criterion) {
    let cfg = Config::paper();
    // Mid-move state (half way through the quintic: top speed), gravity-
    // compensating torque; every iteration starts from this same state so
    // the measurement does not drift with the simulated motion.
    let reference = Reference::from_config(&cfg.reference);
    let mid = reference.at(cfg.reference.dwell_before + 0.5 * cfg.reference.duration);
    let mut plant = Plant::new(&cfg);
    plant.set_state(
        &[mid.q[0], mid.q[1], mid.q[2]],
        &[mid.qd[0], mid.qd[1], mid.qd[2]],
    );
    let g = Robot::from_config(&cfg.robot).gravity_torque(&mid.q);
    let tau = [g[0], g[1], g[2]];
    c.bench_function(
        &format!("plant_step_rk4_{}_substeps", cfg.plant.substeps),
        |b| {
            b.iter_batched_ref(
                || plant.clone(),
                |p| black_box(p.step(black_box(&tau))),
                BatchSize::SmallInput,
            )
        },
    );
}

criterion_group!(benches, plant_step);
criterion_main!(benches);
