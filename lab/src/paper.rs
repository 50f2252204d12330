//! `rrr-lab paper …`: the figures and the report of the paper's
//! reproduction (issue 7), from run directories the trio wrote.
//! `paper reproduce` ([`reproduce`]; `scripts/reproduce-paper.sh` is its
//! door) runs the experiments and calls these, one module each:
//!
//! * `paper fig1 --out DIR [--gains F]` ([`fig1`]): Fig. 1, κp, κd of
//!   eq. (21b) and 2√κp against β (fig1.png, fig1.csv, fig1.json).
//! * `paper frf --run DIR --gains F --out DIR [--joint 1]` ([`frf`], the
//!   estimators in [`frf_estimate`]): Fig. 3, the FRF of a joint identified
//!   from closed-loop data (section III), and the sensitivity of section IV
//!   (fig3.png, sensitivity.png, frf.csv, sensitivity.csv, frf.json).
//! * `paper sweep --runs DIR… --out DIR` ([`sweep`]): max|e| and the share
//!   inside S^rs against β = λp/λd (subsection II.D, section IV)
//!   (beta_sweep.png, .csv, .json).
//! * `paper fig6 --run DIR --out DIR` ([`fig6`]): Fig. 6, torques and s_i in S^rs.
//! * `paper report --pd DIR --dsmc DIR --out DIR` ([`report_md`], the runs'
//!   measures in [`measures`], one function per statement in `statements`):
//!   PD vs DSMC and REPORT.md, the paper's statements beside the measured
//!   values.
//!
//! The JSON files between the steps are the serde types of their writers
//! ([`fig1::Fig1Summary`], [`frf::FrfSummary`], [`sweep::SweepSummary`],
//! [`crate::loop_analysis::LoopReport`], [`report_md::PaperSummary`]; the
//! controller's [`rrr_controller::gains::Gains`] and
//! [`rrr_controller::gains::BetaSweep`]).

pub mod fig1;
pub mod fig6;
pub mod frf;
pub mod frf_estimate;
pub mod measures;
pub mod report_md;
pub mod reproduce;
mod statements;
pub mod sweep;

use rrr_common::cli::{CmdResult, OrFail};
use std::path::{Path, PathBuf};

use crate::csv::Table;
use rrr_common::run_report::Report;
use rrr_common::Config;
use serde::de::DeserializeOwned;

/// The stability limit of section IV: "only β_i ≤ 12 ensures stability within S^rs".
pub const PAPER_BETA_LIMIT: f64 = 12.0;

