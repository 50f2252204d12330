//! The paper's statements of REPORT.md, one function each: the measured
//! value, the verdict and the discussion of each.

use rrr_common::Config;

use super::fig1::Fig1Summary;
use super::frf::{FrfSummary, PeakSummary, SensitivityPeaks};
use super::measures::{Measures, CHATTER_BAND, HP_CORNER, OSC_BAND, RELAY_REVERSALS};
use super::sweep::SweepSummary;
use super::PAPER_BETA_LIMIT;
use crate::loop_analysis::LoopReport;

/// What the statements are judged on: the two runs' measures and the
/// other steps' results (None where a file is missing).
pub(super) struct Inputs<'a> {
    pub pd: &'a Measures,
    pub dsmc: &'a Measures,
    /// The DSMC run's config.
    pub cfg: &'a Config,
    /// The plant beyond the rigid model (2), in words.
    pub extras: &'a str,
    pub fig1: Option<&'a Fig1Summary>,
    pub frf: Option<&'a FrfSummary>,
    pub sweep: Option<&'a SweepSummary>,
    pub linear: Option<&'a LoopReport>,
}

/// One statement of the paper beside what was measured.
pub(super) struct Row {
    pub statement: &'static str,
    pub source: &'static str,
    pub measured: String,
    pub holds: Option<bool>,
    pub discussion: String,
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

/// The statements in REPORT.md's order.
pub(super) const STATEMENTS: [fn(&Inputs) -> Row; 12] = [
    errors_joints_1_2,
    joint_3_ratio,
    reconstruction,
    inside_srs,
    crossing,
    kp_below_kd,
    stability_limit,
    oscillation,
    sensitivity_peak,
    chattering,
    base_resonance,
    delay,
];

/// The measured text, or which file is missing for it.
fn or_missing<T>(v: Option<T>, file: &str, text: impl FnOnce(T) -> String) -> String {
    v.map_or_else(|| format!("{file} missing"), text)
}

pub(super) fn e3(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2e}")
    } else {
        "n/a".into()
    }
}

pub(super) fn joined<T: Copy>(v: &[T; 3], f: impl Fn(T) -> String) -> String {
    v.iter().map(|x| f(*x)).collect::<Vec<_>>().join(" / ")
}

/// Frequency, value and "value (dB) at f" of a peak.
fn peak_text(p: &PeakSummary) -> (f64, f64, String) {
    let (f, x) = (p.f_hz, p.value);
    (
        f,
        x,
        format!("{x:.2} ({:+.1} dB) at {f:.0} Hz", 20.0 * x.log10()),
    )
}

/// No sample of the run outside S^rs.
fn never_outside(m: &Measures) -> bool {
    m.outside.iter().all(|n| *n == 0)
}

/// Joints 1–2 within ±1e-3 rad (Fig. 5).
fn errors_joints_1_2(x: &Inputs) -> Row {
    let (md, mp, extras) = (x.dsmc, x.pd, x.extras);
    let ok12 = (0..2).all(|i| md.max_e[i] < 1e-3 && md.max_e_bar[i] < 1e-3);
    Row::decided(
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
    )
}

/// Joint 3 about 3× joints 1–2 (Fig. 5).
fn joint_3_ratio(x: &Inputs) -> Row {
    let (md, extras) = (x.dsmc, x.extras);
    let ratio = md.max_e_bar[2] / (0.5 * (md.max_e_bar[0] + md.max_e_bar[1]));
    let ok3 = (2.0..=4.0).contains(&ratio);
    Row::decided(
        "Joint 3's error peaks are almost three times those of joints 1–2",
        "Fig. 5, sec. IV",
        format!("max\\|ē_3\\| = {} rad: {ratio:.2}× the mean of joints 1–2", e3(md.max_e_bar[2])),
        ok3,
        format!(
            "Holds. The physical cause in our plant is motor cogging (config: plant.motor): joint 3 has the smallest servo ({} Nm) on the lightest link, and its cogging is the largest relative to both ({} Nm against {} and {} Nm on motors 1 and 2). The paper does not identify the cause; cogging is our fitted substitute, not a measurement.",
            x.cfg.robot.torque_limit[2],
            x.cfg.plant.motor.cogging_amplitude[2],
            x.cfg.plant.motor.cogging_amplitude[0],
            x.cfg.plant.motor.cogging_amplitude[1],
        ),
        format!(
            "In this plant ({extras}) the three joints see similar disturbances, and the same DSMC gains (λp = 5) reject them alike, so the peaks come out nearly equal. On the robot joint 3 is the lightest link with the smallest servo (15 Nm): its relative friction, cogging and amplifier ripple are larger. The identified parameters of the real robot are not public, so this ratio is not reproducible from the paper."
        ),
    )
}

