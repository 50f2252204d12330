//! The signal processing behind Fig. 3 and the sensitivity of section IV
//! (pure math, no IO): Welch cross-spectra, the H1 and the closed-loop
//! (excitation-referenced) FRF estimates with their coherence, the
//! frequency response of the observer-based equivalent PD controller
//! (eq. 13 with eq. 21), a zero-phase high-pass and the dominant frequency
//! of a signal (the "oscillation about 20 Hz" of Figs. 5 and 6).

use std::f64::consts::PI;

use nalgebra::{DMatrix, DVector};

pub use realfft::num_complex::Complex64 as C64;

use crate::welch;
pub use crate::welch::{Detrend, Spectra, Window};

/// The FRF estimates of Fig. 3 from the Welch spectra.
impl Spectra {
    /// H1 estimate of the FRF from signal `x` to signal `z`: S_xz / S_xx.
    pub fn h1(&self, x: usize, z: usize) -> Vec<C64> {
        self.cross(x, z)
            .iter()
            .zip(self.cross(x, x))
            .map(|(xz, xx)| xz / xx.re)
            .collect()
    }

    /// Closed-loop FRF from `x` to `z` referenced to an external excitation
    /// `r` uncorrelated with the loop's disturbances: S_rz / S_rx (the
    /// ratio of the two H1 estimates r → z and r → x). Unbiased by the
    /// feedback, unlike `h1(x, z)`.
    pub fn referenced(&self, r: usize, x: usize, z: usize) -> Vec<C64> {
        self.cross(r, z)
            .iter()
            .zip(self.cross(r, x))
            .map(|(rz, rx)| rz / rx)
            .collect()
    }

    /// Magnitude-squared coherence |S_ab|² / (S_aa·S_bb), in [0, 1].
    pub fn coherence(&self, a: usize, b: usize) -> Vec<f64> {
        self.cross(a, b)
            .iter()
            .zip(self.cross(a, a).iter().zip(self.cross(b, b)))
            .map(|(ab, (aa, bb))| {
                let d = aa.re * bb.re;
                if d > 0.0 {
                    (ab.norm_sqr() / d).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            })
            .collect()
    }
}

/// The ideal rigid-body dynamics of eq. (3): a double integrator, 1/(jω)².
pub fn double_integrator(f_hz: f64) -> C64 {
    let w = 2.0 * PI * f_hz;
    C64::new(-1.0 / (w * w), 0.0)
}

/// Phase in degrees, wrapped into [lo, lo + 360).
pub fn wrap_deg(deg: f64, lo: f64) -> f64 {
    lo + (deg - lo).rem_euclid(360.0)
}

/// Phase of `z` \[deg\] relative to a reference phase `ref_deg`, wrapped into [−180, 180).
pub fn phase_relative(z: C64, ref_deg: f64) -> f64 {
    wrap_deg(z.arg().to_degrees() - ref_deg, -180.0)
}

/// Delay in samples that best explains the phase of `h` relative to the
/// ideal double integrator (−180°) over the given frequencies: the
/// least-squares slope through the origin of the unwrapped phase lag
/// against ω·Ts. None with fewer than two usable points.
pub fn delay_samples(freq: &[f64], h: &[C64], ts: f64) -> Option<f64> {
    let mut pts: Vec<(f64, f64)> = freq
        .iter()
        .zip(h)
        .filter(|(f, h)| **f > 0.0 && h.norm() > 0.0 && h.re.is_finite() && h.im.is_finite())
        .map(|(f, h)| {
            (
                2.0 * PI * f * ts,
                (h.arg() - PI).rem_euclid(2.0 * PI) - 2.0 * PI,
            )
        })
        .collect();
    if pts.len() < 2 {
        return None;
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Unwrap along frequency, starting from the lowest point in (−2π, 0].
    let mut prev = pts[0].1;
    for p in pts.iter_mut().skip(1) {
        let mut v = p.1;
        while v - prev > PI {
            v -= 2.0 * PI;
        }
        while v - prev < -PI {
            v += 2.0 * PI;
        }
        p.1 = v;
        prev = v;
    }
    let (sxy, sxx) = pts
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x * y, b + x * x));
    Some(-sxy / sxx)
}

