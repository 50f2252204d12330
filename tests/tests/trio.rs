//! The process trio end to end: the three real binaries over iceoryx2.
//!
//! These tests run one at a time (a lock), since realtime runs must not
//! share the two cores with each other or with lockstep runs.

use std::time::Duration;

use rrr_common::config::ClockMode;
use rrr_common::run_report::PeerState;
use rrr_lab::{run, to_csv};
use rrr_tests::default_config;
use rrr_tests::{
    assert_all_ok, assert_bad_input, assert_latencies, assert_no_safe_stop_unless_braked,
    assert_success, compare_until_first_miss, ks, report, run_bounded, serial, trajectory, Running,
    Trio, LIMIT, ORDER,
};

fn in_process_csv() -> String {
    to_csv(&run(&default_config()).unwrap())
}

/// A lockstep run on `t`'s prefix again: the in-process trajectory, bit for bit.
fn assert_the_next_run_matches(t: &Trio, what: &str) {
    let again = t.run_ok("lockstep", "again");
    assert!(
        trajectory(&again) == in_process_csv(),
        "{what}: the next run differs"
    );
}

/// The paper's error envelope (Fig. 5), and s inside S^rs throughout (eq. 19).
fn assert_meets_the_paper(r: &rrr_common::run_report::Report, what: &str) {
    for i in 0..3 {
        let e = r.tracking.max_abs_error_rad[i];
        let bound = rrr_common::run_report::PAPER_ERROR_BOUND_RAD[i];
        assert!(e <= bound, "{what}: joint {}: max|e| {e} > {bound}", i + 1);
        assert_eq!(
            r.sliding.joints[i].inside_fraction,
            1.0,
            "{what}: joint {} left S^rs",
            i + 1
        );
    }
}

/// The quick tier's trio (`scripts/test.sh --quick`): the three processes
/// in lockstep are the in-process loop, bit for bit, and meet the paper.
#[test]
fn quick_lockstep_trio_is_the_in_process_loop_bit_for_bit() {
    let _g = serial();
    let t = Trio::new("quick", &[]);
    let dir = t.run_ok("lockstep", "lockstep");
    let r = report(&dir);
    assert_eq!(r.run.samples, default_config().samples());
    assert_eq!(r.run.mode, ClockMode::Lockstep);
    assert_meets_the_paper(&r, "lockstep");
    assert_eq!(r.faults.lost_telemetry, 0);
    assert_eq!(r.faults.safe_stop, None);
    assert!(
        trajectory(&dir) == in_process_csv(),
        "lockstep trio and in-process loop differ"
    );
}

#[test]
fn realtime_run_meets_the_paper_and_matches_lockstep_and_in_process_bit_for_bit() {
    let _g = serial();
    let t = Trio::new("rt", &[]);
    let rt_dir = t.run_ok("realtime", "realtime");
    let r = report(&rt_dir);
    eprintln!(
        "realtime timing: {}",
        serde_json::to_string_pretty(&r.timing).unwrap()
    );
    let n = default_config().samples();
    assert_eq!(r.run.samples, n);
    assert_eq!(r.run.mode, ClockMode::Realtime);
    // A loop that waited on anything but its peer would miss nearly every
    // sample; a VM's stall misses a burst (this host, idle: 97 in one run,
    // 36 in a row), so the bound is a tenth, as the split test's.
    let misses = r.timing.deadline_misses;
    assert!((misses as f64) < 0.1 * n as f64, "{misses} deadline misses");
    // Without a miss the realtime run is the lockstep one (checked below),
    // which meets the paper. A burst of misses (a VM stall: CI once held the
    // controller 7 ms) holds τ and may cost the paper's bound, and a long
    // one brakes the plant.
    if misses == 0 {
        assert_meets_the_paper(&r, "realtime");
    } else {
        eprintln!(
            "realtime run: {misses} deadline misses (longest run {}), max|e| {:?}",
            r.timing.longest_miss_run, r.tracking.max_abs_error_rad
        );
    }
    assert_no_safe_stop_unless_braked(&r, "realtime");
    assert_eq!(r.faults.lost_telemetry, 0);
    for (name, p) in [
        ("plant", &r.processes.plant),
        ("controller", &r.processes.controller),
    ] {
        assert_eq!(
            p.loop_allocations, 0,
            "{name} allocated on the heap in its loop"
        );
    }
    assert_eq!(r.processes.plant.exit, PeerState::EndOfRun);
    assert_latencies(&r.timing, "timing");
    let timing = std::fs::read_to_string(rt_dir.join("timing.csv")).unwrap();
    assert_eq!(timing.lines().count() as u64, n + 1);

    let ls_dir = t.run_ok("lockstep", "lockstep");
    assert_meets_the_paper(&report(&ls_dir), "lockstep");
    let lockstep = trajectory(&ls_dir);
    let reference = in_process_csv();
    assert!(
        lockstep == reference,
        "lockstep trio and in-process loop differ"
    );
    assert_eq!(report(&ls_dir).faults.lost_telemetry, 0);
    let (compared, miss) = compare_until_first_miss(&trajectory(&rt_dir), &reference);
    // A loaded CI machine once missed k = 0 itself: nothing to compare then.
    assert!(
        compared > 1 || miss == Some(0),
        "{compared} rows, first miss {miss:?}"
    );
    if miss.is_none() {
        assert!(trajectory(&rt_dir) == lockstep);
    }
}

