//! The model's two hot kernels: recursive Newton–Euler (one call per
//! computed-torque sample, four per RK4 sub-step in the plant) and M(q).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use rrr_common::{Config, Robot};

fn dynamics(c: &mut Criterion) {
    let cfg = Config::paper();
    let robot = Robot::from_config(&cfg.robot);
    // A generic mid-motion state: no zero that could short-cut arithmetic.
    let q = Vector3::new(0.7, 1.1, -0.9);
    let qd = Vector3::new(3.1, 2.9, -3.3);
    let qdd = Vector3::new(4.0, -3.5, 5.2);
    c.bench_function("robot_rnea", |b| {
        b.iter(|| {
            black_box(robot.rnea(
                black_box(&q),
                black_box(&qd),
                black_box(&qdd),
                black_box(robot.gravity),
            ))
        })
    });
    c.bench_function("robot_mass_matrix", |b| {
        b.iter(|| black_box(robot.mass_matrix(black_box(&q))))
    });
}

criterion_group!(benches, dynamics);
criterion_main!(benches);
