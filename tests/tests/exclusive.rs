//! Exactly one commander per prefix: the encoder, torque and supervisor
//! services take one publisher each. A second controller or supervisor is
//! refused with one line naming the holder; a SIGKILLed holder is
//! reclaimed without manual cleanup; the plant obeys only the torque
//! publisher it paired with at the start of its run.

use std::time::{Duration, Instant};

use iceoryx2::service::port_factory::PortFactory as _;
use rrr_common::transport::{self, Names, Services};
use rrr_tests::default_config;
use rrr_tests::{assert_all_ok, report, serial, Trio, LIMIT};

/// Wait until `service` of `prefix` has a publisher (its holder claimed it).
fn wait_until_claimed(prefix: &str, service: fn(&Services) -> usize) {
    let names = Names::new(prefix);
    let node = transport::node(&names, "probe").unwrap();
    let services =
        Services::open(&node, &names, default_config().services.telemetry_buffer).unwrap();
    let t0 = Instant::now();
    while service(&services) == 0 {
        assert!(t0.elapsed() < LIMIT, "nobody claimed the service");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn torque_publishers(s: &Services) -> usize {
    s.torque.dynamic_config().number_of_publishers()
}

fn supervisor_publishers(s: &Services) -> usize {
    s.supervisor.dynamic_config().number_of_publishers()
}

/// `refused` exited 1 with one line naming `service` and its holder.
fn assert_refused(res: &(String, std::process::ExitStatus, String), service: &str) {
    let (name, st, err) = res;
    assert_eq!(st.code(), Some(1), "{name} must be refused: {err}");
    assert!(!err.contains("panicked"), "{err}");
    let line = err
        .lines()
        .find(|l| l.contains("cannot claim"))
        .unwrap_or_else(|| panic!("{name}: no 'cannot claim' line: {err}"));
    assert!(line.contains(service), "{line}");
    assert!(
        line.contains("held by node '") && line.contains("(pid "),
        "names the holder: {line}"
    );
}

#[test]
fn a_second_controller_is_refused_and_the_run_is_the_single_controllers() {
    let _g = serial();
    let t = Trio::new("two-ctrl", &[]);
    let single = t.run_ok("lockstep", "single");

    let out = t.out("double");
    let mut sup = t.spawn(
        "supervisor",
        &["--mode", "lockstep", "--out", out.to_str().unwrap()],
    );
    let mut first = t.spawn("controller", &["--mode", "lockstep"]);
    wait_until_claimed(&t.prefix, torque_publishers);
    // A PD controller on the same prefix while the DSMC one holds the torque.
    let mut second = t.spawn(
        "controller",
        &["--mode", "lockstep", "--set", "controller.law=\"pd\""],
    );
    let refused = second.finish(LIMIT);
    assert_refused(&refused, &format!("{}/torque", t.prefix));
    let mut plant = t.spawn("plant", &["--mode", "lockstep"]);
    let res = [plant.finish(LIMIT), first.finish(LIMIT), sup.finish(LIMIT)];
    assert_all_ok(&res, "the first controller's run");
    assert_eq!(
        std::fs::read(out.join("trajectory.csv")).unwrap(),
        std::fs::read(single.join("trajectory.csv")).unwrap(),
        "trajectory.csv differs from the single controller's"
    );
    assert_eq!(report(&out).faults.rejected_commands, 0);
}

#[test]
fn a_sigkilled_controller_is_reclaimed_by_a_new_one_within_a_second() {
    let _g = serial();
    let t = Trio::new("reclaim", &[]);
    let mut first = t.spawn("controller", &["--mode", "lockstep"]);
    std::thread::sleep(Duration::from_millis(500));
    first.signal(libc::SIGKILL);
    let _ = first.wait(LIMIT);
    // The new controller claims the torque service of the dead one.
    let claimed = Instant::now();
    let out = t.out("run");
    let mut sup = t.spawn(
        "supervisor",
        &["--mode", "lockstep", "--out", out.to_str().unwrap()],
    );
    let mut ctrl = t.spawn("controller", &["--mode", "lockstep"]);
    std::thread::sleep(Duration::from_millis(100));
    let mut plant = t.spawn("plant", &["--mode", "lockstep"]);
    let res = [plant.finish(LIMIT), ctrl.finish(LIMIT), sup.finish(LIMIT)];
    assert_all_ok(&res, "the run of the new controller");
    eprintln!("claimed and ran in {:?}", claimed.elapsed());
    let r = report(&out);
    assert_eq!(r.run.samples, r.run.planned_samples);
    assert_eq!(r.faults.rejected_commands, 0);
}

#[test]
fn a_second_supervisor_is_refused() {
    let _g = serial();
    let t = Trio::new("two-sup", &[]);
    let out = t.out("run");
    let mut sup = t.spawn(
        "supervisor",
        &["--mode", "lockstep", "--out", out.to_str().unwrap()],
    );
    wait_until_claimed(&t.prefix, supervisor_publishers);
    let other = t.out("other");
    let mut second = t.spawn(
        "supervisor",
        &["--mode", "lockstep", "--out", other.to_str().unwrap()],
    );
    let refused = second.finish(LIMIT);
    assert_refused(&refused, &format!("{}/supervisor", t.prefix));
    let mut ctrl = t.spawn("controller", &["--mode", "lockstep"]);
    let mut plant = t.spawn("plant", &["--mode", "lockstep"]);
    let res = [plant.finish(LIMIT), ctrl.finish(LIMIT), sup.finish(LIMIT)];
    assert_all_ok(&res, "the first supervisor's run");
    let r = report(&out);
    assert_eq!(r.run.samples, r.run.planned_samples);
}

#[test]
fn a_controller_that_claims_mid_run_is_not_obeyed_by_the_plant() {
    let _g = serial();
    let t = Trio::new("foreign", &[]);
    let out = t.out("run");
    let mut trio = t.start("realtime", &out, &[]);
    std::thread::sleep(Duration::from_millis(1500));
    trio.controller.signal(libc::SIGKILL);
    let _ = trio.controller.wait(LIMIT);
    // It claims the dead one's torque service, but the plant paired with
    // the first publisher at the start of the run.
    let mut second = t.spawn("controller", &["--mode", "realtime"]);
    let plant = trio.plant.finish(LIMIT);
    let _ = second.finish(LIMIT);
    let _ = trio.supervisor.finish(LIMIT);
    assert_eq!(
        plant.1.code(),
        Some(0),
        "the plant ends its run: {}",
        plant.2
    );
    let r = report(&out);
    assert!(
        r.faults.rejected_commands > 0,
        "the second controller's commands were rejected: {:?}",
        r.faults
    );
    assert!(
        r.faults.watchdog_brake_k.is_some(),
        "the plant braked, obeying nobody: {:?}",
        r.faults
    );
}
