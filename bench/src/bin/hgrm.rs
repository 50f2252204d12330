//! `rrr-bench-hgrm`: one column of a trio run's `timing.csv` as an .hgrm
//! percentile distribution, recorded exactly as the supervisor records it,
//! so trio and baseline plots share one format.

#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use rrr_bench::{histogram, record, write_hgrm};
use rrr_common::cli::{conclude, Failure};
use rrr_common::csv::Table;
use rrr_common::run_report::Percentiles;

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
    summary_ns: Percentiles,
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

/// Integer column `column` of `csv` (a trio's timing.csv) into the .hgrm
/// `out`, recorded as the supervisor records it; negative values (-1: no
/// command that tick) are skipped. Its percentiles and the skipped count.
fn hgrm_of_column(csv: &Path, column: &str, out: &Path) -> Result<(Percentiles, u64), Failure> {
    let table = Table::read(csv)
        .map_err(|e| Failure::bad_input(format!("--csv {}: {e}", csv.display())))?;
    let values = table.col(column).map_err(|_| {
        Failure::bad_input(format!(
            "--column {column}: not in the header of {}",
            csv.display()
        ))
    })?;
    let mut h = histogram();
    let mut skipped = 0u64;
    for (i, &v) in values.iter().enumerate() {
        if !v.is_finite() || v.fract() != 0.0 {
            return Err(Failure::bad_input(format!(
                "--csv {} row {}: column {column} = {v} is not an integer",
                csv.display(),
                i + 1
            )));
        }
        if v < 0.0 {
            skipped += 1;
        } else {
            record(&mut h, v as i64);
        }
    }
    write_hgrm(out, &h).map_err(|e| Failure::bad_input(format!("--out {}: {e}", out.display())))?;
    Ok((Percentiles::of(&h), skipped))
}
