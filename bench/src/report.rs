//! The benchmark's results, typed: what the baselines print
//! (`pingpong.json`, `timer.json`) and `bench.json`, which
//! `rrr-bench-report` assembles from them and the trio's `report.json`,
//! with `bench.md` as the table a person reads.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use rrr_common::report::{Percentiles, Report};
use rrr_common::rt::RtStatus;
use serde::{Deserialize, Serialize};

/// `rrr-bench-pingpong --role ping`'s output.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PingResult {
    pub tool: String,
    pub role: String,
    pub wake: String,
    pub prefix: String,
    pub planned_samples: u64,
    pub deadline_ns: u64,
    /// What bench.json keeps of it.
    #[serde(flatten)]
    pub measured: PingBaseline,
    pub pong_core: i32,
    pub pong_fifo_priority: i32,
}

/// `rrr-bench-pingpong --role pong`'s output.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PongResult {
    pub tool: String,
    pub role: String,
    pub wake: String,
    pub answered: u64,
    pub stale: u64,
    pub finished: bool,
    pub loop_allocations: u64,
    pub rt: RtStatus,
}

/// `rrr-bench-timer`'s output.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TimerResult {
    pub tool: String,
    pub planned_samples: u64,
    /// What bench.json keeps of it.
    #[serde(flatten)]
    pub measured: TimerBaseline,
}

/// The whole of `bench.json`; maps are keyed by variant name.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    pub machine: Machine,
    pub settings: Settings,
    pub baseline: BTreeMap<String, Baseline>,
    /// None: the trio left no report.
    pub trio: BTreeMap<String, Option<TrioResult>>,
    pub ratios: BTreeMap<String, Ratios>,
    pub skipped: Vec<Skipped>,
    pub errors: BTreeMap<String, VariantError>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Machine {
    pub cpu_model: String,
    pub cpus: usize,
    pub kernel: String,
    pub kernel_version: String,
    pub sched_fifo_permitted: bool,
    pub sched_rt_runtime_us: i64,
    pub sched_rt_period_us: i64,
    /// Other work on the machine shows here: an "idle" run is only as idle as this.
    pub loadavg_1m_at_end: f64,
    pub other_rrr_processes_at_start: u64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Length of each baseline run \[s\].
    pub seconds: f64,
    /// Length of the trio run \[s\]: never shorter than the reference motion.
    pub trio_seconds: f64,
    pub rate_hz: u32,
    pub command_deadline_ns: u64,
    pub plant_fifo_priority: i32,
    pub controller_fifo_priority: i32,
    /// Ping, pong.
    pub pingpong_fifo_priority: [i32; 2],
    pub load_hog: String,
    pub prefix: String,
    pub hgrm_value_unit: String,
    pub percentiles: String,
    pub date: String,
    pub variants: Vec<Variant>,
}

/// One measured combination of wake mode, core placement and load.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Variant {
    pub name: String,
    pub wake: String,
    pub placement: String,
    pub load: String,
    pub plant_core: i32,
    pub controller_core: i32,
    pub supervisor_core: i32,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Baseline {
    pub pingpong: Option<PingBaseline>,
    pub timer: Option<TimerBaseline>,
    pub files: HgrmFiles,
}

/// The part of [`PingResult`] the comparison uses.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PingBaseline {
    pub rtt_ns: Percentiles,
    pub tick_lateness_ns: Percentiles,
    pub ping_to_pong_ns: Percentiles,
    pub pong_to_ping_ns: Percentiles,
    pub samples: u64,
    pub answered: u64,
    pub deadline_misses: u64,
    pub late_replies: u64,
    pub loop_allocations: u64,
    pub rt: RtStatus,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TimerBaseline {
    pub tick_lateness_ns: Percentiles,
    pub samples: u64,
    pub rt: RtStatus,
}

/// The latency distributions a side of a variant wrote into its directory.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HgrmFiles {
    pub rtt_hgrm: String,
    pub tick_lateness_hgrm: String,
}

impl HgrmFiles {
    fn in_dir(dir: &str) -> Self {
        Self {
            rtt_hgrm: format!("{dir}/rtt.hgrm"),
            tick_lateness_hgrm: format!("{dir}/tick_lateness.hgrm"),
        }
    }
}

