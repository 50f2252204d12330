//! The supervisor's pure part: it ingests both telemetry streams and turns
//! them into timing statistics, S^rs and tracking figures, the report and
//! the recordings. No IO here, so it is testable in-process.

#![forbid(unsafe_code)]

pub mod foxglove;
pub mod live;
pub mod mcap_file;
pub mod outputs;
pub mod process;
pub mod recorder;
pub mod topics;
#[cfg(feature = "live-viewer")]
pub mod viewer;

use hdrhistogram::Histogram;
use rrr_common::config::{ClockMode, SafetyConfig};
use rrr_common::msg::*;
use rrr_common::run_report::{
    FaultsReport, JointSliding, ObserverReport, Percentiles, ProcessReport, Processes, Report,
    RunInfo, SafeStop, SlidingReport, StopEscalation, StopReached, TimingReport, TrackingReport,
};
use rrr_common::trajectory_csv::TrajectoryRow;
use rrr_common::{hgrm, Config};

use crate::foxglove::LogLevel;

/// A latency histogram in nanoseconds (`rrr_common::hgrm::histogram`).
pub struct Latency(pub Histogram<u64>);

impl Default for Latency {
    fn default() -> Self {
        Self(hgrm::histogram())
    }
}

impl Latency {
    pub fn record(&mut self, ns: i64) {
        hgrm::record(&mut self.0, ns);
    }
    pub fn percentiles(&self) -> Percentiles {
        Percentiles::of(&self.0)
    }
}

#[derive(Default)]
pub struct Timing {
    pub tick_lateness: Latency,
    pub period: Latency,
    pub rtt: Latency,
    pub compute: Latency,
    pub plant_to_controller: Latency,
    pub controller_to_plant: Latency,
    pub wake_latency: Latency,
}

impl Timing {
    /// The histograms of [`rrr_common::run_report::LATENCIES`], by name.
    pub fn latencies(&self) -> [(&'static str, &Latency); 5] {
        let h = [
            &self.tick_lateness,
            &self.rtt,
            &self.compute,
            &self.plant_to_controller,
            &self.controller_to_plant,
        ];
        core::array::from_fn(|i| (rrr_common::run_report::LATENCIES[i], h[i]))
    }
}

/// What the monitor hands to the recorder, in the order it settles.
// Records travel by value in batches: boxing the larger variant would
// allocate once per sample.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum Record {
    /// Sample k as the plant reported it, joined with the controller's
    /// telemetry of the same k (`None`: lost or never sent).
    Row {
        plant: PlantTelemetry,
        ctrl: Option<ControllerTelemetry>,
    },
    /// A controller message, as it arrived (the MCAP's controller channel).
    Controller(ControllerTelemetry),
    /// A fault or the safe stop at sample k (the MCAP's `foxglove.Log`).
    Log {
        k: u64,
        level: foxglove::LogLevel,
        message: String,
    },
}

/// Plant samples wait at most this many samples for their controller
/// message: a silent controller cannot hold the record back further.
const JOIN_LAG: usize = 1000;
/// The controller messages kept for joining (> JOIN_LAG).
const JOIN_RING: usize = 2048;

/// Per joint, over every controller message from the first inside S^rs.
#[derive(Clone, Default)]
struct SlidingStats {
    after: u64,
    inside: u64,
    stats: JointSliding,
}

/// Ingests telemetry of one run. Its memory does not grow with the run:
/// statistics are running extrema, sums and histograms, and samples stay
/// only until both streams of their k arrived (see [`Record`]).
pub struct Monitor {
    /// The experiment config, as run (written beside the recordings).
    pub config_toml: String,
    pub ts: f64,
    pub mode: ClockMode,
    /// The control law's registered name, and whether it is a sliding law
    /// whose s must stay inside S^rs.
    pub law: &'static str,
    pub sliding_law: bool,
    pub samples: u64,
    /// `safety.stop_category`: what a controlled stop at rest reached.
    pub stop_category: u8,
    /// Joined samples and controller messages for the recorder to take.
    pub out: Vec<Record>,
    pending: std::collections::VecDeque<PlantTelemetry>,
    ctrl_ring: Box<[Option<ControllerTelemetry>]>,
    /// The latest row and controller message (the live view).
    pub last_row: Option<TrajectoryRow>,
    pub last_ctrl: Option<ControllerTelemetry>,
    /// The first sample k the monitor saw (> 0: it attached mid-run).
    pub first_k: Option<u64>,
    recorded: u64,
    error_max: [f64; 3],
    error_sq: [f64; 3],
    reconstruction_max: [f64; 3],
    sliding: [SlidingStats; 3],
    last_plant_seq: Option<u64>,
    last_controller_seq: Option<u64>,
    /// Accumulated straight into the report's `faults` section.
    pub faults: FaultsReport,
    pub timing: Timing,
    pub deadline_misses: u64,
    pub longest_miss_run: u64,
    miss_run: u64,
    last_wake_ns: Option<(u64, u64)>,
    pub late_commands: u64,
    pub end: Option<PlantTelemetry>,
    pub last_plant_k: Option<u64>,
    pub last_controller_k: Option<u64>,
    pub plant_allocations: u64,
    pub controller_allocations: u64,
    safety: SafetyConfig,
    miss_ks: std::collections::VecDeque<u64>,
    outside_run: [u32; 3],
    entered: [bool; 3],
    saturated_run: u32,
}

