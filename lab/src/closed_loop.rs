//! The in-process closed loop: plant and controller libraries stepped in
//! one process through the same `step` APIs that the processes use, so the
//! physics and the control law are testable without IO.

use rrr_common::clock::SimClock;
use rrr_common::msg::FLAG_DEADLINE_MISS;
use rrr_common::run_report::TrackingReport;
use rrr_common::trajectory_csv::{self, TrajectoryRow};
use rrr_common::{Config, Reference};
use rrr_controller::calibrate;
use rrr_controller::Controller;
use rrr_plant_sim::gate::{self, CommandGate};
use rrr_plant_sim::{Applied, Plant};

/// Per-joint figures of merit of a run.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Summary {
    pub law: String,
    pub samples: usize,
    /// Ended early because |e| passed the divergence bound.
    pub diverged: bool,
    /// max|e| and RMS e, flattened into the summary's JSON.
    #[serde(flatten)]
    pub tracking: TrackingReport,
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
    /// The plant process's safety path on simulated time: τ(k) arrives at
    /// tick k, always in time.
    pub gate: CommandGate<SimClock>,
    pub reference: Reference,
    pub ts: f64,
    ts_ns: u64,
    pub samples: u64,
}

impl ClosedLoop {
    pub fn new(cfg: &Config) -> Result<Self, String> {
        Ok(Self {
            plant: Plant::new(cfg),
            controller: Controller::new(cfg)?,
            gate: CommandGate::new(cfg, SimClock::default()),
            reference: Reference::from_config(&cfg.reference),
            ts: cfg.timing.ts,
            ts_ns: (cfg.timing.ts * 1e9).round() as u64,
            samples: cfg.samples(),
        })
    }

    /// One tick k: y(k) → τ(k) → the command gate → integrate [k, k+1].
    #[inline]
    pub fn tick(&mut self) -> TrajectoryRow {
        let k = self.plant.k();
        let y = self.plant.output();
        let (q, qd) = (self.plant.q(), self.plant.qd());
        let ctrl = self.controller.step(k, &y.y);
        let tick_ns = k * self.ts_ns;
        self.gate.clock().set(tick_ns);
        let gated = self.gate.step(&gate::Input {
            k,
            command: Some(self.gate.arrive(ctrl.signals.tau)),
            deadline_ns: Some(self.gate.deadline_ns(tick_ns, tick_ns)),
            sample_dropped: false,
            drop_command: false,
            q,
            qd,
            stop_from: self.controller.safe_stop().map(|s| s.k0),
        });
        let Applied { tau, saturated } = self.plant.step(&gated.tau);
        let r = self.reference.at_sample(k as i64, self.ts);
        debug_assert_eq!(ctrl.signals.q_r, <[f64; 3]>::from(r.q));
        TrajectoryRow {
            k,
            t: k as f64 * self.ts,
            q_r: ctrl.signals.q_r,
            y: y.y,
            q,
            qd,
            ctrl: ctrl.signals,
            tau_cmd: gated.tau,
            tau_applied: tau,
            saturated,
            deadline_miss: gated.flags & FLAG_DEADLINE_MISS != 0,
            measured: ctrl.measured,
        }
    }

    /// Run the whole experiment, stopping early on divergence.
    pub fn run(&mut self) -> Vec<TrajectoryRow> {
        let mut out = Vec::with_capacity(self.samples as usize);
        for _ in 0..self.samples {
            let s = self.tick();
            let diverged = s
                .e()
                .iter()
                .any(|e| e.is_nan() || e.abs() >= DIVERGENCE_RAD);
            out.push(s);
            if diverged {
                break;
            }
        }
        out
    }
}

pub fn run(cfg: &Config) -> Result<Vec<TrajectoryRow>, String> {
    Ok(ClosedLoop::new(cfg)?.run())
}

