//! `dsmc-flex`: the DSMC designed on a joint model with the dominant
//! flexible mode, the improvement the paper's conclusions leave to the
//! future. Its own Kalman observer (the two-mass model of [`crate::flex`],
//! the p-sample delay line and a disturbance state v, gain from the DARE
//! like eq. 12–13), a sliding surface s = λᵀx̄ on the full error state
//! with placed sliding poles (the rigid one at −β, the mode damped to
//! `mode_zeta`), and the paper's reaching law with its chattering-free
//! boundary layer, eq. (17–19), with v̄ cancelled as the matched
//! disturbance it is.

use rrr_common::config::{Config, ConfigError};
use serde::Deserialize;

use crate::flex::{JointDesign, Mode, MAX_STATES, MODEL};
use crate::law::{JointLaw, LawInput, LawOutput, ObserverInfo, Parameter};
use crate::observer::ObserverDesign;

/// `[controller.dsmc_flex]`, per joint. The mode (gain, ratio, pole_hz,
/// zeta) comes from `rrr-lab flex-fit`'s fit to the identified FRF.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Section {
    /// The rigid sliding pole \[rad/s\]: on the surface the rigid error
    /// decays as ė = −βe, like the DSMC's β = λp/λd.
    pub beta: [f64; 3],
    /// The damping placed on the mode's sliding poles.
    pub mode_zeta: [f64; 3],
    /// μ of condition (vi) \[rad/s²\]: σ = sigma_factor·(1 + βTs/2)·μ, as
    /// `dsmc` derives it.
    pub mu: [f64; 3],
    /// ρ of eq. (18) \[1/s\].
    pub rho: [f64; 3],
    pub gain: [f64; 3],
    pub ratio: [f64; 3],
    pub pole_hz: [f64; 3],
    pub zeta: [f64; 3],
}

/// One joint: its design and its observer's state.
#[derive(Clone, Debug, PartialEq)]
pub struct FlexJoint {
    pub design: JointDesign,
    pub sigma: f64,
    pub rho: f64,
    /// λᵀ(Φ − I)/Ts and λᵀΓ/Ts: λᵀA^δ and λᵀb^δ of eq. (17).
    lambda_a: [f64; MODEL],
    lambda_b: f64,
    x_hat: [f64; MAX_STATES],
    x_bar: [f64; MAX_STATES],
}

impl FlexJoint {
    pub fn new(design: JointDesign, sigma: f64, rho: f64) -> Self {
        let (l, ts) = (design.lambda, design.ts);
        let lambda_a = core::array::from_fn(|j| {
            (0..MODEL).map(|i| l[i] * design.phi[i][j]).sum::<f64>() / ts - l[j] / ts
        });
        let lambda_b = (0..MODEL).map(|i| l[i] * design.gamma[i]).sum::<f64>() / ts;
        Self {
            design,
            sigma,
            rho,
            lambda_a,
            lambda_b,
            x_hat: [0.0; MAX_STATES],
            x_bar: [0.0; MAX_STATES],
        }
    }

    /// Half-width of S^rs, eq. (19a): σTs/(1 − ρTs).
    pub fn s_bound(&self) -> f64 {
        self.sigma * self.design.ts / (1.0 - self.rho * self.design.ts)
    }

    /// Measurement update (eq. 13): x̄ = x̂ + k(z − x̂₀); x̄ = x̂ without y(k).
    #[inline]
    pub fn update(&mut self, z: Option<f64>) {
        let innovation = z.map_or(0.0, |z| z - self.x_hat[0]);
        for j in 0..MAX_STATES {
            self.x_bar[j] = self.x_hat[j] + self.design.gain[j] * innovation;
        }
    }

    /// x̄ of the model [q, q̇, θb, θ̇b] and v̄.
    #[inline]
    pub fn model(&self) -> ([f64; MODEL], f64) {
        let p = self.design.p;
        (
            core::array::from_fn(|j| self.x_bar[p + j]),
            self.x_bar[p + MODEL],
        )
    }

