//! `rrr-lab loop-shape`: tunes `pid-notch` on an identified FRF u* → y at
//! the crossover asked. The loop is L = C(e^{jωTs})·P over the FRF's lines,
//! C the law's own discrete response (`PidNotchJoint::response`), so the
//! margins are those of what the controller computes. Per joint: the notch
//! at the line where P rises most above the rigid body 1/ω², the lead
//! centred near the crossover, kp setting |L| = 1 there; the rest by a grid
//! search for the largest integral gain kp/ti that keeps PM ≥ 35°,
//! GM ≥ 6 dB, ‖S‖∞ ≤ 6 dB and a stable Nyquist count (`margins`).

use std::path::PathBuf;

use rrr_common::cli::{config_values, edit_config_text, CmdResult, Failure, OrFail};
use rrr_common::Config;
use rrr_controller::laws::pid_notch::{JointParams, PidNotchJoint, KEYS};
use serde::{Deserialize, Serialize};

use crate::loop_analysis::{read_frf_csv, Frf};
use crate::margins::{margins, with_rigid_extension, Margins};
use crate::paper::frf_estimate::C64;

/// The targets of issue 30: PM \[deg\], GM \[dB\], ‖S‖∞ \[dB\].
pub const MIN_PHASE_MARGIN_DEG: f64 = 35.0;
pub const MIN_GAIN_MARGIN_DB: f64 = 6.0;
pub const MAX_S_PEAK_DB: f64 = 6.0;

/// One joint's tuned controller and its loop on the FRF.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointDesign {
    pub params: JointParams,
    /// The identified mode the notch sits on \[Hz\].
    pub mode_hz: f64,
    pub margins: Margins,
    /// PM, GM and ‖S‖∞ all within the targets.
    pub meets_targets: bool,
}

/// The three joints' design at one crossover.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Design {
    pub crossover_hz: f64,
    pub joints: [JointDesign; 3],
}

impl Design {
    /// The `--set controller.pid_notch.<key>=[..]` edits that put it in a config.
    pub fn sets(&self) -> Vec<String> {
        KEYS.iter()
            .enumerate()
            .map(|(n, key)| {
                let v = self.joints.map(|j| j.params.values()[n]);
                format!(
                    "controller.pid_notch.{key}=[{:?}, {:?}, {:?}]",
                    v[0], v[1], v[2]
                )
            })
            .collect()
    }
}

/// L = C·P on the lines of `frf`.
pub fn loop_gain(p: &JointParams, frf: &Frf, ts: f64) -> Vec<(f64, C64)> {
    let c = PidNotchJoint::new(p, ts);
    frf.iter()
        .map(|&(f, h)| (f, c.response(f, ts) * h))
        .collect()
}

/// |P| at `f` by log-log interpolation between the lines around it.
fn magnitude_at(frf: &Frf, f: f64) -> Option<f64> {
    let w = frf.windows(2).find(|w| w[0].0 <= f && f <= w[1].0)?;
    let ((fa, a), (fb, b)) = (w[0], w[1]);
    let t = (f / fa).ln() / (fb / fa).ln();
    Some((a.norm().ln() * (1.0 - t) + b.norm().ln() * t).exp())
}

/// The line above 1.5 fc where |P|·ω² (≈ 1 for a rigid double integrator)
/// peaks, and whether it rises there to twice its level at the first line:
/// a mode worth a notch.
fn mode_hz(frf: &Frf, fc: f64) -> Option<(f64, bool)> {
    let rise = |&(f, h): &(f64, C64)| h.norm() * (2.0 * std::f64::consts::PI * f).powi(2);
    let base = rise(frf.first()?);
    frf.iter()
        .filter(|x| x.0 > 1.5 * fc)
        .max_by(|a, b| rise(a).total_cmp(&rise(b)))
        .map(|x| (x.0, rise(x) > 2.0 * base))
}

/// How far `m` is from the targets (0: it meets them), and whether its
/// crossover is the one asked.
fn shortfall(m: &Margins, fc: f64) -> f64 {
    if m.unstable_poles != Some(0) {
        return 10.0;
    }
    let pm = m.phase_margin_deg.unwrap_or(-180.0);
    let gm = m.gain_margin_db.unwrap_or(f64::INFINITY);
    let off = m.crossover_hz.map_or(1.0, |f| (f / fc - 1.0).abs());
    (MIN_PHASE_MARGIN_DEG - pm).max(0.0) / MIN_PHASE_MARGIN_DEG
        + (MIN_GAIN_MARGIN_DB - gm).max(0.0) / MIN_GAIN_MARGIN_DB
        + (m.s_peak_db - MAX_S_PEAK_DB).max(0.0) / MAX_S_PEAK_DB
        + (off - 0.05).max(0.0)
}