// ------------------------------------------------ the equivalent controller

/// The equivalent PD controller (21) as it runs inside S^rs: κp, κd of
/// eq. (21b) acting on the states ē, ē̇ that the Kalman observer (13)
/// reconstructs from y(k) − q_r(k−p) with the model (12b).
#[derive(Clone, Debug, PartialEq)]
pub struct ObserverPd {
    pub p: usize,
    pub ts: f64,
    /// k of eq. (13), p + 3 entries.
    pub gain: Vec<f64>,
    pub kappa_p: f64,
    pub kappa_d: f64,
}

impl ObserverPd {
    pub fn new(
        p: usize,
        ts: f64,
        gain: Vec<f64>,
        kappa_p: f64,
        kappa_d: f64,
    ) -> Result<Self, String> {
        if gain.len() != p + 3 {
            return Err(format!(
                "observer gain has {} entries, p = {p} needs {}",
                gain.len(),
                p + 3
            ));
        }
        if !(ts.is_finite()
            && ts > 0.0
            && [kappa_p, kappa_d]
                .iter()
                .chain(&gain)
                .all(|v| v.is_finite()))
        {
            return Err("observer gain, Ts, κp and κd must be finite (Ts > 0)".into());
        }
        Ok(Self {
            p,
            ts,
            gain,
            kappa_p,
            kappa_d,
        })
    }

    /// The closed observer-controller matrix A = (I − k cᵀ)(E − f gᵀ), with
    /// g = κp at ē and κd at ē̇: x̄(k+1) = A x̄(k) + k y'(k+1).
    fn matrix(&self) -> Vec<Vec<f64>> {
        let n = self.p + 3;
        let (e, f, _gamma, _c) = rrr_controller::observer::model_matrices(self.p, self.ts);
        let mut g = vec![0.0; n];
        g[self.p] = self.kappa_p;
        g[self.p + 1] = self.kappa_d;
        // B = E − f gᵀ
        let b: Vec<Vec<f64>> = (0..n)
            .map(|i| (0..n).map(|j| e[(i, j)] - f[i] * g[j]).collect())
            .collect();
        // A = (I − k cᵀ) B, c = e_0: row i of A = B_i − k_i·B_0
        (0..n)
            .map(|i| (0..n).map(|j| b[i][j] - self.gain[i] * b[0][j]).collect())
            .collect()
    }

    /// K(e^{jωTs}) with u*(k) = −K·y'(k): K = gᵀ (zI − A)⁻¹ k z.
    pub fn k_eff(&self, f_hz: f64) -> Result<C64, String> {
        let z = C64::from_polar(1.0, 2.0 * PI * f_hz * self.ts);
        let x = self
            .resolvent_k(z)
            .ok_or_else(|| format!("zI − A is singular at {f_hz} Hz"))?;
        Ok(x[self.p] * self.kappa_p + x[self.p + 1] * self.kappa_d)
    }

    /// x = (zI − A)⁻¹ k z, by LU with partial pivoting; None where zI − A
    /// is singular.
    fn resolvent_k(&self, z: C64) -> Option<DVector<C64>> {
        let n = self.p + 3;
        let a = self.matrix();
        let m = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                z - a[i][j]
            } else {
                C64::new(-a[i][j], 0.0)
            }
        });
        let rhs = DVector::from_iterator(n, self.gain.iter().map(|k| z * k));
        m.lu().solve(&rhs)
    }
}

/// The PD law (21a) as a discrete controller on the error alone, ē̇ taken
/// as the backward difference: C(e^{jωTs}) = κp + κd·(1 − e^{−jωTs})/Ts.
pub fn pd_backward(kappa_p: f64, kappa_d: f64, ts: f64, f_hz: f64) -> C64 {
    let zinv = C64::from_polar(1.0, -2.0 * PI * f_hz * ts);
    C64::new(kappa_p, 0.0) + (C64::new(1.0, 0.0) - zinv) * (kappa_d / ts)
}

// ------------------------------------------------ oscillation and chattering

