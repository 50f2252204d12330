//! `paper report`: PD vs DSMC from the two runs of section IV and
//! REPORT.md, the paper's statements beside the values measured here
//! (paper.json holds the same values for machines).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use super::fig1::Fig1Summary;
use super::fig6::draw_pd_vs_dsmc;
use super::frf::FrfSummary;
use super::measures::{measure, Measures};
use super::statements::{e3, joined, Inputs, Row, STATEMENTS};
use super::sweep::SweepSummary;
use super::{mkdir, pretty, read_json, write, Run};
use crate::loop_analysis::LoopReport;

/// One statement's verdict in paper.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RowResult {
    pub statement: String,
    pub measured: String,
    pub holds: Option<bool>,
}

/// paper.json: the measures and verdicts behind REPORT.md.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PaperSummary {
    pub quick: bool,
    /// The plant beyond the rigid model (2), in words.
    pub plant: String,
    pub pd: Measures,
    pub dsmc: Measures,
    pub rows: Vec<RowResult>,
}

/// Another step's result in `out`, if it is there and reads as its type
/// (else a warning: its rows of REPORT.md stay unmeasured).
fn optional<T: DeserializeOwned>(out: &Path, name: &str) -> Option<T> {
    let p = out.join(name);
    match p.is_file().then(|| read_json(&p)) {
        Some(Ok(v)) => Some(v),
        Some(Err(e)) => {
            eprintln!("rrr-lab: warning: {e}");
            None
        }
        None => {
            eprintln!(
                "rrr-lab: warning: {} is missing: its rows of REPORT.md stay unmeasured",
                p.display()
            );
            None
        }
    }
}

/// A Markdown table: the header, its rule, then one line per row.
fn md_table<const N: usize>(
    md: &mut String,
    header: [&str; N],
    rows: impl IntoIterator<Item = [String; N]>,
) {
    let _ = writeln!(md, "| {} |\n|{}", header.join(" | "), "---|".repeat(N));
    for r in rows {
        let _ = writeln!(md, "| {} |", r.join(" | "));
    }
}

fn verdict(h: Option<bool>) -> &'static str {
    match h {
        Some(true) => "yes",
        Some(false) => "**no**",
        None => "not measured",
    }
}

/// What the true plant has beyond the controller's rigid model (2), from
/// its config: the passive joints with the chain's modes at q0, and cogging.
fn plant_extras(cfg: &rrr_common::Config) -> String {
    let plant = rrr_plant_sim::Plant::new(cfg);
    let flex = &cfg.plant.flex;
    let joints = if flex.enabled && !flex.joint.is_empty() {
        let (theta, _) = plant.chain_state();
        let modes = plant.elastic().natural_frequencies_hz(&theta);
        format!(
            "passive joints {} (stiffness, damping and inertia in the config), whose chain has modes at {} Hz at q0 with the motors free",
            flex.joint
                .iter()
                .map(|j| format!("{} (about {:?}, after link {})", j.name, j.axis, j.after_link).to_lowercase())
                .collect::<Vec<_>>()
                .join(", "),
            modes.iter().map(|f| format!("{f:.1}")).collect::<Vec<_>>().join(" / ")
        )
    } else {
        "no flexibility (every passive joint locked: the rigid plant)".to_string()
    };
    let m = &cfg.plant.motor;
    let cogging = if m.cogging_amplitude.iter().any(|a| *a > 0.0) {
        format!(
            "motor cogging {} Nm at {} periods per revolution",
            joined(&m.cogging_amplitude, |a| format!("{a}")),
            joined(&m.cogging_periods, |n| format!("{n}"))
        )
    } else {
        "no cogging".to_string()
    };
    format!("{joints}; {cogging}")
}

