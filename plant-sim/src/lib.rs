//! The "true" RRR robot that the controller never sees inside: the rigid
//! chain of eq. (1) with passive elastic joints inserted (base compliance
//! about x0, y0, z0 and lumped link compliances, section III), friction
//! above the nominal model and motor cogging (both part of τ_v), a
//! quantizing encoder and a measurement delay of p samples (eq. 10).
//!
//! [`Plant::step`] is deterministic and allocation-free: the same config and
//! the same torques give bit-identical samples.

#![forbid(unsafe_code)]

pub mod gate;
pub mod process;
pub mod stop;

use nalgebra::{DMatrix, SVector, Vector3};
use rrr_common::chain::{
    cholesky, cholesky_inverse_diagonal, cholesky_solve, Chain, DofMat, DofVec, Joint, MAX_DOF,
};
use rrr_common::config::{Config, FlexConfig, MAX_DELAY, RK4_STIFFNESS_LIMIT};
use rrr_common::{Friction, Robot};

/// Plant state: the chain's joint angles θ (actuated and passive), then
/// their rates.
type State = SVector<f64, { 2 * MAX_DOF }>;

/// Ring length of the delay line: one more than the largest delay.
const HISTORY: usize = MAX_DELAY + 1;

/// One passive joint of the chain: −k θ − c θ̇ acts on it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Passive {
    pub index: usize,
    pub stiffness: f64,
    pub damping: f64,
}

/// The true robot's mechanics: the rigid robot's three DH joints with the
/// passive joints of `plant.flex` inserted into the chain. Each motor's
/// torque acts between the two bodies it joins, and each encoder measures
/// its joint against its own stator: q_i = θ of motor i's joint.
#[derive(Clone, Debug, PartialEq)]
pub struct ElasticChain {
    pub chain: Chain,
    /// Chain index of motor i's joint.
    pub motor: [usize; 3],
    passive: [Passive; MAX_DOF - 3],
    n_passive: usize,
}

impl ElasticChain {
    pub fn new(robot: &Robot, flex: &FlexConfig) -> Self {
        let dh = robot.chain();
        let mut joints = Vec::with_capacity(MAX_DOF);
        let mut passive = [Passive::default(); MAX_DOF - 3];
        let mut n_passive = 0;
        let mut motor = [0; 3];
        for (i, m) in motor.iter_mut().enumerate() {
            for pj in flex
                .joint
                .iter()
                .filter(|j| flex.enabled && j.after_link == i)
            {
                passive[n_passive] = Passive {
                    index: joints.len(),
                    stiffness: pj.stiffness,
                    damping: pj.damping,
                };
                n_passive += 1;
                joints.push(Joint::passive(pj.axis, pj.inertia));
            }
            *m = joints.len();
            joints.push(*dh.joint(i));
        }
        Self {
            chain: Chain::new(&joints),
            motor,
            passive,
            n_passive,
        }
    }

    pub fn passive(&self) -> &[Passive] {
        &self.passive[..self.n_passive]
    }

    /// Chain coordinates with the motors at `q` and the passive joints at 0.
    fn theta(&self, q: &[f64; 3]) -> DofVec {
        let mut t = DofVec::zeros();
        for i in 0..3 {
            t[self.motor[i]] = q[i];
        }
        t
    }

    /// The undamped chain linearized at rest at θ: ω² and mode shapes of
    /// K v = ω² M v, ascending (zeros for the free motors). Allocates.
    pub fn modes(&self, theta: &DofVec) -> (Vec<f64>, DMatrix<f64>) {
        let n = self.chain.dof();
        let m = self.chain.mass_matrix_in(&self.chain.frames(theta));
        let m = DMatrix::from_fn(n, n, |i, j| m[(i, j)]);
        let k = self.stiffness_matrix();
        let k = DMatrix::from_fn(n, n, |i, j| k[(i, j)]);
        let Some(li) = m.cholesky().and_then(|c| c.l().try_inverse()) else {
            return (vec![f64::NAN; n], DMatrix::zeros(n, n));
        };
        let eig = (&li * &k * li.transpose()).symmetric_eigen();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let shapes = li.transpose() * &eig.eigenvectors;
        (
            order.iter().map(|&i| eig.eigenvalues[i]).collect(),
            DMatrix::from_fn(n, n, |r, c| shapes[(r, order[c])]),
        )
    }

