//! `rrr-lab paper …`: the figures and the report of the paper's
//! reproduction (issue 7), from run directories the trio wrote.
//! `scripts/reproduce-paper.sh` runs the experiments and calls these:
//!
//! * `paper fig1 --out DIR [--gains F]`: Fig. 1, κp, κd of eq. (21b) and
//!   2√κp against β (fig1.png, fig1.csv, fig1.json).
//! * `paper frf --run DIR --gains F --out DIR [--joint 1]`: Fig. 3, the FRF of
//!   a joint identified from closed-loop data (section III), and the
//!   sensitivity of section IV (fig3.png, sensitivity.png, frf.csv,
//!   sensitivity.csv, frf.json).
//! * `paper sweep --runs DIR… --out DIR`: max|e| and the share inside S^rs
//!   against β = λp/λd (subsection II.D, section IV) (beta_sweep.png, .csv, .json).
//! * `paper fig6 --run DIR --out DIR`: Fig. 6, torques and s_i in S^rs.
//! * `paper report --pd DIR --dsmc DIR --out DIR`: PD vs DSMC,
//!   the oscillation and chattering measures, and REPORT.md: the paper's
//!   statements beside the measured values.

pub mod report;
pub mod reproduce;
pub mod spectral;

use rrr_common::cli::{CmdResult, OrFail};
use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::csv::Table;
use crate::welch::{peak_of, Peak};
use plotters::prelude::SeriesLabelPosition;
use realfft::num_complex::Complex64 as C64;
use rrr_common::config::ReferenceConfig;
use rrr_common::run_report::Report;
use rrr_common::{Config, Reference};
use serde_json::{json, Value};

use crate::chart::{self, Layout, Line, Panel, BLUE, GREEN, GREY, JOINT, ORANGE, PURPLE, RED};
use spectral::{Detrend, ObserverPd, Spectra, Window};

/// An FRF line is used where the coherence from the excitation r to u, or
/// to q̄, reaches these (below, the loop's own disturbances swamp it).
/// Statement 11's band where the FRF must follow the double integrator [Hz].
const RIGID_BAND_HZ: f64 = 15.0;
const RELIABLE_R_U: f64 = 0.1;
const RELIABLE_R_Q: f64 = 0.5;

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
        PaperCmd::Fig1 { out, gains, ts } => fig1(&out, gains.as_deref(), ts),
        PaperCmd::Frf {
            run,
            gains,
            out,
            joint,
            min_speed,
        } => frf(&run, &gains, &out, joint, min_speed),
        PaperCmd::Sweep { runs, out } => sweep(&runs, &out),
        PaperCmd::Fig6 { run, out } => report::fig6(&run, &out),
        PaperCmd::Report {
            pd,
            dsmc,
            out,
            quick,
            compare,
        } => report::report(&pd, &dsmc, &out, quick, compare.as_deref()),
        PaperCmd::Reproduce { args } => return reproduce::main(&args),
    };
    res.or_bad_input()?
        .iter()
        .for_each(|f| println!("{}", f.display()));
    Ok(())
}

// ---------------------------------------------------------------- helpers

use rrr_controller::dsmc::{critical_damping_beta, equivalent_pd};

pub(crate) fn write(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

pub(crate) fn mkdir(dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir)
        .map_err(|e| format!("--out {}: cannot create directory: {e}", dir.display()))
}

pub(crate) fn read_json(path: &Path) -> Result<Value, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: not JSON: {e}", path.display()))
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
            .map_or((self.cfg.timing.mode, self.cfg.controller.law), |r| {
                (r.run.mode, r.run.controller)
            });
        format!("run {}: {}, {}", self.name, mode.name(), law.name())
    }
}

// ---------------------------------------------------------------- Fig. 1

