//! `paper frf`: Fig. 3, the FRF of a joint identified from closed-loop
//! data (section III), and the sensitivity of section IV (fig3.png,
//! sensitivity.png, frf.csv, sensitivity.csv, frf.json).

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::prelude::SeriesLabelPosition;
use rrr_common::config::ReferenceConfig;
use rrr_common::Reference;
use rrr_controller::gains::Gains;
use serde::{Deserialize, Serialize};

use super::frf_estimate::{self as est, Detrend, ObserverPd, Spectra, Window, C64};
use super::{mkdir, nan_if_null, pretty, read_json, write, Run};
use crate::chart::{self, Layout, Line, Panel, BLUE, GREY, ORANGE, PURPLE, RED};
use crate::welch::{peak_of, Peak};

/// An FRF line is used where the coherence from the excitation r to u, or
/// to q̄, reaches these (below, the loop's own disturbances swamp it).
const RELIABLE_R_U: f64 = 0.1;
const RELIABLE_R_Q: f64 = 0.5;
/// Statement 11's band where the FRF must follow the double integrator [Hz].
const RIGID_BAND_HZ: f64 = 15.0;
/// frf.json's coherence bands split here [Hz]: below, the loop rejects the
/// excitation (|S| small), above it passes.
const LOW_BAND_HZ: f64 = 13.0;

/// The least coherence from r over the lines of one band.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BandCoherence {
    pub from_hz: f64,
    /// Lines below this (the last band: up to and with it).
    pub to_hz: f64,
    pub lines: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub min_r_u: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub min_r_qbar: f64,
}

/// A peak in frf.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PeakSummary {
    pub f_hz: f64,
    pub unit: String,
    pub value: f64,
}

impl PeakSummary {
    fn of(p: &Option<Peak>, unit: &str) -> Option<Self> {
        p.as_ref().map(|p| Self {
            f_hz: p.f,
            unit: unit.into(),
            value: p.value,
        })
    }
}

/// Statement 11's "rigid-body dynamics dominate": the worst deviation
/// from the double integrator on the reliable lines up to `up_to_hz`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RigidBand {
    pub reliable_lines: usize,
    pub up_to_hz: f64,
    pub worst_db: Option<f64>,
}

/// The peaks of the three sensitivities, and S_obs, S_meas within 15–25 Hz.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct SensitivityPeaks {
    pub S_meas: Option<PeakSummary>,
    pub S_meas_15_25_hz: Option<PeakSummary>,
    pub S_obs: Option<PeakSummary>,
    pub S_obs_15_25_hz: Option<PeakSummary>,
    pub S_pd: Option<PeakSummary>,
}

/// frf.json (read by `paper report` and the reproduction script). Fields
/// in the order written.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FrfSummary {
    /// First and last sample time analysed \[s\].
    pub analysed_seconds: [f64; 2],
    pub antiresonance: Option<PeakSummary>,
    pub beta: f64,
    /// Per band (below and above 13 Hz), the least coherence from r.
    pub coherence_by_band: Vec<BandCoherence>,
    pub delay_band_hz: [f64; 2],
    pub delay_samples_qbar: Option<f64>,
    pub delay_samples_y: Option<f64>,
    /// Each band's amplitude gain and the multisine's band edges \[Hz\].
    pub excitation_band_gain: Vec<f64>,
    pub excitation_band_hz: Vec<f64>,
    pub excitation_rms_rad: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub gain_above_half_band: f64,
    pub joint: usize,
    pub kappa_d: f64,
    pub kappa_p: f64,
    pub lines: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub median_coherence_r_u: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub median_coherence_u_qbar: f64,
    pub min_speed_share: f64,
    pub observer_p: usize,
    pub reliable_lines: usize,
    pub reliable_rule: String,
    pub resonance: Option<PeakSummary>,
    pub rigid_band: RigidBand,
    /// The run's label ("run NAME: mode, law").
    pub run: String,
    pub segment_samples: usize,
    pub segments: usize,
    pub sensitivity: SensitivityPeaks,
    /// The lines that fail the rule \[Hz\].
    pub unreliable_hz: Vec<f64>,
    pub window: String,
}

/// The controller of the identification run inside S^rs: the equivalent
/// PD (21) on the observer's (13) states.
struct Law {
    law: ObserverPd,
    beta: f64,
    kappa_p: f64,
    kappa_d: f64,
    p_obs: usize,
}

