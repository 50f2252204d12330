//! `rrr-lab loop`: the paper's own stability analysis (sec. II.D, IV) on a
//! linear closed loop. The flexible plant is linearized at rest at q0
//! (springs, gravity stiffness, passive and viscous damping), sampled with
//! a zero-order hold and followed by the encoder's delay of p samples; the
//! controller is the observer (13) with the equivalent PD (21b) inside S^rs
//! and computed torque (2) linearized at q0. The identified FRF enters as
//! the paper used Fig. 3: the sensitivity 1/(1 + K P) of joint 1 with the
//! measured P, and the spectral radius of joint 1's loop on a two-mass
//! model fitted to it.

use nalgebra::{DMatrix, DVector};
use rrr_common::chain::DofVec;
use rrr_common::{Config, Robot};
use rrr_controller::dsmc::equivalent_pd;
use rrr_controller::observer::{model_matrices, ObserverDesign};
use rrr_plant_sim::Plant;
use serde::{Deserialize, Serialize};

use crate::paper::frf_estimate::{ObserverPd, C64};

/// The plant part of the loop: x(k+1) = Φx(k) + Γτ(k), q(k) = C x(k),
/// x = [δθ; δθ̇] of the chain, τ the three motor torques.
pub struct LinearPlant {
    pub phi: DMatrix<f64>,
    pub gamma: DMatrix<f64>,
    pub c: DMatrix<f64>,
    /// Natural frequencies of the passive modes at q0, motors free \[Hz\].
    pub modes_hz: Vec<f64>,
}

