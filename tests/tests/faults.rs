//! One test per fault scenario, through the real binaries (lockstep where
//! timing does not matter, realtime where it does). One at a time, with
//! every other trio of the suite (`serial`): the realtime ones must not
//! share the cores with another run.

use rrr_lab::faults::{run_scenario, scenarios, table};

fn check(name: &str) {
    let _g = rrr_tests::serial();
    let all = scenarios();
    let s = all
        .iter()
        .find(|s| s.name == name)
        .expect("scenario exists");
    let out = std::env::temp_dir().join(format!("rrr-faults-{}", std::process::id()));
    let v = run_scenario(s, &format!("ft{}", std::process::id()), &out);
    eprint!("{}", table(std::slice::from_ref(&v)));
    assert!(
        v.pass,
        "{name}: expected {}; detected {}; response {}",
        v.expected, v.detected, v.response
    );
}

#[test]
fn every_scenario_has_a_test() {
    let names: Vec<&str> = scenarios().iter().map(|s| s.name).collect();
    let here = include_str!("faults.rs");
    for n in names {
        assert!(
            here.contains(&format!("check(\"{n}\")")),
            "no test for scenario {n}"
        );
    }
}

#[test]
fn drop_samples_1pct() {
    check("drop-samples-1pct");
}

#[test]
fn drop_samples_20pct() {
    check("drop-samples-20pct");
}

#[test]
fn drop_samples_burst() {
    check("drop-samples-burst");
}

#[test]
fn drop_commands_5pct() {
    check("drop-commands-5pct");
}

#[test]
fn drop_commands_burst() {
    check("drop-commands-burst");
}

#[test]
fn delay_plus_1() {
    check("delay-plus-1");
}

#[test]
fn delay_plus_8() {
    check("delay-plus-8");
}

#[test]
fn controller_stall() {
    check("controller-stall");
}

#[test]
fn transport_delay_300us() {
    check("transport-delay-300us");
}

#[test]
fn transport_delay_600us() {
    check("transport-delay-600us");
}

#[test]
fn kill_controller() {
    check("kill-controller");
}

#[test]
fn kill_plant() {
    check("kill-plant");
}

#[test]
fn hung_controller() {
    check("hung-controller");
}

#[test]
fn kill_supervisor() {
    check("kill-supervisor");
}

#[test]
fn supervisor_lost_stop_category_1() {
    check("supervisor-lost-stop-category-1");
}

#[test]
fn kill_controller_in_stop() {
    check("kill-controller-in-stop");
}

#[test]
fn bad_torque_nan() {
    check("bad-torque-nan");
}

#[test]
fn bad_torque_inf() {
    check("bad-torque-inf");
}

#[test]
fn bad_torque_huge() {
    check("bad-torque-huge");
}

#[test]
fn wrong_layout() {
    check("wrong-layout");
}
