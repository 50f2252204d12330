//! The benchmark's results, typed: what the baselines print
//! (`pingpong.json`, `timer.json`) and `bench.json`, which
//! `rrr-bench-latency` assembles from them and the trio's `report.json`,
//! with `bench.md` as the table a person reads.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use rrr_common::rt::RtStatus;
use rrr_common::run_report::{Percentiles, Report};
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

/// The whole of `bench.json`, keyed by variant name.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    pub machine: Machine,
    pub settings: Settings,
    pub variants: BTreeMap<String, VariantResult>,
    pub skipped: Vec<Skipped>,
    /// Rounds in which a process failed or a result file is missing.
    pub errors: Vec<RoundError>,
}

/// One variant: every round, and what they say together.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VariantResult {
    pub rounds: Vec<RoundResult>,
    pub summary: Summary,
}

/// Baseline and trio of one round, run back to back.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RoundResult {
    /// From 1.
    pub round: u32,
    /// Which side ran first: rounds alternate, so that a drift of the
    /// machine favours neither.
    pub trio_first: bool,
    /// The hypervisor's steal over the round, both sides, in percent of
    /// all CPU time (`vmstat`'s `st`); None where /proc/stat was unreadable.
    #[serde(default)]
    pub steal_pct: Option<f64>,
    pub baseline: Baseline,
    /// None: the trio left no report.
    pub trio: Option<TrioResult>,
    pub ratios: Ratios,
}

/// Median and range over the rounds that have the figure.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    pub median: f64,
    pub min: f64,
    pub max: f64,
    pub rounds: u32,
}

impl Spread {
    /// None if no round has the figure. The median of an even count is the
    /// mean of the middle two.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Self> {
        let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Some(Self {
            median,
            min: v[0],
            max: v[n - 1],
            rounds: n as u32,
        })
    }
}

/// The rounds together, and the targets judged on their medians.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub rtt_p50: Option<Spread>,
    pub rtt_p99: Option<Spread>,
    pub tick_lateness_p99: Option<Spread>,
    /// Deadline misses over all rounds, by one rule (see `Settings::miss_rule`).
    pub pingpong_deadline_misses: u64,
    pub pingpong_samples: u64,
    pub trio_deadline_misses: u64,
    pub trio_samples: u64,
    /// The worst tick of any round \[ns\]: how far the machine stalled.
    pub timer_tick_lateness_max_ns: u64,
    pub pingpong_tick_lateness_max_ns: u64,
    pub trio_tick_lateness_max_ns: u64,
    pub targets: Vec<Target>,
}

/// A limit on a median ratio, or on the trio's misses against the ping-pong's.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Target {
    pub figure: String,
    pub limit: f64,
    /// None: no round measured it, so it is not met.
    pub value: Option<f64>,
    pub met: bool,
}

/// The targets of the overhead issue: RTT p50 ≤ 1.15×, RTT p99 ≤ 1.5× raw
/// iceoryx2, tick-lateness p99 ≤ 1.1× the bare timer, and no more deadline
/// misses than the ping-pong.
pub const TARGET_RTT_P50: f64 = 1.15;
pub const TARGET_RTT_P99: f64 = 1.5;
pub const TARGET_TICK_LATENESS_P99: f64 = 1.1;

/// The one deadline rule of the ping-pong and the plant (the plant's gate,
/// `CommandGate::deadline_ns`), in words for bench.json.
pub const MISS_RULE: &str = "a miss: no reply to tick k taken by max(ideal tick, actual publish) + timing.command_deadline, \
     so a late wake-up still gets the whole window, and a reply found only after a stall inside the wait is late \
     (the plant's gate::command_deadline_ns and gate::arrived_late, used by ping and plant alike)";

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
    /// Rounds per variant: baseline and trio back to back in each.
    pub rounds: u32,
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
    /// How ping-pong and trio count a deadline miss: [`MISS_RULE`].
    pub miss_rule: String,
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
    /// Ticks without a reply taken by the deadline (the plant's rule).
    pub deadline_misses: u64,
    /// Replies taken after their deadline (misses too) or to an earlier
    /// tick: the plant's `late_commands`.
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
pub struct RoundError {
    pub variant: String,
    pub round: u32,
    /// Non-zero exit codes by process (ping, pong, timer, plant, controller, supervisor).
    pub exit_codes: BTreeMap<String, i32>,
    /// Result files that were absent or unreadable.
    pub missing: Vec<String>,
}