/// Joint i's law from `rrr-controller gains` of the run (Ts checked).
fn controller_law(gains: &Path, i: usize, ts: f64) -> Result<Law, String> {
    let g: Gains = read_json(gains)?;
    let gj = g
        .joints
        .get(i)
        .ok_or_else(|| format!("{}: no joints[{i}]", gains.display()))?;
    if (g.ts - ts).abs() > 1e-12 {
        return Err(format!(
            "{}: Ts = {} s, the run's is {ts} s",
            gains.display(),
            g.ts
        ));
    }
    Ok(Law {
        law: ObserverPd::new(gj.p, ts, gj.observer_gain.clone(), gj.kappa_p, gj.kappa_d)?,
        beta: gj.beta,
        kappa_p: gj.kappa_p,
        kappa_d: gj.kappa_d,
        p_obs: gj.p,
    })
}

/// The multisine's period \[samples\] and its number of lines below fs/2.
fn excitation(rc: &ReferenceConfig, fs: f64) -> Result<(usize, usize), String> {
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
    Ok((period, lines))
}

/// The analysed record: excitation r, input u, responses q̄ and y with
/// the known motion removed, over samples k0..k1 (whole periods).
struct Record {
    r: Vec<f64>,
    u: Vec<f64>,
    qbar: Vec<f64>,
    ym: Vec<f64>,
    k0: usize,
    k1: usize,
    segments: usize,
}

