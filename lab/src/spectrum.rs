//! Spectra of recorded signals (pure math, no IO): Welch's power spectral
//! density and the cumulative power spectrum (CPS) of Fig. 5, right.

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

/// Welch's PSD: the mean (of the whole signal) removed, periodic Hann window
/// of `nperseg` samples, 50 % overlap, one-sided, density scaling
/// |X|² / (fs Σw²), doubled except at DC and Nyquist. Samples after the last
/// full segment are left out.
pub fn welch(x: &[f64], fs: f64, nperseg: usize) -> Result<Psd, String> {
    if !(fs.is_finite() && fs > 0.0) {
        return Err(format!("sampling frequency {fs} Hz is not positive"));
    }
    if nperseg < 4 {
        return Err(format!(
            "segment of {nperseg} samples is too short (needs 4)"
        ));
    }
    if x.len() < nperseg {
        return Err(format!(
            "{} samples are fewer than one segment of {nperseg}",
            x.len()
        ));
    }
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Err(format!("sample {i} is not finite ({})", x[i]));
    }
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let window: Vec<f64> = (0..nperseg)
        .map(|n| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * n as f64 / nperseg as f64).cos())
        .collect();
    let w2: f64 = window.iter().map(|w| w * w).sum();
    let fft = RealFftPlanner::<f64>::new().plan_fft_forward(nperseg);
    let mut input = fft.make_input_vec();
    let mut spectrum = fft.make_output_vec();
    let mut scratch = fft.make_scratch_vec();
    let bins = nperseg / 2 + 1;
    let mut acc = vec![0.0; bins];
    let step = nperseg / 2;
    let mut segments = 0;
    let mut start = 0;
    while start + nperseg <= x.len() {
        for (n, v) in input.iter_mut().enumerate() {
            *v = (x[start + n] - mean) * window[n];
        }
        fft.process_with_scratch(&mut input, &mut spectrum, &mut scratch)
            .map_err(|e| format!("FFT: {e}"))?;
        for (a, c) in acc.iter_mut().zip(&spectrum) {
            *a += c.norm_sqr();
        }
        segments += 1;
        start += step;
    }
    let scale = 1.0 / (fs * w2 * segments as f64);
    let density = acc
        .iter()
        .enumerate()
        .map(|(j, a)| {
            let one_sided = if j == 0 || (nperseg % 2 == 0 && j == bins - 1) {
                1.0
            } else {
                2.0
            };
            a * scale * one_sided
        })
        .collect();
    let df = fs / nperseg as f64;
    Ok(Psd {
        freq: (0..bins).map(|j| j as f64 * df).collect(),
        density,
        df,
        segments,
    })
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