/// Everything one round of one variant left behind.
#[derive(Clone, Debug, Default)]
pub struct VariantRun {
    pub variant: Variant,
    pub round: u32,
    pub trio_first: bool,
    pub steal_pct: Option<f64>,
    /// (process, exit code) for every process the round ran.
    pub exit_codes: Vec<(String, i32)>,
    pub ping: Option<PingResult>,
    pub timer: Option<TimerResult>,
    pub trio: Option<Report>,
}

/// Where a round's side of a variant writes, relative to the output directory.
pub fn side_dir(side: &str, variant: &str, round: u32) -> String {
    format!("round-{round}/{side}-{variant}")
}

impl TrioResult {
    fn new(r: &Report, dir: &str) -> Self {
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
                report: format!("{dir}/report.json"),
                hgrm: HgrmFiles::in_dir(dir),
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

impl RoundResult {
    fn new(run: &VariantRun) -> Self {
        let v = run.variant.name.as_str();
        let baseline = Baseline {
            pingpong: run.ping.as_ref().map(|p| p.measured.clone()),
            timer: run.timer.as_ref().map(|t| t.measured.clone()),
            files: HgrmFiles::in_dir(&side_dir("baseline", v, run.round)),
        };
        let trio = run
            .trio
            .as_ref()
            .map(|r| TrioResult::new(r, &side_dir("trio", v, run.round)));
        let (pp, tm, t) = (
            baseline.pingpong.as_ref(),
            baseline.timer.as_ref(),
            trio.as_ref(),
        );
        let ratios = Ratios {
            rtt_p50: ratio(t.map(|t| t.rtt_ns.p50), pp.map(|p| p.rtt_ns.p50)),
            rtt_p99: ratio(t.map(|t| t.rtt_ns.p99), pp.map(|p| p.rtt_ns.p99)),
            tick_lateness_p99: ratio(
                t.map(|t| t.tick_lateness_ns.p99),
                tm.map(|t| t.tick_lateness_ns.p99),
            ),
        };
        Self {
            round: run.round,
            trio_first: run.trio_first,
            steal_pct: run.steal_pct,
            baseline,
            trio,
            ratios,
        }
    }
}

impl Summary {
    fn of(rounds: &[RoundResult]) -> Self {
        let spread =
            |f: fn(&Ratios) -> Option<f64>| Spread::of(rounds.iter().filter_map(|r| f(&r.ratios)));
        let pp = || rounds.iter().filter_map(|r| r.baseline.pingpong.as_ref());
        let tm = || rounds.iter().filter_map(|r| r.baseline.timer.as_ref());
        let trio = || rounds.iter().filter_map(|r| r.trio.as_ref());
        let mut s = Self {
            rtt_p50: spread(|r| r.rtt_p50),
            rtt_p99: spread(|r| r.rtt_p99),
            tick_lateness_p99: spread(|r| r.tick_lateness_p99),
            pingpong_deadline_misses: pp().map(|p| p.deadline_misses).sum(),
            pingpong_samples: pp().map(|p| p.samples).sum(),
            trio_deadline_misses: trio().map(|t| t.deadline_misses).sum(),
            trio_samples: trio().map(|t| t.samples).sum(),
            timer_tick_lateness_max_ns: tm().map(|t| t.tick_lateness_ns.max).max().unwrap_or(0),
            pingpong_tick_lateness_max_ns: pp().map(|p| p.tick_lateness_ns.max).max().unwrap_or(0),
            trio_tick_lateness_max_ns: trio().map(|t| t.tick_lateness_ns.max).max().unwrap_or(0),
            targets: Vec::new(),
        };
        let median = |x: &Option<Spread>| x.as_ref().map(|x| x.median);
        for (figure, limit, value) in [
            ("median RTT p50 ratio", TARGET_RTT_P50, median(&s.rtt_p50)),
            ("median RTT p99 ratio", TARGET_RTT_P99, median(&s.rtt_p99)),
            (
                "median tick-lateness p99 ratio",
                TARGET_TICK_LATENESS_P99,
                median(&s.tick_lateness_p99),
            ),
        ] {
            s.targets.push(Target {
                figure: figure.into(),
                limit,
                value,
                met: value.is_some_and(|v| v <= limit),
            });
        }
        // Per sample, so that a trio run longer than the ping-pong's is not
        // held to the shorter run's count.
        let rate = |n: u64, of: u64| (of > 0).then(|| n as f64 / of as f64 * 1e6);
        let (trio_rate, pp_rate) = (
            rate(s.trio_deadline_misses, s.trio_samples),
            rate(s.pingpong_deadline_misses, s.pingpong_samples),
        );
        s.targets.push(Target {
            figure: "trio deadline misses per 10^6 samples, at most the ping-pong's".into(),
            limit: pp_rate.unwrap_or(0.0),
            value: trio_rate,
            met: matches!((trio_rate, pp_rate), (Some(t), Some(p)) if t <= p),
        });
        s
    }
}

impl BenchReport {
    /// bench.json from the machine, the settings (their `variants` are
    /// taken from `runs`) and what each round of each variant left behind.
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
        for run in runs {
            if !settings.variants.iter().any(|v| v.name == run.variant.name) {
                settings.variants.push(run.variant.clone());
            }
            let v = run.variant.name.as_str();
            doc.variants
                .entry(v.into())
                .or_default()
                .rounds
                .push(RoundResult::new(run));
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
                doc.errors.push(RoundError {
                    variant: v.into(),
                    round: run.round,
                    exit_codes,
                    missing,
                });
            }
        }
        for r in doc.variants.values_mut() {
            r.rounds.sort_by_key(|r| r.round);
            r.summary = Summary::of(&r.rounds);
        }
        settings.miss_rule = MISS_RULE.into();
        doc.settings = settings;
        doc
    }

