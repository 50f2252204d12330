//! The latency benchmark end to end: `scripts/bench-latency.sh --rounds 2
//! --seconds 2` with this build's binaries writes a bench.json with every
//! field of every round, the .hgrm files and bench.md; bad flags exit 2
//! with one line. No wall-clock number is asserted: only that every
//! measurement is there.

use std::process::Command;
use std::time::Duration;

use rrr_bench::results::BenchReport;
use rrr_tests::repo_root as root;
use rrr_tests::{
    assert_hgrm, assert_latencies, assert_percentiles, bin, bin_dir, report, run_bounded, CLI_LIMIT,
};

#[test]
fn the_script_runs_end_to_end_and_bench_json_has_every_field() {
    let _g = rrr_tests::serial();
    for b in [
        "rrr-bench-pingpong",
        "rrr-bench-timer",
        "rrr-bench-latency",
        "rrr-plant-sim",
        "rrr-controller",
        "rrr-supervisor",
    ] {
        bin(b);
    }
    let pid = std::process::id();
    let out = std::env::temp_dir().join(format!("rrr-bench-t{pid}"));
    let _ = std::fs::remove_dir_all(&out);
    let o = run_bounded(
        Command::new("bash")
            .arg(root().join("scripts/bench-latency.sh"))
            .args([
                "--rounds",
                "2",
                "--seconds",
                "2",
                "--prefix",
                &format!("rrr-bench-t{pid}"),
                "--out",
            ])
            .arg(&out)
            .env("RRR_BENCH_BIN", bin_dir())
            .current_dir(root()),
        "bench-latency.sh --rounds 2 --seconds 2",
        Duration::from_secs(400),
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "bench-latency.sh failed ({:?}):\n{stderr}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout)
    );

    let doc: BenchReport =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).expect("bench.json"))
            .expect("bench.json is a BenchReport");
    assert!(!doc.machine.cpu_model.is_empty());
    assert!(!doc.machine.kernel.is_empty());
    assert_eq!(doc.settings.seconds, 2.0);
    // Shorter than the reference motion: the trio still runs all of it.
    assert_eq!(doc.settings.trio_seconds, 4.5);
    assert_eq!(doc.settings.variants.len(), 1);
    let v = doc.settings.variants[0].name.as_str();
    assert_eq!(v, "waitset-same-idle");
    assert!(doc.errors.is_empty(), "errors: {:?}", doc.errors);

    assert_eq!(doc.settings.rounds, 2);
    assert!(doc
        .settings
        .miss_rule
        .contains("max(ideal tick, actual publish)"));
    let res = &doc.variants[v];
    assert_eq!(res.rounds.len(), 2);
    for (i, round) in res.rounds.iter().enumerate() {
        let n = i as u32 + 1;
        assert_eq!((round.round, round.trio_first), (n, n == 2));
        let base = &round.baseline;
        let pp = base.pingpong.as_ref().expect("ping-pong baseline");
        for (k, p) in [
            ("rtt_ns", &pp.rtt_ns),
            ("tick_lateness_ns", &pp.tick_lateness_ns),
            ("ping_to_pong_ns", &pp.ping_to_pong_ns),
            ("pong_to_ping_ns", &pp.pong_to_ping_ns),
        ] {
            assert_percentiles(p, &format!("round {n} baseline.{v}.pingpong.{k}"));
        }
        assert_eq!(pp.samples, 2000);
        let timer = base.timer.as_ref().expect("timer baseline");
        assert_percentiles(
            &timer.tick_lateness_ns,
            &format!("round {n} baseline.{v}.timer"),
        );
        let trio = round.trio.as_ref().expect("trio result");
        // The trio's latencies are those of its report.json, each with samples, in order.
        let tdir = format!("round-{n}/trio-{v}");
        let timing = report(&out.join(&tdir)).timing;
        assert_latencies(&timing, &format!("{tdir}/report.json"));
        assert_eq!(
            [
                &trio.tick_lateness_ns,
                &trio.rtt_ns,
                &trio.controller_compute_ns,
                &trio.plant_to_controller_ns,
                &trio.controller_to_plant_ns,
            ],
            [
                &timing.tick_lateness_ns,
                &timing.rtt_ns,
                &timing.controller_compute_ns,
                &timing.plant_to_controller_ns,
                &timing.controller_to_plant_ns,
            ],
            "round {n} trio.{v} in bench.json"
        );
        assert_eq!(trio.samples, 4501);
        assert!(
            round.steal_pct.is_some_and(|x| (0.0..=100.0).contains(&x)),
            "round {n} steal_pct = {:?}",
            round.steal_pct
        );
        let r = &round.ratios;
        for (k, x) in [
            ("rtt_p50", r.rtt_p50),
            ("rtt_p99", r.rtt_p99),
            ("tick_lateness_p99", r.tick_lateness_p99),
        ] {
            assert!(
                x.is_some_and(|x| x > 0.0),
                "round {n} ratios.{v}.{k} = {x:?}"
            );
        }
        assert_eq!(trio.files.report, format!("{tdir}/report.json"));
        assert!(out.join(&trio.files.report).is_file());
        for f in ["rtt.hgrm", "tick_lateness.hgrm"] {
            assert_hgrm(&out.join(format!("round-{n}/baseline-{v}")).join(f));
            assert_hgrm(&out.join(&tdir).join(f));
        }
    }
    // The summary is the rounds' medians, and every target is judged.
    let s = &res.summary;
    let p50: Vec<f64> = res.rounds.iter().filter_map(|r| r.ratios.rtt_p50).collect();
    assert_eq!(
        s.rtt_p50.as_ref().map(|x| x.median),
        Some(0.5 * (p50[0] + p50[1]))
    );
    assert_eq!(s.targets.len(), 4);
    for t in &s.targets {
        assert!(t.value.is_some(), "target {} unmeasured", t.figure);
        assert_eq!(t.met, t.value.is_some_and(|x| x <= t.limit), "{t:?}");
    }
    assert_eq!(s.trio_samples, 2 * 4501);
    assert_eq!(s.pingpong_samples, 2 * 2000);

    let md = std::fs::read_to_string(out.join("bench.md")).expect("bench.md");
    for want in [
        "## waitset, same core, idle",
        "| round | steal | RTT p50 |",
        "| 2 (trio first) |",
        "| **median (range)** |",
        "Targets, judged on the medians",
    ] {
        assert!(md.contains(want), "no '{want}' in bench.md:\n{md}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

fn assert_bad_input(cmd: &mut Command, what: &str, want: &str) {
    rrr_tests::assert_bad_input(&run_bounded(cmd, what, CLI_LIMIT), what, want);
}

#[test]
fn bad_flags_exit_2_with_one_line_naming_the_flag() {
    let script = root().join("scripts/bench-latency.sh");
    for (args, want) in [
        (
            vec!["--seconds", "soon"],
            "--seconds soon: must be a number in [1, 3600]",
        ),
        (
            vec!["--seconds", "0"],
            "--seconds 0: must be a number in [1, 3600]",
        ),
        (
            vec!["--rounds", "0"],
            "--rounds 0: must be an integer in [1, 100]",
        ),
        (vec!["--rounds", "2.5"], "--rounds 2.5: must be an integer"),
        (
            vec!["--wake", "spin"],
            "--wake spin: must be waitset, event or busy_poll",
        ),
        (
            vec!["--load", "heavy"],
            "--load heavy: must be idle or stress",
        ),
        (
            vec!["--placement", "far"],
            "--placement far: must be same or cross",
        ),
        (
            vec!["--prefix", "bad prefix"],
            "--prefix bad prefix: must be 1-36 characters of [A-Za-z0-9-_./]",
        ),
        (
            vec!["--wake", "busy_poll", "--placement", "same"],
            "--wake busy_poll needs --placement cross",
        ),
        (vec!["--out"], "--out: needs a value"),
        (vec!["--fast"], "unknown argument '--fast'"),
    ] {
        assert_bad_input(
            Command::new("bash")
                .arg(&script)
                .args(&args)
                .current_dir(root()),
            &format!("script {args:?}"),
            want,
        );
    }
    let pp = bin("rrr-bench-pingpong");
    for (args, want) in [
        (vec!["--prefix", "x"], "--role: required"),
        (
            vec!["--role", "pang", "--prefix", "x"],
            "--role pang: must be ping or pong",
        ),
        (vec!["--role", "ping"], "--prefix: required"),
        (
            vec!["--role", "ping", "--prefix", "x", "--wake", "spin"],
            "--wake spin: must be waitset, event or busy_poll",
        ),
        (
            vec!["--role", "ping", "--prefix", "x", "--seconds", "-1"],
            "--seconds -1: must be a number",
        ),
        (
            vec!["--role", "ping", "--prefix", "x", "--fifo-priority", "99"],
            "--fifo-priority 99: must be an integer in [0, 98]",
        ),
        (
            vec!["--role", "ping", "--prefix", "bad prefix"],
            "--prefix bad prefix: must be",
        ),
        (
            vec![
                "--role",
                "ping",
                "--prefix",
                "x",
                "--out",
                "/proc/rrr-no/rtt.hgrm",
            ],
            "--out /proc/rrr-no/rtt.hgrm: cannot",
        ),
    ] {
        assert_bad_input(
            Command::new(&pp).args(&args),
            &format!("pingpong {args:?}"),
            want,
        );
    }
    assert_bad_input(
        Command::new(bin("rrr-bench-timer")).args(["--core", "x"]),
        "timer --core x",
        "--core x: must be an integer",
    );
    let csv = std::env::temp_dir().join(format!("rrr-bench-t{}-timing.csv", std::process::id()));
    std::fs::write(&csv, "k,rtt_ns\n0,100\n").expect("write csv");
    assert_bad_input(
        Command::new(bin("rrr-bench-hgrm"))
            .arg("--csv")
            .arg(&csv)
            .args(["--column", "nope", "--out", "/tmp/x.hgrm"]),
        "hgrm --column nope",
        "--column nope: not in the header",
    );
    let _ = std::fs::remove_file(&csv);

    // The command behind the script checks its flags itself.
    let latency = bin("rrr-bench-latency");
    for (args, want) in [
        (vec!["--seconds", "-2"], "--seconds -2: must be a number"),
        (
            vec!["--rounds", "101"],
            "--rounds 101: must be an integer in [1, 100]",
        ),
        (
            vec!["--out", "/proc/rrr-no"],
            "--out /proc/rrr-no: cannot create or write directory",
        ),
    ] {
        assert_bad_input(
            Command::new(&latency).args(&args),
            &format!("latency {args:?}"),
            want,
        );
    }
}

#[test]
fn bench_lockstep_times_trio_and_in_process_runs() {
    let _g = rrr_tests::serial();
    for b in [
        "rrr-bench-lockstep",
        "rrr-plant-sim",
        "rrr-controller",
        "rrr-supervisor",
        "rrr-lab",
    ] {
        bin(b);
    }
    let out = std::env::temp_dir().join(format!("rrr-bench-ls{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = run_bounded(
        Command::new("bash")
            .arg(root().join("scripts/bench-lockstep.sh"))
            .args(["--runs", "2", "--out"])
            .arg(&out)
            .env("RRR_BENCH_BIN", bin_dir())
            .current_dir(root()),
        "bench-lockstep.sh --runs 2",
        Duration::from_secs(240),
    );
    assert!(
        o.status.success(),
        "bench-lockstep.sh failed ({:?}):\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    let doc: rrr_bench::lockstep::LockstepBench = serde_json::from_str(
        &std::fs::read_to_string(out.join("lockstep.json")).expect("lockstep.json"),
    )
    .expect("lockstep.json is a LockstepBench");
    assert_eq!((doc.runs, doc.samples), (2, 4501));
    for (name, side) in [("trio", &doc.trio), ("in process", &doc.in_process)] {
        assert_eq!(side.wall_s.len(), 2, "{name}");
        assert!(
            side.wall_s.iter().all(|w| *w > 0.0),
            "{name}: {:?}",
            side.wall_s
        );
        let speed = side.speed.as_ref().expect("speed");
        assert_eq!(speed.rounds, 2);
        assert!(speed.min <= speed.median && speed.median <= speed.max);
    }
    assert_eq!(doc.targets.len(), 2);
    let md = std::fs::read_to_string(out.join("lockstep.md")).expect("lockstep.md");
    assert!(
        md.contains("| trio, lockstep |") && md.contains("| in process |"),
        "{md}"
    );
    // A run's directory is gone once it succeeded: nothing piles up.
    assert!(!out.join("lockstep-run-0").exists());
    let _ = std::fs::remove_dir_all(&out);

    let script = root().join("scripts/bench-lockstep.sh");
    for (args, want) in [
        (
            vec!["--runs", "0"],
            "--runs 0: must be an integer in [1, 1000]",
        ),
        (
            vec!["--config", "/nonexistent.toml"],
            "--config /nonexistent.toml: no such file",
        ),
        (vec!["--fast"], "unknown argument '--fast'"),
    ] {
        assert_bad_input(
            Command::new("bash")
                .arg(&script)
                .args(&args)
                .current_dir(root()),
            &format!("bench-lockstep.sh {args:?}"),
            want,
        );
    }
}

/// The baseline judges a reply as the plant's gate judges τ(k): by when it
/// was taken, not by whether the wait for it timed out. A pong that holds
/// the shared core for 700 µs of a 500 µs window (FIFO above the ping, as
/// the controller above the plant) makes every reply late, although the
/// ping, kept off the core, finds each one waiting when its wait ends.
#[test]
fn a_reply_taken_after_its_deadline_is_a_baseline_miss_as_in_the_plant() {
    let _g = rrr_tests::serial();
    use std::process::Stdio;
    let prefix = format!("rrr-bench-late{}", std::process::id());
    let flags = [
        "--prefix",
        prefix.as_str(),
        "--seconds",
        "0.3",
        "--ping-core",
        "0",
        "--pong-core",
        "0",
        "--fifo-priority",
        "10",
        "--deadline-us",
        "500",
        "--pong-stall-us",
        "700",
    ];
    let exe = bin("rrr-bench-pingpong");
    let mut pong = rrr_tests::Proc::new(
        "pong",
        Command::new(&exe)
            .args(["--role", "pong"])
            .args(flags)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn pong"),
    );
    let ping = run_bounded(
        Command::new(&exe).args(["--role", "ping"]).args(flags),
        "ping",
        Duration::from_secs(60),
    );
    let (_, st, err) = pong.finish(Duration::from_secs(30));
    assert!(st.success(), "pong: {err}");
    assert!(
        ping.status.success(),
        "ping: {}",
        String::from_utf8_lossy(&ping.stderr)
    );
    let r: rrr_bench::results::PingResult =
        serde_json::from_slice(&ping.stdout).expect("the ping's JSON summary");
    let m = &r.measured;
    assert_eq!(m.samples, 300, "{m:?}");
    assert_eq!(m.answered, 0, "replies counted in time: {m:?}");
    assert_eq!(m.deadline_misses, m.samples, "{m:?}");
}