    /// Natural frequencies of the passive modes at θ \[Hz\].
    pub fn natural_frequencies_hz(&self, theta: &DofVec) -> Vec<f64> {
        let (w2, _) = self.modes(theta);
        w2.into_iter()
            .skip(3)
            .map(|w| w.max(0.0).sqrt() / (2.0 * std::f64::consts::PI))
            .collect()
    }

    /// Linearized stiffness K (passive springs only) at the chain's indices.
    pub fn stiffness_matrix(&self) -> DofMat {
        let mut k = DofMat::zeros();
        for p in self.passive() {
            k[(p.index, p.index)] = p.stiffness;
        }
        k
    }
}

/// Motor cogging τ_cog,i = A_i sin(n_i q_i), part of τ_v in eq. (1).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Cogging {
    amplitude: [f64; 3],
    periods: [f64; 3],
}

impl Cogging {
    #[inline]
    fn torque(&self, i: usize, q: f64) -> f64 {
        if self.amplitude[i] == 0.0 {
            0.0
        } else {
            self.amplitude[i] * (self.periods[i] * q).sin()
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
    elastic: ElasticChain,
    friction: Friction,
    cogging: Cogging,
    x: State,
    k: u64,
    ts: f64,
    substeps: u32,
    min_substeps: u32,
    delay: usize,
    quantize: bool,
    resolution: f64,
    noise_std: f64,
    noise: Noise,
    /// Measurement of sample j at history[j % HISTORY].
    history: [Measurement; HISTORY],
}

impl Plant {
    /// The plant at k = 0, at rest at the reference start q0 (the passive
    /// joints deflected by gravity).
    pub fn new(cfg: &Config) -> Self {
        let robot = Robot::from_config(&cfg.robot);
        let friction = robot.friction.scaled(cfg.plant.friction_scale);
        let m = &cfg.plant.motor;
        let mut plant = Self {
            elastic: ElasticChain::new(&robot, &cfg.plant.flex),
            robot,
            friction,
            cogging: Cogging {
                amplitude: m.cogging_amplitude,
                periods: m.cogging_periods,
            },
            x: State::zeros(),
            k: 0,
            ts: cfg.timing.ts,
            substeps: cfg.plant.substeps,
            min_substeps: cfg.plant.min_substeps,
            delay: cfg.plant.delay_samples,
            quantize: cfg.plant.encoder.quantize,
            resolution: 2.0 * std::f64::consts::PI / cfg.plant.encoder.counts_per_rev as f64,
            noise_std: cfg.plant.encoder.noise_std,
            noise: Noise {
                state: cfg.plant.encoder.seed,
            },
            history: [Measurement::default(); HISTORY],
        };
        plant.set_state(&cfg.reference.start, &[0.0; 3]);
        plant
    }

    /// Place the robot at (q, q̇), the passive joints at rest in their
    /// static deflection under gravity, and refill the delay line with that
    /// position (for tests and free-motion studies).
    pub fn set_state(&mut self, q: &[f64; 3], qd: &[f64; 3]) {
        let e = &self.elastic;
        let mut theta = e.theta(q);
        // k θ_p = −g_p(θ): a fixed point, contracting while k ≫ ∂g/∂θ.
        for _ in 0..50 {
            let g = e.chain.rnea_in(
                &e.chain.frames(&theta),
                &DofVec::zeros(),
                &DofVec::zeros(),
                self.robot.gravity,
            );
            for p in e.passive() {
                theta[p.index] = -g[p.index] / p.stiffness;
            }
        }
        self.x = State::zeros();
        self.x.fixed_rows_mut::<MAX_DOF>(0).copy_from(&theta);
        for i in 0..3 {
            self.x[MAX_DOF + e.motor[i]] = qd[i];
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

    pub fn elastic(&self) -> &ElasticChain {
        &self.elastic
    }

    /// The chain's joint angles θ (motors and passive joints) and rates.
    pub fn chain_state(&self) -> (DofVec, DofVec) {
        (
            self.x.fixed_rows::<MAX_DOF>(0).into(),
            self.x.fixed_rows::<MAX_DOF>(MAX_DOF).into(),
        )
    }

    /// Place the chain at (θ, θ̇) directly and refill the delay line.
    pub fn set_chain_state(&mut self, theta: &DofVec, rate: &DofVec) {
        self.x.fixed_rows_mut::<MAX_DOF>(0).copy_from(theta);
        self.x.fixed_rows_mut::<MAX_DOF>(MAX_DOF).copy_from(rate);
        let m = self.measure();
        self.history = [m; HISTORY];
    }

    /// True joint positions q: each motor's joint against its own stator.
    pub fn q(&self) -> [f64; 3] {
        self.elastic.motor.map(|i| self.x[i])
    }

    /// True joint speeds q̇.
    pub fn qd(&self) -> [f64; 3] {
        self.elastic.motor.map(|i| self.x[MAX_DOF + i])
    }

    /// Total mechanical energy: the chain's kinetic and potential energy
    /// plus the passive springs' \[J\].
    pub fn energy(&self) -> f64 {
        let (theta, rate) = self.chain_state();
        let c = &self.elastic.chain;
        let mut e =
            c.kinetic_energy(&theta, &rate) + c.potential_energy(&theta, self.robot.gravity);
        for p in self.elastic.passive() {
            e += 0.5 * p.stiffness * theta[p.index] * theta[p.index];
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
        self.sample_of(self.k)
    }

    /// y(k + 1) before step k is integrated, when p ≥ 1: eq. (10) reads
    /// q(k + 1 − p), already in the delay line, so τ(k) cannot change it.
    /// The pipelined lockstep publishes it while it integrates. None for p = 0.
    pub fn output_ahead(&self) -> Option<EncoderSample> {
        (self.delay >= 1).then(|| self.sample_of(self.k + 1))
    }

    fn sample_of(&self, k: u64) -> EncoderSample {
        let j = k.saturating_sub(self.delay as u64);
        let m = self.history[(j % HISTORY as u64) as usize];
        EncoderSample {
            k,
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
        // (M⁻¹)_ii only when the count may vary: the fixed step needs none.
        let adaptive = self.min_substeps < self.substeps;
        let (first, minv) = self.dynamics(&self.x, &tau, adaptive);
        let n = self.substeps_for(&first, &minv);
        let h = self.ts / n as f64;
        for s in 0..n {
            let x = self.x;
            let k1 = if s == 0 {
                first
            } else {
                self.derivative(&x, &tau)
            };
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

    /// RK4 sub-steps for the sample from the state whose ẋ is `xd`: as few
    /// as the friction's stiffness allows over the whole sample, between
    /// `plant.min_substeps` and `plant.substeps`. Each motor's speed is
    /// bounded from below by |q̇| − 2|q̈|Ts (the factor covers a deceleration
    /// that grows within the sample), where its friction slope is at most
    /// `slope_bound`; Σ slope_i (M⁻¹)_ii bounds the friction's eigenvalues
    /// (the trace of D^½ Mₘ⁻¹ D^½), and h times it stays within
    /// [`RK4_STIFFNESS_LIMIT`]. A function of the state alone: the same in
    /// every run mode. Checked against 4× the fixed sub-steps (the test
    /// below), and on what is most sensitive, the paper's β sweep: README,
    /// "The plant's sub-steps". The trace, not the largest eigenvalue: that
    /// bound alone kept RK4 stable but put the test's error at 0.23 counts.
    #[inline]
    fn substeps_for(&self, xd: &State, minv: &[f64; 3]) -> u32 {
        if self.min_substeps == self.substeps {
            return self.substeps;
        }
        let e = &self.elastic;
        let mut stiffness = 0.0;
        for (i, &j) in e.motor.iter().enumerate() {
            let (v, a) = (xd[j].abs(), xd[MAX_DOF + j].abs());
            let speed = (v - 2.0 * a * self.ts).max(0.0);
            stiffness += self.friction.slope_bound(i, speed) * minv[i];
        }
        let n = (stiffness * self.ts / RK4_STIFFNESS_LIMIT).ceil();
        if n.is_finite() {
            (n as u32).clamp(self.min_substeps, self.substeps)
        } else {
            self.substeps
        }
    }

    #[inline]
    fn derivative(&self, x: &State, tau: &Vector3<f64>) -> State {
        self.dynamics(x, tau, false).0
    }

    /// ẋ of the elastic chain: M(θ)θ̈ + h(θ, θ̇) = τ − τ_f − τ_cog on the
    /// motors' joints and −k θ − c θ̇ on the passive ones (eq. 1). With
    /// `inverse`, also (M⁻¹)_ii of the motors' joints.
    #[inline]
    fn dynamics(&self, x: &State, tau: &Vector3<f64>, inverse: bool) -> (State, [f64; 3]) {
        let e = &self.elastic;
        let n = e.chain.dof();
        let theta: DofVec = x.fixed_rows::<MAX_DOF>(0).into();
        let rate: DofVec = x.fixed_rows::<MAX_DOF>(MAX_DOF).into();
        let q = e.motor.map(|i| theta[i]);
        let qd = Vector3::from(e.motor.map(|i| rate[i]));
        let tau_f = self.friction.torque(&qd);
        let frames = e.chain.frames(&theta);
        let mut rhs = -e
            .chain
            .rnea_in(&frames, &rate, &DofVec::zeros(), self.robot.gravity);
        for i in 0..3 {
            rhs[e.motor[i]] += tau[i] - tau_f[i] - self.cogging.torque(i, q[i]);
        }
        for p in e.passive() {
            rhs[p.index] -= p.stiffness * theta[p.index] + p.damping * rate[p.index];
        }
        let mut minv = [f64::INFINITY; 3];
        let mut l = e.chain.mass_matrix_in(&frames);
        let acc = if cholesky(&mut l, n) {
            if inverse {
                minv = e.motor.map(|j| cholesky_inverse_diagonal(&l, j, n));
            }
            cholesky_solve(&l, &rhs, n)
        } else {
            DofVec::zeros()
        };
        let mut dx = State::zeros();
        dx.fixed_rows_mut::<MAX_DOF>(0).copy_from(&rate);
        dx.fixed_rows_mut::<MAX_DOF>(MAX_DOF).copy_from(&acc);
        (dx, minv)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rrr_common::config::{Axis, PassiveJointConfig};

    /// What the pipelined lockstep publishes before step k is what the
    /// plant reads after it, bit for bit, for every delay but 0, and across
    /// a delay that changes mid-run; with noise on, so the encoder draws too.
    #[test]
    fn the_sample_ahead_is_the_next_sample_for_p_at_least_1() {
        for p in 0..4 {
            let mut cfg = rrr_common::Config::paper();
            cfg.plant.delay_samples = p;
            cfg.plant.encoder.noise_std = 1e-5;
            let mut plant = Plant::new(&cfg);
            for k in 0..300u64 {
                if k == 150 {
                    plant.set_delay(p + 1);
                }
                let ahead = plant.output_ahead();
                let tau = [40.0 * (k as f64 * 0.05).sin(), 20.0, -5.0];
                plant.step(&tau);
                let next = plant.output();
                match ahead {
                    Some(a) => assert_eq!((a.k, a.y, a.counts), (next.k, next.y, next.counts)),
                    None => assert_eq!(plant.delay(), 0, "k = {k}"),
                }
            }
        }
    }

    /// The flexible default plus a lumped compliance in links 1 and 2, with
    /// every loss and disturbance off.
    fn conservative(gravity: bool, substeps: u32) -> Plant {
        let mut cfg = rrr_common::Config::paper();
        let link = |name: &str, after_link, axis, inertia: f64, hz: f64| PassiveJointConfig {
            name: name.into(),
            after_link,
            axis,
            stiffness: inertia * (2.0 * std::f64::consts::PI * hz).powi(2),
            damping: 0.0,
            inertia,
        };
        cfg.plant
            .flex
            .joint
            .push(link("link1_bending", 1, Axis::X, 0.05, 60.0));
        cfg.plant
            .flex
            .joint
            .push(link("link2_bending", 2, Axis::Y, 0.02, 80.0));
        cfg.plant.friction_scale = 0.0;
        cfg.plant.motor.cogging_amplitude = [0.0; 3];
        for j in &mut cfg.plant.flex.joint {
            j.damping = 0.0;
        }
        if !gravity {
            cfg.robot.gravity = 0.0;
        }
        cfg.plant.substeps = substeps;
        cfg.plant.min_substeps = substeps;
        Plant::new(&cfg)
    }

    #[test]
    fn elastic_chain_conserves_energy_without_losses_torques_and_gravity() {
        let mut plant = conservative(false, 50);
        assert_eq!(plant.elastic().passive().len(), 5);
        assert_eq!(
            plant.elastic().motor,
            [3, 5, 7],
            "links' compliances sit between the motors"
        );
        let (mut theta, mut rate) = plant.chain_state();
        for p in plant.elastic().passive() {
            theta[p.index] = 2e-3;
            rate[p.index] = -0.3;
        }
        for (i, &m) in plant.elastic().motor.iter().enumerate() {
            theta[m] = [0.2, 0.4, -0.9][i];
            rate[m] = [1.5, -2.0, 3.0][i];
        }
        plant.set_chain_state(&theta, &rate);
        let e0 = plant.energy();
        let (mut worst, mut moved): (f64, f64) = (0.0, 0.0);
        for _ in 0..10_000 {
            plant.step(&[0.0; 3]);
            worst = worst.max(((plant.energy() - e0) / e0).abs());
            moved = moved.max((plant.q()[2] + 0.9).abs());
        }
        assert!(worst < 1e-9, "relative energy drift {worst:e} over 10 s");
        assert!(moved > 0.5, "the robot moved: {moved}");
    }

    #[test]
    fn gravity_and_springs_exchange_energy_without_loss() {
        let mut plant = conservative(true, 50);
        plant.set_state(&[0.0, 0.3, -0.5], &[2.0, 0.0, 0.0]);
        let e0 = plant.energy();
        for _ in 0..1000 {
            plant.step(&[0.0; 3]);
        }
        assert!(((plant.energy() - e0) / e0).abs() < 1e-9);
    }

    #[test]
    fn free_vibration_runs_at_the_eigenfrequencies_of_m_inv_k() {
        let mut plant = conservative(false, 20);
        let (theta0, _) = plant.chain_state();
        let (omega2, shapes) = plant.elastic().modes(&theta0);
        let n = plant.elastic().chain.dof();
        let mut checked = 0;
        for (j, &w2) in omega2.iter().enumerate() {
            if w2 < 1.0 {
                continue; // the motors' free rigid-body motion
            }
            checked += 1;
            let omega = w2.sqrt();
            // Start in mode j, 1e-6 rad: linear; count zero crossings of
            // the modal coordinate over 1 s.
            let mut theta = theta0;
            for i in 0..n {
                theta[i] += 1e-6 * shapes[(i, j)] / shapes.column(j).amax();
            }
            plant.set_chain_state(&theta, &DofVec::zeros());
            let probe = shapes
                .column(j)
                .iter()
                .position(|v| v.abs() == shapes.column(j).amax())
                .unwrap();
            let (mut crossings, mut first, mut last) = (0, None, 0.0);
            let mut prev = plant.chain_state().0[probe] - theta0[probe];
            for k in 1..=1000 {
                plant.step(&[0.0; 3]);
                let now = plant.chain_state().0[probe] - theta0[probe];
                if prev.signum() != now.signum() {
                    // Linear interpolation of the crossing time.
                    let t = (k as f64 - 1.0 + prev / (prev - now)) * plant.ts();
                    first.get_or_insert(t);
                    last = t;
                    crossings += 1;
                }
                prev = now;
            }
            let measured = std::f64::consts::PI * (crossings - 1) as f64 / (last - first.unwrap());
            assert!(
                ((measured - omega) / omega).abs() < 1e-3,
                "mode {j}: {:.3} Hz simulated, {:.3} Hz from M^-1 K",
                measured / (2.0 * std::f64::consts::PI),
                omega / (2.0 * std::f64::consts::PI)
            );
        }
        assert_eq!(checked, 5, "one mode per passive joint: {omega2:?}");
    }

    /// Today's rigid plant: RK4 on M(q)q̈ = τ − τf − h of the 3-DOF robot.
    fn rigid_step(
        robot: &Robot,
        friction: &Friction,
        x: &mut [Vector3<f64>; 2],
        tau: &Vector3<f64>,
        h: f64,
        substeps: u32,
    ) {
        let f = |q: &Vector3<f64>, qd: &Vector3<f64>| -> Vector3<f64> {
            let rhs = tau - friction.torque(qd) - robot.bias(q, qd);
            robot.mass_matrix(q).cholesky().unwrap().solve(&rhs)
        };
        for _ in 0..substeps {
            let (q, qd) = (x[0], x[1]);
            let (k1q, k1v) = (qd, f(&q, &qd));
            let (k2q, k2v) = (
                qd + k1v * (0.5 * h),
                f(&(q + k1q * (0.5 * h)), &(qd + k1v * (0.5 * h))),
            );
            let (k3q, k3v) = (
                qd + k2v * (0.5 * h),
                f(&(q + k2q * (0.5 * h)), &(qd + k2v * (0.5 * h))),
            );
            let (k4q, k4v) = (qd + k3v * h, f(&(q + k3q * h), &(qd + k3v * h)));
            x[0] = q + (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0);
            x[1] = qd + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
        }
    }

    /// The default plant, computed torque with PD on its true state, the
    /// whole experiment, with `substeps` and `min_substeps`: q(k) and the
    /// sub-steps each sample took.
    fn tracked_run(substeps: u32, min_substeps: u32) -> (Vec<[f64; 3]>, Vec<u32>) {
        let mut cfg = rrr_common::Config::paper();
        cfg.plant.substeps = substeps;
        cfg.plant.min_substeps = min_substeps;
        let mut plant = Plant::new(&cfg);
        let robot = Robot::from_config(&cfg.robot);
        let reference = rrr_common::Reference::from_config(&cfg.reference);
        let (mut qs, mut ns) = (Vec::new(), Vec::new());
        for k in 0..cfg.samples() {
            let r = reference.at(k as f64 * cfg.timing.ts);
            let (q, qd) = (Vector3::from(plant.q()), Vector3::from(plant.qd()));
            let u = r.qdd + (r.q - q) * 400.0 + (r.qd - qd) * 40.0;
            let tau = robot.mass_matrix(&q) * u + robot.h(&q, &qd, &qd);
            let (xd, minv) = plant.dynamics(&plant.x, &tau, true);
            ns.push(plant.substeps_for(&xd, &minv));
            plant.step(&[tau[0], tau[1], tau[2]]);
            qs.push(plant.q());
        }
        (qs, ns)
    }

    fn worst_difference(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
        a.iter()
            .zip(b)
            .flat_map(|(a, b)| (0..3).map(move |i| (a[i] - b[i]).abs()))
            .fold(0.0, f64::max)
    }

    #[test]
    fn fewer_substeps_in_motion_stay_within_a_tenth_of_an_encoder_count() {
        let cfg = rrr_common::Config::paper();
        let (most, fewest) = (cfg.plant.substeps, cfg.plant.min_substeps);
        assert!(fewest < most);
        let (fixed, fixed_n) = tracked_run(most, most);
        let (adaptive, n) = tracked_run(most, fewest);
        let (fine, _) = tracked_run(4 * most, 4 * most);
        assert!(fixed_n.iter().all(|&m| m == most));
        // At rest (k = 0, and after the move) friction is stiffest: the most
        // sub-steps of the run; in motion the fewest.
        let top = *n.iter().max().unwrap();
        assert!(top <= most);
        assert_eq!((n[0], *n.last().unwrap()), (top, top));
        assert!(n.contains(&fewest));
        let total: u32 = n.iter().sum();
        assert!(
            (total as f64) < 0.5 * (most as usize * n.len()) as f64,
            "{total} sub-steps against {} fixed",
            most as usize * n.len()
        );
        let e_fixed = worst_difference(&fixed, &fine);
        let e_adaptive = worst_difference(&adaptive, &fine);
        eprintln!(
            "against 4× the sub-steps: fixed {e_fixed:.1e} rad, adaptive {e_adaptive:.1e} rad"
        );
        // Against 4× the sub-steps: within a tenth of an encoder count.
        let count = 2.0 * std::f64::consts::PI / cfg.plant.encoder.counts_per_rev as f64;
        assert!(e_adaptive < 0.1 * count, "adaptive: {e_adaptive:e} rad");
    }

    #[test]
    fn locked_passive_joints_reproduce_the_rigid_plant() {
        let mut cfg = rrr_common::Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/rigid.toml"
        )))
        .unwrap();
        cfg.plant.encoder.quantize = false;
        cfg.plant.min_substeps = cfg.plant.substeps;
        assert!(!cfg.plant.flex.enabled && cfg.plant.motor.cogging_amplitude == [0.0; 3]);
        let mut plant = Plant::new(&cfg);
        assert_eq!(plant.elastic().chain.dof(), 3);
        let robot = Robot::from_config(&cfg.robot);
        let friction = robot.friction.scaled(cfg.plant.friction_scale);
        let reference = rrr_common::Reference::from_config(&cfg.reference);
        let q0 = Vector3::from(cfg.reference.start);
        let mut x = [q0, Vector3::zeros()];
        let h = cfg.timing.ts / cfg.plant.substeps as f64;
        let mut worst: f64 = 0.0;
        for k in 0..cfg.samples() {
            // Computed torque with PD on the true state: the whole move.
            let r = reference.at(k as f64 * cfg.timing.ts);
            let (q, qd) = (x[0], x[1]);
            let u = r.qdd + (r.q - q) * 400.0 + (r.qd - qd) * 40.0;
            let tau = robot.mass_matrix(&q) * u + robot.h(&q, &qd, &qd);
            plant.step(&[tau[0], tau[1], tau[2]]);
            rigid_step(&robot, &friction, &mut x, &tau, h, cfg.plant.substeps);
            for i in 0..3 {
                worst = worst.max((plant.q()[i] - x[0][i]).abs());
            }
        }
        assert!(worst < 1e-12, "locked chain vs rigid plant: {worst:e} rad");
        assert!((x[0] - q0).amax() > 6.0, "the robot made the move");
    }
}