/// PD vs DSMC (pd_vs_dsmc.png), REPORT.md and paper.json into `out`. With
/// `compare`, the paper.json of another reproduction (the rigid plant) is
/// set beside this one's, statement by statement.
pub fn report(
    pd_dir: &Path,
    dsmc_dir: &Path,
    out: &Path,
    quick: bool,
    compare: Option<&Path>,
) -> Result<Vec<PathBuf>, String> {
    let other: Option<PaperSummary> = compare
        .map(|dir| {
            let path = dir.join("paper.json");
            let text = std::fs::read_to_string(&path)
                .map_err(|e| format!("--compare: cannot read {}: {e}", path.display()))?;
            serde_json::from_str(&text)
                .map_err(|e| format!("--compare: {} is not a paper.json: {e}", path.display()))
        })
        .transpose()?;
    let (pd, dsmc) = (Run::load(pd_dir)?, Run::load(dsmc_dir)?);
    for r in [&pd, &dsmc] {
        if r.report.is_none() {
            return Err(format!(
                "{} holds no report.json: the supervisor did not finish",
                r.dir.display()
            ));
        }
    }
    let (mp, md) = (measure(&pd)?, measure(&dsmc)?);
    let extras = plant_extras(&dsmc.cfg);
    mkdir(out)?;
    let fig1: Option<Fig1Summary> = optional(out, "fig1.json");
    let frf: Option<FrfSummary> = optional(out, "frf.json");
    let sweep: Option<SweepSummary> = optional(out, "beta_sweep.json");
    let linear: Option<LoopReport> = std::fs::read_to_string(out.join("loop.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let inputs = Inputs {
        pd: &mp,
        dsmc: &md,
        cfg: &dsmc.cfg,
        extras: &extras,
        fig1: fig1.as_ref(),
        frf: frf.as_ref(),
        sweep: sweep.as_ref(),
        linear: linear.as_ref(),
    };
    let rows: Vec<Row> = STATEMENTS.iter().map(|s| s(&inputs)).collect();

    let cmp = out.join("pd_vs_dsmc.png");
    draw_pd_vs_dsmc(&pd, &dsmc, &cmp)?;

    let md_text = [
        intro(quick),
        statements_table(&rows, other.as_ref()),
        discussion(&rows),
        general_differences(&extras, dsmc.cfg.observer.zeta_var),
        runs_table(&mp, &md, frf.as_ref()),
        figures(),
    ]
    .concat();
    let report_md = out.join("REPORT.md");
    write(&report_md, &md_text)?;

    let summary = PaperSummary {
        quick,
        plant: extras.clone(),
        pd: mp.clone(),
        dsmc: md.clone(),
        rows: rows
            .iter()
            .map(|r| RowResult {
                statement: r.statement.into(),
                measured: r.measured.clone(),
                holds: r.holds,
            })
            .collect(),
    };
    let paper_json = out.join("paper.json");
    write(&paper_json, &pretty(&summary))?;
    Ok(vec![report_md, paper_json, cmp])
}

/// REPORT.md's title and what made it.
fn intro(quick: bool) -> String {
    let mut md = String::from(
        "# Reproduction of van der Zalm, Kostić, de Jager, CDC 2004: measured against the paper\n\n",
    );
    let _ = writeln!(
        md,
        "Made by `scripts/reproduce-paper.sh{}` from the runs in this directory. {}\n",
        if quick { " --quick" } else { "" },
        if quick {
            "**Quick mode:** a shortened reference (smaller distance, 1 s move, short dwells), a short identification run and fewer β values; the numbers are for testing the pipeline, not for comparison with the paper."
        } else {
            "Full experiment: every joint 2π rad in 3 s (Fig. 4)."
        }
    );
    md
}

/// How many statements hold, and the table of them (beside the
/// comparison's, if any).
fn statements_table(rows: &[Row], other: Option<&PaperSummary>) -> String {
    let mut md = String::new();
    let holds = rows.iter().filter(|r| r.holds == Some(true)).count();
    let _ = writeln!(md, "{holds} of {} statements hold.\n", rows.len());
    match other {
        None => md_table(
            &mut md,
            ["#", "Paper's statement", "Where", "Measured here", "Holds"],
            rows.iter().enumerate().map(|(n, r)| {
                [
                    (n + 1).to_string(),
                    r.statement.into(),
                    r.source.into(),
                    r.measured.clone(),
                    verdict(r.holds).into(),
                ]
            }),
        ),
        Some(o) => {
            let held = o.rows.iter().filter(|r| r.holds == Some(true)).count();
            let _ = writeln!(
                md,
                "Beside it, the same pipeline on the comparison plant ({}): {held} of {} hold.\n",
                o.plant,
                o.rows.len()
            );
            md_table(
                &mut md,
                [
                    "#",
                    "Paper's statement",
                    "Where",
                    "Measured here",
                    "Holds",
                    "Comparison plant: measured",
                    "Holds there",
                ],
                rows.iter().enumerate().map(|(n, r)| {
                    let c = o.rows.iter().find(|c| c.statement == r.statement);
                    [
                        (n + 1).to_string(),
                        r.statement.into(),
                        r.source.into(),
                        r.measured.clone(),
                        verdict(r.holds).into(),
                        c.map_or("n/a".into(), |c| c.measured.clone()),
                        verdict(c.and_then(|c| c.holds)).into(),
                    ]
                }),
            )
        }
    }
    md
}

/// One paragraph per statement.
fn discussion(rows: &[Row]) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "\n## Discussion\n");
    for (n, r) in rows.iter().enumerate() {
        let _ = writeln!(
            md,
            "{}. **{}** ({}). {}\n",
            n + 1,
            r.statement,
            verdict(r.holds).trim_matches('*'),
            r.discussion
        );
    }
    md
}

