//! Two hosts on one machine (`scripts/run-split.sh`, root): the loop in the
//! `robot` namespaces, the supervisor in `operator`'s, joined only by the
//! two rrr-bridges over zenoh on a veth pair.

use std::path::{Path, PathBuf};

use rrr_bridge::intrude::IntruderReport;
use rrr_bridge::{BridgeReport, ServiceCount};
use rrr_common::run_report::{PeerState, Report};
use rrr_lab::{run, to_csv};
use rrr_tests::{assert_success, bin_dir, run_bounded, serial, trajectory, LIMIT};
use rrr_tests::{default_config, repo_root};

/// `run-split.sh` with `args` into a fresh directory of its own.
fn split(name: &str, args: &[&str]) -> (PathBuf, String) {
    split_env(name, args, &[])
}

fn split_env(name: &str, args: &[&str], env: &[(&str, &Path)]) -> (PathBuf, String) {
    let out = std::env::temp_dir().join(format!("rrr-split-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let res = run_bounded(
        std::process::Command::new(repo_root().join("scripts/run-split.sh"))
            .args(["--out", out.to_str().unwrap(), "--prefix"])
            .arg(format!("sp{}{name}", std::process::id()))
            .args(args)
            .envs(env.iter().copied())
            .env("RRR_BIN_DIR", bin_dir()),
        "run-split.sh",
        LIMIT,
    );
    assert_success(&res, &format!("run-split.sh {args:?}"));
    let stderr = String::from_utf8_lossy(&res.stderr).into_owned();
    (out, stderr)
}

fn bridge(dir: &Path, side: &str) -> BridgeReport {
    let p = dir.join(format!("bridge-{side}.json"));
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap()
}

/// The counts of `service` (a leaf under the prefix) in a bridge report.
fn service<'a>(b: &'a BridgeReport, leaf: &str, direction: &str) -> &'a ServiceCount {
    b.services
        .iter()
        .find(|s| s.service.ends_with(&format!("/{leaf}")) && s.direction == direction)
        .unwrap_or_else(|| panic!("no {direction} {leaf} in {:?}", b.services))
}

fn frames(b: &BridgeReport, leaf: &str, direction: &str) -> u64 {
    service(b, leaf, direction).frames
}

fn frames_dropped(b: &BridgeReport, leaf: &str) -> u64 {
    b.services
        .iter()
        .find(|s| s.service.ends_with(&format!("/{leaf}")) && s.direction == "out")
        .map_or(0, |s| s.impaired)
}

fn wire(b: &BridgeReport, leaf: &str) -> u64 {
    b.wire
        .iter()
        .find(|w| w.service.ends_with(&format!("/{leaf}")) || w.service == leaf)
        .unwrap_or_else(|| panic!("no {leaf} in {:?}", b.wire))
        .frames
}

/// No frame of the loop's own services reached this side.
fn assert_the_loop_stayed_home(b: &BridgeReport) {
    for leaf in [
        "encoder",
        "torque",
        "encoder/event",
        "torque/event",
        "unknown",
    ] {
        assert_eq!(wire(b, leaf), 0, "{leaf} crossed: {:?}", b.wire);
    }
}

fn assert_loops_allocated_nothing(r: &Report) {
    assert_eq!(r.processes.plant.loop_allocations, 0, "{:?}", r.processes);
    assert_eq!(
        r.processes.controller.loop_allocations, 0,
        "{:?}",
        r.processes
    );
}

/// The split run's trajectory is the single-host one (in-process =
/// lockstep = realtime trio, bit for bit), up to its first missed sample.
fn assert_the_single_host_trajectory(out: &Path, r: &Report) {
    let split_csv = trajectory(out);
    let reference = to_csv(&run(&default_config()).unwrap());
    if r.timing.deadline_misses == 0 {
        assert!(split_csv == reference, "the split run's trajectory differs");
    } else {
        // A miss changes what follows it: compare the rows before the first.
        let first = split_csv
            .lines()
            .zip(reference.lines())
            .position(|(a, b)| a != b)
            .unwrap();
        eprintln!(
            "{} deadline misses; rows equal up to {first}",
            r.timing.deadline_misses
        );
        // The first row that differs is a missed one (CI once missed k = 0).
        let miss_col = split_csv
            .lines()
            .next()
            .unwrap()
            .split(',')
            .position(|c| c == "deadline_miss")
            .unwrap();
        let row = split_csv.lines().nth(first).unwrap();
        assert_eq!(
            row.split(',').nth(miss_col),
            Some("1"),
            "row {first}: {row}"
        );
    }
}

