//! The controller of the paper: Kalman observer (eq. 12–13), a control law
//! from the registry in [`laws`] (the DSMC of eq. 15–19, the PD baseline of
//! eq. 24, and the laws beyond the paper), and computed torque (eq. 2, 5).
//!
//! [`Controller::step`] is the per-sample critical path: allocation-free,
//! lock-free and without IO.

#![forbid(unsafe_code)]

pub mod calibrate;
pub mod calibrate_cli;
pub mod dsmc;
pub mod flex;
pub mod gains;
pub mod law;
pub mod laws;
pub mod observer;
pub mod process;

use nalgebra::Vector3;
use rrr_common::config::{Config, FrictionVelocity};
use rrr_common::msg::ControlSignals;
use rrr_common::reference::{RefPoint, StopProfile};
use rrr_common::{Reference, Robot};

pub use dsmc::{equivalent_pd, Dsmc, Pd};
pub use law::{JointLaw, LawInput, LawOutput};
pub use laws::Law;
pub use observer::{JointObserver, ObserverDesign};

/// Everything the controller computed at sample k.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControlOutput {
    pub k: u64,
    /// Whether y(k) arrived (false: prediction-only observer step).
    pub measured: bool,
    pub signals: ControlSignals,
}

/// The controller of all three joints.
#[derive(Clone, Debug)]
pub struct Controller {
    robot: Robot,
    reference: Reference,
    law: Law,
    friction_velocity: FrictionVelocity,
    ts: f64,
    p: usize,
    observers: [JointObserver; 3],
    /// z(k) = y(k) − q_r(k−p) of the last update, for the law.
    z: [f64; 3],
    /// u*(k−1): what the plant is assumed to apply when τ(k) is not sent.
    last_u_star: [f64; 3],
    stop: Option<StopProfile>,
    stop_deceleration: f64,
}

/// ζ_var·γγᵀ and η_var = Δ²/12 of the encoder step Δ.
pub fn eta_var(cfg: &Config) -> f64 {
    let delta = 2.0 * std::f64::consts::PI / cfg.plant.encoder.counts_per_rev as f64;
    delta * delta / 12.0
}

/// The observer (13) of `cfg`: its p and ζ_var, η_var of its encoder.
pub fn observer_design(cfg: &Config) -> Result<ObserverDesign, String> {
    ObserverDesign::new(
        cfg.observer.p,
        cfg.timing.ts,
        cfg.observer.zeta_var,
        eta_var(cfg),
    )
}

impl Controller {
    /// Design the observer and the control law `controller.law` names.
    /// Allocates; call once.
    pub fn new(cfg: &Config) -> Result<Self, String> {
        let design = observer_design(cfg)?;
        let law = Law::new(cfg, &design).map_err(|e| e.to_string())?;
        Ok(Self {
            robot: Robot::from_config(&cfg.robot),
            reference: Reference::from_config(&cfg.reference),
            law,
            friction_velocity: cfg.controller.friction_velocity,
            ts: cfg.timing.ts,
            p: cfg.observer.p,
            observers: [JointObserver::new(&design); 3],
            z: [0.0; 3],
            last_u_star: [0.0; 3],
            stop: None,
            stop_deceleration: cfg.safety.stop_deceleration,
        })
    }

    /// The reference in effect at sample k (eq. 5 tracks it).
    #[inline]
    pub fn reference_at(&self, k: i64) -> RefPoint {
        match &self.stop {
            Some(s) if k >= s.k0 as i64 => s.at((k - s.k0 as i64) as f64 * self.ts),
            _ => self.reference.at_sample(k, self.ts),
        }
    }

    /// Safe stop from sample k on: bring the reference to rest with bounded
    /// deceleration, then hold it (gravity is compensated by h in eq. 2).
    pub fn begin_safe_stop(&mut self, k: u64) {
        if self.stop.is_none() {
            let r = self.reference_at(k as i64);
            self.stop = Some(StopProfile {
                k0: k,
                q0: r.q,
                qd0: r.qd,
                deceleration: self.stop_deceleration,
            });
        }
    }

    pub fn safe_stop(&self) -> Option<&StopProfile> {
        self.stop.as_ref()
    }

    pub fn law(&self) -> &Law {
        &self.law
    }

    /// τ(k) from y(k): eq. (13) update, the feedback law, eq. (2) and (5),
    /// then the eq. (13) time update to x̂(k+1).
    #[inline]
    pub fn step(&mut self, k: u64, y: &[f64; 3]) -> ControlOutput {
        let delayed = self.reference_at(k as i64 - self.p as i64);
        for i in 0..3 {
            self.z[i] = y[i] - delayed.q[i];
            self.observers[i].update(self.z[i]);
        }
        let mut out = self.control(k, true);
        for i in 0..3 {
            out.signals.reconstruction[i] =
                y[i] - (delayed.q[i] + self.observers[i].e_bar_delayed());
        }
        out
    }

    /// τ(k) without y(k) (a lost sample): a prediction-only observer step.
    #[inline]
    pub fn step_without_sample(&mut self, k: u64) -> ControlOutput {
        for obs in &mut self.observers {
            obs.skip_update();
        }
        self.control(k, false)
    }

    /// Observer time update only, for a sample whose τ(k) the plant will not
    /// get: the plant holds τ(k−1), so predict with u*(k−1).
    #[inline]
    pub fn coast(&mut self) {
        for i in 0..3 {
            self.observers[i].skip_update();
            self.observers[i].predict(self.last_u_star[i]);
        }
        self.law.coast(&self.last_u_star);
    }

    #[inline]
    fn control(&mut self, k: u64, measured: bool) -> ControlOutput {
        let r = self.reference_at(k as i64);
        let obs = &self.observers;
        let law = self.law.step(&LawInput {
            k,
            measured,
            z: self.z,
            e_bar: core::array::from_fn(|i| obs[i].e_bar()),
            ed_bar: core::array::from_fn(|i| obs[i].ed_bar()),
            v_bar: core::array::from_fn(|i| obs[i].v_bar()),
            r,
            ts: self.ts,
        });
        let u_star = Vector3::from(law.u_star);
        // eq. (2) with u = q̈_r + u* (eq. 5), at q̄ = q_r + ē, q̄̇ = q̇_r + ē̇.
        let q_bar = r.q + Vector3::from(law.e_bar);
        let qd_bar = r.qd + Vector3::from(law.ed_bar);
        let qd_friction = match self.friction_velocity {
            FrictionVelocity::Reference => r.qd,
            FrictionVelocity::Estimate => qd_bar,
        };
        let tau = self.robot.mass_matrix(&q_bar) * (r.qdd + u_star)
            + self.robot.h(&q_bar, &qd_bar, &qd_friction);
        for i in 0..3 {
            self.observers[i].predict(law.u_star[i]);
        }
        self.law.predict(&law.u_star);
        self.last_u_star = law.u_star;
        ControlOutput {
            k,
            measured,
            signals: ControlSignals {
                q_r: [r.q[0], r.q[1], r.q[2]],
                e_bar: law.e_bar,
                ed_bar: law.ed_bar,
                v_bar: law.v_bar,
                s: law.s,
                s_bound: law.s_bound,
                u_star: law.u_star,
                tau: [tau[0], tau[1], tau[2]],
                ..Default::default()
            },
        }
    }
}