/// One biquad section of a Butterworth high-pass (bilinear transform).
fn biquad_highpass(x: &mut [f64], fs: f64, fc: f64, q: f64) {
    let k = (PI * fc / fs).tan();
    let norm = 1.0 / (1.0 + k / q + k * k);
    let (b0, b1, b2) = (norm, -2.0 * norm, norm);
    let (a1, a2) = (2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm);
    let (mut x1, mut x2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);
    for v in x.iter_mut() {
        let y = b0 * *v + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
        x2 = x1;
        x1 = *v;
        y2 = y1;
        y1 = y;
        *v = y;
    }
}

/// Zero-phase high-pass: a 4th-order Butterworth at `fc` \[Hz\] run forward
/// and backward (8th-order magnitude, no phase), after removing x\[0\].
pub fn highpass(x: &[f64], fs: f64, fc: f64) -> Result<Vec<f64>, String> {
    if !(fc > 0.0 && fc < 0.5 * fs) {
        return Err(format!(
            "high-pass corner {fc} Hz is outside (0, fs/2 = {} Hz)",
            0.5 * fs
        ));
    }
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Err(format!("sample {i} is not finite ({})", x[i]));
    }
    let x0 = x.first().copied().unwrap_or(0.0);
    let mut y: Vec<f64> = x.iter().map(|v| v - x0).collect();
    // Butterworth 4th order: two sections, Q = 1/(2 cos(π/8)) and 1/(2 cos(3π/8)).
    let qs = [
        1.0 / (2.0 * (PI / 8.0).cos()),
        1.0 / (2.0 * (3.0 * PI / 8.0).cos()),
    ];
    for q in qs {
        biquad_highpass(&mut y, fs, fc, q);
    }
    y.reverse();
    for q in qs {
        biquad_highpass(&mut y, fs, fc, q);
    }
    y.reverse();
    Ok(y)
}

/// Welch PSD (Hann) of 1 Hz resolution, or of three covering segments
/// where the record is shorter than two seconds.
fn welch_1hz(x: &[f64], fs: f64) -> Result<welch::Psd, String> {
    let nperseg = (fs.round() as usize)
        .min(welch::covering_segment(x.len(), 3))
        .max(8);
    welch::welch(x, fs, nperseg)
}

/// Dominant frequency of a signal: the peak of the Welch PSD (Hann, 1 Hz
/// resolution where the record allows) of the zero-phase high-passed
/// signal within [f_lo, f_hi]. Returns (frequency \[Hz\], rms of the
/// high-passed signal, share of its power within ±2 Hz of the peak).
pub fn dominant_frequency(
    x: &[f64],
    fs: f64,
    fc: f64,
    f_lo: f64,
    f_hi: f64,
) -> Result<(f64, f64, f64), String> {
    let y = highpass(x, fs, fc)?;
    let psd = welch_1hz(&y, fs)?;
    let f0 = welch::peak_of(&psd.freq, &psd.density, f_lo, f_hi, true)
        .ok_or_else(|| format!("no PSD bin within [{f_lo}, {f_hi}] Hz"))?
        .f;
    let total: f64 = psd.density.iter().sum();
    let near: f64 = psd
        .freq
        .iter()
        .zip(&psd.density)
        .filter(|(f, _)| (**f - f0).abs() <= 2.0)
        .map(|(_, p)| p)
        .sum();
    let rms = (y.iter().map(|v| v * v).sum::<f64>() / y.len().max(1) as f64).sqrt();
    Ok((f0, rms, if total > 0.0 { near / total } else { 0.0 }))
}

/// Share of samples where the increment Δτ(k) = τ(k) − τ(k−1) reverses the
/// sign of Δτ(k−1): a relay chattering at fs/2 gives 1, white noise 2/3, a
/// smooth signal near 0.
pub fn reversal_rate(x: &[f64]) -> f64 {
    let d: Vec<f64> = x
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|v| v.is_finite())
        .collect();
    if d.len() < 2 {
        return 0.0;
    }
    let rev = d.windows(2).filter(|w| w[0] * w[1] < 0.0).count();
    rev as f64 / (d.len() - 1) as f64
}

