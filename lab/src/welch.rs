//! Spectra of recorded signals (pure math, no IO): the one Welch estimator
//! (auto- and cross-spectra of signals sampled together), the power spectral
//! density and the cumulative power spectrum (CPS) of Fig. 5, right.

use std::f64::consts::PI;

use realfft::num_complex::Complex64 as C64;
use realfft::RealFftPlanner;

/// One-sided power spectral density: `density[j]` \[unit²/Hz\] at `freq[j]` \[Hz\].
#[derive(Clone, Debug, PartialEq)]
pub struct Psd {
    pub freq: Vec<f64>,
    pub density: Vec<f64>,
    /// Frequency resolution Δf = fs / nperseg \[Hz\].
    pub df: f64,
    /// Number of averaged segments.
    pub segments: usize,
}

/// Segment length such that `segments` Hann windows with 50 % overlap
/// cover all `len` samples: nperseg = 2·len / (segments + 1).
pub fn covering_segment(len: usize, segments: usize) -> usize {
    2 * len / (segments.max(1) + 1)
}

/// Window applied to each Welch segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Window {
    /// No window: leakage-free for a periodic excitation when a segment is a
    /// whole number of its periods.
    Rect,
    /// Periodic Hann window, for random excitation.
    Hann,
}

/// What is subtracted from each Welch segment before its window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Detrend {
    /// The mean of the whole record: the CPS then ends at the record's
    /// (window-weighted) variance (Parseval), and a slow drift keeps its
    /// power in the lowest bins, as Fig. 5's CPS of an error should show.
    RecordMean,
    /// Each segment's own mean: for FRF and coherence estimates, where a
    /// segment's offset is no part of the response and would only leak
    /// into the bins next to DC.
    SegmentMean,
}

/// Welch's averaged auto- and cross-spectra of several signals sampled
/// together: `cross(a, b)[j]` = mean over segments of conj(X_a)·X_b at
/// `freq[j]`, one-sided density scaling 2/(fs·Σw²) \[unit_a·unit_b/Hz\]
/// (the scaling cancels in every ratio of them).
#[derive(Clone, Debug)]
pub struct Spectra {
    pub freq: Vec<f64>,
    /// Frequency resolution fs / nperseg \[Hz\].
    pub df: f64,
    pub segments: usize,
    n: usize,
    /// Row-major n × n matrix of spectra, each `freq.len()` long.
    s: Vec<Vec<C64>>,
}

