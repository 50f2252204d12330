//! Observability through the real binaries: the live view (terminal and
//! plain), the MCAP and .hgrm recordings, the figures, and complete
//! recordings after SIGINT.

use std::collections::BTreeMap;
use std::process::Command;
use std::time::Duration;

use rrr_tests::default_config;
use rrr_tests::{
    assert_all_ok, assert_exit_2, assert_hgrm, assert_success, bin, ks, read_hgrm, report,
    run_bounded, serial, trajectory, Trio, CLI_LIMIT, LIMIT,
};

#[test]
fn live_view_without_a_terminal_prints_status_lines_with_joints_and_processes() {
    let _g = serial();
    let t = Trio::new("live-plain", &[]);
    let dir = t.out("run");
    let mut trio = t.start("lockstep", &dir, &["--live"]);
    assert_all_ok(&trio.wait_all(LIMIT), "lockstep --live");
    let mut stdout = String::new();
    use std::io::Read;
    trio.supervisor
        .child
        .stdout
        .as_mut()
        .unwrap()
        .read_to_string(&mut stdout)
        .unwrap();
    let lines: Vec<&str> = stdout.lines().filter(|l| l.starts_with("[live]")).collect();
    assert!(lines.len() >= 2, "{stdout}");
    assert!(lines[0].contains("waiting for peers"), "{}", lines[0]);
    let last = lines.last().unwrap();
    for want in [
        "finished",
        "joint 1 e",
        "joint 2 e",
        "joint 3 e",
        "|s|/s_bound",
        "plant end_of_run",
        "controller finished",
        "rtt p50",
    ] {
        assert!(last.contains(want), "no '{want}' in: {last}");
    }
    let n = default_config().samples();
    assert!(last.contains(&format!("k {n}/{n}")), "{last}");
}

/// Cells of drawn braille (U+2801..U+28FF): the charts have points.
fn plotted(screen: &str) -> usize {
    screen
        .chars()
        .filter(|c| ('\u{2801}'..='\u{28ff}').contains(c))
        .count()
}

