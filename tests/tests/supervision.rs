//! Losing the supervisor mid-run, and a supervisor that joins one: the
//! `safety.on_supervisor_loss` policies through the real processes.

use std::time::Duration;

use rrr_tests::{assert_all_ok, ks, report, serial, trajectory, Trio, LIMIT};

/// Realtime trio with `policy`; SIGKILL to the supervisor 1.5 s in. The
/// controller's line about the loss, and the k it names.
fn kill_the_supervisor(policy: &str) -> (String, u64) {
    let t = Trio::new(
        &format!("loss-{policy}"),
        &[(
            "on_supervisor_loss = \"continue\"",
            &format!("on_supervisor_loss = \"{policy}\""),
        )],
    );
    let mut trio = t.start_and_signal(&t.out("run"), 1500, "supervisor", libc::SIGKILL);
    let [plant, controller, _] = trio.wait_all(LIMIT);
    assert_all_ok(&[plant, controller.clone()], policy);
    let line = controller
        .2
        .lines()
        .find(|l| l.contains("supervisor lost at k = "))
        .unwrap_or_else(|| panic!("{policy}: no loss detected: {}", controller.2))
        .to_string();
    let k: u64 = line
        .split("k = ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap();
    (line, k)
}

#[test]
fn with_stop_a_lost_supervisor_makes_the_controller_stop_the_robot() {
    let _g = serial();
    let (line, k) = kill_the_supervisor("stop");
    assert!(line.contains("controlled stop"), "{line}");
    // Killed 1.5 s after the supervisor started: the plant had not finished.
    assert!(k > 0 && k < 4500, "{line}");
}

#[test]
fn with_continue_the_run_goes_on_unsupervised() {
    let _g = serial();
    let (line, k) = kill_the_supervisor("continue");
    assert!(line.contains("continuing unsupervised"), "{line}");
    assert!(k > 0 && k < 4500, "{line}");
}

#[test]
fn a_supervisor_started_mid_run_attaches_and_records_from_the_current_k() {
    let _g = serial();
    let t = Trio::new(
        "late",
        &[("supervisor_wait = 3.0", "supervisor_wait = 0.1")],
    );
    let mut ctrl = t.spawn("controller", &["--mode", "realtime"]);
    let mut plant = t.spawn("plant", &["--mode", "realtime"]);
    std::thread::sleep(Duration::from_millis(1500));
    let out = t.out("run");
    let mut sup = t.spawn(
        "supervisor",
        &["--mode", "realtime", "--out", out.to_str().unwrap()],
    );
    let res = [plant.finish(LIMIT), ctrl.finish(LIMIT), sup.finish(LIMIT)];
    assert_all_ok(&res, "late attach");
    let r = report(&out);
    let first = r.recording.first_k.expect("a first recorded k");
    assert!(
        first > 0 && !r.recording.supervised_from_start,
        "{:?}",
        r.recording
    );
    let k = ks(&trajectory(&out));
    assert_eq!(k[0], first);
    assert!(k.windows(2).all(|w| w[1] == w[0] + 1));
    assert_eq!(*k.last().unwrap(), r.run.planned_samples - 1);
    assert!(res[2].2.is_empty() || !res[2].2.contains("panicked"));
    // A subscriber and a publisher joined mid-run: the sidecars took the
    // connection updates, the loops allocated nothing.
    assert_eq!(r.processes.plant.loop_allocations, 0, "{:?}", r.processes);
    assert_eq!(
        r.processes.controller.loop_allocations, 0,
        "{:?}",
        r.processes
    );
}
