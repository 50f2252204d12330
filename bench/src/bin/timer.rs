//! `rrr-bench-timer`: the plant's clock alone. A 1 kHz loop of
//! absolute-deadline `clock_nanosleep` (the trio's `sleep_until_ns`) with
//! the plant's core, SCHED_FIFO priority and mlockall; records how late
//! each tick wakes. The floor under the trio's tick lateness.

#![forbid(unsafe_code)]

use std::path::PathBuf;

use rrr_bench::results::{TimerBaseline, TimerResult};
use rrr_bench::{check_writable, histogram, record, write_hgrm, Args};
use rrr_common::cli::Exit;
use rrr_common::config::RtConfig;
use rrr_common::rt::{self, now_ns, sleep_until_ns};
use rrr_common::run_report::Percentiles;

const PROGRAM: &str = "rrr-bench-timer";
const USAGE: &str = "\
rrr-bench-timer [--seconds S] [--core N] [--fifo-priority N] [--out FILE.hgrm]
A bare 1 kHz absolute-deadline clock_nanosleep loop; prints a JSON summary of the
tick lateness (ns) and writes its distribution to --out (.hgrm, values in us).
  --seconds S        run length (default 10)
  --core N           core to pin to, -1 unpinned (default -1; the plant uses 0)
  --fifo-priority N  SCHED_FIFO priority, 0 = normal scheduling (default 0; the plant uses 80)";
const TS_NS: u64 = 1_000_000;

fn main() {
    let a = Args::parse(
        PROGRAM,
        &["--seconds", "--core", "--fifo-priority", "--out"],
        USAGE,
    );
    let seconds = a.f64_in("--seconds", 10.0, 0.001, 86_400.0);
    let core = a.i64_in("--core", -1, -1, 1023) as i32;
    let fifo = a.i64_in("--fifo-priority", 0, 0, 99) as i32;
    let out = a.get("--out").map(PathBuf::from);
    if let Some(p) = &out {
        check_writable(PROGRAM, "--out", p);
    }
    rt::install_termination_handler();
    let mut lateness = histogram();
    let st = rt::setup(
        PROGRAM,
        &RtConfig {
            core,
            fifo_priority: fifo,
            mlockall: true,
        },
    );
    let samples = (seconds * 1e9 / TS_NS as f64).round().max(1.0) as u64;
    // The plant's start: 20 ticks ahead, on a whole millisecond.
    let t0 = (now_ns() / TS_NS + 20) * TS_NS;
    let mut ran = 0;
    for k in 0..samples {
        let ideal = t0 + k * TS_NS;
        if !sleep_until_ns(ideal) {
            break;
        }
        record(&mut lateness, now_ns() as i64 - ideal as i64);
        ran = k + 1;
    }
    if let Some(p) = &out {
        if let Err(e) = write_hgrm(p, &lateness) {
            Exit::Runtime.exit(PROGRAM, e);
        }
    }
    let j = TimerResult {
        tool: PROGRAM.into(),
        planned_samples: samples,
        measured: TimerBaseline {
            tick_lateness_ns: Percentiles::of(&lateness),
            samples: ran,
            rt: st,
        },
    };
    println!("{}", serde_json::to_string_pretty(&j).unwrap_or_default());
    if ran < samples {
        eprintln!(
            "{PROGRAM}: stopped by {} after {ran} of {samples} ticks",
            rt::termination_signal().unwrap_or("signal")
        );
        std::process::exit(Exit::Runtime.code().into());
    }
}
