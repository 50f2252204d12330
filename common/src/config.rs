//! One TOML file describes a whole experiment: robot, plant deviations,
//! reference, controller, observer and timing.
//!
//! Every field is required and unknown fields are rejected, so a config
//! says exactly what ran. [`Config::validate`] checks the tuning rules of
//! the paper and names the field and rule that a bad value breaks.

use std::fmt;
use std::path::Path;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

pub use crate::faults::{BadTorque, FaultConfig};
use crate::robot::Robot;

/// Largest measurement delay p the plant and the observer support.
pub const MAX_DELAY: usize = 16;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub robot: RobotConfig,
    pub plant: PlantConfig,
    pub reference: ReferenceConfig,
    pub controller: ControllerConfig,
    pub observer: ObserverConfig,
    pub timing: TimingConfig,
    pub services: ServicesConfig,
    pub rt: RtSection,
    pub safety: SafetyConfig,
    pub recording: RecordingConfig,
    pub faults: FaultConfig,
    /// Absent from the run directories of earlier versions: their runs
    /// never crossed a network with it.
    #[serde(default)]
    pub bridge: BridgeConfig,
}

/// The text of `config/default.toml`.
pub const PAPER_TOML: &str = include_str!("../../config/default.toml");

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Table I, α_i \[rad\].
    pub dh_alpha: [f64; 3],
    /// Table I, a_i \[m\].
    pub dh_a: [f64; 3],
    /// Table I, d_i \[m\].
    pub dh_d: [f64; 3],
    /// Along −z0 \[m/s²\].
    pub gravity: f64,
    /// Jm \[kg·m²\].
    pub rotor_inertia: [f64; 3],
    /// Nominal actuator torques \[Nm\] (section III).
    pub torque_limit: [f64; 3],
    pub friction: FrictionConfig,
    pub link: [LinkConfig; 3],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// \[kg\]
    pub mass: f64,
    /// COM in the link's DH frame \[m\].
    pub com: [f64; 3],
    /// About the COM in the link frame: \[Ixx, Iyy, Izz, Ixy, Ixz, Iyz\] \[kg·m²\].
    pub inertia: [f64; 6],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionConfig {
    /// fc \[Nm\]
    pub coulomb: [f64; 3],
    /// fs \[Nm\]
    #[serde(rename = "static")]
    pub static_: [f64; 3],
    /// vs \[rad/s\]
    pub stribeck_velocity: f64,
    /// fv \[Nm·s/rad\]
    pub viscous: [f64; 3],
    /// sgn(q̇) ≈ tanh(q̇/sgn_eps) \[rad/s\]; 0 means the exact sign.
    pub sgn_eps: f64,
}

/// Largest |λ|·h a plant sub-step may take on its stiffest (friction)
/// eigenvalue: well inside RK4's real-axis stability limit of about 2.8.
pub const RK4_STIFFNESS_LIMIT: f64 = 2.0;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// RK4 sub-steps per sample, torque held constant (zero-order hold),
    /// where friction is stiffest (at rest).
    pub substeps: u32,
    /// The fewest sub-steps a sample may take where the joints' speeds keep
    /// the friction slope low (the plant's `substeps_for`; `plant.substeps`:
    /// always that many, the fixed step).
    pub min_substeps: u32,
    /// True friction = friction_scale × the nominal model's.
    pub friction_scale: f64,
    /// Measurement delay p of the plant's encoder output (eq. 10) \[samples\].
    pub delay_samples: usize,
    pub encoder: EncoderConfig,
    pub flex: FlexConfig,
    pub motor: MotorConfig,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderConfig {
    /// Quantize the output to 2π/counts_per_rev; off gives the exact angle.
    pub quantize: bool,
    pub counts_per_rev: u64,
    /// Standard deviation of white noise added before quantization \[rad\].
    pub noise_std: f64,
    /// Seed of the plant's noise generator.
    pub seed: u64,
}

/// The true robot flexes (section III, Fig. 3): passive spring-damper
/// joints inserted into the rigid chain, at the base and along the links.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlexConfig {
    /// false locks every passive joint: the rigid plant of eq. (1).
    pub enabled: bool,
    /// In chain order: joints with the same `after_link` follow one another.
    pub joint: Vec<PassiveJointConfig>,
}