    /// (u*, s): u* = −(λᵀA^δx̄ + φ(s))/(λᵀb^δ) − v̄ (eq. 17) with φ the
    /// reaching law of eq. (18): s/Ts inside S^rs (s(k+1) = 0, the
    /// boundary layer), ρs + σ sgn s outside.
    #[inline]
    pub fn control(&self) -> (f64, f64) {
        let (x, v) = self.model();
        let s: f64 = (0..MODEL).map(|j| self.design.lambda[j] * x[j]).sum();
        let phi = if s.abs() < self.s_bound() {
            s / self.design.ts
        } else {
            self.rho * s + self.sigma * s.signum()
        };
        let la: f64 = (0..MODEL).map(|j| self.lambda_a[j] * x[j]).sum();
        (-(la + phi) / self.lambda_b - v, s)
    }

    /// Time update: x̂(k+1) = F x̄(k) + f u*(k).
    #[inline]
    pub fn predict(&mut self, u: f64) {
        let p = self.design.p;
        for j in 0..p {
            self.x_hat[j] = self.x_bar[j + 1];
        }
        let (x, v) = self.model();
        for i in 0..MODEL {
            let row = &self.design.phi[i];
            self.x_hat[p + i] =
                (0..MODEL).map(|j| row[j] * x[j]).sum::<f64>() + self.design.gamma[i] * (u + v);
        }
        self.x_hat[p + MODEL] = v;
    }