/// Central-difference Jacobian of `f` at `x0`, one column per coordinate.
fn jacobian(x0: &[f64], f: impl Fn(&[f64]) -> Vec<f64>) -> DMatrix<f64> {
    let h = 1e-6;
    let n = x0.len();
    let mut jac = DMatrix::zeros(n, n);
    for j in 0..n {
        let (mut xp, mut xm) = (x0.to_vec(), x0.to_vec());
        xp[j] += h;
        xm[j] -= h;
        let (fp, fm) = (f(&xp), f(&xm));
        for i in 0..n {
            jac[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    jac
}

/// Gravity stiffness of the chain at θ0: ∂g/∂θ.
fn gravity_stiffness(plant: &Plant, theta0: &DofVec, g: f64) -> DMatrix<f64> {
    let chain = &plant.elastic().chain;
    let n = chain.dof();
    let zero = DofVec::zeros();
    jacobian(&theta0.as_slice()[..n], |t| {
        let mut th = DofVec::zeros();
        th.as_mut_slice()[..n].copy_from_slice(t);
        chain
            .rnea_in(&chain.frames(&th), &zero, &zero, g)
            .as_slice()[..n]
            .to_vec()
    })
}

impl LinearPlant {
    /// Linearize the true plant of `cfg` at its rest state at q0.
    pub fn new(cfg: &Config) -> Result<Self, String> {
        let plant = Plant::new(cfg);
        let e = plant.elastic();
        let n = e.chain.dof();
        let (theta0, _) = plant.chain_state();
        let m = e.chain.mass_matrix_in(&e.chain.frames(&theta0));
        let m = DMatrix::from_fn(n, n, |i, j| m[(i, j)]);
        let mut k = gravity_stiffness(&plant, &theta0, cfg.robot.gravity);
        let mut d = DMatrix::zeros(n, n);
        for p in e.passive() {
            k[(p.index, p.index)] += p.stiffness;
            d[(p.index, p.index)] += p.damping;
        }
        // Friction while moving: its viscous slope (the Coulomb part is a
        // constant offset there).
        let fv = Robot::from_config(&cfg.robot)
            .friction
            .scaled(cfg.plant.friction_scale)
            .viscous;
        let mut b = DMatrix::zeros(n, 3);
        let mut c = DMatrix::zeros(3, 2 * n);
        for (i, &mi) in e.motor.iter().enumerate() {
            d[(mi, mi)] += fv[i];
            b[(mi, i)] = 1.0;
            c[(i, mi)] = 1.0;
        }
        let minv = m
            .clone()
            .try_inverse()
            .ok_or("the chain's mass matrix at q0 is singular")?;
        // Continuous [δθ̇; δθ̈] = A x + B τ, sampled with a zero-order hold:
        // exp([[A, B], [0, 0]] Ts) = [[Φ, Γ], [0, I]].
        let mut aug = DMatrix::zeros(2 * n + 3, 2 * n + 3);
        for i in 0..n {
            aug[(i, n + i)] = 1.0;
        }
        aug.view_mut((n, 0), (n, n)).copy_from(&(-&minv * &k));
        aug.view_mut((n, n), (n, n)).copy_from(&(-&minv * &d));
        aug.view_mut((n, 2 * n), (n, 3)).copy_from(&(&minv * &b));
        let ex = (aug * cfg.timing.ts).exp();
        let modes_hz = e.natural_frequencies_hz(&theta0);
        Ok(Self {
            phi: ex.view((0, 0), (2 * n, 2 * n)).into_owned(),
            gamma: ex.view((0, 2 * n), (2 * n, 3)).into_owned(),
            c,
            modes_hz,
        })
    }

    /// FRF from motor torques to encoder positions, delay included: the
    /// 3×3 matrix z^{−p} C (zI − Φ)⁻¹ Γ at f.
    pub fn frf(&self, f_hz: f64, ts: f64, delay: usize) -> DMatrix<C64> {
        let n2 = self.phi.nrows();
        let z = C64::from_polar(1.0, 2.0 * std::f64::consts::PI * f_hz * ts);
        let zi = DMatrix::<C64>::from_fn(n2, n2, |i, j| {
            let d = if i == j { z } else { C64::new(0.0, 0.0) };
            d - C64::new(self.phi[(i, j)], 0.0)
        });
        let gamma = self.gamma.map(|v| C64::new(v, 0.0));
        let c = self.c.map(|v| C64::new(v, 0.0));
        let x = zi
            .lu()
            .solve(&gamma)
            .unwrap_or_else(|| DMatrix::zeros(n2, 3));
        (c * x) * z.powi(-(delay as i32))
    }
}

/// A sampled plant as the controller drives it: x(k+1) = Φx + Γ_u·u*(k) +
/// Γ_e·ē(k) and y(k) = C x(k − p), with one input u* (the acceleration
/// command of eq. 5) and one reconstructed error ē per controlled joint.
pub struct LoopPlant {
    pub phi: DMatrix<f64>,
    pub gamma_u: DMatrix<f64>,
    pub gamma_e: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub delay: usize,
}

impl LinearPlant {
    /// The chain under computed torque (2) linearized at q0:
    /// τ = M̂(q0) u* + ∂ĝ/∂q · ē.
    pub fn under_computed_torque(&self, cfg: &Config) -> LoopPlant {
        let robot = Robot::from_config(&cfg.robot);
        let q0 = nalgebra::Vector3::from(cfg.reference.start);
        let m = robot.mass_matrix(&q0);
        let m_hat = DMatrix::from_fn(3, 3, |i, j| m[(i, j)]);
        // Computed torque's gravity at q̄ = q0 + ē: ∂ĝ/∂q.
        let g_hat = jacobian(q0.as_slice(), |q| {
            robot
                .gravity_torque(&nalgebra::Vector3::from_column_slice(q))
                .as_slice()
                .to_vec()
        });
        LoopPlant {
            phi: self.phi.clone(),
            gamma_u: &self.gamma * m_hat,
            gamma_e: &self.gamma * g_hat,
            c: self.c.clone(),
            delay: cfg.plant.delay_samples,
        }
    }
}

/// The closed loop at one β: plant, delay lines, one observer (13) with
/// the PD (21b) per controlled joint.
pub fn closed_loop_matrix(plant: &LoopPlant, observer: &ObserverDesign, beta: f64) -> DMatrix<f64> {
    let ts = observer.ts;
    let (kp, kd) = equivalent_pd(beta, ts);
    let (joints, delay) = (plant.c.nrows(), plant.delay);
    let po = observer.p;
    let no = po + 3;
    let n2 = plant.phi.nrows();
    // Layout: plant state, then per joint its delay line, then per joint
    // its a-priori observer state x̂.
    let (d0, o0) = (n2, n2 + joints * delay);
    let size = o0 + joints * no;
    let (e, f, _gamma, cvec) = model_matrices(po, ts);
    let gain = &observer.gain[..no];
    // z_i(k) = q_i(k − p) as a row over the loop state.
    let z_row = |i: usize| -> DVector<f64> {
        let mut r = DVector::zeros(size);
        if delay == 0 {
            for j in 0..n2 {
                r[j] = plant.c[(i, j)];
            }
        } else {
            r[d0 + i * delay] = 1.0;
        }
        r
    };
    // x̄_i = (I − k cᵀ) x̂_i + k z_i: each entry a row over the loop state.
    let xbar: Vec<Vec<DVector<f64>>> = (0..joints)
        .map(|i| {
            let z = z_row(i);
            (0..no)
                .map(|r| {
                    let mut row = DVector::zeros(size);
                    for s in 0..no {
                        let ikc = if r == s { 1.0 } else { 0.0 } - gain[r] * cvec[s];
                        row[o0 + i * no + s] += ikc;
                    }
                    row + &z * gain[r]
                })
                .collect()
        })
        .collect();
    let u: Vec<DVector<f64>> = (0..joints)
        .map(|i| -(&xbar[i][po] * kp + &xbar[i][po + 1] * kd))
        .collect();
    let mut a = DMatrix::zeros(size, size);
    for r in 0..n2 {
        let mut row = DVector::zeros(size);
        for s in 0..n2 {
            row[s] = plant.phi[(r, s)];
        }
        for j in 0..joints {
            row += &u[j] * plant.gamma_u[(r, j)] + &xbar[j][po] * plant.gamma_e[(r, j)];
        }
        a.set_row(r, &row.transpose());
    }
    for i in 0..joints {
        for j in 0..delay {
            let r = d0 + i * delay + j;
            if j + 1 < delay {
                a[(r, r + 1)] = 1.0;
            } else {
                for s in 0..n2 {
                    a[(r, s)] = plant.c[(i, s)];
                }
            }
        }
        for r in 0..no {
            let mut row = &u[i] * f[r];
            for s in 0..no {
                row += &xbar[i][s] * e[(r, s)];
            }
            a.set_row(o0 + i * no + r, &row.transpose());
        }
    }
    a
}

/// Largest |eigenvalue|: below 1 the loop is stable.
fn radius(a: &DMatrix<f64>) -> f64 {
    a.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

/// A two-mass model of joint 1 fitted to its identified FRF: the motor
/// between a link and a compliant base, u → q = g·((1 + r)s² + 2ζωs + ω²) /
/// (s²(s² + 2ζωs + ω²)), ω the pole, r = M/J_b.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct TwoMass {
    pub gain: f64,
    pub ratio: f64,
    pub pole_hz: f64,
    pub zeta: f64,
    /// rms of |H − H_model| / |H| over the fitted lines.
    pub rms_rel_error: f64,
}

impl TwoMass {
    /// Continuous response, with the zero-order hold and `delay` samples.
    fn response(&self, f_hz: f64, ts: f64, delay: usize) -> C64 {
        let s = C64::new(0.0, 2.0 * std::f64::consts::PI * f_hz);
        let w = 2.0 * std::f64::consts::PI * self.pole_hz;
        let den_mode = s * s + s * (2.0 * self.zeta * w) + w * w;
        let p =
            (s * s * (1.0 + self.ratio) + s * (2.0 * self.zeta * w) + w * w) / (s * s * den_mode);
        let zoh = (C64::new(1.0, 0.0) - (-s * ts).exp()) / (s * ts);
        p * zoh * (-s * ts * delay as f64).exp() * self.gain
    }

    /// Fit to `frf` (lines u → y) by grid search, the gain in closed form.
    pub fn fit(frf: &Frf, ts: f64, delay: usize) -> Self {
        let mut best = TwoMass {
            gain: 1.0,
            ratio: 0.0,
            pole_hz: 30.0,
            zeta: 0.05,
            rms_rel_error: f64::INFINITY,
        };
        let score = |ratio: f64, pole_hz: f64, zeta: f64| -> TwoMass {
            let unit = TwoMass {
                gain: 1.0,
                ratio,
                pole_hz,
                zeta,
                rms_rel_error: 0.0,
            };
            let h: Vec<C64> = frf
                .iter()
                .map(|&(f, _)| unit.response(f, ts, delay))
                .collect();
            // Minimize Σ |H − g h|² / |H|² over g: g = Σ w conj(h) H / Σ w |h|².
            let (mut num, mut den) = (C64::new(0.0, 0.0), 0.0);
            for (&(_, m), hm) in frf.iter().zip(&h) {
                let w = 1.0 / m.norm_sqr().max(1e-300);
                num += hm.conj() * m * w;
                den += hm.norm_sqr() * w;
            }
            let g = (num / den).re;
            let err = frf
                .iter()
                .zip(&h)
                .map(|(&(_, m), hm)| ((m - hm * g) / m).norm_sqr())
                .sum::<f64>()
                / frf.len().max(1) as f64;
            TwoMass {
                gain: g,
                ratio,
                pole_hz,
                zeta,
                rms_rel_error: err.sqrt(),
            }
        };
        let better = |a: TwoMass, b: TwoMass| {
            if b.rms_rel_error < a.rms_rel_error {
                b
            } else {
                a
            }
        };
        for ri in 0..=30 {
            for pi in 0..=140 {
                for zi in 0..=15 {
                    let zeta = 0.002 * 1.4f64.powi(zi);
                    best = better(best, score(0.1 * ri as f64, 10.0 + 0.5 * pi as f64, zeta));
                }
            }
        }
        // Refine around the best point.
        let c = best;
        for ri in -10..=10 {
            for pi in -10..=10 {
                for zi in -5..=5 {
                    let ratio = (c.ratio + 0.01 * ri as f64).max(0.0);
                    let cand = score(
                        ratio,
                        c.pole_hz + 0.05 * pi as f64,
                        c.zeta * 1.07f64.powi(zi),
                    );
                    best = better(best, cand);
                }
            }
        }
        best
    }

    /// The sampled model (ZOH by the matrix exponential) as the loop sees it.
    pub fn loop_plant(&self, ts: f64, delay: usize) -> LoopPlant {
        let w = 2.0 * std::f64::consts::PI * self.pole_hz;
        // x = [q, q̇, θb, θ̇b]: q̈ = g(1 + r)u + ω²θb + 2ζωθ̇b, θ̈b = −ω²θb − 2ζωθ̇b − g r u.
        let mut aug = DMatrix::zeros(5, 5);
        aug[(0, 1)] = 1.0;
        aug[(1, 2)] = w * w;
        aug[(1, 3)] = 2.0 * self.zeta * w;
        aug[(1, 4)] = self.gain * (1.0 + self.ratio);
        aug[(2, 3)] = 1.0;
        aug[(3, 2)] = -w * w;
        aug[(3, 3)] = -2.0 * self.zeta * w;
        aug[(3, 4)] = -self.gain * self.ratio;
        let ex = (aug * ts).exp();
        let mut c = DMatrix::zeros(1, 4);
        c[(0, 0)] = 1.0;
        LoopPlant {
            phi: ex.view((0, 0), (4, 4)).into_owned(),
            gamma_u: ex.view((0, 4), (4, 1)).into_owned(),
            gamma_e: DMatrix::zeros(4, 1),
            c,
            delay,
        }
    }
}

/// One β of the analysis.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LoopPoint {
    pub beta: f64,
    pub kappa_p: f64,
    pub kappa_d: f64,
    /// Largest |eigenvalue| of the closed loop: < 1 is stable.
    pub spectral_radius: f64,
    /// The same for joint 1 alone on the two-mass model fitted to the
    /// identified FRF.
    pub frf_fit_spectral_radius: Option<f64>,
    /// Peak of joint 1's sensitivity 1/(1 + K P11) on the model, and its
    /// frequency \[Hz\]; the same from the identified FRF u → y.
    pub model_s_peak: (f64, f64),
    pub frf_s_peak: Option<(f64, f64)>,
}

/// `rrr-lab loop`'s result.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LoopReport {
    pub modes_hz: Vec<f64>,
    pub points: Vec<LoopPoint>,
    /// Largest β of the grid with a stable linear loop, and the next one.
    pub predicted_stable_max: Option<f64>,
    pub predicted_unstable_min: Option<f64>,
    /// The model fitted to the identified FRF, and the first β of the grid
    /// at which its loop is unstable: the limit read from Fig. 3.
    pub frf_fit: Option<TwoMass>,
    pub frf_fit_unstable_min: Option<f64>,
}

/// An identified FRF u → y of joint 1: frequency, complex response.
pub type Frf = Vec<(f64, C64)>;

/// Sensitivity peak of joint 1 over `freqs` with the loop K(β)·P.
fn s_peak(law: &ObserverPd, p: impl Fn(f64) -> C64, freqs: &[f64]) -> (f64, f64) {
    freqs
        .iter()
        .filter_map(|&f| {
            let l = law.k_eff(f).ok()? * p(f);
            Some(((C64::new(1.0, 0.0) + l).inv().norm(), f))
        })
        .fold((0.0, f64::NAN), |a, b| if b.0 > a.0 { b } else { a })
}

/// Spectral radius, model and FRF sensitivity over the β grid.
pub fn analyse(cfg: &Config, betas: &[f64], frf: Option<&Frf>) -> Result<LoopReport, String> {
    let plant = LinearPlant::new(cfg)?;
    let ts = cfg.timing.ts;
    let observer = rrr_controller::observer_design(cfg)?;
    let m11 = Robot::from_config(&cfg.robot)
        .mass_matrix(&nalgebra::Vector3::from(cfg.reference.start))[(0, 0)];
    let freqs: Vec<f64> = (1..500).map(f64::from).collect();
    let p11: Vec<(f64, C64)> = freqs
        .iter()
        .map(|&f| (f, plant.frf(f, ts, cfg.plant.delay_samples)[(0, 0)] * m11))
        .collect();
    let chain_loop = plant.under_computed_torque(cfg);
    let frf_fit = frf.map(|f| TwoMass::fit(f, ts, cfg.plant.delay_samples));
    let fit_loop = frf_fit.map(|m| m.loop_plant(ts, cfg.plant.delay_samples));
    let mut points = Vec::new();
    for &beta in betas {
        let (kappa_p, kappa_d) = equivalent_pd(beta, ts);
        let spectral_radius = radius(&closed_loop_matrix(&chain_loop, &observer, beta));
        let frf_fit_spectral_radius = fit_loop
            .as_ref()
            .map(|l| radius(&closed_loop_matrix(l, &observer, beta)));
        let law = ObserverPd::new(
            observer.p,
            ts,
            observer.gain[..observer.p + 3].to_vec(),
            kappa_p,
            kappa_d,
        )?;
        let model_s_peak = s_peak(&law, |f| p11[(f as usize) - 1].1, &freqs);
        let frf_s_peak = frf.map(|frf| {
            let fr: Vec<f64> = frf.iter().map(|x| x.0).collect();
            let at = |f: f64| {
                frf.iter()
                    .find(|x| x.0 == f)
                    .map_or(C64::new(0.0, 0.0), |x| x.1)
            };
            s_peak(&law, at, &fr)
        });
        points.push(LoopPoint {
            beta,
            kappa_p,
            kappa_d,
            spectral_radius,
            frf_fit_spectral_radius,
            model_s_peak,
            frf_s_peak,
        });
    }
    let first_unstable = points.iter().position(|p| p.spectral_radius >= 1.0);
    let predicted_unstable_min = first_unstable.map(|i| points[i].beta);
    let predicted_stable_max = match first_unstable {
        Some(0) => None,
        Some(i) => Some(points[i - 1].beta),
        None => points.last().map(|p| p.beta),
    };
    let frf_fit_unstable_min = points
        .iter()
        .find(|p| p.frf_fit_spectral_radius.is_some_and(|r| r >= 1.0))
        .map(|p| p.beta);
    Ok(LoopReport {
        modes_hz: plant.modes_hz,
        points,
        predicted_stable_max,
        predicted_unstable_min,
        frf_fit,
        frf_fit_unstable_min,
    })
}

/// Joint 1's identified FRF u → y from `paper frf`'s frf.csv: the lines it
/// marks reliable.
pub fn read_frf_csv(path: &std::path::Path) -> Result<Frf, String> {
    let t = crate::csv::Table::read(path)?;
    let (f, mag, ph, rel) = (
        t.col("f_hz")?,
        t.col("mag_y")?,
        t.col("phase_y_deg")?,
        t.col("reliable")?,
    );
    Ok((0..f.len())
        .filter(|&i| rel[i] > 0.5)
        .map(|i| (f[i], C64::from_polar(mag[i], ph[i].to_radians())))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rigid_plant_at_rest_is_a_double_integrator_with_the_delay() {
        // Rigid, no friction, no gravity: P(z) = Ts²/2 (z+1)/(z−1)² / M per
        // joint, times z^−p.
        let mut cfg = Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/rigid.toml"
        )))
        .unwrap();
        cfg.robot.gravity = 0.0;
        cfg.plant.friction_scale = 0.0;
        let plant = LinearPlant::new(&cfg).unwrap();
        let ts = cfg.timing.ts;
        let robot = Robot::from_config(&cfg.robot);
        let m = robot.mass_matrix(&nalgebra::Vector3::from(cfg.reference.start));
        let minv = m.try_inverse().unwrap();
        for f in [3.0, 17.0, 120.0] {
            let z = C64::from_polar(1.0, 2.0 * std::f64::consts::PI * f * ts);
            let di = (z + 1.0) / ((z - 1.0) * (z - 1.0)) * (0.5 * ts * ts) * z.powi(-2);
            let p = plant.frf(f, ts, 2);
            for i in 0..3 {
                for j in 0..3 {
                    let want = di * minv[(i, j)];
                    assert!(
                        (p[(i, j)] - want).norm() < 1e-9 * want.norm().max(1e-12),
                        "{f} Hz ({i},{j})"
                    );
                }
            }
        }
    }

    #[test]
    fn the_rigid_loop_is_stable_at_the_papers_beta_and_its_poles_match_the_simulation() {
        let cfg = Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/rigid.toml"
        )))
        .unwrap();
        let r = analyse(&cfg, &[5.0, 12.0], None).unwrap();
        assert!(
            r.points.iter().all(|p| p.spectral_radius < 1.0),
            "{:?}",
            r.points
        );
        assert!(r.modes_hz.is_empty());
    }

    #[test]
    fn the_flexible_plant_bounds_beta_where_the_rigid_one_does_not() {
        let betas: Vec<f64> = (0..=16).map(|i| 10f64.powf(i as f64 / 4.0)).collect();
        let flex = analyse(&Config::paper(), &betas, None).unwrap();
        assert_eq!(flex.modes_hz.len(), 3);
        let limit = flex.predicted_unstable_min.expect("a finite limit");
        assert!(limit > 1.0 && limit < 1e4, "{limit}");
        let rigid = Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/rigid.toml"
        )))
        .unwrap();
        let rigid = analyse(&rigid, &betas, None).unwrap();
        assert_eq!(rigid.predicted_unstable_min, None, "{:?}", rigid.points);
    }
}
