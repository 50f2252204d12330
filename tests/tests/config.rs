//! Bad configs: every rule gives one clear error naming the field and the
//! rule, never a panic.

use rrr_common::Config;
use rrr_tests::default_config_path;
use rrr_tests::{assert_bad_input, assert_success, bin, run_cli};

fn default_text() -> String {
    std::fs::read_to_string(default_config_path()).unwrap()
}

/// Replace the first line starting with `key =` (after `section` header) by `line`.
fn set(text: &str, section: &str, key: &str, line: &str) -> String {
    let mut out = Vec::new();
    let mut in_section = false;
    let mut done = false;
    for l in text.lines() {
        if l.starts_with('[') {
            in_section = l.trim() == format!("[{section}]");
        }
        if in_section && !done && l.trim_start().starts_with(&format!("{key} =")) {
            done = true;
            if !line.is_empty() {
                out.push(line.to_string());
            }
            continue;
        }
        out.push(l.to_string());
    }
    assert!(done, "{section}.{key} not found");
    out.join("\n")
}

fn err(text: &str) -> String {
    match Config::from_toml_str(text) {
        Ok(_) => panic!("config was accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_default_config_is_valid() {
    Config::from_toml_str(&default_text()).unwrap();
}

#[test]
fn each_tuning_rule_is_named() {
    let t = default_text();
    let cases = [
        (
            "controller.dsmc",
            "lambda_p",
            "lambda_p = [-5.0, 5.0, 5.0]",
            "controller.dsmc.lambda_p[0] / lambda_d[0] = beta must be > 0 (eq. 23)",
        ),
        (
            "controller.dsmc",
            "lambda_d",
            "lambda_d = [1.0, 0.0, 1.0]",
            "lambda_d[1] = beta must be > 0 (eq. 23)",
        ),
        (
            "controller.dsmc",
            "rho",
            "rho = [0.0, 0.0, 1000.0]",
            "controller.dsmc.rho[2] must satisfy 0 <= rho*Ts < 1",
        ),
        (
            "controller.dsmc",
            "rho",
            "rho = [-1.0, 0.0, 0.0]",
            "controller.dsmc.rho[0] must satisfy 0 <= rho*Ts < 1",
        ),
        (
            "controller.dsmc",
            "sigma",
            "sigma = [10.0, 10.4, 16.9]",
            "controller.dsmc.sigma[0] = 10 must be > (0.5*Ts*lambda_p + lambda_d)*mu",
        ),
        (
            "controller.dsmc",
            "mu",
            "mu = [10.0, -1.0, 16.0]",
            "controller.dsmc.mu[1] must be >= 0",
        ),
        ("timing", "ts", "ts = 0.0", "timing.ts = Ts must be > 0"),
        ("observer", "p", "p = 99", "observer.p must be <= 16"),
        (
            "observer",
            "zeta_var",
            "zeta_var = 0.0",
            "observer.zeta_var must be > 0",
        ),
        (
            "plant",
            "delay_samples",
            "delay_samples = 40",
            "plant.delay_samples = p must be <= 16",
        ),
        (
            "plant",
            "substeps",
            "substeps = 0",
            "plant.substeps must be in 1..=10000",
        ),
        (
            "plant",
            "min_substeps",
            "min_substeps = 8",
            "plant.min_substeps must be in 1..=plant.substeps",
        ),
        (
            "robot.friction",
            "sgn_eps",
            "sgn_eps = 0.0001",
            "robot.friction.sgn_eps makes the plant's friction ODE too stiff for RK4",
        ),
        (
            "robot.friction",
            "stribeck_velocity",
            "stribeck_velocity = 0.0",
            "robot.friction.stribeck_velocity = vs must be > 0",
        ),
        (
            "reference",
            "duration",
            "duration = -3.0",
            "reference.duration must be > 0",
        ),
        (
            "robot",
            "torque_limit",
            "torque_limit = [60.0, 0.0, 15.0]",
            "robot.torque_limit[1] must be > 0",
        ),
        (
            "controller.calibration",
            "sigma_factor",
            "sigma_factor = 1.0",
            "controller.calibration.sigma_factor must be > 1",
        ),
        (
            "[plant.flex.joint]",
            "stiffness",
            "stiffness = 1.0e9",
            "plant.flex.joint[0].stiffness sqrt(k/J) times the longest RK4 sub-step is 10.00: must be < 1",
        ),
        (
            "[plant.flex.joint]",
            "after_link",
            "after_link = 3",
            "plant.flex.joint[0].after_link must be 0 (base), 1 or 2",
        ),
        (
            "plant.motor",
            "cogging_periods",
            "cogging_periods = [36.0, -1.0, 24.0]",
            "plant.motor.cogging_periods[1] must be >= 0",
        ),
        (
            "plant.encoder",
            "counts_per_rev",
            "counts_per_rev = 0",
            "plant.encoder.counts_per_rev must be >= 1",
        ),
        (
            "controller.pd",
            "kappa_p",
            "kappa_p = [1000.0, nan, 1000.0]",
            "controller.pd.kappa_p[1] must be a finite number",
        ),
        (
            "timing",
            "command_deadline",
            "command_deadline = 0.002",
            "timing.command_deadline must be > 0 and < Ts",
        ),
        (
            "timing",
            "peer_timeout",
            "peer_timeout = 0.0",
            "timing.peer_timeout must be > 0",
        ),
        (
            "services",
            "prefix",
            "prefix = \"has space\"",
            "services.prefix must be 1-64 characters",
        ),
        (
            "services",
            "telemetry_buffer",
            "telemetry_buffer = 10",
            "services.telemetry_buffer must hold a 100 ms hiccup",
        ),
        (
            "rt.plant",
            "fifo_priority",
            "fifo_priority = 120",
            "rt.plant.fifo_priority must be 0 (normal scheduling) or 1..=99",
        ),
        (
            "rt.controller",
            "core",
            "core = -5",
            "rt.controller.core must be -1 (unpinned) or a core index",
        ),
        (
            "safety",
            "watchdog_misses",
            "watchdog_misses = 0",
            "safety.watchdog_misses must be >= 1",
        ),
        (
            "safety",
            "max_error",
            "max_error = -1.0",
            "safety.max_error must be > 0",
        ),
        (
            "safety",
            "brake_damping",
            "brake_damping = [1.0, -1.0, 1.0]",
            "safety.brake_damping[1] must be >= 0",
        ),
        (
            "faults",
            "drop_samples_rate",
            "drop_samples_rate = 1.5",
            "faults.drop_samples_rate must be in [0, 1]",
        ),
        (
            "faults",
            "extra_delay",
            "extra_delay = 15",
            "faults.extra_delay makes plant.delay_samples + extra_delay exceed 16",
        ),
        (
            "faults",
            "bad_torque",
            "bad_torque = \"zero\"",
            "unknown variant `zero`",
        ),
    ];
    for (section, key, line, want) in cases {
        let e = err(&set(&t, section, key, line));
        assert!(
            e.contains(want),
            "{section}.{key}: got '{e}', want '{want}'"
        );
    }
}

#[test]
fn a_link_inertia_must_be_positive_definite() {
    let t = default_text().replacen(
        "inertia = [0.20, 0.045, 0.20, 0.0, 0.0, 0.0]",
        "inertia = [0.20, -0.045, 0.20, 0.0, 0.0, 0.0]",
        1,
    );
    assert!(err(&t).contains("robot.link[0].inertia must be a positive definite inertia tensor"));
}

#[test]
fn missing_unknown_and_mistyped_fields_are_named() {
    let t = default_text();
    let e = err(&set(&t, "plant.encoder", "seed", ""));
    assert!(
        e.contains("plant.encoder.seed is invalid: missing field `seed`"),
        "{e}"
    );
    let e = err(&t.replace("[plant.encoder]", "[plant.encoder]\ncolour = 3"));
    assert!(
        e.contains("plant.encoder.colour is invalid: unknown field `colour`"),
        "{e}"
    );
    let e = err(&set(&t, "timing", "ts", "ts = \"fast\""));
    assert!(
        e.contains("timing.ts is invalid") && e.contains("line"),
        "{e}"
    );
    // Any name parses; the law registry, which every process asks, refuses it.
    let cfg = Config::from_toml_str(&set(&t, "controller", "law", "law = \"bang-bang\"")).unwrap();
    let e = rrr_controller::laws::check(&cfg).unwrap_err().to_string();
    assert!(
        e.contains("controller.law") && e.contains("bang-bang"),
        "{e}"
    );
    let e = err(&set(&t, "reference", "start", "start = [0.0, 0.3]"));
    assert!(e.contains("invalid length 2"), "{e}");
    let e = err(&t.replace("[observer]", "[observer_typo]"));
    assert!(e.contains("observer"), "{e}");
}

#[test]
fn an_unreadable_file_is_named() {
    let e = Config::load(std::path::Path::new("/nonexistent/rrr.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("cannot read config /nonexistent/rrr.toml"),
        "{e}"
    );
}

/// `rrr-lab` with `args`, through the real binary.
fn lab(args: &[&str]) -> std::process::Output {
    run_cli(bin("rrr-lab"), args)
}

#[test]
fn lab_config_writes_the_edited_file_with_its_comments_and_prints_values() {
    let cfg = default_config_path();
    let cfg = cfg.to_str().unwrap();
    let path = std::env::temp_dir().join(format!("rrr-lab-config-{}.toml", std::process::id()));
    let out = lab(&[
        "config",
        "--config",
        cfg,
        "--set",
        "timing.mode=\"lockstep\"",
        "--set",
        "rt.controller.core=1",
        "--out",
        path.to_str().unwrap(),
    ]);
    assert_success(&out, "rrr-lab config --out");
    let text = std::fs::read_to_string(&path).unwrap();
    let original = std::fs::read_to_string(default_config_path()).unwrap();
    assert!(
        text.contains("# Plant and controller share core 0"),
        "{text}"
    );
    assert_eq!(text.lines().count(), original.lines().count());
    let c = rrr_common::Config::from_toml_str(&text).unwrap();
    assert_eq!(c.timing.mode, rrr_common::config::ClockMode::Lockstep);
    assert_eq!(c.rt.controller.core, 1);

    // Each --get prints its value in TOML syntax, one line each, in order.
    let gets = [
        ("reference.dwell_after", "16.5"),
        ("rt.controller.core", "1"),
        ("timing.mode", "\"lockstep\""),
    ];
    let edited = path.to_str().unwrap();
    let mut args = vec![
        "config",
        "--config",
        edited,
        "--set",
        "reference.dwell_after=16.5",
    ];
    for (key, _) in gets {
        args.extend(["--get", key]);
    }
    let out = lab(&args);
    let _ = std::fs::remove_file(&path);
    assert_success(&out, "rrr-lab config --get");
    let want: String = gets.iter().map(|(_, value)| format!("{value}\n")).collect();
    assert_eq!(String::from_utf8_lossy(&out.stdout), want);
    let args = ["config", "--config", cfg, "--get", "reference.nope"];
    assert_bad_input(
        &lab(&args),
        &format!("{args:?}"),
        "--get reference.nope: the config has no reference.nope",
    );
}
