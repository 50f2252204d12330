//! `paper fig1`: Fig. 1, κp, κd of eq. (21b) and 2√κp against β
//! (fig1.png, fig1.csv, fig1.json).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::prelude::SeriesLabelPosition;
use rrr_controller::dsmc::{critical_damping_beta, equivalent_pd};
use rrr_controller::gains::BetaSweep;
use serde::{Deserialize, Serialize};

use super::{mkdir, pretty, read_json, write};
use crate::chart::{self, Layout, Line, Panel, BLUE, GREEN, GREY, RED};

/// fig1.json (read by `paper report`). Fields in the order written.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Fig1Summary {
    #[serde(rename = "Ts")]
    pub ts: f64,
    /// (√2 − 1)/Ts, where κd = 2√κp in eq. (21b).
    pub crossing_beta: f64,
    /// The same from `rrr-controller gains --beta-sweep --json`, when given.
    pub crossing_beta_controller: Option<f64>,
    /// The sign change of κd − 2√κp in fig1.csv.
    pub crossing_beta_from_table: Option<f64>,
    pub kappa_d_above_two_sqrt_kappa_p_below_crossing: bool,
    pub kappa_p_below_kappa_d_for_beta_below_1: bool,
    /// Rows of fig1.csv.
    pub rows: usize,
}

/// One row of fig1.csv: β, κp, κd, 2√κp.
type Row = (f64, f64, f64, f64);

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
    let controller_crossing = gains
        .map(|path| check_controller(path, ts, cross, &mut betas))
        .transpose()?;
    betas.retain(|b| b.is_finite() && *b >= 0.0);
    betas.sort_by(f64::total_cmp);
    betas.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * b.abs().max(1e-12));
    let rows: Vec<Row> = betas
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
    let summary = Fig1Summary {
        ts,
        crossing_beta: cross,
        crossing_beta_controller: controller_crossing,
        crossing_beta_from_table: data_crossing,
        kappa_d_above_two_sqrt_kappa_p_below_crossing: rows
            .iter()
            .filter(|r| r.0 < cross * 0.999)
            .all(|r| r.2 > r.3),
        kappa_p_below_kappa_d_for_beta_below_1: rows
            .iter()
            .filter(|r| r.0 > 0.0 && r.0 < 1.0)
            .all(|r| r.1 < r.2),
        rows: rows.len(),
    };
    let (csv_path, json_path, png) = (
        out.join("fig1.csv"),
        out.join("fig1.json"),
        out.join("fig1.png"),
    );
    write(&csv_path, &csv)?;
    write(&json_path, &pretty(&summary))?;
    draw(&png, &rows, cross, ts)?;
    Ok(vec![png, csv_path, json_path])
}

/// The controller's own table (`rrr-controller gains --beta-sweep --json`),
/// checked against the closed form (21b); its β join `betas`. Its crossing.
fn check_controller(path: &Path, ts: f64, cross: f64, betas: &mut Vec<f64>) -> Result<f64, String> {
    let g: BetaSweep = read_json(path)?;
    for (n, r) in g.rows.iter().enumerate() {
        let (beta, kp, kd) = (r.beta, r.kappa_p, r.kappa_d);
        let (ep, ed) = equivalent_pd(beta, ts);
        if (kp - ep).abs() > 1e-9 * ep.abs().max(1.0) || (kd - ed).abs() > 1e-9 * ed.abs().max(1.0)
        {
            return Err(format!(
                "{}: rows[{n}] (β = {beta}) differs from eq. (21b) at Ts = {ts} s",
                path.display()
            ));
        }
        betas.push(beta);
    }
    let c = g.crossing_beta;
    if (c - cross).abs() > 1e-6 * cross {
        return Err(format!(
            "{}: crossing_beta {c} differs from (√2 − 1)/Ts = {cross}",
            path.display()
        ));
    }
    Ok(c)
}

/// fig1.png: the three panels.
fn draw(png: &Path, rows: &[Row], cross: f64, ts: f64) -> Result<(), String> {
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
        png,
        (1100, 1300),
        &format!(
            "Fig. 1: equivalent PD gains of the DSMC, eq. (21b), Ts = {} ms",
            ts * 1e3
        ),
        Layout::Grid(3, 1),
        &[top, mid, bottom],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::csv::Table;

    #[test]
    fn fig1_writes_its_files_and_finds_the_crossing() {
        let dir = std::env::temp_dir().join(format!("rrr-paper-fig1-{}", std::process::id()));
        let files = fig1(&dir, None, 1e-3).unwrap();
        assert_eq!(files.len(), 3);
        let s: Fig1Summary = read_json(&dir.join("fig1.json")).unwrap();
        let c = s.crossing_beta_from_table.unwrap();
        assert!((c - 414.2136).abs() < 0.01, "{c}");
        assert!(s.kappa_p_below_kappa_d_for_beta_below_1);
        let csv = Table::read(&dir.join("fig1.csv")).unwrap();
        assert!(csv.rows() > 500);
        assert!(fig1(&dir, None, -1.0).is_err());
        assert!(fig1(&dir, Some(&dir.join("absent.json")), 1e-3).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