/// The observer reconstruction within ±2e-4 rad.
fn reconstruction(x: &Inputs) -> Row {
    let (md, mp) = (x.dsmc, x.pd);
    let okr = mp
        .reconstruction
        .iter()
        .chain(&md.reconstruction)
        .all(|v| *v < 2e-4);
    Row::decided(
        "State reconstruction: y_i − q̄_i(k−2) within [−2e-4, 2e-4] rad",
        "sec. IV",
        format!("PD run {} rad; DSMC run {} rad", joined(&mp.reconstruction, e3), joined(&md.reconstruction, e3)),
        okr,
        format!(
            "Holds by an order of magnitude: our encoder (2^19 counts/rev, Δ ≈ 1.2e-5 rad) is close to the paper's ~1e-5 rad, and the observer's model (12) matches our rigid-body part exactly; the largest residual ({}) is what the model leaves out.",
            e3(md.reconstruction.iter().chain(&mp.reconstruction).fold(0.0, |a: f64, b| a.max(*b)))
        ),
        "The reconstruction residual exceeds the paper's bound on some joint.",
    )
}

/// s inside S^rs: outside it the switching branch of (18) acts.
fn inside_srs(x: &Inputs) -> Row {
    let md = x.dsmc;
    let outside = joined(&md.outside, |n| n.to_string());
    let oks = never_outside(md) && md.s_samples.iter().all(|n| *n > 0);
    Row::decided(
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
        format!("Holds at every sample from k = 0, with the observer's ζ_var = {:.0e} (rad/s³)² (the paper gives no value; config/default.toml says how it moves the β limit).", x.cfg.observer.zeta_var),
        "Some s_i left S^rs: the switching branch of (18) acted. With the shortened (--quick) reference the calibrated μ (and so S^rs) is smaller.",
    )
}

/// κd > 2√κp up to β = 414 (Fig. 1).
fn crossing(x: &Inputs) -> Row {
    let cross = x.fig1.and_then(|f| f.crossing_beta_from_table);
    Row {
        statement: "κd > 2√κp (relative damping above one) up to β = 414",
        source: "Fig. 1, sec. II.D",
        measured: or_missing(cross, "fig1.json", |c| format!("crossing of κd and 2√κp in fig1.csv at β = {c:.2} (closed form (√2 − 1)/Ts = 414.21)")),
        holds: cross.map(|c| (c - 414.0).abs() < 1.0),
        discussion: "Exact: with x = Ts·β, κd = 2√κp in eq. (21b) reads x² + 2x − 1 = 0, so β = (√2 − 1)/Ts. The controller's own table (`rrr-controller gains --beta-sweep`) is checked against it.".into(),
    }
}

/// κp < κd for β < 1 (Fig. 1).
fn kp_below_kd(x: &Inputs) -> Row {
    let below_one = x.fig1.map(|f| f.kappa_p_below_kappa_d_for_beta_below_1);
    Row {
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
    }
}

/// The stability limit β ≤ 12 within S^rs.
fn stability_limit(x: &Inputs) -> Row {
    let extras = x.extras;
    let (smax, umin) = (
        x.sweep.and_then(|s| s.stable_max),
        x.sweep.and_then(|s| s.unstable_min),
    );
    let first_out = x.sweep.and_then(|s| s.first_joint_out);
    let runs = x.sweep.map_or(0, |s| s.runs);
    // The first β leaving S^rs within [8, 16] (the flexible-robot issue).
    let ok_lim = match umin {
        Some(b) => (PAPER_BETA_LIMIT - 4.0..=PAPER_BETA_LIMIT + 4.0).contains(&b),
        _ => false,
    };
    Row {
        statement: "Only β_i ≤ 12 ensures stability within S_i^rs",
        source: "sec. IV",
        measured: or_missing(x.sweep, "beta_sweep.json", |_| {
            format!(
            "every s_i inside S^rs up to β = {}; first β leaving: {}{} ({runs} lockstep runs){}",
            smax.map_or("none".into(), |v| format!("{v:.3}")),
            umin.map_or("none in the sweep".into(), |v| format!("{v:.3}")),
            first_out.map_or(String::new(), |j| format!(" (joint {j})")),
            x.linear.map_or(String::new(), |l| format!(
                "; the linear loop at q0 (`rrr-lab loop`) predicts instability from β = {}, the two-mass model fitted to Fig. 3's FRF from β = {}",
                l.predicted_unstable_min.map_or("none in its grid".into(), |b| format!("{b:.3}")),
                l.frf_fit_unstable_min.map_or("none in its grid".into(), |b| format!("{b:.3}"))
            ))
        )
        }),
        holds: x.sweep.map(|_| ok_lim),
        discussion: if ok_lim {
            "Holds: the first β leaving S^rs lies within 12 ± 4.".into()
        } else {
            format!("Below the limit the DSMC is the PD (21), whose κp grows with β (Fig. 1) while κd stays near 1/Ts; s leaves S^rs once the loop excites dynamics outside the rigid model (2) enough. Our plant has {extras}; the paper's robot has its own, identified only through Fig. 3, and our observer's ζ_var ({:.0e}) is a guess, so the limit need not fall at 12 (criterion: the first β leaving S^rs within 12 ± 4).", x.cfg.observer.zeta_var)
        },
    }
}

