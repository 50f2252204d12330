//! `rrr-controller calibrate`: section IV's μ calibration from a recorded
//! PD run (`trajectory.csv`), written into a new config.

use std::path::Path;

use rrr_common::cli::edit_config_text;
use rrr_common::csv::Table;
use rrr_common::Config;

use crate::calibrate;

/// v̄ per sample from a `trajectory.csv`.
pub fn read_vbar(path: &Path) -> Result<Vec<[f64; 3]>, String> {
    let t = Table::read(path)?;
    let v = t.joints("v_bar")?;
    // A sample the controller never answered has NaN columns: skip it.
    let out: Vec<[f64; 3]> = (0..t.rows())
        .map(|n| [v[0][n], v[1][n], v[2][n]])
        .filter(|v| v.iter().all(|x| x.is_finite()))
        .collect();
    if out.is_empty() {
        return Err(format!("{} holds no samples with v_bar", path.display()));
    }
    Ok(out)
}

/// The calibrated config text: `config_text` with μ and σ replaced
/// (comments kept), checked again.
pub fn calibrated_config(
    config_text: &str,
    cfg: &Config,
    v_bar: &[[f64; 3]],
) -> Result<(String, [f64; 3], [f64; 3]), String> {
    let c = &cfg.controller.calibration;
    let d = calibrate::calibrate(
        &cfg.controller.dsmc,
        v_bar.iter(),
        cfg.timing.ts,
        c.margin,
        c.sigma_factor,
    );
    // {:?} prints the shortest text that reads back to the same f64.
    let fmt = |v: [f64; 3]| format!("[{:?}, {:?}, {:?}]", v[0], v[1], v[2]);
    let text = edit_config_text(
        config_text,
        &[
            format!("controller.dsmc.mu={}", fmt(d.mu)),
            format!("controller.dsmc.sigma={}", fmt(d.sigma)),
        ],
    )
    .map_err(|e| format!("calibrated config is invalid: {e}"))?;
    let check =
        Config::from_toml_str(&text).map_err(|e| format!("calibrated config is invalid: {e}"))?;
    Ok((text, check.controller.dsmc.mu, check.controller.dsmc.sigma))
}
