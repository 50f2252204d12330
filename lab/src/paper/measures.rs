//! The measures of one run behind REPORT.md: errors, S^rs, the
//! oscillation (Figs. 5, 6) and chattering measures (paper.json holds them).

use serde::{Deserialize, Serialize};

use super::{frf_estimate, Run};

/// High-pass corner and search band of the dominant-frequency measure \[Hz\].
pub(crate) const HP_CORNER: f64 = 10.0;
pub(crate) const OSC_BAND: (f64, f64) = (10.0, 250.0);
/// Band where a switching (chattering) torque would live: the upper half
/// of the Nyquist band \[Hz\].
pub(crate) const CHATTER_BAND: (f64, f64) = (250.0, 500.0);
/// A relay chattering at fs/2 reverses Δτ at every sample; white noise at 2/3.
pub(crate) const RELAY_REVERSALS: f64 = 0.9;

/// Per-joint measures of one run (in paper.json too).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Measures {
    /// max|e|, max|ē|, max|y(k) − q̄(k−p)| \[rad\].
    pub max_e: [f64; 3],
    pub max_e_bar: [f64; 3],
    pub reconstruction: [f64; 3],
    /// Samples outside S^rs, samples with s, max |s|/s_bound.
    pub outside: [usize; 3],
    pub s_samples: [usize; 3],
    pub max_s_ratio: [f64; 3],
    /// Dominant high-passed frequency \[Hz\], rms, share of power at the peak.
    pub osc_e: [(f64, f64, f64); 3],
    pub osc_tau: [(f64, f64, f64); 3],
    /// Δτ sign reversals per sample; torque rms in 250–500 Hz; peak |τ| \[Nm\].
    pub reversals: [f64; 3],
    pub hf_tau_rms: [f64; 3],
    pub peak_tau: [f64; 3],
    pub deadline_misses: u64,
    pub samples: usize,
    pub label: String,
    pub mode: String,
}

pub(crate) fn finite_max_abs(x: impl Iterator<Item = f64>) -> f64 {
    x.filter(|v| v.is_finite()).fold(0.0, |m, v| m.max(v.abs()))
}

/// Joint `i`'s true tracking error e = q − q_r (eq. 6) and the observer's ē
/// (eq. 13), per sample.
pub(crate) fn errors(run: &Run, i: usize) -> Result<(Vec<f64>, &[f64]), String> {
    let (q, qr) = (run.traj.joint("q", i)?, run.traj.joint("q_r", i)?);
    let e = q.iter().zip(qr).map(|(a, b)| a - b).collect();
    Ok((e, run.traj.joint("e_bar", i)?))
}

pub(crate) fn measure(run: &Run) -> Result<Measures, String> {
    let tr = &run.traj;
    let fs = 1.0 / run.cfg.timing.ts;
    let mut m = Measures {
        samples: tr.rows(),
        label: run.label(),
        ..Default::default()
    };
    m.mode = run
        .report
        .as_ref()
        .map_or(run.cfg.timing.mode, |r| r.run.mode)
        .name()
        .to_string();
    m.deadline_misses = run.report.as_ref().map_or(0, |r| r.timing.deadline_misses);
    for i in 0..3 {
        let (e, eb) = errors(run, i)?;
        m.max_e[i] = finite_max_abs(e.iter().copied());
        m.max_e_bar[i] = finite_max_abs(eb.iter().copied());
        m.reconstruction[i] = run
            .report
            .as_ref()
            .map_or(f64::NAN, |r| r.observer.max_abs_reconstruction_error_rad[i]);
        let (s, sb) = (tr.joint("s", i)?, tr.joint("s_bound", i)?);
        for (s, b) in s.iter().zip(sb) {
            if s.is_finite() && b.is_finite() && *b > 0.0 {
                m.s_samples[i] += 1;
                m.outside[i] += usize::from(s.abs() >= *b);
                m.max_s_ratio[i] = m.max_s_ratio[i].max(s.abs() / b);
            }
        }
        let tau = tr.joint("tau_cmd", i)?;
        let tau: Vec<f64> = tau.iter().copied().filter(|v| v.is_finite()).collect();
        m.peak_tau[i] = finite_max_abs(tau.iter().copied());
        m.osc_e[i] = frf_estimate::dominant_frequency(&e, fs, HP_CORNER, OSC_BAND.0, OSC_BAND.1)?;
        m.osc_tau[i] =
            frf_estimate::dominant_frequency(&tau, fs, HP_CORNER, OSC_BAND.0, OSC_BAND.1)?;
        m.reversals[i] = frf_estimate::reversal_rate(&tau);
        m.hf_tau_rms[i] = frf_estimate::band_rms(&tau, fs, CHATTER_BAND.0, CHATTER_BAND.1)?;
    }
    Ok(m)
}
