//! The "true" RRR robot that the controller never sees inside: rigid-body
//! dynamics (eq. 1) with friction above the nominal model, a flexible base
//! about z0, a quantizing encoder and a measurement delay of p samples
//! (eq. 10).
//!
//! [`Plant::step`] is deterministic and allocation-free: the same config and
//! the same torques give bit-identical samples.

#![forbid(unsafe_code)]

pub mod gate;
pub mod process;

use nalgebra::{SVector, Vector3};
use rrr_common::config::{Config, MAX_DELAY};
use rrr_common::{Friction, Robot};

/// Plant state: absolute link angles φ (φ1 = θb + q1), their rates, and
/// the base angle θb with its rate.
type State = SVector<f64, 8>;

/// Ring length of the delay line: one more than the largest delay.
const HISTORY: usize = MAX_DELAY + 1;

/// Base flexibility: J_b θ̈b = −k_b θb − c_b θ̇b − (τ1 − τf1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseFlex {
    pub inertia: f64,
    pub stiffness: f64,
    pub damping: f64,
}

impl BaseFlex {
    /// k_b from ω² = k_b (1/J_b + 1/M11(q0)); c_b = 2ζω·J_eff with
    /// J_eff = J_b·M11/(J_b + M11), the mode's effective inertia.
    pub fn from_mode(inertia: f64, m11: f64, frequency_hz: f64, zeta: f64) -> Self {
        let omega = 2.0 * std::f64::consts::PI * frequency_hz;
        let j_eff = inertia * m11 / (inertia + m11);
        Self {
            inertia,
            stiffness: omega * omega * j_eff,
            damping: 2.0 * zeta * omega * j_eff,
        }
    }
}

/// One encoder output y(k): the quantized positions of sample k − p.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EncoderSample {
    pub k: u64,
    /// y(k) \[rad\] = counts × resolution.
    pub y: [f64; 3],
    pub counts: [i64; 3],
    /// Encoder step Δ \[rad\].
    pub resolution: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Measurement {
    y: [f64; 3],
    counts: [i64; 3],
}

/// What the plant did with one torque command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Applied {
    /// Torque after saturation, held over [k, k+1] \[Nm\].
    pub tau: [f64; 3],
    pub saturated: [bool; 3],
}

/// Deterministic white noise (SplitMix64 + Box–Muller): no allocation, and
/// the same seed gives the same sequence on every machine.
#[derive(Clone, Debug)]
struct Noise {
    state: u64,
}