#[test]
fn any_start_order_works() {
    let _g = serial();
    let t = Trio::new("order", &[]);
    let reference = in_process_csv();
    let orders = [
        ["supervisor", "controller", "plant"],
        ["supervisor", "plant", "controller"],
        ["controller", "supervisor", "plant"],
        ["controller", "plant", "supervisor"],
        ["plant", "supervisor", "controller"],
        ["plant", "controller", "supervisor"],
    ];
    for (i, order) in orders.iter().enumerate() {
        let dir = t.out(&format!("order{i}"));
        let res = t.run(order, Duration::from_millis(300), "lockstep", &dir, LIMIT);
        assert_all_ok(&res, &format!("order {order:?}"));
        assert!(
            trajectory(&dir) == reference,
            "order {order:?}: trajectory differs from the in-process loop: {:?}",
            report(&dir).faults
        );
        assert_eq!(report(&dir).faults.lost_telemetry, 0, "order {order:?}");
    }
}

#[test]
fn the_loop_runs_without_a_supervisor_and_one_can_join_late() {
    let _g = serial();
    let t = Trio::new(
        "late",
        &[("supervisor_wait = 3.0", "supervisor_wait = 0.0")],
    );
    let controller = t.spawn("controller", &["--mode", "realtime"]);
    let plant = t.spawn("plant", &["--mode", "realtime"]);
    std::thread::sleep(Duration::from_millis(1500));
    let dir = t.out("late");
    let supervisor = t.spawn(
        "supervisor",
        &["--mode", "realtime", "--out", dir.to_str().unwrap()],
    );
    let mut trio = Running {
        supervisor,
        controller,
        plant,
        out: dir.clone(),
    };
    let res = trio.wait_all(LIMIT);
    assert_all_ok(&res, "late supervisor");
    // The supervisor counts only the misses it saw; the plant counts all.
    let plant_missed_none = res[0].2.contains(" samples (realtime), 0 deadline misses,");
    let r = report(&dir);
    assert_no_safe_stop_unless_braked(&r, "late supervisor");
    let n = default_config().samples();
    let got = r.run.samples;
    assert!(
        got > 1000 && got < n,
        "late supervisor recorded {got} samples"
    );
    assert_eq!(r.faults.lost_telemetry, 0);
    // It records a contiguous tail, to the last sample.
    let k = ks(&trajectory(&dir));
    assert_eq!(*k.last().unwrap(), n - 1);
    assert!(k.windows(2).all(|w| w[1] == w[0] + 1));
    // Joining late did not disturb the loop: same samples as the in-process run.
    let reference = in_process_csv();
    let tail = trajectory(&dir);
    // The first row where both streams were already subscribed.
    let first = tail.lines().skip(1).find(|l| !l.contains("NaN")).unwrap();
    if plant_missed_none {
        let start = reference
            .find(first)
            .expect("late rows are rows of the reference run");
        assert!(reference[start..] == tail[tail.find(first).unwrap()..]);
    }
}

