//! `rrr-bench-report`: bench.json and bench.md from the rounds of
//! scripts/bench-latency.sh: per variant and round the baselines' outputs
//! and the trio's report.json (all typed), the exit codes the script
//! recorded, and the machine it ran on.

#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};

use rrr_bench::results::{side_dir, BenchReport, Machine, Settings, Skipped, Variant, VariantRun};
use rrr_bench::Args;
use rrr_common::cli::Exit;
use rrr_common::run_report::Report;

const PROGRAM: &str = "rrr-bench-report";
const USAGE: &str = "\
rrr-bench-report --out DIR --status FILE --skipped FILE --rounds R --seconds S --trio-seconds S
                 --fifo-permitted true|false --load-hog NAME --plant-priority N
                 --controller-priority N --prefix P --other-processes N
Reads DIR/round-<r>/baseline-<variant>/{pingpong,timer}.json and
DIR/round-<r>/trio-<variant>/report.json for every line of --status (one tab-separated line
per round of a variant: name, wake, placement, load, \"plant controller supervisor\" cores,
round, trio first (true|false), exit codes of ping, pong, timer, plant, controller,
supervisor, ok), writes DIR/bench.json and DIR/bench.md and prints bench.md. --skipped lists
variant<TAB>reason. Exits 1 if a round failed.";

const KNOWN: &[&str] = &[
    "--out",
    "--status",
    "--skipped",
    "--rounds",
    "--seconds",
    "--trio-seconds",
    "--fifo-permitted",
    "--load-hog",
    "--plant-priority",
    "--controller-priority",
    "--prefix",
    "--other-processes",
];

/// The processes whose exit codes a --status line holds, in order.
const PROCESSES: [&str; 6] = ["ping", "pong", "timer", "plant", "controller", "supervisor"];

fn main() {
    let a = Args::parse(PROGRAM, KNOWN, USAGE);
    let out = PathBuf::from(a.required("--out"));
    let status = PathBuf::from(a.required("--status"));
    let skipped = PathBuf::from(a.required("--skipped"));
    for flag in ["--rounds", "--seconds", "--trio-seconds"] {
        a.required(flag);
    }
    let plant_prio = a.i64_in("--plant-priority", 0, 0, 99) as i32;
    let settings = Settings {
        rounds: a.i64_in("--rounds", 1, 1, 1000) as u32,
        seconds: a.f64_in("--seconds", 0.0, 0.0, 86_400.0),
        trio_seconds: a.f64_in("--trio-seconds", 0.0, 0.0, 86_400.0),
        rate_hz: 1000,
        command_deadline_ns: 500_000,
        plant_fifo_priority: plant_prio,
        controller_fifo_priority: a.i64_in("--controller-priority", 0, 0, 99) as i32,
        pingpong_fifo_priority: [plant_prio, if plant_prio > 0 { plant_prio + 1 } else { 0 }],
        load_hog: a.required("--load-hog").into(),
        prefix: a.required("--prefix").into(),
        hgrm_value_unit: rrr_bench::HGRM_UNIT.into(),
        percentiles: "hdrhistogram value_at_quantile, 3 significant digits (the supervisor's)"
            .into(),
        // Filled in by assemble, from the one definition.
        miss_rule: String::new(),
        date: rrr_bench::utc_now(),
        variants: Vec::new(),
    };
    let fifo = a.choice("--fifo-permitted", "false", &["true", "false"]) == "true";
    let others = a.i64_in("--other-processes", 0, 0, i64::MAX) as u64;

    let runs: Vec<VariantRun> = tsv(&status, 14)
        .into_iter()
        .map(|(line, f)| variant_run(&out, &status, line, &f))
        .collect();
    let skipped = tsv(&skipped, 2)
        .into_iter()
        .map(|(_, f)| Skipped {
            variant: f[0].clone(),
            reason: f[1].clone(),
        })
        .collect();
    let doc = BenchReport::assemble(machine(fifo, others), settings, &runs, skipped);
    let md = doc.markdown();
    for (name, text) in [("bench.json", doc.to_json()), ("bench.md", md.clone())] {
        let path = out.join(name);
        if let Err(e) = std::fs::write(&path, text) {
            eprintln!("{PROGRAM}: error: cannot write {}: {e}", path.display());
            std::process::exit(1);
        }
    }
    print!("{md}");
    if !doc.errors.is_empty() {
        std::process::exit(1);
    }
}