/// The longest stretch [start, end) of samples where `usable`; without
/// motion, all but the first period (transient).
fn longest_stretch(
    n: usize,
    usable: impl Fn(usize) -> bool,
    moving: bool,
    period: usize,
) -> (usize, usize) {
    let (mut best, mut cur) = ((0usize, 0usize), None::<usize>);
    for k in 0..=n {
        let ok = k < n && usable(k) && (moving || k >= period);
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
    best
}

/// Joint i's record from the run: where the reference speed is at least
/// `min_speed` of its peak; the recorded q_r must be the config's.
fn record(run: &Run, i: usize, min_speed: f64, period: usize) -> Result<Record, String> {
    let (cfg, run_dir) = (&run.cfg, &run.dir);
    let (ts, rc) = (cfg.timing.ts, &cfg.reference);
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
            && t[k] >= rc.excitation_fade_s
    };
    let best = longest_stretch(n, usable, vmax > 0.0, period);
    let segments = (best.1 - best.0) / period;
    if segments < 2 {
        return Err(format!(
            "{}: only {} samples where joint {} moves at >= {min_speed} of its peak speed: fewer than two excitation periods of {period}",
            run_dir.display(),
            best.1 - best.0,
            i + 1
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
    Ok(Record {
        r,
        u,
        qbar,
        ym,
        k0,
        k1,
        segments,
    })
}

/// The estimates on the excitation's lines 1..=lines.
struct Lines {
    f: Vec<f64>,
    /// Referenced u → q̄ and u → y, H1 u → q̄.
    pq: Vec<C64>,
    py: Vec<C64>,
    h1: Vec<C64>,
    coh_ru: Vec<f64>,
    coh_rq: Vec<f64>,
    coh_uq: Vec<f64>,
    /// r → u: S_ru/S_rr.
    g_ru: Vec<C64>,
}

/// Spectra of one excitation period a segment, rectangular window.
fn estimate(rec: &Record, fs: f64, period: usize, lines: usize) -> Result<Lines, String> {
    let spec = Spectra::new(
        &[&rec.r, &rec.u, &rec.qbar, &rec.ym],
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
    let at = |v: &[C64]| -> Vec<C64> { bins.iter().map(|&m| v[m]).collect() };
    let atr = |v: &[f64]| -> Vec<f64> { bins.iter().map(|&m| v[m]).collect() };
    Ok(Lines {
        f: bins.iter().map(|&m| spec.freq[m]).collect(),
        pq: at(&p_q),
        py: at(&p_y),
        h1: at(&h1),
        coh_ru: atr(&coh_ru),
        coh_rq: atr(&coh_rq),
        coh_uq: atr(&coh_uq),
        g_ru: at(&g_ru),
    })
}

/// |S| per line, three ways (see `frf`).
struct Sensitivities {
    s_obs: Vec<f64>,
    s_meas: Vec<f64>,
    s_pd: Vec<f64>,
}

fn sensitivities(l: &Lines, law: &Law, ts: f64) -> Result<Sensitivities, String> {
    let one = C64::new(1.0, 0.0);
    let mut s = Sensitivities {
        s_obs: Vec::new(),
        s_meas: Vec::new(),
        s_pd: Vec::new(),
    };
    for (j, &fj) in l.f.iter().enumerate() {
        let k = law.law.k_eff(fj)?;
        let w = 2.0 * PI * fj;
        s.s_obs.push((one / (one + k * l.py[j])).norm());
        s.s_meas.push(
            (l.g_ru[j]
                / (C64::new(-w * w, 0.0) + k * C64::from_polar(1.0, -w * law.p_obs as f64 * ts)))
            .norm(),
        );
        s.s_pd.push(
            (one / (one + est::pd_backward(law.kappa_p, law.kappa_d, ts, fj) * l.pq[j])).norm(),
        );
    }
    Ok(s)
}

/// `v` where the line is reliable, NaN elsewhere.
fn mask(v: Vec<f64>, reliable: &[bool]) -> Vec<f64> {
    v.into_iter()
        .zip(reliable)
        .map(|(x, &ok)| if ok { x } else { f64::NAN })
        .collect()
}

/// Phase \[deg\] as drawn and tabulated: in [−315, 45).
fn ph(h: C64) -> f64 {
    est::wrap_deg(h.arg().to_degrees(), -315.0)
}

/// What is read off the estimates: reliable lines, peaks, delays.
struct Analysis {
    reliable: Vec<bool>,
    /// Masked |S| of the three ways.
    s_obs_m: Vec<f64>,
    s_meas_m: Vec<f64>,
    s_pd_m: Vec<f64>,
    f_max: f64,
    resonance: Option<Peak>,
    antiresonance: Option<Peak>,
    delay_y: Option<f64>,
    delay_q: Option<f64>,
    gain_above: f64,
    /// Peaks of S_obs, S_meas, S_pd.
    peaks: [Option<Peak>; 3],
    band_db: Vec<f64>,
}

fn analyse(l: &Lines, s: &Sensitivities, ts: f64) -> Analysis {
    let f = &l.f;
    // Relative to the ideal 1/(jω)².
    let rel = |v: &[C64]| -> Vec<f64> {
        v.iter()
            .zip(f)
            .map(|(h, &fj)| h.norm() / est::double_integrator(fj).norm())
            .collect()
    };
    // Lines where the excitation reached the loop: enough coherence from r
    // to u, or to q̄ (at the resonance u itself is small). The others are
    // kept in frf.csv but neither drawn nor searched.
    let reliable: Vec<bool> = (0..f.len())
        .map(|j| l.coh_ru[j] >= RELIABLE_R_U || l.coh_rq[j] >= RELIABLE_R_Q)
        .collect();
    let (rel_q, rel_y) = (mask(rel(&l.pq), &reliable), mask(rel(&l.py), &reliable));
    let (s_obs_m, s_meas_m, s_pd_m) = (
        mask(s.s_obs.clone(), &reliable),
        mask(s.s_meas.clone(), &reliable),
        mask(s.s_pd.clone(), &reliable),
    );
    let f_max = f.last().copied().unwrap_or(0.0);
    let resonance = peak_of(f, &rel_q, 5.0, 60.0_f64.min(f_max), true);
    let antiresonance = resonance
        .as_ref()
        .and_then(|res| peak_of(f, &rel_q, 5.0, res.f, false));
    let hi_band: Vec<usize> = (0..f.len())
        .filter(|&j| f[j] >= 0.5 * f_max && reliable[j])
        .collect();
    let pick = |v: &[C64]| -> (Vec<f64>, Vec<C64>) {
        (
            hi_band.iter().map(|&j| f[j]).collect(),
            hi_band.iter().map(|&j| v[j]).collect(),
        )
    };
    let (fy, hy) = pick(&l.py);
    let (fq, hq) = pick(&l.pq);
    let gain_above = hi_band.iter().map(|&j| rel_y[j]).sum::<f64>() / hi_band.len().max(1) as f64;
    let peaks = [&s_obs_m, &s_meas_m, &s_pd_m].map(|v| peak_of(f, v, 0.0, f64::INFINITY, true));
    let band_db: Vec<f64> = (0..f.len())
        .filter(|&j| f[j] <= RIGID_BAND_HZ && rel_q[j].is_finite())
        .map(|j| (20.0 * rel_q[j].log10()).abs())
        .collect();
    Analysis {
        reliable,
        s_obs_m,
        s_meas_m,
        s_pd_m,
        f_max,
        resonance,
        antiresonance,
        delay_y: est::delay_samples(&fy, &hy, ts),
        delay_q: est::delay_samples(&fq, &hq, ts),
        gain_above,
        peaks,
        band_db,
    }
}

/// frf.csv: the estimates per line.
fn frf_table(l: &Lines, a: &Analysis) -> String {
    let mut csv = String::from(
        "f_hz,mag_qbar,phase_qbar_deg,mag_y,phase_y_deg,mag_h1_qbar,phase_h1_qbar_deg,mag_ideal,coherence_r_u,coherence_r_qbar,coherence_u_qbar,reliable\n",
    );
    for j in 0..l.f.len() {
        let _ = writeln!(
            csv,
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{}",
            l.f[j],
            l.pq[j].norm(),
            ph(l.pq[j]),
            l.py[j].norm(),
            ph(l.py[j]),
            l.h1[j].norm(),
            ph(l.h1[j]),
            est::double_integrator(l.f[j]).norm(),
            l.coh_ru[j],
            l.coh_rq[j],
            l.coh_uq[j],
            a.reliable[j] as u8
        );
    }
    csv
}

/// sensitivity.csv: |S| per line, three ways.
fn sensitivity_table(l: &Lines, s: &Sensitivities) -> String {
    let mut scsv = String::from("f_hz,abs_S_obs,abs_S_meas,abs_S_pd\n");
    for j in 0..l.f.len() {
        let _ = writeln!(
            scsv,
            "{:?},{:?},{:?},{:?}",
            l.f[j], s.s_obs[j], s.s_meas[j], s.s_pd[j]
        );
    }
    scsv
}

/// The run's facts behind frf.json besides the estimates.
struct Setup<'a> {
    run: &'a Run,
    joint: usize,
    period: usize,
    lines: usize,
    min_speed: f64,
    law: &'a Law,
}

fn summary(su: &Setup, rec: &Record, l: &Lines, a: &Analysis) -> Result<FrfSummary, String> {
    let t = su.run.traj.col("t")?;
    let f = &l.f;
    let s20 = |v: &[f64]| PeakSummary::of(&peak_of(f, v, 15.0, 25.0, true), "|S|");
    let s = |p: &Option<Peak>| PeakSummary::of(p, "|S|");
    Ok(FrfSummary {
        analysed_seconds: [t[rec.k0], t[rec.k1 - 1]],
        antiresonance: PeakSummary::of(&a.antiresonance, "|P|·ω²"),
        beta: su.law.beta,
        coherence_by_band: vec![
            band_coherence(l, 0.0, LOW_BAND_HZ),
            band_coherence(l, LOW_BAND_HZ, f64::INFINITY),
        ],
        delay_band_hz: [0.5 * a.f_max, a.f_max],
        delay_samples_qbar: a.delay_q,
        delay_samples_y: a.delay_y,
        excitation_band_gain: su.run.cfg.reference.excitation_band_gain.clone(),
        excitation_band_hz: su.run.cfg.reference.excitation_band_hz.clone(),
        excitation_rms_rad: su.run.cfg.reference.excitation_rms,
        gain_above_half_band: a.gain_above,
        joint: su.joint,
        kappa_d: su.law.kappa_d,
        kappa_p: su.law.kappa_p,
        lines: su.lines,
        median_coherence_r_u: median(&l.coh_ru),
        median_coherence_u_qbar: median(&l.coh_uq),
        min_speed_share: su.min_speed,
        observer_p: su.law.p_obs,
        reliable_lines: a.reliable.iter().filter(|r| **r).count(),
        reliable_rule: format!("coherence r→u >= {RELIABLE_R_U} or r→q̄ >= {RELIABLE_R_Q}"),
        resonance: PeakSummary::of(&a.resonance, "|P|·ω² (1 = ideal double integrator)"),
        rigid_band: RigidBand {
            reliable_lines: a.band_db.len(),
            up_to_hz: RIGID_BAND_HZ,
            worst_db: a.band_db.iter().copied().reduce(f64::max),
        },
        run: su.run.label(),
        segment_samples: su.period,
        segments: rec.segments,
        sensitivity: SensitivityPeaks {
            S_meas: s(&a.peaks[1]),
            S_meas_15_25_hz: s20(&a.s_meas_m),
            S_obs: s(&a.peaks[0]),
            S_obs_15_25_hz: s20(&a.s_obs_m),
            S_pd: s(&a.peaks[2]),
        },
        unreliable_hz: f
            .iter()
            .zip(&a.reliable)
            .filter(|(_, ok)| !**ok)
            .map(|(&x, _)| x)
            .collect(),
        window: "rectangular, one excitation period per segment, no overlap".into(),
    })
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
    let ts = run.cfg.timing.ts;
    let fs = 1.0 / ts;
    let rc = &run.cfg.reference;
    if rc.excitation_rms <= 0.0 {
        return Err(format!(
            "{}: reference.excitation_rms = 0: the run has no identification excitation",
            run_dir.display()
        ));
    }
    let (period, lines) = excitation(rc, fs)?;
    let law = controller_law(gains, i, ts)?;
    let rec = record(&run, i, min_speed, period)?;
    let l = estimate(&rec, fs, period, lines)?;
    let s = sensitivities(&l, &law, ts)?;
    let a = analyse(&l, &s, ts);
    mkdir(out)?;
    let su = Setup {
        run: &run,
        joint,
        period,
        lines,
        min_speed,
        law: &law,
    };
    let paths = [
        out.join("frf.csv"),
        out.join("sensitivity.csv"),
        out.join("frf.json"),
        out.join("fig3.png"),
        out.join("sensitivity.png"),
    ];
    write(&paths[0], &frf_table(&l, &a))?;
    write(&paths[1], &sensitivity_table(&l, &s))?;
    write(&paths[2], &pretty(&summary(&su, &rec, &l, &a)?))?;
    draw_fig3(&paths[3], &su, &rec, &l, &a)?;
    draw_sensitivity(&paths[4], &su, &l, &a)?;
    Ok(paths.to_vec())
}

/// fig3.png: magnitude, phase and coherence against f.
fn draw_fig3(png: &Path, su: &Setup, rec: &Record, l: &Lines, a: &Analysis) -> Result<(), String> {
    let (f, f_max) = (&l.f, a.f_max);
    let cfg = &su.run.cfg;
    let ts = cfg.timing.ts;
    let pts = |v: &[f64]| -> Vec<(f64, f64)> { f.iter().copied().zip(v.iter().copied()).collect() };
    let mags = |v: &[C64]| -> Vec<f64> { mask(v.iter().map(|h| h.norm()).collect(), &a.reliable) };
    let phases = |v: &[C64]| -> Vec<f64> { mask(v.iter().map(|h| ph(*h)).collect(), &a.reliable) };
    let raw_mags = |v: &[C64]| -> Vec<f64> { v.iter().map(|h| h.norm()).collect() };
    let raw_phases = |v: &[C64]| -> Vec<f64> { v.iter().map(|h| ph(*h)).collect() };
    let ideal: Vec<f64> = f
        .iter()
        .map(|&x| est::double_integrator(x).norm())
        .collect();
    let res_txt = a
        .resonance
        .as_ref()
        .map_or("no resonance found".into(), |r| {
            format!("resonance {:.0} Hz", r.f)
        });
    let anti_txt = a
        .antiresonance
        .as_ref()
        .map_or(String::new(), |x| format!(", anti-resonance {:.0} Hz", x.f));
    let mut mag = Panel::new(
        format!(
            "magnitude: {res_txt}{anti_txt}; above {:.0} Hz {:.2}× the ideal",
            0.5 * f_max,
            a.gain_above
        ),
        "f [Hz]",
        "|P| [rad/(rad/s²)]",
    )
    .log_x()
    .log_y()
    .legend(SeriesLabelPosition::LowerLeft);
    mag.lines.push(Line::new(
        "u → q̄ (eq. 13), referenced to the excitation (actual, thick)",
        pts(&mags(&l.pq)),
        BLUE,
        3,
    ));
    mag.lines.push(Line::new(
        "u → y (encoder, p samples late), referenced",
        pts(&mags(&l.py)),
        ORANGE,
        1,
    ));
    mag.lines.push(
        Line::new(
            "u → q̄, H1 = S_uq̄/S_uu (biased by the feedback)",
            pts(&raw_mags(&l.h1)),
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
            dtxt(a.delay_y),
            dtxt(a.delay_q),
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
        .push(Line::new("u → q̄, referenced", pts(&phases(&l.pq)), BLUE, 3));
    phase.lines.push(Line::new(
        "u → y, referenced",
        pts(&phases(&l.py)),
        ORANGE,
        1,
    ));
    phase
        .lines
        .push(Line::new("u → q̄, H1", pts(&raw_phases(&l.h1)), GREY, 1).dashed());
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
    let coh = coherence_panel(su, rec, l, a);
    chart::figure(
        png,
        (1200, 1300),
        &format!(
            "Fig. 3: FRF of joint {}, actual and ideal dynamics ({})",
            su.joint,
            su.run.label()
        ),
        Layout::Grid(3, 1),
        &[mag, phase, coh],
    )
}

/// Fig. 3's bottom panel: the coherences.
fn coherence_panel(su: &Setup, rec: &Record, l: &Lines, a: &Analysis) -> Panel {
    let pts =
        |v: &[f64]| -> Vec<(f64, f64)> { l.f.iter().copied().zip(v.iter().copied()).collect() };
    let reliable_lines = a.reliable.iter().filter(|r| **r).count();
    let mut coh = Panel::new(
        format!(
            "coherence ({} periods of {} samples averaged); {reliable_lines} of {} lines drawn above (γ² r→u ≥ {RELIABLE_R_U} or r→q̄ ≥ {RELIABLE_R_Q})",
            rec.segments, su.period, su.lines
        ),
        "f [Hz]",
        "γ² [-]",
    )
        .log_x()
        .y(0.0, 1.05)
        .legend(SeriesLabelPosition::LowerRight);
    coh.lines.push(Line::new(
        "r → u (excitation to feedback action)",
        pts(&l.coh_ru),
        BLUE,
        2,
    ));
    coh.lines
        .push(Line::new("r → q̄", pts(&l.coh_rq), ORANGE, 1));
    coh.lines
        .push(Line::new("u → q̄ (of H1)", pts(&l.coh_uq), GREY, 1).dashed());
    coh
}

/// sensitivity.png: |S| in dB, three ways.
fn draw_sensitivity(png: &Path, su: &Setup, l: &Lines, a: &Analysis) -> Result<(), String> {
    let f = &l.f;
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
    let (beta, kappa_p, kappa_d) = (su.law.beta, su.law.kappa_p, su.law.kappa_d);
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
            ptxt(&a.peaks[0])
        ),
        db(&a.s_obs_m),
        BLUE,
        3,
    ));
    sp.lines.push(
        Line::new(
            format!(
                "S measured in closed loop, G_ru/(−ω² + K z^−p); {}",
                ptxt(&a.peaks[1])
            ),
            db(&a.s_meas_m),
            ORANGE,
            1,
        )
        .dots(),
    );
    sp.lines.push(
        Line::new(
            format!(
                "S_pd: C = κp + κd(1 − z⁻¹)/Ts on the FRF u → q̄ (Fig. 3); {}",
                ptxt(&a.peaks[2])
            ),
            db(&a.s_pd_m),
            GREY,
            1,
        )
        .dashed(),
    );
    sp.lines
        .push(Line::new("0 dB", vec![(f[0], 0.0), (a.f_max, 0.0)], RED, 1));
    chart::figure(
        png,
        (1200, 700),
        &format!(
            "Sensitivity of joint {} (section IV) ({})",
            su.joint,
            su.run.label()
        ),
        Layout::Grid(1, 1),
        &[sp],
    )
}

/// The least coherences over the lines in [from, to).
fn band_coherence(l: &Lines, from: f64, to: f64) -> BandCoherence {
    let idx: Vec<usize> = (0..l.f.len())
        .filter(|&j| l.f[j] >= from && l.f[j] < to)
        .collect();
    let least = |v: &[f64]| {
        idx.iter()
            .map(|&j| v[j])
            .reduce(f64::min)
            .unwrap_or(f64::NAN)
    };
    BandCoherence {
        from_hz: idx.first().map_or(from, |&j| l.f[j]),
        to_hz: if to.is_finite() {
            to
        } else {
            l.f.last().copied().unwrap_or(from)
        },
        lines: idx.len(),
        min_r_u: least(&l.coh_ru),
        min_r_qbar: least(&l.coh_rq),
    }
}

fn median(v: &[f64]) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;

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
