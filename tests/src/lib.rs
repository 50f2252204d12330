//! The in-process closed loop: plant and controller libraries stepped in
//! one process through the same `step` APIs that the processes use, so the
//! physics and the control law are testable without IO.

pub mod faults;
pub mod fixtures;
pub mod trio;

use rrr_common::config::ControlLaw;
use rrr_common::record::{self, TrajectoryRow};
use rrr_common::{Config, Reference};
use rrr_controller::calibrate;
use rrr_controller::{ControlOutput, Controller};
use rrr_plant_sim::{Applied, Plant};

/// One sample of a closed-loop run: simulation quantities only.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    pub k: u64,
    pub t: f64,
    pub q_r: [f64; 3],
    pub y: [f64; 3],
    /// True q(k), q̇(k) at the tick, before τ(k) acts.
    pub q: [f64; 3],
    pub qd: [f64; 3],
    pub ctrl: ControlOutput,
    pub applied: [f64; 3],
    pub saturated: [bool; 3],
}

impl Sample {
    /// This sample as a row of `trajectory.csv`.
    pub fn row(&self) -> TrajectoryRow {
        let c = &self.ctrl;
        TrajectoryRow {
            k: self.k,
            t: self.t,
            q_r: c.q_r,
            y: self.y,
            q: self.q,
            qd: self.qd,
            e_bar: c.e_bar,
            ed_bar: c.ed_bar,
            v_bar: c.v_bar,
            s: c.s,
            s_bound: c.s_bound,
            u_star: c.u_star,
            tau_cmd: c.tau,
            tau_applied: self.applied,
            saturated: self.saturated,
            deadline_miss: false,
            measured: c.measured,
        }
    }

    /// True tracking error e = q − q_r (eq. 6).
    pub fn e(&self) -> [f64; 3] {
        record::tracking_error(&self.q, &self.q_r)
    }
}

/// Per-joint figures of merit of a run.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Summary {
    pub law: String,
    pub samples: usize,
    /// Ended early because |e| passed the divergence bound.
    pub diverged: bool,
    pub max_abs_error_rad: [f64; 3],
    pub rms_error_rad: [f64; 3],
    /// max |y(k) − q̄(k−p)| (section IV).
    pub max_abs_reconstruction_rad: [f64; 3],
    /// max |ē(k) − e(k)|.
    pub max_abs_estimation_error_rad: [f64; 3],
    pub max_abs_vbar: [f64; 3],
    pub max_abs_tau_nm: [f64; 3],
    pub saturated_samples: [usize; 3],
    /// First k with |s| < s_bound.
    pub first_entry_k: [Option<u64>; 3],
    /// Fraction of samples after the first entry that are inside S^rs.
    pub inside_fraction: [f64; 3],
    pub max_abs_s_over_bound: [f64; 3],
}

/// |e| beyond which a run counts as unstable and stops.
pub const DIVERGENCE_RAD: f64 = 1.0;

/// A closed-loop run.
pub struct ClosedLoop {
    pub plant: Plant,
    pub controller: Controller,
    pub reference: Reference,
    pub ts: f64,
    pub samples: u64,
}

impl ClosedLoop {
    pub fn new(cfg: &Config) -> Result<Self, String> {
        Ok(Self {
            plant: Plant::new(cfg),
            controller: Controller::new(cfg)?,
            reference: Reference::from_config(&cfg.reference),
            ts: cfg.timing.ts,
            samples: cfg.samples(),
        })
    }

    /// One tick k: y(k) → τ(k) → integrate [k, k+1].
    #[inline]
    pub fn tick(&mut self) -> Sample {
        let k = self.plant.k();
        let y = self.plant.output();
        let (q, qd) = (self.plant.q(), self.plant.qd());
        let ctrl = self.controller.step(k, &y.y);
        let Applied { tau, saturated } = self.plant.step(&ctrl.tau);
        let r = self.reference.at_sample(k as i64, self.ts);
        Sample {
            k,
            t: k as f64 * self.ts,
            q_r: r.q.into(),
            y: y.y,
            q,
            qd,
            ctrl,
            applied: tau,
            saturated,
        }
    }

    /// Run the whole experiment, stopping early on divergence.
    pub fn run(&mut self) -> Vec<Sample> {
        let mut out = Vec::with_capacity(self.samples as usize);
        for _ in 0..self.samples {
            let s = self.tick();
            let diverged = s.e().iter().any(|e| !(e.abs() < DIVERGENCE_RAD));
            out.push(s);
            if diverged {
                break;
            }
        }
        out
    }
}

pub fn run(cfg: &Config) -> Result<Vec<Sample>, String> {
    Ok(ClosedLoop::new(cfg)?.run())
}