/// One passive joint: θ̈ comes from −k θ − c θ̇ and the chain's dynamics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PassiveJointConfig {
    pub name: String,
    /// 0: between the floor and link 1 (the base); i: at the distal end of
    /// link i, in series with motor i+1's stator.
    pub after_link: usize,
    /// Axis of that frame (frame 0 for the base, DH frame i otherwise).
    pub axis: Axis,
    /// k \[Nm/rad\]
    pub stiffness: f64,
    /// c \[Nm·s/rad\]
    pub damping: f64,
    /// Inertia the joint carries about its axis, besides the bodies distal
    /// to it \[kg·m²\].
    pub inertia: f64,
}

/// Axis of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
    Z,
}

/// Motor non-idealities, part of τ_v in eq. (1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorConfig {
    /// Cogging: τ_cog,i = A_i sin(n_i q_i), A_i \[Nm\] ...
    pub cogging_amplitude: [f64; 3],
    /// ... with n_i periods per revolution.
    pub cogging_periods: [f64; 3],
}

/// Quintic point-to-point motion of every joint (Fig. 4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceConfig {
    /// q0 \[rad\]
    pub start: [f64; 3],
    /// Displacement of each joint \[rad\].
    pub distance: [f64; 3],
    /// Duration of the move \[s\].
    pub duration: f64,
    /// Rest before the move \[s\].
    pub dwell_before: f64,
    /// Rest after the move (after every move, with `cycles`) \[s\].
    pub dwell_after: f64,
    /// 0: the paper's single move. N: the move forward and back N times
    /// (long runs, soak tests).
    pub cycles: u32,
    /// Identification excitation (section III, Fig. 3): a Schroeder-phased
    /// multisine of this RMS added to q_r on every joint \[rad\]; 0 = off.
    pub excitation_rms: f64,
    /// Its lines are at every multiple of `excitation_min_hz` up to `excitation_max_hz` \[Hz\].
    pub excitation_min_hz: f64,
    pub excitation_max_hz: f64,
    /// The multisine's amplitude per band: a line below `excitation_band_hz[0]`
    /// has `excitation_band_gain[0]` times the flat level, one from edge b−1
    /// up to edge b `excitation_band_gain[b]`, ... (`excitation_rms` is the
    /// RMS with every gain 1). Closed loop, the loop's disturbances swamp the
    /// low lines: the excitation is shaped after them, so that each line gets
    /// a like signal-to-noise ratio (Pintelon & Schoukens, System
    /// Identification, ch. 5). `[]` and `[1.0]`: flat.
    pub excitation_band_hz: Vec<f64>,
    pub excitation_band_gain: Vec<f64>,
    /// The multisine fades in over this long from t = 0 (raised cosine), so
    /// that the large low lines start without a jump in q_r \[s\]; 0 = none.
    pub excitation_fade_s: f64,
}

/// At most this many band edges in `reference.excitation_band_hz`.
pub const EXCITATION_MAX_BANDS: usize = 8;

impl ReferenceConfig {
    /// Moves in the run: the paper's one, or forward and back `cycles` times.
    pub fn moves(&self) -> u64 {
        if self.cycles == 0 {
            1
        } else {
            2 * self.cycles as u64
        }
    }
}

/// Which speed the friction part of h in eq. (2) is evaluated at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrictionVelocity {
    /// q̇_r: smooth, and zero at rest, so no chatter from a noisy estimate.
    Reference,
    /// q̄̇ = q̇_r + ē̇ from the observer.
    Estimate,
}

/// `[controller]`. Its unknown keys are not refused here but collected in
/// `laws`: the sections of the laws beyond the paper's two, which the
/// controller's law registry reads and checks (`rrr_controller::laws`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerConfig {
    /// The control law, by its registered name: "dsmc" (eq. 15-19), "pd"
    /// (eq. 24), or a law of `rrr_controller::laws`.
    pub law: String,
    pub friction_velocity: FrictionVelocity,
    pub dsmc: DsmcConfig,
    pub pd: PdConfig,
    pub calibration: CalibrationConfig,
    /// `[controller.<section>]` of every other law, as written.
    #[serde(flatten)]
    pub laws: toml::Table,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DsmcConfig {
    /// λ^p of eq. (15) \[1/s\].
    pub lambda_p: [f64; 3],
    /// λ^d of eq. (15) \[-\].
    pub lambda_d: [f64; 3],
    /// σ of eq. (18) \[rad/s²\].
    pub sigma: [f64; 3],
    /// ρ of eq. (18) \[1/s\].
    pub rho: [f64; 3],
    /// μ of assumption (i): bound on |v| \[rad/s²\].
    pub mu: [f64; 3],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdConfig {
    /// κ^p of eq. (24) \[1/s²\].
    pub kappa_p: [f64; 3],
    /// κ^d of eq. (24) \[1/s\].
    pub kappa_d: [f64; 3],
}

/// μ calibration of section IV.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationConfig {
    /// μ_i = margin × max|v̄_i| of the PD run.
    pub margin: f64,
    /// σ_i = sigma_factor × (0.5Ts·λp + λd)·μ_i; > 1 for condition (vi).
    pub sigma_factor: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserverConfig {
    /// Measurement delay p the observer assumes (eq. 12) \[samples\].
    pub p: usize,
    /// Variance of ζ in eq. (11) \[(rad/s³)²\].
    pub zeta_var: f64,
}

/// Who sets the pace of the trio.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClockMode {
    /// The plant ticks at 1/Ts of CLOCK_MONOTONIC.
    Realtime,
    /// The plant waits for every command and never sleeps.
    Lockstep,
}