/// The grid of shapes, relative to the crossover ωc: lead ratio α, the
/// lead's centre over ωc, ti·ωc, the low-pass over fc, the notch's damping
/// and depth.
fn shapes() -> impl Iterator<Item = [f64; 6]> {
    let alpha = [3.0, 4.0, 6.0, 8.0, 10.0, 13.0, 16.0, 20.0, 25.0, 32.0];
    let centre = [0.8, 1.0, 1.25, 1.5];
    let ti = [1.0, 1.25, 1.5, 2.0, 3.0, 4.0, 6.0, 10.0, 20.0];
    let lowpass = [3.0, 4.0, 6.0, 8.0, 12.0];
    let zeta = [0.1, 0.2, 0.35, 0.5, 0.7];
    let depth = [0.02, 0.05, 0.1, 0.3];
    alpha.into_iter().flat_map(move |a| {
        centre.into_iter().flat_map(move |c| {
            ti.into_iter().flat_map(move |t| {
                lowpass.into_iter().flat_map(move |l| {
                    zeta.into_iter()
                        .flat_map(move |z| depth.into_iter().map(move |d| [a, c, t, l, z, d]))
                })
            })
        })
    })
}

/// One joint's design at crossover `fc` \[Hz\]: the largest integral gain
/// kp/ti that meets the targets, then the smallest ‖S‖∞; when none
/// does, the shape closest to them (`meets_targets` false).
pub fn design_joint(frf: &Frf, ts: f64, fc: f64, integral_max: f64) -> Result<JointDesign, String> {
    let nyquist = 0.5 / ts;
    if !(fc > 0.0 && fc < nyquist) {
        return Err(format!(
            "--crossover-hz = {fc} must be in (0, {nyquist}) Hz"
        ));
    }
    let p_fc = magnitude_at(frf, fc)
        .ok_or_else(|| format!("--crossover-hz = {fc} is outside the FRF's reliable lines"))?;
    let (mode, resonant) = mode_hz(frf, fc).ok_or("the FRF has no reliable line above 1.5 fc")?;
    let wc = 2.0 * std::f64::consts::PI * fc;
    let extended = with_rigid_extension(frf);
    let mut best: Option<(bool, f64, f64, JointDesign)> = None;
    for [alpha, centre, ti, lp, zeta, depth] in shapes() {
        // No mode: no notch (depth 1), one shape per other parameters.
        let depth = if resonant { depth } else { 1.0 };
        let td = alpha.sqrt() / (centre * wc);
        let lowpass_hz = lp * fc;
        if lowpass_hz >= 0.9 * nyquist || alpha / td >= 2.0 * std::f64::consts::PI * 0.9 * nyquist {
            continue;
        }
        let mut params = JointParams {
            kp: 1.0,
            ti: ti / wc,
            td,
            lead_ratio: alpha,
            notch_hz: mode,
            notch_zeta: zeta,
            notch_depth: depth,
            lowpass_hz,
            integral_max,
        };
        let unit = PidNotchJoint::new(&params, ts).response(fc, ts).norm() * p_fc;
        params.kp = 1.0 / unit;
        let m = margins(&loop_gain(&params, &extended, ts));
        let miss = shortfall(&m, fc);
        let meets = miss == 0.0;
        // Feasible first; among them the largest integral gain kp/ti (the
        // low-frequency disturbance rejection: Åström, Panagopoulos &
        // Hägglund's MIGO rule, max ki subject to the robustness bounds),
        // then ‖S‖∞; else the smallest shortfall.
        let (k1, k2) = if meets {
            (-params.kp / params.ti, m.s_peak_db)
        } else {
            (miss, 0.0)
        };
        let better = best.as_ref().is_none_or(|(bm, b1, b2, _)| {
            (meets && !bm) || (meets == *bm && (k1 < *b1 || (k1 == *b1 && k2 < *b2)))
        });
        if better {
            let d = JointDesign {
                params,
                mode_hz: mode,
                margins: m,
                meets_targets: meets,
            };
            best = Some((meets, k1, k2, d));
        }
    }
    best.map(|b| b.3)
        .ok_or_else(|| format!("no shape fits below Nyquist at --crossover-hz = {fc}"))
}

/// The three joints' design on their FRFs at crossover `fc`.
pub fn design(frfs: [&Frf; 3], ts: f64, fc: f64, integral_max: [f64; 3]) -> Result<Design, String> {
    let mut joints = Vec::with_capacity(3);
    for (i, frf) in frfs.iter().enumerate() {
        joints.push(
            design_joint(frf, ts, fc, integral_max[i])
                .map_err(|e| format!("joint {}: {e}", i + 1))?,
        );
    }
    let joints: [JointDesign; 3] = joints.try_into().map_err(|_| "three joints".to_string())?;
    Ok(Design {
        crossover_hz: fc,
        joints,
    })
}