    /// Pretty JSON with a final newline.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }

    /// `bench.md`: per variant each round's baseline → trio, the median and
    /// range, the targets; then where the round trip goes.
    pub fn markdown(&self) -> String {
        let (m, s) = (&self.machine, &self.settings);
        let mut md = String::from("# rrr latency: trio vs raw iceoryx2 and a bare 1 kHz timer\n\n");
        let _ = writeln!(
            md,
            "{}, {} CPUs, kernel {}, SCHED_FIFO {}; {} rounds per variant, each {} s per baseline and {} s trio, \
             run back to back (the side that goes first alternates); plant/ping FIFO {}, controller/pong {}; \
             stress = one normal-priority CPU hog per core ({}); 1-minute load average at the end {:.2}. {}\n",
            m.cpu_model,
            m.cpus,
            m.kernel,
            if m.sched_fifo_permitted { "permitted" } else { "NOT permitted" },
            s.rounds,
            s.seconds,
            s.trio_seconds,
            s.plant_fifo_priority,
            s.controller_fifo_priority,
            s.load_hog,
            m.loadavg_1m_at_end,
            s.date
        );
        let _ = writeln!(
            md,
            "Times in µs, baseline → trio (trio / baseline). RTT: tick publish → reply received at the plant/ping. \
             Tick lateness: wake-up after the absolute deadline (timer baseline → plant). Deadline misses, for \
             ping-pong and trio alike: {}.\n",
            s.miss_rule
        );
        for v in &s.variants {
            let Some(res) = self.variants.get(&v.name) else {
                continue;
            };
            let cores = if v.placement == "same" {
                "same core"
            } else {
                "cross-core"
            };
            let _ = writeln!(md, "## {}, {cores}, {}\n", v.wake, v.load);
            md.push_str("| round | steal | RTT p50 | RTT p99 | RTT max | tick late p99 | tick late max | misses ping-pong / trio |\n");
            md.push_str("|---|---|---|---|---|---|---|---|\n");
            for r in &res.rounds {
                let (pp, tm, t) = (
                    r.baseline.pingpong.as_ref(),
                    r.baseline.timer.as_ref(),
                    r.trio.as_ref(),
                );
                let (pp_rtt, t_rtt) = (pp.map(|p| &p.rtt_ns), t.map(|t| &t.rtt_ns));
                let (tm_late, t_late) = (
                    tm.map(|t| &t.tick_lateness_ns),
                    t.map(|t| &t.tick_lateness_ns),
                );
                let _ = writeln!(
                    md,
                    "| {}{} | {} | {} | {} | {} | {} | {} | {} / {} |",
                    r.round,
                    if r.trio_first { " (trio first)" } else { "" },
                    r.steal_pct.map_or("–".into(), |x| format!("{x:.1} %")),
                    cell(pp_rtt, t_rtt, |p| p.p50, r.ratios.rtt_p50),
                    cell(pp_rtt, t_rtt, |p| p.p99, r.ratios.rtt_p99),
                    cell(pp_rtt, t_rtt, |p| p.max, None),
                    cell(tm_late, t_late, |p| p.p99, r.ratios.tick_lateness_p99),
                    cell(tm_late, t_late, |p| p.max, None),
                    pp.map_or("–".into(), |p| p.deadline_misses.to_string()),
                    t.map_or("–".into(), |t| t.deadline_misses.to_string()),
                );
            }
            let sum = &res.summary;
            let _ = writeln!(
                md,
                "| **median (range)** | | {} | {} | | {} | {} / {} / {} | {} / {} |\n",
                spread(&sum.rtt_p50),
                spread(&sum.rtt_p99),
                spread(&sum.tick_lateness_p99),
                us(Some(sum.timer_tick_lateness_max_ns)),
                us(Some(sum.pingpong_tick_lateness_max_ns)),
                us(Some(sum.trio_tick_lateness_max_ns)),
                sum.pingpong_deadline_misses,
                sum.trio_deadline_misses,
            );
            md.push_str("Worst ticks in the median row: timer / ping / plant. Targets, judged on the medians:\n\n");
            for t in &sum.targets {
                let _ = writeln!(
                    md,
                    "- {}: {} (limit {:.3}) — {}",
                    t.figure,
                    t.value.map_or("–".into(), |v| format!("{v:.3}")),
                    t.limit,
                    if t.met { "met" } else { "**not met**" }
                );
            }
            md.push('\n');
        }
        md.push_str(
            "Where the trio's round trip goes (µs, p50 / p99, per round): plant→controller, controller compute, \
             controller→plant; baseline ping→pong, pong→ping.\n\n",
        );
        md.push_str(
            "| variant | round | trio p→c | trio compute | trio c→p | base ping→pong | base pong→ping |\n",
        );
        md.push_str("|---|---|---|---|---|---|---|\n");
        for v in &s.variants {
            for r in self.variants.get(&v.name).map_or(&[][..], |x| &x.rounds) {
                let (pp, t) = (r.baseline.pingpong.as_ref(), r.trio.as_ref());
                let pq = |p: Option<&Percentiles>| {
                    format!("{} / {}", us(p.map(|p| p.p50)), us(p.map(|p| p.p99)))
                };
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {} | {} |",
                    v.name,
                    r.round,
                    pq(t.map(|t| &t.plant_to_controller_ns)),
                    pq(t.map(|t| &t.controller_compute_ns)),
                    pq(t.map(|t| &t.controller_to_plant_ns)),
                    pq(pp.map(|p| &p.ping_to_pong_ns)),
                    pq(pp.map(|p| &p.pong_to_ping_ns)),
                );
            }
        }
        for s in &self.skipped {
            let _ = writeln!(md, "\nSkipped {}: {}.", s.variant, s.reason);
        }
        for e in &self.errors {
            let _ = writeln!(
                md,
                "\n**{} round {} failed**: exit codes {:?}, missing {:?} (see the logs in {}/, {}/).",
                e.variant,
                e.round,
                e.exit_codes,
                e.missing,
                side_dir("baseline", &e.variant, e.round),
                side_dir("trio", &e.variant, e.round)
            );
        }
        md
    }
}