/// Fig. 1: κp, κd (eq. 21b) and 2√κp against β at Ts = `ts`, three panels
/// as in the paper: the whole range (log axes), 0 ≤ β ≤ 1.5, and the
/// crossing κd = 2√κp at β = (√2 − 1)/Ts ≈ 414.
pub fn fig1(out: &Path, gains: Option<&Path>, ts: f64) -> Result<Vec<PathBuf>, String> {
    if !(ts.is_finite() && ts > 0.0) {
        return Err(format!("--ts {ts}: must be a positive number of seconds"));
    }
    mkdir(out)?;
    let cross = critical_damping_beta(ts);
    let mut betas: Vec<f64> = (0..=150).map(|i| i as f64 * 0.01).collect();
    betas.extend((0..=400).map(|j| 10f64.powf(-2.0 + 6.0 * j as f64 / 400.0)));
    betas.extend((0..=250).map(|j| cross * (0.7 + 0.6 * j as f64 / 250.0)));
    betas.push(cross);
    // The controller's own table, checked against the closed form.
    let mut controller_crossing = None;
    if let Some(path) = gains {
        let g = read_json(path)?;
        let rows = g["rows"]
            .as_array()
            .ok_or_else(|| format!("{}: no \"rows\" array", path.display()))?;
        for (n, r) in rows.iter().enumerate() {
            let get = |k: &str| {
                r[k].as_f64()
                    .ok_or_else(|| format!("{}: rows[{n}].{k} is not a number", path.display()))
            };
            let (beta, kp, kd) = (get("beta")?, get("kappa_p")?, get("kappa_d")?);
            let (ep, ed) = equivalent_pd(beta, ts);
            if (kp - ep).abs() > 1e-9 * ep.abs().max(1.0)
                || (kd - ed).abs() > 1e-9 * ed.abs().max(1.0)
            {
                return Err(format!(
                    "{}: rows[{n}] (β = {beta}) differs from eq. (21b) at Ts = {ts} s",
                    path.display()
                ));
            }
            betas.push(beta);
        }
        let c = g["crossing_beta"]
            .as_f64()
            .ok_or_else(|| format!("{}: no crossing_beta", path.display()))?;
        if (c - cross).abs() > 1e-6 * cross {
            return Err(format!(
                "{}: crossing_beta {c} differs from (√2 − 1)/Ts = {cross}",
                path.display()
            ));
        }
        controller_crossing = Some(c);
    }
    betas.retain(|b| b.is_finite() && *b >= 0.0);
    betas.sort_by(f64::total_cmp);
    betas.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * b.abs().max(1e-12));
    let rows: Vec<(f64, f64, f64, f64)> = betas
        .iter()
        .map(|&b| {
            let (kp, kd) = equivalent_pd(b, ts);
            (b, kp, kd, 2.0 * kp.sqrt())
        })
        .collect();
    let mut csv = String::from("beta,kappa_p,kappa_d,two_sqrt_kappa_p\n");
    for (b, kp, kd, c) in &rows {
        let _ = writeln!(csv, "{b:?},{kp:?},{kd:?},{c:?}");
    }
    // The crossing from the table itself: the sign change of κd − 2√κp.
    let data_crossing = rows.windows(2).find_map(|w| {
        let (d0, d1) = (w[0].2 - w[0].3, w[1].2 - w[1].3);
        (d0 > 0.0 && d1 <= 0.0).then(|| w[0].0 + (w[1].0 - w[0].0) * d0 / (d0 - d1))
    });
    let below_one = rows
        .iter()
        .filter(|r| r.0 > 0.0 && r.0 < 1.0)
        .all(|r| r.1 < r.2);
    let summary = json!({
        "Ts": ts,
        "crossing_beta": cross,
        "crossing_beta_from_table": data_crossing,
        "crossing_beta_controller": controller_crossing,
        "kappa_p_below_kappa_d_for_beta_below_1": below_one,
        "kappa_d_above_two_sqrt_kappa_p_below_crossing": rows.iter().filter(|r| r.0 < cross * 0.999).all(|r| r.2 > r.3),
        "rows": rows.len(),
    });
    let (csv_path, json_path, png) = (
        out.join("fig1.csv"),
        out.join("fig1.json"),
        out.join("fig1.png"),
    );
    write(&csv_path, &csv)?;
    write(&json_path, &pretty(&summary))?;

    let series = |lo: f64, hi: f64| -> [Vec<(f64, f64)>; 3] {
        let sel: Vec<_> = rows.iter().filter(|r| r.0 >= lo && r.0 <= hi).collect();
        [
            sel.iter().map(|r| (r.0, r.1)).collect(),
            sel.iter().map(|r| (r.0, r.2)).collect(),
            sel.iter().map(|r| (r.0, r.3)).collect(),
        ]
    };
    let lines = |s: [Vec<(f64, f64)>; 3]| {
        let [p, d, c] = s;
        vec![
            Line::new("κp (solid), eq. (21b)", p, BLUE, 2),
            Line::new("κd (dashed), eq. (21b)", d, RED, 2).dashed(),
            Line::new("2√κp (dotted: relative damping 1)", c, GREEN, 2).dotted(),
        ]
    };
    let mut top = Panel::new(
        "whole range (log axes)",
        "β = λp/λd [1/s]",
        "gain [1/s², 1/s]",
    )
    .log_x()
    .log_y()
    .x(1e-2, 1e4);
    top.lines = lines(series(1e-2, 1e4));
    top.legend = Some(SeriesLabelPosition::UpperLeft);
    let mut mid = Panel::new(
        "zoom: 0 ≤ β ≤ 1.5 (κp < κd for β < 1)",
        "β = λp/λd [1/s]",
        "gain [1/s², 1/s]",
    )
    .x(0.0, 1.5);
    mid.lines = lines(series(0.0, 1.5));
    mid.lines
        .push(Line::unlabelled(vec![(1.0, 0.0), (1.0, 1600.0)], GREY, 1).dashed());
    mid.legend = Some(SeriesLabelPosition::UpperLeft);
    let (lo, hi) = (cross * 0.7, cross * 1.3);
    let mut bottom = Panel::new(
        format!("zoom at the crossing κd = 2√κp: β = (√2 − 1)/Ts = {cross:.2}"),
        "β = λp/λd [1/s]",
        "gain [1/s]",
    )
    .x(lo, hi);
    let [_, d, c] = series(lo, hi);
    bottom.lines = vec![
        Line::new("κd (dashed)", d, RED, 2).dashed(),
        Line::new("2√κp (dotted)", c, GREEN, 2).dotted(),
    ];
    let (_, kd_x) = equivalent_pd(cross, ts);
    bottom.lines.push(Line::new(
        format!("crossing β = {cross:.2}, κd = {kd_x:.1} 1/s"),
        vec![(cross, kd_x * 0.97), (cross, kd_x * 1.03)],
        GREY,
        2,
    ));
    bottom.legend = Some(SeriesLabelPosition::UpperLeft);
    chart::figure(
        &png,
        (1100, 1300),
        &format!(
            "Fig. 1: equivalent PD gains of the DSMC, eq. (21b), Ts = {} ms",
            ts * 1e3
        ),
        Layout::Grid(3, 1),
        &[top, mid, bottom],
    )?;
    Ok(vec![png, csv_path, json_path])
}

