//! `paper fig6`: Fig. 6, the torques and s_i in S^rs of one run; and the
//! PD vs DSMC errors of `paper report` (pd_vs_dsmc.png).

use std::path::{Path, PathBuf};

use plotters::prelude::SeriesLabelPosition;

use super::measures::{errors, finite_max_abs};
use super::{mkdir, Run};
use crate::chart::{self, zip, Layout, Line, Panel, BLUE, GREY, ORANGE, RED};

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
pub(crate) fn draw_pd_vs_dsmc(pd: &Run, dsmc: &Run, path: &Path) -> Result<(), String> {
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
                    run.cfg.controller.law.to_uppercase(),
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
