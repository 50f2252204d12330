//! `pd`: the PD baseline of eq. (24), u* = −κp·ē − κd·ē̇, on the shared
//! rigid observer. It reports the DSMC's s and S^rs for comparison.

use rrr_common::config::{Config, ConfigError};

use super::dsmc::DsmcLaw;
use crate::dsmc::{Dsmc, Pd};
use crate::law::{JointLaw, LawInput, LawOutput, Parameter};
use crate::observer::ObserverDesign;

#[derive(Clone, Debug, PartialEq)]
pub struct PdLaw {
    pub joints: [Pd; 3],
    /// `[controller.dsmc]`, for s and S^rs only.
    pub dsmc: [Dsmc; 3],
}

impl JointLaw for PdLaw {
    const NAME: &'static str = "pd";
    const SLIDING: bool = false;
    const SECTION: &'static str = "pd";

    fn new(cfg: &Config, _observer: &ObserverDesign) -> Result<Self, ConfigError> {
        let pd = &cfg.controller.pd;
        Ok(Self {
            joints: core::array::from_fn(|i| Pd {
                kappa_p: pd.kappa_p[i],
                kappa_d: pd.kappa_d[i],
            }),
            dsmc: DsmcLaw::joints(cfg),
        })
    }

    #[inline]
    fn step(&mut self, x: &LawInput) -> LawOutput {
        let mut out = LawOutput::from_observer(x);
        DsmcLaw::sliding(&self.dsmc, &mut out);
        for i in 0..3 {
            out.u_star[i] = self.joints[i].step(out.e_bar[i], out.ed_bar[i]);
        }
        out
    }

    fn predict(&mut self, _u_star: &[f64; 3]) {}

    fn coast(&mut self, _last_u_star: &[f64; 3]) {}

    fn reset(&mut self) {}

    fn parameters(&self) -> Vec<Parameter> {
        vec![
            Parameter::new("kappa_p", "1/s^2", self.joints.map(|p| p.kappa_p)),
            Parameter::new("kappa_d", "1/s", self.joints.map(|p| p.kappa_d)),
        ]
    }
}
