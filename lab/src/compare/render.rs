//! COMPARE.md, rendered from the typed results (compare.json).

use std::fmt::Write as _;

use super::types::{Compare, Prediction};

/// A measured value as the tables print it (4 significant digits).
pub fn num(v: f64) -> String {
    format!("{v:.3e}")
}

fn opt(v: Option<f64>) -> String {
    v.map_or("-".into(), num)
}

fn margins(p: &Option<Prediction>) -> String {
    p.map_or("- | - | - | - | -".into(), |p| {
        let m = p.margins;
        format!(
            "{} | {} | {} | {} | {}",
            opt(m.phase_margin_deg),
            opt(m.gain_margin_db),
            opt(m.gain_reduction_margin_db),
            num(m.s_peak_db),
            m.unstable_poles.map_or("-".into(), |z| z.to_string())
        )
    })
}

/// The columns of the per-joint table, in order.
pub const COLUMNS: [&str; 14] = [
    "law",
    "joint",
    "max abs e motion [rad]",
    "rms e motion [rad]",
    "max abs e rest [rad]",
    "rms e rest [rad]",
    "e energy 15-35 Hz [rad^2]",
    "tau energy 15-35 Hz [Nm^2]",
    "tau rms [Nm]",
    "sum abs dtau [Nm]",
    "inside S^rs",
    "compute p50 [ns]",
    "compute p99 [ns]",
    "",
];

pub fn compare_md(c: &Compare) -> String {
    let mut md = String::from("# Control laws compared\n\n");
    let _ = writeln!(
        md,
        "Each law through the trio on {}{}: one lockstep run (the measures), one realtime run (the compute time). The motion ends at t = {} s; \"rest\" is after it.\n",
        c.config,
        if c.quick { " (shortened experiment, --quick)" } else { "" },
        c.move_end_s
    );
    let cols = &COLUMNS[..COLUMNS.len() - 1];
    let _ = writeln!(md, "| {} |", cols.join(" | "));
    let _ = writeln!(md, "|{}", "---|".repeat(cols.len()));
    for l in &c.laws {
        for (i, j) in l.joints.iter().enumerate() {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                l.name,
                i + 1,
                num(j.max_e_motion),
                num(j.rms_e_motion),
                num(j.max_e_rest),
                num(j.rms_e_rest),
                num(j.e_band_energy),
                num(j.tau_band_energy),
                num(j.tau_rms),
                num(j.tau_variation),
                opt(j.inside_srs),
                l.compute_p50_ns,
                l.compute_p99_ns
            );
        }
    }
    md.push_str("\n## Stability limits\n\n");
    let _ = writeln!(
        md,
        "Measured: lockstep trio runs over the knob (stable = complete, no safe stop, max|e| bounded, inside S^rs after first entry for sliding laws). Predicted: L = −C·P on the identified FRF of joint 1 ({}), C the law's impulse response z → u*; unstable where the Nyquist count of 1 + L finds closed-loop poles outside the unit circle.\n",
        c.frf.as_deref().unwrap_or("none given")
    );
    md.push_str("| law | knob | stable up to | first unstable | predicted unstable from | PM at limit [deg] | GM at limit [dB] | GM down at limit [dB] | S peak at limit [dB] | poles outside | runs |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for l in &c.laws {
        if let Some(k) = &l.limit {
            let _ = writeln!(
                md,
                "| {} | {} [{}] | {} | {} | {} | {} | {} |",
                l.name,
                k.knob,
                k.unit,
                opt(k.stable_max),
                opt(k.unstable_min),
                opt(k.predicted_unstable_min),
                margins(&k.predicted_at_limit),
                k.points.len()
            );
        }
    }
    md.push_str("\n## Predicted loop at the config's parameters (joint 1)\n\n| law | PM [deg] | GM [dB] | GM down [dB] | S peak [dB] | poles outside |\n|---|---|---|---|---|---|\n");
    for l in &c.laws {
        let _ = writeln!(md, "| {} | {} |", l.name, margins(&l.predicted));
    }
    if !c.notes.is_empty() {
        md.push_str("\n## Notes\n\n");
        for n in &c.notes {
            let _ = writeln!(md, "- {n}");
        }
    }
    md
}
