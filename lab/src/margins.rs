//! Stability margins of a loop gain L(e^{jωTs}) known on a frequency grid:
//! measured (an identified FRF times the controller's response) or
//! modelled. The grid must be fine enough for linear interpolation between
//! its lines.

use serde::{Deserialize, Serialize};

use crate::paper::frf_estimate::{wrap_deg, C64};

/// The classical margins of one loop, the peak of its sensitivity
/// S = 1/(1 + L), and its stability by the Nyquist criterion.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Margins {
    /// The lowest frequency where |L| falls through 1 \[Hz\].
    pub crossover_hz: Option<f64>,
    /// The smallest 180° − |∠L| over every crossing of |L| = 1 \[deg\]:
    /// the distance to −180° (a margin only when `unstable_poles` is 0).
    pub phase_margin_deg: Option<f64>,
    /// The gain increase that destabilizes: the smallest −20·log10|L| over
    /// the crossings of the negative real axis inside the unit circle
    /// \[dB, > 0\], and where it is \[Hz\].
    pub gain_margin_db: Option<f64>,
    pub gain_margin_hz: Option<f64>,
    /// The gain decrease that destabilizes a conditionally stable loop:
    /// the largest −20·log10|L| over the crossings outside it \[dB, < 0\].
    pub gain_reduction_margin_db: Option<f64>,
    /// ‖S‖∞ over the grid \[dB\], and where it is \[Hz\].
    pub s_peak_db: f64,
    pub s_peak_hz: f64,
    /// Closed-loop poles outside the unit circle, by the argument principle
    /// on 1 + L (`nyquist_unstable_poles`); none when the grid cannot tell.
    pub unstable_poles: Option<u32>,
}

impl Margins {
    /// Known unstable: the Nyquist count found closed-loop poles outside.
    pub fn unstable(&self) -> bool {
        self.unstable_poles.is_some_and(|z| z > 0)
    }
}

fn db(x: f64) -> f64 {
    20.0 * x.log10()
}

/// Where `g` changes sign between lines a and b, by linear interpolation:
/// the fraction of the way from a to b.
fn crossing(ga: f64, gb: f64) -> Option<f64> {
    ((ga > 0.0) != (gb > 0.0)).then(|| ga / (ga - gb))
}

/// Lines of `frf` below its first, an octave apart down to 2⁻¹⁰ of it, on
/// the rigid body its first line shows: P(f) = P(f₀)·(f₀/f)². The Nyquist
/// count starts from the loop's low-frequency asymptote, which the
/// identified lines (from 1 Hz) do not reach.
pub fn with_rigid_extension(frf: &[(f64, C64)]) -> Vec<(f64, C64)> {
    let Some(&(f0, p0)) = frf.first() else {
        return Vec::new();
    };
    (1..=10)
        .rev()
        .map(|j| {
            let f = f0 / f64::powi(2.0, j);
            (f, p0 * (f0 / f).powi(2))
        })
        .chain(frf.iter().copied())
        .collect()
}

/// Closed-loop poles outside the unit circle of a loop known on lines from
/// its low-frequency asymptote to where |L| < 1 for good (|L| < 1 is
/// assumed beyond the last line, up to Nyquist), by the argument principle
/// on the unit circle indented outside the n poles at z = 1 (n, the loop's
/// type, from the slope of |L| over the first two lines). There ∠(1+L)
/// starts at −n·90° and, for a stable loop, unwraps to 0°: each −360°
/// beyond is a pair of poles outside (Nyquist's criterion, as in Åström &
/// Murray, Feedback Systems, §10.2, for a loop with no unstable open-loop
/// pole). None when the first two lines give no whole type or the last
/// line has |L| ≥ 1.
pub fn nyquist_unstable_poles(l: &[(f64, C64)]) -> Option<u32> {
    let [(fa, a), (fb, b), ..] = l else {
        return None;
    };
    let slope = (a.norm() / b.norm()).ln() / (fb / fa).ln();
    let n = slope.round();
    if !(n >= 1.0 && (slope - n).abs() < 0.2) || l.last()?.1.norm() >= 1.0 {
        return None;
    }
    let one = C64::new(1.0, 0.0);
    let first = (one + a).arg().to_degrees();
    let start = first + 360.0 * ((-90.0 * n - first) / 360.0).round();
    let mut acc = start;
    let mut prev = first;
    for &(_, x) in &l[1..] {
        let ph = (one + x).arg().to_degrees();
        acc += wrap_deg(ph - prev, -180.0);
        prev = ph;
    }
    let turns = (acc / 360.0).round();
    Some((-2.0 * turns).max(0.0) as u32)
}

