//! The tuning numbers the `gains` command prints: eq. (19a), (21b) and the
//! observer design.

use rrr_common::Config;
use serde::{Deserialize, Serialize};

use crate::dsmc::{critical_damping_beta, equivalent_pd, Dsmc};

/// One joint's gains in `rrr-controller gains` (gains.json of the paper's
/// identification run, read by `rrr-lab paper frf`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct JointGains {
    pub beta: f64,
    pub kappa_p: f64,
    pub kappa_d: f64,
    pub lambda_p: f64,
    pub lambda_d: f64,
    pub sigma: f64,
    pub rho: f64,
    pub mu: f64,
    pub s_bound: f64,
    pub p: usize,
    pub zeta_var: f64,
    pub eta_var: f64,
    pub observer_gain: Vec<f64>,
    pub observer_spectral_radius: f64,
    pub observer_dare_residual: f64,
}

/// `rrr-controller gains`'s JSON.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Gains {
    #[serde(rename = "Ts")]
    pub ts: f64,
    pub law: String,
    pub joints: Vec<JointGains>,
}

pub fn gains(cfg: &Config) -> Result<Gains, String> {
    let ts = cfg.timing.ts;
    let design = crate::observer_design(cfg)?;
    let d = &cfg.controller.dsmc;
    let joints = (0..3)
        .map(|i| {
            let dsmc = Dsmc {
                lambda_p: d.lambda_p[i],
                lambda_d: d.lambda_d[i],
                sigma: d.sigma[i],
                rho: d.rho[i],
                ts,
            };
            let (kappa_p, kappa_d) = equivalent_pd(dsmc.beta(), ts);
            JointGains {
                beta: dsmc.beta(),
                kappa_p,
                kappa_d,
                lambda_p: dsmc.lambda_p,
                lambda_d: dsmc.lambda_d,
                sigma: dsmc.sigma,
                rho: dsmc.rho,
                mu: d.mu[i],
                s_bound: dsmc.s_bound(),
                p: design.p,
                zeta_var: design.zeta_var,
                eta_var: design.eta_var,
                observer_gain: design.gain[..design.states()].to_vec(),
                observer_spectral_radius: design.spectral_radius,
                observer_dare_residual: design.dare_residual,
            }
        })
        .collect();
    Ok(Gains {
        ts,
        law: cfg.controller.law.clone(),
        joints,
    })
}

/// One row of Fig. 1. Fields in the order fig1_gains.json has them.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct SweepRow {
    pub beta: f64,
    pub kappa_d: f64,
    pub kappa_p: f64,
    pub two_sqrt_kappa_p: f64,
}

/// `rrr-controller gains --beta-sweep --json` (fig1_gains.json, read by
/// `rrr-lab paper fig1`): the rows of Fig. 1 and the crossing κd = 2√κp.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BetaSweep {
    #[serde(rename = "Ts")]
    pub ts: f64,
    pub crossing_beta: f64,
    pub rows: Vec<SweepRow>,
}

/// The β grid of Fig. 1: fine over 0 ≤ β ≤ 1.5 (middle panel), then
/// logarithmic up to 10^4 (top and bottom panels), plus the crossing
/// κd = 2√κp (bottom panel).
pub fn beta_grid(ts: f64) -> Vec<f64> {
    let mut betas: Vec<f64> = (1..=15).map(|i| i as f64 * 0.1).collect();
    let (lo, hi, n) = (0.5f64.log10(), 4.0, 60);
    for j in 0..=n {
        let b = 10f64.powf(lo + (hi - lo) * j as f64 / n as f64);
        if b > 1.5 {
            betas.push(b);
        }
    }
    betas.push(critical_damping_beta(ts));
    betas.sort_by(f64::total_cmp);
    betas
}

/// The rows of Fig. 1 at sampling period `ts`, and the crossing β.
pub fn beta_sweep(ts: f64) -> (Vec<SweepRow>, f64) {
    let rows = beta_grid(ts)
        .into_iter()
        .map(|beta| {
            let (kappa_p, kappa_d) = equivalent_pd(beta, ts);
            SweepRow {
                beta,
                kappa_d,
                kappa_p,
                two_sqrt_kappa_p: 2.0 * kappa_p.sqrt(),
            }
        })
        .collect();
    (rows, critical_damping_beta(ts))
}
