//! `rrr-bench-timer`: the plant's clock alone. A 1 kHz loop of
//! absolute-deadline `clock_nanosleep` (the trio's `sleep_until_ns`) with
//! the plant's core, SCHED_FIFO priority and mlockall; records how late
//! each tick wakes. The floor under the trio's tick lateness.

#![forbid(unsafe_code)]

use std::path::PathBuf;

use clap::Parser;
use rrr_bench::cli::{int_in, number_in};
use rrr_bench::results::{TimerBaseline, TimerResult};
use rrr_bench::{check_writable, histogram, record, write_hgrm};
use rrr_common::cli::Exit;
use rrr_common::config::RtConfig;
use rrr_common::rt::{self, now_ns, sleep_until_ns};
use rrr_common::run_report::Percentiles;

const PROGRAM: &str = "rrr-bench-timer";
const TS_NS: u64 = 1_000_000;

/// A bare 1 kHz absolute-deadline clock_nanosleep loop; prints a JSON
/// summary of the tick lateness (ns) and writes its distribution to --out
/// (.hgrm, values in us).
#[derive(Parser)]
#[command(name = PROGRAM, allow_negative_numbers = true)]
struct Cli {
    /// Run length [s].
    #[arg(long, default_value = "10", value_parser = number_in(0.001, 86_400.0))]
    seconds: f64,
    /// Core to pin to, -1 unpinned (the plant uses 0).
    #[arg(long, default_value = "-1", value_parser = int_in::<i32>(-1, 1023))]
    core: i32,
    /// SCHED_FIFO priority, 0 = normal scheduling (the plant uses 80).
    #[arg(long, default_value = "0", value_parser = int_in::<i32>(0, 99))]
    fifo_priority: i32,
    /// The tick lateness distribution (.hgrm, values in us).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn main() {
    let cli: Cli = rrr_bench::cli::parse(PROGRAM);
    let (seconds, core, fifo, out) = (cli.seconds, cli.core, cli.fifo_priority, cli.out);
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