/// The trio's side of one variant, from its `report.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrioResult {
    pub tick_lateness_ns: Percentiles,
    pub rtt_ns: Percentiles,
    pub controller_compute_ns: Percentiles,
    pub plant_to_controller_ns: Percentiles,
    pub controller_to_plant_ns: Percentiles,
    pub deadline_misses: u64,
    pub late_commands: u64,
    pub samples: u64,
    pub planned_samples: u64,
    pub loop_allocations: LoopAllocations,
    pub files: TrioFiles,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopAllocations {
    pub plant: u64,
    pub controller: u64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrioFiles {
    pub report: String,
    #[serde(flatten)]
    pub hgrm: HgrmFiles,
}

/// Trio / baseline; None where a side is missing.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Ratios {
    pub rtt_p50: Option<f64>,
    pub rtt_p99: Option<f64>,
    pub tick_lateness_p99: Option<f64>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Skipped {
    pub variant: String,
    pub reason: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VariantError {
    /// Non-zero exit codes by process (ping, pong, timer, plant, controller, supervisor).
    pub exit_codes: BTreeMap<String, i32>,
    /// Result files that were absent or unreadable.
    pub missing: Vec<String>,
}

/// Everything one variant left behind.
#[derive(Clone, Debug, Default)]
pub struct VariantRun {
    pub variant: Variant,
    /// (process, exit code) for every process the variant ran.
    pub exit_codes: Vec<(String, i32)>,
    pub ping: Option<PingResult>,
    pub timer: Option<TimerResult>,
    pub trio: Option<Report>,
}

impl TrioResult {
    fn new(r: &Report, v: &str) -> Self {
        let t = &r.timing;
        Self {
            tick_lateness_ns: t.tick_lateness_ns.clone(),
            rtt_ns: t.rtt_ns.clone(),
            controller_compute_ns: t.controller_compute_ns.clone(),
            plant_to_controller_ns: t.plant_to_controller_ns.clone(),
            controller_to_plant_ns: t.controller_to_plant_ns.clone(),
            deadline_misses: t.deadline_misses,
            late_commands: t.late_commands,
            samples: r.run.samples,
            planned_samples: r.run.planned_samples,
            loop_allocations: LoopAllocations {
                plant: r.processes.plant.loop_allocations,
                controller: r.processes.controller.loop_allocations,
            },
            files: TrioFiles {
                report: format!("trio-{v}/report.json"),
                hgrm: HgrmFiles::in_dir(&format!("trio-{v}")),
            },
        }
    }
}

/// a / b to 3 decimals; None without both sides or with b = 0.
fn ratio(a: Option<u64>, b: Option<u64>) -> Option<f64> {
    match (a, b) {
        (Some(a), Some(b)) if b > 0 => Some((a as f64 / b as f64 * 1000.0).round() / 1000.0),
        _ => None,
    }
}

impl BenchReport {
    /// bench.json from the machine, the settings (their `variants` are
    /// taken from `runs`) and what each variant left behind.
    pub fn assemble(
        machine: Machine,
        mut settings: Settings,
        runs: &[VariantRun],
        skipped: Vec<Skipped>,
    ) -> Self {
        let mut doc = BenchReport {
            machine,
            skipped,
            ..Default::default()
        };
        settings.variants = runs.iter().map(|r| r.variant.clone()).collect();
        doc.settings = settings;
        for run in runs {
            let v = run.variant.name.as_str();
            let base = Baseline {
                pingpong: run.ping.as_ref().map(|p| p.measured.clone()),
                timer: run.timer.as_ref().map(|t| t.measured.clone()),
                files: HgrmFiles::in_dir(&format!("baseline-{v}")),
            };
            let trio = run.trio.as_ref().map(|r| TrioResult::new(r, v));
            let (pp, tm) = (base.pingpong.as_ref(), base.timer.as_ref());
            doc.ratios.insert(
                v.into(),
                Ratios {
                    rtt_p50: ratio(
                        trio.as_ref().map(|t| t.rtt_ns.p50),
                        pp.map(|p| p.rtt_ns.p50),
                    ),
                    rtt_p99: ratio(
                        trio.as_ref().map(|t| t.rtt_ns.p99),
                        pp.map(|p| p.rtt_ns.p99),
                    ),
                    tick_lateness_p99: ratio(
                        trio.as_ref().map(|t| t.tick_lateness_ns.p99),
                        tm.map(|t| t.tick_lateness_ns.p99),
                    ),
                },
            );
            doc.baseline.insert(v.into(), base);
            doc.trio.insert(v.into(), trio);
            let exit_codes: BTreeMap<String, i32> = run
                .exit_codes
                .iter()
                .filter(|(_, c)| *c != 0)
                .cloned()
                .collect();
            let missing: Vec<String> = [
                ("pingpong.json", run.ping.is_none()),
                ("timer.json", run.timer.is_none()),
                ("report.json", run.trio.is_none()),
            ]
            .into_iter()
            .filter(|(_, m)| *m)
            .map(|(n, _)| n.to_string())
            .collect();
            if !exit_codes.is_empty() || !missing.is_empty() {
                doc.errors.insert(
                    v.into(),
                    VariantError {
                        exit_codes,
                        missing,
                    },
                );
            }
        }
        doc
    }

    /// Pretty JSON with a final newline.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }

    /// `bench.md`: baseline → trio per variant, then where the round trip goes.
    pub fn markdown(&self) -> String {
        let (m, s) = (&self.machine, &self.settings);
        let mut md = String::from("# rrr latency: trio vs raw iceoryx2 and a bare 1 kHz timer\n\n");
        let _ = writeln!(
            md,
            "{}, {} CPUs, kernel {}, SCHED_FIFO {}; {} s per baseline, {} s trio; plant/ping FIFO {}, controller/pong {}; \
             stress = one normal-priority CPU hog per core ({}). {}\n",
            m.cpu_model,
            m.cpus,
            m.kernel,
            if m.sched_fifo_permitted { "permitted" } else { "NOT permitted" },
            s.seconds,
            s.trio_seconds,
            s.plant_fifo_priority,
            s.controller_fifo_priority,
            s.load_hog,
            s.date
        );
        md.push_str(
            "Times in µs, baseline → trio (trio / baseline). RTT: tick publish → reply received at the plant/ping. \
             Tick lateness: wake-up after the absolute deadline (timer baseline → plant).\n\n",
        );
        md.push_str("| variant (wake, cores, load) | RTT p50 | RTT p99 | RTT max | tick late p99 | tick late max | misses base / trio |\n");
        md.push_str("|---|---|---|---|---|---|---|\n");
        for v in &s.variants {
            let (b, t, r) = self.sides(&v.name);
            let pp = b.and_then(|b| b.pingpong.as_ref());
            let tm = b.and_then(|b| b.timer.as_ref());
            let (pp_rtt, t_rtt) = (pp.map(|p| &p.rtt_ns), t.map(|t| &t.rtt_ns));
            let (tm_late, t_late) = (
                tm.map(|t| &t.tick_lateness_ns),
                t.map(|t| &t.tick_lateness_ns),
            );
            let cores = if v.placement == "same" {
                "same core"
            } else {
                "cross-core"
            };
            let _ = writeln!(
                md,
                "| {}, {cores}, {} | {} | {} | {} | {} | {} | {} / {} |",
                v.wake,
                v.load,
                cell(pp_rtt, t_rtt, |p| p.p50, r.and_then(|r| r.rtt_p50)),
                cell(pp_rtt, t_rtt, |p| p.p99, r.and_then(|r| r.rtt_p99)),
                cell(pp_rtt, t_rtt, |p| p.max, None),
                cell(
                    tm_late,
                    t_late,
                    |p| p.p99,
                    r.and_then(|r| r.tick_lateness_p99)
                ),
                cell(tm_late, t_late, |p| p.max, None),
                pp.map_or("–".into(), |p| p.deadline_misses.to_string()),
                t.map_or("–".into(), |t| t.deadline_misses.to_string()),
            );
        }
        md.push_str(
            "\nWhere the trio's round trip goes (µs, p50 / p99): plant→controller, controller compute, controller→plant; \
             baseline ping→pong, pong→ping.\n\n",
        );
        md.push_str(
            "| variant | trio p→c | trio compute | trio c→p | base ping→pong | base pong→ping |\n",
        );
        md.push_str("|---|---|---|---|---|---|\n");
        for v in &s.variants {
            let (b, t, _) = self.sides(&v.name);
            let pp = b.and_then(|b| b.pingpong.as_ref());
            let pq = |p: Option<&Percentiles>| {
                format!("{} / {}", us(p.map(|p| p.p50)), us(p.map(|p| p.p99)))
            };
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} |",
                v.name,
                pq(t.map(|t| &t.plant_to_controller_ns)),
                pq(t.map(|t| &t.controller_compute_ns)),
                pq(t.map(|t| &t.controller_to_plant_ns)),
                pq(pp.map(|p| &p.ping_to_pong_ns)),
                pq(pp.map(|p| &p.pong_to_ping_ns)),
            );
        }
        for s in &self.skipped {
            let _ = writeln!(md, "\nSkipped {}: {}.", s.variant, s.reason);
        }
        for (v, e) in &self.errors {
            let _ = writeln!(
                md,
                "\n**{v} failed**: exit codes {:?}, missing {:?} (see the logs in baseline-{v}/, trio-{v}/).",
                e.exit_codes, e.missing
            );
        }
        md
    }

    fn sides(&self, v: &str) -> (Option<&Baseline>, Option<&TrioResult>, Option<&Ratios>) {
        (
            self.baseline.get(v),
            self.trio.get(v).and_then(Option::as_ref),
            self.ratios.get(v),
        )
    }
}