pub fn summarize(cfg: &Config, run: &[TrajectoryRow]) -> Summary {
    let mut s = Summary {
        law: cfg.controller.law.clone(),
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
            s.tracking.max_abs_error_rad[i] = s.tracking.max_abs_error_rad[i].max(e[i].abs());
            sq[i] += e[i] * e[i];
            s.max_abs_reconstruction_rad[i] =
                s.max_abs_reconstruction_rad[i].max(x.ctrl.reconstruction[i].abs());
            s.max_abs_estimation_error_rad[i] =
                s.max_abs_estimation_error_rad[i].max((x.ctrl.e_bar[i] - e[i]).abs());
            s.max_abs_vbar[i] = s.max_abs_vbar[i].max(x.ctrl.v_bar[i].abs());
            s.max_abs_tau_nm[i] = s.max_abs_tau_nm[i].max(x.tau_applied[i].abs());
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
        s.tracking.rms_error_rad[i] = (sq[i] / run.len().max(1) as f64).sqrt();
        s.inside_fraction[i] = if after[i] > 0 {
            inside[i] as f64 / after[i] as f64
        } else {
            0.0
        };
    }
    s
}

/// The config with the law called `law`.
pub fn with_law(cfg: &Config, law: &str) -> Config {
    let mut c = cfg.clone();
    c.controller.law = law.into();
    c
}

/// Section IV: run the PD experiment, then set μ_i = margin × max|v̄_i|
/// and σ_i from condition (vi). Returns the calibrated config and the PD run.
pub fn calibrate_in_process(cfg: &Config) -> Result<(Config, Vec<TrajectoryRow>), String> {
    let pd = with_law(cfg, "pd");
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
        let mut c = with_law(cfg, "dsmc");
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
            max_abs_error_rad: s.tracking.max_abs_error_rad,
            inside_fraction: s.inside_fraction,
        });
    }
    Ok(points)
}

/// The run as `trajectory.csv` (the format of [`rrr_common::trajectory_csv`]).
pub fn to_csv(run: &[TrajectoryRow]) -> String {
    let mut out = trajectory_csv::header();
    for x in run {
        x.write_csv(&mut out);
    }
    out
}

#[cfg(test)]
mod tests {

    use super::*;

    fn default_config() -> Config {
        Config::load(&crate::launch::default_config_path()).unwrap()
    }

    /// Each joint's `v` is at most its `bound`.
    fn assert_at_most(what: &str, v: &[f64; 3], bound: [f64; 3]) {
        for (i, x) in v.iter().enumerate() {
            assert!(
                *x <= bound[i],
                "{what}, joint {}: {x:e} > {:e}",
                i + 1,
                bound[i]
            );
        }
    }

    #[test]
    fn nominal_dsmc_tracks_within_1e_3_and_stays_inside_srs() {
        let cfg = default_config();
        assert_eq!(cfg.controller.law, "dsmc");
        let r = run(&cfg).unwrap();
        assert_eq!(r.len() as u64, cfg.samples());
        let s = summarize(&cfg, &r);
        eprintln!("DSMC: {s:#?}");
        assert_at_most(
            "max|e|",
            &s.tracking.max_abs_error_rad,
            rrr_common::run_report::PAPER_ERROR_BOUND_RAD,
        );
        for i in 0..3 {
            assert!(
                s.first_entry_k[i].is_some(),
                "joint {} never entered S^rs",
                i + 1
            );
            assert_eq!(s.inside_fraction[i], 1.0, "joint {} left S^rs", i + 1);
            assert_eq!(s.saturated_samples[i], 0, "joint {} saturated", i + 1);
            assert!(s.max_abs_tau_nm[i] < cfg.robot.torque_limit[i]);
        }
        // Every s_i after its first entry, sample by sample.
        for x in &r {
            for i in 0..3 {
                if x.k >= s.first_entry_k[i].unwrap() {
                    assert!(
                        x.ctrl.s[i].abs() < x.ctrl.s_bound[i],
                        "k {} joint {}",
                        x.k,
                        i + 1
                    );
                }
            }
        }
        // The robot did the move: every joint ends 2π further.
        let last = r.last().unwrap();
        for i in 0..3 {
            let end = last.q[i] - cfg.reference.start[i] - 2.0 * std::f64::consts::PI;
            assert!(
                end.abs() < rrr_common::run_report::PAPER_ERROR_BOUND_RAD[i],
                "joint {}: {end:e}",
                i + 1
            );
        }
    }

