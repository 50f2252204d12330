//! The closed loop in one process: plant and controller libraries stepped
//! through the same APIs the processes use (section 7 of the core issue).

use rrr_common::config::ControlLaw;
use rrr_tests::fixtures::default_config;
use rrr_tests::{beta_sweep, calibrate_in_process, run, summarize, to_csv, with_law, ClosedLoop};

#[test]
fn nominal_dsmc_tracks_within_1e_3_and_stays_inside_srs() {
    let cfg = default_config();
    assert_eq!(cfg.controller.law, ControlLaw::Dsmc);
    let r = run(&cfg).unwrap();
    assert_eq!(r.len() as u64, cfg.samples());
    let s = summarize(&cfg, &r);
    eprintln!("DSMC: {s:#?}");
    for i in 0..3 {
        assert!(
            s.max_abs_error_rad[i] <= 1e-3,
            "joint {}: max|e| = {:e}",
            i + 1,
            s.max_abs_error_rad[i]
        );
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
        assert!((last.q[i] - cfg.reference.start[i] - 2.0 * std::f64::consts::PI).abs() < 1e-3);
    }
}

#[test]
fn observer_reconstruction_is_within_2e_4_as_in_section_iv() {
    for law in [ControlLaw::Pd, ControlLaw::Dsmc] {
        let cfg = with_law(&default_config(), law);
        let s = summarize(&cfg, &run(&cfg).unwrap());
        for i in 0..3 {
            assert!(
                s.max_abs_reconstruction_rad[i] <= 2e-4,
                "{law:?} joint {}: {:e}",
                i + 1,
                s.max_abs_reconstruction_rad[i]
            );
            assert!(
                s.max_abs_estimation_error_rad[i] <= 2e-4,
                "{law:?} joint {}: {:e}",
                i + 1,
                s.max_abs_estimation_error_rad[i]
            );
        }
    }
}

#[test]
fn pd_baseline_tracks_and_dsmc_beats_it() {
    let cfg = default_config();
    let pd_cfg = with_law(&cfg, ControlLaw::Pd);
    let pd = summarize(&pd_cfg, &run(&pd_cfg).unwrap());
    let dsmc = summarize(&cfg, &run(&cfg).unwrap());
    eprintln!("max|e| PD   = {:?} rad", pd.max_abs_error_rad);
    eprintln!("max|e| DSMC = {:?} rad", dsmc.max_abs_error_rad);
    for i in 0..3 {
        assert!(!pd.diverged);
        assert!(
            pd.max_abs_error_rad[i] < 1e-2,
            "PD joint {}: {:e}",
            i + 1,
            pd.max_abs_error_rad[i]
        );
        assert!(dsmc.max_abs_error_rad[i] < pd.max_abs_error_rad[i]);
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
        let lb =
            0.5 * cfg.timing.ts * cfg.controller.dsmc.lambda_p[i] + cfg.controller.dsmc.lambda_d[i];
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
    let mut max_e: f64 = 0.0;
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
        lp.plant.step(&ctrl.tau);
        for i in 0..3 {
            max_e = max_e.max((q[i] - r.q[i]).abs());
        }
    }
    assert!(max_e < 2e-3, "5 % lost samples: max|e| = {max_e:e}");
}

#[test]
fn beta_sweep_finds_beta_5_stable_and_catches_a_destabilized_loop() {
    let cfg = default_config();
    let points = beta_sweep(&cfg, &[0.5, 5.0, 10.0, 1e4]).unwrap();
    eprintln!("{points:#?}");
    let at = |b: f64| points.iter().find(|p| p.beta == b).unwrap();
    assert!(at(5.0).stable && at(5.0).bounded);
    assert!(at(5.0).inside_fraction.iter().all(|f| *f == 1.0));
    assert!(at(5.0).max_abs_error_rad.iter().all(|e| *e <= 1e-3));
    // At β = 10^4 the equivalent PD gains (κp ≈ 1.7e6) shake the base mode.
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
