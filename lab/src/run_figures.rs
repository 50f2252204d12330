//! `rrr-lab plot --run DIR`: the paper's figures (Figs. 4–6) and the
//! latency percentiles of one run directory, each as PNG and SVG in DIR.
//!
//! Text is drawn with DejaVu Sans compiled into the binary (plotters'
//! `ab_glyph` backend), so no system font is needed.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use plotters::style::RGBColor;
use rrr_common::clock::utc_rfc3339;
use rrr_common::config::ReferenceConfig;
use rrr_common::{Config, Reference};

use crate::chart::{self, zip, Layout, Line, Panel, JOINT};
use crate::csv::Table;
use crate::welch;

/// A second quantity and limits, after the joints' colours.
const SECOND: RGBColor = chart::ORANGE;
const LIMIT: RGBColor = chart::RED;
/// Welch segments that cover an error record, for its CPS.
const CPS_SEGMENTS: usize = 3;

/// Every figure of a run, in the order written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Figure {
    Reference,
    Errors,
    Torques,
    Sliding,
    Latency,
}

impl Figure {
    pub const ALL: [Figure; 5] = [
        Figure::Reference,
        Figure::Errors,
        Figure::Torques,
        Figure::Sliding,
        Figure::Latency,
    ];

    /// File stem: `<stem>.png` and `<stem>.svg`.
    pub fn stem(self) -> &'static str {
        match self {
            Figure::Reference => "reference",
            Figure::Errors => "errors",
            Figure::Torques => "torques",
            Figure::Sliding => "sliding",
            Figure::Latency => "latency",
        }
    }

    /// Width × height \[px\].
    pub fn size(self) -> (u32, u32) {
        match self {
            Figure::Errors => (1500, 1050),
            Figure::Latency => (1400, 900),
            _ => (1200, 900),
        }
    }

    fn title(self) -> &'static str {
        match self {
            Figure::Reference => "Fig. 4: reference motion",
            Figure::Errors => "Fig. 5: tracking errors and their cumulative power spectra",
            Figure::Torques => "Fig. 6 (left): control torques, eq. (2)",
            Figure::Sliding => "Fig. 6 (right): s_i(t) and Sʳˢ = {|s_i| < ε_i T_s}",
            Figure::Latency => "Latency: round trip and tick lateness",
        }
    }
}

/// Write every figure of the run in `dir` as PNG and SVG into `dir`; the
/// paths written, PNG then SVG per figure.
pub fn plot_run(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let run = Run::load(dir)?;
    let mut written = Vec::new();
    for fig in Figure::ALL {
        let title = format!("{} ({})", fig.title(), run.label);
        let (layout, panels) = match fig {
            Figure::Reference => (Layout::Grid(3, 1), reference_panels(&run)?),
            Figure::Errors => (Layout::Grid(3, 2), error_panels(&run)?),
            Figure::Torques => (Layout::Grid(3, 1), torque_panels(&run)?),
            Figure::Sliding => (Layout::Grid(3, 1), sliding_panels(&run)?),
            Figure::Latency => {
                let (top, strip) = latency_panels(&run)?;
                (Layout::Stacked(0.62), vec![top, strip])
            }
        };
        for ext in ["png", "svg"] {
            let path = dir.join(format!("{}.{ext}", fig.stem()));
            chart::figure(&path, fig.size(), &title, layout, &panels)?;
            written.push(path);
        }
    }
    Ok(written)
}

// ---------------------------------------------------------------- the run

/// What the figures need from the run's config.toml.
struct Settings {
    /// Ts \[s\]
    ts: f64,
    mode: String,
    law: String,
    /// \[s\]; None: not in the config.
    command_deadline: Option<f64>,
    /// \[Nm\]
    torque_limit: [f64; 3],
    reference: ReferenceConfig,
}

