//! The margins a law is predicted to have on the identified FRF: its linear
//! response C from z = y − q_r(k−p) to u*, read off the law itself (the
//! `Controller`: shared observer and law; computed torque is outside u*)
//! as the impulse response at a reference at rest, times the FRF P
//! (u* → y), L = −C·P (u* = C·z, and y enters z with sign +), through
//! `margins::margins`.

use rrr_common::Config;
use rrr_controller::Controller;

use super::types::Prediction;
use crate::loop_analysis::Frf;
use crate::margins::{margins, with_rigid_extension};
use crate::paper::frf_estimate::C64;

/// Samples of the impulse response: 4 s at 1 kHz, long past the observer's
/// and the laws' time constants.
const TAPS: usize = 4096;
/// Small enough that every s stays inside S^rs (the DSMC's reaching law is
/// linear there), large against f64 rounding.
const IMPULSE: f64 = 1e-7;

/// Joint 1's impulse response z → u* of the law `cfg` selects, per unit
/// of z, and whether s stayed inside S^rs throughout.
pub fn impulse_response(cfg: &Config) -> Result<(Vec<f64>, bool), String> {
    let mut cfg = cfg.clone();
    cfg.reference.distance = [0.0; 3];
    cfg.reference.excitation_rms = 0.0;
    let mut c = Controller::new(&cfg)?;
    let q0 = cfg.reference.start;
    let mut h = Vec::with_capacity(TAPS);
    let mut linear = true;
    for k in 0..TAPS as u64 {
        let y = [q0[0] + if k == 0 { IMPULSE } else { 0.0 }, q0[1], q0[2]];
        let s = c.step(k, &y).signals;
        linear &= !(s.s_bound[0] > 0.0 && s.s[0].abs() >= s.s_bound[0]);
        h.push(s.u_star[0] / IMPULSE);
    }
    Ok((h, linear))
}

/// C(e^{jωTs}) of the impulse response `h` at `f_hz`. The last tap is taken
/// as the step it settles to (an integrator's), summed in closed form:
/// Σ (h[n] − h∞) e^{−jωnTs} + h∞ / (1 − e^{−jωTs}).
pub fn dtft(h: &[f64], f_hz: f64, ts: f64) -> C64 {
    let h_inf = h.last().copied().unwrap_or(0.0);
    let w = -2.0 * std::f64::consts::PI * f_hz * ts;
    let sum: C64 = h
        .iter()
        .enumerate()
        .map(|(n, v)| C64::from_polar(v - h_inf, w * n as f64))
        .sum();
    sum + h_inf / (C64::new(1.0, 0.0) - C64::from_polar(1.0, w))
}

/// The loop of `cfg`'s law on `frf`.
pub fn predict(cfg: &Config, frf: &Frf) -> Result<Prediction, String> {
    let (h, linear) = impulse_response(cfg)?;
    let ts = cfg.timing.ts;
    let l: Vec<(f64, C64)> = with_rigid_extension(frf)
        .iter()
        .map(|&(f, p)| (f, -dtft(&h, f, ts) * p))
        .collect();
    Ok(Prediction {
        margins: margins(&l),
        linear,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pd_law_is_a_pd_with_the_observer_and_an_integrator_sums_in_closed_form() {
        let mut cfg = Config::load(&crate::launch::default_config_path()).unwrap();
        cfg.controller.law = "pd".into();
        let (h, linear) = impulse_response(&cfg).unwrap();
        assert!(linear);
        // u* = −(κp ē + κd ē̇): at low frequency C → −κp.
        let kp = cfg.controller.pd.kappa_p[0];
        let c = dtft(&h, 0.01, cfg.timing.ts);
        assert!((c.re + kp).abs() < 0.01 * kp, "{c}");
        // A unit step is 1/(1 − z⁻¹).
        let step = vec![1.0; 64];
        let z = dtft(&step, 7.0, 0.001);
        let want = 1.0
            / (C64::new(1.0, 0.0)
                - C64::from_polar(1.0, -2.0 * std::f64::consts::PI * 7.0 * 0.001));
        assert!((z - want).norm() < 1e-9 * want.norm(), "{z} {want}");
    }
}
