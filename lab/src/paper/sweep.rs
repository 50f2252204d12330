//! `paper sweep`: max|e| and the share inside S^rs against β = λp/λd
//! (subsection II.D, section IV) (beta_sweep.png, .csv, .json).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::prelude::SeriesLabelPosition;
use rrr_common::run_report::Report;
use rrr_common::Config;
use serde::{Deserialize, Serialize};

use super::{mkdir, pretty, write, PAPER_BETA_LIMIT};
use crate::chart::{self, Layout, Line, Panel, GREY, JOINT, RED};

/// beta_sweep.json (read by `paper report` and the reproduction script).
/// Fields in the order written.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SweepSummary {
    /// β of the runs, ascending.
    pub betas: Vec<f64>,
    /// The joint (1-based) that left S^rs first at `unstable_min`.
    pub first_joint_out: Option<usize>,
    pub paper_limit: f64,
    pub runs: usize,
    /// Largest β below which every run kept every s_i inside S^rs.
    pub stable_max: Option<f64>,
    /// The smallest β at which some s_i left S^rs.
    pub unstable_min: Option<f64>,
}

/// One lockstep run of the sweep.
#[derive(Clone, Debug)]
struct SweepPoint {
    beta: f64,
    max_e: [f64; 3],
    inside: [f64; 3],
    max_s_ratio: [f64; 3],
    complete: bool,
    dir: String,
}

impl SweepPoint {
    fn stable(&self) -> bool {
        self.complete && self.inside.iter().all(|f| *f >= 1.0)
    }

    /// The point of the run in `dir` (its config.toml and report.json).
    fn load(dir: &Path, out: &Path) -> Result<Self, String> {
        let d = dir.display();
        let text = std::fs::read_to_string(dir.join("config.toml"))
            .map_err(|e| format!("cannot read {d}/config.toml: {e}"))?;
        let cfg = Config::from_toml_str(&text).map_err(|e| format!("{d}/config.toml: {e}"))?;
        let dsmc = &cfg.controller.dsmc;
        let beta = dsmc.lambda_p[0] / dsmc.lambda_d[0];
        if (0..3).any(|i| {
            (dsmc.lambda_p[i] / dsmc.lambda_d[i] - beta).abs() > 1e-9 * beta.abs().max(1.0)
        }) {
            return Err(format!(
                "{d}/config.toml: the joints have different β = λp/λd"
            ));
        }
        let rep = Report::read(dir)?;
        let joints = &rep.sliding.joints;
        Ok(SweepPoint {
            beta,
            max_e: rep.tracking.max_abs_error_rad,
            inside: core::array::from_fn(|i| joints[i].inside_fraction),
            max_s_ratio: core::array::from_fn(|i| joints[i].max_abs_s_over_bound),
            complete: rep.run.complete(),
            // Relative to --out when inside it: the table does not depend
            // on where the reproduction ran.
            dir: dir.strip_prefix(out).unwrap_or(dir).display().to_string(),
        })
    }
}

/// β sweep (subsection II.D, section IV): per run, β = λp/λd, max|e_i| and
/// the share of samples inside S^rs after s_i first entered it. The
/// stability limit within S^rs: the largest β below which every run kept
/// every s_i inside S^rs.
pub fn sweep(runs: &[PathBuf], out: &Path) -> Result<Vec<PathBuf>, String> {
    let mut pts = runs
        .iter()
        .map(|dir| SweepPoint::load(dir, out))
        .collect::<Result<Vec<_>, _>>()?;
    pts.sort_by(|a, b| a.beta.total_cmp(&b.beta));
    let stable_max = pts.iter().take_while(|p| p.stable()).last().map(|p| p.beta);
    let unstable_min = pts.iter().find(|p| !p.stable()).map(|p| p.beta);
    let first_joint_out = pts
        .iter()
        .find(|p| !p.stable())
        .and_then(|p| p.inside.iter().position(|f| *f < 1.0).map(|j| j + 1));
    let summary = SweepSummary {
        betas: pts.iter().map(|p| p.beta).collect(),
        first_joint_out,
        paper_limit: PAPER_BETA_LIMIT,
        runs: pts.len(),
        stable_max,
        unstable_min,
    };
    mkdir(out)?;
    let paths = [
        out.join("beta_sweep.csv"),
        out.join("beta_sweep.json"),
        out.join("beta_sweep.png"),
    ];
    write(&paths[0], &table(&pts))?;
    write(&paths[1], &pretty(&summary))?;
    draw(&paths[2], &pts, stable_max, unstable_min)?;
    Ok(paths.to_vec())
}