impl Monitor {
    pub fn new(cfg: &Config) -> Self {
        let law = rrr_controller::laws::entry(&cfg.controller.law);
        Self {
            config_toml: cfg.to_toml_string(),
            ts: cfg.timing.ts,
            mode: cfg.timing.mode,
            law: law.map_or("?", |e| e.name),
            sliding_law: law.is_some_and(|e| e.sliding),
            samples: cfg.samples(),
            stop_category: cfg.safety.stop_category,
            out: Vec::with_capacity(256),
            pending: std::collections::VecDeque::with_capacity(JOIN_LAG + 1),
            ctrl_ring: vec![None; JOIN_RING].into_boxed_slice(),
            last_row: None,
            last_ctrl: None,
            first_k: None,
            recorded: 0,
            error_max: [0.0; 3],
            error_sq: [0.0; 3],
            reconstruction_max: [0.0; 3],
            sliding: Default::default(),
            last_plant_seq: None,
            last_controller_seq: None,
            faults: FaultsReport::default(),
            timing: Timing::default(),
            deadline_misses: 0,
            longest_miss_run: 0,
            miss_run: 0,
            last_wake_ns: None,
            late_commands: 0,
            end: None,
            last_plant_k: None,
            last_controller_k: None,
            plant_allocations: 0,
            controller_allocations: 0,
            safety: cfg.safety.clone(),
            miss_ks: std::collections::VecDeque::new(),
            outside_run: [0; 3],
            entered: [false; 3],
            saturated_run: 0,
        }
    }

    /// Latch the first safe-stop reason (the policy of the fault issue).
    pub fn trigger(&mut self, k: u64, reason: impl Into<String>, joint: Option<usize>) {
        if self.safety.supervisor_policy && self.faults.safe_stop.is_none() {
            let reason = reason.into();
            let on = joint.map_or(String::new(), |j| format!(" (joint {})", j + 1));
            self.log(k, LogLevel::Error, format!("safe stop: {reason}{on}"));
            self.faults.safe_stop = Some(SafeStop { k, reason, joint });
        }
    }

    fn log(&mut self, k: u64, level: LogLevel, message: String) {
        self.out.push(Record::Log { k, level, message });
    }

    /// The plant's fault counters that get a log line when they first move.
    fn plant_fault_counts(&self) -> [u64; 4] {
        let f = &self.faults;
        [
            f.dropped_samples,
            f.dropped_commands,
            f.rejected_commands,
            f.unsupervised_ticks,
        ]
    }

    /// One log line when a fault counter first moves, braking begins, a
    /// run of deadline misses begins, or telemetry was lost.
    fn log_plant_faults(&mut self, k: u64, before: [u64; 4], braking: bool, lost: u64) {
        const WHAT: [&str; 4] = [
            "y(k) dropped",
            "τ(k) dropped",
            "τ(k) rejected (NaN, ±inf or beyond 10× the limits)",
            "the plant ticks without a supervisor",
        ];
        let now = self.plant_fault_counts();
        for i in 0..4 {
            if before[i] == 0 && now[i] > 0 {
                let m = format!("{} (first at k = {k})", WHAT[i]);
                self.log(k, LogLevel::Warning, m);
            }
        }
        if let Some(b) = self.faults.watchdog_brake_k.filter(|_| !braking) {
            let m = match self.faults.stop {
                Some(s) if s.k == b => match s.escalation {
                    Some(e) => format!("the controlled stop does not stop ({e:?}): the plant brakes from k = {b} (category 0)"),
                    None => format!("the controlled stop reached rest: the plant brakes from k = {b} (category 1)"),
                },
                _ => format!("watchdog: dynamic braking from k = {b}"),
            };
            self.log(k, LogLevel::Error, m);
        }
        if self.miss_run == 1 {
            let m = format!("deadline miss at k = {k}: τ(k−1) held");
            self.log(k, LogLevel::Warning, m);
        }
        if lost > 0 {
            let m = format!("{lost} plant telemetry samples lost before k = {k}");
            self.log(k, LogLevel::Warning, m);
        }
    }

