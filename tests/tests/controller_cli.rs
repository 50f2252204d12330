//! `rrr-controller gains` through the real binary.

use std::path::PathBuf;
use std::process::Output;

use rrr_controller::gains::{BetaSweep, Gains};
use rrr_tests::default_config_path;
use rrr_tests::{assert_bad_input, assert_exit_2, bin, run_cli, typed};

fn run(args: &[&str]) -> Output {
    run_cli(bin("rrr-controller"), args)
}

fn temp_config(name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(default_config_path()).unwrap();
    let path = std::env::temp_dir().join(format!(
        "rrr-controller-cli-{}-{name}.toml",
        std::process::id()
    ));
    std::fs::write(&path, edit(text)).unwrap();
    path
}

#[test]
fn gains_prints_every_field_per_joint() {
    let cfg = default_config_path();
    // Typed: a missing or mistyped field fails the parse.
    let v: Gains = typed(&run(&["gains", "--config", cfg.to_str().unwrap()]), "gains");
    assert_eq!(v.ts, 0.001);
    assert_eq!(v.joints.len(), 3);
    for j in &v.joints {
        assert!((j.kappa_p - 4987.53).abs() < 0.01);
        assert!((j.kappa_d - 1002.49).abs() < 0.01);
        assert_eq!(j.observer_gain.len(), 2 + 3);
        assert!(j.observer_spectral_radius < 1.0);
        assert!((j.s_bound - j.sigma * 1e-3).abs() < 1e-15);
        assert!(j.sigma > 1.0025 * j.mu);
        let eta = j.eta_var;
        let delta = 2.0 * std::f64::consts::PI / 524288.0;
        assert!((eta - delta * delta / 12.0).abs() < 1e-20);
    }
}

#[test]
fn beta_sweep_prints_fig1_with_the_crossing_at_414() {
    let cfg = default_config_path();
    let cfg = cfg.to_str().unwrap();
    let out = run(&["gains", "--config", cfg, "--beta-sweep", "--json"]);
    let v: BetaSweep = typed(&out, "gains --beta-sweep --json");
    assert!((v.crossing_beta - 414.2136).abs() < 1e-3);
    let rows = v.rows;
    assert!(rows.len() > 50);
    // κd − 2√κp changes sign exactly once, at the crossing.
    let signs: Vec<bool> = rows
        .iter()
        .map(|r| r.kappa_d >= r.two_sqrt_kappa_p - 1e-9)
        .collect();
    assert_eq!(signs.windows(2).filter(|w| w[0] != w[1]).count(), 1);
    let text = run(&["gains", "--config", cfg, "--beta-sweep"]);
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(
        text.contains("kappa_d = 2*sqrt(kappa_p) at beta = 414.2136"),
        "{text}"
    );
}

/// A named edit of the config text and the error it must produce.
type Case = (&'static str, fn(String) -> String, &'static str);

#[test]
fn bad_config_gives_one_line_and_exit_code_2() {
    let cases: [Case; 3] = [
        (
            "beta",
            |t| t.replace("lambda_p = [5.0, 5.0, 5.0]", "lambda_p = [5.0, -5.0, 5.0]"),
            "beta must be > 0 (eq. 23)",
        ),
        (
            "sigma",
            |t| t.replace("rho = [0.0, 0.0, 0.0]", "rho = [0.0, 0.0, 1e6]"),
            "rho*Ts < 1",
        ),
        (
            "unknown",
            |t| t.replace("[observer]", "[observer]\ngain = 3"),
            "unknown field `gain`",
        ),
    ];
    for (name, edit, want) in cases {
        let path = temp_config(name, edit);
        let out = run(&["gains", "--config", path.to_str().unwrap()]);
        let _ = std::fs::remove_file(&path);
        assert_bad_input(&out, name, want);
    }
    for args in [
        ["gains", "--config", "/nonexistent.toml"].as_slice(),
        &["gains", "--no-such-flag"],
    ] {
        assert_exit_2(&run(args), &format!("{args:?}"));
    }
}

