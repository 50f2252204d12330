//! `rrr-bench-hgrm`: one column of a trio run's `timing.csv` as an .hgrm
//! percentile distribution, recorded exactly as the supervisor records it,
//! so trio and baseline plots share one format.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rrr_bench::hgrm_of_column;
use rrr_common::cli::conclude;

const PROGRAM: &str = "rrr-bench-hgrm";

/// Reads integer column NAME (e.g. tick_lateness_ns, rtt_ns) of a CSV with
/// a header line, writes its distribution as .hgrm (values in us) and
/// prints a JSON summary (ns). Negative values (-1: no command that tick)
/// are skipped and counted.
#[derive(Parser)]
#[command(name = PROGRAM)]
struct Cli {
    /// A CSV with a header line (a trio's timing.csv).
    #[arg(long)]
    csv: PathBuf,
    /// The integer column to record.
    #[arg(long)]
    column: String,
    /// The .hgrm to write.
    #[arg(long)]
    out: PathBuf,
}

#[derive(serde::Serialize)]
struct Summary<'a> {
    tool: &'a str,
    column: &'a str,
    skipped_negative: u64,
    summary_ns: rrr_common::run_report::Percentiles,
}

fn main() -> ExitCode {
    let cli: Cli = rrr_bench::cli::parse(PROGRAM);
    conclude(
        PROGRAM,
        hgrm_of_column(&cli.csv, &cli.column, &cli.out).map(|(summary_ns, skipped_negative)| {
            let s = Summary {
                tool: PROGRAM,
                column: &cli.column,
                skipped_negative,
                summary_ns,
            };
            println!("{}", serde_json::to_string(&s).unwrap_or_default());
        }),
    )
}