impl ClockMode {
    pub fn name(self) -> &'static str {
        match self {
            ClockMode::Realtime => "realtime",
            ClockMode::Lockstep => "lockstep",
        }
    }
}

/// How the controller waits for a sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WakeMode {
    /// An iceoryx2 WaitSet on the encoder event's listener, with a
    /// deadline as watchdog.
    Waitset,
    /// ppoll on the listener's file descriptor directly (the same kernel
    /// wait a WaitSet does, without its per-wake bookkeeping).
    Event,
    /// Spin on the subscriber (needs its own core: it starves a shared one).
    BusyPoll,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingConfig {
    /// Sampling period Ts \[s\].
    pub ts: f64,
    pub mode: ClockMode,
    /// Realtime: τ(k) must arrive this long after tick k \[s\].
    pub command_deadline: f64,
    pub controller_wake: WakeMode,
    /// How long a process waits for its peers at start-up \[s\].
    pub peer_timeout: f64,
    /// How long the plant waits for a supervisor before it starts without one \[s\].
    pub supervisor_wait: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServicesConfig {
    /// Service names are `<prefix>/encoder`, `<prefix>/torque`, …
    pub prefix: String,
    /// Samples each telemetry subscriber buffers: ≥ 100 ms of hiccup.
    pub telemetry_buffer: usize,
}

/// Per-process real-time settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RtConfig {
    /// CPU core to pin to; −1 leaves the process unpinned.
    pub core: i32,
    /// SCHED_FIFO priority 1–99; 0 keeps normal scheduling.
    pub fifo_priority: i32,
    pub mlockall: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RtSection {
    pub plant: RtConfig,
    pub controller: RtConfig,
    pub supervisor: RtConfig,
}

/// Watchdogs and the supervisor's safe-stop policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    /// Plant: this many consecutive missing commands start dynamic braking.
    pub watchdog_misses: u32,
    /// Dynamic braking τ = −b·q̇ \[Nm·s/rad\], saturated, latched to the end of the run.
    pub brake_damping: [f64; 3],
    /// Controlled stop: the reference comes to rest with at most this deceleration \[rad/s²\].
    pub stop_deceleration: f64,
    /// What follows a controlled stop that reached rest (IEC 60204-1): 1, the
    /// plant brakes; 2, the controller holds the position.
    pub stop_category: u8,
    /// The plant escalates to category 0 (braking, latched) when a
    /// controlled stop has not brought every joint to standstill this long
    /// after its deceleration allows \[s\] ...
    pub stop_timeout: f64,
    /// ... when some |e_i| against the stop's reference exceeds this \[rad\] ...
    pub stop_max_error: f64,
    /// ... or when some |q̇_i| above `rest_speed` rises this many samples in a
    /// row once its reference is at rest.
    pub stop_rising_samples: u32,
    /// The rising rule ignores a joint at most this fast \[rad/s\].
    pub rest_speed: f64,
    /// Standstill: every joint within this of where the stop's reference
    /// came to rest \[rad\] (a position window, as IEC 61800-5-2's safe
    /// operating stop monitors it).
    pub standstill_window: f64,
    /// Supervisor policy on/off (off: it only watches and reports).
    pub supervisor_policy: bool,
    /// Controller dead or hung: no controller telemetry for this long while the plant runs \[s\].
    pub controller_silence: f64,
    /// Some s_i outside S^rs for more than this many consecutive samples.
    pub srs_exit_samples: u32,
    /// Some |e_i| above this \[rad\].
    pub max_error: f64,
    /// More than `miss_limit` deadline misses within any `miss_window` \[s\].
    pub miss_limit: u32,
    pub miss_window: f64,
    /// Torque saturated for longer than this \[s\].
    pub saturation_time: f64,
    /// What the controller does once a supervisor it heard from falls silent.
    pub on_supervisor_loss: SupervisorLoss,
    /// Heartbeat silence that counts as the supervisor's loss \[s\].
    pub supervisor_silence: f64,
    /// A remote supervisor (`rrr-supervisor run --remote`, over a bridge)
    /// cannot see the loop's iceoryx2 nodes: telemetry silence this long
    /// marks a gap (link or plant lost) \[s\].
    pub remote_silence: f64,
}