/// No impairment: the operator's report holds every k, the trajectory is
/// the single-host one (in-process = lockstep = realtime trio, bit for
/// bit), and nothing of the loop's own traffic crossed.
#[test]
fn over_a_clean_link_the_operator_sees_every_k_of_the_single_host_trajectory() {
    let _g = serial();
    let (out, _) = split("clean", &[]);
    let r = Report::read(&out).unwrap();
    let n = default_config().samples();
    assert!(
        r.link.remote && r.link.supervised_throughout,
        "{:?}",
        r.link
    );
    assert_eq!(r.run.samples, n);
    assert_eq!(r.recording.first_k, Some(0));
    assert_eq!(r.link.lost_telemetry, 0);
    assert!(r.link.gaps.is_empty());
    assert_eq!(r.link.telemetry_age_ns.count, n);
    assert_eq!(r.processes.plant.exit, PeerState::EndOfRun);
    assert_loops_allocated_nothing(&r);

    assert_the_single_host_trajectory(&out, &r);

    let (robot, operator) = (bridge(&out, "robot"), bridge(&out, "operator"));
    // k = 0 … n − 1 and the end-of-run marker.
    assert_eq!(frames(&robot, "telemetry/plant", "out"), n + 1);
    assert_eq!(frames(&operator, "telemetry/plant", "in"), n + 1);
    // Heartbeats: all that arrived were published (the last few may still
    // be on the way when the bridges stop after the run).
    let (sent, got) = (
        frames(&operator, "supervisor", "out"),
        frames(&robot, "supervisor", "in"),
    );
    assert!(got > 0 && got <= sent, "{got} of {sent} heartbeats");
    // The wire audit: what reached each side, by service.
    assert_the_loop_stayed_home(&robot);
    assert_the_loop_stayed_home(&operator);
    assert_eq!(wire(&operator, "telemetry/plant"), n + 1);
    // The audit and the forwarder are two zenoh subscribers, stopped
    // together when the bridge closes its session: every heartbeat on the
    // wire was forwarded or counted, give or take one caught between the
    // two callbacks (CI once saw 4606 on the wire and 4578 forwarded, with
    // the carrier's 64-frame inbox overflowing uncounted).
    let sv = service(&robot, "supervisor", "in");
    let accounted = sv.frames + sv.overflowed + sv.malformed + sv.unpublished + sv.rejected.total();
    let on_wire = wire(&robot, "supervisor");
    assert!(
        on_wire.abs_diff(accounted) <= 1,
        "{on_wire} heartbeats on the wire, {accounted} accounted for: {sv:?}"
    );
    assert_eq!(sv.rejected.total(), 0, "{sv:?}");
}