    fn police_plant(&mut self, m: &PlantTelemetry) {
        let sf = &self.safety;
        let window = (sf.miss_window / self.ts).round() as u64;
        if m.flags & FLAG_DEADLINE_MISS != 0 {
            self.miss_ks.push_back(m.k);
        }
        while self.miss_ks.front().is_some_and(|k0| k0 + window <= m.k) {
            self.miss_ks.pop_front();
        }
        let (limit, sat_limit) = (sf.miss_limit, (sf.saturation_time / self.ts).round() as u32);
        if self.miss_ks.len() as u32 > limit {
            self.trigger(
                m.k,
                format!(
                    "more than {limit} deadline misses within {} samples",
                    window
                ),
                None,
            );
        }
        self.saturated_run = if m.saturated.iter().any(|s| *s != 0) {
            self.saturated_run + 1
        } else {
            0
        };
        if self.saturated_run > sat_limit {
            let j = m.saturated.iter().position(|s| *s != 0);
            self.trigger(
                m.k,
                format!("torque saturated for more than {} samples", sat_limit),
                j,
            );
        }
    }

    fn police_controller(&mut self, m: &ControllerTelemetry) {
        if m.safe_stop_k >= 0 || !self.sliding_law {
            // S^rs belongs to the sliding laws; the stop profile is not the experiment.
            return;
        }
        let limit = self.safety.srs_exit_samples;
        for i in 0..3 {
            let inside = m.signals.s[i].abs() < m.signals.s_bound[i];
            self.entered[i] |= inside;
            self.outside_run[i] = if self.entered[i] && !inside {
                self.outside_run[i] + 1
            } else {
                0
            };
            if self.outside_run[i] > limit {
                self.trigger(
                    m.k,
                    format!("s outside S^rs for more than {limit} consecutive samples"),
                    Some(i),
                );
            }
        }
    }

    /// Sequence numbers start at 1 on each stream. A supervisor that joins
    /// late counts from the first message it sees.
    fn gap(last: &mut Option<u64>, seq: u64) -> u64 {
        let lost = match *last {
            Some(prev) if seq > prev + 1 => seq - prev - 1,
            _ => 0,
        };
        *last = Some(seq.max(last.unwrap_or(0)));
        lost
    }

    /// The stop category the plant's stop monitor reached: the first
    /// sample that carries it (a hold that escalates later replaces it).
    fn ingest_stop(&mut self, m: &PlantTelemetry) {
        let reached = match StopEscalation::from_flags(m.flags) {
            Some(e) => (0, Some(e)),
            None if m.flags & FLAG_STOP_AT_REST != 0 => (self.stop_category, None),
            None => return,
        };
        if self
            .faults
            .stop
            .is_none_or(|s| s.escalation.is_none() && reached.1.is_some())
        {
            self.faults.stop = Some(StopReached {
                category: reached.0,
                k: m.k,
                escalation: reached.1,
            });
        }
    }

