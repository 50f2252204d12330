//! The latency benchmark end to end: `scripts/bench-latency.sh --seconds 2`
//! with this build's binaries writes a bench.json with every field, the
//! .hgrm files and bench.md; bad flags exit 2 with one line. No wall-clock
//! number is asserted: only that every measurement is there.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// `target/<profile>/`, where this build put every workspace binary.
fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    exe.parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps/<test>")
        .to_path_buf()
}

fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.exists(),
        "{} is not built: run `cargo test --release --workspace`",
        p.display()
    );
    p
}

/// Wait up to `limit`; past it SIGTERM (the script's trap stops its
/// children), then SIGKILL, and fail.
fn wait_bounded(child: &mut Child, what: &str, limit: Duration) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(st) = child.try_wait().expect("try_wait") {
            return st;
        }
        if start.elapsed() > limit {
            rrr_common::rt::send_signal(child.id() as i32, libc::SIGTERM);
            std::thread::sleep(Duration::from_secs(10));
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn run_bounded(cmd: &mut Command, what: &str, limit: Duration) -> Output {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    wait_bounded(&mut child, what, limit);
    child.wait_with_output().expect("output")
}

fn field<'a>(v: &'a Value, path: &str) -> &'a Value {
    let mut cur = v;
    for key in path.split('.') {
        cur = cur
            .get(key)
            .unwrap_or_else(|| panic!("bench.json lacks {path} (at {key}): {cur}"));
    }
    cur
}

/// {count, p50, p99, p999, max, mean} with samples in it.
fn assert_percentiles(v: &Value, path: &str) {
    let p = field(v, path);
    for k in ["count", "p50", "p99", "p999", "max"] {
        assert!(
            p.get(k).and_then(Value::as_u64).is_some(),
            "{path}.{k} is not a count/ns integer: {p}"
        );
    }
    assert!(p["mean"].is_number(), "{path}.mean: {p}");
    assert!(
        p["count"].as_u64().unwrap() > 0,
        "{path} recorded nothing: {p}"
    );
    assert!(
        p["p50"].as_u64() <= p["p99"].as_u64() && p["p99"].as_u64() <= p["max"].as_u64(),
        "{path} out of order: {p}"
    );
}

fn assert_hgrm(path: &Path) {
    let t = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        t.starts_with("       Value     Percentile TotalCount 1/(1-Percentile)"),
        "{}: {t}",
        path.display()
    );
    assert!(
        t.lines()
            .any(|l| l.split_whitespace().nth(1) == Some("1.000000000000")),
        "{} has no 100 % row",
        path.display()
    );
    assert!(t.contains("#[Max     ="), "{}", path.display());
}

#[test]
fn the_script_runs_end_to_end_and_bench_json_has_every_field() {
    for b in [
        "rrr-bench-pingpong",
        "rrr-bench-timer",
        "rrr-bench-hgrm",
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
                "--seconds",
                "2",
                "--prefix",
                &format!("rrr-bench-t{pid}"),
                "--out",
            ])
            .arg(&out)
            .env("RRR_BENCH_BIN", bin_dir())
            .current_dir(root()),
        "bench-latency.sh --seconds 2",
        Duration::from_secs(240),
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "bench-latency.sh failed ({:?}):\n{stderr}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout)
    );

    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).expect("bench.json"))
            .expect("bench.json parses");
    assert!(field(&doc, "machine.cpu_model").is_string());
    assert!(field(&doc, "machine.kernel").is_string());
    assert!(field(&doc, "machine.sched_fifo_permitted").is_boolean());
    assert_eq!(field(&doc, "settings.seconds").as_f64(), Some(2.0));
    // Shorter than the reference motion: the trio still runs all of it.
    assert_eq!(field(&doc, "settings.trio_seconds").as_f64(), Some(4.5));
    let variants = field(&doc, "settings.variants")
        .as_array()
        .expect("variants");
    assert_eq!(variants.len(), 1);
    let v = variants[0]["name"].as_str().expect("variant name");
    assert_eq!(v, "waitset-same-idle");
    assert!(
        doc["errors"].as_object().is_some_and(|e| e.is_empty()),
        "errors: {}",
        doc["errors"]
    );

    for k in [
        "rtt_ns",
        "tick_lateness_ns",
        "ping_to_pong_ns",
        "pong_to_ping_ns",
    ] {
        assert_percentiles(&doc, &format!("baseline.{v}.pingpong.{k}"));
    }
    assert_eq!(
        field(&doc, &format!("baseline.{v}.pingpong.samples")).as_u64(),
        Some(2000)
    );
    assert!(field(&doc, &format!("baseline.{v}.pingpong.deadline_misses")).is_u64());
    assert_percentiles(&doc, &format!("baseline.{v}.timer.tick_lateness_ns"));
    for k in [
        "tick_lateness_ns",
        "rtt_ns",
        "controller_compute_ns",
        "plant_to_controller_ns",
        "controller_to_plant_ns",
    ] {
        assert_percentiles(&doc, &format!("trio.{v}.{k}"));
    }
    assert!(field(&doc, &format!("trio.{v}.deadline_misses")).is_u64());
    assert_eq!(
        field(&doc, &format!("trio.{v}.samples")).as_u64(),
        Some(4501)
    );
    for k in ["rtt_p50", "rtt_p99", "tick_lateness_p99"] {
        let r = field(&doc, &format!("ratios.{v}.{k}")).as_f64();
        assert!(r.is_some_and(|r| r > 0.0), "ratios.{v}.{k} = {r:?}");
    }

    for f in ["rtt.hgrm", "tick_lateness.hgrm"] {
        assert_hgrm(&out.join(format!("baseline-{v}")).join(f));
        assert_hgrm(&out.join(format!("trio-{v}")).join(f));
    }
    let md = std::fs::read_to_string(out.join("bench.md")).expect("bench.md");
    assert!(
        md.contains("| variant (wake, cores, load) | RTT p50 |"),
        "{md}"
    );
    assert!(md.contains("waitset, same core, idle"), "{md}");
    let _ = std::fs::remove_dir_all(&out);
}

fn assert_bad_input(cmd: &mut Command, what: &str, want: &str) {
    let o = run_bounded(cmd, what, Duration::from_secs(30));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{what}: {err}");
    assert!(err.contains(want), "{what}: want {want:?} in {err:?}");
    assert_eq!(err.trim().lines().count(), 1, "{what}: {err}");
}

#[test]
fn bad_flags_exit_2_with_one_line_naming_the_flag() {
    let script = root().join("scripts/bench-latency.sh");
    for (args, want) in [
        (
            vec!["--seconds", "soon"],
            "--seconds soon: must be a number",
        ),
        (vec!["--seconds", "0"], "--seconds 0: must be a number"),
        (vec!["--wake", "spin"], "--wake spin: must be"),
        (vec!["--load", "heavy"], "--load heavy: must be"),
        (vec!["--placement", "far"], "--placement far: must be"),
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
            "--wake spin: must be one of",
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
}