/// The controller's response to a lost supervisor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SupervisorLoss {
    /// Carry on unsupervised (the plant counts the unsupervised ticks).
    Continue,
    /// Perform the controlled stop, as on a safe-stop command.
    Stop,
}

/// What the supervisor records, and how often its writer thread flushes.
/// Recordings stream to disk while the run goes, so a crash loses at most
/// one flush interval.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordingConfig {
    /// The writer thread flushes the CSVs and closes an MCAP chunk at least this often \[s\].
    pub flush_interval: f64,
    /// `trajectory.csv` and `timing.csv` keep every n-th sample (k % n == 0); 0: no CSV.
    pub csv_every: u64,
    /// `run.mcap` keeps every n-th sample (zstd-compressed chunks, one per
    /// flush); 0: no MCAP. At full rate it takes about 0.55 GB an hour.
    pub mcap_every: u64,
    /// `rrr-supervisor --foxglove` sends the telemetry of every n-th sample
    /// (k % n == 0) to a live viewer; its `/tf` goes at 50 Hz. At least 1.
    #[serde(default = "default_foxglove_every")]
    pub foxglove_every: u64,
}

fn default_foxglove_every() -> u64 {
    10
}

/// `rrr-bridge`'s identity on a `quic/…` link (QUIC's TLS 1.3) (mutual TLS: each host shows
/// a certificate the other's CA signed) and the access control it grants
/// by certificate common name. Paths are PEM files; empty: not given.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeConfig {
    /// The CA that signed both hosts' certificates.
    pub ca: String,
    /// This host's certificate and its private key.
    pub certificate: String,
    pub private_key: String,
    /// The common name of the robot's host: it may publish only the
    /// prefix's telemetry.
    pub robot_name: String,
    /// The common name of the operator's host: it may publish only the
    /// prefix's supervisor key.
    pub operator_name: String,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            ca: String::new(),
            certificate: String::new(),
            private_key: String::new(),
            robot_name: "rrr-robot".into(),
            operator_name: "rrr-operator".into(),
        }
    }
}

/// The PEM files `rrr-bridge certs` writes (and prints as JSON): a CA,
/// and the robot's and the operator's certificate and key it signed.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BridgeCertFiles {
    pub ca: std::path::PathBuf,
    pub robot_certificate: std::path::PathBuf,
    pub robot_private_key: std::path::PathBuf,
    pub operator_certificate: std::path::PathBuf,
    pub operator_private_key: std::path::PathBuf,
}

/// A config that cannot run: the field, and the rule it breaks.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError {
    pub field: String,
    pub rule: String,
}

impl ConfigError {
    pub fn new(field: impl Into<String>, rule: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            rule: rule.into(),
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}", self.rule)
        } else {
            write!(f, "{} {}", self.field, self.rule)
        }
    }
}

impl std::error::Error for ConfigError {}

pub(crate) fn check(ok: bool, field: impl Into<String>, rule: &str) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError::new(field, rule))
    }
}

fn finite3(v: &[f64; 3], field: &str) -> Result<(), ConfigError> {
    for (i, x) in v.iter().enumerate() {
        check(
            x.is_finite(),
            format!("{field}[{i}]"),
            "must be a finite number",
        )?;
    }
    Ok(())
}

/// A finite x > 0.
fn positive(x: f64, field: impl Into<String>) -> Result<(), ConfigError> {
    check(x.is_finite() && x > 0.0, field, "must be > 0")
}

/// A finite x >= 0.
fn nonneg(x: f64, field: impl Into<String>) -> Result<(), ConfigError> {
    check(x.is_finite() && x >= 0.0, field, "must be >= 0")
}

fn positive3(v: &[f64; 3], field: &str) -> Result<(), ConfigError> {
    for (i, x) in v.iter().enumerate() {
        positive(*x, format!("{field}[{i}]"))?;
    }
    Ok(())
}

fn nonneg3(v: &[f64; 3], field: &str) -> Result<(), ConfigError> {
    for (i, x) in v.iter().enumerate() {
        nonneg(*x, format!("{field}[{i}]"))?;
    }
    Ok(())
}

