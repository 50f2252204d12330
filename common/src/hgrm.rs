//! Latency histograms and HdrHistogram's percentile-distribution text
//! (`.hgrm`), shared by the supervisor's recordings and the benchmark
//! baselines, so their numbers compare 1:1.

use std::fmt::Write as _;

use hdrhistogram::Histogram;

/// Highest value a latency histogram holds: 100 s in ns.
pub const HIST_MAX_NS: u64 = 100_000_000_000;
pub const HIST_SIGFIG: u8 = 3;

/// A latency histogram in ns, 1 ns … 100 s, 3 significant digits.
/// Allocates once; recording never allocates.
pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, HIST_MAX_NS, HIST_SIGFIG)
        .expect("constant, valid histogram bounds")
}

/// Record one sample clamped into the histogram's range: a 0 or negative
/// reading counts as 1 ns.
#[inline]
pub fn record(h: &mut Histogram<u64>, ns: i64) {
    let _ = h.record((ns.max(1) as u64).min(HIST_MAX_NS));
}

/// Values in .hgrm files are microseconds (ns / 1000): the plotters'
/// usual unit; 3 decimals keep full ns resolution.
pub const HGRM_SCALE: f64 = 1000.0;
pub const HGRM_UNIT: &str = "us";

/// The classic percentile distribution that HdrHistogram's
/// `outputPercentileDistribution` prints and its plotter reads:
/// "Value Percentile TotalCount 1/(1-Percentile)", 5 ticks per half
/// distance, then the Mean/Max/Buckets footer.
pub fn hgrm_text(h: &Histogram<u64>) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    let mut total = 0u64;
    if !h.is_empty() {
        for v in h.iter_quantiles(5) {
            total += v.count_since_last_iteration();
            let value = v.value_iterated_to() as f64 / HGRM_SCALE;
            let q = v.quantile_iterated_to();
            if q < 1.0 {
                let _ = writeln!(
                    out,
                    "{value:12.3} {q:2.12} {total:10} {:14.2}",
                    1.0 / (1.0 - q)
                );
            } else {
                let _ = writeln!(out, "{value:12.3} {q:2.12} {total:10}");
            }
        }
    }
    let (mean, sd, max) = if h.is_empty() {
        (0.0, 0.0, 0.0)
    } else {
        (h.mean(), h.stdev(), h.max() as f64)
    };
    let sub_buckets = (2 * 10u32.pow(u32::from(h.sigfig()))).next_power_of_two();
    let _ = writeln!(
        out,
        "#[Mean    = {:12.3}, StdDeviation   = {:12.3}]",
        mean / HGRM_SCALE,
        sd / HGRM_SCALE
    );
    let _ = writeln!(
        out,
        "#[Max     = {:12.3}, Total count    = {:12}]",
        max / HGRM_SCALE,
        h.len()
    );
    let _ = writeln!(
        out,
        "#[Buckets = {:12}, SubBuckets     = {:12}]",
        h.buckets(),
        sub_buckets
    );
    out
}