impl Settings {
    /// From the full `Config`; failing that (a run recorded under another
    /// config schema), from just the fields the figures read.
    fn parse(text: &str, name: &str) -> Result<Self, String> {
        let strict = match Config::from_toml_str(text) {
            Ok(c) => {
                return Ok(Self {
                    ts: c.timing.ts,
                    mode: c.timing.mode.name().into(),
                    law: c.controller.law.clone(),
                    command_deadline: Some(c.timing.command_deadline),
                    torque_limit: c.robot.torque_limit,
                    reference: c.reference,
                })
            }
            Err(e) => e.to_string(),
        };
        let fail = |what: &str| format!("{name}: {strict}; nor does it hold {what}");
        let v: toml::Table = toml::from_str(text).map_err(|e| format!("{name}: {e}"))?;
        let get = |path: &[&str]| {
            path.iter()
                .try_fold(None::<&toml::Value>, |at, k| match at {
                    None => v.get(*k).map(Some),
                    Some(t) => t.get(*k).map(Some),
                })
                .flatten()
        };
        let num = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
        let text_of = |path: &[&str]| {
            get(path)
                .and_then(|x| x.as_str())
                .unwrap_or("?")
                .to_string()
        };
        let ts = get(&["timing", "ts"])
            .and_then(num)
            .filter(|t| t.is_finite() && *t > 0.0)
            .ok_or_else(|| fail("timing.ts > 0"))?;
        let limits: Vec<f64> = get(&["robot", "torque_limit"])
            .and_then(|x| x.as_array())
            .map(|a| a.iter().filter_map(num).collect())
            .unwrap_or_default();
        let torque_limit: [f64; 3] = limits
            .try_into()
            .map_err(|_| fail("robot.torque_limit = [3 numbers]"))?;
        let reference: ReferenceConfig = get(&["reference"])
            .cloned()
            .and_then(|r| r.try_into().ok())
            .ok_or_else(|| fail("a valid [reference]"))?;
        Ok(Self {
            ts,
            mode: text_of(&["timing", "mode"]),
            law: text_of(&["controller", "law"]),
            command_deadline: get(&["timing", "command_deadline"]).and_then(num),
            torque_limit,
            reference,
        })
    }
}

struct Run {
    /// "run NAME: mode, controller, date", in every title.
    label: String,
    cfg: Settings,
    traj: Table,
    timing: Table,
}

impl Run {
    fn load(dir: &Path) -> Result<Self, String> {
        let d = dir.display();
        if !dir.is_dir() {
            return Err(format!("{d} holds no run (no such directory)"));
        }
        if !dir.join("trajectory.csv").is_file() {
            return Err(format!("{d} holds no run (no trajectory.csv)"));
        }
        let cfg_path = dir.join("config.toml");
        let cfg_text = std::fs::read_to_string(&cfg_path)
            .map_err(|e| format!("cannot read {}: {e}", cfg_path.display()))?;
        let cfg = Settings::parse(&cfg_text, &cfg_path.display().to_string())?;
        let traj = Table::read(&dir.join("trajectory.csv"))?;
        if traj.rows() < 2 {
            return Err(format!(
                "{d}/trajectory.csv holds {} samples, too few to plot",
                traj.rows()
            ));
        }
        let timing = Table::read(&dir.join("timing.csv"))?;

        // Mode and controller from report.json, else from the config.
        let report_path = dir.join("report.json");
        let run = rrr_common::run_report::Report::read(dir)
            .ok()
            .map(|r| r.run);
        let mode = run
            .as_ref()
            .map_or(cfg.mode.clone(), |r| r.mode.name().into());
        let controller = run.map_or(cfg.law.clone(), |r| r.controller.clone());
        let when = std::fs::metadata(&report_path)
            .and_then(|m| m.modified())
            .unwrap_or_else(|_| SystemTime::now());
        let name = dir
            .canonicalize()
            .ok()
            .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_else(|| d.to_string());
        let label = format!("run {name}: {mode}, {controller}, {}", utc_stamp(when));
        Ok(Self {
            label,
            cfg,
            traj,
            timing,
        })
    }

    fn fs(&self) -> f64 {
        1.0 / self.cfg.ts
    }
}

/// "YYYY-MM-DD HH:MM UTC".
fn utc_stamp(t: SystemTime) -> String {
    let s = utc_rfc3339(t);
    format!("{} {} UTC", &s[..10], &s[11..16])
}