impl Spectra {
    /// Segments of `nperseg` samples every `step` samples, each `detrend`ed
    /// and with `window` applied. Every signal must be finite and as long as
    /// the first; samples after the last full segment are left out.
    pub fn new(
        signals: &[&[f64]],
        fs: f64,
        nperseg: usize,
        step: usize,
        window: Window,
        detrend: Detrend,
    ) -> Result<Self, String> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(format!("sampling frequency {fs} Hz is not positive"));
        }
        if signals.is_empty() {
            return Err("no signals to analyse".into());
        }
        if nperseg < 4 {
            return Err(format!(
                "segment of {nperseg} samples is too short (needs 4)"
            ));
        }
        if step == 0 {
            return Err(format!(
                "segments of {nperseg} samples every 0 samples are unusable (need a step > 0)"
            ));
        }
        let len = signals[0].len();
        for (a, x) in signals.iter().enumerate() {
            let which = if signals.len() > 1 {
                format!("signal {a}: ")
            } else {
                String::new()
            };
            if x.len() != len {
                return Err(format!(
                    "signal {a} holds {} samples, signal 0 holds {len}",
                    x.len()
                ));
            }
            if let Some(i) = x.iter().position(|v| !v.is_finite()) {
                return Err(format!("{which}sample {i} is not finite ({})", x[i]));
            }
        }
        if len < nperseg {
            return Err(format!(
                "{len} samples are fewer than one segment of {nperseg}"
            ));
        }
        let w: Vec<f64> = match window {
            Window::Rect => vec![1.0; nperseg],
            Window::Hann => (0..nperseg)
                .map(|k| 0.5 - 0.5 * (2.0 * PI * k as f64 / nperseg as f64).cos())
                .collect(),
        };
        let w2: f64 = w.iter().map(|v| v * v).sum();
        let record_mean: Vec<f64> = signals
            .iter()
            .map(|x| x.iter().sum::<f64>() / len as f64)
            .collect();
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(nperseg);
        let mut input = fft.make_input_vec();
        let mut scratch = fft.make_scratch_vec();
        let bins = nperseg / 2 + 1;
        let n = signals.len();
        let mut spectra: Vec<Vec<C64>> = vec![fft.make_output_vec(); n];
        let mut s = vec![vec![C64::new(0.0, 0.0); bins]; n * n];
        let mut segments = 0usize;
        let mut start = 0usize;
        while start + nperseg <= len {
            for ((x, out), m) in signals.iter().zip(spectra.iter_mut()).zip(&record_mean) {
                let seg = &x[start..start + nperseg];
                let mean = match detrend {
                    Detrend::RecordMean => *m,
                    Detrend::SegmentMean => seg.iter().sum::<f64>() / nperseg as f64,
                };
                for (v, (xi, wi)) in input.iter_mut().zip(seg.iter().zip(&w)) {
                    *v = (xi - mean) * wi;
                }
                fft.process_with_scratch(&mut input, out, &mut scratch)
                    .map_err(|e| format!("FFT: {e}"))?;
            }
            for a in 0..n {
                for b in 0..n {
                    for ((acc, xa), xb) in s[a * n + b].iter_mut().zip(&spectra[a]).zip(&spectra[b])
                    {
                        *acc += xa.conj() * xb;
                    }
                }
            }
            segments += 1;
            start += step;
        }
        let scale = 2.0 / (fs * w2 * segments as f64);
        for row in &mut s {
            for v in row.iter_mut() {
                *v *= scale;
            }
        }
        let df = fs / nperseg as f64;
        Ok(Self {
            freq: (0..bins).map(|j| j as f64 * df).collect(),
            df,
            segments,
            n,
            s,
        })
    }

    /// S_ab(f) = E[conj(X_a)·X_b].
    pub fn cross(&self, a: usize, b: usize) -> &[C64] {
        &self.s[a * self.n + b]
    }

    /// S_aa(f), real.
    pub fn auto(&self, a: usize) -> Vec<f64> {
        self.cross(a, a).iter().map(|v| v.re).collect()
    }
}

/// Welch's PSD: the record's mean removed (`Detrend::RecordMean`), periodic
/// Hann window of `nperseg` samples, 50 % overlap, one-sided, density
/// scaling |X|² / (fs Σw²), doubled except at DC and Nyquist. Samples after
/// the last full segment are left out.
pub fn welch(x: &[f64], fs: f64, nperseg: usize) -> Result<Psd, String> {
    let s = Spectra::new(
        &[x],
        fs,
        nperseg,
        nperseg / 2,
        Window::Hann,
        Detrend::RecordMean,
    )?;
    let bins = s.freq.len();
    // `Spectra` doubles every bin; DC and Nyquist have no mirror image.
    let density = s
        .auto(0)
        .into_iter()
        .enumerate()
        .map(|(j, p)| {
            if j == 0 || (nperseg.is_multiple_of(2) && j == bins - 1) {
                p / 2.0
            } else {
                p
            }
        })
        .collect();
    Ok(Psd {
        freq: s.freq,
        density,
        df: s.df,
        segments: s.segments,
    })
}

/// The extreme of a spectrum `v` over `freq`.
#[derive(Clone, Debug)]
pub struct Peak {
    /// \[Hz\]
    pub f: f64,
    pub value: f64,
}

/// The largest (`max`) or smallest finite `v[j]` with `freq[j]` in [lo, hi];
/// the first of equals.
pub fn peak_of(freq: &[f64], v: &[f64], lo: f64, hi: f64, max: bool) -> Option<Peak> {
    let mut best: Option<Peak> = None;
    for (&f, &x) in freq.iter().zip(v) {
        if f < lo || f > hi || !x.is_finite() {
            continue;
        }
        let better = best
            .as_ref()
            .is_none_or(|b| if max { x > b.value } else { x < b.value });
        if better {
            best = Some(Peak { f, value: x });
        }
    }
    best
}

