//! `report.json`, the result of one trio run: the supervisor writes it and
//! every tool and test reads it back as this type. The JSON field names
//! are the ones README documents.

/// The paper's error envelope of the nominal DSMC run (Fig. 5, sec. IV):
/// joints 1–2 within ±1e-3 rad, joint 3 about three times that \[rad\].
pub const PAPER_ERROR_BOUND_RAD: [f64; 3] = [1e-3, 1e-3, 3e-3];

/// A degraded loop (lost samples, a longer delay) counts as stable while
/// every |e_i| stays below this \[rad\].
pub const DEGRADED_ERROR_BOUND_RAD: f64 = 5e-3;

use std::fmt;
use std::path::Path;

use hdrhistogram::Histogram;
use serde::{Deserialize, Deserializer, Serialize};

use crate::config::ClockMode;
use crate::N_JOINTS;

/// Percentiles of one latency distribution \[ns\].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    pub count: u64,
    pub p50: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
    pub mean: f64,
}

impl Percentiles {
    /// The percentiles of `h` (quantiles as hdrhistogram's
    /// `value_at_quantile`); all zero when it is empty.
    pub fn of(h: &Histogram<u64>) -> Self {
        if h.is_empty() {
            return Self::default();
        }
        Self {
            count: h.len(),
            p50: h.value_at_quantile(0.5),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            max: h.max(),
            mean: h.mean(),
        }
    }
}

/// What the supervisor knows of a peer process: live while it watches, the
/// exit in the report. Serialized in snake_case ("end_of_run", …).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PeerState {
    /// Not seen yet.
    #[default]
    Waiting,
    /// Its telemetry arrives.
    Alive,
    /// Silent, but its iceoryx2 node is alive (stopped, or stuck).
    Hung,
    /// Silent and its node is gone.
    Dead,
    /// The controller saw the run to its end.
    Finished,
    /// The plant ran every sample.
    EndOfRun,
    /// The plant stopped early (SIGINT/SIGTERM).
    Aborted,
    /// The supervisor stopped watching before the run ended.
    Unknown,
}

impl PeerState {
    pub fn name(self) -> &'static str {
        match self {
            PeerState::Waiting => "waiting",
            PeerState::Alive => "alive",
            PeerState::Hung => "hung",
            PeerState::Dead => "dead",
            PeerState::Finished => "finished",
            PeerState::EndOfRun => "end_of_run",
            PeerState::Aborted => "aborted",
            PeerState::Unknown => "unknown",
        }
    }
}