// ---------------------------------------------------------------- Fig. 3

fn peak_json(p: &Option<Peak>, unit: &str) -> Value {
    match p {
        Some(p) => json!({ "f_hz": p.f, "value": p.value, "unit": unit }),
        None => Value::Null,
    }
}

/// Fig. 3 (section III): the FRF of joint `joint` (1-based) from the
/// closed-loop identification run in `run`. Excitation
/// u_i(k) = q̈_r,i(k) + u*_i(k) (eq. 5), response q̄_i(k) = q_r,i(k) + ē_i(k) (eq. 13); the
/// known motion (q_r without the multisine, and its q̈) is subtracted from
/// both, which leaves q̈ = u + v of eq. (3) unchanged. Segments of one
/// multisine period, rectangular window, within the part of the move where
/// the reference speed is at least `min_speed` of its peak.
///
/// Estimates: H1 = S_uq̄/S_uu (the textbook estimate, biased towards −1/C
/// where the loop's own disturbances dominate u), and the excitation-
/// referenced S_rq̄/S_ru with r the multisine on q_r (unbiased in closed
/// loop); the same for the encoder output y_i (eq. 10, p samples late).
///
/// Sensitivity (section IV) S = 1/(1 + L), three ways:
/// * S_obs: L = K(e^{jωTs})·P_y, K the equivalent PD (21) at λp = 5 acting
///   on the observer's (13) states, from y(k) − q_r(k−p): the loop as it
///   runs inside S^rs (u* = −κp ē − κd ē̇);
/// * S_meas: from the excitation-to-u response alone, S = G_ru/(−ω² + K·e^{−jωpTs}),
///   G_ru = S_ru/S_rr (the loop u = q̈_r − K(y − z^{−p} q_r) gives
///   u = S·(q̈_r + K z^{−p} q_r)); it equals S_obs exactly when the controller
///   is the linear K, so their agreement checks that no switching took place;
/// * S_pd: L = C(e^{jωTs})·P_q̄ with C = κp + κd(1 − e^{−jωTs})/Ts, the
///   paper's recipe taken literally (PD on q̄, backward-difference ē̇), which
///   ignores that ē̇ comes from the observer's model, not from q̄.
pub fn frf(
    run_dir: &Path,
    gains: &Path,
    out: &Path,
    joint: usize,
    min_speed: f64,
) -> Result<Vec<PathBuf>, String> {
    if !(1..=3).contains(&joint) {
        return Err(format!("--joint {joint}: must be 1, 2 or 3"));
    }
    if !(min_speed.is_finite() && (0.0..1.0).contains(&min_speed)) {
        return Err(format!("--min-speed {min_speed}: must be in [0, 1)"));
    }
    let i = joint - 1;
    let run = Run::load(run_dir)?;
    let cfg = &run.cfg;
    let ts = cfg.timing.ts;
    let fs = 1.0 / ts;
    let rc = &cfg.reference;
    if rc.excitation_rms <= 0.0 {
        return Err(format!(
            "{}: reference.excitation_rms = 0: the run has no identification excitation",
            run_dir.display()
        ));
    }
    let period_f = fs / rc.excitation_min_hz;
    let period = period_f.round() as usize;
    if (period_f - period as f64).abs() > 1e-6 * period_f || period < 8 {
        return Err(format!("reference.excitation_min_hz = {} Hz: fs/f0 = {period_f} is not a whole number of samples >= 8", rc.excitation_min_hz));
    }
    let lines =
        ((rc.excitation_max_hz / rc.excitation_min_hz).floor() as usize).min((period - 1) / 2);
    if lines == 0 {
        return Err("the excitation has no line below fs/2".into());
    }
    // The gains of this run's controller.
    let g = read_json(gains)?;
    let gj = &g["joints"][i];
    let num = |k: &str| {
        gj[k]
            .as_f64()
            .ok_or_else(|| format!("{}: joints[{i}].{k} is not a number", gains.display()))
    };
    let (kappa_p, kappa_d, beta) = (num("kappa_p")?, num("kappa_d")?, num("beta")?);
    let p_obs = gj["p"]
        .as_u64()
        .ok_or_else(|| format!("{}: joints[{i}].p is missing", gains.display()))?
        as usize;
    let gain: Vec<f64> = gj["observer_gain"]
        .as_array()
        .ok_or_else(|| format!("{}: joints[{i}].observer_gain is missing", gains.display()))?
        .iter()
        .map(|v| {
            v.as_f64()
                .ok_or_else(|| format!("{}: observer_gain holds a non-number", gains.display()))
        })
        .collect::<Result<_, _>>()?;
    let ts_gains = g["Ts"].as_f64().unwrap_or(ts);
    if (ts_gains - ts).abs() > 1e-12 {
        return Err(format!(
            "{}: Ts = {ts_gains} s, the run's is {ts} s",
            gains.display()
        ));
    }
    let law = ObserverPd::new(p_obs, ts, gain, kappa_p, kappa_d)?;

    // Signals around the trajectory.
    let full = Reference::from_config(rc);
    let motion = Reference::from_config(&ReferenceConfig {
        excitation_rms: 0.0,
        ..rc.clone()
    });
    let p_plant = cfg.plant.delay_samples as f64;
    let (t, q_r, u_star, e_bar, y) = (
        run.traj.col("t")?,
        run.traj.joint("q_r", i)?,
        run.traj.joint("u_star", i)?,
        run.traj.joint("e_bar", i)?,
        run.traj.joint("y", i)?,
    );
    let n = t.len();
    let speeds: Vec<f64> = t.iter().map(|&t| motion.at(t).qd[i].abs()).collect();
    let vmax = speeds.iter().copied().fold(0.0, f64::max);
    let usable = |k: usize| -> bool {
        [q_r[k], u_star[k], e_bar[k], y[k]]
            .iter()
            .all(|v| v.is_finite())
            && (vmax == 0.0 || speeds[k] >= min_speed * vmax)
    };
    // The longest usable stretch; without motion, all but the first period (transient).
    let (mut best, mut cur) = ((0usize, 0usize), None::<usize>);
    for k in 0..=n {
        let ok = k < n && usable(k) && (vmax > 0.0 || k >= period);
        match (ok, cur) {
            (true, None) => cur = Some(k),
            (false, Some(s)) => {
                if k - s > best.1 - best.0 {
                    best = (s, k);
                }
                cur = None;
            }
            _ => {}
        }
    }
    let segments = (best.1 - best.0) / period;
    if segments < 2 {
        return Err(format!(
            "{}: only {} samples where joint {joint} moves at >= {min_speed} of its peak speed: fewer than two excitation periods of {period}",
            run_dir.display(),
            best.1 - best.0
        ));
    }
    let (k0, k1) = (best.0, best.0 + segments * period);
    let (mut r, mut u, mut qbar, mut ym) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut worst_ref = 0.0f64;
    for k in k0..k1 {
        let (rf, rm) = (full.at(t[k]), motion.at(t[k]));
        worst_ref = worst_ref.max((rf.q[i] - q_r[k]).abs());
        r.push(rf.q[i] - rm.q[i]);
        u.push(u_star[k] + rf.qdd[i] - rm.qdd[i]);
        qbar.push(q_r[k] + e_bar[k] - rm.q[i]);
        ym.push(y[k] - motion.at(t[k] - p_plant * ts).q[i]);
    }
    if worst_ref > 1e-9 {
        return Err(format!("{}: the recorded q_r differs from the config's reference by {worst_ref:.2e} rad (a controlled stop?)", run_dir.display()));
    }
    let spec = Spectra::new(
        &[&r, &u, &qbar, &ym],
        fs,
        period,
        period,
        Window::Rect,
        Detrend::SegmentMean,
    )?;
    let (p_q, p_y, h1) = (
        spec.referenced(0, 1, 2),
        spec.referenced(0, 1, 3),
        spec.h1(1, 2),
    );
    let (coh_ru, coh_rq, coh_uq) = (
        spec.coherence(0, 1),
        spec.coherence(0, 2),
        spec.coherence(1, 2),
    );
    let g_ru: Vec<C64> = spec
        .cross(0, 1)
        .iter()
        .zip(spec.auto(0))
        .map(|(ru, rr)| ru / rr)
        .collect();
    let bins: Vec<usize> = (1..=lines).collect();
    let f: Vec<f64> = bins.iter().map(|&m| spec.freq[m]).collect();
    let at = |v: &[C64]| -> Vec<C64> { bins.iter().map(|&m| v[m]).collect() };
    let (pq, py, h1) = (at(&p_q), at(&p_y), at(&h1));
    let atr = |v: &[f64]| -> Vec<f64> { bins.iter().map(|&m| v[m]).collect() };
    let (coh_ru, coh_rq, coh_uq) = (atr(&coh_ru), atr(&coh_rq), atr(&coh_uq));
    let g_ru = at(&g_ru);
    let one = C64::new(1.0, 0.0);
    let mut s_obs = Vec::new();
    let mut s_meas = Vec::new();
    let mut s_pd = Vec::new();
    for (j, &fj) in f.iter().enumerate() {
        let k = law.k_eff(fj)?;
        let w = 2.0 * PI * fj;
        s_obs.push((one / (one + k * py[j])).norm());
        s_meas.push(
            (g_ru[j] / (C64::new(-w * w, 0.0) + k * C64::from_polar(1.0, -w * p_obs as f64 * ts)))
                .norm(),
        );
        s_pd.push((one / (one + spectral::pd_backward(kappa_p, kappa_d, ts, fj) * pq[j])).norm());
    }
    // Relative to the ideal 1/(jω)².
    let rel = |v: &[C64]| -> Vec<f64> {
        v.iter()
            .zip(&f)
            .map(|(h, &fj)| h.norm() / spectral::double_integrator(fj).norm())
            .collect()
    };
    // Lines where the excitation reached the loop: enough coherence from r
    // to u, or to q̄ (at the resonance u itself is small). The others are
    // kept in frf.csv but neither drawn nor searched.
    let reliable: Vec<bool> = (0..f.len())
        .map(|j| coh_ru[j] >= RELIABLE_R_U || coh_rq[j] >= RELIABLE_R_Q)
        .collect();
    let mask = |v: Vec<f64>| -> Vec<f64> {
        v.into_iter()
            .zip(&reliable)
            .map(|(x, &ok)| if ok { x } else { f64::NAN })
            .collect()
    };
    let (rel_q, rel_y) = (mask(rel(&pq)), mask(rel(&py)));
    let (s_obs_m, s_meas_m, s_pd_m) = (
        mask(s_obs.clone()),
        mask(s_meas.clone()),
        mask(s_pd.clone()),
    );
    let f_max = f.last().copied().unwrap_or(0.0);
    let resonance = peak_of(&f, &rel_q, 5.0, 60.0_f64.min(f_max), true);
    let antiresonance = resonance
        .as_ref()
        .and_then(|res| peak_of(&f, &rel_q, 5.0, res.f, false));
    let hi_band: Vec<usize> = (0..f.len())
        .filter(|&j| f[j] >= 0.5 * f_max && reliable[j])
        .collect();
    let pick = |v: &[C64]| -> (Vec<f64>, Vec<C64>) {
        (
            hi_band.iter().map(|&j| f[j]).collect(),
            hi_band.iter().map(|&j| v[j]).collect(),
        )
    };
    let (fy, hy) = pick(&py);
    let (fq, hq) = pick(&pq);
    let delay_y = spectral::delay_samples(&fy, &hy, ts);
    let delay_q = spectral::delay_samples(&fq, &hq, ts);
    let gain_above = hi_band.iter().map(|&j| rel_y[j]).sum::<f64>() / hi_band.len().max(1) as f64;
    let peaks = [
        ("S_obs", &s_obs_m),
        ("S_meas", &s_meas_m),
        ("S_pd", &s_pd_m),
    ]
    .map(|(k, v)| (k, peak_of(&f, v, 0.0, f64::INFINITY, true)));
    let s20 = |v: &[f64]| peak_of(&f, v, 15.0, 25.0, true);
    let reliable_lines = reliable.iter().filter(|r| **r).count();
    // Statement 11's "rigid-body dynamics dominate": the worst deviation
    // from the double integrator on the reliable lines up to 15 Hz.
    let band_db: Vec<f64> = (0..f.len())
        .filter(|&j| f[j] <= RIGID_BAND_HZ && rel_q[j].is_finite())
        .map(|j| (20.0 * rel_q[j].log10()).abs())
        .collect();

    mkdir(out)?;
    // frf.csv and sensitivity.csv
    let mut csv = String::from(
        "f_hz,mag_qbar,phase_qbar_deg,mag_y,phase_y_deg,mag_h1_qbar,phase_h1_qbar_deg,mag_ideal,coherence_r_u,coherence_r_qbar,coherence_u_qbar,reliable\n",
    );
    let ph = |h: C64| spectral::wrap_deg(h.arg().to_degrees(), -315.0);
    for j in 0..f.len() {
        let _ = writeln!(
            csv,
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{}",
            f[j],
            pq[j].norm(),
            ph(pq[j]),
            py[j].norm(),
            ph(py[j]),
            h1[j].norm(),
            ph(h1[j]),
            spectral::double_integrator(f[j]).norm(),
            coh_ru[j],
            coh_rq[j],
            coh_uq[j],
            reliable[j] as u8
        );
    }
    let mut scsv = String::from("f_hz,abs_S_obs,abs_S_meas,abs_S_pd\n");
    for j in 0..f.len() {
        let _ = writeln!(
            scsv,
            "{:?},{:?},{:?},{:?}",
            f[j], s_obs[j], s_meas[j], s_pd[j]
        );
    }
    let summary = json!({
        "run": run.label(),
        "joint": joint,
        "segments": segments,
        "segment_samples": period,
        "window": "rectangular, one excitation period per segment, no overlap",
        "analysed_seconds": [t[k0], t[k1 - 1]],
        "min_speed_share": min_speed,
        "excitation_rms_rad": rc.excitation_rms,
        "lines": lines,
        "reliable_lines": reliable_lines,
        "reliable_rule": format!("coherence r→u >= {RELIABLE_R_U} or r→q̄ >= {RELIABLE_R_Q}"),
        "resonance": peak_json(&resonance, "|P|·ω² (1 = ideal double integrator)"),
        "antiresonance": peak_json(&antiresonance, "|P|·ω²"),
        "gain_above_half_band": gain_above,
        "rigid_band": {
            "up_to_hz": RIGID_BAND_HZ,
            "reliable_lines": band_db.len(),
            "worst_db": band_db.iter().copied().reduce(f64::max),
        },
        "delay_samples_y": delay_y,
        "delay_samples_qbar": delay_q,
        "delay_band_hz": [0.5 * f_max, f_max],
        "beta": beta, "kappa_p": kappa_p, "kappa_d": kappa_d, "observer_p": p_obs,
        "sensitivity": {
            "S_obs": peak_json(&peaks[0].1, "|S|"),
            "S_meas": peak_json(&peaks[1].1, "|S|"),
            "S_pd": peak_json(&peaks[2].1, "|S|"),
            "S_obs_15_25_hz": peak_json(&s20(&s_obs), "|S|"),
            "S_meas_15_25_hz": peak_json(&s20(&s_meas), "|S|"),
        },
        "median_coherence_r_u": median(&coh_ru),
        "median_coherence_u_qbar": median(&coh_uq),
    });
    let paths = [
        out.join("frf.csv"),
        out.join("sensitivity.csv"),
        out.join("frf.json"),
        out.join("fig3.png"),
        out.join("sensitivity.png"),
    ];
    write(&paths[0], &csv)?;
    write(&paths[1], &scsv)?;
    write(&paths[2], &pretty(&summary))?;

    // Fig. 3
    let pts = |v: &[f64]| -> Vec<(f64, f64)> { f.iter().copied().zip(v.iter().copied()).collect() };
    let mags = |v: &[C64]| -> Vec<f64> { mask(v.iter().map(|h| h.norm()).collect()) };
    let phases = |v: &[C64]| -> Vec<f64> { mask(v.iter().map(|h| ph(*h)).collect()) };
    let raw_mags = |v: &[C64]| -> Vec<f64> { v.iter().map(|h| h.norm()).collect() };
    let raw_phases = |v: &[C64]| -> Vec<f64> { v.iter().map(|h| ph(*h)).collect() };
    let ideal: Vec<f64> = f
        .iter()
        .map(|&x| spectral::double_integrator(x).norm())
        .collect();
    let res_txt = resonance.as_ref().map_or("no resonance found".into(), |r| {
        format!("resonance {:.0} Hz", r.f)
    });
    let anti_txt = antiresonance
        .as_ref()
        .map_or(String::new(), |a| format!(", anti-resonance {:.0} Hz", a.f));
    let mut mag = Panel::new(
        format!(
            "magnitude: {res_txt}{anti_txt}; above {:.0} Hz {:.2}× the ideal",
            0.5 * f_max,
            gain_above
        ),
        "f [Hz]",
        "|P| [rad/(rad/s²)]",
    )
    .log_x()
    .log_y()
    .legend(SeriesLabelPosition::LowerLeft);
    mag.lines.push(Line::new(
        "u → q̄ (eq. 13), referenced to the excitation (actual, thick)",
        pts(&mags(&pq)),
        BLUE,
        3,
    ));
    mag.lines.push(Line::new(
        "u → y (encoder, p samples late), referenced",
        pts(&mags(&py)),
        ORANGE,
        1,
    ));
    mag.lines.push(
        Line::new(
            "u → q̄, H1 = S_uq̄/S_uu (biased by the feedback)",
            pts(&raw_mags(&h1)),
            GREY,
            1,
        )
        .dashed(),
    );
    mag.lines.push(Line::new(
        "ideal double integrator 1/(jω)² (thin)",
        pts(&ideal),
        RED,
        1,
    ));
    let dtxt = |d: Option<f64>| d.map_or("n/a".into(), |d| format!("{d:.2}"));
    let mut phase = Panel::new(
        format!(
            "phase: lag behind −180° fits {} Ts for y, {} Ts for q̄ (p = {} + ½ sample of zero-order hold)",
            dtxt(delay_y),
            dtxt(delay_q),
            cfg.plant.delay_samples
        ),
        "f [Hz]",
        "phase [deg]",
    )
    .log_x()
    .y(-330.0, 60.0)
    .legend(SeriesLabelPosition::LowerLeft);
    phase
        .lines
        .push(Line::new("u → q̄, referenced", pts(&phases(&pq)), BLUE, 3));
    phase
        .lines
        .push(Line::new("u → y, referenced", pts(&phases(&py)), ORANGE, 1));
    phase
        .lines
        .push(Line::new("u → q̄, H1", pts(&raw_phases(&h1)), GREY, 1).dashed());
    phase.lines.push(Line::new(
        "ideal: −180°",
        vec![(f[0], -180.0), (f_max, -180.0)],
        RED,
        1,
    ));
    let d_exp: Vec<f64> = f
        .iter()
        .map(|&x| -180.0 - 360.0 * x * ts * (cfg.plant.delay_samples as f64 + 0.5))
        .collect();
    phase.lines.push(
        Line::new(
            format!("−180° − ω(p + ½)Ts, p = {}", cfg.plant.delay_samples),
            pts(&d_exp),
            PURPLE,
            1,
        )
        .dashed(),
    );
    let mut coh = Panel::new(
        format!(
            "coherence ({segments} periods of {period} samples averaged); {reliable_lines} of {lines} lines drawn above (γ² r→u ≥ {RELIABLE_R_U} or r→q̄ ≥ {RELIABLE_R_Q})"
        ),
        "f [Hz]",
        "γ² [-]",
    )
        .log_x()
        .y(0.0, 1.05)
        .legend(SeriesLabelPosition::LowerRight);
    coh.lines.push(Line::new(
        "r → u (excitation to feedback action)",
        pts(&coh_ru),
        BLUE,
        2,
    ));
    coh.lines.push(Line::new("r → q̄", pts(&coh_rq), ORANGE, 1));
    coh.lines
        .push(Line::new("u → q̄ (of H1)", pts(&coh_uq), GREY, 1).dashed());
    chart::figure(
        &paths[3],
        (1200, 1300),
        &format!(
            "Fig. 3: FRF of joint {joint}, actual and ideal dynamics ({})",
            run.label()
        ),
        Layout::Grid(3, 1),
        &[mag, phase, coh],
    )?;

    // Sensitivity
    let db = |v: &[f64]| -> Vec<(f64, f64)> {
        f.iter()
            .zip(v)
            .map(|(&x, &s)| (x, 20.0 * s.log10()))
            .collect()
    };
    let ptxt = |p: &Option<Peak>| {
        p.as_ref().map_or("n/a".into(), |p| {
            format!(
                "peak {:.2} ({:+.1} dB) at {:.0} Hz",
                p.value,
                20.0 * p.value.log10(),
                p.f
            )
        })
    };
    let mut sp = Panel::new(
        format!("S = 1/(1 + L), equivalent PD (21) at β = {beta}: κp = {kappa_p:.1} 1/s², κd = {kappa_d:.1} 1/s"),
        "f [Hz]",
        "|S| [dB]",
    )
    .log_x()
    .legend(SeriesLabelPosition::LowerRight);
    sp.lines.push(Line::new(
        format!(
            "S_obs: PD (21) on the observer's (13) states, FRF u → y; {}",
            ptxt(&peaks[0].1)
        ),
        db(&s_obs_m),
        BLUE,
        3,
    ));
    sp.lines.push(
        Line::new(
            format!(
                "S measured in closed loop, G_ru/(−ω² + K z^−p); {}",
                ptxt(&peaks[1].1)
            ),
            db(&s_meas_m),
            ORANGE,
            1,
        )
        .dots(),
    );
    sp.lines.push(
        Line::new(
            format!(
                "S_pd: C = κp + κd(1 − z⁻¹)/Ts on the FRF u → q̄ (Fig. 3); {}",
                ptxt(&peaks[2].1)
            ),
            db(&s_pd_m),
            GREY,
            1,
        )
        .dashed(),
    );
    sp.lines
        .push(Line::new("0 dB", vec![(f[0], 0.0), (f_max, 0.0)], RED, 1));
    chart::figure(
        &paths[4],
        (1200, 700),
        &format!(
            "Sensitivity of joint {joint} (section IV) ({})",
            run.label()
        ),
        Layout::Grid(1, 1),
        &[sp],
    )?;
    Ok(paths.to_vec())
}