#[derive(clap::Subcommand, Debug, Clone)]
pub enum PaperCmd {
    /// Fig. 1: κp, κd (eq. 21b) and 2√κp against β; fig1.png, fig1.csv, fig1.json in --out.
    Fig1 {
        #[arg(long)]
        out: PathBuf,
        /// JSON of `rrr-controller gains --beta-sweep --json`: its rows and crossing are checked against eq. (21b).
        #[arg(long)]
        gains: Option<PathBuf>,
        /// Sampling period Ts [s].
        #[arg(long, default_value_t = 0.001)]
        ts: f64,
    },
    /// Fig. 3 and the sensitivity: the FRF of one joint from an identification run (excitation on).
    Frf {
        /// Run directory (trajectory.csv, config.toml) with reference.excitation_rms > 0.
        #[arg(long)]
        run: PathBuf,
        /// JSON of `rrr-controller gains --config RUN/config.toml` (κp, κd, observer gain).
        #[arg(long)]
        gains: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Joint 1, 2 or 3.
        #[arg(long, default_value_t = 1)]
        joint: usize,
        /// Analyse only where the reference speed is at least this share of its peak (friction stays on one branch).
        #[arg(long, default_value_t = 0.3)]
        min_speed: f64,
    },
    /// β sweep: max|e| and the share of samples inside S^rs against β, from lockstep runs.
    Sweep {
        /// Run directories, one per β (report.json, config.toml).
        #[arg(long, num_args = 1.., required = true)]
        runs: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Fig. 6: the torques of eq. (2) and s_i with the bounds of S^rs, from one run (fig6.png in --out).
    Fig6 {
        #[arg(long)]
        run: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// REPORT.md, paper.json and pd_vs_dsmc.png; reads fig1.json, frf.json, beta_sweep.json in --out.
    Report {
        /// The PD run (eq. 24).
        #[arg(long)]
        pd: PathBuf,
        /// The DSMC run (λp = 5, λd = 1, ρ = 0, calibrated μ, σ).
        #[arg(long)]
        dsmc: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Label the report as made with the shortened (--quick) experiment.
        #[arg(long)]
        quick: bool,
        /// Another reproduction's output (its paper.json): shown beside this one.
        #[arg(long)]
        compare: Option<PathBuf>,
    },
    /// The whole reproduction (scripts/reproduce-paper.sh): 1 the PD run
    /// (eq. 24, realtime) and the μ calibration; 2 the DSMC run (realtime);
    /// 3 Fig. 1; 4 Fig. 3 from a lockstep identification run; 5 the
    /// sensitivity; 6 Figs. 4-6; 7 a β sweep of lockstep runs; 8 REPORT.md
    /// (paper vs measured), all under --out.
    Reproduce {
        #[command(flatten)]
        args: reproduce::Args,
    },
}

/// Run one `paper` subcommand: the files written on stdout; any error is the input's.
pub fn main(cmd: PaperCmd) -> CmdResult {
    let res = match cmd {
        PaperCmd::Fig1 { out, gains, ts } => fig1::fig1(&out, gains.as_deref(), ts),
        PaperCmd::Frf {
            run,
            gains,
            out,
            joint,
            min_speed,
        } => frf::frf(&run, &gains, &out, joint, min_speed),
        PaperCmd::Sweep { runs, out } => sweep::sweep(&runs, &out),
        PaperCmd::Fig6 { run, out } => fig6::fig6(&run, &out),
        PaperCmd::Report {
            pd,
            dsmc,
            out,
            quick,
            compare,
        } => report_md::report(&pd, &dsmc, &out, quick, compare.as_deref()),
        PaperCmd::Reproduce { args } => return reproduce::main(&args),
    };
    res.or_bad_input()?
        .iter()
        .for_each(|f| println!("{}", f.display()));
    Ok(())
}

// ---------------------------------------------------------------- helpers

pub(crate) fn write(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

pub(crate) fn mkdir(dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir)
        .map_err(|e| format!("--out {}: cannot create directory: {e}", dir.display()))
}

/// A JSON document of one of the steps, as its type.
pub(crate) fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// A number that the writer may have written as null (serde_json writes
/// NaN so): NaN again.
pub(crate) fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

pub(crate) fn pretty(v: &impl serde::Serialize) -> String {
    serde_json::to_string_pretty(v).unwrap_or_default() + "\n"
}

/// A run directory of the trio.
pub(crate) struct Run {
    pub dir: PathBuf,
    pub name: String,
    pub cfg: Config,
    pub traj: Table,
    /// report.json, if the supervisor finished.
    pub report: Option<Report>,
}

impl Run {
    pub(crate) fn load(dir: &Path) -> Result<Self, String> {
        let d = dir.display();
        if !dir.join("trajectory.csv").is_file() {
            return Err(format!("{d} holds no run (no trajectory.csv)"));
        }
        let text = std::fs::read_to_string(dir.join("config.toml"))
            .map_err(|e| format!("cannot read {d}/config.toml: {e}"))?;
        let cfg = Config::from_toml_str(&text).map_err(|e| format!("{d}/config.toml: {e}"))?;
        let traj = Table::read(&dir.join("trajectory.csv"))?;
        if traj.rows() < 2 {
            return Err(format!(
                "{d}/trajectory.csv holds {} samples, too few",
                traj.rows()
            ));
        }
        let report = dir
            .join("report.json")
            .is_file()
            .then(|| Report::read(dir))
            .transpose()?;
        let name = dir
            .canonicalize()
            .ok()
            .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_else(|| d.to_string());
        Ok(Self {
            dir: dir.to_path_buf(),
            name,
            cfg,
            traj,
            report,
        })
    }

    /// "run NAME: mode, law".
    pub(crate) fn label(&self) -> String {
        let (mode, law) = self
            .report
            .as_ref()
            .map_or((self.cfg.timing.mode, &self.cfg.controller.law), |r| {
                (r.run.mode, &r.run.controller)
            });
        format!("run {}: {}, {law}", self.name, mode.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_directories_are_errors() {
        let dir = std::env::temp_dir().join(format!("rrr-paper-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = frf::frf(&dir, &dir.join("g.json"), &dir, 1, 0.3).unwrap_err();
        assert!(e.contains("no trajectory.csv"), "{e}");
        assert!(frf::frf(&dir, &dir.join("g.json"), &dir, 4, 0.3)
            .unwrap_err()
            .contains("--joint"));
        assert!(sweep::sweep(std::slice::from_ref(&dir), &dir).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
