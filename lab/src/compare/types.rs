//! compare.json: the one definition of the comparison's results.
//! COMPARE.md is rendered from these (`render`), never the other way.

use serde::{Deserialize, Serialize};

use crate::margins::Margins;

/// The whole of compare.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Compare {
    /// The shortened experiment and the coarse knob grid.
    pub quick: bool,
    /// The experiment every run starts from.
    pub config: String,
    /// The identified FRF of joint 1 the predictions use (none: no predictions).
    pub frf: Option<String>,
    /// When the motion ends and the rest begins \[s\] (dwell_before + duration).
    pub move_end_s: f64,
    pub laws: Vec<LawResult>,
    /// Laws asked for but not registered, knobs not wired, and the like.
    pub notes: Vec<String>,
}

/// One law: its lockstep run, its realtime run's compute time, its knob's limit.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LawResult {
    pub name: String,
    pub sliding: bool,
    /// Per joint, from the lockstep run on the config as given.
    pub joints: [JointMeasures; 3],
    /// Controller compute time of the realtime run \[ns\].
    pub compute_p50_ns: u64,
    pub compute_p99_ns: u64,
    /// The loop predicted from the FRF at the config's parameters (joint 1).
    pub predicted: Option<Prediction>,
    pub limit: Option<Limit>,
}

/// The measures of one joint in one run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointMeasures {
    /// e = q − q_r (eq. 6) from the start of the move to its end \[rad\].
    pub max_e_motion: f64,
    pub rms_e_motion: f64,
    /// e after the move's end, at rest \[rad\].
    pub max_e_rest: f64,
    pub rms_e_rest: f64,
    /// ∫ PSD over 15–35 Hz of e \[rad²\] and of τ \[Nm²\], over the whole run.
    pub e_band_energy: f64,
    pub tau_band_energy: f64,
    /// τ rms \[Nm\] and total variation Σ|Δτ| \[Nm\].
    pub tau_rms: f64,
    pub tau_variation: f64,
    /// Share of samples inside S^rs from the first entry on (sliding laws).
    pub inside_srs: Option<f64>,
}

/// The loop L = −C·P of joint 1: C the law's response z → u*, P the FRF.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    pub margins: Margins,
    /// The impulse that gave C kept s inside S^rs (C is the linear law).
    pub linear: bool,
}

impl Prediction {
    /// Unstable on the FRF: the Nyquist count of L finds closed-loop poles
    /// outside the unit circle.
    pub fn unstable(&self) -> bool {
        self.margins.unstable()
    }
}

/// The stability limit of a law's knob, measured through the trio and predicted.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Limit {
    /// "beta" (rigid pole, rad/s) or "crossover" (Hz).
    pub knob: String,
    pub unit: String,
    /// Every value run, ascending.
    pub points: Vec<KnobPoint>,
    /// Largest value below which every run was stable, and the first unstable one.
    pub stable_max: Option<f64>,
    pub unstable_min: Option<f64>,
    /// The first value of the prediction grid unstable on the FRF.
    pub predicted_unstable_min: Option<f64>,
    /// The prediction at `stable_max`.
    pub predicted_at_limit: Option<Prediction>,
}

/// One value of the knob: a lockstep trio run, and the prediction.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct KnobPoint {
    pub value: f64,
    pub stable: bool,
    /// Why not stable (none when stable).
    pub why: Option<String>,
    pub max_e: f64,
    pub predicted: Option<Prediction>,
}