fn median(v: &[f64]) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

// ---------------------------------------------------------------- β sweep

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
}

/// β sweep (subsection II.D, section IV): per run, β = λp/λd, max|e_i| and
/// the share of samples inside S^rs after s_i first entered it. The
/// stability limit within S^rs: the largest β below which every run kept
/// every s_i inside S^rs.
pub fn sweep(runs: &[PathBuf], out: &Path) -> Result<Vec<PathBuf>, String> {
    let mut pts = Vec::new();
    for dir in runs {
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
        pts.push(SweepPoint {
            beta,
            max_e: rep.tracking.max_abs_error_rad,
            inside: core::array::from_fn(|i| joints[i].inside_fraction),
            max_s_ratio: core::array::from_fn(|i| joints[i].max_abs_s_over_bound),
            complete: rep.run.complete(),
            // Relative to --out when inside it: the table does not depend
            // on where the reproduction ran.
            dir: dir.strip_prefix(out).unwrap_or(dir).display().to_string(),
        });
    }
    pts.sort_by(|a, b| a.beta.total_cmp(&b.beta));
    let stable_max = pts.iter().take_while(|p| p.stable()).last().map(|p| p.beta);
    let unstable_min = pts.iter().find(|p| !p.stable()).map(|p| p.beta);
    let first_joint_out = pts
        .iter()
        .find(|p| !p.stable())
        .and_then(|p| p.inside.iter().position(|f| *f < 1.0).map(|j| j + 1));
    mkdir(out)?;
    let mut csv = String::from(
        "beta,max_abs_e_1,max_abs_e_2,max_abs_e_3,inside_srs_1,inside_srs_2,inside_srs_3,max_s_over_bound_1,max_s_over_bound_2,max_s_over_bound_3,complete,run\n",
    );
    for p in &pts {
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
    let summary = json!({
        "betas": pts.iter().map(|p| p.beta).collect::<Vec<_>>(),
        "stable_max": stable_max,
        "unstable_min": unstable_min,
        "first_joint_out": first_joint_out,
        "paper_limit": PAPER_BETA_LIMIT,
        "runs": pts.len(),
    });
    let paths = [
        out.join("beta_sweep.csv"),
        out.join("beta_sweep.json"),
        out.join("beta_sweep.png"),
    ];
    write(&paths[0], &csv)?;
    write(&paths[1], &pretty(&summary))?;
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
        &paths[2],
        (1100, 900),
        &format!(
            "β sweep: lockstep trio runs, λd = 1, λp = β, σ = 1.01·(0.5Ts·β + 1)·μ ({} runs)",
            pts.len()
        ),
        Layout::Grid(2, 1),
        &[top, bottom],
    )?;
    Ok(paths.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fig1_writes_its_files_and_finds_the_crossing() {
        let dir = std::env::temp_dir().join(format!("rrr-paper-fig1-{}", std::process::id()));
        let files = fig1(&dir, None, 1e-3).unwrap();
        assert_eq!(files.len(), 3);
        let s = read_json(&dir.join("fig1.json")).unwrap();
        let c = s["crossing_beta_from_table"].as_f64().unwrap();
        assert!((c - 414.2136).abs() < 0.01, "{c}");
        assert_eq!(s["kappa_p_below_kappa_d_for_beta_below_1"], true);
        let csv = Table::read(&dir.join("fig1.csv")).unwrap();
        assert!(csv.rows() > 500);
        assert!(fig1(&dir, None, -1.0).is_err());
        assert!(fig1(&dir, Some(&dir.join("absent.json")), 1e-3).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_directories_are_errors() {
        let dir = std::env::temp_dir().join(format!("rrr-paper-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = frf(&dir, &dir.join("g.json"), &dir, 1, 0.3).unwrap_err();
        assert!(e.contains("no trajectory.csv"), "{e}");
        assert!(frf(&dir, &dir.join("g.json"), &dir, 4, 0.3)
            .unwrap_err()
            .contains("--joint"));
        assert!(sweep(std::slice::from_ref(&dir), &dir).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn peaks_and_median() {
        let f = [1.0, 2.0, 3.0, 4.0];
        let v = [0.5, 3.0, f64::NAN, 1.0];
        assert_eq!(peak_of(&f, &v, 0.0, 10.0, true).unwrap().f, 2.0);
        assert_eq!(peak_of(&f, &v, 0.0, 10.0, false).unwrap().f, 1.0);
        assert!(peak_of(&f, &v, 5.0, 10.0, true).is_none());
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert!(median(&[]).is_nan());
    }
}
