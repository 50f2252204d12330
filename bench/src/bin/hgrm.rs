//! `rrr-bench-hgrm`: one column of a trio run's `timing.csv` as an .hgrm
//! percentile distribution, recorded exactly as the supervisor records it,
//! so trio and baseline plots share one format.

#![forbid(unsafe_code)]

use std::path::PathBuf;

use rrr_bench::{histogram, record, write_hgrm, Args};
use rrr_common::cli::Exit;
use rrr_common::csv::Table;
use rrr_common::run_report::Percentiles;

const PROGRAM: &str = "rrr-bench-hgrm";
const USAGE: &str = "\
rrr-bench-hgrm --csv timing.csv --column NAME --out FILE.hgrm
Reads integer column NAME (e.g. tick_lateness_ns, rtt_ns) of a CSV with a header line,
writes its distribution as .hgrm (values in us) and prints a JSON summary (ns).
Negative values (-1: no command that tick) are skipped and counted.";

fn main() {
    let a = Args::parse(PROGRAM, &["--csv", "--column", "--out"], USAGE);
    let csv = PathBuf::from(a.required("--csv"));
    let column = a.required("--column").to_string();
    let out = PathBuf::from(a.required("--out"));
    let table = Table::read(&csv)
        .unwrap_or_else(|e| Exit::BadInput.exit(PROGRAM, format!("--csv {}: {e}", csv.display())));
    let values = table.col(&column).unwrap_or_else(|_| {
        Exit::BadInput.exit(
            PROGRAM,
            format!("--column {column}: not in the header of {}", csv.display()),
        )
    });
    let mut h = histogram();
    let mut skipped = 0u64;
    for (i, &v) in values.iter().enumerate() {
        if !v.is_finite() || v.fract() != 0.0 {
            Exit::BadInput.exit(
                PROGRAM,
                format!(
                    "--csv {} row {}: column {column} = {v} is not an integer",
                    csv.display(),
                    i + 1
                ),
            )
        }
        if v < 0.0 {
            skipped += 1;
        } else {
            record(&mut h, v as i64);
        }
    }
    if let Err(e) = write_hgrm(&out, &h) {
        Exit::BadInput.exit(PROGRAM, format!("--out {}: {e}", out.display()));
    }
    let j = serde_json::json!({ "tool": PROGRAM, "column": column, "skipped_negative": skipped, "summary_ns": Percentiles::of(&h) });
    println!("{}", serde_json::to_string(&j).unwrap_or_default());
}
