//! `rrr-bench-latency`: the trio measured against raw iceoryx2 and a bare
//! timer loop, with the same payloads, wake mode, cores and scheduling for
//! all three. Per variant, R rounds of the ping-pong and timer baselines
//! and the trio back to back (order alternating), then bench.json (typed
//! `BenchReport`) and bench.md from the rounds' typed results.

#![forbid(unsafe_code)]

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, ExitStatus, Stdio};
use std::time::Duration;

use clap::Parser;
use rrr_bench::cli::{int_in, number_in, prefix_of};
use rrr_bench::latency::{self, micro, trio_first, Load, Placement, Spec, Wake};
use rrr_bench::results::{BenchReport, Settings, VariantRun};
use rrr_common::cli::{conclude, CmdResult, Failure, OrFail};
use rrr_common::config::Config;
use rrr_common::run_report::Report;
use rrr_lab::launch::{self, Proc, Trio};

const PROGRAM: &str = "rrr-bench-latency";

/// The trio measured against raw iceoryx2 ping-pong and a bare 1 kHz timer
/// loop. Per variant (wake × placement × load; --all runs every one) R
/// rounds, each of the ping-pong (ping on the plant's core, pong on the
/// controller's), the timer (the plant's core) for S s, and the trio in
/// realtime for S s (at least the 4.5 s reference motion), baseline first
/// in odd rounds, trio first in even ones. DIR gets bench.json, bench.md
/// and round-<r>/{baseline,trio}-<variant>/ with .hgrm files (values in
/// us). Exit 2 on bad flags, 1 if a run failed.
#[derive(Parser)]
#[command(name = PROGRAM, allow_negative_numbers = true)]
struct Cli {
    /// Rounds per variant.
    #[arg(long, default_value = "5", value_parser = int_in::<u32>(1, 100))]
    rounds: u32,
    /// Length of each baseline run and of the trio's [s].
    #[arg(long, default_value = "20", value_parser = number_in(1.0, 3600.0))]
    seconds: f64,
    #[arg(long, default_value = "results/bench")]
    out: PathBuf,
    #[arg(long, value_enum, default_value_t = Load::Idle)]
    load: Load,
    #[arg(long, value_enum, default_value_t = Wake::Waitset)]
    wake: Wake,
    #[arg(long, value_enum, default_value_t = Placement::Same)]
    placement: Placement,
    /// Every variant (busy_poll on a shared core skipped).
    #[arg(long)]
    all: bool,
    /// iceoryx2 service prefix (default rrr-bench-PID).
    #[arg(long, value_parser = prefix_of(36))]
    prefix: Option<String>,
}

/// What every round of the run shares.
struct Plan {
    out: PathBuf,
    rounds: u32,
    seconds: f64,
    prefix: String,
    config: PathBuf,
    bins: PathBuf,
    plant_priority: i32,
    trio_dwell_after: f64,
    trio_seconds: f64,
    /// stress-ng if present, else a shell spinner.
    hog: &'static str,
}

fn main() -> ExitCode {
    let cli: Cli = rrr_bench::cli::parse(PROGRAM);
    conclude(PROGRAM, run(&cli))
}

