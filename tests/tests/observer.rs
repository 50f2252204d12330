//! The Kalman observer of eq. (12)–(13).

use rrr_controller::observer::{model_matrices, JointObserver, ObserverDesign};

const TS: f64 = 1e-3;
const DELTA: f64 = 2.0 * std::f64::consts::PI / 524288.0;

#[test]
fn dare_converges_with_small_residual_and_stable_error_dynamics() {
    for p in 0..=6 {
        for zeta_var in [1e2, 3e3, 1e4, 1e6] {
            let d = ObserverDesign::new(p, TS, zeta_var, DELTA * DELTA / 12.0).unwrap();
            assert!(
                d.dare_residual < 1e-9,
                "p {p} zeta {zeta_var}: residual {:e}",
                d.dare_residual
            );
            assert!(
                d.spectral_radius < 1.0,
                "p {p} zeta {zeta_var}: rho {}",
                d.spectral_radius
            );
            assert!(d.gain[..d.states()].iter().all(|g| g.is_finite()));
            assert!(d.gain[d.states()..].iter().all(|g| *g == 0.0));
        }
    }
}

#[test]
fn model_matrices_follow_eq_12b() {
    let (e, f, gamma, c) = model_matrices(2, TS);
    assert_eq!(e.nrows(), 5);
    assert_eq!((e[(0, 1)], e[(1, 2)], e[(0, 0)]), (1.0, 1.0, 0.0));
    assert_eq!((e[(2, 3)], e[(2, 4)], e[(3, 4)]), (TS, 0.5 * TS * TS, TS));
    assert_eq!(f, vec![0.0, 0.0, 0.5 * TS * TS, TS, 0.0]);
    assert_eq!(gamma, vec![0.0, 0.0, TS * TS * TS / 6.0, 0.5 * TS * TS, TS]);
    assert_eq!(c, vec![1.0, 0.0, 0.0, 0.0, 0.0]);
}

/// A double integrator with a slowly varying disturbance v, measured p
/// samples late and quantized: the observer finds e(k), ė(k) and v(k).
#[test]
fn reconstructs_error_speed_and_disturbance_through_the_delay() {
    let p = 2;
    let d = ObserverDesign::new(p, TS, 3e3, DELTA * DELTA / 12.0).unwrap();
    let mut obs = JointObserver::new(&d);
    let (mut e, mut ed) = (1e-3, 0.0);
    let mut history = vec![e; p + 1];
    let mut worst = [0.0f64; 3];
    for k in 0..3000 {
        let v = 2.0 * (k as f64 * TS * 3.0).sin();
        let y = (history[0] / DELTA).round() * DELTA;
        obs.update(y);
        let u = -400.0 * obs.e_bar() - 40.0 * obs.ed_bar();
        obs.predict(u);
        if k > 1000 {
            // Compare x̄(k) with the truth at k, before stepping.
            worst[0] = worst[0].max((obs.e_bar() - e).abs());
            worst[1] = worst[1].max((obs.ed_bar() - ed).abs());
            worst[2] = worst[2].max((obs.v_bar() - v).abs());
        }
        let acc = u + v;
        e += TS * ed + 0.5 * TS * TS * acc;
        ed += TS * acc;
        history.remove(0);
        history.push(e);
    }
    assert!(worst[0] < 2e-5, "e error {:e}", worst[0]);
    assert!(worst[1] < 5e-3, "ė error {:e}", worst[1]);
    assert!(worst[2] < 0.5, "v error {:e}", worst[2]);
}

#[test]
fn prediction_only_steps_follow_the_model() {
    let d = ObserverDesign::new(2, TS, 3e3, DELTA * DELTA / 12.0).unwrap();
    let mut obs = JointObserver::new(&d);
    obs.update(1e-4);
    let (e0, ed0, v0) = (obs.e_bar(), obs.ed_bar(), obs.v_bar());
    obs.predict(3.0);
    obs.skip_update();
    let expect_e = e0 + TS * ed0 + 0.5 * TS * TS * (v0 + 3.0);
    assert!((obs.e_bar() - expect_e).abs() < 1e-15);
    assert!((obs.ed_bar() - (ed0 + TS * (v0 + 3.0))).abs() < 1e-15);
    assert_eq!(obs.v_bar(), v0);
}