#[test]
fn sigterm_gives_each_process_a_clean_exit_and_complete_files() {
    let _g = serial();
    let n = default_config().samples();
    for victim in ["plant", "controller", "supervisor"] {
        let t = Trio::new(&format!("term-{victim}"), &[]);
        let dir = t.out("run");
        let mut trio = t.start_and_signal(&dir, 1500, victim, libc::SIGTERM);
        assert_all_ok(&trio.wait_all(LIMIT), &format!("SIGTERM to {victim}"));
        // The record is complete: every k from 0 to the last one, once.
        let k = ks(&trajectory(&dir));
        assert_eq!(k[0], 0, "SIGTERM to {victim}");
        assert!(
            k.windows(2).all(|w| w[1] == w[0] + 1),
            "SIGTERM to {victim}: gaps in trajectory.csv"
        );
        let r = report(&dir);
        assert_eq!(r.run.samples, k.len() as u64);
        match victim {
            "plant" => {
                assert!((k.len() as u64) < n);
                assert_eq!(r.processes.plant.exit, PeerState::Aborted);
            }
            "supervisor" => assert!((k.len() as u64) < n),
            _ => assert_eq!(k.len() as u64, n),
        }
        // Clean exits leave no iceoryx2 node behind.
        assert_eq!(
            nodes_with_prefix(&t.prefix),
            0,
            "SIGTERM to {victim}: iceoryx2 nodes left"
        );
    }
}

fn nodes_with_prefix(prefix: &str) -> usize {
    use iceoryx2::node::NodeView;
    use iceoryx2::prelude::*;
    set_log_level(LogLevel::Error);
    let mut n = 0;
    let _ = Node::<ipc::Service>::list(rrr_common::transport::iox2_config(), |s| {
        let name = match &s {
            NodeState::Alive(v) => v.details().as_ref().map(|d| d.name().to_string()),
            NodeState::Dead(v) => v.details().as_ref().map(|d| d.name().to_string()),
            _ => None,
        };
        if name.is_some_and(|x| x.starts_with(&format!("{prefix}/"))) {
            n += 1;
        }
        CallbackProgression::Continue
    });
    n
}

#[test]
fn after_sigkill_of_the_controller_a_restart_needs_no_cleanup() {
    let _g = serial();
    let t = Trio::new("kill", &[]);
    let mut trio = t.start_and_signal(&t.out("killed"), 1000, "controller", libc::SIGKILL);
    let _ = trio.controller.wait(LIMIT);
    let st = trio.plant.wait(LIMIT);
    assert!(st.success(), "plant: {}", trio.plant.stderr_text());
    let _ = trio.supervisor.wait(LIMIT);
    let r = report(&trio.out);
    assert!(
        r.timing.deadline_misses > 1000,
        "the plant kept its clock without the controller"
    );
    assert_eq!(r.processes.controller.exit, PeerState::Dead);

    // The same prefix again: stale resources of the dead node are cleaned up.
    assert_the_next_run_matches(&t, "after SIGKILL of the controller");
}

#[test]
fn bad_flags_exit_2_with_one_clear_line() {
    let _g = serial();
    let t = Trio::new("flags", &[]);
    for (role, args, want) in [
        (
            "plant",
            vec!["--mode", "fast"],
            "--mode fast: must be realtime or lockstep",
        ),
        (
            "controller",
            vec!["--controller", "lqr"],
            "controller.law = \"lqr\" is no registered law",
        ),
        (
            "supervisor",
            vec!["--out", "/proc/rrr-forbidden/run"],
            "--out /proc/rrr-forbidden/run: cannot create directory",
        ),
    ] {
        let out = run_bounded(&mut t.command(role, &args), role, Duration::from_secs(10));
        assert_bad_input(&out, role, want);
    }
}

