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

pub use rrr_common::lcg::Lcg;
