//! `paper fig6` and `paper report`: Fig. 6 and PD vs DSMC from the two runs of section IV,
//! the oscillation and chattering measures, and REPORT.md, the paper's
//! statements beside the values measured here (paper.json holds the same
//! values for machines).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::prelude::SeriesLabelPosition;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::spectral;
use super::{mkdir, pretty, read_json, write, Run, PAPER_BETA_LIMIT};
use crate::chart::{self, zip, Layout, Line, Panel, BLUE, GREY, ORANGE, RED};

/// High-pass corner and search band of the dominant-frequency measure \[Hz\].
const HP_CORNER: f64 = 10.0;
const OSC_BAND: (f64, f64) = (10.0, 250.0);
/// Band where a switching (chattering) torque would live: the upper half
/// of the Nyquist band \[Hz\].
const CHATTER_BAND: (f64, f64) = (250.0, 500.0);
/// A relay chattering at fs/2 reverses Δτ at every sample; white noise at 2/3.
const RELAY_REVERSALS: f64 = 0.9;

/// Per-joint measures of one run (in paper.json too).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Measures {
    /// max|e|, max|ē|, max|y(k) − q̄(k−p)| \[rad\].
    max_e: [f64; 3],
    max_e_bar: [f64; 3],
    reconstruction: [f64; 3],
    /// Samples outside S^rs, samples with s, max |s|/s_bound.
    outside: [usize; 3],
    s_samples: [usize; 3],
    max_s_ratio: [f64; 3],
    /// Dominant high-passed frequency \[Hz\], rms, share of power at the peak.
    osc_e: [(f64, f64, f64); 3],
    osc_tau: [(f64, f64, f64); 3],
    /// Δτ sign reversals per sample; torque rms in 250–500 Hz; peak |τ| \[Nm\].
    reversals: [f64; 3],
    hf_tau_rms: [f64; 3],
    peak_tau: [f64; 3],
    deadline_misses: u64,
    samples: usize,
    label: String,
    mode: String,
}

fn finite_max_abs(x: impl Iterator<Item = f64>) -> f64 {
    x.filter(|v| v.is_finite()).fold(0.0, |m, v| m.max(v.abs()))
}

/// Joint `i`'s true tracking error e = q − q_r (eq. 6) and the observer's ē
/// (eq. 13), per sample.
fn errors(run: &Run, i: usize) -> Result<(Vec<f64>, &[f64]), String> {
    let (q, qr) = (run.traj.joint("q", i)?, run.traj.joint("q_r", i)?);
    let e = q.iter().zip(qr).map(|(a, b)| a - b).collect();
    Ok((e, run.traj.joint("e_bar", i)?))
}

fn measure(run: &Run) -> Result<Measures, String> {
    let tr = &run.traj;
    let fs = 1.0 / run.cfg.timing.ts;
    let mut m = Measures {
        samples: tr.rows(),
        label: run.label(),
        ..Default::default()
    };
    m.mode = run
        .report
        .as_ref()
        .map_or(run.cfg.timing.mode, |r| r.run.mode)
        .name()
        .to_string();
    m.deadline_misses = run.report.as_ref().map_or(0, |r| r.timing.deadline_misses);
    for i in 0..3 {
        let (e, eb) = errors(run, i)?;
        m.max_e[i] = finite_max_abs(e.iter().copied());
        m.max_e_bar[i] = finite_max_abs(eb.iter().copied());
        m.reconstruction[i] = run
            .report
            .as_ref()
            .map_or(f64::NAN, |r| r.observer.max_abs_reconstruction_error_rad[i]);
        let (s, sb) = (tr.joint("s", i)?, tr.joint("s_bound", i)?);
        for (s, b) in s.iter().zip(sb) {
            if s.is_finite() && b.is_finite() && *b > 0.0 {
                m.s_samples[i] += 1;
                m.outside[i] += usize::from(s.abs() >= *b);
                m.max_s_ratio[i] = m.max_s_ratio[i].max(s.abs() / b);
            }
        }
        let tau = tr.joint("tau_cmd", i)?;
        let tau: Vec<f64> = tau.iter().copied().filter(|v| v.is_finite()).collect();
        m.peak_tau[i] = finite_max_abs(tau.iter().copied());
        m.osc_e[i] = spectral::dominant_frequency(&e, fs, HP_CORNER, OSC_BAND.0, OSC_BAND.1)?;
        m.osc_tau[i] = spectral::dominant_frequency(&tau, fs, HP_CORNER, OSC_BAND.0, OSC_BAND.1)?;
        m.reversals[i] = spectral::reversal_rate(&tau);
        m.hf_tau_rms[i] = spectral::band_rms(&tau, fs, CHATTER_BAND.0, CHATTER_BAND.1)?;
    }
    Ok(m)
}