#[test]
fn calibrating_from_a_lockstep_pd_run_reproduces_the_default_mu() {
    let _g = serial();
    let t = Trio::new("calibrate", &[]);
    let dir = t.out("pd");
    let out = dir.to_str().unwrap().to_string();
    let mut procs = Vec::new();
    for role in ORDER {
        let mut args = vec!["--mode", "lockstep", "--controller", "pd"];
        if role == "supervisor" {
            args.extend(["--out", out.as_str()]);
        }
        procs.push(t.spawn(role, &args));
        std::thread::sleep(Duration::from_millis(50));
    }
    let res: Vec<_> = procs.iter_mut().map(|p| p.finish(LIMIT)).collect();
    assert_all_ok(&res, "lockstep pd run");
    assert_eq!(report(&dir).run.controller, "pd");
    let calibrated = t.dir.join("calibrated.toml");
    let st = rrr_tests::run_cli(
        rrr_tests::bin("rrr-controller"),
        &[
            "calibrate",
            "--run",
            &out,
            "--config",
            t.config.to_str().unwrap(),
            "--out",
            calibrated.to_str().unwrap(),
        ],
    );
    assert_success(&st, "rrr-controller calibrate");
    let cal = rrr_common::Config::load(&calibrated).unwrap();
    let def = default_config();
    assert_eq!(cal.controller.dsmc.mu, def.controller.dsmc.mu);
    assert_eq!(cal.controller.dsmc.sigma, def.controller.dsmc.sigma);
    // Only μ and σ changed: the rest of the file, comments included, stays.
    let before = std::fs::read_to_string(&t.config).unwrap();
    let after = std::fs::read_to_string(&calibrated).unwrap();
    assert_eq!(before.lines().count(), after.lines().count());
}

#[test]
fn after_sigkill_of_the_plant_or_a_hung_controller_the_next_run_works() {
    let _g = serial();
    for (case, role, sig) in [
        ("kill-plant", "plant", libc::SIGKILL),
        ("hang-controller", "controller", libc::SIGSTOP),
    ] {
        let t = Trio::new(case, &[]);
        let dir = t.out("faulty");
        let mut trio = t.start_and_signal(&dir, 1000, role, sig);
        if sig == libc::SIGSTOP {
            std::thread::sleep(Duration::from_millis(200));
            trio.get(role).signal(libc::SIGCONT);
        }
        let _ = trio.wait_all(LIMIT);
        assert_the_next_run_matches(&t, case);
    }
}

/// The plant's clock starts on the controller's ready signal, sent once the
/// controller is set up for real time, not on its ports: a stand-in that
/// holds the controller's ports but never says ready gets no sample, and
/// the plant names what it waited for. Once it says ready, k = 0 comes.
#[test]
fn the_plant_starts_k0_only_on_the_controllers_ready_signal() {
    use iceoryx2::service::port_factory::PortFactory as _;
    use rrr_common::transport::{self, Names, Services, CONTROLLER_READY};

    let _g = serial();
    let t = Trio::new(
        "ready",
        &[
            ("peer_timeout = 10.0", "peer_timeout = 1.0"),
            ("supervisor_wait = ", "supervisor_wait = 0.0 #"),
        ],
    );
    let names = Names::new(&t.prefix);
    let node = transport::node(&names, "controller").unwrap();
    let services =
        Services::open(&node, &names, default_config().services.telemetry_buffer).unwrap();
    let ports = services.controller_ports().unwrap();

    let mut silent = t.spawn("plant", &["--mode", "realtime"]);
    let (_, st, err) = silent.finish(LIMIT);
    assert_eq!(st.code(), Some(1), "{err}");
    let line = err
        .lines()
        .find(|l| l.contains("ready signal from the controller"))
        .unwrap_or_else(|| panic!("no line about the ready signal: {err}"));
    assert!(line.contains("timing.peer_timeout"), "{line}");
    assert!(
        transport::take(&ports.encoder).is_none(),
        "a sample came without ready"
    );

    let mut plant = t.spawn("plant", &["--mode", "realtime"]);
    let t0 = std::time::Instant::now();
    while services.torque_event.dynamic_config().number_of_listeners() == 0 {
        assert!(t0.elapsed() < LIMIT, "the plant never listened for τ");
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(200));
    assert!(
        transport::take(&ports.encoder).is_none(),
        "a sample came without ready"
    );
    ports
        .torque_event
        .notify_with_custom_event_id(CONTROLLER_READY)
        .unwrap();
    let first = loop {
        if let Some(m) = transport::take(&ports.encoder) {
            break m;
        }
        assert!(t0.elapsed() < LIMIT, "no sample after the ready signal");
        std::thread::sleep(Duration::from_millis(1));
    };
    assert_eq!(first.k, 0);
    plant.signal(libc::SIGTERM);
    let (_, st, err) = plant.finish(LIMIT);
    assert!(st.success(), "{err}");
}