/// Delay, jitter and loss on the link (rrr-bridge's own, no netem here),
/// and the operator's stop button pressed 2 s in.
#[test]
fn an_impaired_link_loses_counted_telemetry_and_the_operators_stop_reaches_the_loop() {
    let _g = serial();
    let (out, stderr) = split(
        "impaired",
        &["--impair", "delay=5ms,jitter=1ms,loss=1%", "--stop-at", "2"],
    );
    let r = Report::read(&out).unwrap();
    let n = default_config().samples();
    // The loop waits on nothing across the network. A loop that waited on
    // this link (5 ms each way) would miss nearly every sample; five
    // processes on a loaded 2-core VM miss a few percent at worst (CI once
    // counted 52 misses in one run, over 1 %).
    assert!(
        (r.timing.deadline_misses as f64) < 0.1 * n as f64,
        "{} deadline misses",
        r.timing.deadline_misses
    );
    assert_loops_allocated_nothing(&r);
    // Every lost sample is one the impairment dropped, and it is counted.
    let robot = bridge(&out, "robot");
    let dropped: u64 = robot.services.iter().map(|s| s.impaired).sum();
    assert!(dropped > 0, "{:?}", robot.services);
    // The plant sends its end-of-run marker again, under the same seq,
    // until acknowledged: a dropped copy is no lost sample.
    let resent = 2;
    let lost = r.link.lost_telemetry;
    assert!(
        lost <= dropped && dropped - lost <= resent,
        "lost {lost}, dropped {dropped}"
    );
    assert_eq!(r.faults.lost_telemetry, lost);
    let plant_dropped = frames_dropped(&robot, "telemetry/plant");
    assert!((n..=n + resent).contains(&(r.run.samples + plant_dropped)));

    // The stop: commanded at the supervisor's k, begun by the controller
    // within 50 ms plus the link's delay both ways (telemetry out, command
    // back), jitter included.
    assert!(stderr.contains("operator stop"), "{stderr}");
    let cmd = r.faults.safe_stop.as_ref().expect("a safe stop");
    assert!(cmd.reason.contains("operator stop"), "{cmd:?}");
    let began = r
        .faults
        .controlled_stop_k
        .expect("the controlled stop began");
    let ts = r.run.ts;
    let bound = ((0.050 + 2.0 * 0.006) / ts).ceil() as u64;
    assert!(
        began >= cmd.k && began - cmd.k <= bound,
        "stop commanded at k = {}, begun at k = {began} (bound {bound} samples)",
        cmd.k
    );
}

/// The link cut for 0.5 s at 1.5 s: with "stop" the controller stops the
/// robot on the silence; the operator reports the gap either way, and the
/// run as supervised only in part.
#[test]
fn a_cut_link_is_a_supervisor_loss_on_the_robot_and_a_gap_at_the_operator() {
    let _g = serial();
    for policy in ["stop", "continue"] {
        let set = format!("safety.on_supervisor_loss=\"{policy}\"");
        let (out, _) = split(
            &format!("cut{policy}"),
            &["--cut-at", "1.5:0.5", "--set", &set],
        );
        let r = Report::read(&out).unwrap();
        assert!(!r.link.supervised_throughout, "{policy}: {:?}", r.link);
        // The cut is one gap. A loaded machine can add more after it (CI
        // once saw the backlog arrive, then 0.9 s of silence again): each
        // is a true report, so each must have ended and been counted.
        assert!(!r.link.gaps.is_empty(), "{policy}: no gap");
        if r.link.gaps.len() > 1 {
            eprintln!("{policy}: {} gaps: {:?}", r.link.gaps.len(), r.link.gaps);
        }
        for g in &r.link.gaps {
            assert!(
                g.silence_s >= 0.2 && g.resumed_k.is_some(),
                "{policy}: {g:?}"
            );
        }
        let g = &r.link.gaps[0];
        // What the cut held back is late or lost, and counted: QUIC
        // delivers the backlog after 0.5 s (nothing lost), zenoh over TCP
        // dropped what its queue could not hold.
        assert!(
            r.run.samples + r.link.lost_telemetry >= default_config().samples(),
            "{policy}: {} samples, {} lost",
            r.run.samples,
            r.link.lost_telemetry
        );
        assert_loops_allocated_nothing(&r);
        let controller = std::fs::read_to_string(out.join("controller.log")).unwrap();
        assert!(
            controller.contains("supervisor lost at k"),
            "{policy}: {controller}"
        );
        match policy {
            "stop" => {
                assert!(controller.contains("controlled stop"), "{controller}");
                let k = r.faults.controlled_stop_k.expect("a controlled stop");
                // The controller judged the supervisor lost after the link
                // went down.
                let lost: u64 = controller
                    .split("supervisor lost at k = ")
                    .nth(1)
                    .and_then(|t| t.split_whitespace().next())
                    .and_then(|n| n.parse().ok())
                    .unwrap_or_else(|| panic!("no lost k: {controller}"));
                assert!(g.last_k.is_some_and(|last| lost > last), "{g:?} {lost}");
                // Its stop began then, unless the supervisor had already
                // stopped the robot (CI: a loaded host missed 154 deadlines
                // and the miss rule stopped it at k 1231, before the cut).
                match &r.faults.safe_stop {
                    None => assert!(g.last_k.is_some_and(|last| k > last), "{g:?} {k}"),
                    Some(s) => {
                        assert!(k >= s.k, "{s:?} {k}");
                        eprintln!("the supervisor stopped first: {s:?}");
                    }
                }
            }
            _ => {
                assert!(
                    controller.contains("continuing unsupervised"),
                    "{controller}"
                );
                // No stop of the controller's own; one the supervisor
                // commanded is still obeyed (CI: on a loaded host the
                // supervisor stopped the robot at k 1462, before the cut).
                match (&r.faults.safe_stop, r.faults.controlled_stop_k) {
                    (_, None) => {}
                    (Some(s), Some(k)) => {
                        assert!(k >= s.k, "{s:?} {k}");
                        eprintln!("the supervisor stopped first: {s:?}");
                    }
                    (None, Some(k)) => panic!("{policy}: a stop at k {k} nobody commanded"),
                }
            }
        }
        // The plant ran to its end either way.
        assert_eq!(r.processes.plant.exit, PeerState::EndOfRun, "{policy}");
    }
}

