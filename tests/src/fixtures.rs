//! Shared test fixtures: the default config and small deterministic helpers.

use std::path::PathBuf;

use rrr_common::Config;

/// The repository root (the workspace holding `config/`).
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

pub fn default_config_path() -> PathBuf {
    repo_root().join("config/default.toml")
}

/// `config/default.toml`, the paper's experiment.
pub fn default_config() -> Config {
    Config::load(&default_config_path()).expect("config/default.toml must load")
}

/// Deterministic uniform numbers in [lo, hi) for property tests.
pub struct Lcg(pub u64);

impl Lcg {
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}