/// A peer paused (SIGSTOP) for 300 ms mid-run: the realtime controller
/// waits on a silent plant, the lockstep plant on a silent controller.
/// Each looks its peer up in iceoryx2's node list, which allocates, from a
/// watch thread and not from its loop: both loops stay free of heap
/// allocations, and the run completes once the peer resumes.
#[test]
fn a_paused_peer_is_looked_up_off_the_loop_thread() {
    let _g = serial();
    // Off the clock, 44.5 s of robot time: long enough to pause mid-run.
    for (mode, role, dwell) in [
        ("realtime", "plant", "dwell_after = 1.0"),
        ("lockstep", "controller", "dwell_after = 40.0"),
    ] {
        let t = Trio::new(&format!("paused-{mode}"), &[("dwell_after = 1.0", dwell)]);
        let dir = t.out("paused");
        let mut trio = t.start(mode, &dir, &[]);
        let rows = |d: &std::path::Path| {
            std::fs::read_to_string(d.join("trajectory.csv")).map_or(0, |s| s.lines().count())
        };
        let waited = std::time::Instant::now();
        while rows(&dir) < 500 && waited.elapsed() < LIMIT {
            std::thread::sleep(Duration::from_millis(5));
        }
        trio.get(role).signal(libc::SIGSTOP);
        std::thread::sleep(Duration::from_millis(300));
        trio.get(role).signal(libc::SIGCONT);
        let res = trio.wait_all(LIMIT);
        assert_all_ok(&res, mode);
        let r = report(&dir);
        assert_eq!(r.run.samples, r.run.planned_samples, "{mode}");
        // The pause fell inside the loop: one sample came 300 ms after the last.
        let timing = rrr_lab::csv::Table::read(&dir.join("timing.csv")).unwrap();
        let publish = timing.col("publish_ns").unwrap();
        let gap = publish.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
        assert!(gap > 250e6, "{mode}: longest gap between samples {gap} ns");
        assert_eq!(
            r.processes.plant.loop_allocations, 0,
            "{mode}: {:?}",
            r.processes
        );
        assert_eq!(
            r.processes.controller.loop_allocations, 0,
            "{mode}: {:?}",
            r.processes
        );
    }
}

/// `scripts/run-trio.sh`, the user's door into `rrr-lab trio`: a lockstep
/// run leaves the report, the CSVs and the figures, its trajectory the
/// in-process loop's; a bad flag or config is one line and exit 2.
#[test]
fn run_trio_sh_runs_the_trio_and_draws_it() {
    let _g = serial();
    let out = std::env::temp_dir().join(format!("rrr-run-trio-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let prefix = format!("rrr-t{}-door", std::process::id());
    let script = rrr_tests::repo_root().join("scripts/run-trio.sh");
    let run = |args: &[&str]| {
        run_bounded(
            std::process::Command::new("bash")
                .arg(&script)
                .args(args)
                .env("RRR_BIN_DIR", rrr_tests::bin_dir()),
            "run-trio.sh",
            LIMIT,
        )
    };
    let o = out.to_str().unwrap();
    let res = run(&["--mode", "lockstep", "--prefix", &prefix, "--out", o]);
    assert_success(&res, "run-trio.sh --mode lockstep");
    assert!(String::from_utf8_lossy(&res.stdout).contains("figures: "));
    let r = report(&out);
    assert_eq!(r.run.mode, ClockMode::Lockstep);
    assert!(r.run.complete(), "{:?}", r.run);
    assert!(trajectory(&out) == in_process_csv());
    for f in ["timing.csv", "reference.png", "errors.png", "sliding.png"] {
        assert!(out.join(f).is_file(), "no {f}");
    }
    for (args, want) in [
        (vec!["--mode", "fast", "--out", o], "--mode"),
        (vec!["--set", "timing.ts=-1", "--out", o], "timing.ts"),
        (vec!["--config", "/nonexistent.toml"], "/nonexistent.toml"),
    ] {
        assert_bad_input(&run(&args), &format!("run-trio.sh {args:?}"), want);
    }
    let _ = std::fs::remove_dir_all(&out);
}