impl fmt::Display for PeerState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The whole of `report.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Written by the supervisor at the end of its watch. false: rebuilt by
    /// `rrr-lab recover` from the files a crashed supervisor left.
    pub complete: bool,
    pub run: RunInfo,
    pub recording: RecordingReport,
    pub timing: TimingReport,
    pub sliding: SlidingReport,
    pub tracking: TrackingReport,
    pub observer: ObserverReport,
    pub faults: FaultsReport,
    pub processes: Processes,
    /// How the telemetry reached the supervisor.
    #[serde(default)]
    pub link: LinkReport,
    /// The live Foxglove server (`rrr-supervisor --foxglove`), if it ran.
    #[serde(default)]
    pub viewer: Option<ViewerReport>,
}

/// `rrr-supervisor --foxglove ADDR`: what each viewer that connected was
/// sent and what was dropped for it, so that it never held back the run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ViewerReport {
    /// The address it listened on, `HOST:PORT`.
    pub address: String,
    /// Telemetry went out at every `every`-th sample (`recording.foxglove_every`).
    pub every: u64,
    pub viewers: Vec<ViewerStats>,
}

/// One viewer's connection.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ViewerStats {
    pub peer: String,
    /// Topics it was subscribed to when it left or the run ended.
    pub subscribed: Vec<String>,
    /// Messages written to its socket.
    pub sent: u64,
    /// Messages meant for it and never written to its socket: its queue
    /// was full (it read slower than the run published), or they still
    /// waited when it left or the end of the run's drain came.
    pub dropped: u64,
}

/// The path from the loop to the supervisor: the same host's shared
/// memory, or a bridge across a network (`--remote`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkReport {
    pub remote: bool,
    /// Plant telemetry age at the supervisor: y(k) published by the plant
    /// to the sample received here (CLOCK_MONOTONIC of both: one host, or
    /// two whose clocks agree) \[ns\].
    pub telemetry_age_ns: Percentiles,
    /// A heartbeat's round trip: sent here, echoed in the plant's
    /// telemetry, received here, less the time it waited at the plant
    /// (one clock, this host's) \[ns\].
    #[serde(default)]
    pub heartbeat_rtt_ns: Percentiles,
    /// Supervisor messages the robot's bridge dropped (a stale `seq`, an
    /// unknown command, an implausible heartbeat), as the plant reported.
    #[serde(default)]
    pub rejected_supervisor_msgs: u64,
    /// Plant and controller telemetry lost on the way (sequence gaps).
    pub lost_telemetry: u64,
    /// Silences longer than `safety.remote_silence` (remote only).
    pub gaps: Vec<LinkGap>,
    /// Watched from k = 0 to the end without a gap.
    pub supervised_throughout: bool,
}

/// A silence of the plant's telemetry at a remote supervisor.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkGap {
    /// The last plant k heard before the silence.
    pub last_k: Option<u64>,
    /// The first plant k heard after it (None: never resumed).
    pub resumed_k: Option<u64>,
    /// How long nothing came \[s\].
    pub silence_s: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    pub mode: ClockMode,
    /// The control law by its registered name (`controller.law`).
    pub controller: String,
    /// Samples recorded.
    pub samples: u64,
    /// Samples the experiment has.
    pub planned_samples: u64,
    #[serde(rename = "Ts")]
    pub ts: f64,
}

impl Default for RunInfo {
    fn default() -> Self {
        Self {
            mode: ClockMode::Lockstep,
            controller: "dsmc".into(),
            samples: 0,
            planned_samples: 0,
            ts: 0.0,
        }
    }
}

impl RunInfo {
    /// Every planned sample was recorded.
    pub fn complete(&self) -> bool {
        self.samples == self.planned_samples
    }
}

/// What reached the disk.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RecordingReport {
    /// The first plant sample k recorded, the first row of `trajectory.csv`
    /// (> 0: the supervisor attached mid-run and the run was supervised only
    /// from there). A controller sample of an earlier k, caught while the
    /// plant's stream was still connecting, does not count: it has no row.
    pub first_k: Option<u64>,
    /// false: the supervisor attached mid-run (first_k > 0), so the run was
    /// supervised, and is recorded, only from first_k on.
    pub supervised_from_start: bool,
    /// The last sample k in `trajectory.csv`.
    pub last_k: Option<u64>,
    /// CSV rows written, and rows lost to a write error (disk full,
    /// RLIMIT_FSIZE, unwritable directory) or to a writer that fell behind.
    pub rows_written: u64,
    pub rows_unwritten: u64,
    /// `recording.csv_every` of the run.
    pub csv_every: u64,
    /// The first write error of each file, one line each.
    pub errors: Vec<String>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TimingReport {
    pub tick_lateness_ns: Percentiles,
    pub period_ns: Percentiles,
    pub rtt_ns: Percentiles,
    pub controller_compute_ns: Percentiles,
    pub plant_to_controller_ns: Percentiles,
    pub controller_to_plant_ns: Percentiles,
    pub controller_wake_latency_ns: Percentiles,
    pub deadline_misses: u64,
    pub deadline_misses_per_million: f64,
    pub longest_miss_run: u64,
    pub late_commands: u64,
}

/// The trio's five latencies, by the stem of their report field and `.hgrm` file.
pub const LATENCIES: [&str; 5] = [
    "tick_lateness",
    "rtt",
    "controller_compute",
    "plant_to_controller",
    "controller_to_plant",
];

impl TimingReport {
    /// The [`LATENCIES`] with their percentiles.
    pub fn latencies(&self) -> [(&'static str, &Percentiles); 5] {
        let p = [
            &self.tick_lateness_ns,
            &self.rtt_ns,
            &self.controller_compute_ns,
            &self.plant_to_controller_ns,
            &self.controller_to_plant_ns,
        ];
        core::array::from_fn(|i| (LATENCIES[i], p[i]))
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SlidingReport {
    pub joints: [JointSliding; N_JOINTS],
}

impl SlidingReport {
    /// Every s_i stayed inside S^rs from its first entry on.
    pub fn all_inside(&self) -> bool {
        self.joints.iter().all(|j| j.inside_fraction == 1.0)
    }
}

/// S^rs (eq. 19a) of one joint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointSliding {
    /// Fraction of the samples from the first entry on with |s| < s_bound.
    pub inside_fraction: f64,
    pub first_entry_k: Option<u64>,
    pub max_abs_s_over_bound: f64,
}

/// e = q − q_r (eq. 6) of the true q against the reference in effect.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackingReport {
    #[serde(deserialize_with = "nan_for_null")]
    pub max_abs_error_rad: [f64; N_JOINTS],
    #[serde(deserialize_with = "nan_for_null")]
    pub rms_error_rad: [f64; N_JOINTS],
}

impl TrackingReport {
    /// max |e_i| over the joints.
    /// The largest joint's max|e|; NaN if any joint's is NaN (`f64::max`
    /// alone would drop it, and a NaN error would pass every bound).
    pub fn max_abs_error(&self) -> f64 {
        let e = &self.max_abs_error_rad;
        if e.iter().any(|x| x.is_nan()) {
            return f64::NAN;
        }
        e.iter().copied().fold(0.0, f64::max)
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ObserverReport {
    /// max |y(k) − q̄(k−p)| (section IV).
    #[serde(deserialize_with = "nan_for_null")]
    pub max_abs_reconstruction_error_rad: [f64; N_JOINTS],
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultsReport {
    pub dropped_samples: u64,
    pub dropped_commands: u64,
    pub rejected_commands: u64,
    /// First k of the plant's watchdog braking.
    pub watchdog_brake_k: Option<u64>,
    /// First k of the controller's controlled stop.
    pub controlled_stop_k: Option<u64>,
    /// The stop category the plant's stop monitor reached, and when.
    #[serde(default)]
    pub stop: Option<StopReached>,
    /// Plant and controller telemetry lost together.
    pub lost_telemetry: u64,
    pub lost_plant_telemetry: u64,
    pub lost_controller_telemetry: u64,
    pub unsupervised_ticks: u64,
    pub safe_stop: Option<SafeStop>,
    pub controller_detected: Option<ControllerDetected>,
}

/// Where a controlled stop ended (IEC 60204-1), as the plant judged it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StopReached {
    /// 0: escalated to braking; 1: braking at rest; 2: holding at rest.
    pub category: u8,
    /// First k of that category.
    pub k: u64,
    pub escalation: Option<StopEscalation>,
}

/// Why the plant escalated a controlled stop to braking (category 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopEscalation {
    /// Not at rest `safety.stop_timeout` after the deceleration allows.
    Timeout,
    /// Some |e_i| against the stop's reference above `safety.stop_max_error`.
    Error,
    /// Some |q̇_i| rising `safety.stop_rising_samples` in a row at rest.
    Rising,
}

impl StopEscalation {
    /// Its `PlantTelemetry::flags` bit.
    pub fn flag(self) -> u32 {
        match self {
            Self::Timeout => crate::msg::FLAG_STOP_TIMEOUT,
            Self::Error => crate::msg::FLAG_STOP_ERROR,
            Self::Rising => crate::msg::FLAG_STOP_RISING,
        }
    }

    /// The escalation a telemetry sample's flags carry, if any.
    pub fn from_flags(flags: u32) -> Option<Self> {
        [Self::Timeout, Self::Error, Self::Rising]
            .into_iter()
            .find(|e| flags & e.flag() != 0)
    }
}

/// The supervisor's safe-stop command: the first reason, latched.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SafeStop {
    pub k: u64,
    pub reason: String,
    /// 0-based joint that broke the rule, if one did.
    pub joint: Option<usize>,
}

/// When the controller went quiet while the plant ticked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerDetected {
    pub k: u64,
    /// Hung or Dead.
    pub state: PeerState,
    pub silence_ms: f64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Processes {
    pub plant: ProcessReport,
    pub controller: ProcessReport,
    #[serde(default)]
    pub supervisor: SupervisorUsage,
}

/// What the supervisor itself used, every thread (the recorder's too),
/// start and report included.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SupervisorUsage {
    /// User + system CPU \[s\].
    pub cpu_s: f64,
    /// `cpu_s` over the samples it joined and recorded \[ns\].
    pub cpu_per_sample_ns: f64,
    /// Peak resident set \[KiB\]: flat in the run's length.
    pub peak_rss_kib: u64,
}

/// What the supervisor knows of one process at the end.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessReport {
    pub exit: PeerState,
    pub last_k: Option<u64>,
    /// Heap allocations of its loop after start-up (must be 0).
    pub loop_allocations: u64,
}

impl Report {
    /// `report.json` of a run directory. Errors name the file.
    pub fn read(dir: &Path) -> Result<Self, String> {
        let path = dir.join("report.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Self::from_json(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    pub fn from_json(text: &str) -> Result<Self, String> {
        serde_json::from_str(text).map_err(|e| format!("not a report: {e}"))
    }

    /// Pretty JSON with a final newline, as the supervisor writes it.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }
}

/// JSON has no NaN: serde_json writes it as null, and null reads back as NaN.
fn nan_for_null<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; N_JOINTS], D::Error> {
    let v = <[Option<f64>; N_JOINTS]>::deserialize(d)?;
    Ok(v.map(|x| x.unwrap_or(f64::NAN)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peer_states_serialize_as_their_display_names() {
        for s in [
            PeerState::Waiting,
            PeerState::Alive,
            PeerState::Hung,
            PeerState::Dead,
            PeerState::Finished,
            PeerState::EndOfRun,
            PeerState::Aborted,
            PeerState::Unknown,
        ] {
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(json, format!("\"{s}\""));
            assert_eq!(serde_json::from_str::<PeerState>(&json).unwrap(), s);
        }
    }

    #[test]
    fn a_report_survives_json_with_nan_as_null() {
        let mut r = Report::default();
        r.tracking.rms_error_rad = [f64::NAN, 1e-4, 0.1 + 0.2];
        r.faults.safe_stop = Some(SafeStop {
            k: 706,
            reason: "|e| above 0.0001 rad".into(),
            joint: Some(2),
        });
        r.faults.controller_detected = Some(ControllerDetected {
            k: 1500,
            state: PeerState::Hung,
            silence_ms: 20.5,
        });
        r.processes.plant.exit = PeerState::EndOfRun;
        let text = r.to_json();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert!(v["tracking"]["rms_error_rad"][0].is_null());
        assert_eq!(v["run"]["Ts"], 0.0);
        assert_eq!(v["processes"]["plant"]["exit"], "end_of_run");
        let back = Report::from_json(&text).unwrap();
        assert!(back.tracking.rms_error_rad[0].is_nan());
        assert_eq!(
            back.tracking.rms_error_rad[1..],
            r.tracking.rms_error_rad[1..]
        );
        assert_eq!(back.faults, r.faults);
        assert_eq!(back.processes, r.processes);
    }

    #[test]
    fn percentiles_of_an_empty_histogram_are_zero() {
        let h = crate::hgrm::histogram();
        assert_eq!(Percentiles::of(&h), Percentiles::default());
    }
}

/// Resident memory of one process over a soak run \[KiB\] (VmRSS).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessRss {
    pub process: String,
    /// A few seconds in, once every port is open.
    pub start_kib: u64,
    /// The last reading before it exited.
    pub end_kib: u64,
    pub max_kib: u64,
    /// (seconds since start, KiB), once a minute.
    pub per_minute: Vec<(f64, u64)>,
}

/// `soak.json`: what `scripts/soak.sh` (`rrr-lab soak`) measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SoakReport {
    pub minutes: f64,
    pub cycles: u32,
    pub samples: u64,
    pub deadline_misses: u64,
    pub deadline_misses_per_million: f64,
    pub lost_telemetry: u64,
    pub rows_unwritten: u64,
    pub csv_every: u64,
    pub mcap_every: u64,
    pub rss: Vec<ProcessRss>,
    pub tick_lateness_ns: Percentiles,
    pub rtt_ns: Percentiles,
    pub controller_compute_ns: Percentiles,
    /// Recording sizes, and `run.mcap` scaled to one hour.
    pub mcap_bytes: u64,
    pub trajectory_csv_bytes: u64,
    pub mcap_bytes_per_hour: f64,
    /// Every process exited 0 and the run is complete.
    pub ok: bool,
}