impl Noise {
    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64)
    }
    fn gaussian(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

#[derive(Clone, Debug)]
pub struct Plant {
    robot: Robot,
    friction: Friction,
    base: Option<BaseFlex>,
    x: State,
    k: u64,
    ts: f64,
    substeps: u32,
    delay: usize,
    quantize: bool,
    resolution: f64,
    noise_std: f64,
    noise: Noise,
    /// Measurement of sample j at history[j % HISTORY].
    history: [Measurement; HISTORY],
}

impl Plant {
    /// The plant at k = 0, at rest at the reference start q0.
    pub fn new(cfg: &Config) -> Self {
        let robot = Robot::from_config(&cfg.robot);
        let friction = robot.friction.scaled(cfg.plant.friction_scale);
        let q0 = Vector3::from(cfg.reference.start);
        let b = &cfg.plant.base;
        let base = b.enabled.then(|| {
            BaseFlex::from_mode(
                b.inertia,
                robot.mass_matrix(&q0)[(0, 0)],
                b.frequency_hz,
                b.damping_ratio,
            )
        });
        let mut x = State::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&q0);
        let mut plant = Self {
            robot,
            friction,
            base,
            x,
            k: 0,
            ts: cfg.timing.ts,
            substeps: cfg.plant.substeps,
            delay: cfg.plant.delay_samples,
            quantize: cfg.plant.encoder.quantize,
            resolution: 2.0 * std::f64::consts::PI / cfg.plant.encoder.counts_per_rev as f64,
            noise_std: cfg.plant.encoder.noise_std,
            noise: Noise {
                state: cfg.plant.encoder.seed,
            },
            history: [Measurement::default(); HISTORY],
        };
        let c0 = plant.measure();
        plant.history = [c0; HISTORY];
        plant
    }

    /// Place the robot at (q, q̇) with the base at rest, and refill the
    /// delay line with that position (for tests and free-motion studies).
    pub fn set_state(&mut self, q: &[f64; 3], qd: &[f64; 3]) {
        self.x = State::zeros();
        for i in 0..3 {
            self.x[i] = q[i];
            self.x[3 + i] = qd[i];
        }
        let m = self.measure();
        self.history = [m; HISTORY];
    }

    /// Current sample index k.
    pub fn k(&self) -> u64 {
        self.k
    }

    pub fn ts(&self) -> f64 {
        self.ts
    }

    pub fn delay(&self) -> usize {
        self.delay
    }

    /// Change the measurement delay from now on (fault injection: p → p + d).
    pub fn set_delay(&mut self, delay: usize) {
        self.delay = delay.min(MAX_DELAY);
    }

    pub fn base(&self) -> Option<BaseFlex> {
        self.base
    }

    /// True joint positions q (q1 relative to the base, as the encoder sees it).
    pub fn q(&self) -> [f64; 3] {
        [self.x[0] - self.x[6], self.x[1], self.x[2]]
    }

    /// True joint speeds q̇.
    pub fn qd(&self) -> [f64; 3] {
        [self.x[3] - self.x[7], self.x[4], self.x[5]]
    }

    /// Base deflection θb and its rate.
    pub fn base_angle(&self) -> (f64, f64) {
        (self.x[6], self.x[7])
    }

    /// Total mechanical energy: robot kinetic + potential, plus the base's
    /// kinetic and spring energy \[J\].
    pub fn energy(&self) -> f64 {
        let phi = Vector3::new(self.x[0], self.x[1], self.x[2]);
        let phid = Vector3::new(self.x[3], self.x[4], self.x[5]);
        let mut e = self.robot.kinetic_energy(&phi, &phid) + self.robot.potential_energy(&phi);
        if let Some(b) = self.base {
            e +=
                0.5 * b.inertia * self.x[7] * self.x[7] + 0.5 * b.stiffness * self.x[6] * self.x[6];
        }
        e
    }

    /// The encoder's reading of the current true position: noise, then
    /// rounding to the nearest count (zero-mean error of variance Δ²/12).
    fn measure(&mut self) -> Measurement {
        let q = self.q();
        let mut m = Measurement::default();
        for i in 0..3 {
            let mut qi = q[i];
            if self.noise_std > 0.0 {
                qi += self.noise_std * self.noise.gaussian();
            }
            m.counts[i] = (qi / self.resolution).round() as i64;
            m.y[i] = if self.quantize {
                m.counts[i] as f64 * self.resolution
            } else {
                qi
            };
        }
        m
    }

    /// y(k) of eq. (10): the position of sample k − p (q0 before the start).
    pub fn output(&self) -> EncoderSample {
        let j = self.k.saturating_sub(self.delay as u64);
        let m = self.history[(j % HISTORY as u64) as usize];
        EncoderSample {
            k: self.k,
            y: m.y,
            counts: m.counts,
            resolution: self.resolution,
        }
    }

    /// Saturate τ(k), integrate [k, k+1] with RK4 and advance to k + 1.
    pub fn step(&mut self, tau_cmd: &[f64; 3]) -> Applied {
        let mut tau = Vector3::zeros();
        let mut saturated = [false; 3];
        for i in 0..3 {
            let lim = self.robot.torque_limit[i];
            let t = if tau_cmd[i].is_finite() {
                tau_cmd[i]
            } else {
                0.0
            };
            tau[i] = t.clamp(-lim, lim);
            saturated[i] = t.abs() > lim || !tau_cmd[i].is_finite();
        }
        let h = self.ts / self.substeps as f64;
        for _ in 0..self.substeps {
            let x = self.x;
            let k1 = self.derivative(&x, &tau);
            let k2 = self.derivative(&(x + k1 * (0.5 * h)), &tau);
            let k3 = self.derivative(&(x + k2 * (0.5 * h)), &tau);
            let k4 = self.derivative(&(x + k3 * h), &tau);
            self.x = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        self.k += 1;
        let c = self.measure();
        self.history[(self.k % HISTORY as u64) as usize] = c;
        Applied {
            tau: [tau[0], tau[1], tau[2]],
            saturated,
        }
    }

    /// ẋ of the robot on its flexible base, eq. (1) in absolute coordinates.
    #[inline]
    fn derivative(&self, x: &State, tau: &Vector3<f64>) -> State {
        let phi = Vector3::new(x[0], x[1], x[2]);
        let phid = Vector3::new(x[3], x[4], x[5]);
        let qd_rel = Vector3::new(x[3] - x[7], x[4], x[5]);
        let tau_f = self.friction.torque(&qd_rel);
        let frames = self.robot.frames(&phi);
        let m = self.robot.mass_matrix_in(&frames);
        let rhs = tau
            - tau_f
            - self
                .robot
                .rnea_in(&frames, &phid, &Vector3::zeros(), self.robot.gravity);
        let phidd = m
            .cholesky()
            .map(|c| c.solve(&rhs))
            .unwrap_or_else(Vector3::zeros);
        let mut dx = State::zeros();
        dx.fixed_rows_mut::<3>(0).copy_from(&phid);
        dx.fixed_rows_mut::<3>(3).copy_from(&phidd);
        if let Some(b) = &self.base {
            dx[6] = x[7];
            dx[7] = (-b.stiffness * x[6] - b.damping * x[7] - (tau[0] - tau_f[0])) / b.inertia;
        }
        dx
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_motion_conserves_energy_without_friction_and_base() {
        let mut cfg = rrr_common::Config::paper();
        cfg.plant.friction_scale = 0.0;
        cfg.plant.base.enabled = false;
        let mut plant = Plant::new(&cfg);
        plant.set_state(&[0.2, 0.4, -0.9], &[1.5, -2.0, 3.0]);
        let e0 = plant.energy();
        let mut worst: f64 = 0.0;
        for _ in 0..1000 {
            plant.step(&[0.0; 3]);
            worst = worst.max(((plant.energy() - e0) / e0).abs());
        }
        assert!(worst < 1e-6, "relative energy drift {worst:e} over 1 s");
        // And the robot really moved.
        assert!((plant.q()[2] + 0.9).abs() > 0.5);
    }

    #[test]
    fn base_and_link_exchange_energy_without_loss_when_undamped() {
        let mut cfg = rrr_common::Config::paper();
        cfg.plant.friction_scale = 0.0;
        cfg.plant.base.damping_ratio = 0.0;
        let mut plant = Plant::new(&cfg);
        plant.set_state(&[0.0, 0.3, -0.5], &[2.0, 0.0, 0.0]);
        let e0 = plant.energy();
        for _ in 0..1000 {
            // A constant motor torque is internal between base and link 1: it
            // does work, so energy is checked with τ = 0 only.
            plant.step(&[0.0; 3]);
        }
        assert!(((plant.energy() - e0) / e0).abs() < 1e-6);
    }
}