// ---------------------------------------------------------------- panels

/// A panel of a run's figure: the x range given, the legend in the emptiest
/// corner, ticks as many decimals as the axis' span needs.
fn panel(caption: impl Into<String>, x_desc: &str, y_desc: &str, x: (f64, f64)) -> Panel {
    let mut p = Panel::new(caption, x_desc, y_desc).x(x.0, x.1);
    p.legend = None;
    p.x_fmt = |v, _, _| chart::plain_tick(v);
    p.y_fmt = chart::span_tick;
    p
}

/// x of a percentile curve, 1/(1 − p), as the percentile p.
fn percentile_tick(x: f64) -> String {
    let p = 100.0 * (1.0 - 1.0 / x);
    let s = format!("{p:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if x < 1.5 {
        format!("{s} %")
    } else {
        format!("{s} % (1 in {})", x.round())
    }
}

// ---------------------------------------------------------------- figures

fn time_span(t: &[f64]) -> (f64, f64) {
    let lo = t
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    let hi = t
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (0.0, 1.0)
    }
}

/// Fig. 4: q_r, q̇_r, q̈_r of every joint, exact from the configured profile.
fn reference_panels(run: &Run) -> Result<Vec<Panel>, String> {
    let t = run.traj.col("t")?;
    let r = Reference::from_config(&run.cfg.reference);
    let pts: Vec<_> = t.iter().map(|&t| r.at(t)).collect();
    type Get = fn(&rrr_common::reference::RefPoint, usize) -> f64;
    let quantities: [(&str, &str, Get); 3] = [
        ("position q_r", "q_r [rad]", |p, i| p.q[i]),
        ("speed dq_r/dt", "dq_r/dt [rad/s]", |p, i| p.qd[i]),
        (
            "acceleration d²q_r/dt²",
            "d²q_r/dt² [rad/s²]",
            |p, i| p.qdd[i],
        ),
    ];
    Ok(quantities
        .iter()
        .map(|(what, unit, get)| {
            let mut p = panel(format!("reference {what}"), "t [s]", unit, time_span(t));
            for i in 0..3 {
                // Thinner lines on top, so coinciding joints stay visible.
                p.lines.push(Line::new(
                    format!("joint {}", i + 1),
                    zip(t, pts.iter().map(|q| get(q, i))),
                    JOINT[i],
                    3 - i as u32,
                ));
            }
            p
        })
        .collect())
}

/// The longest stretch of finite samples (ē is NaN where the controller never answered).
fn longest_finite(x: &[f64]) -> &[f64] {
    x.split(|v| !v.is_finite())
        .max_by_key(|r| r.len())
        .unwrap_or(&[])
}

/// CPS line of one error signal on a log frequency axis (bin 0 left out).
fn cps_line(name: &str, x: &[f64], fs: f64, color: RGBColor, width: u32) -> Line {
    match welch::cps(x, fs, CPS_SEGMENTS) {
        Ok((f, c)) => {
            // Welch's Hann weighting makes the total differ from the variance
            // of a non-stationary record: show both.
            let total = c.last().copied().unwrap_or(0.0);
            let mean = x.iter().sum::<f64>() / x.len() as f64;
            let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / x.len() as f64;
            let label = format!("CPS of {name}: total {total:.2e} rad² (variance {var:.2e} rad²)");
            Line::new(label, f.into_iter().zip(c).skip(1).collect(), color, width)
        }
        Err(e) => Line::new(format!("no CPS of {name}: {e}"), Vec::new(), color, width),
    }
}

