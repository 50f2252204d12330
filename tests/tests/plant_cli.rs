//! `rrr-plant-sim model` through the real binary.

use std::process::Output;

use nalgebra::{Matrix3, Vector3};
use rrr_common::{Config, Robot};
use rrr_tests::default_config_path;
use rrr_tests::{assert_bad_input, assert_exit_2, bin, run_cli, success_json};

fn run(args: &[&str]) -> Output {
    run_cli(bin("rrr-plant-sim"), args)
}

/// `model --config <default> <extra>`: its JSON.
fn model(extra: &[&str]) -> serde_json::Value {
    let cfg = default_config_path();
    let mut args = vec!["model", "--config", cfg.to_str().unwrap()];
    args.extend_from_slice(extra);
    success_json(&run(&args), &format!("{args:?}"))
}

fn vec3(v: &serde_json::Value) -> Vector3<f64> {
    Vector3::from_iterator(v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
}

#[test]
fn model_prints_m_bias_friction_and_tau() {
    let v = model(&["--q", "0.1,-0.4,1.2", "--qd", "-1,0.5,2", "--qdd", "3,-2,1"]);
    let m = Matrix3::from_fn(|i, j| v["M"][i][j].as_f64().unwrap());
    let (bias, friction, tau) = (vec3(&v["bias"]), vec3(&v["friction"]), vec3(&v["tau"]));
    let qdd = Vector3::new(3.0, -2.0, 1.0);
    assert!((m * qdd + bias + friction - tau).norm() < 1e-9);
    assert!((m - m.transpose()).norm() < 1e-12);

    // The same numbers as the library, rotor inertias included.
    let robot = Robot::from_config(&Config::load(&default_config_path()).unwrap().robot);
    let q = Vector3::new(0.1, -0.4, 1.2);
    let qd = Vector3::new(-1.0, 0.5, 2.0);
    assert!((robot.mass_matrix(&q) - m).norm() < 1e-12);
    let rnea = robot.rnea(&q, &qd, &qdd, 9.81)
        + robot.rotor_inertia.component_mul(&qdd)
        + robot.friction.torque(&qd);
    assert!((rnea - tau).norm() < 1e-9, "{rnea} vs {tau}");
    // Friction at q̇ is the nominal model's: Coulomb + viscous far from rest.
    assert!((friction[2] - (1.2 + 0.2 * 2.0)).abs() < 1e-6);
}

#[test]
fn bad_vectors_and_configs_exit_2_without_panicking() {
    for args in [
        vec!["model", "--q", "1,2"],
        vec!["model", "--q", "1,x,3"],
        vec!["model", "--q", "1,2,3", "--qd", "inf,0,0"],
        vec!["model"],
        vec!["model", "--q", "0,0,0", "--config", "/nonexistent.toml"],
    ] {
        assert_exit_2(&run(&args), &format!("{args:?}"));
    }
}

#[test]
fn set_edits_the_model_and_bad_sets_exit_2_with_one_line() {
    let cfg = default_config_path();
    let cfg = cfg.to_str().unwrap();
    let m11 = |extra: &[&str]| {
        model(&[&["--q", "0,0,0"], extra].concat())["M"][0][0]
            .as_f64()
            .unwrap()
    };
    let heavier = m11(&["--set", "robot.rotor_inertia=[0.5, 0.02, 0.008]"]);
    assert!((heavier - m11(&[]) - 0.42).abs() < 1e-12, "{heavier}");
    for (args, want) in [
        (
            vec!["run", "--config", cfg, "--set", "rt.plant.cpu=1"],
            "--set rt.plant.cpu=1: the config has no rt.plant.cpu ([rt.plant] has core,",
        ),
        (
            vec!["run", "--config", cfg, "--set", "rt.plant.core=\"zero\""],
            "--set rt.plant.core=\"zero\": invalid type: string \"zero\"",
        ),
        (
            vec!["run", "--config", cfg, "--set", "timing.mode=\"fast\""],
            "--set timing.mode=\"fast\": must be realtime or lockstep",
        ),
        (
            vec!["run", "--config", cfg, "--mode", "fast"],
            "--mode fast: must be realtime or lockstep",
        ),
        (
            vec![
                "model",
                "--config",
                cfg,
                "--q",
                "0,0,0",
                "--set",
                "robot.link.3.mass=1",
            ],
            "robot.link is a list of 3 tables",
        ),
    ] {
        assert_bad_input(&run(&args), &format!("{args:?}"), want);
    }
}