/// "median× (min–max)", or "–".
fn spread(s: &Option<Spread>) -> String {
    s.as_ref().map_or("–".into(), |s| {
        format!("{:.2}× ({:.2}–{:.2})", s.median, s.min, s.max)
    })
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

    fn round(name: &str, round: u32, trio_rtt_p50: u64, trio_misses: u64) -> VariantRun {
        let mut trio = Report::default();
        trio.timing.rtt_ns = pct(trio_rtt_p50, 60_000);
        trio.timing.tick_lateness_ns = pct(5_000, 20_000);
        trio.timing.deadline_misses = trio_misses;
        trio.run.samples = 1000;
        VariantRun {
            variant: variant(name),
            round,
            trio_first: round.is_multiple_of(2),
            steal_pct: Some(1.5),
            exit_codes: vec![("ping".into(), 0), ("plant".into(), 0)],
            ping: Some(PingResult {
                measured: PingBaseline {
                    rtt_ns: pct(10_000, 40_000),
                    samples: 1000,
                    deadline_misses: 1,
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
        }
    }

    #[test]
    fn rounds_give_ratios_medians_targets_and_errors() {
        let mut broken = round("b", 1, 30_000, 0);
        broken.exit_codes.push(("supervisor".into(), 1));
        broken.trio = None;
        let doc = BenchReport::assemble(
            Machine::default(),
            Settings::default(),
            &[
                round("a", 2, 11_000, 0),
                round("a", 1, 30_000, 1),
                round("a", 3, 12_000, 0),
                broken,
            ],
            vec![],
        );
        assert_eq!(doc.settings.variants.len(), 2);
        assert_eq!(doc.settings.miss_rule, MISS_RULE);
        let a = &doc.variants["a"];
        assert_eq!(
            a.rounds.iter().map(|r| r.round).collect::<Vec<_>>(),
            [1, 2, 3]
        );
        assert_eq!(
            a.rounds[0].ratios,
            Ratios {
                rtt_p50: Some(3.0),
                rtt_p99: Some(1.5),
                tick_lateness_p99: Some(2.0)
            }
        );
        // One bad round moves the median little: 1.1, 1.2, 3.0.
        assert_eq!(
            a.summary.rtt_p50,
            Some(Spread {
                median: 1.2,
                min: 1.1,
                max: 3.0,
                rounds: 3
            })
        );
        let met: Vec<bool> = a.summary.targets.iter().map(|t| t.met).collect();
        assert_eq!(met, [false, true, false, true], "{:?}", a.summary.targets);
        assert_eq!(
            (
                a.summary.trio_deadline_misses,
                a.summary.pingpong_deadline_misses
            ),
            (1, 3)
        );
        assert_eq!(doc.variants["b"].rounds[0].ratios.rtt_p50, None);
        assert_eq!(doc.errors.len(), 1);
        assert_eq!(
            (doc.errors[0].variant.as_str(), doc.errors[0].round),
            ("b", 1)
        );
        assert_eq!(
            doc.errors[0].exit_codes,
            BTreeMap::from([("supervisor".into(), 1)])
        );
        assert_eq!(doc.errors[0].missing, vec!["report.json".to_string()]);
        assert_eq!(
            a.rounds[1].trio.as_ref().unwrap().files.report,
            "round-2/trio-a/report.json"
        );

        let back: BenchReport = serde_json::from_str(&doc.to_json()).unwrap();
        assert_eq!(back, doc);
        let md = doc.markdown();
        assert!(md.contains("| 1 | 1.5 % | 10.0 → 30.0 (3.00×) |"), "{md}");
        assert!(
            md.contains("| 2 (trio first) | 1.5 % | 10.0 → 11.0 (1.10×) |"),
            "{md}"
        );
        assert!(
            md.contains("| **median (range)** | | 1.20× (1.10–3.00) |"),
            "{md}"
        );
        assert!(md.contains("**b round 1 failed**"), "{md}");
    }

    #[test]
    fn spreads_take_the_middle_of_an_even_count() {
        assert_eq!(Spread::of([]), None);
        let s = Spread::of([4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!((s.median, s.min, s.max, s.rounds), (2.5, 1.0, 4.0, 4));
    }

    #[test]
    fn microseconds_switch_to_milliseconds_from_10_ms() {
        assert_eq!(us(Some(14_700)), "14.7");
        assert_eq!(us(Some(20_545_500)), "21 ms");
        assert_eq!(us(None), "–");
    }
}
