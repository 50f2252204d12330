//! `dsmc`: the paper's discrete-time sliding mode control, eq. (15)–(19),
//! on the shared rigid observer (eq. 12–13).

use rrr_common::config::{Config, ConfigError};

use crate::dsmc::Dsmc;
use crate::law::{JointLaw, LawInput, LawOutput, Parameter};
use crate::observer::ObserverDesign;

#[derive(Clone, Debug, PartialEq)]
pub struct DsmcLaw {
    pub joints: [Dsmc; 3],
}

impl DsmcLaw {
    /// The three joints' DSMC of `[controller.dsmc]`.
    pub fn joints(cfg: &Config) -> [Dsmc; 3] {
        let d = &cfg.controller.dsmc;
        core::array::from_fn(|i| Dsmc {
            lambda_p: d.lambda_p[i],
            lambda_d: d.lambda_d[i],
            sigma: d.sigma[i],
            rho: d.rho[i],
            ts: cfg.timing.ts,
        })
    }

    /// s (eq. 15) and the S^rs half-width (eq. 19a) into `out`; u* of
    /// eq. (17) back.
    #[inline]
    pub fn sliding(joints: &[Dsmc; 3], out: &mut LawOutput) -> [f64; 3] {
        let mut u = [0.0; 3];
        for i in 0..3 {
            let o = joints[i].step(out.e_bar[i], out.ed_bar[i]);
            u[i] = o.u_star;
            out.s[i] = o.s;
            out.s_bound[i] = joints[i].s_bound();
        }
        u
    }
}

impl JointLaw for DsmcLaw {
    const NAME: &'static str = "dsmc";
    const SLIDING: bool = true;
    const SECTION: &'static str = "dsmc";

    /// `[controller.dsmc]` is checked with the config (eq. 18, 23, condition vi).
    fn new(cfg: &Config, _observer: &ObserverDesign) -> Result<Self, ConfigError> {
        Ok(Self {
            joints: Self::joints(cfg),
        })
    }

    #[inline]
    fn step(&mut self, x: &LawInput) -> LawOutput {
        let mut out = LawOutput::from_observer(x);
        out.u_star = Self::sliding(&self.joints, &mut out);
        out
    }

    fn predict(&mut self, _u_star: &[f64; 3]) {}

    fn coast(&mut self, _last_u_star: &[f64; 3]) {}

    fn reset(&mut self) {}

    fn parameters(&self) -> Vec<Parameter> {
        let j = &self.joints;
        vec![
            Parameter::new("lambda_p", "1/s", j.map(|d| d.lambda_p)),
            Parameter::new("lambda_d", "-", j.map(|d| d.lambda_d)),
            Parameter::new("beta", "rad/s", j.map(|d| d.beta())),
            Parameter::new("sigma", "rad/s^2", j.map(|d| d.sigma)),
            Parameter::new("rho", "1/s", j.map(|d| d.rho)),
            Parameter::new("s_bound", "rad/s", j.map(|d| d.s_bound())),
        ]
    }
}