/// RMS of `x` within [f_lo, f_hi] \[unit\], from its Welch PSD.
pub fn band_rms(x: &[f64], fs: f64, f_lo: f64, f_hi: f64) -> Result<f64, String> {
    let psd = welch_1hz(x, fs)?;
    let power: f64 = psd
        .freq
        .iter()
        .zip(&psd.density)
        .filter(|(f, _)| **f >= f_lo && **f <= f_hi)
        .map(|(_, p)| p * psd.df)
        .sum();
    Ok(power.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic uniform noise in [−0.5, 0.5).
    struct Noise(u64);
    impl Noise {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        }
    }

    /// Exact FRF of the zero-order-hold double integrator with p samples of
    /// delay: Ts²/2·(z + 1)/(z − 1)²·z^−p.
    /// Spectra of a periodic excitation: one period a segment, no window.
    fn periodic(signals: &[&[f64]], fs: f64, period: usize) -> Spectra {
        Spectra::new(
            signals,
            fs,
            period,
            period,
            Window::Rect,
            Detrend::SegmentMean,
        )
        .unwrap()
    }

    fn zoh_double_integrator(f: f64, ts: f64, p: usize) -> C64 {
        let z = C64::from_polar(1.0, 2.0 * PI * f * ts);
        let one = C64::new(1.0, 0.0);
        (z + one) / ((z - one) * (z - one)) * (0.5 * ts * ts) * z.powi(-(p as i32))
    }

    /// u → y through q(k+1) = q + Ts·qd + Ts²/2·u, qd(k+1) = qd + Ts·u, y(k) = q(k−p).
    fn simulate(u: &[f64], ts: f64, p: usize) -> Vec<f64> {
        let (mut q, mut qd) = (0.0, 0.0);
        let mut hist = vec![0.0; p + 1];
        u.iter()
            .map(|&u| {
                hist.rotate_right(1);
                hist[0] = q;
                let y = hist[p];
                q += ts * qd + 0.5 * ts * ts * u;
                qd += ts * u;
                y
            })
            .collect()
    }

    #[test]
    fn h1_of_a_delayed_double_integrator() {
        let (ts, p) = (1e-3, 2);
        let fs = 1.0 / ts;
        // First difference of white noise: the velocity stays bounded.
        let mut noise = Noise(0x9e37_79b9_7f4a_7c15);
        let w: Vec<f64> = (0..40_001).map(|_| noise.next()).collect();
        let u: Vec<f64> = w.windows(2).map(|w| (w[1] - w[0]) * 1e3).collect();
        let y = simulate(&u, ts, p);
        let s = Spectra::new(&[&u, &y], fs, 1000, 500, Window::Hann, Detrend::SegmentMean).unwrap();
        assert_eq!(s.segments, 79);
        let h = s.h1(0, 1);
        let coh = s.coherence(0, 1);
        for j in (20..=400).step_by(10) {
            let (f, exact) = (s.freq[j], zoh_double_integrator(s.freq[j], ts, p));
            assert!(
                (h[j].norm() / exact.norm() - 1.0).abs() < 0.05,
                "{f} Hz: |H| {} vs {}",
                h[j].norm(),
                exact.norm()
            );
            // The phase: −180° − ω(p + ½)Ts (p samples of delay, half a sample of hold).
            let expected = -180.0 - 360.0 * f * ts * (p as f64 + 0.5);
            assert!(
                phase_relative(h[j], expected).abs() < 2.0,
                "{f} Hz: phase {}°, expected {expected}°",
                h[j].arg().to_degrees()
            );
            assert!(coh[j] > 0.95, "{f} Hz: coherence {}", coh[j]);
        }
        // −40 dB/decade between 20 and 100 Hz, as the ideal 1/(jω)².
        let slope = 20.0 * (h[100].norm() / h[20].norm()).log10() / 5f64.log10();
        assert!((slope + 40.0).abs() < 0.5, "slope {slope} dB/decade");
        let ideal = 20.0
            * (double_integrator(100.0).norm() / double_integrator(20.0).norm()).log10()
            / 5f64.log10();
        assert!((ideal + 40.0).abs() < 1e-9);
        // The delay fit recovers p + ½.
        let d = delay_samples(&s.freq[20..300], &h[20..300], ts).unwrap();
        assert!((d - 2.5).abs() < 0.05, "delay {d} samples");
    }

    /// A periodic input on every bin, the initial speed chosen so that the
    /// response is periodic too: one rectangular window per period is exact.
    #[test]
    fn rectangular_window_is_exact_for_a_periodic_excitation() {
        let (ts, p, period) = (1e-3, 2, 200usize);
        let fs = 1.0 / ts;
        let u1: Vec<f64> = (0..period)
            .map(|k| {
                (1..period / 2)
                    .map(|m| {
                        (2.0 * PI * (m * k) as f64 / period as f64
                            - PI * (m * (m - 1)) as f64 / (period / 2) as f64)
                            .sin()
                    })
                    .sum()
            })
            .collect();
        // Speeds over one period from rest; the start speed that makes their mean 0.
        let mut v = 0.0;
        let mean_v = u1
            .iter()
            .map(|u| {
                let v0 = v;
                v += ts * u;
                v0
            })
            .sum::<f64>()
            / period as f64;
        let u: Vec<f64> = u1.iter().cycle().take(period * 6).copied().collect();
        let (mut q, mut qd) = (0.0, -mean_v);
        let mut hist = vec![0.0; p + 1];
        let y: Vec<f64> = u
            .iter()
            .map(|&u| {
                hist.rotate_right(1);
                hist[0] = q;
                q += ts * qd + 0.5 * ts * ts * u;
                qd += ts * u;
                hist[p]
            })
            .collect();
        let s = periodic(&[&u[period..], &y[period..]], fs, period);
        assert_eq!(s.segments, 5);
        let h = s.h1(0, 1);
        for m in 1..period / 2 {
            let exact = zoh_double_integrator(s.freq[m], ts, p);
            assert!(
                (h[m] / exact - 1.0).norm() < 1e-6,
                "{} Hz: {} vs {exact}",
                s.freq[m],
                h[m]
            );
        }
        assert!(s.coherence(0, 1)[1..period / 2]
            .iter()
            .all(|c| *c > 1.0 - 1e-9));
    }

    /// Closed loop: the plant of the tests above under PD feedback on its
    /// delayed output, a low-frequency disturbance at its input, and a
    /// periodic excitation r on the reference. H1 from u to y is biased
    /// where the disturbance dominates u; the estimate referenced to r is not.
    #[test]
    fn referenced_estimate_is_unbiased_in_closed_loop() {
        let (ts, p) = (1e-3, 2);
        let fs = 1.0 / ts;
        let (kp, kd) = (400.0, 40.0);
        let period = 500usize; // lines every 2 Hz
        let lines: Vec<usize> = (1..=100).collect();
        let table: Vec<(f64, f64)> = (0..period)
            .map(|k| {
                lines.iter().fold((0.0, 0.0), |(a, b), &m| {
                    let w = 2.0 * PI * m as f64 * fs / period as f64;
                    let ph = -PI * (m * (m - 1)) as f64 / lines.len() as f64;
                    let s = (w * k as f64 * ts + ph).sin() * 1e-4;
                    (a + s, b - w * w * s)
                })
            })
            .collect();
        let r_at = |k: usize| table[k % period];
        let mut noise = Noise(7);
        let n = period * 200;
        let (mut q, mut qd) = (0.0, 0.0);
        let mut hist = vec![0.0; p + 1];
        let (mut prev_e, mut d) = (0.0, 0.0);
        let (mut rs, mut us, mut ys) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..n {
            hist.rotate_right(1);
            hist[0] = q;
            let (r, rdd) = r_at(k);
            let e = hist[p] - r_at(k + period - p).0;
            let u = rdd - kp * e - kd * (e - prev_e) / ts;
            prev_e = e;
            d = 0.99 * d + 0.01 * noise.next() * 40.0;
            q += ts * qd + 0.5 * ts * ts * (u + d);
            qd += ts * (u + d);
            if k >= 4 * period {
                rs.push(r);
                us.push(u);
                ys.push(hist[p]);
            }
        }
        let s = periodic(&[&rs, &us, &ys], fs, period);
        let (referenced, h1, coh) = (s.referenced(0, 1, 2), s.h1(1, 2), s.coherence(0, 1));
        let (mut coherent, mut biased) = (0, 0);
        let m_avg = s.segments as f64;
        for &m in &lines {
            let exact = zoh_double_integrator(s.freq[m], ts, p);
            let (er, eh) = (
                (referenced[m] / exact - 1.0).norm(),
                (h1[m] / exact - 1.0).norm(),
            );
            // Random error of the estimate: sqrt((1 − γ²)/(2Mγ²)) (Bendat & Piersol); allow 4 of it.
            let g = coh[m];
            let bound = 4.0 * ((1.0 - g) / (2.0 * m_avg * g)).sqrt() + 0.01;
            if g >= 0.2 {
                assert!(
                    er < bound,
                    "{} Hz (γ² = {g:.2}): referenced estimate off by {er:.3} (bound {bound:.3})",
                    s.freq[m]
                );
                biased += usize::from(eh > 0.3 && er < eh / 3.0);
            }
            coherent += usize::from(g >= 0.9);
        }
        assert!(coherent >= 90, "only {coherent} lines with γ² >= 0.9");
        assert!(
            biased >= 1,
            "H1 should be visibly biased by the feedback where the disturbance dominates u"
        );
    }

    /// The frequency response of the observer-based PD equals the time-domain
    /// recursion (13), (21) driven by a sinusoid.
    #[test]
    fn observer_pd_matches_its_recursion() {
        // Gain of the default config's observer (p = 2, ζ_var = 3e3, Δ²/12).
        let gain = vec![
            0.394670417859669,
            0.49937068760574654,
            0.6163888736514601,
            123.17714419553154,
            12317.916299636037,
        ];
        let ts = 1e-3;
        let (kp, kd) = rrr_controller::dsmc::equivalent_pd(5.0, ts);
        let c = ObserverPd::new(2, ts, gain.clone(), kp, kd).unwrap();
        for f in [3.0, 20.0, 66.0, 200.0] {
            let w = 2.0 * PI * f * ts;
            // Observer (13) with u* = −κp ē − κd ē̇ on y'(k) = cos(wk).
            let (n, p) = (5usize, 2usize);
            let mut xhat = vec![0.0; n];
            let (mut acc_c, mut acc_s) = (0.0, 0.0);
            let total = 20_000;
            for k in 0..total {
                let y = (w * k as f64).cos();
                let innov = y - xhat[0];
                let xbar: Vec<f64> = (0..n).map(|i| xhat[i] + gain[i] * innov).collect();
                let u = -kp * xbar[p] - kd * xbar[p + 1];
                if k >= total / 2 {
                    acc_c += u * (w * k as f64).cos();
                    acc_s += u * (w * k as f64).sin();
                }
                // x̂(k+1) = E x̄ + f u
                let mut next = vec![0.0; n];
                next[0] = xbar[1];
                next[1] = xbar[2];
                next[p] =
                    xbar[p] + ts * xbar[p + 1] + 0.5 * ts * ts * xbar[p + 2] + 0.5 * ts * ts * u;
                next[p + 1] = xbar[p + 1] + ts * xbar[p + 2] + ts * u;
                next[p + 2] = xbar[p + 2];
                xhat = next;
            }
            let m = (total / 2) as f64;
            // u ≈ Re(U e^{jwk}) with U = 2(acc_c − j acc_s)/m = −K.
            let u_phasor = C64::new(2.0 * acc_c / m, -2.0 * acc_s / m);
            let k = c.k_eff(f).unwrap();
            assert!(
                (u_phasor + k).norm() / k.norm() < 0.01,
                "{f} Hz: recursion {u_phasor}, K {k}"
            );
        }
        assert!(ObserverPd::new(2, ts, vec![1.0; 4], kp, kd).is_err());
    }

    /// The LU solve of (zI − A) x = k z meets its equation, and nalgebra's
    /// complex LU gives a known solution.
    #[test]
    fn resolvent_solves_its_system() {
        let a = DMatrix::from_row_slice(
            3,
            3,
            &[
                C64::new(2.0, 1.0),
                C64::new(0.0, -1.0),
                C64::new(1.0, 0.0),
                C64::new(1.0, 0.0),
                C64::new(3.0, 0.0),
                C64::new(0.0, 2.0),
                C64::new(0.0, 1.0),
                C64::new(1.0, 1.0),
                C64::new(4.0, -1.0),
            ],
        );
        let x = DVector::from_vec(vec![
            C64::new(1.0, -2.0),
            C64::new(0.5, 0.0),
            C64::new(-1.0, 3.0),
        ]);
        let b = &a * &x;
        let got = a.lu().solve(&b).unwrap();
        assert!((got - x).norm() < 1e-12);

        let gain = vec![0.39, 0.50, 0.62, 123.2, 12317.9];
        let ts = 1e-3;
        let (kp, kd) = rrr_controller::dsmc::equivalent_pd(5.0, ts);
        let c = ObserverPd::new(2, ts, gain.clone(), kp, kd).unwrap();
        let z = C64::from_polar(1.0, 2.0 * PI * 20.0 * ts);
        let x = c.resolvent_k(z).unwrap();
        let am = c.matrix();
        for (i, k) in gain.iter().enumerate() {
            let row: C64 = (0..5)
                .map(|j| (if i == j { z } else { C64::new(0.0, 0.0) } - am[i][j]) * x[j])
                .sum();
            assert!(
                (row - z * k).norm() < 1e-9 * k.abs().max(1.0),
                "row {i}: {row}"
            );
        }
    }

    #[test]
    fn backward_difference_pd() {
        let c = pd_backward(5000.0, 1000.0, 1e-3, 0.0);
        assert!((c - C64::new(5000.0, 0.0)).norm() < 1e-9);
        // Low frequencies: κp + jωκd.
        let c = pd_backward(5000.0, 1000.0, 1e-3, 1.0);
        assert!((c.im / (2.0 * PI * 1000.0) - 1.0).abs() < 1e-3);
    }

    #[test]
    fn dominant_frequency_ignores_the_slow_part() {
        let fs = 1000.0;
        let x: Vec<f64> = (0..4500)
            .map(|k| {
                let t = k as f64 / fs;
                1e-3 * (2.0 * PI * 0.3 * t).sin()
                    + 2e-4 * t * t
                    + 5e-6 * (2.0 * PI * 66.0 * t).sin()
            })
            .collect();
        let (f, rms, share) = dominant_frequency(&x, fs, 10.0, 10.0, 250.0).unwrap();
        assert!((f - 66.0).abs() <= 1.0, "peak at {f} Hz");
        assert!((rms / (5e-6 / 2f64.sqrt()) - 1.0).abs() < 0.1, "rms {rms}");
        assert!(share > 0.9, "share {share}");
        assert!(highpass(&x, fs, 600.0).is_err());
        assert!(highpass(&[1.0, f64::NAN], fs, 10.0).is_err());
    }

    #[test]
    fn reversal_rate_tells_relay_from_smooth() {
        let relay: Vec<f64> = (0..1000)
            .map(|k| if k % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        assert_eq!(reversal_rate(&relay), 1.0);
        let smooth: Vec<f64> = (0..1000).map(|k| (k as f64 * 0.01).sin()).collect();
        assert!(reversal_rate(&smooth) < 0.01);
        let mut noise = Noise(3);
        let white: Vec<f64> = (0..100_000).map(|_| noise.next()).collect();
        assert!((reversal_rate(&white) - 2.0 / 3.0).abs() < 0.01);
        assert_eq!(reversal_rate(&[1.0]), 0.0);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(Spectra::new(&[], 1000.0, 8, 8, Window::Rect, Detrend::SegmentMean).is_err());
        assert!(Spectra::new(
            &[&[1.0; 4]],
            1000.0,
            8,
            8,
            Window::Rect,
            Detrend::SegmentMean
        )
        .is_err());
        assert!(Spectra::new(
            &[&[1.0; 10], &[1.0; 9]],
            1000.0,
            4,
            4,
            Window::Rect,
            Detrend::SegmentMean
        )
        .is_err());
        assert!(Spectra::new(
            &[&[f64::NAN; 10]],
            1000.0,
            4,
            4,
            Window::Rect,
            Detrend::SegmentMean
        )
        .is_err());
        assert!(
            Spectra::new(&[&[1.0; 10]], 0.0, 4, 4, Window::Rect, Detrend::SegmentMean).is_err()
        );
        assert!(delay_samples(&[1.0], &[C64::new(-1.0, 0.0)], 1e-3).is_none());
        assert_eq!(wrap_deg(-190.0, -180.0), 170.0);
        assert_eq!(wrap_deg(45.0, -315.0), -315.0);
    }
}
