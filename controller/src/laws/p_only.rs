//! `p-only`: u* = −κ·ē, on the shared rigid observer.
use rrr_common::config::{Config, ConfigError};
use serde::Deserialize;

use crate::law::{JointLaw, LawInput, LawOutput, Parameter};
use crate::observer::ObserverDesign;

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct POnly {
    /// κ \[1/s²\]
    kappa: [f64; 3],
}

impl JointLaw for POnly {
    const NAME: &'static str = "p-only";
    const SLIDING: bool = false;
    const SECTION: &'static str = "p_only"; // [controller.p_only]

    fn new(cfg: &Config, _observer: &ObserverDesign) -> Result<Self, ConfigError> {
        let law: Self = super::section(cfg, Self::SECTION)?;
        match law.kappa.iter().position(|k| k.is_nan() || *k <= 0.0) {
            Some(i) => Err(ConfigError::new(
                format!("controller.p_only.kappa[{i}]"),
                "must be > 0",
            )),
            None => Ok(law),
        }
    }

    fn step(&mut self, x: &LawInput) -> LawOutput {
        let mut out = LawOutput::from_observer(x);
        for i in 0..3 {
            out.u_star[i] = -self.kappa[i] * out.e_bar[i];
        }
        out
    }

    fn predict(&mut self, _u_star: &[f64; 3]) {}
    fn coast(&mut self, _last_u_star: &[f64; 3]) {}
    fn reset(&mut self) {}

    fn parameters(&self) -> Vec<Parameter> {
        vec![Parameter::new("kappa", "1/s^2", self.kappa)]
    }
}
