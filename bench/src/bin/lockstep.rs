//! `rrr-bench-lockstep`: the experiment off the clock, timed as whole
//! processes. Each of N rounds runs the lockstep trio (supervisor,
//! controller, plant, as `scripts/run-trio.sh` starts them; from the first
//! spawn to the last exit) and the in-process loop (`rrr-lab run`), and
//! writes `lockstep.json` (typed [`LockstepBench`]) and `lockstep.md`.

#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use clap::Parser;
use rrr_bench::cli::{existing_file, int_in, prefix_of};
use rrr_bench::lockstep::{LockstepBench, Side};
use rrr_common::cli::Exit;
use rrr_common::config::Config;
use rrr_common::run_report::Report;
use rrr_lab::launch::{bin_dir, Proc, Trio};

const PROGRAM: &str = "rrr-bench-lockstep";

/// Runs the lockstep trio and the in-process loop N times each,
/// interleaved, timing each as whole processes, and writes
/// DIR/lockstep.json and DIR/lockstep.md (printed). Exit 2 on bad flags,
/// 1 if a run failed.
#[derive(Parser)]
#[command(name = PROGRAM)]
struct Cli {
    /// The binaries (default: $RRR_BIN_DIR, else beside this one).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Where lockstep.json and lockstep.md go (beside bench.json).
    #[arg(long, default_value = "results/bench")]
    out: PathBuf,
    /// Runs of each side.
    #[arg(long, default_value = "5", value_parser = int_in::<u32>(1, 1000))]
    runs: u32,
    /// The experiment.
    #[arg(long, default_value = "config/default.toml", value_parser = existing_file)]
    config: PathBuf,
    /// iceoryx2 service prefix of the trios (a run number is appended).
    #[arg(long, value_parser = prefix_of(48))]
    prefix: Option<String>,
}

/// A run that takes longer has hung: kill it, fail.
const LIMIT: Duration = Duration::from_secs(120);

fn main() {
    let cli: Cli = rrr_bench::cli::parse(PROGRAM);
    let bin = cli.bin_dir.unwrap_or_else(bin_dir);
    let (out, runs, config) = (cli.out, cli.runs, cli.config);
    let prefix = cli
        .prefix
        .unwrap_or_else(|| format!("rrr-lockstep-{}", std::process::id()));
    let cfg = Config::load(&config)
        .unwrap_or_else(|e| Exit::BadInput.exit(PROGRAM, format!("--config: {e}")));
    for b in [
        "rrr-plant-sim",
        "rrr-controller",
        "rrr-supervisor",
        "rrr-lab",
    ] {
        if !bin.join(b).is_file() {
            Exit::BadInput.exit(
                PROGRAM,
                format!("--bin-dir: {} is not built", bin.join(b).display()),
            );
        }
    }
    if let Err(e) = std::fs::create_dir_all(&out) {
        Exit::BadInput.exit(
            PROGRAM,
            format!("--out {}: cannot create: {e}", out.display()),
        );
    }
    let samples = cfg.samples();
    let robot_seconds = samples as f64 * cfg.timing.ts;

    let (mut trio, mut inproc) = (Vec::new(), Vec::new());
    for i in 0..runs {
        let run = || -> Result<(f64, f64), String> {
            let dir = out.join(format!("lockstep-run-{i}"));
            let _ = std::fs::remove_dir_all(&dir);
            let t = time_trio(&bin, &config, &format!("{prefix}-{i}"), &dir)?;
            let r = Report::read(&dir).map_err(|e| format!("run {i}: {e}"))?;
            if !r.run.complete() || r.run.samples != samples {
                return Err(format!(
                    "run {i}: the trio ran {} of {samples} samples",
                    r.run.samples
                ));
            }
            let _ = std::fs::remove_dir_all(&dir);
            let p = time_in_process(&bin, &config, &out.join("lockstep-in-process.log"))?;
            Ok((t, p))
        };
        match run() {
            Ok((t, p)) => {
                eprintln!(
                    "{PROGRAM}: run {}/{runs}: trio {t:.3} s, in process {p:.3} s",
                    i + 1
                );
                trio.push(t);
                inproc.push(p);
            }
            Err(e) => Exit::Runtime.exit(PROGRAM, e),
        }
    }
    let mut doc = LockstepBench {
        config: config.display().to_string(),
        robot_seconds,
        samples,
        runs,
        trio: Side::of(trio, robot_seconds),
        in_process: Side::of(inproc, robot_seconds),
        targets: Vec::new(),
        date: rrr_bench::utc_now(),
    };
    doc.judge();
    let md = doc.markdown();
    for (name, text) in [
        ("lockstep.json", doc.to_json()),
        ("lockstep.md", md.clone()),
    ] {
        let path = out.join(name);
        if let Err(e) = std::fs::write(&path, text) {
            Exit::Runtime.exit(PROGRAM, format!("cannot write {}: {e}", path.display()));
        }
    }
    print!("{md}");
}

/// Wait for every child until `LIMIT` after `start`; kill them all on
/// overrun or on a failure (dropping a `Proc` kills it). Returns the time
/// of the last exit.
fn wait_all(children: &mut [(PathBuf, Proc)], start: Instant) -> Result<Instant, String> {
    let mut done = vec![false; children.len()];
    loop {
        for (i, (log, p)) in children.iter_mut().enumerate() {
            if done[i] {
                continue;
            }
            if let Some(st) = p.child.try_wait().map_err(|e| format!("{}: {e}", p.name))? {
                done[i] = true;
                if !st.success() {
                    let err = std::fs::read_to_string(&*log).unwrap_or_default();
                    return Err(format!("{}: {st}: {}", log.display(), err.trim()));
                }
            }
        }
        let now = Instant::now();
        if done.iter().all(|d| *d) {
            return Ok(now);
        }
        if now - start > LIMIT {
            return Err(format!("the run did not end within {LIMIT:?}"));
        }
        // Short enough not to blur a 0.1 s run, long enough not to compete with it.
        std::thread::sleep(Duration::from_micros(200));
    }
}

fn time_trio(bin: &Path, config: &Path, prefix: &str, dir: &Path) -> Result<f64, String> {
    let mut trio = Trio::from_config(prefix, dir, config, &[])?;
    trio.bin_dir = bin.to_path_buf();
    let d = dir.to_str().ok_or("--out: not UTF-8")?;
    let log = |n: &str| dir.join(format!("{n}.log"));
    let start = Instant::now();
    let mut children = Vec::new();
    for (role, extra) in [
        ("supervisor", &["--mode", "lockstep", "--out", d][..]),
        ("controller", &["--mode", "lockstep"]),
        ("plant", &["--mode", "lockstep"]),
    ] {
        children.push((log(role), trio.spawn_logged(role, extra, &log(role))?));
    }
    let end = wait_all(&mut children, start)?;
    Ok((end - start).as_secs_f64())
}

fn time_in_process(bin: &Path, config: &Path, log: &Path) -> Result<f64, String> {
    let err = std::fs::File::create(log).map_err(|e| format!("{}: {e}", log.display()))?;
    let start = Instant::now();
    let child = Command::new(bin.join("rrr-lab"))
        .args(["run", "--config"])
        .arg(config)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(err)
        .spawn()
        .map_err(|e| format!("cannot start rrr-lab: {e}"))?;
    let mut children = vec![(log.to_path_buf(), Proc::new("rrr-lab", child))];
    let end = wait_all(&mut children, start)?;
    Ok((end - start).as_secs_f64())
}