fn run(cli: &Cli) -> CmdResult {
    let one = Spec {
        wake: cli.wake,
        placement: cli.placement,
        load: cli.load,
    };
    if !cli.all && one.skip_reason().is_some() {
        return Err(Failure::bad_input(
            "--wake busy_poll needs --placement cross (a spinning FIFO controller starves a shared core)",
        ));
    }
    writable_dir(&cli.out).map_err(|e| {
        Failure::bad_input(format!(
            "--out {}: cannot create or write directory ({e})",
            cli.out.display()
        ))
    })?;
    let (specs, skipped) = latency::matrix(cli.all, one);
    let stress = specs.iter().any(|s| s.load == Load::Stress);
    if stress && !on_path("taskset") {
        return Err(Failure::runtime("taskset (util-linux) is needed"));
    }
    let bins = launch::bin_dir();
    built(&bins)?;
    let config = launch::default_config_path();
    let cfg = Config::load(&config).or_runtime()?;
    let (plant_prio, ctl_prio) = (cfg.rt.plant.fifo_priority, cfg.rt.controller.fifo_priority);
    let r = &cfg.reference;
    let dwell_after =
        latency::trio_dwell_after(cli.seconds, r.dwell_before, r.duration, r.dwell_after);
    let plan = Plan {
        out: cli.out.clone(),
        rounds: cli.rounds,
        seconds: cli.seconds,
        prefix: cli
            .prefix
            .clone()
            .unwrap_or_else(|| format!("rrr-bench-{}", std::process::id())),
        config,
        bins,
        plant_priority: plant_prio,
        trio_dwell_after: dwell_after,
        trio_seconds: micro(r.dwell_before + r.duration + dwell_after),
        hog: if on_path("stress-ng") {
            "stress-ng"
        } else {
            "builtin"
        },
    };
    // ping-pong runs pong at ping + 1, as the controller above the plant.
    if plant_prio > 0 && ctl_prio != plant_prio + 1 {
        eprintln!(
            "{PROGRAM}: warning: controller priority {ctl_prio} is not plant + 1: the ping-pong baseline uses {plant_prio}/{}",
            plant_prio + 1
        );
    }
    let fifo_ok = fifo_permitted();
    // Another trio or benchmark on the machine competes at the same FIFO priorities.
    let rivals = latency::rival_processes();
    if rivals > 0 {
        eprintln!("{PROGRAM}: warning: {rivals} other rrr real-time processes are running: numbers will suffer");
    }
    rrr_common::rt::install_termination_handler();
    let mut runs = Vec::new();
    for spec in &specs {
        for round in 1..=plan.rounds {
            runs.push(run_round(&plan, spec, round)?);
        }
    }
    let settings = settings(&plan, &cfg, &specs);
    let doc = BenchReport::assemble(latency::machine(fifo_ok, rivals), settings, &runs, skipped);
    let md = doc.markdown();
    for (name, text) in [("bench.json", doc.to_json()), ("bench.md", md.clone())] {
        rrr_common::cli::write_file(&plan.out.join(name), &text).or_runtime()?;
    }
    print!("{md}");
    match doc.errors.len() {
        0 => Ok(()),
        n => Err(Failure::runtime(format!(
            "{n} round(s) failed: see bench.md"
        ))),
    }
}

/// The binaries a round runs are in `bins`.
fn built(bins: &Path) -> CmdResult {
    for b in [
        "rrr-bench-pingpong",
        "rrr-bench-timer",
        "rrr-plant-sim",
        "rrr-controller",
        "rrr-supervisor",
    ] {
        if !bins.join(b).is_file() {
            return Err(Failure::runtime(format!(
                "{} is not built",
                bins.join(b).display()
            )));
        }
    }
    Ok(())
}

/// bench.json's settings: the plan, the config's rate, deadline and priorities.
fn settings(plan: &Plan, cfg: &Config, specs: &[Spec]) -> Settings {
    let ping = cfg.rt.plant.fifo_priority;
    Settings {
        rounds: plan.rounds,
        seconds: plan.seconds,
        trio_seconds: plan.trio_seconds,
        rate_hz: (1.0 / cfg.timing.ts).round() as u32,
        command_deadline_ns: (cfg.timing.command_deadline * 1e9).round() as u64,
        plant_fifo_priority: ping,
        controller_fifo_priority: cfg.rt.controller.fifo_priority,
        pingpong_fifo_priority: [ping, if ping > 0 { ping + 1 } else { 0 }],
        load_hog: plan.hog.into(),
        prefix: plan.prefix.clone(),
        hgrm_value_unit: rrr_bench::HGRM_UNIT.into(),
        percentiles: "hdrhistogram value_at_quantile, 3 significant digits (the supervisor's)"
            .into(),
        // Filled in by assemble, from the one definition.
        miss_rule: String::new(),
        date: rrr_bench::utc_now(),
        variants: specs.iter().map(Spec::variant).collect(),
    }
}