/// Non-empty lines of a tab-separated file with `n` fields each, numbered from 1.
fn tsv(path: &Path, n: usize) -> Vec<(usize, Vec<String>)> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| {
        Exit::BadInput.exit(PROGRAM, format!("{}: cannot read: {e}", path.display()))
    });
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            let f: Vec<String> = l.split('\t').map(str::to_string).collect();
            if f.len() != n {
                Exit::BadInput.exit(
                    PROGRAM,
                    format!(
                        "{} line {}: {} tab-separated fields, must be {n}",
                        path.display(),
                        i + 1,
                        f.len()
                    ),
                );
            }
            (i + 1, f)
        })
        .collect()
}

fn variant_run(out: &Path, status: &Path, line: usize, f: &[String]) -> VariantRun {
    let int = |what: &str, s: &str| -> i32 {
        s.parse().unwrap_or_else(|_| {
            Exit::BadInput.exit(
                PROGRAM,
                format!(
                    "{} line {line}: {what} '{s}' is not an integer",
                    status.display()
                ),
            )
        })
    };
    let cores: Vec<i32> = f[4].split_whitespace().map(|c| int("core", c)).collect();
    if cores.len() != 3 {
        Exit::BadInput.exit(
            PROGRAM,
            format!(
                "{} line {line}: cores '{}' must be three integers",
                status.display(),
                f[4]
            ),
        );
    }
    let name = f[0].clone();
    let round = int("round", &f[5]);
    if round < 1 {
        Exit::BadInput.exit(
            PROGRAM,
            format!(
                "{} line {line}: round {round} must be ≥ 1",
                status.display()
            ),
        );
    }
    let round = round as u32;
    let trio_first = match f[6].as_str() {
        "true" => true,
        "false" => false,
        x => Exit::BadInput.exit(
            PROGRAM,
            format!(
                "{} line {line}: trio first '{x}' must be true or false",
                status.display()
            ),
        ),
    };
    let (bdir, tdir) = (
        out.join(side_dir("baseline", &name, round)),
        out.join(side_dir("trio", &name, round)),
    );
    VariantRun {
        variant: Variant {
            name: name.clone(),
            wake: f[1].clone(),
            placement: f[2].clone(),
            load: f[3].clone(),
            plant_core: cores[0],
            controller_core: cores[1],
            supervisor_core: cores[2],
        },
        round,
        trio_first,
        exit_codes: PROCESSES
            .iter()
            .zip(&f[7..13])
            .map(|(p, c)| (p.to_string(), int("exit code", c)))
            .collect(),
        ping: read_json(&bdir.join("pingpong.json")),
        timer: read_json(&bdir.join("timer.json")),
        trio: Report::read(&tdir).ok(),
    }
}

/// A result file, or None if it is absent or not what it should be.
fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Option<T> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

fn proc_text(path: &str) -> Option<String> {
    std::fs::read_to_string(path)
        .ok()
        .map(|s| s.trim().to_string())
}

fn machine(fifo: bool, others: u64) -> Machine {
    let cpuinfo = proc_text("/proc/cpuinfo").unwrap_or_default();
    let cpu_model = cpuinfo
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map_or("unknown".to_string(), |(_, m)| m.trim().to_string());
    let cpus = match cpuinfo
        .lines()
        .filter(|l| l.starts_with("processor"))
        .count()
    {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    let int = |p: &str| proc_text(p).and_then(|s| s.parse().ok()).unwrap_or(-1);
    let load = proc_text("/proc/loadavg")
        .and_then(|s| s.split_whitespace().next().and_then(|x| x.parse().ok()))
        .unwrap_or(-1.0);
    Machine {
        cpu_model,
        cpus,
        kernel: proc_text("/proc/sys/kernel/osrelease").unwrap_or_default(),
        kernel_version: proc_text("/proc/sys/kernel/version").unwrap_or_default(),
        sched_fifo_permitted: fifo,
        sched_rt_runtime_us: int("/proc/sys/kernel/sched_rt_runtime_us"),
        sched_rt_period_us: int("/proc/sys/kernel/sched_rt_period_us"),
        loadavg_1m_at_end: load,
        other_rrr_processes_at_start: others,
    }
}