/// Bad flags: one line, exit 2, before any namespace exists.
#[test]
fn run_split_rejects_bad_flags_with_exit_2() {
    for args in [
        &["--robot-bridge", "ros"][..],
        &["--cut-at", "soon"],
        &["--bogus"],
        &["--intrude", "burglar@1"],
        &["--intrude", "anonymous"],
        &["--insecure", "--intrude", "anonymous@1"],
    ] {
        let res = run_bounded(
            std::process::Command::new(repo_root().join("scripts/run-split.sh"))
                .args(args)
                .env("RRR_BIN_DIR", bin_dir()),
            "run-split.sh",
            LIMIT,
        );
        assert_eq!(res.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&res.stderr);
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
    }
}

/// Off loopback the bridge joins only over mutual TLS: plain TCP needs
/// --insecure, QUIC needs every file, and zenoh's tls/ link is refused.
/// One line naming the flag or key, exit 2, before any port opens.
#[test]
fn rrr_bridge_refuses_an_unauthenticated_link_off_loopback_with_exit_2() {
    for (args, names) in [
        (&["--listen", "10.0.0.1:7447"][..], "bridge.ca"),
        (&["--listen", "tcp/10.0.0.1:7447"], "--insecure"),
        (&["--connect", "tls/10.0.0.1:7447"], "quic/10.0.0.1:7447"),
        (&["--connect", "10.0.0.1"], "--connect"),
    ] {
        let res = run_bounded(
            std::process::Command::new(bin_dir().join("rrr-bridge"))
                .args(["--side", "robot", "--prefix", "noport"])
                .args(args)
                .current_dir(repo_root()),
            "rrr-bridge",
            LIMIT,
        );
        let err = String::from_utf8_lossy(&res.stderr);
        assert_eq!(res.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.lines().count() == 1 && err.contains(names),
            "{args:?}: {err}"
        );
    }
}

/// iceoryx2's own tool on the robot's side: the upstream
/// `iox2-link-tunnel-zenoh` (installed by scripts/test.sh into
/// its per-machine cache) bridges the robot's services, rrr-bridge the
/// operator's; the two speak the same link-tunnel wire.
#[test]
fn the_upstream_iox2_tunnel_on_the_robot_side_interoperates_with_rrr_bridge() {
    let _g = serial();
    let tunnel = rrr_tests::cached_tool(
        "IOX2_TUNNEL",
        "iox2-tunnel-0.10.0/bin/iox2-link-tunnel-zenoh",
    );
    let (out, _) = split_env(
        "upstream",
        &["--robot-bridge", "upstream"],
        &[("IOX2_TUNNEL", &tunnel)],
    );
    let r = Report::read(&out).unwrap();
    let n = default_config().samples();
    assert!(r.link.remote, "{:?}", r.link);
    // The upstream tunnel subscribes when it first discovers the services,
    // woken by the first telemetry event: it may miss the first samples.
    assert!(r.run.samples > n / 2, "{} of {n} samples", r.run.samples);
    assert_eq!(r.processes.plant.exit, PeerState::EndOfRun);
    assert_loops_allocated_nothing(&r);
    // The supervisor's heartbeat went the other way through the upstream
    // tunnel: the plant waited for it, and the controller never lost it.
    let controller = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(!controller.contains("supervisor lost"), "{controller}");
    let operator = bridge(&out, "operator");
    assert!(frames(&operator, "telemetry/plant", "in") >= r.run.samples);
    assert_the_loop_stayed_home(&operator);
}