/// One round of a variant: the baselines and the trio back to back, in the
/// order the round asks for, under the variant's load.
fn run_round(plan: &Plan, spec: &Spec, round: u32) -> Result<VariantRun, Failure> {
    let name = spec.name();
    let side = |s: &str| plan.out.join(rrr_bench::results::side_dir(s, &name, round));
    let (bdir, tdir) = (side("baseline"), side("trio"));
    for d in [&bdir, &tdir] {
        let _ = std::fs::remove_dir_all(d);
        std::fs::create_dir_all(d)
            .map_err(|e| Failure::runtime(format!("cannot create {}: {e}", d.display())))?;
    }
    let first = trio_first(round);
    eprintln!(
        "{PROGRAM}: {name} round {round}/{}: {} ({} s, {} s)",
        plan.rounds,
        if first {
            "trio, then ping-pong and timer"
        } else {
            "ping-pong and timer, then the trio"
        },
        plan.seconds,
        plan.trio_seconds
    );
    let hogs = match spec.load {
        Load::Stress => Hogs::start(plan.hog, 2.0 * plan.seconds + plan.trio_seconds + 60.0)?,
        Load::Idle => Hogs(Vec::new()),
    };
    let sides = Round {
        plan,
        spec,
        n: round,
    };
    let mut codes = Vec::new();
    let ticks = latency::cpu_ticks();
    for trio in [first, !first] {
        match trio {
            true => codes.extend(sides.trio(&tdir)?),
            false => codes.extend(sides.baseline(&bdir)?),
        }
        if let Some(sig) = rrr_common::rt::termination_signal() {
            return Err(Failure::runtime(format!("stopped by {sig}")));
        }
    }
    let steal_pct = latency::steal_pct(ticks, latency::cpu_ticks());
    drop(hogs);
    Ok(VariantRun {
        variant: spec.variant(),
        round,
        trio_first: first,
        steal_pct,
        exit_codes: codes,
        ping: read_json(&bdir.join("pingpong.json")),
        timer: read_json(&bdir.join("timer.json")),
        trio: Report::read(&tdir).ok(),
    })
}

/// One round of one variant, as its two sides see it.
struct Round<'a> {
    plan: &'a Plan,
    spec: &'a Spec,
    n: u32,
}

impl Round<'_> {
    /// The ping-pong (both roles at once), then the timer: their exit codes.
    fn baseline(&self, dir: &Path) -> Result<Vec<(String, i32)>, Failure> {
        let (plan, spec, round) = (self.plan, self.spec, self.n);
        let c = spec.cores();
        let limit = Duration::from_secs_f64(plan.seconds + 30.0);
        let pp = [
            "--prefix".to_string(),
            format!("{}-{}-r{round}-pp", plan.prefix, spec.name()),
            "--seconds".into(),
            plan.seconds.to_string(),
            "--wake".into(),
            spec.wake.name().into(),
            "--ping-core".into(),
            c.plant.to_string(),
            "--pong-core".into(),
            c.controller.to_string(),
            "--fifo-priority".into(),
            plan.plant_priority.to_string(),
        ];
        let exe = plan.bins.join("rrr-bench-pingpong");
        let mut pong = Command::new(&exe);
        pong.args(["--role", "pong"]).args(&pp);
        let mut ping = Command::new(&exe);
        ping.args(["--role", "ping"])
            .args(&pp)
            .arg("--out")
            .arg(dir.join("rtt.hgrm"));
        let mut procs = vec![
            spawn("pong", &mut pong, dir, "pong.json", "pong.log")?,
            spawn("ping", &mut ping, dir, "pingpong.json", "ping.log")?,
        ];
        let mut codes = named(["pong", "ping"], wait_all(&mut procs, limit));
        let mut timer = Command::new(plan.bins.join("rrr-bench-timer"));
        timer
            .args(["--seconds", &plan.seconds.to_string()])
            .args(["--core", &c.plant.to_string()])
            .args(["--fifo-priority", &plan.plant_priority.to_string()])
            .arg("--out")
            .arg(dir.join("tick_lateness.hgrm"));
        let mut procs = vec![spawn("timer", &mut timer, dir, "timer.json", "timer.log")?];
        codes.extend(named(["timer"], wait_all(&mut procs, limit)));
        Ok(codes)
    }

    /// The trio in realtime on the variant's wake and cores, through the one
    /// launcher, as run-trio.sh starts it (supervisor first): its exit codes.
    fn trio(&self, dir: &Path) -> Result<Vec<(String, i32)>, Failure> {
        let (plan, spec, round) = (self.plan, self.spec, self.n);
        let c = spec.cores();
        let sets = [
            "timing.mode=\"realtime\"".to_string(),
            format!("timing.controller_wake=\"{}\"", spec.wake.name()),
            format!("rt.plant.core={}", c.plant),
            format!("rt.controller.core={}", c.controller),
            format!("rt.supervisor.core={}", c.supervisor),
            format!("reference.dwell_after={:?}", plan.trio_dwell_after),
        ];
        let prefix = format!("{}-{}-r{round}", plan.prefix, spec.name());
        let mut trio = Trio::from_config(&prefix, dir, &plan.config, &sets).or_runtime()?;
        trio.bin_dir = plan.bins.clone();
        let d = dir
            .to_str()
            .ok_or_else(|| Failure::runtime("--out: not UTF-8"))?;
        let mut procs = Vec::new();
        for (role, extra) in [
            ("supervisor", &["--out", d][..]),
            ("controller", &[]),
            ("plant", &[]),
        ] {
            let log = dir.join(format!("{role}.log"));
            procs.push(trio.spawn_logged(role, extra, &log).or_runtime()?);
        }
        let limit = Duration::from_secs_f64(plan.trio_seconds + 60.0);
        Ok(named(
            ["supervisor", "controller", "plant"],
            wait_all(&mut procs, limit),
        ))
    }
}

