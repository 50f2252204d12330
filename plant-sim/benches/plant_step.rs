//! One plant sample on the default config: saturation, RK4 over Ts with as
//! many sub-steps as the friction's stiffness asks (`substeps_for`), the
//! elastic chain (three passive base joints), cogging and the encoder. At
//! top speed it takes one sub-step; at rest, where the run spends a third of
//! its samples and most of its time, it takes five.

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
    let mut bench = |name: &str, plant: &Plant, tau: [f64; 3]| {
        c.bench_function(name, |b| {
            b.iter_batched_ref(
                || plant.clone(),
                |p| black_box(p.step(black_box(&tau))),
                BatchSize::SmallInput,
            )
        });
    };
    bench("plant_step_at_top_speed", &plant, tau);
    // At rest at the start, held against gravity.
    let rest = Plant::new(&cfg);
    let g0 = Robot::from_config(&cfg.robot)
        .gravity_torque(&nalgebra::Vector3::from(cfg.reference.start));
    bench("plant_step_at_rest", &rest, [g0[0], g0[1], g0[2]]);
}

criterion_group!(benches, plant_step);
criterion_main!(benches);
