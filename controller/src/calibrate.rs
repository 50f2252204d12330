//! μ calibration of section IV: μ_i over-bounds |v_i| (assumption i), read
//! off the v̄_i that the observer reconstructs during a PD run.

use rrr_common::config::DsmcConfig;

/// μ_i = margin × max_k |v̄_i(k)|.
pub fn mu_from_vbar<'a>(v_bar: impl IntoIterator<Item = &'a [f64; 3]>, margin: f64) -> [f64; 3] {
    let mut max = [0.0f64; 3];
    for v in v_bar {
        for i in 0..3 {
            max[i] = max[i].max(v[i].abs());
        }
    }
    max.map(|m| margin * m)
}

/// σ_i = factor × (0.5Ts·λp + λd)·μ_i: condition (vi) with a margin.
pub fn sigma_from_mu(
    mu: &[f64; 3],
    lambda_p: &[f64; 3],
    lambda_d: &[f64; 3],
    ts: f64,
    factor: f64,
) -> [f64; 3] {
    core::array::from_fn(|i| factor * (0.5 * ts * lambda_p[i] + lambda_d[i]).abs() * mu[i])
}

/// The DSMC config with μ and σ set from a PD run's v̄ series.
pub fn calibrate<'a>(
    dsmc: &DsmcConfig,
    v_bar: impl IntoIterator<Item = &'a [f64; 3]>,
    ts: f64,
    margin: f64,
    sigma_factor: f64,
) -> DsmcConfig {
    let mu = mu_from_vbar(v_bar, margin);
    let sigma = sigma_from_mu(&mu, &dsmc.lambda_p, &dsmc.lambda_d, ts, sigma_factor);
    DsmcConfig {
        mu,
        sigma,
        ..dsmc.clone()
    }
}