/// Strangers on the robot's endpoint while the loop runs (the split's
/// mutual TLS and access control, in its namespaces): no certificate and
/// another CA's certificate cannot join; the operator's certificate joins
/// but its forged telemetry is denied, and its forged supervisor messages
/// (each asking for a safe stop) are dropped by the robot's check and
/// counted, in the bridge's, the plant's and the supervisor's reports.
/// The loop runs on, and its trajectory is the undisturbed one.
#[test]
fn strangers_are_refused_denied_or_dropped_and_the_loop_runs_on() {
    let _g = serial();
    let (out, _) = split(
        "intruders",
        &[
            "--intrude",
            "anonymous@0.5",
            "--intrude",
            "foreign@1",
            "--intrude",
            "operator-telemetry@1.5",
            "--intrude",
            "forged-supervisor@2",
        ],
    );
    let intruder = |kind: &str| -> IntruderReport {
        let p = out.join(format!("intruder-{kind}.json"));
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap()
    };
    for kind in ["anonymous", "foreign"] {
        let i = intruder(kind);
        assert!(
            !i.joined && i.endpoint.starts_with("quic/"),
            "{kind}: {i:?}"
        );
    }
    let (telemetry, supervisor) = (
        intruder("operator-telemetry"),
        intruder("forged-supervisor"),
    );
    assert!(telemetry.joined && telemetry.sent > 0, "{telemetry:?}");
    assert!(supervisor.joined && supervisor.sent > 0, "{supervisor:?}");

    let robot = bridge(&out, "robot");
    // Denied at the robot's door: nobody but the robot publishes telemetry.
    assert_eq!(wire(&robot, "telemetry/plant"), 0, "{:?}", robot.wire);
    assert_the_loop_stayed_home(&robot);
    // Every forged supervisor message reached the check and none got
    // through: each rule dropped its share, and what was forwarded is the
    // operator's stream.
    let sv = service(&robot, "supervisor", "in");
    let rejected = sv.rejected;
    assert!(
        rejected.seq > 0 && rejected.command > 0 && rejected.heartbeat > 0,
        "{sv:?}"
    );
    assert!(
        rejected.total() <= supervisor.sent,
        "{sv:?} of {supervisor:?}"
    );
    let operator = bridge(&out, "operator");
    assert!(
        sv.frames <= frames(&operator, "supervisor", "out"),
        "forwarded {sv:?}, sent {:?}",
        operator.services
    );
    let accounted = sv.frames + sv.overflowed + sv.malformed + sv.unpublished + rejected.total();
    assert!(
        wire(&robot, "supervisor").abs_diff(accounted) <= 1,
        "{sv:?}"
    );

    let r = Report::read(&out).unwrap();
    assert!(r.faults.safe_stop.is_none(), "{:?}", r.faults.safe_stop);
    assert_eq!(r.link.rejected_supervisor_msgs, rejected.total());
    let plant = std::fs::read_to_string(out.join("plant.log")).unwrap();
    assert!(
        plant.contains(&format!(
            "the robot's bridge dropped {} supervisor messages",
            rejected.total()
        )),
        "{plant}"
    );
    assert_eq!(r.run.samples, default_config().samples());
    assert_eq!(r.link.lost_telemetry, 0);
    assert_loops_allocated_nothing(&r);
    assert_the_single_host_trajectory(&out, &r);
}
