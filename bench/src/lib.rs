//! Shared pieces of the latency baselines: the command lines (`cli`), the
//! benchmark's plan (`latency`), the latency histogram (the supervisor's
//! bounds and percentiles, so baseline and trio numbers compare 1:1), the
//! classic HdrHistogram percentile-distribution (.hgrm) writer, and the
//! typed results (`results`).

#![forbid(unsafe_code)]

pub mod cli;
pub mod latency;
pub mod lockstep;
pub mod results;

use std::path::Path;

use hdrhistogram::Histogram;
use rrr_common::cli::Exit;

pub use rrr_common::hgrm::{
    hgrm_text, histogram, record, HGRM_SCALE, HGRM_UNIT, HIST_MAX_NS, HIST_SIGFIG,
};

pub fn write_hgrm(path: &Path, h: &Histogram<u64>) -> Result<(), String> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    std::fs::write(path, hgrm_text(h)).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Check up front that `--out` can be written, so a bad path fails before
/// a long run rather than after it.
pub fn check_writable(program: &str, flag: &str, path: &Path) {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if let Err(e) = std::fs::create_dir_all(dir) {
        Exit::BadInput.exit(
            program,
            format!("{flag} {}: cannot create directory: {e}", path.display()),
        );
    }
    if let Err(e) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
    {
        Exit::BadInput.exit(
            program,
            format!("{flag} {}: cannot write: {e}", path.display()),
        );
    }
}

/// Now as `YYYY-MM-DDTHH:MM:SS+0000` (UTC), for the reports' `date`.
pub fn utc_now() -> String {
    utc_stamp(std::time::SystemTime::now())
}

/// `t` as `YYYY-MM-DDTHH:MM:SS+0000` (UTC).
fn utc_stamp(t: std::time::SystemTime) -> String {
    let s = rrr_common::clock::utc_rfc3339(t);
    format!("{}+0000", &s[..19])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hgrm_has_header_rows_and_footer() {
        let mut h = histogram();
        for v in 1..=1000 {
            record(&mut h, v * 1000);
        }
        let t = hgrm_text(&h);
        let mut lines = t.lines();
        assert!(lines
            .next()
            .unwrap()
            .contains("Value     Percentile TotalCount 1/(1-Percentile)"));
        assert_eq!(lines.next(), Some(""));
        let rows: Vec<&str> = t
            .lines()
            .filter(|l| l.starts_with(' ') && !l.trim().is_empty())
            .skip(1)
            .collect();
        let last: Vec<&str> = rows.last().unwrap().split_whitespace().collect();
        assert_eq!(last[1], "1.000000000000");
        assert_eq!(last[2], "1000");
        assert!(
            (last[0].parse::<f64>().unwrap() - 1000.0).abs() < 1.0,
            "max is 1000 us"
        );
        assert!(t.contains("#[Max     ="));
        assert!(t.contains("Total count    =         1000]"));
    }

    #[test]
    fn utc_stamps_are_civil_dates() {
        let at = |s: u64| utc_stamp(std::time::UNIX_EPOCH + std::time::Duration::from_secs(s));
        assert_eq!(at(0), "1970-01-01T00:00:00+0000");
        assert_eq!(at(1_709_164_800 + 3_723), "2024-02-29T01:02:03+0000");
        assert_eq!(at(951_868_799), "2000-02-29T23:59:59+0000");
    }
}