/// What differs from the paper's set-up whatever the statement.
fn general_differences(extras: &str, zeta_var: f64) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "## General differences from the paper's set-up\n");
    for s in [
        "Robot parameters: Table I's kinematics are the paper's; the inertial and friction parameters of the real robot are not public, ours are a physically consistent substitute (config/default.toml). The plant's friction is 10 % above the controller's model.",
        &format!("The true plant: {extras}, all fitted to what the paper reports, not identified on hardware (config/default.toml; config/rigid.toml locks them). No amplifier dynamics."),
        &format!("Observer: ζ_var = {:.0e} (rad/s³)² (the paper gives no value; config/default.toml).", zeta_var),
        "Eq. (17) with the speed term λp·ē̇ (only that form gives the gains (21b)); sgn(q̇) of the plant's friction is tanh(q̇/5 mrad/s).",
        "FRF: identified in simulation during a slow move (a multisine of `excitation_rms` on q_r of every joint), from the excitation-referenced spectra; the paper averaged FRFs over postures of the real robot.",
    ] {
        let _ = writeln!(md, "* {s}");
    }
    md
}

/// The two runs, and the identification behind Fig. 3.
fn runs_table(pd: &Measures, dsmc: &Measures, frf: Option<&FrfSummary>) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "\n## Runs\n");
    md_table(
        &mut md,
        [
            "run",
            "mode",
            "samples",
            "deadline misses",
            "max\\|e\\| [rad]",
            "max\\|ē\\| [rad]",
            "peak \\|τ\\| [Nm]",
        ],
        [("PD, eq. (24)", pd), ("DSMC, λp = 5, λd = 1, ρ = 0", dsmc)].map(|(name, m)| {
            [
                format!("{name} ({})", m.label),
                m.mode.clone(),
                m.samples.to_string(),
                m.deadline_misses.to_string(),
                joined(&m.max_e, e3),
                joined(&m.max_e_bar, e3),
                joined(&m.peak_tau, |v| format!("{v:.1}")),
            ]
        }),
    );
    if let Some(f) = frf {
        let _ = writeln!(
            md,
            "\nIdentification ({}): joint {}, {} segments of {} samples between t = {} s, excitation {} rad rms; sensitivity from κp = {:.1} 1/s², κd = {:.1} 1/s.",
            f.run,
            f.joint,
            f.segments,
            f.segment_samples,
            f.analysed_seconds.map(|t| format!("{t:.2}")).join(" and "),
            // As serde_json writes a number (1e-5, not 0.00001).
            serde_json::to_string(&f.excitation_rms_rad).unwrap_or_default(),
            f.kappa_p,
            f.kappa_d,
        );
    }
    md
}

/// The list of figures.
fn figures() -> String {
    let mut md = String::new();
    let _ = writeln!(md, "\n## Figures\n");
    for (file, what) in [
        (
            "fig1.png",
            "Fig. 1: κp, κd, 2√κp against β (data: fig1.csv)",
        ),
        (
            "fig3.png",
            "Fig. 3: FRF of joint 1, actual and ideal (data: frf.csv)",
        ),
        (
            "sensitivity.png",
            "sensitivity S = 1/(1 + L) of joint 1 (data: sensitivity.csv)",
        ),
        ("fig4.png", "Fig. 4: the reference motion"),
        ("fig5.png", "Fig. 5: DSMC errors and their CPS"),
        (
            "fig6.png",
            "Fig. 6: DSMC torques and s_i with the bounds of S^rs",
        ),
        ("pd_vs_dsmc.png", "PD (eq. 24) and DSMC errors side by side"),
        (
            "beta_sweep.png",
            "max|e| and share inside S^rs against β (data: beta_sweep.csv)",
        ),
    ] {
        let _ = writeln!(md, "* `{file}`: {what}");
    }
    md
}

/// REPORT.md's "Beyond the paper": the laws compared (`rrr-lab compare`
/// into `laws`, its compare.json rendered again one heading level down),
/// or None if the comparison did not run.
pub fn beyond_the_paper(laws: &Path) -> Result<Option<String>, String> {
    let json = laws.join("compare.json");
    if !json.is_file() {
        return Ok(None);
    }
    let c: crate::compare::types::Compare = super::read_json(&json)?;
    let body = crate::compare::render::compare_md(&c);
    let mut md = String::from(
        "\n## Beyond the paper\n\nThe paper's DSMC beside the other registered control laws on the same plant (`rrr-lab compare`, into laws/; the joint-1 errors and their cumulative power spectra in compare.png).\n",
    );
    for line in body.lines().skip(1) {
        md.push_str(match line.starts_with("## ") {
            true => "#",
            false => "",
        });
        md.push_str(line);
        md.push('\n');
    }
    Ok(Some(md))
}