/// `rrr-lab loop-shape`'s flags.
#[derive(clap::Args, Clone, Debug)]
pub struct LoopShapeArgs {
    /// frf.csv of `paper frf`: joint 1's identified FRF u* → y.
    #[arg(long)]
    pub frf: PathBuf,
    /// Joint 2's and 3's FRF (same columns); joint 1's when absent.
    #[arg(long)]
    pub frf2: Option<PathBuf>,
    #[arg(long)]
    pub frf3: Option<PathBuf>,
    /// The crossover to shape the loops at \[Hz\].
    #[arg(long)]
    pub crossover_hz: f64,
    /// The config to copy: its Ts, and its μ as the integral's clamp.
    #[arg(long, default_value = "config/default.toml")]
    pub config: PathBuf,
    /// Where the copy with `[controller.pid_notch]` replaced goes.
    #[arg(long)]
    pub out: PathBuf,
}

/// `text` with `[controller.pid_notch]` set to `d` (comments kept; the
/// section appended when the config has none), checked with every law.
pub fn write_section(text: &str, d: &Design) -> Result<String, String> {
    let mut text = text.to_string();
    if config_values(&text, &["controller.pid_notch".into()]).is_err() {
        text.push_str("\n[controller.pid_notch]\n");
        for key in KEYS {
            text.push_str(&format!("{key} = [1.0, 1.0, 1.0]\n"));
        }
    }
    let text = edit_config_text(&text, &d.sets())?;
    let cfg = Config::from_toml_str(&text).map_err(|e| e.to_string())?;
    rrr_controller::laws::check(&cfg).map_err(|e| e.to_string())?;
    Ok(text)
}

fn print(d: &Design, sources: &[String; 3]) {
    println!(
        "{:>5} {:>6} {:>9} {:>7} {:>7} {:>5} {:>6} {:>6} {:>6} {:>7} {:>15} {:>15}  FRF",
        "joint",
        "mode",
        "kp",
        "ti",
        "td",
        "alpha",
        "n_zeta",
        "n_dpth",
        "lp_hz",
        "fc_hz",
        "PM deg",
        "GM dB @ Hz"
    );
    let o = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.1}"));
    for (i, j) in d.joints.iter().enumerate() {
        let (p, m) = (&j.params, &j.margins);
        println!(
            "{:>5} {:>6.1} {:>9.1} {:>7.4} {:>7.4} {:>5.1} {:>6.2} {:>6.2} {:>6.1} {:>7} {:>15} {:>8} @ {:>4}  {}",
            i + 1,
            j.mode_hz,
            p.kp,
            p.ti,
            p.td,
            p.lead_ratio,
            p.notch_zeta,
            p.notch_depth,
            p.lowpass_hz,
            o(m.crossover_hz),
            o(m.phase_margin_deg),
            o(m.gain_margin_db),
            o(m.gain_margin_hz),
            sources[i]
        );
        println!(
            "      ||S||inf = {:.2} dB @ {:.0} Hz{}",
            m.s_peak_db,
            m.s_peak_hz,
            if j.meets_targets {
                ""
            } else {
                "  MISSES a target"
            }
        );
    }
}