#[test]
fn set_changes_the_gains_and_a_bad_set_exits_2_naming_it() {
    let cfg = default_config_path();
    let cfg = cfg.to_str().unwrap();
    let out = run(&[
        "gains",
        "--config",
        cfg,
        "--set",
        "controller.dsmc.lambda_p=[7,7,7]",
        "--set",
        "controller.dsmc.lambda_d=[1.0, 1.0, 1.0]",
    ]);
    let v: Gains = typed(&out, "gains --set");
    for j in &v.joints {
        assert_eq!(j.beta, 7.0);
        assert_eq!(j.lambda_p, 7.0);
    }
    let out = run(&[
        "gains",
        "--config",
        cfg,
        "--set",
        "timing.ts=0.0008",
        "--beta-sweep",
        "--json",
    ]);
    let v: BetaSweep = typed(&out, "gains --set timing.ts --beta-sweep --json");
    assert_eq!(v.ts, 0.0008);

    for (set, want) in [
        (
            "controller.dsmc.lambdap=[7,7,7]",
            "--set controller.dsmc.lambdap=[7,7,7]: the config has no controller.dsmc.lambdap",
        ),
        (
            "controller.dsmc.lambda_p=\"fast\"",
            "--set controller.dsmc.lambda_p=\"fast\": invalid type: string \"fast\"",
        ),
        (
            "controller.dsmc.lambda_p=[7,7",
            "'[7,7' is not a TOML value",
        ),
    ] {
        let out = run(&["gains", "--config", cfg, "--set", set]);
        assert_bad_input(&out, set, want);
    }
    let calibrate = [
        "calibrate",
        "--run",
        "/nonexistent",
        "--out",
        "/tmp/x.toml",
        "--config",
        cfg,
        "--set",
        "observer.q=1",
    ];
    assert_bad_input(
        &run(&calibrate),
        "calibrate --set observer.q=1",
        "--set observer.q=1: the config has no observer.q",
    );
    // A valid TOML edit that breaks a rule names the field, the file and the edit.
    let set = "controller.dsmc.lambda_p=[5,-5,5]";
    let err = assert_bad_input(
        &run(&["gains", "--config", cfg, "--set", set]),
        set,
        "beta must be > 0 (eq. 23)",
    );
    assert!(
        err.contains("with --set controller.dsmc.lambda_p=[5,-5,5]]"),
        "{err}"
    );
}

#[test]
fn calibrate_takes_set_and_sets_sigma_by_condition_vi_for_the_edited_lambda() {
    let dir = std::env::temp_dir().join(format!("rrr-controller-cli-{}-cal", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("trajectory.csv"),
        "k,v_bar_1,v_bar_2,v_bar_3\n0,NaN,NaN,NaN\n1,1.0,-2.0,0.5\n2,-1.5,1.0,0.25\n",
    )
    .unwrap();
    let out_cfg = dir.join("cal.toml");
    let out = run(&[
        "calibrate",
        "--run",
        dir.to_str().unwrap(),
        "--config",
        default_config_path().to_str().unwrap(),
        "--set",
        "controller.dsmc.lambda_p=[50, 50, 50]",
        "--out",
        out_cfg.to_str().unwrap(),
    ]);
    rrr_tests::assert_success(&out, "calibrate --set");
    let text = std::fs::read_to_string(&out_cfg).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        text.contains("lambda_p = [50, 50, 50]        # section IV"),
        "{text}"
    );
    assert!(text.contains("mu = [4.5, 6.0, 1.5]\n"), "{text}");
    let c = rrr_common::Config::from_toml_str(&text).unwrap();
    let d = &c.controller.dsmc;
    // margin 3, factor 1.01, Ts = 1 ms.
    assert_eq!(d.mu, [4.5, 6.0, 1.5]);
    for i in 0..3 {
        assert_eq!(d.sigma[i], 1.01 * (0.5 * 0.001 * 50.0 + 1.0) * d.mu[i]);
    }
}

/// An observer variance the DARE overflows on: a one-line refusal, not a
/// start-up that never ends (nalgebra's unbounded eigenvalue iteration once
/// spun forever on it, found by the config fuzz test).
#[test]
fn an_overflowing_observer_design_is_refused_not_hung() {
    let cfg = default_config_path();
    for z in ["1e300", "1e200"] {
        let set = format!("observer.zeta_var={z}");
        let out = run(&["gains", "--config", cfg.to_str().unwrap(), "--set", &set]);
        assert_bad_input(&out, &format!("gains --set {set}"), "observer");
    }
}
