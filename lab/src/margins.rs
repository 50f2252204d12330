//! Stability margins of a loop gain L(e^{jωTs}) known on a frequency grid:
//! measured (an identified FRF times the controller's response) or
//! modelled. The grid must be fine enough for linear interpolation between
//! its lines.

use serde::{Deserialize, Serialize};

use crate::paper::frf_estimate::C64;

/// The classical margins of one loop, and the peak of its sensitivity
/// S = 1/(1 + L).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Margins {
    /// The lowest frequency where |L| falls through 1 \[Hz\].
    pub crossover_hz: Option<f64>,
    /// The smallest 180° − |∠L| over every crossing of |L| = 1 \[deg\].
    pub phase_margin_deg: Option<f64>,
    /// The smallest −20·log10|L| over every crossing of the negative real
    /// axis \[dB\], and where it is \[Hz\].
    pub gain_margin_db: Option<f64>,
    pub gain_margin_hz: Option<f64>,
    /// ‖S‖∞ over the grid \[dB\], and where it is \[Hz\].
    pub s_peak_db: f64,
    pub s_peak_hz: f64,
}

fn db(x: f64) -> f64 {
    20.0 * x.log10()
}

/// Where `g` changes sign between lines a and b, by linear interpolation:
/// the fraction of the way from a to b.
fn crossing(ga: f64, gb: f64) -> Option<f64> {
    ((ga > 0.0) != (gb > 0.0)).then(|| ga / (ga - gb))
}

/// The margins of `l`, lines (f \[Hz\], L) in increasing f.
pub fn margins(l: &[(f64, C64)]) -> Margins {
    let mut m = Margins {
        crossover_hz: None,
        phase_margin_deg: None,
        gain_margin_db: None,
        gain_margin_hz: None,
        s_peak_db: f64::NEG_INFINITY,
        s_peak_hz: f64::NAN,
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
                if m.gain_margin_db.is_none_or(|g| gm < g) {
                    (m.gain_margin_db, m.gain_margin_hz) = (Some(gm), Some(f));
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