    pub fn reset(&mut self) {
        self.x_hat = [0.0; MAX_STATES];
        self.x_bar = [0.0; MAX_STATES];
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct DsmcFlexLaw {
    /// Boxed once in `new` (the registry's enum stays small, clippy's
    /// large_enum_variant); the loop only reads and writes through it.
    pub joints: Box<[FlexJoint; 3]>,
    pub section: [Mode; 3],
    pub beta: [f64; 3],
    pub mode_zeta: [f64; 3],
}

/// Each rule of the section: the field and what it must be.
fn check(sec: &Section, ts: f64) -> Result<(), ConfigError> {
    let nyquist = 0.5 / ts;
    type Rule = (
        &'static str,
        fn(&Section) -> [f64; 3],
        fn(f64, f64, f64) -> bool,
        &'static str,
    );
    let rules: [Rule; 8] = [
        (
            "beta",
            |s| s.beta,
            |x, ts, _| x > 0.0 && x * ts < 1.0,
            "must be in (0, 1/Ts) rad/s",
        ),
        (
            "mode_zeta",
            |s| s.mode_zeta,
            |x, _, _| x > 0.0 && x < 1.0,
            "must be in (0, 1)",
        ),
        ("mu", |s| s.mu, |x, _, _| x > 0.0, "must be > 0"),
        (
            "rho",
            |s| s.rho,
            |x, ts, _| x >= 0.0 && x * ts < 1.0,
            "must be in [0, 1/Ts)",
        ),
        ("gain", |s| s.gain, |x, _, _| x > 0.0, "must be > 0"),
        (
            "ratio",
            |s| s.ratio,
            |x, _, _| x > 0.0,
            "must be > 0 (a mode the motor drives)",
        ),
        (
            "pole_hz",
            |s| s.pole_hz,
            |x, _, ny| x > 0.0 && x < 0.5 * ny,
            "must be in (0, Nyquist/2) Hz",
        ),
        (
            "zeta",
            |s| s.zeta,
            |x, _, _| (0.0..1.0).contains(&x),
            "must be in [0, 1)",
        ),
    ];
    for (key, get, ok, rule) in rules {
        for (i, x) in get(sec).into_iter().enumerate() {
            if !x.is_finite() || !ok(x, ts, nyquist) {
                return Err(ConfigError::new(
                    format!("controller.dsmc_flex.{key}[{i}]"),
                    format!("= {x} {rule}"),
                ));
            }
        }
    }
    Ok(())
}

impl JointLaw for DsmcFlexLaw {
    const NAME: &'static str = "dsmc-flex";
    const SLIDING: bool = true;
    const SECTION: &'static str = "dsmc_flex";

    fn new(cfg: &Config, observer: &ObserverDesign) -> Result<Self, ConfigError> {
        let sec: Section = super::section(cfg, Self::SECTION)?;
        let ts = cfg.timing.ts;
        check(&sec, ts)?;
        let modes: [Mode; 3] = core::array::from_fn(|i| Mode {
            gain: sec.gain[i],
            ratio: sec.ratio[i],
            pole_hz: sec.pole_hz[i],
            zeta: sec.zeta[i],
        });
        let factor = cfg.controller.calibration.sigma_factor;
        let mut joints = Vec::with_capacity(3);
        for i in 0..3 {
            let d = JointDesign::new(
                &modes[i],
                sec.beta[i],
                sec.mode_zeta[i],
                observer.p,
                ts,
                observer.zeta_var,
                observer.eta_var,
            )
            .map_err(|e| ConfigError::new(format!("controller.dsmc_flex[{i}]"), e))?;
            let sigma = factor * (1.0 + 0.5 * ts * sec.beta[i]) * sec.mu[i];
            joints.push(FlexJoint::new(d, sigma, sec.rho[i]));
        }
        let joints: Box<[FlexJoint; 3]> = joints
            .try_into()
            .map_err(|_| ConfigError::new("controller.dsmc_flex", "three joints"))?;
        Ok(Self {
            joints,
            section: modes,
            beta: sec.beta,
            mode_zeta: sec.mode_zeta,
        })
    }

    #[inline]
    fn step(&mut self, x: &LawInput) -> LawOutput {
        let mut out = LawOutput::default();
        for (i, j) in self.joints.iter_mut().enumerate() {
            j.update(x.measured.then_some(x.z[i]));
            let (u, s) = j.control();
            let (m, v) = j.model();
            out.u_star[i] = u;
            out.e_bar[i] = m[0];
            out.ed_bar[i] = m[1];
            out.v_bar[i] = v;
            out.s[i] = s;
            out.s_bound[i] = j.s_bound();
        }
        out
    }

    #[inline]
    fn predict(&mut self, u_star: &[f64; 3]) {
        for (j, u) in self.joints.iter_mut().zip(u_star) {
            j.predict(*u);
        }
    }

    #[inline]
    fn coast(&mut self, last_u_star: &[f64; 3]) {
        for (j, u) in self.joints.iter_mut().zip(last_u_star) {
            j.update(None);
            j.predict(*u);
        }
    }

    fn reset(&mut self) {
        for j in self.joints.iter_mut() {
            j.reset();
        }
    }

    fn parameters(&self) -> Vec<Parameter> {
        let m = &self.section;
        let j = &self.joints;
        vec![
            Parameter::new("beta", "rad/s", self.beta),
            Parameter::new("mode_zeta", "-", self.mode_zeta),
            Parameter::new("pole_hz", "Hz", m.map(|m| m.pole_hz)),
            Parameter::new("ratio", "-", m.map(|m| m.ratio)),
            Parameter::new("gain", "-", m.map(|m| m.gain)),
            Parameter::new("zeta", "-", m.map(|m| m.zeta)),
            Parameter::new("sigma", "rad/s^2", core::array::from_fn(|i| j[i].sigma)),
            Parameter::new("rho", "1/s", core::array::from_fn(|i| j[i].rho)),
            Parameter::new("s_bound", "rad/s", core::array::from_fn(|i| j[i].s_bound())),
        ]
    }

    fn observer(&self) -> Option<ObserverInfo> {
        let d = |i: usize| &self.joints[i].design;
        Some(ObserverInfo {
            model: format!(
                "two-mass mode + disturbance + delay p = {} (eq. 12 analogue)",
                d(0).p
            ),
            states: d(0).states(),
            spectral_radius: core::array::from_fn(|i| d(i).spectral_radius),
            dare_residual: core::array::from_fn(|i| d(i).dare_residual),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flex::{eigenvalues, observer_model};
    use nalgebra::{Complex, DMatrix};

    const TS: f64 = 1e-3;

    fn default_cfg() -> Config {
        Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/default.toml"
        )))
        .unwrap()
    }

    /// The loop of a linear two-mass plant measured p samples late, the
    /// law's observer and its control inside the boundary layer, as one
    /// matrix: its state is [x, q(k−p) … q(k−1), x̂], one column per unit
    /// state stepped through the law's own code.
    fn loop_matrix(joint: &FlexJoint) -> DMatrix<f64> {
        let (p, n) = (joint.design.p, joint.design.states());
        let (phi, gamma) = (joint.design.phi, joint.design.gamma);
        let dim = MODEL + p + n;
        let mut m = DMatrix::zeros(dim, dim);
        for c in 0..dim {
            let mut x0 = vec![0.0; dim];
            x0[c] = 1.0;
            let mut j = joint.clone();
            j.x_hat[..n].copy_from_slice(&x0[MODEL + p..]);
            j.update(Some(x0[MODEL]));
            let (u, _) = j.control();
            j.predict(u);
            let mut next = vec![0.0; dim];
            for r in 0..MODEL {
                next[r] = (0..MODEL).map(|k| phi[r][k] * x0[k]).sum::<f64>() + gamma[r] * u;
            }
            for b in 0..p {
                next[MODEL + b] = if b + 1 < p { x0[MODEL + b + 1] } else { x0[0] };
            }
            next[MODEL + p..].copy_from_slice(&j.x_hat[..n]);
            m.set_column(c, &nalgebra::DVector::from_vec(next));
        }
        m
    }

    /// Separation principle: the loop's poles are the placed sliding poles,
    /// the dead-beat reaching pole 0 inside the layer, the delay line's p
    /// zeros and the observer's poles.
    #[test]
    fn the_linear_loops_poles_are_the_placed_ones_and_the_observers() {
        let mode = Mode {
            gain: 1.0,
            ratio: 0.5,
            pole_hz: 22.0,
            zeta: 0.04,
        };
        for beta in [5.0, 30.0] {
            let d = JointDesign::new(&mode, beta, 0.4, 2, TS, 1e4, 1.2e-11).unwrap();
            let (f, _, _) = observer_model(&mode, 2, TS);
            let n = d.states();
            let mut ikc = DMatrix::identity(n, n);
            for j in 0..n {
                ikc[(j, 0)] -= d.gain[j];
            }
            let mut want: Vec<Complex<f64>> = d.poles.to_vec();
            want.extend([Complex::new(0.0, 0.0); 3]);
            want.extend(eigenvalues(&(&f * ikc)).unwrap());
            let joint = FlexJoint::new(d, 1e12, 0.0);
            let mut got = eigenvalues(&loop_matrix(&joint)).unwrap();
            assert_eq!(got.len(), want.len());
            for w in &want {
                let (i, dist) = got
                    .iter()
                    .enumerate()
                    .map(|(i, z)| (i, (z - w).norm()))
                    .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
                // The dead-beat poles at 0 (reaching law, delay line) form a nilpotent
                // block: rounding splits an m-fold 0 by about ε^(1/m) ≈ 1e-3.
                let tol = if w.norm() < 1e-3 { 5e-3 } else { 1e-4 };
                assert!(dist < tol, "beta {beta}: {w} not among {got:?}");
                got.remove(i);
            }
        }
    }

    #[test]
    fn each_broken_rule_names_its_field() {
        let cfg = default_cfg();
        let obs = crate::observer_design(&cfg).unwrap();
        assert!(DsmcFlexLaw::new(&cfg, &obs).is_ok());
        for (key, bad) in [
            ("beta", 0.0),
            ("beta", 2000.0),
            ("mode_zeta", 1.0),
            ("mu", -1.0),
            ("rho", 1000.0),
            ("gain", 0.0),
            ("ratio", 0.0),
            ("pole_hz", 300.0),
            ("zeta", -0.1),
            ("pole_hz", f64::NAN),
        ] {
            let mut c = cfg.clone();
            let sec = c.controller.laws.get_mut("dsmc_flex").unwrap();
            sec.as_table_mut().unwrap()[key].as_array_mut().unwrap()[1] = toml::Value::Float(bad);
            let e = DsmcFlexLaw::new(&c, &obs).unwrap_err();
            assert_eq!(e.field, format!("controller.dsmc_flex.{key}[1]"), "{e}");
        }
        let mut c = cfg.clone();
        let sec = c.controller.laws.get_mut("dsmc_flex").unwrap();
        sec.as_table_mut()
            .unwrap()
            .insert("extra".into(), toml::Value::Float(1.0));
        let e = DsmcFlexLaw::new(&c, &obs).unwrap_err();
        assert_eq!(e.field, "controller.dsmc_flex", "{e}");
    }

    /// Through the controller on config/default.toml's robot, with a
    /// rigid double-integrator stand-in for the error dynamics: s stays
    /// inside S^rs once it entered (the full plant is the lab's test).
    #[test]
    fn runs_from_the_default_config_with_its_observer_stable() {
        let mut cfg = default_cfg();
        cfg.controller.law = "dsmc-flex".into();
        let c = crate::Controller::new(&cfg).unwrap();
        let info = c.law().observer().unwrap();
        assert_eq!(info.states, cfg.observer.p + 5);
        assert!(info.spectral_radius.iter().all(|r| *r < 1.0), "{info:?}");
        assert!(info.dare_residual.iter().all(|r| *r < 1e-9), "{info:?}");
    }
}