/// beta_sweep.csv.
fn table(pts: &[SweepPoint]) -> String {
    let mut csv = String::from(
        "beta,max_abs_e_1,max_abs_e_2,max_abs_e_3,inside_srs_1,inside_srs_2,inside_srs_3,max_s_over_bound_1,max_s_over_bound_2,max_s_over_bound_3,complete,run\n",
    );
    for p in pts {
        let _ = writeln!(
            csv,
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{},{}",
            p.beta,
            p.max_e[0],
            p.max_e[1],
            p.max_e[2],
            p.inside[0],
            p.inside[1],
            p.inside[2],
            p.max_s_ratio[0],
            p.max_s_ratio[1],
            p.max_s_ratio[2],
            p.complete as u8,
            p.dir
        );
    }
    csv
}

/// beta_sweep.png: max|e| and the share inside S^rs against β.
fn draw(
    png: &Path,
    pts: &[SweepPoint],
    stable_max: Option<f64>,
    unstable_min: Option<f64>,
) -> Result<(), String> {
    let (lo, hi) = (
        pts.first().map_or(0.1, |p| p.beta) / 1.5,
        pts.last().map_or(10.0, |p| p.beta) * 1.5,
    );
    let mut top = Panel::new(
        "max |e_i| (true e = q − q_r)",
        "β = λp/λd [1/s]",
        "max |e| [rad]",
    )
    .log_x()
    .log_y()
    .x(lo, hi);
    let mut bottom = Panel::new(
        "share of samples inside Sʳˢ after first entry",
        "β = λp/λd [1/s]",
        "inside Sʳˢ [-]",
    )
    .log_x()
    .x(lo, hi)
    .y(-0.02, 1.05)
    .legend(SeriesLabelPosition::LowerLeft);
    for i in 0..3 {
        top.lines.push(
            Line::new(
                format!("joint {}", i + 1),
                pts.iter().map(|p| (p.beta, p.max_e[i])).collect(),
                JOINT[i],
                2,
            )
            .dots(),
        );
        bottom.lines.push(
            Line::new(
                format!("joint {}", i + 1),
                pts.iter().map(|p| (p.beta, p.inside[i])).collect(),
                JOINT[i],
                3 - i as u32,
            )
            .dots(),
        );
    }
    let emax = pts
        .iter()
        .flat_map(|p| p.max_e)
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold(1e-3, f64::max)
        * 2.0;
    let emin = pts
        .iter()
        .flat_map(|p| p.max_e)
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold(1e-3, f64::min)
        / 2.0;
    top.lines.push(
        Line::new(
            format!("paper's limit β = {PAPER_BETA_LIMIT}"),
            vec![(PAPER_BETA_LIMIT, emin), (PAPER_BETA_LIMIT, emax)],
            RED,
            1,
        )
        .dashed(),
    );
    bottom.lines.push(
        Line::new(
            format!("paper's limit β = {PAPER_BETA_LIMIT}"),
            vec![(PAPER_BETA_LIMIT, 0.0), (PAPER_BETA_LIMIT, 1.0)],
            RED,
            1,
        )
        .dashed(),
    );
    if let Some(b) = stable_max {
        let label = format!(
            "measured: inside Sʳˢ up to β = {b:.3}{}",
            unstable_min.map_or(String::new(), |u| format!(", out at {u:.3}"))
        );
        top.lines.push(Line::new(
            label.clone(),
            vec![(b, emin), (b, emax)],
            GREY,
            2,
        ));
        bottom
            .lines
            .push(Line::new(label, vec![(b, 0.0), (b, 1.0)], GREY, 2));
    }
    chart::figure(
        png,
        (1100, 900),
        &format!(
            "β sweep: lockstep trio runs, λd = 1, λp = β, σ = 1.01·(0.5Ts·β + 1)·μ ({} runs)",
            pts.len()
        ),
        Layout::Grid(2, 1),
        &[top, bottom],
    )
}