/// ns as µs with one decimal, or whole ms from 10 ms on; "–" if missing.
fn us(ns: Option<u64>) -> String {
    match ns {
        None => "–".into(),
        Some(x) if x < 10_000_000 => format!("{:.1}", x as f64 / 1000.0),
        Some(x) => format!("{:.0} ms", x as f64 / 1e6),
    }
}

/// "baseline → trio (ratio×)".
fn cell(
    base: Option<&Percentiles>,
    trio: Option<&Percentiles>,
    q: fn(&Percentiles) -> u64,
    ratio: Option<f64>,
) -> String {
    let mut s = format!("{} → {}", us(base.map(q)), us(trio.map(q)));
    if let Some(r) = ratio {
        let _ = write!(s, " ({r:.2}×)");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pct(p50: u64, p99: u64) -> Percentiles {
        Percentiles {
            count: 10,
            p50,
            p99,
            p999: p99,
            max: p99,
            mean: p50 as f64,
        }
    }

    fn variant(name: &str) -> Variant {
        Variant {
            name: name.into(),
            wake: "waitset".into(),
            placement: "same".into(),
            load: "idle".into(),
            ..Default::default()
        }
    }

    #[test]
    fn ratios_and_errors_follow_what_each_variant_left() {
        let mut trio = Report::default();
        trio.timing.rtt_ns = pct(30_000, 60_000);
        trio.timing.tick_lateness_ns = pct(5_000, 20_000);
        let whole = VariantRun {
            variant: variant("a"),
            exit_codes: vec![("ping".into(), 0), ("plant".into(), 0)],
            ping: Some(PingResult {
                measured: PingBaseline {
                    rtt_ns: pct(10_000, 40_000),
                    ..Default::default()
                },
                ..Default::default()
            }),
            timer: Some(TimerResult {
                measured: TimerBaseline {
                    tick_lateness_ns: pct(4_000, 10_000),
                    ..Default::default()
                },
                ..Default::default()
            }),
            trio: Some(trio),
        };
        let broken = VariantRun {
            variant: variant("b"),
            exit_codes: vec![("ping".into(), 0), ("supervisor".into(), 1)],
            ping: whole.ping.clone(),
            timer: whole.timer.clone(),
            trio: None,
        };
        let doc = BenchReport::assemble(
            Machine::default(),
            Settings::default(),
            &[whole, broken],
            vec![],
        );
        assert_eq!(doc.settings.variants.len(), 2);
        assert_eq!(
            doc.ratios["a"],
            Ratios {
                rtt_p50: Some(3.0),
                rtt_p99: Some(1.5),
                tick_lateness_p99: Some(2.0)
            }
        );
        assert_eq!(doc.ratios["b"], Ratios::default());
        assert!(!doc.errors.contains_key("a"));
        assert_eq!(
            doc.errors["b"].exit_codes,
            BTreeMap::from([("supervisor".into(), 1)])
        );
        assert_eq!(doc.errors["b"].missing, vec!["report.json".to_string()]);
        assert_eq!(doc.trio["b"], None);
        assert_eq!(
            doc.trio["a"].as_ref().unwrap().files.report,
            "trio-a/report.json"
        );

        let back: BenchReport = serde_json::from_str(&doc.to_json()).unwrap();
        assert_eq!(back, doc);
        let md = doc.markdown();
        assert!(
            md.contains("| waitset, same core, idle | 10.0 → 30.0 (3.00×) |"),
            "{md}"
        );
        assert!(md.contains("**b failed**"), "{md}");
    }

    #[test]
    fn microseconds_switch_to_milliseconds_from_10_ms() {
        assert_eq!(us(Some(14_700)), "14.7");
        assert_eq!(us(Some(20_545_500)), "21 ms");
        assert_eq!(us(None), "–");
    }
}