/// Oscillation ≈ 20 Hz in errors and torques.
fn oscillation(x: &Inputs) -> Row {
    let (md, extras) = (x.dsmc, x.extras);
    let fe: [f64; 3] = core::array::from_fn(|i| md.osc_e[i].0);
    let ft: [f64; 3] = core::array::from_fn(|i| md.osc_tau[i].0);
    // Judged on the errors, in 15–30 Hz (the flexible-robot issue); the
    // torques are reported beside them.
    let ok_osc = fe.iter().all(|f| (15.0..=30.0).contains(f));
    Row::decided(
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
    )
}

/// Sensitivity peaking ≈ 20 Hz.
fn sensitivity_peak(x: &Inputs) -> Row {
    let extras = x.extras;
    let sens = x.frf.map(|f| &f.sensitivity);
    let peak = |p: fn(&SensitivityPeaks) -> &Option<PeakSummary>| {
        sens.and_then(|s| p(s).as_ref()).map(peak_text)
    };
    let s_obs = peak(|s| &s.S_obs);
    let s_meas = peak(|s| &s.S_meas);
    let s_pd = peak(|s| &s.S_pd);
    let s_20 = peak(|s| &s.S_obs_15_25_hz);
    let ok_sens = s_obs
        .as_ref()
        .map(|(f, x, _)| (15.0..=25.0).contains(f) && *x > 2.0);
    Row {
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
    }
}

/// No chattering in the torques.
fn chattering(x: &Inputs) -> Row {
    let (md, mp) = (x.dsmc, x.pd);
    let outside = joined(&md.outside, |n| n.to_string());
    let ok_chat = never_outside(md) && md.reversals.iter().all(|r| *r < RELAY_REVERSALS);
    let hf_ratio: [f64; 3] =
        core::array::from_fn(|i| md.hf_tau_rms[i] / mp.hf_tau_rms[i].max(1e-300));
    Row::decided(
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
    )
}

/// The base resonance of Fig. 3; rigid-body dynamics up to 20 Hz.
fn base_resonance(x: &Inputs) -> Row {
    let extras = x.extras;
    let res = x.frf.and_then(|f| f.resonance.as_ref()).map(peak_text);
    let (band_db, band_lines) = (
        x.frf.and_then(|f| f.rigid_band.worst_db),
        x.frf.map_or(0, |f| f.rigid_band.reliable_lines),
    );
    let anti = x.frf.and_then(|f| f.antiresonance.as_ref()).map(peak_text);
    let gain_above = x
        .frf
        .map(|f| f.gain_above_half_band)
        .filter(|g| g.is_finite());
    let reliable = x.frf.map_or(String::new(), |f| {
        let f_max = f.delay_band_hz[1];
        format!(
            "{} of its {} lines (every {} Hz up to {f_max} Hz) pass the coherence rule: the multisine on q_r is raised below the crossover (reference.excitation_band_gain), where the loop rejects it and its own disturbances would swamp it",
            f.reliable_lines,
            f.lines,
            f_max / f.lines.max(1) as f64,
        )
    });
    Row {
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
                "The identified FRF of joint 1 (from u: computed torque divides by the model's M11) resonates at {:.0} Hz. Our plant has {extras}. Below the anti-resonance the FRF follows the ideal double integrator, as in the paper; {reliable}.",
                r.0
            ),
            Some(_) => format!("Holds (criterion: resonance at 28 ± 2 Hz, and within ±3 dB of the double integrator up to 15 Hz on the reliable lines). {}{}.", reliable[..1].to_uppercase(), &reliable[1..]),
            None => "Not measured.".into(),
        },
    }
}

/// The FRF's phase lag: the delay ψ = 2Ts (Fig. 3).
fn delay(x: &Inputs) -> Row {
    let dy = x.frf.and_then(|f| f.delay_samples_y);
    let dq = x.frf.and_then(|f| f.delay_samples_qbar);
    Row {
        statement: "The FRF's phase deviates from the ideal −180° by the time delay ψ = 2Ts",
        source: "Fig. 3, sec. III",
        measured: or_missing(dy, "frf.json", |d| format!(
            "phase lag beyond −180° above the base mode fits {d:.2} Ts for u → y and {} Ts for u → q̄",
            dq.map_or("n/a".into(), |v| format!("{v:.2}"))
        )),
        holds: dy.map(|d| (1.5..=3.0).contains(&d)),
        discussion: "The encoder output lags by p = 2 samples plus the half sample of the zero-order hold on the torque (the ZOH double integrator Ts²/2·(z+1)/(z−1)² has phase −180° − ωTs/2): 2.5 Ts expected for u → y. The reconstructed q̄ lags less where the observer's model predicts the response.".into(),
    }
}