/// The margins of `l`, lines (f \[Hz\], L) in increasing f, from the
/// loop's low-frequency asymptote on (`with_rigid_extension`) for the
/// Nyquist count.
pub fn margins(l: &[(f64, C64)]) -> Margins {
    let mut m = Margins {
        crossover_hz: None,
        phase_margin_deg: None,
        gain_margin_db: None,
        gain_margin_hz: None,
        gain_reduction_margin_db: None,
        s_peak_db: f64::NEG_INFINITY,
        s_peak_hz: f64::NAN,
        unstable_poles: nyquist_unstable_poles(l),
    };
    for &(f, x) in l {
        let s = db(1.0 / (C64::new(1.0, 0.0) + x).norm());
        if s > m.s_peak_db {
            (m.s_peak_db, m.s_peak_hz) = (s, f);
        }
    }
    for w in l.windows(2) {
        let ((fa, a), (fb, b)) = (w[0], w[1]);
        let lerp = |t: f64| (fa + t * (fb - fa), a + (b - a) * t);
        let (ga, gb) = (a.norm().ln(), b.norm().ln());
        if let Some(t) = crossing(ga, gb) {
            let (f, x) = lerp(t);
            if ga > 0.0 && m.crossover_hz.is_none() {
                m.crossover_hz = Some(f);
            }
            let pm = 180.0 - x.arg().to_degrees().abs();
            m.phase_margin_deg = Some(m.phase_margin_deg.map_or(pm, |p: f64| p.min(pm)));
        }
        if let Some(t) = crossing(a.im, b.im) {
            let (f, x) = lerp(t);
            if x.re < 0.0 {
                let gm = -db(x.norm());
                if gm > 0.0 && m.gain_margin_db.is_none_or(|g| gm < g) {
                    (m.gain_margin_db, m.gain_margin_hz) = (Some(gm), Some(f));
                }
                if gm <= 0.0 && m.gain_reduction_margin_db.is_none_or(|g| gm > g) {
                    m.gain_reduction_margin_db = Some(gm);
                }
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// An integrator with a dead time, L(jω) = ωc/(jω)·e^{−jωτ}: |L| = 1 at
    /// ωc, PM = 90° − ωcτ, and ∠L = −180° at ωτ = π/2, where |L| = ωc/ω.
    #[test]
    fn an_integrator_with_dead_time_has_its_textbook_margins() {
        let (wc, tau) = (2.0 * PI * 8.0, 0.012);
        let l: Vec<(f64, C64)> = (1..=20_000)
            .map(|i| {
                let f = 0.01 * i as f64;
                let w = 2.0 * PI * f;
                (f, C64::new(0.0, -wc / w) * C64::from_polar(1.0, -w * tau))
            })
            .collect();
        let m = margins(&l);
        assert!((m.crossover_hz.unwrap() - 8.0).abs() < 1e-3, "{m:?}");
        let pm = 90.0 - (wc * tau).to_degrees();
        assert!(
            (m.phase_margin_deg.unwrap() - pm).abs() < 0.05,
            "{m:?} vs {pm}"
        );
        let w180 = PI / (2.0 * tau);
        let gm = db(w180 / wc);
        assert!(
            (m.gain_margin_db.unwrap() - gm).abs() < 0.01,
            "{m:?} vs {gm}"
        );
        assert!((m.gain_margin_hz.unwrap() - w180 / (2.0 * PI)).abs() < 0.01);
        // ‖S‖∞ ≥ 1/(distance of L to −1) ≥ the margins' bound.
        assert!(m.s_peak_db > 0.0 && m.s_peak_db.is_finite());
    }

    /// The same loop with the crossover past ωc·τ = π/2 encircles −1.
    #[test]
    fn the_nyquist_count_tells_the_stable_integrator_from_the_unstable() {
        let l = |wc: f64| -> Vec<(f64, C64)> {
            (1..=20_000)
                .map(|i| {
                    let f = 0.01 * i as f64;
                    let w = 2.0 * PI * f;
                    (f, C64::new(0.0, -wc / w) * C64::from_polar(1.0, -w * 0.012))
                })
                .collect()
        };
        assert_eq!(margins(&l(2.0 * PI * 8.0)).unstable_poles, Some(0));
        let m = margins(&l(2.0 * PI * 30.0));
        assert_eq!(m.unstable_poles, Some(2), "{m:?}");
        assert!(m.unstable());
    }

    /// L(s) = K(s + 1)²/s³·e^{−sτ}: ∠L rises from −270° through −180° where
    /// |L| ≫ 1 (a gain decrease destabilizes it) and crosses |L| = 1 near
    /// K rad/s. Stable at K = 10 with a negative reduction margin and a
    /// positive gain margin (the worst crossing alone calls it unstable);
    /// unstable at K = 0.5, where the crossover falls below the zeros.
    #[test]
    fn a_conditionally_stable_loop_is_stable_with_both_gain_margins() {
        let l = |k: f64| -> Vec<(f64, C64)> {
            let lines = (0..=6000).map(|i| 1e-3 * f64::powf(10.0, i as f64 / 1000.0));
            lines
                .map(|f| {
                    let s = C64::new(0.0, 2.0 * PI * f);
                    let one = C64::new(1.0, 0.0);
                    (
                        f,
                        (s + one) * (s + one) / (s * s * s) * k * (-s * 0.01).exp(),
                    )
                })
                .collect()
        };
        let m = margins(&l(10.0));
        assert_eq!(m.unstable_poles, Some(0), "{m:?}");
        assert!(m.gain_reduction_margin_db.unwrap() < -10.0, "{m:?}");
        assert!(m.gain_margin_db.unwrap() > 6.0, "{m:?}");
        assert!(m.phase_margin_deg.unwrap() > 30.0, "{m:?}");
        assert_eq!(margins(&l(0.5)).unstable_poles, Some(2));
    }

    #[test]
    fn the_rigid_extension_continues_the_double_integrator_down() {
        let frf = [(1.0, C64::new(-2.0, -0.1)), (2.0, C64::new(-0.5, 0.0))];
        let x = with_rigid_extension(&frf);
        assert_eq!(x.len(), 12);
        assert!((x[0].0 - 1.0 / 1024.0).abs() < 1e-15);
        assert!((x[9].1 - frf[0].1 * 4.0).norm() < 1e-12);
        assert_eq!(&x[10..], &frf);
    }

    #[test]
    fn a_loop_that_never_reaches_one_has_no_crossover() {
        let l: Vec<(f64, C64)> = (1..100).map(|i| (i as f64, C64::new(0.1, 0.0))).collect();
        let m = margins(&l);
        assert_eq!(
            (m.crossover_hz, m.phase_margin_deg, m.gain_margin_db),
            (None, None, None)
        );
        assert!((m.s_peak_db - db(1.0 / 1.1)).abs() < 1e-12);
    }
}