/// Fig. 5: true e = q − q_r and reconstructed ē (eq. 13) per joint; right,
/// their cumulative power spectra.
fn error_panels(run: &Run) -> Result<Vec<Panel>, String> {
    let t = run.traj.col("t")?;
    let (q, q_r, e_bar) = (
        run.traj.joints("q")?,
        run.traj.joints("q_r")?,
        run.traj.joints("e_bar")?,
    );
    let fs = run.fs();
    let mut panels = Vec::new();
    for i in 0..3 {
        let e: Vec<f64> = q[i].iter().zip(q_r[i]).map(|(q, r)| q - r).collect();
        let mut left = panel(
            format!("joint {}: position error", i + 1),
            "t [s]",
            "error [rad]",
            time_span(t),
        );
        left.lines.push(Line::new(
            "e = q − q_r (true)",
            zip(t, e.iter().copied()),
            JOINT[0],
            2,
        ));
        left.lines.push(Line::new(
            "ē (observer, eq. 13)",
            zip(t, e_bar[i].iter().copied()),
            SECOND,
            1,
        ));
        panels.push(left);

        let len = e.len();
        let df = fs / welch::covering_segment(len, CPS_SEGMENTS).max(1) as f64;
        let mut right = panel(
            format!("joint {}: cumulative power spectrum", i + 1),
            "f [Hz]",
            "CPS [rad²]",
            (df, fs / 2.0),
        );
        right.log_x = true;
        right.y_zero = true;
        right.lines.push(cps_line("e", &e, fs, JOINT[0], 2));
        right
            .lines
            .push(cps_line("ē", longest_finite(e_bar[i]), fs, SECOND, 1));
        panels.push(right);
    }
    Ok(panels)
}

/// Fig. 6 left: computed τ (eq. 2) and the τ the plant applied, with ±τ_max.
fn torque_panels(run: &Run) -> Result<Vec<Panel>, String> {
    let t = run.traj.col("t")?;
    let (cmd, applied) = (run.traj.joints("tau_cmd")?, run.traj.joints("tau_applied")?);
    let span = time_span(t);
    Ok((0..3)
        .map(|i| {
            let lim = run.cfg.torque_limit[i];
            let mut p = panel(format!("joint {}: torque", i + 1), "t [s]", "τ [Nm]", span);
            p.lines.push(Line::new(
                "τ commanded",
                zip(t, cmd[i].iter().copied()),
                JOINT[0],
                2,
            ));
            p.lines.push(Line::new(
                "τ applied",
                zip(t, applied[i].iter().copied()),
                SECOND,
                1,
            ));
            p.limits(format!("±τ_max = {lim} Nm"), span, lim, LIMIT);
            p
        })
        .collect())
}

/// Fig. 6 right: s_i(t) (eq. 15) inside the band S^rs = {|s| < ε_i T_s}.
fn sliding_panels(run: &Run) -> Result<Vec<Panel>, String> {
    let t = run.traj.col("t")?;
    let (s, bound) = (run.traj.joints("s")?, run.traj.joints("s_bound")?);
    Ok((0..3)
        .map(|i| {
            let pairs = s[i]
                .iter()
                .zip(bound[i])
                .filter(|(s, b)| s.is_finite() && b.is_finite());
            let (inside, n) = pairs.fold((0usize, 0usize), |(a, n), (s, b)| {
                (a + usize::from(s.abs() < *b), n + 1)
            });
            let share = if n > 0 {
                format!(
                    "{:.2} % of {n} samples inside Sʳˢ",
                    100.0 * inside as f64 / n as f64
                )
            } else {
                "no s(k) recorded".into()
            };
            let mut p = panel(
                format!("joint {}: s_{} ({share})", i + 1, i + 1),
                "t [s]",
                "s [rad/s]",
                time_span(t),
            );
            p.lines.push(Line::new(
                format!("s_{}", i + 1),
                zip(t, s[i].iter().copied()),
                JOINT[0],
                1,
            ));
            p.bounds("±ε T_s: bounds of Sʳˢ", t, bound[i], LIMIT);
            p
        })
        .collect())
}

/// Percentile curve of `v`: x = 1/(1 − p) = "1 in N" (HdrHistogram's
/// plot), y the value at that percentile; about 600 log-spaced points.
fn percentile_curve(v: &[f64]) -> Vec<(f64, f64)> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        return Vec::new();
    }
    let mut out: Vec<(f64, f64)> = Vec::new();
    let steps = 600;
    let mut last = usize::MAX;
    for j in 0..=steps {
        let x = (n as f64).powf(j as f64 / steps as f64); // 1 ..= n
        let i = ((n as f64 - n as f64 / x).floor() as usize).min(n - 1);
        if i != last {
            out.push((n as f64 / (n - i) as f64, s[i]));
            last = i;
        }
    }
    out
}