pub fn summarize(cfg: &Config, run: &[Sample]) -> Summary {
    let mut s = Summary {
        law: cfg.controller.law.name().into(),
        samples: run.len(),
        ..Default::default()
    };
    s.diverged = (run.len() as u64) < cfg.samples();
    let mut sq = [0.0; 3];
    let mut after = [0usize; 3];
    let mut inside = [0usize; 3];
    for x in run {
        let e = x.e();
        for i in 0..3 {
            s.max_abs_error_rad[i] = s.max_abs_error_rad[i].max(e[i].abs());
            sq[i] += e[i] * e[i];
            s.max_abs_reconstruction_rad[i] =
                s.max_abs_reconstruction_rad[i].max(x.ctrl.reconstruction[i].abs());
            s.max_abs_estimation_error_rad[i] =
                s.max_abs_estimation_error_rad[i].max((x.ctrl.e_bar[i] - e[i]).abs());
            s.max_abs_vbar[i] = s.max_abs_vbar[i].max(x.ctrl.v_bar[i].abs());
            s.max_abs_tau_nm[i] = s.max_abs_tau_nm[i].max(x.applied[i].abs());
            s.saturated_samples[i] += x.saturated[i] as usize;
            let ratio = x.ctrl.s[i].abs() / x.ctrl.s_bound[i];
            let is_in = ratio < 1.0;
            if s.first_entry_k[i].is_none() && is_in {
                s.first_entry_k[i] = Some(x.k);
            }
            if s.first_entry_k[i].is_some() {
                after[i] += 1;
                inside[i] += is_in as usize;
                s.max_abs_s_over_bound[i] = s.max_abs_s_over_bound[i].max(ratio);
            }
        }
    }
    for i in 0..3 {
        s.rms_error_rad[i] = (sq[i] / run.len().max(1) as f64).sqrt();
        s.inside_fraction[i] = if after[i] > 0 {
            inside[i] as f64 / after[i] as f64
        } else {
            0.0
        };
    }
    s
}

/// The config with the PD law of eq. (24).
pub fn with_law(cfg: &Config, law: ControlLaw) -> Config {
    let mut c = cfg.clone();
    c.controller.law = law;
    c
}

/// Section IV: run the PD experiment, then set μ_i = margin × max|v̄_i|
/// and σ_i from condition (vi). Returns the calibrated config and the PD run.
pub fn calibrate_in_process(cfg: &Config) -> Result<(Config, Vec<Sample>), String> {
    let pd = with_law(cfg, ControlLaw::Pd);
    let run = run(&pd)?;
    let c = &cfg.controller.calibration;
    let dsmc = calibrate::calibrate(
        &cfg.controller.dsmc,
        run.iter().map(|s| &s.ctrl.v_bar),
        cfg.timing.ts,
        c.margin,
        c.sigma_factor,
    );
    let mut out = cfg.clone();
    out.controller.dsmc = dsmc;
    Ok((out, run))
}

/// One point of the closed-loop β sweep.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BetaPoint {
    pub beta: f64,
    /// |e| stayed below [`DIVERGENCE_RAD`] for the whole run.
    pub bounded: bool,
    /// Bounded, and every s_i stayed inside S^rs after its first entry: the
    /// paper's "stability within S^rs" (section IV).
    pub stable: bool,
    pub max_abs_error_rad: [f64; 3],
    pub inside_fraction: [f64; 3],
}

/// The largest β of a sweep below which every point is stable.
pub fn beta_limit(points: &[BetaPoint]) -> Option<f64> {
    let mut limit = None;
    for p in points {
        if !p.stable {
            break;
        }
        limit = Some(p.beta);
    }
    limit
}

/// Closed-loop DSMC runs with λd = 1 and λp = β on every joint, σ
/// re-derived from μ for each β (condition vi). Bounded means the run
/// finished without |e| passing [`DIVERGENCE_RAD`].
pub fn beta_sweep(cfg: &Config, betas: &[f64]) -> Result<Vec<BetaPoint>, String> {
    let mut points = Vec::with_capacity(betas.len());
    for &beta in betas {
        let mut c = with_law(cfg, ControlLaw::Dsmc);
        let d = &mut c.controller.dsmc;
        d.lambda_p = [beta; 3];
        d.lambda_d = [1.0; 3];
        d.sigma = calibrate::sigma_from_mu(
            &d.mu,
            &d.lambda_p,
            &d.lambda_d,
            c.timing.ts,
            c.controller.calibration.sigma_factor,
        );
        c.validate().map_err(|e| e.to_string())?;
        let r = run(&c)?;
        let s = summarize(&c, &r);
        let inside = s.first_entry_k.iter().all(Option::is_some)
            && s.inside_fraction.iter().all(|f| *f == 1.0);
        points.push(BetaPoint {
            beta,
            bounded: !s.diverged,
            stable: !s.diverged && inside,
            max_abs_error_rad: s.max_abs_error_rad,
            inside_fraction: s.inside_fraction,
        });
    }
    Ok(points)
}

/// The run as `trajectory.csv` (the format of [`rrr_common::record`]).
pub fn to_csv(run: &[Sample]) -> String {
    let mut out = record::header();
    for x in run {
        x.row().write_csv(&mut out);
    }
    out
}
