//! `pid-notch`: the loop-shaped baseline of practice. Per joint
//!
//! u*(k) = −C(z)·z(k),  C(s) = kp·(1 + 1/(ti·s))·(1 + td·s)/(1 + td·s/α)·N(s)·F(s),
//!
//! a PI with a lead (a filtered derivative, its maximum phase at √α/td), a
//! notch N(s) = (s² + 2dζωn·s + ωn²)/(s² + 2ζωn·s + ωn²) at the identified
//! mode and a second-order Butterworth low-pass F(s), each discretized by
//! Tustin prewarped at its own frequency, the integrator by plain Tustin.
//!
//! It acts on the measured delayed error z = y(k) − q_r(k−p), not on the
//! observer's ē: the identified FRF is u* → y, so the loop the tuner shapes
//! (`rrr-lab loop-shape`) is exactly L = C(e^{jωTs})·P, with no observer in
//! it. Computed torque (eq. 2, 5) still takes the shared observer's ē, ē̇.
//! It reports the DSMC's s and S^rs on ē, for comparison (like `pd`).

use nalgebra::Complex;
use rrr_common::config::{Config, ConfigError};
use serde::{Deserialize, Serialize};

use super::dsmc::DsmcLaw;
use crate::dsmc::Dsmc;
use crate::law::{JointLaw, LawInput, LawOutput, Parameter};
use crate::observer::ObserverDesign;

/// `[controller.pid_notch]`: the continuous design, per joint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidNotchConfig {
    /// Proportional gain \[1/s²\]: u* per rad of z.
    pub kp: [f64; 3],
    /// Integral time \[s\].
    pub ti: [f64; 3],
    /// The lead's zero at 1/td \[s\] ...
    pub td: [f64; 3],
    /// ... and its pole at lead_ratio/td (≥ 1; 1 is no lead).
    pub lead_ratio: [f64; 3],
    /// The notch's centre \[Hz\], its poles' damping, and its depth at the
    /// centre: the zeros' damping over the poles' (1 is no notch).
    pub notch_hz: [f64; 3],
    pub notch_zeta: [f64; 3],
    pub notch_depth: [f64; 3],
    /// The Butterworth low-pass's corner \[Hz\].
    pub lowpass_hz: [f64; 3],
    /// Anti-windup: the integral's share of u* is clamped to ± this \[rad/s²\].
    pub integral_max: [f64; 3],
}

/// The keys of [`PidNotchConfig`], in its order (for the tuner's edits).
pub const KEYS: [&str; 9] = [
    "kp",
    "ti",
    "td",
    "lead_ratio",
    "notch_hz",
    "notch_zeta",
    "notch_depth",
    "lowpass_hz",
    "integral_max",
];

/// A rule of the section: key, values, test, what it says.
type Rule<'a> = (&'a str, &'a [f64; 3], &'a dyn Fn(f64) -> bool, &'a str);

/// One joint's continuous design.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointParams {
    pub kp: f64,
    pub ti: f64,
    pub td: f64,
    pub lead_ratio: f64,
    pub notch_hz: f64,
    pub notch_zeta: f64,
    pub notch_depth: f64,
    pub lowpass_hz: f64,
    pub integral_max: f64,
}

impl JointParams {
    /// The values in [`KEYS`]' order.
    pub fn values(&self) -> [f64; 9] {
        [
            self.kp,
            self.ti,
            self.td,
            self.lead_ratio,
            self.notch_hz,
            self.notch_zeta,
            self.notch_depth,
            self.lowpass_hz,
            self.integral_max,
        ]
    }
}

impl PidNotchConfig {
    pub fn joint(&self, i: usize) -> JointParams {
        JointParams {
            kp: self.kp[i],
            ti: self.ti[i],
            td: self.td[i],
            lead_ratio: self.lead_ratio[i],
            notch_hz: self.notch_hz[i],
            notch_zeta: self.notch_zeta[i],
            notch_depth: self.notch_depth[i],
            lowpass_hz: self.lowpass_hz[i],
            integral_max: self.integral_max[i],
        }
    }

