//! The control-law interface. A law maps the observer's estimate (or the
//! measured delayed error itself, for a law with its own observer) and the
//! reference to the acceleration command u*(k) of eq. (5). Computed torque
//! (eq. 2, 5), the controlled stop and the plant's command gate stay shared
//! around every law ([`crate::Controller`]).
//!
//! Every method but [`JointLaw::new`] runs on the 1 kHz path: no heap
//! allocation, no lock, no IO, no panic, and the same inputs in the same
//! order give the same bits.

use rrr_common::config::{Config, ConfigError};
use rrr_common::reference::RefPoint;
use serde::{Deserialize, Serialize};

use crate::observer::ObserverDesign;

/// What a law is given at sample k, for the three joints.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawInput {
    pub k: u64,
    /// Whether y(k) arrived. When false, `z` is stale: a law with its own
    /// observer predicts only, like the shared one.
    pub measured: bool,
    /// z_i(k) = y_i(k) − q_r,i(k − p): the delayed, quantized error the
    /// observer's measurement update takes (eq. 13).
    pub z: [f64; 3],
    /// The shared rigid observer (eq. 12–13) after its update at k.
    pub e_bar: [f64; 3],
    pub ed_bar: [f64; 3],
    pub v_bar: [f64; 3],
    /// The reference in effect at k (the controlled stop's, once it began).
    pub r: RefPoint,
    /// The sampling period Ts \[s\].
    pub ts: f64,
}

/// What a law returns at sample k.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LawOutput {
    /// u*(k) of eq. (5) \[rad/s²\].
    pub u_star: [f64; 3],
    /// The error estimate computed torque (eq. 2) is evaluated at,
    /// q̄ = q_r + ē and q̄̇ = q̇_r + ē̇: the shared observer's, unless the law
    /// brings its own.
    pub e_bar: [f64; 3],
    pub ed_bar: [f64; 3],
    /// The reconstructed disturbance v̄ (eq. 3) the law works with.
    pub v_bar: [f64; 3],
    /// The sliding variable (eq. 15, or the law's own) and the half-width of
    /// its S^rs (eq. 19a). A non-sliding law reports the DSMC's, for
    /// comparison, or zeros.
    pub s: [f64; 3],
    pub s_bound: [f64; 3],
}

impl LawOutput {
    /// The shared observer's estimate, and u* still to be set.
    #[inline]
    pub fn from_observer(x: &LawInput) -> Self {
        Self {
            e_bar: x.e_bar,
            ed_bar: x.ed_bar,
            v_bar: x.v_bar,
            ..Self::default()
        }
    }
}

/// One parameter of a law, per joint, for reports and the live view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    pub name: String,
    pub unit: String,
    pub value: [f64; 3],
}

impl Parameter {
    pub fn new(name: &str, unit: &str, value: [f64; 3]) -> Self {
        Self {
            name: name.into(),
            unit: unit.into(),
            value,
        }
    }
}

/// A law's observer: its state count per joint and the quality of its
/// design (eq. 12–13, or the law's own model).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObserverInfo {
    pub model: String,
    pub states: usize,
    /// max |eig| of the estimation-error dynamics, per joint: < 1 is stable.
    pub spectral_radius: [f64; 3],
    /// ‖P − Ric(P)‖ / ‖P‖ of its DARE, per joint.
    pub dare_residual: [f64; 3],
}

impl ObserverInfo {
    /// The shared rigid observer of eq. (12–13).
    pub fn rigid(d: &ObserverDesign) -> Self {
        Self {
            model: format!(
                "double integrator + disturbance + delay p = {} (eq. 12)",
                d.p
            ),
            states: d.states(),
            spectral_radius: [d.spectral_radius; 3],
            dare_residual: [d.dare_residual; 3],
        }
    }
}

/// A joint-space control law. Implement it in one file under `laws/` and
/// add one line to the registry in `laws/mod.rs`.
pub trait JointLaw: Clone + core::fmt::Debug + Send + Sized {
    /// What `controller.law` and `--controller` call it.
    const NAME: &'static str;
    /// Whether it keeps s inside S^rs: the supervisor then applies its S^rs
    /// rule (`safety.srs_exit_samples`) and reports the share inside.
    const SLIDING: bool;
    /// Its config section under `[controller]` (a key of
    /// `controller.laws` for a law beyond the paper's two).
    const SECTION: &'static str;

    /// Design it from the config, checking its section: a broken rule is a
    /// [`ConfigError`] naming the field (exit 2). Runs once; may allocate.
    fn new(cfg: &Config, observer: &ObserverDesign) -> Result<Self, ConfigError>;

    /// u*(k) from the estimate or the measurement, and the reference.
    fn step(&mut self, x: &LawInput) -> LawOutput;

    /// After τ(k) is sent with `u_star`: the law's own time update (its
    /// observer's eq.-13-like prediction, its filters' states).
    fn predict(&mut self, u_star: &[f64; 3]);

    /// τ(k) will not reach the plant, which holds τ(k−1) = the law's
    /// `last_u_star`: a prediction-only step with it.
    fn coast(&mut self, last_u_star: &[f64; 3]);

    /// Back to the state at k = 0.
    fn reset(&mut self);

    /// Its parameters (allocates: not for the loop).
    fn parameters(&self) -> Vec<Parameter>;

    /// Its own observer, or `None` when it uses the shared rigid one.
    fn observer(&self) -> Option<ObserverInfo> {
        None
    }
}