/// Fig. 5: cumulative power spectrum, CPS(f_j) = Σ_{i ≤ j} PSD(f_i)·Δf
/// \[unit²\]. Its last value is the (window-weighted) variance of the signal
/// (Parseval).
pub fn cumulative(psd: &Psd) -> Vec<f64> {
    psd.density
        .iter()
        .scan(0.0, |sum, p| {
            *sum += p * psd.df;
            Some(*sum)
        })
        .collect()
}

/// (frequencies \[Hz\], CPS \[unit²\]) of `x` sampled at `fs`, from `segments`
/// overlapping Welch segments that cover the whole record.
pub fn cps(x: &[f64], fs: f64, segments: usize) -> Result<(Vec<f64>, Vec<f64>), String> {
    let psd = welch(x, fs, covering_segment(x.len(), segments))?;
    let c = cumulative(&psd);
    Ok((psd.freq, c))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sine of amplitude a at f0 plus uniform white noise, deterministic.
    fn signal(n: usize, fs: f64, f0: f64, a: f64, noise: f64) -> Vec<f64> {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        (0..n)
            .map(|k| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let u = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5; // variance 1/12
                0.3 + a * (2.0 * std::f64::consts::PI * f0 * k as f64 / fs).sin() + noise * u
            })
            .collect()
    }

    fn variance(x: &[f64]) -> f64 {
        let m = x.iter().sum::<f64>() / x.len() as f64;
        x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64
    }

    #[test]
    fn cps_ends_at_the_variance_and_jumps_at_the_sine() {
        let (fs, f0, a, noise) = (1000.0, 20.0, 1e-3, 1e-3);
        let x = signal(8192, fs, f0, a, noise);
        let var = variance(&x);
        // a²/2 + noise²/12
        assert!(
            (var - (a * a / 2.0 + noise * noise / 12.0)).abs() / var < 0.05,
            "variance {var}"
        );
        for segments in [1, 3, 7] {
            let (f, c) = cps(&x, fs, segments).unwrap();
            let last = *c.last().unwrap();
            assert!(
                (last - var).abs() / var < 0.03,
                "{segments} segments: CPS ends at {last}, variance {var}"
            );
            // The biggest step of the CPS sits at f0 (within a bin or two).
            let (j, _) = c
                .windows(2)
                .enumerate()
                .map(|(j, w)| (j + 1, w[1] - w[0]))
                .fold((0, 0.0), |b, s| if s.1 > b.1 { s } else { b });
            let df = f[1] - f[0];
            assert!(
                (f[j] - f0).abs() <= 2.0 * df,
                "{segments} segments: jump at {} Hz, expected {f0} Hz",
                f[j]
            );
            // Below f0 the CPS holds only noise; past it, the sine's a²/2.
            let below = c[f.iter().position(|&v| v > f0 - 5.0).unwrap()];
            let above = c[f.iter().position(|&v| v > f0 + 5.0).unwrap()];
            assert!(
                below < 0.1 * var && above - below > 0.9 * a * a / 2.0,
                "below {below}, above {above}"
            );
            assert!(c.windows(2).all(|w| w[1] >= w[0]), "CPS must not decrease");
        }
    }

    #[test]
    fn white_noise_psd_is_flat_at_its_level() {
        let (fs, noise) = (1000.0, 1.0);
        let x = signal(1 << 15, fs, 0.0, 0.0, noise);
        let psd = welch(&x, fs, 512).unwrap();
        assert_eq!(psd.segments, 127);
        assert_eq!(psd.freq.len(), 257);
        // One-sided density of white noise: 2 σ² / fs.
        let level = 2.0 * noise * noise / 12.0 / fs;
        let inner = &psd.density[2..psd.density.len() - 1];
        let mean = inner.iter().sum::<f64>() / inner.len() as f64;
        assert!(
            (mean - level).abs() / level < 0.03,
            "mean density {mean}, expected {level}"
        );
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        assert!(welch(&[1.0; 10], 1000.0, 16).is_err());
        assert!(welch(&[1.0; 10], 0.0, 8).is_err());
        assert!(welch(&[1.0; 10], 1000.0, 2).is_err());
        assert!(welch(&[1.0, f64::NAN, 1.0, 1.0, 1.0], 1000.0, 4).is_err());
        assert!(cps(&[], 1000.0, 3).is_err());
        assert_eq!(covering_segment(4500, 3), 2250);
    }
}