#[test]
fn live_dashboard_in_a_terminal_shows_charts_liveness_faults_and_the_safe_stop() {
    let _g = serial();
    // A longer dwell keeps the run going while the operator's stop is drawn.
    let t = Trio::new("live-tty", &[("dwell_after = 1.0", "dwell_after = 4.0")]);
    let dir = t.out("run");
    let session = format!("rrr-live-{}", std::process::id());
    let pid_file = t.dir.join("supervisor.pid");
    let sup = format!(
        "sh -c 'echo $$ > {}; exec {} --live --config {} --prefix {} --out {}'; sleep 3",
        pid_file.display(),
        bin("rrr-supervisor").display(),
        t.config.display(),
        t.prefix,
        dir.display()
    );
    let tmux = |args: &[&str]| {
        Command::new("tmux")
            .args(args)
            .output()
            .expect("tmux is installed by .ci/run")
    };
    assert!(tmux(&[
        "-u",
        "new-session",
        "-d",
        "-s",
        &session,
        "-x",
        "120",
        "-y",
        "32",
        &sup
    ])
    .status
    .success());
    let capture = || {
        String::from_utf8_lossy(&tmux(&["capture-pane", "-p", "-t", &session]).stdout).to_string()
    };
    // The screen once `done` holds, or the last one after `limit`.
    let screen_when = |done: &dyn Fn(&str) -> bool, limit: Duration| {
        let until = std::time::Instant::now() + limit;
        loop {
            let s = capture();
            if done(&s) || std::time::Instant::now() > until {
                return s;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    };
    std::thread::sleep(Duration::from_millis(300));
    let mut ctl = t.spawn("controller", &["--mode", "realtime"]);
    let mut plant = t.spawn("plant", &["--mode", "realtime"]);

    let running = [
        "rrr supervisor",
        "running",
        "joint 1",
        "joint 2",
        "joint 3",
        "|s|/s_bound",
        "e_i [rad], last 5 s",
        "|s_i|/s_bound (S^rs: < 1)",
        "tick lateness [us]",
        "deadline miss",
        "plant: alive",
        "controller: alive",
        "supervisor: alive",
        "no safe stop",
        "lost telemetry 0",
        "rejected commands 0",
        "watchdog brake k -",
        "controlled stop k -",
    ];
    // A second of samples in the charts first.
    std::thread::sleep(Duration::from_millis(1000));
    let before = screen_when(
        &|s| running.iter().all(|w| s.contains(w)) && plotted(s) > 20,
        Duration::from_secs(4),
    );
    // The operator's stop: SIGUSR1 to the supervisor.
    let pid: i32 = std::fs::read_to_string(&pid_file)
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(0);
    if pid > 0 {
        rrr_common::rt::send_signal(pid, libc::SIGUSR1);
    }
    let stopped = ["safe-stopped", "SAFE STOP at k", "operator stop (SIGUSR1)"];
    let after = screen_when(
        &|s| stopped.iter().all(|w| s.contains(w)) && !s.contains("controlled stop k -"),
        Duration::from_secs(3),
    );
    let ok_ctl = ctl.wait(LIMIT).success();
    let ok_plant = plant.wait(LIMIT).success();
    let _ = tmux(&["kill-session", "-t", &session]);
    assert!(pid > 0, "no supervisor pid in {}", pid_file.display());
    assert!(ok_ctl && ok_plant);
    for want in running {
        assert!(
            before.contains(want),
            "no '{want}' on the screen:\n{before}"
        );
    }
    // "alive since 00:00:00.3 (for 1.2 s)": the clock itself is not checked.
    let since = |s: &str, who: &str| {
        s.lines().any(|l| {
            l.find(&format!("{who}: alive"))
                .is_some_and(|i| l[i..].contains(" since ") && l[i..].contains("(for "))
        })
    };
    for who in ["plant", "controller", "supervisor"] {
        assert!(since(&before, who), "no '{who}: alive since' in:\n{before}");
    }
    assert!(plotted(&before) > 20, "the charts are empty:\n{before}");
    for want in stopped {
        assert!(after.contains(want), "no '{want}' on the screen:\n{after}");
    }
    assert!(
        !after.contains("controlled stop k -"),
        "the controller's controlled stop is not shown:\n{after}"
    );
}

#[test]
fn recordings_read_back_mcap_hgrm_and_figures() {
    let _g = serial();
    let t = Trio::new("recordings", &[]);
    let dir = t.run_ok("lockstep", "run");
    let n = default_config().samples() as usize;

    // MCAP: the two rrr channels, one message per sample on each, CDR with
    // a ros2msg schema, in zstd chunks (Foxglove's channels: foxglove.rs).
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let mut per_channel: BTreeMap<String, usize> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *per_channel.entry(m.channel.topic.clone()).or_default() += 1;
        if !m.channel.topic.starts_with("/rrr/") {
            continue;
        }
        assert_eq!(m.channel.message_encoding, "cdr");
        let schema = m.channel.schema.as_ref().expect("schema");
        assert_eq!(schema.encoding, "ros2msg");
        let v = rrr_supervisor::outputs::decode_message(&m.channel.topic, &m.data).unwrap();
        assert!(v["k"].is_u64());
        // Its time is the log time, k·Ts.
        assert_eq!(m.log_time, v["k"].as_u64().unwrap() * 1_000_000);
        // The schema names exactly the message's fields, in order.
        let text = std::str::from_utf8(&schema.data).unwrap();
        let declared: Vec<&str> = text
            .lines()
            .filter(|l| !l.starts_with('#'))
            .map(|l| l.split_whitespace().nth(1).unwrap())
            .collect();
        let sent: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        let mut sorted = declared.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, sent, "{}", m.channel.topic);
    }
    // The summary indexes every chunk and counts every message.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(!summary.chunk_indexes.is_empty());
    assert!(summary
        .chunk_indexes
        .iter()
        .all(|c| c.compression == "zstd"));
    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(
        stats.message_count as usize,
        per_channel.values().sum::<usize>()
    );
    assert_eq!(stats.chunk_count as usize, summary.chunk_indexes.len());
    assert!(!dir.join(".run.mcap.index").exists());
    assert_eq!(per_channel["/rrr/plant"], n);
    assert_eq!(per_channel["/rrr/controller"], n);
    // The 3D panel's 50 Hz: every 20th k from k = 0.
    assert_eq!(per_channel["/tf"], n.div_ceil(20), "{per_channel:?}");
    assert_eq!(per_channel["/robot_description"], 1);

    // .hgrm: HdrHistogram's percentile format, one per latency (lockstep
    // has no tick lateness: that one is empty).
    for name in [
        "tick_lateness",
        "rtt",
        "controller_compute",
        "plant_to_controller",
        "controller_to_plant",
    ] {
        read_hgrm(&dir.join(format!("{name}.hgrm")));
    }
    let rtt = assert_hgrm(&dir.join("rtt.hgrm"));
    assert!(rtt.contains(&format!("Total count    = {n:>12}")), "{rtt}");

    // Figures from the recorded run.
    let out = run_bounded(
        Command::new(bin("rrr-lab"))
            .args(["plot", "--run", dir.to_str().unwrap()])
            .env("FONTCONFIG_FILE", "/dev/null"),
        "rrr-lab plot",
        CLI_LIMIT,
    );
    assert_success(&out, "rrr-lab plot");
    for fig in ["reference", "errors", "torques", "sliding", "latency"] {
        let png = std::fs::read(dir.join(format!("{fig}.png"))).unwrap();
        assert!(png.len() > 10_000 && &png[1..4] == b"PNG", "{fig}.png");
        let (w, h) = (
            u32::from_be_bytes(png[16..20].try_into().unwrap()),
            u32::from_be_bytes(png[20..24].try_into().unwrap()),
        );
        assert!(w >= 1000 && h >= 800, "{fig}.png is {w}x{h}");
        assert!(dir.join(format!("{fig}.svg")).exists());
    }
    let empty = t.out("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = rrr_tests::run_cli(bin("rrr-lab"), &["plot", "--run", empty.to_str().unwrap()]);
    assert!(assert_exit_2(&out, "rrr-lab plot of an empty dir").contains("holds no run"));
}

#[test]
fn sigint_to_the_supervisor_leaves_complete_recordings() {
    let _g = serial();
    let t = Trio::new("sigint", &[]);
    let mut trio = t.start_and_signal(&t.out("run"), 1500, "supervisor", libc::SIGINT);
    assert_all_ok(&trio.wait_all(LIMIT), "SIGINT to the supervisor");
    let dir = &trio.out;
    let k = ks(&trajectory(dir));
    assert!(
        k.len() > 1000 && k[0] == 0 && k.windows(2).all(|w| w[1] == w[0] + 1),
        "{} rows",
        k.len()
    );
    assert_eq!(report(dir).run.samples, k.len() as u64);
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let plant_msgs = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/rrr/plant")
        .count();
    assert_eq!(plant_msgs, k.len());
}