/// Run `rrr-lab loop-shape`: bad flags or FRFs exit 2; a joint that misses
/// a target is written anyway and exits 1, naming it.
pub fn main(a: &LoopShapeArgs) -> CmdResult {
    let text = std::fs::read_to_string(&a.config)
        .map_err(|e| format!("cannot read config {}: {e}", a.config.display()))
        .or_bad_input()?;
    let cfg = Config::from_toml_str(&text)
        .map_err(|e| format!("{e} [in {}]", a.config.display()))
        .or_bad_input()?;
    let paths = [
        a.frf.clone(),
        a.frf2.clone().unwrap_or_else(|| a.frf.clone()),
        a.frf3.clone().unwrap_or_else(|| a.frf.clone()),
    ];
    let mut frfs = Vec::with_capacity(3);
    for p in &paths {
        frfs.push(
            read_frf_csv(p)
                .map_err(|e| format!("--frf {}: {e}", p.display()))
                .or_bad_input()?,
        );
    }
    let d = design(
        [&frfs[0], &frfs[1], &frfs[2]],
        cfg.timing.ts,
        a.crossover_hz,
        cfg.controller.dsmc.mu,
    )
    .or_bad_input()?;
    print(&d, &paths.map(|p| p.display().to_string()));
    let out = write_section(&text, &d).or_runtime()?;
    rrr_common::cli::write_file(&a.out, &out).or_runtime()?;
    println!("# wrote {}", a.out.display());
    let missed: Vec<String> = (1..=3)
        .filter(|&i| !d.joints[i - 1].meets_targets)
        .map(|i| i.to_string())
        .collect();
    if missed.is_empty() {
        return Ok(());
    }
    Err(Failure::runtime(format!(
        "joint {} misses PM >= {MIN_PHASE_MARGIN_DEG} deg, GM >= {MIN_GAIN_MARGIN_DB} dB or ||S||inf <= {MAX_S_PEAK_DB} dB at {} Hz (the config is written; see the table)",
        missed.join(", "),
        a.crossover_hz
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// The rigid joint under computed torque as the tuner sees it: the
    /// double integrator Ts²/2·(z + 1)/(z − 1)² with the p = 2 delay, u* → y.
    fn rigid_frf() -> (Frf, f64) {
        let ts = 1e-3;
        let frf = (10..=2000)
            .map(|i| {
                let f = 0.1 * i as f64;
                let z = C64::from_polar(1.0, 2.0 * PI * f * ts);
                (
                    f,
                    (z + 1.0) / ((z - 1.0) * (z - 1.0)) * (0.5 * ts * ts) * z.powi(-2),
                )
            })
            .collect();
        (frf, ts)
    }

    /// The margins the design reports are the textbook ones of its loop on
    /// the known FRF: PM = 180° + ∠L at |L| = 1, GM = −20 log|L| at
    /// ∠L = −180°, each found by bisection on the analytic double
    /// integrator, and ‖S‖∞ within the targets.
    #[test]
    fn the_tuned_loop_on_the_double_integrator_has_its_textbook_margins() {
        let (frf, ts) = rigid_frf();
        let d = design_joint(&frf, ts, 8.0, 1e3).unwrap();
        assert!(d.meets_targets, "{d:?}");
        let c = PidNotchJoint::new(&d.params, ts);
        let l = |f: f64| {
            let z = C64::from_polar(1.0, 2.0 * PI * f * ts);
            let p = (z + 1.0) / ((z - 1.0) * (z - 1.0)) * (0.5 * ts * ts) * z.powi(-2);
            c.response(f, ts) * p
        };
        let bisect = |g: &dyn Fn(f64) -> f64, mut a: f64, mut b: f64| {
            for _ in 0..60 {
                let m = 0.5 * (a + b);
                if (g(a) > 0.0) == (g(m) > 0.0) {
                    a = m
                } else {
                    b = m
                }
            }
            0.5 * (a + b)
        };
        let fc = bisect(&|f| l(f).norm().ln(), 4.0, 12.0);
        assert!((fc - 8.0).abs() < 1e-3, "|L| = 1 at {fc} Hz");
        let m = d.margins;
        assert!((m.crossover_hz.unwrap() - fc).abs() < 0.01, "{m:?}");
        let pm = 180.0 + l(fc).arg().to_degrees();
        assert!(
            (m.phase_margin_deg.unwrap() - pm).abs() < 0.1,
            "{m:?} vs {pm}"
        );
        let f180 = bisect(
            &|f| l(f).im,
            m.gain_margin_hz.unwrap() - 1.0,
            m.gain_margin_hz.unwrap() + 1.0,
        );
        let gm = -20.0 * l(f180).norm().log10();
        assert!(
            (m.gain_margin_db.unwrap() - gm).abs() < 0.05,
            "{m:?} vs {gm}"
        );
        assert!(pm >= MIN_PHASE_MARGIN_DEG && gm >= MIN_GAIN_MARGIN_DB);
        assert!(m.s_peak_db <= MAX_S_PEAK_DB, "{m:?}");
    }

    #[test]
    fn a_crossover_outside_the_lines_is_refused() {
        let (frf, ts) = rigid_frf();
        let e = design_joint(&frf, ts, 0.5, 1e3).unwrap_err();
        assert!(e.contains("--crossover-hz"), "{e}");
        assert!(design_joint(&frf, ts, 600.0, 1e3).is_err());
    }

    #[test]
    fn its_edits_name_every_key_of_the_section() {
        let (frf, ts) = rigid_frf();
        let j = design_joint(&frf, ts, 6.0, 1e3).unwrap();
        let d = Design {
            crossover_hz: 6.0,
            joints: [j; 3],
        };
        let sets = d.sets();
        assert_eq!(sets.len(), KEYS.len());
        let kp = j.params.kp;
        assert_eq!(
            sets[0],
            format!("controller.pid_notch.kp=[{kp:?}, {kp:?}, {kp:?}]")
        );
    }
}
