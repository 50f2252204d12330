//! `rrr-lab flex-fit`: the design route of the paper (identification, then
//! design) for `dsmc-flex`. Each joint's two-mass mode is fitted to its
//! identified FRF u* → y ([`TwoMass::fit`]) and written as
//! `[controller.dsmc_flex]` into a copy of the config, comments kept.

use std::path::{Path, PathBuf};

use rrr_common::cli::edit_config_text;
use rrr_common::Config;
use serde::Serialize;

use crate::loop_analysis::{read_frf_csv, TwoMass};

/// Damping placed on the mode's sliding poles when the config has none.
pub const MODE_ZETA: f64 = 0.4;

/// What the fit found, per joint (`None`: no FRF given, values kept).
#[derive(Clone, Debug, Serialize)]
pub struct FlexFit {
    pub joints: [Option<TwoMass>; 3],
    pub frf: [Option<PathBuf>; 3],
}

/// Fit every joint that has an FRF; the config's text with the section.
pub fn fit(
    text: &str,
    cfg: &Config,
    frf: [Option<PathBuf>; 3],
) -> Result<(String, FlexFit), String> {
    let mut joints = [None; 3];
    for (i, path) in frf.iter().enumerate() {
        if let Some(p) = path {
            let lines = read_frf_csv(p)?;
            if lines.len() < 8 {
                return Err(format!(
                    "{}: {} reliable lines, the fit needs 8",
                    p.display(),
                    lines.len()
                ));
            }
            joints[i] = Some(TwoMass::fit(&lines, cfg.timing.ts, cfg.observer.p));
        }
    }
    let out = FlexFit { joints, frf };
    Ok((write_section(text, cfg, &out)?, out))
}

fn list(v: [f64; 3]) -> String {
    format!("[{}, {}, {}]", v[0], v[1], v[2])
}

/// The section's keys for the fitted joints, the existing values (or the
/// DSMC's β, μ, ρ) for the others.
fn write_section(text: &str, cfg: &Config, fit: &FlexFit) -> Result<String, String> {
    let old = cfg.controller.laws.get("dsmc_flex");
    let old_of =
        |key: &str, i: usize| -> Option<f64> { old?.get(key)?.as_array()?.get(i)?.as_float() };
    let mut keys: Vec<(&str, [f64; 3])> = Vec::new();
    type Key = (&'static str, fn(&TwoMass) -> f64);
    let mode_keys: [Key; 4] = [
        ("gain", |m| m.gain),
        ("ratio", |m| m.ratio),
        ("pole_hz", |m| m.pole_hz),
        ("zeta", |m| m.zeta),
    ];
    for (key, get) in mode_keys {
        let mut v = [0.0; 3];
        for i in 0..3 {
            v[i] = match (&fit.joints[i], old_of(key, i)) {
                (Some(m), _) => get(m),
                (None, Some(x)) => x,
                (None, None) => {
                    return Err(format!(
                        "--frf{}: required, the config has no controller.dsmc_flex.{key}",
                        i + 1
                    ))
                }
            };
        }
        keys.push((key, v));
    }
    let d = &cfg.controller.dsmc;
    let keep = |key: &str, default: [f64; 3]| -> [f64; 3] {
        core::array::from_fn(|i| old_of(key, i).unwrap_or(default[i]))
    };
    keys.push((
        "beta",
        keep(
            "beta",
            core::array::from_fn(|i| d.lambda_p[i] / d.lambda_d[i]),
        ),
    ));
    keys.push(("mode_zeta", keep("mode_zeta", [MODE_ZETA; 3])));
    keys.push(("mu", keep("mu", d.mu)));
    keys.push(("rho", keep("rho", d.rho)));
    if old.is_some() {
        let sets: Vec<String> = keys
            .iter()
            .map(|(k, v)| format!("controller.dsmc_flex.{k}={}", list(*v)))
            .collect();
        return checked(edit_config_text(text, &sets)?);
    }
    let mut out = text.trim_end().to_string();
    out.push_str("\n\n[controller.dsmc_flex]\n");
    out.push_str(
        "# dsmc-flex: the mode from `rrr-lab flex-fit`, its two-mass fit to the identified FRFs\n",
    );
    for (k, v) in &keys {
        out.push_str(&format!("{k} = {}\n", list(*v)));
    }
    checked(out)
}

/// `text` if it is a config whose laws all design.
fn checked(text: String) -> Result<String, String> {
    let cfg = Config::from_toml_str(&text).map_err(|e| e.to_string())?;
    rrr_controller::laws::check(&cfg).map_err(|e| e.to_string())?;
    Ok(text)
}

/// The table `rrr-lab flex-fit` prints.
pub fn table(fit: &FlexFit) -> String {
    let mut s = format!(
        "{:>5} {:>9} {:>7} {:>8} {:>8} {:>9}  frf\n",
        "joint", "gain", "ratio", "pole_hz", "zeta", "rms_err"
    );
    for i in 0..3 {
        let name = fit.frf[i]
            .as_deref()
            .map_or("(kept)".into(), |p: &Path| p.display().to_string());
        match &fit.joints[i] {
            Some(m) => s.push_str(&format!(
                "{:>5} {:>9.4} {:>7.3} {:>8.2} {:>8.4} {:>9.3}  {name}\n",
                i + 1,
                m.gain,
                m.ratio,
                m.pole_hz,
                m.zeta,
                m.rms_rel_error
            )),
            None => s.push_str(&format!("{:>5} {:>46}\n", i + 1, name)),
        }
    }
    s
}
