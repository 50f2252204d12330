//! Small helpers shared by the command-line shells of every binary.

use std::path::Path;
use std::process::ExitCode;

use crate::Config;

/// Exit code for bad input: config, CLI or message.
pub const EXIT_BAD_INPUT: u8 = 2;

/// Parse "a,b,c" into three finite numbers (a clap `value_parser`).
pub fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "expected 3 comma-separated numbers, got {}",
            parts.len()
        ));
    }
    let mut v = [0.0; 3];
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .parse::<f64>()
            .map_err(|_| format!("'{p}' is not a number"))?;
        if !v[i].is_finite() {
            return Err(format!("'{p}' is not a finite number"));
        }
    }
    Ok(v)
}

/// Print one clear error line for `program` and return exit code 2.
pub fn bad_input(program: &str, msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("{program}: error: {msg}");
    ExitCode::from(EXIT_BAD_INPUT)
}

/// Load and validate a config, or the error line to print.
pub fn load_config(path: &Path) -> Result<Config, String> {
    Config::load(path).map_err(|e| e.to_string())
}

/// Flags every process of the trio takes on top of its config file.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct Overrides {
    /// The experiment config.
    #[arg(long, default_value = "config/default.toml")]
    pub config: std::path::PathBuf,
    /// Override timing.mode: realtime or lockstep.
    #[arg(long)]
    pub mode: Option<String>,
    /// Override controller.law: dsmc or pd.
    #[arg(long)]
    pub controller: Option<String>,
    /// Override services.prefix (each test uses its own).
    #[arg(long)]
    pub prefix: Option<String>,
}

/// Load the config and apply the command-line overrides, then re-check it.
pub fn apply_overrides(o: &Overrides) -> Result<Config, String> {
    use crate::config::{ClockMode, ControlLaw};
    let mut cfg = load_config(&o.config)?;
    match o.mode.as_deref() {
        None => {}
        Some("realtime") => cfg.timing.mode = ClockMode::Realtime,
        Some("lockstep") => cfg.timing.mode = ClockMode::Lockstep,
        Some(m) => return Err(format!("--mode {m}: must be realtime or lockstep")),
    }
    match o.controller.as_deref() {
        None => {}
        Some("dsmc") => cfg.controller.law = ControlLaw::Dsmc,
        Some("pd") => cfg.controller.law = ControlLaw::Pd,
        Some(c) => return Err(format!("--controller {c}: must be dsmc or pd")),
    }
    if let Some(p) = &o.prefix {
        cfg.services.prefix = p.clone();
    }
    cfg.validate().map_err(|e| e.to_string())?;
    Ok(cfg)
}
