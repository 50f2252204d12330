//! The supervisor's pure part: it ingests both telemetry streams and turns
//! them into timing statistics, S^rs and tracking figures, the report and
//! the recordings. No IO here, so it is testable in-process.

#![forbid(unsafe_code)]

pub mod live;
pub mod outputs;
pub mod process;

use std::fmt::Write;

use hdrhistogram::Histogram;
use rrr_common::config::{ClockMode, ControlLaw, SafetyConfig};
use rrr_common::msg::*;
use rrr_common::record::{self, TrajectoryRow};
use rrr_common::report::{
    FaultsReport, JointSliding, ObserverReport, Percentiles, ProcessReport, Processes, Report,
    RunInfo, SafeStop, SlidingReport, TimingReport, TrackingReport,
};
use rrr_common::{hgrm, Config};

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
    /// The histograms of [`rrr_common::report::LATENCIES`], by name.
    pub fn latencies(&self) -> [(&'static str, &Latency); 5] {
        let h = [
            &self.tick_lateness,
            &self.rtt,
            &self.compute,
            &self.plant_to_controller,
            &self.controller_to_plant,
        ];
        core::array::from_fn(|i| (rrr_common::report::LATENCIES[i], h[i]))
    }
}

/// Ingests telemetry of one run.
pub struct Monitor {
    /// The experiment config, as run (written beside the recordings).
    pub config_toml: String,
    pub ts: f64,
    pub mode: ClockMode,
    pub law: ControlLaw,
    pub samples: u64,
    pub plant: Vec<Option<PlantTelemetry>>,
    pub controller: Vec<Option<ControllerTelemetry>>,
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
        let n = cfg.samples() as usize;
        Self {
            config_toml: cfg.to_toml_string(),
            ts: cfg.timing.ts,
            mode: cfg.timing.mode,
            law: cfg.controller.law,
            samples: cfg.samples(),
            plant: vec![None; n],
            controller: vec![None; n],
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
            self.faults.safe_stop = Some(SafeStop {
                k,
                reason: reason.into(),
                joint,
            });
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
        let (limit, sat_limit, max_error) = (
            sf.miss_limit,
            (sf.saturation_time / self.ts).round() as u32,
            sf.max_error,
        );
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
        let e = self.row(m.k).map_or([0.0; 3], |r| r.e());
        for (i, e) in e.iter().enumerate() {
            if e.abs() > max_error {
                self.trigger(m.k, format!("|e| above {max_error} rad"), Some(i));
            }
        }
    }