    #[test]
    fn observer_reconstruction_is_within_2e_4_as_in_section_iv() {
        for law in ["pd", "dsmc"] {
            let cfg = with_law(&default_config(), law);
            let s = summarize(&cfg, &run(&cfg).unwrap());
            let what = format!("{law} max|y(k) − q̄(k−p)|");
            assert_at_most(&what, &s.max_abs_reconstruction_rad, [2e-4; 3]);
            let what = format!("{law} max|ē − e|");
            assert_at_most(&what, &s.max_abs_estimation_error_rad, [2e-4; 3]);
        }
    }

    #[test]
    fn pd_baseline_tracks_and_dsmc_beats_it() {
        let cfg = default_config();
        let pd_cfg = with_law(&cfg, "pd");
        let pd = summarize(&pd_cfg, &run(&pd_cfg).unwrap());
        let dsmc = summarize(&cfg, &run(&cfg).unwrap());
        eprintln!("max|e| PD   = {:?} rad", pd.tracking.max_abs_error_rad);
        eprintln!("max|e| DSMC = {:?} rad", dsmc.tracking.max_abs_error_rad);
        for i in 0..3 {
            assert!(!pd.diverged);
            assert!(
                pd.tracking.max_abs_error_rad[i] < 1e-2,
                "PD joint {}: {:e}",
                i + 1,
                pd.tracking.max_abs_error_rad[i]
            );
            assert!(dsmc.tracking.max_abs_error_rad[i] < pd.tracking.max_abs_error_rad[i]);
            assert_eq!(pd.saturated_samples[i], 0);
        }
    }

    #[test]
    fn mu_calibration_reproduces_the_default_config() {
        let cfg = default_config();
        let (cal, pd) = calibrate_in_process(&cfg).unwrap();
        assert_eq!(pd.len() as u64, cfg.samples());
        for i in 0..3 {
            let (got, want) = (cal.controller.dsmc.mu[i], cfg.controller.dsmc.mu[i]);
            assert!(
                (got - want).abs() <= 1e-12 * want,
                "mu[{i}]: calibrated {got}, config/default.toml {want}"
            );
            let (got, want) = (cal.controller.dsmc.sigma[i], cfg.controller.dsmc.sigma[i]);
            assert!(
                (got - want).abs() <= 1e-12 * want,
                "sigma[{i}]: calibrated {got}, config {want}"
            );
            // Condition (vi) holds by construction.
            let lb = 0.5 * cfg.timing.ts * cfg.controller.dsmc.lambda_p[i]
                + cfg.controller.dsmc.lambda_d[i];
            assert!(cal.controller.dsmc.sigma[i] > lb * cal.controller.dsmc.mu[i]);
        }
        cal.validate().unwrap();
    }

    #[test]
    fn same_config_gives_bit_identical_runs() {
        let cfg = default_config();
        let a = to_csv(&run(&cfg).unwrap());
        let b = to_csv(&run(&cfg).unwrap());
        assert!(a == b, "two runs of one config differ");
        // With encoder noise, the seed decides the run.
        let mut noisy = cfg.clone();
        noisy.plant.encoder.noise_std = 1e-5;
        let c = to_csv(&run(&noisy).unwrap());
        let d = to_csv(&run(&noisy).unwrap());
        assert!(c == d);
        noisy.plant.encoder.seed = 2;
        assert!(c != to_csv(&run(&noisy).unwrap()));
    }