    pub fn ingest_plant(&mut self, m: &PlantTelemetry) {
        let (before, braking) = (
            self.plant_fault_counts(),
            self.faults.watchdog_brake_k.is_some(),
        );
        let lost = Self::gap(&mut self.last_plant_seq, m.seq);
        self.faults.lost_plant_telemetry += lost;
        self.plant_allocations = self.plant_allocations.max(m.loop_allocations);
        self.late_commands = self.late_commands.max(m.late_commands);
        self.faults.dropped_samples = self.faults.dropped_samples.max(m.dropped_samples);
        self.faults.dropped_commands = self.faults.dropped_commands.max(m.dropped_commands);
        self.faults.rejected_commands = self.faults.rejected_commands.max(m.rejected_commands);
        if m.brake_k >= 0 && self.faults.watchdog_brake_k.is_none() {
            self.faults.watchdog_brake_k = Some(m.brake_k as u64);
        }
        self.ingest_stop(m);
        if m.flags & FLAG_END_OF_RUN != 0 {
            self.end = Some(*m);
            return;
        }
        if m.k >= self.samples {
            return;
        }
        self.first_k.get_or_insert(m.k);
        self.last_plant_k = Some(m.k);
        let t = &mut self.timing;
        if self.mode == ClockMode::Realtime {
            t.tick_lateness.record(m.tick_lateness_ns);
            let wake = m.tick_ns as i64 + m.tick_lateness_ns;
            if let Some((k0, w0)) = self.last_wake_ns {
                if m.k == k0 + 1 {
                    t.period.record(wake - w0 as i64);
                }
            }
            self.last_wake_ns = Some((m.k, wake as u64));
        }
        if let Some(rtt) = m.rtt_ns() {
            t.rtt.record(rtt);
            t.compute.record(m.ctrl_compute_ns as i64);
            t.plant_to_controller
                .record(m.ctrl_recv_ns as i64 - m.publish_ns as i64);
            t.controller_to_plant
                .record(m.cmd_recv_ns as i64 - m.ctrl_send_ns as i64);
        }
        if m.flags & FLAG_DEADLINE_MISS != 0 {
            self.deadline_misses += 1;
            self.miss_run += 1;
            self.longest_miss_run = self.longest_miss_run.max(self.miss_run);
        } else {
            self.miss_run = 0;
        }
        if m.flags & FLAG_NO_SUPERVISOR != 0 {
            self.faults.unsupervised_ticks += 1;
        }
        self.log_plant_faults(m.k, before, braking, lost);
        self.police_plant(m);
        self.pending.push_back(*m);
        self.settle(false);
    }

    /// The plant's latest sample held τ(k−1): a deadline miss. A controller
    /// whose torques still arrive is answering, whatever became of its
    /// telemetry stream; only a silent controller whose torques stopped is hung.
    pub fn torques_missing(&self) -> bool {
        self.miss_run > 0
    }

    pub fn ingest_controller(&mut self, m: &ControllerTelemetry) {
        self.faults.lost_controller_telemetry += Self::gap(&mut self.last_controller_seq, m.seq);
        self.controller_allocations = self.controller_allocations.max(m.loop_allocations);
        if m.safe_stop_k >= 0 && self.faults.controlled_stop_k.is_none() {
            self.faults.controlled_stop_k = Some(m.safe_stop_k as u64);
            let msg = format!(
                "the controller began the controlled stop at k = {}",
                m.safe_stop_k
            );
            self.log(m.safe_stop_k as u64, LogLevel::Warning, msg);
        }
        if m.k >= self.samples {
            return;
        }
        self.last_controller_k = Some(m.k);
        self.last_ctrl = Some(*m);
        self.timing.wake_latency.record(m.wake_latency_ns as i64);
        for i in 0..3 {
            self.reconstruction_max[i] =
                self.reconstruction_max[i].max(m.signals.reconstruction[i].abs());
            let st = &mut self.sliding[i];
            let ratio = m.signals.s[i].abs() / m.signals.s_bound[i];
            let is_in = ratio < 1.0;
            if st.stats.first_entry_k.is_none() && is_in {
                st.stats.first_entry_k = Some(m.k);
            }
            if st.stats.first_entry_k.is_some() {
                st.after += 1;
                st.inside += is_in as u64;
                st.stats.max_abs_s_over_bound = st.stats.max_abs_s_over_bound.max(ratio);
            }
        }
        self.police_controller(m);
        self.ctrl_ring[m.k as usize % JOIN_RING] = Some(*m);
        self.out.push(Record::Controller(*m));
        self.settle(false);
    }