    fn police_controller(&mut self, m: &ControllerTelemetry) {
        if m.safe_stop_k >= 0 || self.law != ControlLaw::Dsmc {
            // S^rs belongs to the DSMC; the stop profile is not the experiment.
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

    pub fn ingest_plant(&mut self, m: &PlantTelemetry) {
        self.faults.lost_plant_telemetry += Self::gap(&mut self.last_plant_seq, m.seq);
        self.plant_allocations = self.plant_allocations.max(m.loop_allocations);
        self.late_commands = self.late_commands.max(m.late_commands);
        self.faults.dropped_samples = self.faults.dropped_samples.max(m.dropped_samples);
        self.faults.dropped_commands = self.faults.dropped_commands.max(m.dropped_commands);
        self.faults.rejected_commands = self.faults.rejected_commands.max(m.rejected_commands);
        if m.brake_k >= 0 && self.faults.watchdog_brake_k.is_none() {
            self.faults.watchdog_brake_k = Some(m.brake_k as u64);
        }
        if m.flags & FLAG_END_OF_RUN != 0 {
            self.end = Some(*m);
            return;
        }
        let Some(slot) = self.plant.get_mut(m.k as usize) else {
            return;
        };
        *slot = Some(*m);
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
        if m.cmd_recv_ns != 0 {
            t.rtt.record(m.cmd_recv_ns as i64 - m.publish_ns as i64);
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
        self.police_plant(m);
    }

    pub fn ingest_controller(&mut self, m: &ControllerTelemetry) {
        self.faults.lost_controller_telemetry += Self::gap(&mut self.last_controller_seq, m.seq);
        self.controller_allocations = self.controller_allocations.max(m.loop_allocations);
        if m.safe_stop_k >= 0 && self.faults.controlled_stop_k.is_none() {
            self.faults.controlled_stop_k = Some(m.safe_stop_k as u64);
        }
        let Some(slot) = self.controller.get_mut(m.k as usize) else {
            return;
        };
        *slot = Some(*m);
        self.last_controller_k = Some(m.k);
        self.timing.wake_latency.record(m.wake_latency_ns as i64);
        self.police_controller(m);
    }

    /// Sample k joined from both streams, if the plant reported it.
    pub fn row(&self, k: u64) -> Option<TrajectoryRow> {
        let p = self.plant.get(k as usize)?.as_ref()?;
        let c = self.controller.get(k as usize).and_then(Option::as_ref);
        Some(TrajectoryRow::from_telemetry(p, c, self.ts))
    }

    /// Rows for every k the plant reported, in order.
    pub fn rows(&self) -> impl Iterator<Item = TrajectoryRow> + '_ {
        self.plant
            .iter()
            .zip(&self.controller)
            .filter_map(|(p, c)| {
                p.as_ref()
                    .map(|p| TrajectoryRow::from_telemetry(p, c.as_ref(), self.ts))
            })
    }

    pub fn trajectory_csv(&self) -> String {
        let mut out = record::header();
        for r in self.rows() {
            r.write_csv(&mut out);
        }
        out
    }

    pub fn timing_csv(&self) -> String {
        let mut out = String::from(
            "k,tick_ns,tick_lateness_ns,publish_ns,ctrl_recv_ns,ctrl_send_ns,cmd_recv_ns,rtt_ns,ctrl_compute_ns,wake_latency_ns,deadline_miss\n",
        );
        for (p, c) in self.plant.iter().zip(&self.controller) {
            let Some(p) = p else { continue };
            let rtt = if p.cmd_recv_ns != 0 {
                p.cmd_recv_ns as i64 - p.publish_ns as i64
            } else {
                -1
            };
            let wake = c.map_or(-1, |c| c.wake_latency_ns as i64);
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{},{}",
                p.k,
                p.tick_ns,
                p.tick_lateness_ns,
                p.publish_ns,
                p.ctrl_recv_ns,
                p.ctrl_send_ns,
                p.cmd_recv_ns,
                rtt,
                p.ctrl_compute_ns,
                wake,
                (p.flags & FLAG_DEADLINE_MISS != 0) as u8
            );
        }
        out
    }

    pub fn sliding(&self) -> [JointSliding; 3] {
        core::array::from_fn(|i| {
            let mut j = JointSliding::default();
            let (mut after, mut inside) = (0u64, 0u64);
            for c in self.controller.iter().flatten() {
                let ratio = c.signals.s[i].abs() / c.signals.s_bound[i];
                let is_in = ratio < 1.0;
                if j.first_entry_k.is_none() && is_in {
                    j.first_entry_k = Some(c.k);
                }
                if j.first_entry_k.is_some() {
                    after += 1;
                    inside += is_in as u64;
                    j.max_abs_s_over_bound = j.max_abs_s_over_bound.max(ratio);
                }
            }
            j.inside_fraction = if after > 0 {
                inside as f64 / after as f64
            } else {
                0.0
            };
            j
        })
    }

    /// max |e| and rms e per joint of the rows' e (the plant's true q).
    pub fn tracking(&self) -> TrackingReport {
        let (mut max, mut sq, mut n) = ([0.0f64; 3], [0.0f64; 3], 0usize);
        for r in self.rows() {
            for (i, e) in r.e().into_iter().enumerate() {
                max[i] = max[i].max(e.abs());
                sq[i] += e * e;
            }
            n += 1;
        }
        TrackingReport {
            max_abs_error_rad: max,
            rms_error_rad: sq.map(|s| (s / n.max(1) as f64).sqrt()),
        }
    }

    pub fn max_reconstruction(&self) -> [f64; 3] {
        let mut m = [0.0f64; 3];
        for c in self.controller.iter().flatten() {
            for i in 0..3 {
                m[i] = m[i].max(c.signals.reconstruction[i].abs());
            }
        }
        m
    }

    pub fn recorded(&self) -> u64 {
        self.plant.iter().flatten().count() as u64
    }

    pub fn report(&self, plant: ProcessReport, controller: ProcessReport) -> Report {
        let t = &self.timing;
        let recorded = self.recorded();
        Report {
            run: RunInfo {
                mode: self.mode,
                controller: self.law,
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
                max_abs_reconstruction_error_rad: self.max_reconstruction(),
            },
            faults: FaultsReport {
                lost_telemetry: self.faults.lost_plant_telemetry
                    + self.faults.lost_controller_telemetry,
                ..self.faults.clone()
            },
            processes: Processes { plant, controller },
        }
    }
}