/// Start `cmd` as `name`, its stdout into `dir/stdout`, its stderr into `dir/stderr`.
fn spawn(
    name: &str,
    cmd: &mut Command,
    dir: &Path,
    stdout: &str,
    stderr: &str,
) -> Result<Proc, Failure> {
    let file = |f: &str| {
        std::fs::File::create(dir.join(f))
            .map_err(|e| Failure::runtime(format!("{}: {e}", dir.join(f).display())))
    };
    let child = cmd
        .stdin(Stdio::null())
        .stdout(file(stdout)?)
        .stderr(file(stderr)?)
        .spawn()
        .map_err(|e| Failure::runtime(format!("cannot start {name}: {e}")))?;
    Ok(Proc::new(name, child))
}

/// Every child's exit code, each waited for up to `limit` from now (then
/// killed); a SIGINT or SIGTERM to this process is passed on as SIGTERM.
fn wait_all(procs: &mut [Proc], limit: Duration) -> Vec<i32> {
    rrr_lab::launch::await_all(procs, limit);
    procs
        .iter_mut()
        .map(|p| code(p.wait(Duration::ZERO)))
        .collect()
}

/// (process, exit code) pairs, as bench.json names the processes.
fn named<const N: usize>(names: [&str; N], codes: Vec<i32>) -> Vec<(String, i32)> {
    names.iter().map(|n| n.to_string()).zip(codes).collect()
}

/// An exit code as a shell reports it: 128 + the signal that ended it.
fn code(st: ExitStatus) -> i32 {
    st.code().unwrap_or_else(|| 128 + st.signal().unwrap_or(0))
}

/// One normal-priority CPU hog per core (0 and 1), each bounded by
/// `timeout` should this process die first; stopped with the handle.
struct Hogs(Vec<Proc>);

impl Hogs {
    fn start(tool: &str, seconds: f64) -> Result<Self, Failure> {
        let s = format!("{}", seconds.ceil() as u64);
        let mut hogs = Vec::new();
        for core in ["0", "1"] {
            let mut cmd = Command::new("timeout");
            cmd.args(["-k", "2", &s, "taskset", "-c", core]);
            match tool {
                "stress-ng" => cmd.args(["stress-ng", "--quiet", "--cpu", "1", "--timeout", &s]),
                _ => cmd.args(["sh", "-c", "while :; do :; done"]),
            };
            let child = cmd
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .map_err(|e| Failure::runtime(format!("cannot start a CPU hog: {e}")))?;
            hogs.push(Proc::new("hog", child));
        }
        Ok(Self(hogs))
    }
}

impl Drop for Hogs {
    /// SIGTERM, which `timeout` passes on to the hog (a SIGKILL would
    /// leave the hog behind it spinning).
    fn drop(&mut self) {
        self.0.iter().for_each(|p| p.signal(libc::SIGTERM));
        for p in &mut self.0 {
            p.wait(Duration::from_secs(5));
        }
    }
}

/// A result file, or None if it is absent or not what it should be.
fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Option<T> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// `dir` exists (made if need be) and a file can be written in it.
fn writable_dir(dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
    let probe = dir.join(format!(".rrr-bench-{}", std::process::id()));
    std::fs::write(&probe, "").map_err(|e| e.to_string())?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// `exe` is on $PATH.
fn on_path(exe: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(exe).is_file()))
}

/// May this user run SCHED_FIFO threads (`chrt -f 1 true`)?
fn fifo_permitted() -> bool {
    launch::run_cli_within("chrt", &["-f", "1", "true"], Duration::from_secs(10))
        .is_ok_and(|o| o.status.success())
}