    /// Every rule, one line each: finite, positive, the filters' frequencies
    /// below Nyquist (Tustin's prewarping needs ω·Ts/2 < π/2).
    pub fn check(&self, ts: f64) -> Result<(), ConfigError> {
        let nyquist = 0.5 / ts;
        let positive = |v: f64| v > 0.0;
        let below_nyquist = |v: f64| v > 0.0 && v < nyquist;
        let nyq_rule = format!("must be in (0, {nyquist}) Hz: below Nyquist");
        let rules: [Rule; 9] = [
            ("kp", &self.kp, &positive, "must be > 0 [1/s^2]"),
            ("ti", &self.ti, &positive, "must be > 0 [s]"),
            ("td", &self.td, &positive, "must be > 0 [s]"),
            (
                "lead_ratio",
                &self.lead_ratio,
                &|v| v >= 1.0,
                "must be >= 1",
            ),
            ("notch_hz", &self.notch_hz, &below_nyquist, &nyq_rule),
            ("notch_zeta", &self.notch_zeta, &positive, "must be > 0"),
            (
                "notch_depth",
                &self.notch_depth,
                &|v| v > 0.0 && v <= 1.0,
                "must be in (0, 1]",
            ),
            ("lowpass_hz", &self.lowpass_hz, &below_nyquist, &nyq_rule),
            (
                "integral_max",
                &self.integral_max,
                &positive,
                "must be > 0 [rad/s^2]",
            ),
        ];
        let field = |key: &str, i: usize| format!("controller.pid_notch.{key}[{i}]");
        for (key, values, ok, rule) in rules {
            for (i, &v) in values.iter().enumerate() {
                if !v.is_finite() {
                    return Err(ConfigError::new(field(key, i), "must be finite"));
                }
                if !ok(v) {
                    return Err(ConfigError::new(field(key, i), format!("= {v} {rule}")));
                }
            }
        }
        for i in 0..3 {
            let pole_hz = self.lead_ratio[i] / (2.0 * core::f64::consts::PI * self.td[i]);
            if pole_hz >= nyquist {
                return Err(ConfigError::new(
                    field("td", i),
                    format!(
                        "puts the lead's pole lead_ratio/(2 pi td) = {pole_hz:.1} Hz at or above Nyquist ({nyquist} Hz)"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// A second-order section y = (b0 + b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²) x,
/// transposed direct form II.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Biquad {
    pub b: [f64; 3],
    pub a: [f64; 2],
    state: [f64; 2],
}

impl Biquad {
    /// H(s) = (n0 s² + n1 s + n2)/(d0 s² + d1 s + d2) by Tustin, s = c(z−1)/(z+1),
    /// prewarped to be exact at ω0 \[rad/s\]: c = ω0/tan(ω0 Ts/2). A first-order
    /// H (n0 = d0 = 0) stays first order (no cancelled pole at z = −1).
    pub fn tustin(n: [f64; 3], d: [f64; 3], w0: f64, ts: f64) -> Self {
        let c = w0 / (0.5 * w0 * ts).tan();
        let map = |p: [f64; 3]| {
            if n[0] == 0.0 && d[0] == 0.0 {
                [p[1] * c + p[2], p[2] - p[1] * c, 0.0]
            } else {
                let c2 = c * c;
                [
                    p[0] * c2 + p[1] * c + p[2],
                    2.0 * (p[2] - p[0] * c2),
                    p[0] * c2 - p[1] * c + p[2],
                ]
            }
        };
        let (bn, ad) = (map(n), map(d));
        Self {
            b: bn.map(|x| x / ad[0]),
            a: [ad[1] / ad[0], ad[2] / ad[0]],
            state: [0.0; 2],
        }
    }

    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.state[0];
        self.state[0] = self.b[1] * x - self.a[0] * y + self.state[1];
        self.state[1] = self.b[2] * x - self.a[1] * y;
        y
    }

    /// H(z) at z = e^{jωTs}, given z⁻¹.
    pub fn response(&self, zi: Complex<f64>) -> Complex<f64> {
        let num = zi * (zi * self.b[2] + self.b[1]) + self.b[0];
        let den = zi * (zi * self.a[1] + self.a[0]) + 1.0;
        num / den
    }

    pub fn reset(&mut self) {
        self.state = [0.0; 2];
    }
}

/// One joint's discrete controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PidNotchJoint {
    pub params: JointParams,
    pub lead: Biquad,
    pub notch: Biquad,
    pub lowpass: Biquad,
    /// Ts/(2 ti): Tustin's integrator gain.
    pub ki: f64,
    /// The integral's clamp, integral_max/kp \[rad\].
    pub i_max: f64,
    integral: f64,
    w_prev: f64,
}

impl PidNotchJoint {
    /// The discrete filters of `p` at `ts` (rules checked by the caller).
    pub fn new(p: &JointParams, ts: f64) -> Self {
        use core::f64::consts::{PI, SQRT_2};
        let alpha = p.lead_ratio;
        let lead = Biquad::tustin(
            [0.0, p.td, 1.0],
            [0.0, p.td / alpha, 1.0],
            alpha.sqrt() / p.td,
            ts,
        );
        let wn = 2.0 * PI * p.notch_hz;
        let zd = 2.0 * p.notch_zeta * wn;
        let notch = Biquad::tustin(
            [1.0, zd * p.notch_depth, wn * wn],
            [1.0, zd, wn * wn],
            wn,
            ts,
        );
        let wl = 2.0 * PI * p.lowpass_hz;
        let lowpass = Biquad::tustin([0.0, 0.0, wl * wl], [1.0, SQRT_2 * wl, wl * wl], wl, ts);
        Self {
            params: *p,
            lead,
            notch,
            lowpass,
            ki: 0.5 * ts / p.ti,
            i_max: p.integral_max / p.kp,
            integral: 0.0,
            w_prev: 0.0,
        }
    }

    /// u*(k) = −C(z) z(k); the integrator clamped (anti-windup by
    /// conditional integration: deterministic, one compare).
    #[inline]
    pub fn step(&mut self, z: f64) -> f64 {
        let w = self.lowpass.step(self.notch.step(self.lead.step(z)));
        self.integral =
            (self.integral + self.ki * (w + self.w_prev)).clamp(-self.i_max, self.i_max);
        self.w_prev = w;
        -self.params.kp * (w + self.integral)
    }

    /// C(e^{jωTs}) of exactly these filters, unclamped: the loop the tuner
    /// shapes is L = C·P with P the identified FRF u* → y.
    pub fn response(&self, f_hz: f64, ts: f64) -> Complex<f64> {
        let zi = Complex::from_polar(1.0, -2.0 * core::f64::consts::PI * f_hz * ts);
        let pi = Complex::new(1.0, 0.0)
            + (Complex::new(1.0, 0.0) + zi) / (Complex::new(1.0, 0.0) - zi) * self.ki;
        pi * self.lead.response(zi)
            * self.notch.response(zi)
            * self.lowpass.response(zi)
            * self.params.kp
    }

    pub fn reset(&mut self) {
        self.lead.reset();
        self.notch.reset();
        self.lowpass.reset();
        self.integral = 0.0;
        self.w_prev = 0.0;
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct PidNotchLaw {
    pub joints: [PidNotchJoint; 3],
    /// `[controller.dsmc]`, for s and S^rs only.
    pub dsmc: [Dsmc; 3],
}

impl JointLaw for PidNotchLaw {
    const NAME: &'static str = "pid-notch";
    const SLIDING: bool = false;
    const SECTION: &'static str = "pid_notch";

    fn new(cfg: &Config, _observer: &ObserverDesign) -> Result<Self, ConfigError> {
        let c: PidNotchConfig = super::section(cfg, Self::SECTION)?;
        let ts = cfg.timing.ts;
        c.check(ts)?;
        Ok(Self {
            joints: core::array::from_fn(|i| PidNotchJoint::new(&c.joint(i), ts)),
            dsmc: DsmcLaw::joints(cfg),
        })
    }

    #[inline]
    fn step(&mut self, x: &LawInput) -> LawOutput {
        let mut out = LawOutput::from_observer(x);
        DsmcLaw::sliding(&self.dsmc, &mut out);
        for (u, (j, &z)) in out.u_star.iter_mut().zip(self.joints.iter_mut().zip(&x.z)) {
            *u = j.step(z);
        }
        out
    }

    fn predict(&mut self, _u_star: &[f64; 3]) {}

    fn coast(&mut self, _last_u_star: &[f64; 3]) {}

    fn reset(&mut self) {
        self.joints.iter_mut().for_each(PidNotchJoint::reset);
    }

    fn parameters(&self) -> Vec<Parameter> {
        let units = ["1/s^2", "s", "s", "-", "Hz", "-", "-", "Hz", "rad/s^2"];
        KEYS.iter()
            .zip(units)
            .enumerate()
            .map(|(n, (key, unit))| {
                Parameter::new(key, unit, self.joints.map(|j| j.params.values()[n]))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> JointParams {
        JointParams {
            kp: 900.0,
            ti: 0.08,
            td: 0.05,
            lead_ratio: 10.0,
            notch_hz: 28.0,
            notch_zeta: 0.3,
            notch_depth: 0.1,
            lowpass_hz: 60.0,
            integral_max: 1e9,
        }
    }

    /// The filters' impulse response, transformed by a sum at e^{jωTs}
    /// (they decay: the integrator is taken out as 1/(1 − z⁻¹) by running
    /// the difference of the response), equals `response`.
    #[test]
    fn the_filters_impulse_response_is_the_frequency_response() {
        let ts = 0.001;
        let mut j = PidNotchJoint::new(&params(), ts);
        let h: Vec<f64> = (0..20_000)
            .map(|k| j.step(if k == 0 { 1.0 } else { 0.0 }))
            .collect();
        for f in [0.7, 5.0, 8.0, 27.0, 28.0, 60.0, 300.0] {
            let zi = Complex::from_polar(1.0, -2.0 * core::f64::consts::PI * f * ts);
            // (1 − z⁻¹)·C(z): the impulse response's first difference decays.
            let (mut sum, mut zk, mut prev) = (Complex::new(0.0, 0.0), Complex::new(1.0, 0.0), 0.0);
            for &x in &h {
                sum += zk * -(x - prev);
                prev = x;
                zk *= zi;
            }
            let want = j.response(f, ts) * (Complex::new(1.0, 0.0) - zi);
            assert!(
                (sum - want).norm() < 1e-9 * want.norm(),
                "{f} Hz: {sum} vs {want}"
            );
        }
    }

    #[test]
    fn the_notch_and_the_lowpass_are_exact_at_their_frequencies() {
        let ts = 0.001;
        let j = PidNotchJoint::new(&params(), ts);
        let at = |f: f64| Complex::from_polar(1.0, -2.0 * core::f64::consts::PI * f * ts);
        assert!((j.notch.response(at(28.0)).norm() - 0.1).abs() < 1e-12);
        let lp = j.lowpass.response(at(60.0)).norm();
        assert!(
            (lp - core::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12,
            "{lp}"
        );
        assert!((j.lowpass.response(at(0.0)).norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_integral_is_clamped() {
        let mut p = params();
        p.integral_max = 5.0;
        let mut j = PidNotchJoint::new(&p, 0.001);
        let mut u = 0.0;
        for _ in 0..100_000 {
            u = j.step(1e-3);
        }
        // Steady: the proportional part kp·z plus the clamped integral.
        assert!((u + p.kp * 1e-3 + 5.0).abs() < 1e-6, "{u}");
    }
}