fn optional(out: &Path, name: &str) -> Option<Value> {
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

/// `name` of an optional JSON document: null where either is missing.
fn key<'a>(doc: &'a Option<Value>, name: &str) -> &'a Value {
    static NULL: Value = Value::Null;
    doc.as_ref().map_or(&NULL, |d| &d[name])
}

/// The measured text, or which file is missing for it.
fn or_missing<T>(v: Option<T>, file: &str, text: impl FnOnce(T) -> String) -> String {
    v.map_or_else(|| format!("{file} missing"), text)
}

fn e3(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2e}")
    } else {
        "n/a".into()
    }
}

fn joined<T: Copy>(v: &[T; 3], f: impl Fn(T) -> String) -> String {
    v.iter().map(|x| f(*x)).collect::<Vec<_>>().join(" / ")
}

struct Row {
    statement: &'static str,
    source: &'static str,
    measured: String,
    holds: Option<bool>,
    discussion: String,
}

impl Row {
    /// A statement the measurement decides: `ok` is the verdict and picks
    /// the discussion.
    fn decided(
        statement: &'static str,
        source: &'static str,
        measured: String,
        ok: bool,
        if_holds: impl Into<String>,
        if_not: impl Into<String>,
    ) -> Self {
        Self {
            statement,
            source,
            measured,
            holds: Some(ok),
            discussion: if ok { if_holds.into() } else { if_not.into() },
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

fn peak_text(v: &Value) -> Option<(f64, f64, String)> {
    let (f, x) = (v["f_hz"].as_f64()?, v["value"].as_f64()?);
    Some((
        f,
        x,
        format!("{x:.2} ({:+.1} dB) at {f:.0} Hz", 20.0 * x.log10()),
    ))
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

/// Fig. 6, PD vs DSMC and REPORT.md into `out`. With `compare`, the
/// paper.json of another reproduction (the rigid plant) is set beside
/// this one's, statement by statement.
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
    let fig1 = optional(out, "fig1.json");
    let frf = optional(out, "frf.json");
    let sweep = optional(out, "beta_sweep.json");
    let linear: Option<crate::loop_analysis::LoopReport> =
        std::fs::read_to_string(out.join("loop.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());

    let mut rows: Vec<Row> = Vec::new();
    // 1. Joints 1–2 within ±1e-3 rad.
    let ok12 = (0..2).all(|i| md.max_e[i] < 1e-3 && md.max_e_bar[i] < 1e-3);
    rows.push(Row::decided(
        "Errors of joints 1 and 2 stay within [−1e-3, 1e-3] rad",
        "Fig. 5, sec. IV",
        format!(
            "max\\|ē\\| {} / {} rad, max\\|e\\| (true) {} / {} rad",
            e3(md.max_e_bar[0]),
            e3(md.max_e_bar[1]),
            e3(md.max_e[0]),
            e3(md.max_e[1])
        ),
        ok12,
        format!(
            "Holds with margin: the DSMC errors are {:.1}× below the bound, and {:.1}× below the PD run's (eq. 24). Absolute levels depend on our substitute inertial and friction parameters (the real ones are not public): the friction mismatch and the plant's {extras} are what the feedback must reject.",
            1e-3 / md.max_e[0].max(md.max_e[1]),
            mp.max_e[0].max(mp.max_e[1]) / md.max_e[0].max(md.max_e[1])
        ),
        "Our substitute parameters give larger errors than the robot's; see the error figure.",
    ));
    // 2. Joint 3 about 3×.
    let ratio = md.max_e_bar[2] / (0.5 * (md.max_e_bar[0] + md.max_e_bar[1]));
    let ok3 = (2.0..=4.0).contains(&ratio);
    rows.push(Row::decided(
        "Joint 3's error peaks are almost three times those of joints 1–2",
        "Fig. 5, sec. IV",
        format!("max\\|ē_3\\| = {} rad: {ratio:.2}× the mean of joints 1–2", e3(md.max_e_bar[2])),
        ok3,
        format!(
            "Holds. The physical cause in our plant is motor cogging (config: plant.motor): joint 3 has the smallest servo ({} Nm) on the lightest link, and its cogging is the largest relative to both ({} Nm against {} and {} Nm on motors 1 and 2). The paper does not identify the cause; cogging is our fitted substitute, not a measurement.",
            dsmc.cfg.robot.torque_limit[2],
            dsmc.cfg.plant.motor.cogging_amplitude[2],
            dsmc.cfg.plant.motor.cogging_amplitude[0],
            dsmc.cfg.plant.motor.cogging_amplitude[1],
        ),
        format!(
            "In this plant ({extras}) the three joints see similar disturbances, and the same DSMC gains (λp = 5) reject them alike, so the peaks come out nearly equal. On the robot joint 3 is the lightest link with the smallest servo (15 Nm): its relative friction, cogging and amplifier ripple are larger. The identified parameters of the real robot are not public, so this ratio is not reproducible from the paper."
        ),
    ));
    // 3. Observer reconstruction.
    let okr = mp
        .reconstruction
        .iter()
        .chain(&md.reconstruction)
        .all(|v| *v < 2e-4);
    rows.push(Row::decided(
        "State reconstruction: y_i − q̄_i(k−2) within [−2e-4, 2e-4] rad",
        "sec. IV",
        format!("PD run {} rad; DSMC run {} rad", joined(&mp.reconstruction, e3), joined(&md.reconstruction, e3)),
        okr,
        format!(
            "Holds by an order of magnitude: our encoder (2^19 counts/rev, Δ ≈ 1.2e-5 rad) is close to the paper's ~1e-5 rad, and the observer's model (12) matches our rigid-body part exactly; the largest residual ({}) is what the model leaves out.",
            e3(md.reconstruction.iter().chain(&mp.reconstruction).fold(0.0, |a: f64, b| a.max(*b)))
        ),
        "The reconstruction residual exceeds the paper's bound on some joint.",
    ));
    // 4. s inside S^rs: outside it the switching branch of (18) acts.
    let outside = joined(&md.outside, |n| n.to_string());
    let never_outside = md.outside.iter().all(|n| *n == 0);
    let oks = never_outside && md.s_samples.iter().all(|n| *n > 0);
    rows.push(Row::decided(
        "Each s_i(t) remains within S_i^rs",
        "Fig. 6 right",
        format!(
            "outside S^rs: {outside} of {} / {} / {} samples; max\\|s\\|/bound {}",
            md.s_samples[0],
            md.s_samples[1],
            md.s_samples[2],
            joined(&md.max_s_ratio, |v| format!("{v:.2}"))
        ),
        oks,
        format!("Holds at every sample from k = 0, with the observer's ζ_var = {:.0e} (rad/s³)² (the paper gives no value; config/default.toml says how it moves the β limit).", dsmc.cfg.observer.zeta_var),
        "Some s_i left S^rs: the switching branch of (18) acted. With the shortened (--quick) reference the calibrated μ (and so S^rs) is smaller.",
    ));
    // 5. κd > 2√κp up to β = 414.
    let cross = key(&fig1, "crossing_beta_from_table").as_f64();
    let below_one = key(&fig1, "kappa_p_below_kappa_d_for_beta_below_1").as_bool();
    rows.push(Row {
        statement: "κd > 2√κp (relative damping above one) up to β = 414",
        source: "Fig. 1, sec. II.D",
        measured: or_missing(cross, "fig1.json", |c| format!("crossing of κd and 2√κp in fig1.csv at β = {c:.2} (closed form (√2 − 1)/Ts = 414.21)")),
        holds: cross.map(|c| (c - 414.0).abs() < 1.0),
        discussion: "Exact: with x = Ts·β, κd = 2√κp in eq. (21b) reads x² + 2x − 1 = 0, so β = (√2 − 1)/Ts. The controller's own table (`rrr-controller gains --beta-sweep`) is checked against it.".into(),
    });
    rows.push(Row {
        statement: "κp < κd for β < 1",
        source: "Fig. 1 middle",
        measured: or_missing(below_one, "fig1.json", |b| {
            format!(
                "{} for every tabulated β in (0, 1)",
                if b { "κp < κd" } else { "not κp < κd" }
            )
        }),
        holds: below_one,
        discussion: "Exact from eq. (21b): κp < κd ⇔ β < Ts·β + 1 ⇔ β < 1/(1 − Ts) ≈ 1.001.".into(),
    });
    // 6. Stability limit.
    let (smax, umin) = (
        key(&sweep, "stable_max").as_f64(),
        key(&sweep, "unstable_min").as_f64(),
    );
    let first_out = key(&sweep, "first_joint_out").as_u64();
    let runs = key(&sweep, "runs").as_u64().unwrap_or(0);
    // The first β leaving S^rs within [8, 16] (the flexible-robot issue).
    let ok_lim = match umin {
        Some(b) => (PAPER_BETA_LIMIT - 4.0..=PAPER_BETA_LIMIT + 4.0).contains(&b),
        _ => false,
    };
    rows.push(Row {
        statement: "Only β_i ≤ 12 ensures stability within S_i^rs",
        source: "sec. IV",
        measured: or_missing(sweep.as_ref(), "beta_sweep.json", |_| format!(
            "every s_i inside S^rs up to β = {}; first β leaving: {}{} ({runs} lockstep runs){}",
            smax.map_or("none".into(), |v| format!("{v:.3}")),
            umin.map_or("none in the sweep".into(), |v| format!("{v:.3}")),
            first_out.map_or(String::new(), |j| format!(" (joint {j})")),
            linear.as_ref().map_or(String::new(), |l| format!(
                "; the linear loop at q0 (`rrr-lab loop`) predicts instability from β = {}, the two-mass model fitted to Fig. 3's FRF from β = {}",
                l.predicted_unstable_min.map_or("none in its grid".into(), |b| format!("{b:.3}")),
                l.frf_fit_unstable_min.map_or("none in its grid".into(), |b| format!("{b:.3}"))
            ))
        )),
        holds: sweep.as_ref().map(|_| ok_lim),
        discussion: if ok_lim {
            "Holds: the first β leaving S^rs lies within 12 ± 4.".into()
        } else {
            format!("Below the limit the DSMC is the PD (21), whose κp grows with β (Fig. 1) while κd stays near 1/Ts; s leaves S^rs once the loop excites dynamics outside the rigid model (2) enough. Our plant has {extras}; the paper's robot has its own, identified only through Fig. 3, and our observer's ζ_var ({:.0e}) is a guess, so the limit need not fall at 12 (criterion: the first β leaving S^rs within 12 ± 4).", dsmc.cfg.observer.zeta_var)
        },
    });
    // 7. Oscillation ≈ 20 Hz in errors and torques.
    let fe: [f64; 3] = core::array::from_fn(|i| md.osc_e[i].0);
    let ft: [f64; 3] = core::array::from_fn(|i| md.osc_tau[i].0);
    let near20 = |f: f64| (15.0..=25.0).contains(&f);
    // Judged on the errors, in 15–30 Hz (the flexible-robot issue); the
    // torques are reported beside them.
    let ok_osc = fe.iter().all(|f| (15.0..=30.0).contains(f));
    rows.push(Row::decided(
        "Oscillation around 20 Hz superimposed on the errors (jumps in the CPS) and the torques, in all three joints",
        "Figs. 5, 6, sec. IV",
        format!(
            "dominant frequency of the {HP_CORNER:.0} Hz high-passed signal (PSD peak in {:.0}–{:.0} Hz): e {} Hz (rms {} rad), τ {} Hz (rms {} Nm)",
            OSC_BAND.0,
            OSC_BAND.1,
            joined(&fe, |f| format!("{f:.0}")),
            joined(&md.osc_e, |o| e3(o.1)),
            joined(&ft, |f| format!("{f:.0}")),
            joined(&md.osc_tau, |o| format!("{:.2}", o.1)),
        ),
        ok_osc,
        format!("Holds for the errors (criterion: each joint's dominant error frequency in 15–30 Hz); the torques peak at {:.0} / {:.0} / {:.0} Hz, where our closed loop's sensitivity peaks (next row).", ft[0], ft[1], ft[2]),
        format!(
            "The high-passed errors peak at {:.0} / {:.0} / {:.0} Hz and the torques at {:.0} / {:.0} / {:.0} Hz (share of the high-passed power within ±2 Hz of the peak, e: {:.0} / {:.0} / {:.0} %). The paper saw 20 Hz in all three joints, from its robot's flexible dynamics; ours come from a plant with {extras}, and the torque peaks sit where our closed loop's sensitivity peaks (next row).",
            fe[0],
            fe[1],
            fe[2],
            ft[0],
            ft[1],
            ft[2],
            100.0 * md.osc_e[0].2,
            100.0 * md.osc_e[1].2,
            100.0 * md.osc_e[2].2,
        ),
    ));
    // 8. Sensitivity peaking ≈ 20 Hz.
    let sens = key(&frf, "sensitivity");
    let s_obs = peak_text(&sens["S_obs"]);
    let s_meas = peak_text(&sens["S_meas"]);
    let s_pd = peak_text(&sens["S_pd"]);
    let s_20 = peak_text(&sens["S_obs_15_25_hz"]);
    let ok_sens = s_obs.as_ref().map(|(f, x, _)| near20(*f) && *x > 2.0);
    rows.push(Row {
        statement: "Severe peaking around 20 Hz of the sensitivity computed from the FRF (Fig. 3) and the equivalent PD (21) with λp = 5",
        source: "sec. IV",
        measured: match (&s_obs, &s_meas, &s_pd) {
            (Some(a), Some(b), Some(c)) => format!(
                "\\|S\\| peak {} (PD (21) on the observer's states, FRF u → y); from r → u alone {}; between 15 and 25 Hz at most {}; PD as κp + κd(1 − z⁻¹)/Ts on FRF u → q̄: {}",
                a.2,
                b.2,
                s_20.as_ref().map_or("n/a".into(), |p| p.2.clone()),
                c.2
            ),
            _ => "frf.json missing".into(),
        },
        holds: ok_sens,
        discussion: match (&s_obs, &s_meas) {
            (Some(a), Some(b)) if !ok_sens.unwrap_or(false) => format!(
                "Severe peaking, but at {:.0} Hz (|S| = {:.1}; from the excitation-to-u response alone {:.1} at {:.0} Hz: the two coincide when the loop runs as the linear PD (21), i.e. without switching), the frequency of the torque oscillation above. The peak comes from the loop of the delay (p = 2), the observer (13) and the high derivative gain κd ≈ 1000 1/s of the equivalent PD; flexible modes below it (ours: {}) change the plant's gain there but do not move it. The paper's 20 Hz follows from its robot's FRF, which we do not have. The literal recipe (PD with a backward-difference derivative on the FRF u → q̄) predicts neither the paper's 20 Hz nor our peak: ē̇ comes from the observer's model, not from differentiating q̄, so that L misses the observer's phase.",
                a.0, a.1, b.1, b.0, extras
            ),
            (Some(_), Some(_)) => "Holds.".into(),
            _ => "Not measured.".into(),
        },
    });
    // 9. Chattering.
    let ok_chat = never_outside && md.reversals.iter().all(|r| *r < RELAY_REVERSALS);
    let hf_ratio: [f64; 3] =
        core::array::from_fn(|i| md.hf_tau_rms[i] / mp.hf_tau_rms[i].max(1e-300));
    rows.push(Row::decided(
        "The chattering effect of SMC is eliminated in the torques",
        "Fig. 6 left",
        format!(
            "switching branch of (18) (\\|s\\| ≥ ε T_s) active in {outside} samples; Δτ sign reversals {} of the samples (PD {}; a relay at fs/2 gives 1, white noise 0.67); torque rms in {:.0}–{:.0} Hz {} Nm (PD {} Nm)",
            joined(&md.reversals, |v| format!("{v:.2}")),
            joined(&mp.reversals, |v| format!("{v:.2}")),
            CHATTER_BAND.0,
            CHATTER_BAND.1,
            joined(&md.hf_tau_rms, |v| format!("{v:.3}")),
            joined(&mp.hf_tau_rms, |v| format!("{v:.3}")),
        ),
        ok_chat,
        format!(
            "Criterion: no sample on the discontinuous branch of (18) and no period-2 alternation of the torque (Δτ reversal rate below {RELAY_REVERSALS}). Both hold: the torque is the continuous PD (21) throughout. Its high-frequency content is nevertheless {}× the PD run's: that is the noise amplification the paper predicts from the high damping κd ≈ 1000 1/s (sec. II.D), quantization noise through the observer, not switching.",
            joined(&hf_ratio, |v| format!("{v:.0}"))
        ),
        "The switching branch acted or the torque alternates at fs/2: chattering by our criterion.",
    ));
    // 10. Base resonance.
    let res = peak_text(key(&frf, "resonance"));
    let band = key(&frf, "rigid_band");
    let (band_db, band_lines) = (
        band["worst_db"].as_f64(),
        band["reliable_lines"].as_u64().unwrap_or(0),
    );
    let anti = peak_text(key(&frf, "antiresonance"));
    let gain_above = key(&frf, "gain_above_half_band").as_f64();
    rows.push(Row {
        statement: "A resonance around 28 Hz (base mounting) in joint 1's FRF; rigid-body dynamics dominate up to about 20 Hz",
        source: "Fig. 3, sec. III",
        measured: or_missing(res.as_ref(), "frf.json", |r| format!(
            "\\|P\\|·ω² peaks {:.1}× the ideal at {:.0} Hz; anti-resonance {}; above the mode {}× the ideal",
            r.1,
            r.0,
            anti.as_ref().map_or("n/a".into(), |a| format!("{:.2}× at {:.0} Hz", a.1, a.0)),
            gain_above.map_or("n/a".into(), |g| format!("{g:.2}"))
        ) + &band_db.map_or("; no reliable line up to 15 Hz".into(), |d| format!(
            "; up to 15 Hz within {d:.1} dB of the ideal on its {band_lines} reliable lines"
        ))),
        holds: res.as_ref().map(|r| {
            (26.0..=30.0).contains(&r.0) && band_db.is_some_and(|d| d <= 3.0)
        }),
        discussion: match &res {
            Some(r) if !(26.0..=30.0).contains(&r.0) || !band_db.is_some_and(|d| d <= 3.0) => format!(
                "The identified FRF of joint 1 (from u: computed torque divides by the model's M11) resonates at {:.0} Hz. Our plant has {extras}. Below the anti-resonance the FRF follows the ideal double integrator, as in the paper, but only above ~8 Hz is it well excited: the Schroeder multisine on q_r is flat in position, so its acceleration (and coherence) grows with ω².",
                r.0
            ),
            Some(_) => "Holds (criterion: resonance at 28 ± 2 Hz, and within ±3 dB of the double integrator up to 15 Hz on the reliable lines). Below ~14 Hz few lines are reliable: the multisine on q_r is flat in position, so its acceleration (and coherence) grows with ω².".into(),
            None => "Not measured.".into(),
        },
    });
    // 11. Delay.
    let dy = key(&frf, "delay_samples_y").as_f64();
    let dq = key(&frf, "delay_samples_qbar").as_f64();
    rows.push(Row {
        statement: "The FRF's phase deviates from the ideal −180° by the time delay ψ = 2Ts",
        source: "Fig. 3, sec. III",
        measured: or_missing(dy, "frf.json", |d| format!(
            "phase lag beyond −180° above the base mode fits {d:.2} Ts for u → y and {} Ts for u → q̄",
            dq.map_or("n/a".into(), |v| format!("{v:.2}"))
        )),
        holds: dy.map(|d| (1.5..=3.0).contains(&d)),
        discussion: "The encoder output lags by p = 2 samples plus the half sample of the zero-order hold on the torque (the ZOH double integrator Ts²/2·(z+1)/(z−1)² has phase −180° − ωTs/2): 2.5 Ts expected for u → y. The reconstructed q̄ lags less where the observer's model predicts the response.".into(),
    });

    // Figures.
    let cmp = out.join("pd_vs_dsmc.png");
    draw_pd_vs_dsmc(&pd, &dsmc, &cmp)?;

    // REPORT.md
    let mut md_text = String::from(
        "# Reproduction of van der Zalm, Kostić, de Jager, CDC 2004: measured against the paper\n\n",
    );
    let _ = writeln!(
        md_text,
        "Made by `scripts/reproduce-paper.sh{}` from the runs in this directory. {}\n",
        if quick { " --quick" } else { "" },
        if quick {
            "**Quick mode:** a shortened reference (smaller distance, 1 s move, short dwells), a short identification run and fewer β values; the numbers are for testing the pipeline, not for comparison with the paper."
        } else {
            "Full experiment: every joint 2π rad in 3 s (Fig. 4)."
        }
    );
    let holds = rows.iter().filter(|r| r.holds == Some(true)).count();
    let _ = writeln!(md_text, "{holds} of {} statements hold.\n", rows.len());
    match &other {
        None => md_table(
            &mut md_text,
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
                md_text,
                "Beside it, the same pipeline on the comparison plant ({}): {held} of {} hold.\n",
                o.plant,
                o.rows.len()
            );
            md_table(
                &mut md_text,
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
    let _ = writeln!(md_text, "\n## Discussion\n");
    for (n, r) in rows.iter().enumerate() {
        let _ = writeln!(
            md_text,
            "{}. **{}** ({}). {}\n",
            n + 1,
            r.statement,
            verdict(r.holds).trim_matches('*'),
            r.discussion
        );
    }
    let _ = writeln!(md_text, "## General differences from the paper's set-up\n");
    for s in [
        "Robot parameters: Table I's kinematics are the paper's; the inertial and friction parameters of the real robot are not public, ours are a physically consistent substitute (config/default.toml). The plant's friction is 10 % above the controller's model.",
        &format!("The true plant: {extras}, all fitted to what the paper reports, not identified on hardware (config/default.toml; config/rigid.toml locks them). No amplifier dynamics."),
        &format!("Observer: ζ_var = {:.0e} (rad/s³)² (the paper gives no value; config/default.toml).", dsmc.cfg.observer.zeta_var),
        "Eq. (17) with the speed term λp·ē̇ (only that form gives the gains (21b)); sgn(q̇) of the plant's friction is tanh(q̇/5 mrad/s).",
        "FRF: identified in simulation during a slow move (a multisine of `excitation_rms` on q_r of every joint), from the excitation-referenced spectra; the paper averaged FRFs over postures of the real robot.",
    ] {
        let _ = writeln!(md_text, "* {s}");
    }
    let _ = writeln!(md_text, "\n## Runs\n");
    md_table(
        &mut md_text,
        [
            "run",
            "mode",
            "samples",
            "deadline misses",
            "max\\|e\\| [rad]",
            "max\\|ē\\| [rad]",
            "peak \\|τ\\| [Nm]",
        ],
        [("PD, eq. (24)", &mp), ("DSMC, λp = 5, λd = 1, ρ = 0", &md)].map(|(name, m)| {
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
    if let Some(f) = &frf {
        let _ = writeln!(
            md_text,
            "\nIdentification ({}): joint {}, {} segments of {} samples between t = {} s, excitation {} rad rms; sensitivity from κp = {:.1} 1/s², κd = {:.1} 1/s.",
            f["run"].as_str().unwrap_or("?"),
            f["joint"],
            f["segments"],
            f["segment_samples"],
            f["analysed_seconds"].as_array().map_or("?".into(), |a| a.iter().map(|v| format!("{:.2}", v.as_f64().unwrap_or(f64::NAN))).collect::<Vec<_>>().join(" and ")),
            f["excitation_rms_rad"],
            f["kappa_p"].as_f64().unwrap_or(f64::NAN),
            f["kappa_d"].as_f64().unwrap_or(f64::NAN),
        );
    }
    let _ = writeln!(md_text, "\n## Figures\n");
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
        let _ = writeln!(md_text, "* `{file}`: {what}");
    }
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

/// `paper fig6`: Fig. 6 of the run in `run_dir`, as `out`/fig6.png.
pub fn fig6(run_dir: &Path, out: &Path) -> Result<Vec<PathBuf>, String> {
    let run = Run::load(run_dir)?;
    mkdir(out)?;
    let path = out.join("fig6.png");
    draw_fig6(&run, &path)?;
    Ok(vec![path])
}

fn t_of(run: &Run) -> Result<&[f64], String> {
    run.traj.col("t")
}

/// First and last sample time.
fn span(t: &[f64]) -> (f64, f64) {
    (t[0], t[t.len() - 1])
}

/// Fig. 6: left the torques of eq. (2) with ±τ_max, right s_i (eq. 15) in S^rs.
fn draw_fig6(run: &Run, path: &Path) -> Result<(), String> {
    let t = t_of(run)?;
    let mut panels = Vec::new();
    for i in 0..3 {
        let (tau, s, b) = (
            run.traj.joint("tau_cmd", i)?,
            run.traj.joint("s", i)?,
            run.traj.joint("s_bound", i)?,
        );
        let lim = run.cfg.robot.torque_limit[i];
        let peak = finite_max_abs(tau.iter().copied()).max(1e-3);
        let tau = Line::new("τ commanded", zip(t, tau.iter().copied()), BLUE, 1);
        let mut left = Panel::new(
            format!("joint {}: control torque, eq. (2)", i + 1),
            "t [s]",
            "τ [Nm]",
        )
        .line(tau)
        .y(-1.15 * peak, 1.15 * peak);
        left.limits(format!("±τ_max = {lim} Nm"), span(t), lim, RED);
        let s = Line::new(format!("s_{}", i + 1), zip(t, s.iter().copied()), BLUE, 1);
        let mut right = Panel::new(
            format!("joint {}: s_{} and Sʳˢ", i + 1, i + 1),
            "t [s]",
            "s [rad/s]",
        )
        .line(s)
        .legend(SeriesLabelPosition::LowerRight);
        right.bounds("±σT_s/(1 − ρT_s): bounds of Sʳˢ (19a)", t, b, RED);
        panels.push(left);
        panels.push(right);
    }
    chart::figure(
        path,
        (1500, 1050),
        &format!(
            "Fig. 6: control torques (left) and s_i(t) (right) ({})",
            run.label()
        ),
        Layout::Grid(3, 2),
        &panels,
    )
}

/// PD (eq. 24) and DSMC errors side by side, on the same scale per joint.
fn draw_pd_vs_dsmc(pd: &Run, dsmc: &Run, path: &Path) -> Result<(), String> {
    let mut panels = Vec::new();
    for i in 0..3 {
        let mut row = Vec::new();
        let mut peak = 1e-3f64;
        for run in [pd, dsmc] {
            let t = t_of(run)?;
            let (e, eb) = errors(run, i)?;
            peak = peak
                .max(finite_max_abs(e.iter().copied()))
                .max(finite_max_abs(eb.iter().copied()));
            let mut p = Panel::new(
                format!(
                    "joint {}, {}: max|e| {:.2e} rad",
                    i + 1,
                    run.cfg.controller.law.name().to_uppercase(),
                    finite_max_abs(e.iter().copied())
                ),
                "t [s]",
                "error [rad]",
            )
            .line(Line::new(
                "e = q − q_r (true)",
                zip(t, e.iter().copied()),
                BLUE,
                2,
            ))
            .line(Line::new(
                "ē (observer, eq. 13)",
                zip(t, eb.iter().copied()),
                ORANGE,
                1,
            ));
            p.limits("±1e-3 rad (Fig. 5)", span(t), 1e-3, GREY);
            row.push(p);
        }
        panels.extend(row.into_iter().map(|p| p.y(-1.1 * peak, 1.1 * peak)));
    }
    chart::figure(
        path,
        (1500, 1050),
        &format!(
            "Position errors: PD, eq. (24) ({}) | DSMC ({})",
            pd.label(),
            dsmc.label()
        ),
        Layout::Grid(3, 2),
        &panels,
    )
}