    /// Join the waiting plant samples, in order, with their controller
    /// messages: each once its message arrived, once the controller's
    /// stream passed its k (lost), after [`JOIN_LAG`] samples, or when the
    /// run ends (`all`). Each joined row is policed and counted here.
    pub fn settle(&mut self, all: bool) {
        while let Some(p) = self.pending.front().copied() {
            let ctrl = self.ctrl_ring[p.k as usize % JOIN_RING].filter(|c| c.k == p.k);
            let passed = self.last_controller_k.is_some_and(|k| k > p.k);
            if ctrl.is_none() && !passed && !all && self.pending.len() <= JOIN_LAG {
                break;
            }
            self.pending.pop_front();
            let row = TrajectoryRow::from_telemetry(&p, ctrl.as_ref(), self.ts);
            let max_error = self.safety.max_error;
            for (i, e) in row.e().into_iter().enumerate() {
                self.error_max[i] = self.error_max[i].max(e.abs());
                self.error_sq[i] += e * e;
                if e.abs() > max_error {
                    self.trigger(p.k, format!("|e| above {max_error} rad"), Some(i));
                }
            }
            self.recorded += 1;
            self.last_row = Some(row);
            self.out.push(Record::Row { plant: p, ctrl });
        }
    }

    pub fn sliding(&self) -> [JointSliding; 3] {
        self.sliding.clone().map(|st| JointSliding {
            inside_fraction: if st.after > 0 {
                st.inside as f64 / st.after as f64
            } else {
                0.0
            },
            ..st.stats
        })
    }

    /// max |e| and rms e per joint of the joined rows' e (the plant's true q).
    pub fn tracking(&self) -> TrackingReport {
        let n = self.recorded.max(1) as f64;
        TrackingReport {
            max_abs_error_rad: self.error_max,
            rms_error_rad: self.error_sq.map(|s| (s / n).sqrt()),
        }
    }

    /// Plant samples joined so far.
    pub fn recorded(&self) -> u64 {
        self.recorded
    }

    pub fn report(&self, plant: ProcessReport, controller: ProcessReport) -> Report {
        let t = &self.timing;
        let recorded = self.recorded();
        Report {
            complete: true,
            recording: rrr_common::run_report::RecordingReport {
                first_k: self.first_k,
                supervised_from_start: self.first_k == Some(0),
                ..Default::default()
            },
            run: RunInfo {
                mode: self.mode,
                controller: self.law.into(),
                samples: recorded,
                planned_samples: self.samples,
                ts: self.ts,
            },
            timing: TimingReport {
                tick_lateness_ns: t.tick_lateness.percentiles(),
                period_ns: t.period.percentiles(),
                rtt_ns: t.rtt.percentiles(),
                controller_compute_ns: t.compute.percentiles(),
                plant_to_controller_ns: t.plant_to_controller.percentiles(),
                controller_to_plant_ns: t.controller_to_plant.percentiles(),
                controller_wake_latency_ns: t.wake_latency.percentiles(),
                deadline_misses: self.deadline_misses,
                deadline_misses_per_million: if recorded > 0 {
                    self.deadline_misses as f64 * 1e6 / recorded as f64
                } else {
                    0.0
                },
                longest_miss_run: self.longest_miss_run,
                late_commands: self.late_commands,
            },
            sliding: SlidingReport {
                joints: self.sliding(),
            },
            tracking: self.tracking(),
            observer: ObserverReport {
                max_abs_reconstruction_error_rad: self.reconstruction_max,
            },
            faults: FaultsReport {
                lost_telemetry: self.faults.lost_plant_telemetry
                    + self.faults.lost_controller_telemetry,
                ..self.faults.clone()
            },
            processes: Processes {
                plant,
                controller,
                supervisor: Default::default(),
            },
            link: Default::default(),
            viewer: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torques_are_missing_only_while_the_plant_holds_the_last_one() {
        let mut mon = Monitor::new(&Config::paper());
        let mut m = PlantTelemetry::default();
        for (k, missed) in [(0, false), (1, true), (2, true), (3, false)] {
            m.seq = k;
            m.k = k;
            m.flags = if missed { FLAG_DEADLINE_MISS } else { 0 };
            mon.ingest_plant(&m);
            assert_eq!(mon.torques_missing(), missed, "k = {k}");
        }
        assert_eq!(mon.longest_miss_run, 2);
    }

    /// A supervisor that attaches mid-run may catch the controller's stream
    /// one sample before the plant's: the record starts at the first row.
    #[test]
    fn the_first_recorded_k_is_the_first_plant_sample() {
        let mut mon = Monitor::new(&Config::paper());
        let c = ControllerTelemetry {
            k: 1354,
            ..Default::default()
        };
        mon.ingest_controller(&c);
        let p = PlantTelemetry {
            k: 1355,
            seq: 1355,
            ..Default::default()
        };
        mon.ingest_plant(&p);
        mon.settle(true);
        assert_eq!(mon.first_k, Some(1355));
    }
}
