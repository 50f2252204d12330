//! Nothing recorded is lost: the supervisor streams its recordings, so a
//! SIGKILL leaves whole CSV rows and a readable MCAP, `rrr-lab recover`
//! finishes the MCAP for the seeking readers (Rust and PyPI mcap),
//! rebuilds the report, and a write error is reported, counted and
//! survived.

use std::path::Path;
use std::time::Duration;

use rrr_common::rt::now_ns;
use rrr_common::run_report::Report;
use rrr_tests::{
    assert_all_ok, assert_success, bin, ks, report, run_cli, serial, trajectory, Trio, LIMIT, ORDER,
};

/// Every line ends in a newline and has the header's field count.
fn assert_whole_rows(path: &Path) -> usize {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(
        text.ends_with('\n'),
        "{}: unfinished last row",
        path.display()
    );
    let mut lines = text.lines();
    let fields = lines.next().unwrap().split(',').count();
    let mut n = 0;
    for (i, l) in lines.enumerate() {
        assert_eq!(l.split(',').count(), fields, "{}:{}", path.display(), i + 2);
        assert!(
            l.split(',').all(|f| f.parse::<f64>().is_ok()),
            "{}:{}",
            path.display(),
            i + 2
        );
        n += 1;
    }
    n
}

/// Plant messages read from the start of run.mcap, up to its last
/// complete chunk: their k.
fn mcap_plant_ks(path: &Path) -> Vec<u64> {
    let bytes = std::fs::read(path).unwrap();
    let mut k = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let Ok(m) = m else { break };
        if m.channel.topic == "/rrr/plant" {
            let v = rrr_supervisor::outputs::decode_message(&m.channel.topic, &m.data).unwrap();
            k.push(v["k"].as_u64().unwrap());
        }
    }
    k
}

/// What the reference Python reader (`clients/python/mcap_read.py`, PyPI
/// mcap through its seeking reader) found in a file.
#[derive(serde::Deserialize)]
struct McapRead {
    message_count: u64,
    chunk_count: u64,
    chunk_indexes: u64,
    statistics_per_topic: std::collections::BTreeMap<String, u64>,
    read_per_topic: std::collections::BTreeMap<String, u64>,
}

fn python_mcap_read(path: &Path) -> std::process::Output {
    let python = rrr_tests::cached_tool("RRR_MCAP_PYTHON", "venv-mcap-1.6.0/bin/python");
    let script = rrr_tests::repo_root().join("clients/python/mcap_read.py");
    run_cli(python, &[script.to_str().unwrap(), path.to_str().unwrap()])
}

/// `rrr-lab recover` finished `path`: the Rust and the Python seeking
/// readers open it through its summary, and it holds the plant messages
/// `plant` that the killed file held.
fn assert_recovered_mcap(path: &Path, plant: &[u64]) {
    assert_eq!(mcap_plant_ks(path), plant, "the same plant messages");
    let bytes = std::fs::read(path).unwrap();
    let s = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary after recover");
    let stats = s.stats.as_ref().unwrap();
    let out = python_mcap_read(path);
    assert_success(&out, "mcap_read.py on the recovered run.mcap");
    let py: McapRead = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(py.message_count, stats.message_count);
    assert_eq!(py.chunk_count, u64::from(stats.chunk_count));
    assert_eq!(py.chunk_indexes, py.chunk_count);
    // The statistics count every channel, those without messages too.
    let mut counted = py.statistics_per_topic.clone();
    counted.retain(|_, n| *n > 0);
    assert_eq!(py.read_per_topic, counted);
    assert_eq!(
        py.read_per_topic.get("/rrr/plant"),
        Some(&(plant.len() as u64))
    );
    assert_eq!(py.read_per_topic.values().sum::<u64>(), py.message_count);
}

fn contiguous_from_0(k: &[u64]) -> bool {
    k.first() == Some(&0) && k.windows(2).all(|w| w[1] == w[0] + 1)
}

/// One SIGKILL of the supervisor `after_ms` into a realtime run, checked
/// by every rule of the issue; the figures of the closing note's table.
struct Kill {
    after_ms: u64,
    rows: usize,
    expected: u64,
    gap_ms: f64,
    mcap_messages: usize,
}

