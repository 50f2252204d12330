//! The knob of each law whose stability limit the comparison finds: one
//! match arm per law name. A law the registry lacks has no knob (the
//! caller notes it and skips it).

use rrr_common::Config;
use rrr_controller::calibrate::sigma_from_mu;
use rrr_controller::laws;

use super::types::{KnobPoint, Limit, Prediction};
use crate::loop_analysis::Frf;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Knob {
    /// β = λp/λd of the DSMC, λd = 1 (eq. 15; on the surface ė = −β e).
    DsmcBeta,
    /// The rigid pole of dsmc-flex's sliding dynamics, the same β.
    FlexBeta,
    /// pid-notch's crossover, designed by `loop_shape::design` on the FRF.
    Crossover,
}

/// The knob of `law`, if the law is registered and has one.
pub fn knob(law: &str) -> Option<Knob> {
    laws::entry(law)?;
    match law {
        "dsmc" => Some(Knob::DsmcBeta),
        "dsmc-flex" => Some(Knob::FlexBeta),
        "pid-notch" => Some(Knob::Crossover),
        _ => None,
    }
}

impl Knob {
    pub fn name(self) -> &'static str {
        match self {
            Knob::DsmcBeta | Knob::FlexBeta => "beta",
            Knob::Crossover => "crossover",
        }
    }

    pub fn unit(self) -> &'static str {
        match self {
            Knob::DsmcBeta | Knob::FlexBeta => "rad/s",
            Knob::Crossover => "Hz",
        }
    }

    /// The values run first (a log grid), and the bisections after them.
    pub fn grid(self, quick: bool) -> (&'static [f64], usize) {
        match (self, quick) {
            (Knob::Crossover, true) => (&[4.0, 16.0], 0),
            (Knob::Crossover, false) => (&[2.0, 4.0, 8.0, 16.0, 32.0, 64.0], 3),
            (_, true) => (&[4.0, 16.0, 64.0], 1),
            (_, false) => (&[2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0], 3),
        }
    }

    /// The `--set` edits of value `v` on `cfg` (the supervisor only watches).
    pub fn sets(
        self,
        cfg: &Config,
        v: f64,
        frfs: Option<&[Frf; 3]>,
    ) -> Result<Vec<String>, String> {
        let b = [v; 3];
        let mut sets = match self {
            Knob::DsmcBeta => {
                // σ_i = factor·(0.5Ts·β + 1)·μ_i: condition (vi) for these λ.
                let d = &cfg.controller.dsmc;
                let c = &cfg.controller.calibration;
                let sigma = sigma_from_mu(&d.mu, &b, &[1.0; 3], cfg.timing.ts, c.sigma_factor);
                vec![
                    format!("controller.dsmc.lambda_p={b:?}"),
                    "controller.dsmc.lambda_d=[1.0, 1.0, 1.0]".into(),
                    format!("controller.dsmc.sigma={sigma:?}"),
                ]
            }
            Knob::FlexBeta => vec![format!("controller.dsmc_flex.beta={b:?}")],
            Knob::Crossover => {
                let [a, b, c] = frfs.ok_or("pid-notch's crossover needs --frf")?;
                let mu = cfg.controller.dsmc.mu;
                crate::loop_shape::design([a, b, c], cfg.timing.ts, v, mu)?.sets()
            }
        };
        sets.push("safety.supervisor_policy=false".into());
        Ok(sets)
    }

    /// The values predicted on the FRF: a finer log grid over the run grid's span.
    pub fn prediction_grid(self, quick: bool) -> Vec<f64> {
        let (g, _) = self.grid(quick);
        let (lo, hi) = (g[0] / 2.0, g[g.len() - 1] * 2.0);
        let n = (16.0 * (hi / lo).log10()).ceil() as usize;
        (0..=n)
            .map(|i| lo * (hi / lo).powf(i as f64 / n as f64))
            .collect()
    }
}

/// The next value of the bisection: the geometric mean of the last stable
/// value and the first unstable one, unless already run.
pub fn bisect(points: &[KnobPoint]) -> Option<f64> {
    let (a, b) = bounds(points);
    let next = (a? * b?).sqrt();
    let near = |p: &KnobPoint| (p.value / next - 1.0).abs() < 1e-3;
    (!points.iter().any(near)).then_some(next)
}

/// (the top of the first run of stable points, the first unstable value
/// above it), of points in ascending order. Points below the first stable
/// one do not end the run: the limit is where raising the knob breaks the
/// loop, not where a low value leaves the error bound (a 2 Hz crossover is
/// sluggish, not unstable).
pub fn bounds(points: &[KnobPoint]) -> (Option<f64>, Option<f64>) {
    let mut above = points.iter().skip_while(|p| !p.stable);
    let stable = above.by_ref().take_while(|p| p.stable).last();
    let unstable = stable.and_then(|s| points.iter().find(|p| !p.stable && p.value > s.value));
    (stable.map(|p| p.value), unstable.map(|p| p.value))
}

/// The limit of `knob` from its measured points and the predictions on the grid.
pub fn limit(knob: Knob, mut points: Vec<KnobPoint>, grid: &[(f64, Prediction)]) -> Limit {
    points.sort_by(|a, b| a.value.total_cmp(&b.value));
    let (stable_max, unstable_min) = bounds(&points);
    let predicted_at_limit = stable_max.and_then(|v| {
        points
            .iter()
            .find(|p| p.value == v)
            .and_then(|p| p.predicted)
    });
    Limit {
        knob: knob.name().into(),
        unit: knob.unit().into(),
        points,
        stable_max,
        unstable_min,
        predicted_unstable_min: grid.iter().find(|(_, p)| p.unstable()).map(|(v, _)| *v),
        predicted_at_limit,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(value: f64, stable: bool) -> KnobPoint {
        KnobPoint {
            value,
            stable,
            why: None,
            max_e: 0.0,
            predicted: None,
        }
    }

    #[test]
    fn the_bisection_halves_the_log_interval_once_per_value() {
        let pts = [pt(4.0, true), pt(16.0, false), pt(64.0, false)];
        assert_eq!(bounds(&pts), (Some(4.0), Some(16.0)));
        assert_eq!(bisect(&pts), Some(8.0));
        let pts = [pt(4.0, true), pt(8.0, true), pt(16.0, false)];
        assert!((bisect(&pts).unwrap() - 128f64.sqrt()).abs() < 1e-12);
        assert_eq!(bisect(&[pt(4.0, true)]), None);
        let pts = [
            pt(2.0, false),
            pt(4.0, true),
            pt(8.0, true),
            pt(16.0, false),
        ];
        assert_eq!(bounds(&pts), (Some(8.0), Some(16.0)));
        assert_eq!(bounds(&[pt(2.0, false)]), (None, None));
        assert_eq!(knob("dsmc"), Some(Knob::DsmcBeta));
        assert_eq!(knob("pd"), None);
    }
}