fn quantile(v: &[f64], p: f64) -> f64 {
    let mut s: Vec<f64> = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return f64::NAN;
    }
    s[((p * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1]
}

/// Percentile curves of round trip and tick lateness, and lateness over
/// time with the deadline misses marked.
fn latency_panels(run: &Run) -> Result<(Panel, Panel), String> {
    let tm = &run.timing;
    let k = tm.col("k")?;
    let rtt: Vec<f64> = tm
        .col("rtt_ns")?
        .iter()
        .filter(|v| **v >= 0.0)
        .map(|v| v / 1e3)
        .collect();
    let late: Vec<f64> = tm
        .col("tick_lateness_ns")?
        .iter()
        .map(|v| v / 1e3)
        .collect();
    let miss = tm.col("deadline_miss")?;
    let ts = run.cfg.ts;

    let n = rtt.len().max(late.len()).max(10) as f64;
    let mut top = panel(
        "percentile distribution (x: 1 in N = 1/(1 − p), log)",
        "percentile",
        "latency [µs]",
        (1.0, n),
    );
    top.log_x = true;
    top.x_fmt = |v, _, _| percentile_tick(v);
    let stats = |v: &[f64]| {
        format!(
            "n = {}, p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
            v.len(),
            quantile(v, 0.5),
            quantile(v, 0.99),
            quantile(v, 1.0)
        )
    };
    let missed = tm.col("rtt_ns")?.iter().filter(|v| **v < 0.0).count();
    top.lines.push(Line::new(
        format!("round trip y(k) → τ(k) ({}, {missed} missed)", stats(&rtt)),
        percentile_curve(&rtt),
        JOINT[0],
        2,
    ));
    top.lines.push(Line::new(
        format!("tick lateness ({})", stats(&late)),
        percentile_curve(&late),
        SECOND,
        2,
    ));
    if let Some(d) = run
        .cfg
        .command_deadline
        .map(|d| d * 1e6)
        .filter(|d| d.is_finite())
    {
        top.lines.push(
            Line::new(
                format!("command deadline {d:.0} µs"),
                vec![(1.0, d), (n, d)],
                LIMIT,
                1,
            )
            .dashed(),
        );
    }

    let t: Vec<f64> = k.iter().map(|k| k * ts).collect();
    let mut strip = panel(
        "tick lateness over time",
        "t [s]",
        "tick lateness [µs]",
        time_span(&t),
    );
    strip.lines.push(Line::new(
        "tick lateness",
        zip(&t, late.iter().copied()),
        SECOND,
        1,
    ));
    let (lo, hi) = chart::pad_range(
        late.iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min),
        late.iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::NEG_INFINITY, f64::max),
    );
    let misses: Vec<f64> = t
        .iter()
        .zip(miss)
        .filter(|(_, m)| **m != 0.0)
        .map(|(t, _)| *t)
        .collect();
    if misses.is_empty() {
        strip
            .lines
            .push(Line::new("no deadline misses", Vec::new(), LIMIT, 1));
    }
    for (j, &tm) in misses.iter().enumerate() {
        let pts = vec![(tm, lo), (tm, hi)];
        strip.lines.push(if j == 0 {
            Line::new(
                format!("deadline miss ({} of {})", misses.len(), t.len()),
                pts,
                LIMIT,
                1,
            )
        } else {
            Line::unlabelled(pts, LIMIT, 1)
        });
    }
    Ok((top, strip))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates() {
        assert_eq!(
            utc_stamp(std::time::UNIX_EPOCH + std::time::Duration::from_secs(86_400 + 3_723)),
            "1970-01-02 01:02 UTC"
        );
    }

    #[test]
    fn percentile_curve_runs_from_min_to_max() {
        let v: Vec<f64> = (1..=1000).map(f64::from).collect();
        let c = percentile_curve(&v);
        assert_eq!(c.first(), Some(&(1.0, 1.0)));
        assert_eq!(c.last(), Some(&(1000.0, 1000.0)));
        // x = 1/(1 − p): at x = 10 (p = 90 %) the value is the 90th percentile.
        let near10 = c.iter().find(|p| p.0 >= 10.0).unwrap();
        assert!((near10.1 - 901.0).abs() <= 2.0, "{near10:?}");
        assert!(c.windows(2).all(|w| w[1].0 > w[0].0 && w[1].1 >= w[0].1));
        assert!(percentile_curve(&[]).is_empty());
        assert_eq!(percentile_tick(1.0), "0 %");
        assert_eq!(percentile_tick(100.0), "99 % (1 in 100)");
        assert_eq!(percentile_tick(1000.0), "99.9 % (1 in 1000)");
    }

    #[test]
    fn a_dir_without_a_run_is_a_clear_error() {
        let dir = std::env::temp_dir().join(format!("rrr-plot-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = plot_run(&dir).err().unwrap();
        assert!(
            e.contains("holds no run (no trajectory.csv)")
                && e.contains(&dir.display().to_string()),
            "{e}"
        );
        let e = plot_run(&dir.join("absent")).err().unwrap();
        assert!(e.contains("holds no run"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn degenerate_runs_plot_without_panicking() {
        let dir = std::env::temp_dir().join(format!("rrr-plot-unit-tiny-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("config.toml"), default_toml()).unwrap();
        // Three samples, the controller never answered, no timing rows, no report.json.
        let mut traj = rrr_common::trajectory_csv::header();
        for k in 0..3u64 {
            let row = rrr_common::trajectory_csv::TrajectoryRow {
                k,
                t: k as f64 * 1e-3,
                ctrl: rrr_common::msg::ControlSignals::NAN,
                tau_cmd: [1e300, -1e300, f64::INFINITY],
                ..Default::default()
            };
            row.write_csv(&mut traj);
        }
        std::fs::write(dir.join("trajectory.csv"), traj).unwrap();
        std::fs::write(
            dir.join("timing.csv"),
            "k,tick_ns,tick_lateness_ns,rtt_ns,deadline_miss\n",
        )
        .unwrap();
        let files = plot_run(&dir).unwrap();
        assert_eq!(files.len(), 2 * Figure::ALL.len());
        assert!(files
            .iter()
            .all(|f| std::fs::metadata(f).is_ok_and(|m| m.len() > 0)));
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn default_toml() -> String {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/default.toml"
        ))
        .unwrap()
    }

    #[test]
    fn settings_come_from_the_config_or_from_an_other_schema() {
        let strict = Settings::parse(&default_toml(), "config.toml").unwrap();
        assert_eq!(strict.torque_limit, [60.0, 30.0, 15.0]);
        assert_eq!(strict.ts, 0.001);
        // A run recorded under another config schema: the figures' fields suffice.
        let other = default_toml() + "\n[section_of_another_version]\nx = 1\n";
        assert!(Config::from_toml_str(&other).is_err());
        let lenient = Settings::parse(&other, "config.toml").unwrap();
        assert_eq!(lenient.torque_limit, strict.torque_limit);
        assert_eq!(lenient.reference, strict.reference);
        assert_eq!(
            (lenient.ts, lenient.command_deadline),
            (strict.ts, strict.command_deadline)
        );
        assert_eq!(
            (lenient.mode.as_str(), lenient.law.as_str()),
            (strict.mode.as_str(), strict.law.as_str())
        );
        // Without what the figures need it is an error naming the file and the field.
        let no_ref = other.replace("[reference]", "[reference_gone]");
        let e = Settings::parse(&no_ref, "run/config.toml").err().unwrap();
        assert!(
            e.contains("run/config.toml") && e.contains("[reference]"),
            "{e}"
        );
        assert!(Settings::parse("not toml = = 1", "c.toml").is_err());
    }
}