fn kill_supervisor_once(name: &str, after_ms: u64) -> Kill {
    let t = Trio::new(name, &[]);
    let dir = t.out("run");
    let mut trio = t.start("realtime", &dir, &[]);
    std::thread::sleep(Duration::from_millis(after_ms));
    let kill_ns = now_ns();
    trio.supervisor.signal(libc::SIGKILL);
    let res = trio.wait_all(LIMIT);
    assert!(
        res[2].1.code().is_none(),
        "the supervisor was killed: {:?}",
        res[2].1
    );
    assert!(
        !dir.join("report.json").exists(),
        "a killed run has no report"
    );

    let rows = assert_whole_rows(&dir.join("trajectory.csv"));
    assert_eq!(assert_whole_rows(&dir.join("timing.csv")), rows);
    let k = ks(&trajectory(&dir));
    assert!(
        rows > 0 && contiguous_from_0(&k),
        "{} rows, k not contiguous from 0",
        rows
    );
    // The last recorded tick is at most one flush interval (plus scheduling)
    // before the kill; the bound is loose on purpose, the closing note gives
    // the measured gap.
    let timing = std::fs::read_to_string(dir.join("timing.csv")).unwrap();
    let tick = |l: &str| -> u64 { l.split(',').nth(1).unwrap().parse().unwrap() };
    let mut lines = timing.lines().skip(1);
    let first_tick = tick(lines.next().unwrap());
    let last_tick = tick(timing.lines().last().unwrap());
    let gap_ms = (kill_ns as f64 - last_tick as f64) / 1e6;
    // The samples the plant had started by the kill (k = 0 at the first tick).
    let ts_ns = 1e6;
    let expected = ((kill_ns.saturating_sub(first_tick)) as f64 / ts_ns).floor() as u64 + 1;
    assert!(
        gap_ms < 1000.0,
        "the record ends {gap_ms:.1} ms before the kill"
    );
    // No row of a sample not yet started (two samples of slack: the kill's
    // time is read before the signal goes), none lost but the last second's.
    assert!(
        rows as u64 <= expected + 2 && rows as u64 + 1000 >= expected,
        "{rows} rows recovered, {expected} samples started by the kill"
    );

    let mk = mcap_plant_ks(&dir.join("run.mcap"));
    assert!(
        contiguous_from_0(&mk),
        "MCAP plant messages not contiguous from k = 0"
    );
    assert!(
        mk.len() + 200 >= rows,
        "MCAP holds {} plant messages, the CSV {rows} rows",
        mk.len()
    );

    // A reader that seeks to the summary cannot open what the kill left.
    let killed = python_mcap_read(&dir.join("run.mcap"));
    assert_eq!(
        killed.status.code(),
        Some(1),
        "the seeking reader on the killed file: {}",
        String::from_utf8_lossy(&killed.stderr)
    );

    let out = run_cli(bin("rrr-lab"), &["recover", "--run", dir.to_str().unwrap()]);
    assert_success(&out, "rrr-lab recover");
    assert_recovered_mcap(&dir.join("run.mcap"), &mk);
    let r = report(&dir);
    assert!(!r.complete);
    assert_eq!(r.run.samples, rows as u64);
    assert_eq!(r.recording.first_k, Some(0));
    assert_eq!(r.recording.last_k, k.last().copied());
    assert!(r.tracking.max_abs_error_rad[0] > 0.0);
    assert!(r
        .sliding
        .joints
        .iter()
        .all(|j| j.max_abs_s_over_bound > 0.0));
    // A second recover refuses: the run now has a report.
    let again = run_cli(bin("rrr-lab"), &["recover", "--run", dir.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(2));
    Kill {
        after_ms,
        rows,
        expected,
        gap_ms,
        mcap_messages: mk.len(),
    }
}

#[test]
fn a_sigkilled_supervisor_leaves_whole_rows_a_readable_mcap_and_a_recoverable_report() {
    let _g = serial();
    // Kill moments spread over the run (seeded by the pid: any moment must do).
    let after_ms = 600 + (std::process::id() as u64 * 7919) % 3000;
    let kill = kill_supervisor_once("sigkill-sup", after_ms);
    eprintln!(
        "killed at {after_ms} ms: {} rows of {} expected, the last tick {:.1} ms before the kill",
        kill.rows, kill.expected, kill.gap_ms
    );
}

/// The closing note's table: 10 SIGKILLs at random moments (run with
/// `--ignored --nocapture`; every kill is checked as above).
#[test]
#[ignore]
fn ten_sigkills_of_the_supervisor() {
    let _g = serial();
    let mut rng = rrr_common::lcg::Lcg(now_ns());
    println!("| # | kill after | rows recovered | rows expected | missing | last tick before kill | MCAP plant messages (readable) |");
    println!("|---|---|---|---|---|---|---|");
    for i in 0..10 {
        let after_ms = rng.uniform(200.0, 4600.0) as u64;
        let k = kill_supervisor_once(&format!("sigkill-{i}"), after_ms);
        println!(
            "| {} | {} ms | {} | {} | {} | {:.1} ms | {} (yes) |",
            i + 1,
            k.after_ms,
            k.rows,
            k.expected,
            k.expected as i64 - k.rows as i64,
            k.gap_ms,
            k.mcap_messages
        );
    }
}

#[test]
fn recover_rebuilds_the_report_of_a_complete_run_from_its_csvs() {
    let _g = serial();
    let t = Trio::new("recover-complete", &[]);
    let dir = t.run_ok("lockstep", "run");
    let live: Report = report(&dir);
    std::fs::remove_file(dir.join("report.json")).unwrap();
    let out = run_cli(bin("rrr-lab"), &["recover", "--run", dir.to_str().unwrap()]);
    assert_success(&out, "rrr-lab recover");
    let rebuilt = report(&dir);
    assert!(live.complete && !rebuilt.complete);
    // The same Monitor computes both, from the same rows.
    assert_eq!(rebuilt.run, live.run);
    assert_eq!(rebuilt.tracking, live.tracking);
    assert_eq!(rebuilt.sliding, live.sliding);
    assert_eq!(rebuilt.observer, live.observer);
    assert_eq!(rebuilt.timing.rtt_ns, live.timing.rtt_ns);
    assert_eq!(rebuilt.timing.deadline_misses, live.timing.deadline_misses);
}

#[test]
fn a_file_size_limit_is_reported_counted_and_survived() {
    use rrr_tests::Proc;
    use std::process::{Command, Stdio};
    let _g = serial();
    // Frequent flushes, so that some of them fit under the limit.
    let t = Trio::new(
        "fsize",
        &[("flush_interval = 0.05", "flush_interval = 0.01")],
    );
    let dir = t.out("run");
    std::fs::create_dir_all(&dir).unwrap();
    // RLIMIT_FSIZE of 1 MiB (bash counts in KiB): trajectory.csv fills it
    // within the first 1500 samples; report.json and the .hgrm files are small.
    let sup = t.command(
        "supervisor",
        &["--mode", "lockstep", "--out", dir.to_str().unwrap()],
    );
    let mut cmd = Command::new("bash");
    cmd.arg("-c")
        .arg("ulimit -f 1024 && exec \"$0\" \"$@\"")
        .arg(sup.get_program())
        .args(sup.get_args())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut supervisor = Proc::new("rrr-supervisor (ulimit -f 1024)", cmd.spawn().unwrap());
    std::thread::sleep(Duration::from_millis(100));
    let mut controller = t.spawn("controller", &["--mode", "lockstep"]);
    let mut plant = t.spawn("plant", &["--mode", "lockstep"]);
    for p in [&mut plant, &mut controller] {
        let (name, st, err) = p.finish(LIMIT);
        assert!(
            st.success(),
            "{name}: the control path never waits on the disk: {err}"
        );
    }
    let (_, st, err) = supervisor.finish(LIMIT);
    assert_eq!(
        st.code(),
        Some(1),
        "unwritten rows end the supervisor with 1: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let complaints: Vec<&str> = err.lines().filter(|l| l.contains("cannot write")).collect();
    assert!(
        complaints
            .iter()
            .any(|l| l.contains("trajectory.csv: File too large")),
        "one clear line per file: {err}"
    );
    assert!(
        complaints.len() <= 3,
        "one line per file, not per row: {err}"
    );
    let r = report(&dir);
    assert!(r.complete, "the supervision went on to the end");
    assert_eq!(
        r.run.samples, r.run.planned_samples,
        "every sample was monitored"
    );
    assert!(r.recording.rows_unwritten > 0 && !r.recording.errors.is_empty());
    assert_eq!(
        r.recording.rows_written + r.recording.rows_unwritten,
        r.run.samples
    );
    // What did reach the disk is whole rows, contiguous from k = 0.
    let rows = assert_whole_rows(&dir.join("trajectory.csv"));
    assert!(rows > 0 && rows as u64 == r.recording.rows_written);
    assert!(contiguous_from_0(&ks(&trajectory(&dir))));
}

#[test]
fn cycles_run_forward_and_back_deterministically_through_the_trio() {
    let _g = serial();
    let t = Trio::new("cycles", &[("cycles = 0 ", "cycles = 2 ")]);
    let dir = t.run_ok("lockstep", "run");
    let cfg = rrr_common::Config::load(&t.config).unwrap();
    assert_eq!(cfg.samples(), 16_501);
    let in_process = rrr_lab::to_csv(&rrr_lab::run(&cfg).unwrap());
    assert!(
        trajectory(&dir) == in_process,
        "lockstep trio and in-process loop differ"
    );
    let r = report(&dir);
    assert_eq!(r.run.samples, 16_501);
    assert!(
        r.sliding.all_inside(),
        "every s_i inside S^rs on the way back too"
    );
}

/// A fresh output directory for `name`, and scripts/soak.sh.
fn soak_paths(name: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let out = std::env::temp_dir().join(format!("rrr-t{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let config = rrr_tests::default_config_path();
    let root = config.parent().unwrap().parent().unwrap();
    (out, root.join("scripts/soak.sh"))
}

#[test]
fn soak_smoke_run_writes_a_typed_soak_json() {
    let _g = serial();
    let (out, soak_sh) = soak_paths("soak");
    let res = rrr_tests::run_bounded(
        std::process::Command::new(&soak_sh)
            .args(["--minutes", "0.15", "--out", out.to_str().unwrap()])
            .env("RRR_BIN_DIR", rrr_tests::bin_dir()),
        "soak.sh",
        LIMIT,
    );
    assert_success(&res, "soak.sh --minutes 0.15");
    let s: rrr_common::run_report::SoakReport =
        serde_json::from_str(&std::fs::read_to_string(out.join("soak.json")).unwrap()).unwrap();
    assert!(s.ok);
    assert_eq!(s.cycles, 1);
    assert_eq!(s.samples, 8501);
    assert_eq!(s.rss.len(), 3);
    assert!(s
        .rss
        .iter()
        .all(|p| p.start_kib > 0 && p.end_kib > 0 && p.max_kib >= p.end_kib));
    // A sample whose command missed its deadline has no round trip.
    assert_eq!(s.rtt_ns.count, s.samples - s.deadline_misses);
    assert!(s.mcap_bytes > 0 && s.trajectory_csv_bytes > 0);
    let bad = run_cli(&soak_sh, &["--minutes"]);
    assert_eq!(bad.status.code(), Some(2));
}

#[test]
fn a_sigtermed_soak_stops_its_children_cleanly() {
    let _g = serial();
    let (out, soak_sh) = soak_paths("soak-term");
    let mut soak = rrr_tests::Proc::new(
        "soak.sh",
        std::process::Command::new(&soak_sh)
            .args(["--minutes", "1", "--out", out.to_str().unwrap()])
            .env("RRR_BIN_DIR", rrr_tests::bin_dir())
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    // Until the run records, then stop the soak (soak.sh execs rrr-lab).
    let csv = out.join("run/trajectory.csv");
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&csv).map_or(0, |m| m.len()) < 10_000 {
        assert!(t0.elapsed() < LIMIT, "the soak never recorded");
        std::thread::sleep(Duration::from_millis(50));
    }
    soak.signal(libc::SIGTERM);
    let (_, st, err) = soak.finish(LIMIT);
    assert_eq!(st.code(), Some(1), "{err}");
    assert!(err.contains("SIGTERM: the soak was stopped"), "{err}");
    // The supervisor was stopped, not orphaned: it wrote its report.
    let r = report(&out.join("run"));
    assert!(r.run.samples > 0 && r.run.samples < r.run.planned_samples);
}

/// The supervisor's memory is flat in the run's length: its peak RSS over
/// 80 forward-and-back cycles (640 501 samples in lockstep, every file at
/// full rate) is at most 1.2× that of one cycle. Before the writer's queue
/// was bounded in records and held the lockstep drain back, and `/tf` went
/// to 50 Hz, the writer fell behind and the queue grew: 20.5 MB for one
/// cycle, 101.9 MB for 80. The lockstep credit (96 samples) bounds the
/// pages of the peers' pools it reads.
#[test]
fn the_supervisors_memory_stays_flat_over_80_cycles() {
    let _g = serial();
    let peak = |cycles: u32| {
        let t = Trio::new(
            &format!("rss-{cycles}"),
            &[("cycles = 0 ", &format!("cycles = {cycles} "))],
        );
        let out = t.out("run");
        let res = t.run(
            &ORDER,
            Duration::from_millis(100),
            "lockstep",
            &out,
            Duration::from_secs(400),
        );
        assert_all_ok(&res, "lockstep");
        let r = report(&out);
        assert_eq!(r.run.samples, 8000 * cycles as u64 + 501);
        assert_eq!(r.recording.rows_unwritten, 0, "{:?}", r.recording);
        assert_eq!(r.faults.lost_telemetry, 0);
        let usage = r.processes.supervisor.clone();
        eprintln!("{cycles} cycles: {usage:?}");
        // 600 MB of files at 80 cycles.
        let _ = std::fs::remove_dir_all(&out);
        usage.peak_rss_kib
    };
    let (one, eighty) = (peak(1), peak(80));
    assert!(
        eighty as f64 <= 1.2 * one as f64,
        "peak RSS {eighty} KiB over 80 cycles, {one} KiB over one"
    );
}
