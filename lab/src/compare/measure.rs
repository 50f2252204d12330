//! The per-joint measures of one run directory (trajectory.csv, report.json).

use super::types::JointMeasures;
use crate::paper::measures::errors;
use crate::paper::Run;
use crate::welch;

/// The band where the base twist and the DSMC's oscillation live \[Hz\].
pub const BAND_HZ: (f64, f64) = (15.0, 35.0);

/// Welch segments over a record: Δf = fs·(segments + 1)/(2·len).
const SEGMENTS: usize = 8;

/// max|x| and rms of the finite samples of `x`; NaN for none.
fn max_rms(x: &[f64]) -> (f64, f64) {
    let v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let max = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let ms = v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64;
    (max, ms.sqrt())
}

/// ∫ PSD(f) df over `BAND_HZ` (Welch, lab/src/welch.rs).
fn band_energy(x: &[f64], fs: f64) -> Result<f64, String> {
    let v: Vec<f64> = x
        .iter()
        .map(|v| if v.is_finite() { *v } else { 0.0 })
        .collect();
    let psd = welch::welch(&v, fs, welch::covering_segment(v.len(), SEGMENTS))?;
    Ok(psd
        .freq
        .iter()
        .zip(&psd.density)
        .filter(|(f, _)| (BAND_HZ.0..=BAND_HZ.1).contains(*f))
        .map(|(_, p)| p * psd.df)
        .sum())
}

/// The measures of `run`, the motion ending at `move_end` \[s\].
pub(crate) fn measure(
    run: &Run,
    move_end: f64,
    sliding: bool,
) -> Result<[JointMeasures; 3], String> {
    let t = run.traj.col("t")?;
    let fs = match t {
        [a, b, ..] if b > a => 1.0 / (b - a),
        _ => return Err(format!("{}: no sample period in t", run.dir.display())),
    };
    let t0 = run.cfg.reference.dwell_before;
    let mut out = [JointMeasures::default(); 3];
    for (i, m) in out.iter_mut().enumerate() {
        let (e, _) = errors(run, i)?;
        let pick = |keep: &dyn Fn(f64) -> bool| -> Vec<f64> {
            t.iter()
                .zip(&e)
                .filter(|(t, _)| keep(**t))
                .map(|(_, e)| *e)
                .collect()
        };
        (m.max_e_motion, m.rms_e_motion) = max_rms(&pick(&|t| t >= t0 && t < move_end));
        (m.max_e_rest, m.rms_e_rest) = max_rms(&pick(&|t| t >= move_end));
        let tau = run.traj.joint("tau_cmd", i)?;
        m.e_band_energy = band_energy(&e, fs)?;
        m.tau_band_energy = band_energy(tau, fs)?;
        m.tau_rms = max_rms(tau).1;
        m.tau_variation = tau
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .filter(|d| d.is_finite())
            .sum();
        m.inside_srs = match (sliding, &run.report) {
            (true, Some(r)) => Some(r.sliding.joints[i].inside_fraction),
            _ => None,
        };
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sine_in_the_band_has_its_variance_there_and_one_outside_none() {
        let fs = 1000.0;
        let sine = |f: f64| -> Vec<f64> {
            (0..8000)
                .map(|k| (2.0 * std::f64::consts::PI * f * k as f64 / fs).sin())
                .collect()
        };
        let inside = band_energy(&sine(25.0), fs).unwrap();
        assert!((inside - 0.5).abs() < 0.02, "{inside}");
        assert!(band_energy(&sine(100.0), fs).unwrap() < 1e-3);
        assert_eq!(max_rms(&[3.0, -4.0, f64::NAN]).0, 4.0);
    }
}
