//! Robot model (section 1 of the core issue): kinematics and eq. (1).

use nalgebra::Vector3;
use rrr_common::Robot;
use rrr_plant_sim::Plant;
use rrr_tests::fixtures::{default_config, Lcg};

fn robot() -> Robot {
    Robot::from_config(&default_config().robot)
}

#[test]
fn forward_kinematics_follows_table_i() {
    let r = robot();
    let f = r.forward_kinematics(&Vector3::zeros());
    // Frame 1 sits d1 above the base; α1 = π/2 turns its y axis onto z0.
    assert!((f[0][(2, 3)] - 0.560).abs() < 1e-12);
    assert!((f[0][(2, 1)] - 1.0).abs() < 1e-12);
    // At q = 0 the arm stretches along x0: a2 + a3 out, d2 + d3 sideways.
    let p = r.tool_point(&Vector3::zeros());
    assert!(
        (p - Vector3::new(0.615, -0.259, 0.560)).norm() < 1e-12,
        "{p}"
    );
    // q2 = π/2 points link 2 straight up.
    let p = r.tool_point(&Vector3::new(0.0, std::f64::consts::FRAC_PI_2, 0.0));
    assert!(
        (p - Vector3::new(0.0, -0.259, 0.560 + 0.615)).norm() < 1e-12,
        "{p}"
    );
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let r = robot();
    let mut rng = Lcg(7);
    for _ in 0..1000 {
        let q = Vector3::new(
            rng.uniform(-7.0, 7.0),
            rng.uniform(-7.0, 7.0),
            rng.uniform(-7.0, 7.0),
        );
        let m = r.mass_matrix(&q);
        assert!((m - m.transpose()).norm() < 1e-12);
        let eig = m.symmetric_eigenvalues();
        assert!(eig.min() > 0.0, "M({q}) has eigenvalues {eig}");
        // Rotor inertias sit on the diagonal: M_ii ≥ Jm_i.
        for i in 0..3 {
            assert!(m[(i, i)] >= r.rotor_inertia[i]);
        }
    }
}

#[test]
fn inverse_dynamics_equals_m_qdd_plus_h() {
    let r = robot();
    let mut rng = Lcg(11);
    for _ in 0..100 {
        let v = |rng: &mut Lcg, a: f64| {
            Vector3::new(rng.uniform(-a, a), rng.uniform(-a, a), rng.uniform(-a, a))
        };
        let (q, qd, qdd) = (v(&mut rng, 4.0), v(&mut rng, 3.0), v(&mut rng, 10.0));
        let direct = r.rnea(&q, &qd, &qdd, r.gravity) + r.rotor_inertia.component_mul(&qdd);
        let split = r.mass_matrix(&q) * qdd + r.bias(&q, &qd);
        assert!((direct - split).norm() < 1e-10, "{direct} vs {split}");
    }
}

#[test]
fn gravity_bias_is_the_gradient_of_potential_energy() {
    let r = robot();
    let mut rng = Lcg(3);
    for _ in 0..50 {
        let q = Vector3::new(
            rng.uniform(-3.0, 3.0),
            rng.uniform(-3.0, 3.0),
            rng.uniform(-3.0, 3.0),
        );
        let g = r.bias(&q, &Vector3::zeros());
        let h = 1e-6;
        for i in 0..3 {
            let mut qp = q;
            let mut qm = q;
            qp[i] += h;
            qm[i] -= h;
            let fd = (r.potential_energy(&qp) - r.potential_energy(&qm)) / (2.0 * h);
            assert!(
                (g[i] - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                "joint {i}: bias {} vs dV/dq {fd}",
                g[i]
            );
        }
    }
}

#[test]
fn free_motion_conserves_energy_without_friction_and_base() {
    let mut cfg = default_config();
    cfg.plant.friction_scale = 0.0;
    cfg.plant.base.enabled = false;
    let mut plant = Plant::new(&cfg);
    plant.set_state(&[0.2, 0.4, -0.9], &[1.5, -2.0, 3.0]);
    let e0 = plant.energy();
    let mut worst: f64 = 0.0;
    for _ in 0..1000 {
        plant.step(&[0.0; 3]);
        worst = worst.max(((plant.energy() - e0) / e0).abs());
    }
    assert!(worst < 1e-6, "relative energy drift {worst:e} over 1 s");
    // And the robot really moved.
    assert!((plant.q()[2] + 0.9).abs() > 0.5);
}

#[test]
fn base_and_link_exchange_energy_without_loss_when_undamped() {
    let mut cfg = default_config();
    cfg.plant.friction_scale = 0.0;
    cfg.plant.base.damping_ratio = 0.0;
    let mut plant = Plant::new(&cfg);
    plant.set_state(&[0.0, 0.3, -0.5], &[2.0, 0.0, 0.0]);
    let e0 = plant.energy();
    for _ in 0..1000 {
        // A constant motor torque is internal between base and link 1: it
        // does work, so energy is checked with τ = 0 only.
        plant.step(&[0.0; 3]);
    }
    assert!(((plant.energy() - e0) / e0).abs() < 1e-6);
}

#[test]
fn friction_follows_the_stribeck_law() {
    let r = robot();
    let f = &r.friction;
    // Far from rest: Coulomb + viscous.
    let t = f.torque(&Vector3::new(2.0, -2.0, 1.0));
    assert!((t[0] - (2.5 + 1.2 * 2.0)).abs() < 1e-9);
    assert!((t[1] + (1.8 + 0.5 * 2.0)).abs() < 1e-9);
    // Just above rest: close to the static level fs.
    let t = f.torque(&Vector3::new(0.05 * 0.2, 0.0, 0.0));
    assert!(t[0] > 0.95 * 3.25 * (0.01f64 / 0.005).tanh() && t[1] == 0.0);
}