/// A TOML or serde error as a [`ConfigError`] that names the field: the
/// table the error lies in, and the key (a missing or unknown field's name
/// from the message, else the key on the error's line).
fn toml_error(text: &str, e: &toml::de::Error) -> ConfigError {
    let msg = e.message().trim_end();
    let Some(span) = e.span() else {
        return ConfigError::new("", format!("invalid config: {msg}"));
    };
    let before = &text[..span.start.min(text.len())];
    let line = before.matches('\n').count() + 1;
    // The table header may be where the span starts (a missing field's span is its table).
    let line_end = text[before.len()..]
        .find('\n')
        .map_or(text.len(), |i| before.len() + i);
    let table = text[..line_end]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|h| h.trim_matches(|c| c == '[' || c == ']').trim().to_string())
        .unwrap_or_default();
    let named = ["missing field `", "unknown field `"]
        .iter()
        .find_map(|p| msg.strip_prefix(p))
        .and_then(|rest| rest.split('`').next())
        .map(str::to_string);
    let on_line = || {
        let start = before.rfind('\n').map_or(0, |i| i + 1);
        let l = text[start..].lines().next().unwrap_or("");
        l.split_once('=')
            .map(|(k, _)| k.trim().trim_matches('"').to_string())
            .filter(|k| !k.is_empty() && !k.starts_with('['))
    };
    let key = named.or_else(on_line);
    let field = match (table.is_empty(), key) {
        (true, Some(k)) => k,
        (false, Some(k)) => format!("{table}.{k}"),
        (false, None) => table,
        (true, None) => String::new(),
    };
    ConfigError::new(field, format!("is invalid: {msg} (line {line})"))
}

impl Config {
    /// Parse TOML text and check every rule.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| toml_error(text, &e))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// `config/default.toml`, the paper's experiment, as built into the crate:
    /// the config of the unit tests and the benches.
    pub fn paper() -> Self {
        // The file is checked by every test that loads it; a broken one is a build defect.
        Self::from_toml_str(PAPER_TOML).unwrap_or_else(|e| panic!("config/default.toml: {e}"))
    }