    #[test]
    fn lost_samples_get_prediction_only_steps_and_tracking_degrades_gracefully() {
        let cfg = default_config();
        let mut lp = ClosedLoop::new(&cfg).unwrap();
        let mut max_e = [0.0f64; 3];
        for _ in 0..cfg.samples() {
            let k = lp.plant.k();
            let y = lp.plant.output();
            let ctrl = if k % 20 == 7 {
                lp.controller.step_without_sample(k)
            } else {
                lp.controller.step(k, &y.y)
            };
            assert_eq!(ctrl.measured, k % 20 != 7);
            let q = lp.plant.q();
            let r = lp.reference.at_sample(k as i64, cfg.timing.ts);
            lp.plant.step(&ctrl.signals.tau);
            for i in 0..3 {
                max_e[i] = max_e[i].max((q[i] - r.q[i]).abs());
            }
        }
        // Degraded but stable, by the fault campaign's rule.
        let bound = [rrr_common::run_report::DEGRADED_ERROR_BOUND_RAD; 3];
        assert_at_most("5 % lost samples: max|e|", &max_e, bound);
    }

    #[test]
    fn beta_sweep_finds_beta_5_stable_and_catches_a_destabilized_loop() {
        let cfg = default_config();
        let points = beta_sweep(&cfg, &[0.5, 5.0, 10.0, 1e4]).unwrap();
        eprintln!("{points:#?}");
        let at = |b: f64| points.iter().find(|p| p.beta == b).unwrap();
        assert!(at(5.0).stable && at(5.0).bounded);
        assert!(at(5.0).inside_fraction.iter().all(|f| *f == 1.0));
        let bound = rrr_common::run_report::PAPER_ERROR_BOUND_RAD;
        assert!((0..3).all(|i| at(5.0).max_abs_error_rad[i] <= bound[i]));
        // At β = 10^4 the equivalent PD gains (κp ≈ 1.7e6) shake the flexible modes.
        assert!(!at(1e4).stable);

        // A measurement delay far beyond the observer's p = 2.
        let mut late = cfg.clone();
        late.plant.delay_samples = 8;
        let p = &beta_sweep(&late, &[5.0]).unwrap()[0];
        eprintln!("plant delay 8, observer p 2: {p:?}");
        assert!(
            !p.stable,
            "a loop with 6 unmodelled samples of delay was classified stable"
        );
    }
}

/// The golden trajectories: every law that moved onto the law interface
/// (issue 30) keeps the bits it had before, on the rigid plant and on the
/// default flexible one.
#[cfg(test)]
mod golden {
    use super::*;

    /// FNV-1a, 64 bit: enough to pin a byte stream, and no dependency.
    fn fnv1a(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
            (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
        })
    }

    fn trajectory_hash(config: &str, law: &str) -> u64 {
        let path = crate::launch::default_config_path().with_file_name(config);
        let mut cfg = Config::load(&path).unwrap();
        cfg.controller.law = law.into();
        fnv1a(to_csv(&run(&cfg).unwrap()).as_bytes())
    }

    #[test]
    fn dsmc_and_pd_keep_their_golden_trajectories() {
        let got = [
            ("rigid.toml", "dsmc"),
            ("rigid.toml", "pd"),
            ("default.toml", "dsmc"),
            ("default.toml", "pd"),
        ]
        .map(|(c, l)| (c, l, trajectory_hash(c, l)));
        eprintln!("{got:x?}");
        let want: [u64; 4] = [
            0x070a_de3c_cee8_015b,
            0x1f8d_b93c_8068_3ab4,
            0x6253_11ad_4011_19ee,
            0x1912_0569_8c82_4a99,
        ];
        for ((c, l, h), w) in got.iter().zip(want) {
            assert_eq!(*h, w, "{c} {l}: {h:#x}");
        }
    }
}