    /// Read, parse and check a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            ConfigError::new("", format!("cannot read config {}: {e}", path.display()))
        })?;
        Self::from_toml_str(&text)
            .map_err(|e| ConfigError::new(e.field, format!("{} [in {}]", e.rule, path.display())))
    }

    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// Number of samples of the experiment: k = 0 … N−1 covers the dwell
    /// before, the move and the dwell after.
    pub fn samples(&self) -> u64 {
        let r = &self.reference;
        let total = r.dwell_before + r.moves() as f64 * (r.duration + r.dwell_after);
        (total / self.timing.ts).round() as u64 + 1
    }

    /// Every rule a runnable experiment obeys.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_runtime()?;
        self.validate_robot()?;
        self.validate_plant()?;
        self.validate_reference()?;
        self.validate_controller()?;
        self.validate_safety()?;
        self.validate_bridge()?;
        Ok(())
    }

    /// The access control tells the hosts apart by these names alone.
    fn validate_bridge(&self) -> Result<(), ConfigError> {
        let b = &self.bridge;
        for (name, field) in [
            (&b.robot_name, "bridge.robot_name"),
            (&b.operator_name, "bridge.operator_name"),
        ] {
            check(
                !name.is_empty() && name.len() <= 64 && !name.contains(['*', '"', '\\']),
                field,
                "must be 1 to 64 characters, with no * \" or \\",
            )?;
        }
        check(
            b.robot_name != b.operator_name,
            "bridge.operator_name",
            "must differ from bridge.robot_name",
        )
    }

    /// Timing, services and the real-time layout.
    fn validate_runtime(&self) -> Result<(), ConfigError> {
        let ts = self.timing.ts;
        check(ts.is_finite() && ts > 0.0, "timing.ts", "= Ts must be > 0")?;
        let t = &self.timing;
        check(
            t.command_deadline.is_finite() && t.command_deadline > 0.0 && t.command_deadline < ts,
            "timing.command_deadline",
            "must be > 0 and < Ts (the plant integrates after it)",
        )?;
        positive(t.peer_timeout, "timing.peer_timeout")?;
        nonneg(t.supervisor_wait, "timing.supervisor_wait")?;
        let sv = &self.services;
        check(
            !sv.prefix.is_empty()
                && sv.prefix.len() <= 64
                && sv
                    .prefix
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_./".contains(c)),
            "services.prefix",
            "must be 1-64 characters of [A-Za-z0-9-_./]",
        )?;
        let hiccup = (0.1 / ts).ceil() as usize;
        check(
            sv.telemetry_buffer >= hiccup.max(16) && sv.telemetry_buffer <= 1 << 20,
            "services.telemetry_buffer",
            &format!(
                "must hold a 100 ms hiccup: >= {} samples (and <= 2^20)",
                hiccup.max(16)
            ),
        )?;
        for (name, r) in [
            ("plant", &self.rt.plant),
            ("controller", &self.rt.controller),
            ("supervisor", &self.rt.supervisor),
        ] {
            check(
                r.core >= -1 && r.core < 1024,
                format!("rt.{name}.core"),
                "must be -1 (unpinned) or a core index",
            )?;
            check(
                (0..=99).contains(&r.fifo_priority),
                format!("rt.{name}.fifo_priority"),
                "must be 0 (normal scheduling) or 1..=99",
            )?;
        }
        Ok(())
    }

    /// Table I: the links, the motors' limits and friction (eq. 2).
    fn validate_robot(&self) -> Result<(), ConfigError> {
        let r = &self.robot;
        finite3(&r.dh_alpha, "robot.dh_alpha")?;
        finite3(&r.dh_a, "robot.dh_a")?;
        finite3(&r.dh_d, "robot.dh_d")?;
        nonneg(r.gravity, "robot.gravity")?;
        nonneg3(&r.rotor_inertia, "robot.rotor_inertia")?;
        positive3(&r.torque_limit, "robot.torque_limit")?;
        for (i, l) in r.link.iter().enumerate() {
            let f = format!("robot.link[{i}]");
            positive(l.mass, format!("{f}.mass"))?;
            finite3(&l.com, &format!("{f}.com"))?;
            let [ixx, iyy, izz, ixy, ixz, iyz] = l.inertia;
            let m = nalgebra::Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
            check(
                m.iter().all(|x| x.is_finite()) && m.cholesky().is_some(),
                format!("{f}.inertia"),
                "must be a positive definite inertia tensor",
            )?;
        }
        let fr = &r.friction;
        nonneg3(&fr.coulomb, "robot.friction.coulomb")?;
        nonneg3(&fr.static_, "robot.friction.static")?;
        nonneg3(&fr.viscous, "robot.friction.viscous")?;
        check(
            fr.stribeck_velocity.is_finite() && fr.stribeck_velocity > 0.0,
            "robot.friction.stribeck_velocity",
            "= vs must be > 0",
        )?;
        check(
            fr.sgn_eps.is_finite() && fr.sgn_eps >= 0.0,
            "robot.friction.sgn_eps",
            "must be >= 0 (0 = exact sign)",
        )?;
        Ok(())
    }

    /// The simulated plant: integration, encoder, delay p and the flexible joints.
    fn validate_plant(&self) -> Result<(), ConfigError> {
        let ts = self.timing.ts;
        let p = &self.plant;
        check(
            p.substeps >= 1 && p.substeps <= 10_000,
            "plant.substeps",
            "must be in 1..=10000",
        )?;
        check(
            p.min_substeps >= 1 && p.min_substeps <= p.substeps,
            "plant.min_substeps",
            "must be in 1..=plant.substeps",
        )?;
        nonneg(p.friction_scale, "plant.friction_scale")?;
        check(
            p.delay_samples <= MAX_DELAY,
            "plant.delay_samples",
            &format!("= p must be <= {MAX_DELAY}"),
        )?;
        check(
            p.encoder.counts_per_rev >= 1,
            "plant.encoder.counts_per_rev",
            "must be >= 1",
        )?;
        nonneg(p.encoder.noise_std, "plant.encoder.noise_std")?;
        nonneg3(&p.motor.cogging_amplitude, "plant.motor.cogging_amplitude")?;
        nonneg3(&p.motor.cogging_periods, "plant.motor.cogging_periods")?;
        check(
            p.flex.joint.len() <= crate::chain::MAX_DOF - 3,
            "plant.flex.joint",
            &format!("at most {} passive joints", crate::chain::MAX_DOF - 3),
        )?;
        for (i, j) in p.flex.joint.iter().enumerate() {
            let f = |name: &str| format!("plant.flex.joint[{i}].{name}");
            check(
                j.after_link <= 2,
                f("after_link"),
                "must be 0 (base), 1 or 2",
            )?;
            positive(j.stiffness, f("stiffness"))?;
            nonneg(j.damping, f("damping"))?;
            positive(j.inertia, f("inertia"))?;
            // √(k/J) bounds the joint's modes from above: RK4 needs ωh well
            // inside its stability limit of about 2.8.
            // The longest sub-step counts: plant.min_substeps'.
            let omega_h = (j.stiffness / j.inertia).sqrt() * ts / p.min_substeps as f64;
            check(
                !p.flex.enabled || omega_h < 1.0,
                f("stiffness"),
                &format!("sqrt(k/J) times the longest RK4 sub-step is {omega_h:.2}: must be < 1 (raise plant.min_substeps)"),
            )?;
        }
        self.check_friction_stiffness()?;
        Ok(())
    }

    /// The reference motion and its excitation (the identification of Fig. 3).
    fn validate_reference(&self) -> Result<(), ConfigError> {
        let ts = self.timing.ts;
        let rf = &self.reference;
        finite3(&rf.start, "reference.start")?;
        finite3(&rf.distance, "reference.distance")?;
        positive(rf.duration, "reference.duration")?;
        nonneg(rf.dwell_before, "reference.dwell_before")?;
        nonneg(rf.dwell_after, "reference.dwell_after")?;
        check(
            rf.cycles <= 1_000_000,
            "reference.cycles",
            "must be <= 1000000",
        )?;
        nonneg(rf.excitation_rms, "reference.excitation_rms")?;
        check(
            rf.excitation_min_hz.is_finite()
                && rf.excitation_min_hz > 0.0
                && rf.excitation_max_hz >= rf.excitation_min_hz,
            "reference.excitation_min_hz",
            "must be > 0 and <= excitation_max_hz",
        )?;
        check(
            rf.excitation_max_hz < 0.5 / ts
                && (rf.excitation_max_hz / rf.excitation_min_hz) <= 10_000.0,
            "reference.excitation_max_hz",
            "must stay below the Nyquist frequency 1/(2Ts), with at most 10^4 lines",
        )?;
        let edges = &rf.excitation_band_hz;
        check(
            edges.len() <= EXCITATION_MAX_BANDS
                && edges.iter().all(|e| e.is_finite() && *e > 0.0)
                && edges.windows(2).all(|w| w[0] < w[1]),
            "reference.excitation_band_hz",
            "must be at most 8 band edges, each finite and > 0, strictly ascending [Hz]",
        )?;
        check(
            rf.excitation_band_gain.len() == edges.len() + 1
                && rf
                    .excitation_band_gain
                    .iter()
                    .all(|g| g.is_finite() && *g > 0.0 && *g <= 1e6),
            "reference.excitation_band_gain",
            "must hold one gain more than excitation_band_hz has edges, each > 0 and <= 1e6",
        )?;
        nonneg(rf.excitation_fade_s, "reference.excitation_fade_s")?;
        Ok(())
    }

    /// The control laws: DSMC (eq. 15-19, 23) and PD (eq. 24), and calibration.
    fn validate_controller(&self) -> Result<(), ConfigError> {
        let ts = self.timing.ts;
        let d = &self.controller.dsmc;
        for i in 0..3 {
            let (lp, ld) = (d.lambda_p[i], d.lambda_d[i]);
            check(
                lp.is_finite() && ld.is_finite(),
                format!("controller.dsmc.lambda_p[{i}], lambda_d[{i}]"),
                "must be finite",
            )?;
            check(
                ld != 0.0 && lp / ld > 0.0,
                format!("controller.dsmc.lambda_p[{i}] / lambda_d[{i}]"),
                "= beta must be > 0 (eq. 23)",
            )?;
            let rho_ts = d.rho[i] * ts;
            check(
                d.rho[i].is_finite() && (0.0..1.0).contains(&rho_ts),
                format!("controller.dsmc.rho[{i}]"),
                "must satisfy 0 <= rho*Ts < 1 (eq. 18)",
            )?;
            check(
                d.mu[i].is_finite() && d.mu[i] >= 0.0,
                format!("controller.dsmc.mu[{i}]"),
                "must be >= 0 (assumption i)",
            )?;
            let lb = (0.5 * ts * lp + ld).abs();
            check(
                d.sigma[i].is_finite() && d.sigma[i] > lb * d.mu[i] && d.sigma[i] > 0.0,
                format!("controller.dsmc.sigma[{i}]"),
                &format!(
                    "= {} must be > (0.5*Ts*lambda_p + lambda_d)*mu = {} (condition vi, eq. 18)",
                    d.sigma[i],
                    lb * d.mu[i]
                ),
            )?;
        }
        check(
            !self.controller.law.is_empty(),
            "controller.law",
            "must name a control law",
        )?;
        for (key, value) in &self.controller.laws {
            check(
                value.is_table(),
                format!("controller.{key}"),
                "is no key of [controller] (a law's parameters are a table)",
            )?;
        }
        let pd = &self.controller.pd;
        finite3(&pd.kappa_p, "controller.pd.kappa_p")?;
        finite3(&pd.kappa_d, "controller.pd.kappa_d")?;
        let c = &self.controller.calibration;
        positive(c.margin, "controller.calibration.margin")?;
        check(
            c.sigma_factor.is_finite() && c.sigma_factor > 1.0,
            "controller.calibration.sigma_factor",
            "must be > 1 (condition vi needs sigma strictly above the bound)",
        )?;
        Ok(())
    }

    /// The stop rules, the recording, the faults and the observer (eq. 12-13).
    fn validate_safety(&self) -> Result<(), ConfigError> {
        let ts = self.timing.ts;
        let sf = &self.safety;
        check(
            sf.watchdog_misses >= 1,
            "safety.watchdog_misses",
            "must be >= 1",
        )?;
        nonneg3(&sf.brake_damping, "safety.brake_damping")?;
        positive(sf.stop_deceleration, "safety.stop_deceleration")?;
        check(
            matches!(sf.stop_category, 1 | 2),
            "safety.stop_category",
            "must be 1 (brake at rest) or 2 (hold under control)",
        )?;
        positive(sf.stop_timeout, "safety.stop_timeout")?;
        positive(sf.stop_max_error, "safety.stop_max_error")?;
        check(
            sf.stop_rising_samples >= 1,
            "safety.stop_rising_samples",
            "must be >= 1",
        )?;
        positive(sf.rest_speed, "safety.rest_speed")?;
        positive(sf.standstill_window, "safety.standstill_window")?;
        check(
            sf.standstill_window < sf.stop_max_error,
            "safety.standstill_window",
            "must be < safety.stop_max_error",
        )?;
        positive(sf.controller_silence, "safety.controller_silence")?;
        check(
            sf.srs_exit_samples >= 1,
            "safety.srs_exit_samples",
            "must be >= 1",
        )?;
        positive(sf.max_error, "safety.max_error")?;
        check(
            sf.miss_window.is_finite() && sf.miss_window >= ts,
            "safety.miss_window",
            "must be >= Ts",
        )?;
        positive(sf.saturation_time, "safety.saturation_time")?;
        check(
            sf.supervisor_silence.is_finite() && sf.supervisor_silence >= 2.0 * ts,
            "safety.supervisor_silence",
            "must be >= 2 Ts (the heartbeat comes every Ts)",
        )?;
        check(
            sf.remote_silence.is_finite() && sf.remote_silence >= 10.0 * ts,
            "safety.remote_silence",
            "must be >= 10 Ts (telemetry crosses a network)",
        )?;
        let r = &self.recording;
        check(
            r.flush_interval.is_finite() && r.flush_interval > 0.0 && r.flush_interval <= 10.0,
            "recording.flush_interval",
            "must be > 0 and <= 10 s",
        )?;
        check(
            r.foxglove_every >= 1,
            "recording.foxglove_every",
            "must be >= 1 (1: every sample)",
        )?;
        self.faults.validate(self.plant.delay_samples)?;

        let o = &self.observer;
        check(
            o.p <= MAX_DELAY,
            "observer.p",
            &format!("must be <= {MAX_DELAY}"),
        )?;
        positive(o.zeta_var, "observer.zeta_var")?;
        Ok(())
    }

    /// RK4 is stable for λh up to about 2.8. The smoothed Coulomb term has
    /// slope fs/sgn_eps at rest, so the plant's friction ODE has an eigenvalue
    /// of about that times λmax(M⁻¹); keep it well inside
    /// ([`RK4_STIFFNESS_LIMIT`]).
    fn check_friction_stiffness(&self) -> Result<(), ConfigError> {
        let robot = Robot::from_config(&self.robot);
        let friction = robot.friction.scaled(self.plant.friction_scale);
        let slope = friction.max_slope();
        if slope == 0.0 {
            return Ok(());
        }
        let q0 = Vector3::from(self.reference.start);
        let m = robot.mass_matrix(&q0);
        let min_eig = m.symmetric_eigenvalues().min();
        let lam_max_minv = if min_eig > 0.0 {
            1.0 / min_eig
        } else {
            f64::INFINITY
        };
        let h = self.timing.ts / self.plant.substeps as f64;
        let product = slope * lam_max_minv * h;
        check(
            product < RK4_STIFFNESS_LIMIT,
            "robot.friction.sgn_eps",
            &format!(
                "makes the plant's friction ODE too stiff for RK4: fs/sgn_eps * lambda_max(M^-1) * h = {product:.2} must be < {RK4_STIFFNESS_LIMIT} (raise sgn_eps or plant.substeps)"
            ),
        )
    }
}
