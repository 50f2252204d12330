//! `rrr-lab recover --run DIR`: the report of a run whose supervisor died.
//!
//! A supervisor killed mid-run leaves `config.toml`, `trajectory.csv`,
//! `timing.csv` and `run.mcap` as streamed up to its last flush, but no
//! `report.json`. This rebuilds one from the CSVs by feeding their rows,
//! as telemetry, through the supervisor's own [`Monitor`]: the statistics
//! are computed by the one code that computes them live. The result is
//! marked `"complete": false`; process exits are unknown. `run.mcap` is
//! finished too: cut back to its last whole chunk, with the summary and
//! footer written (`mcap_file::recover`), so that readers that seek open it.

use std::path::Path;

use rrr_common::msg::{
    ControlSignals, ControllerTelemetry, PlantTelemetry, FLAG_DEADLINE_MISS, FLAG_MEASURED,
};
use rrr_common::run_report::{PeerState, ProcessReport, Report};
use rrr_common::Config;
use rrr_supervisor::Monitor;

use crate::csv::Table;

/// What `recover` did besides the report.
#[derive(Debug, Default)]
pub struct Recovered {
    pub report: Report,
    /// Bytes of an unterminated last row cut from each CSV (a kill mid-write).
    pub trimmed_bytes: u64,
    /// What finishing `run.mcap` did, if the run has one.
    pub mcap: Option<rrr_supervisor::mcap_file::Recovery>,
}

/// Read `name` in `dir` and cut an unterminated last line off the file.
fn whole_rows(dir: &Path, name: &str, trimmed: &mut u64) -> Result<String, String> {
    let path = dir.join(name);
    let mut text = std::fs::read_to_string(&path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let keep = text.rfind('\n').map_or(0, |i| i + 1);
    if keep < text.len() {
        *trimmed += (text.len() - keep) as u64;
        text.truncate(keep);
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(&path)
            .map_err(|e| format!("cannot open {}: {e}", path.display()))?;
        f.set_len(keep as u64)
            .map_err(|e| format!("cannot trim {}: {e}", path.display()))?;
    }
    Ok(text)
}

fn joints(t: &Table, group: &str, row: usize) -> Result<[f64; 3], String> {
    let c = t.joints(group)?;
    Ok(core::array::from_fn(|i| c[i][row]))
}

/// Rebuild the report of the run in `dir` and write it as `report.json`.
pub fn recover(dir: &Path) -> Result<Recovered, String> {
    if dir.join("report.json").exists() {
        return Err(format!(
            "{} holds report.json: its run is complete, nothing to recover",
            dir.display()
        ));
    }
    let cfg = Config::load(&dir.join("config.toml")).map_err(|e| e.to_string())?;
    let mut out = Recovered::default();
    let traj = Table::parse(
        &whole_rows(dir, "trajectory.csv", &mut out.trimmed_bytes)?,
        "trajectory.csv",
    )?;
    let timing = Table::parse(
        &whole_rows(dir, "timing.csv", &mut out.trimmed_bytes)?,
        "timing.csv",
    )?;
    let mut mon = Monitor::new(&cfg);
    let (tk, mk) = (traj.col("k")?, timing.col("k")?);
    let n = traj.rows().min(timing.rows());
    for i in 0..n {
        if tk[i] != mk[i] {
            return Err(format!(
                "row {}: trajectory.csv has k = {}, timing.csv k = {}",
                i + 1,
                tk[i],
                mk[i]
            ));
        }
        let k = tk[i] as u64;
        let int = |name: &str| -> Result<u64, String> { Ok(timing.col(name)?[i] as u64) };
        let seq = i as u64 + 1;
        let e_bar = joints(&traj, "e_bar", i)?;
        if e_bar.iter().all(|v| v.is_finite()) {
            let signals = ControlSignals {
                e_bar,
                ed_bar: joints(&traj, "ed_bar", i)?,
                v_bar: joints(&traj, "v_bar", i)?,
                s: joints(&traj, "s", i)?,
                s_bound: joints(&traj, "s_bound", i)?,
                u_star: joints(&traj, "u_star", i)?,
                tau: joints(&traj, "tau_cmd", i)?,
                reconstruction: joints(&traj, "reconstruction", i)?,
                q_r: joints(&traj, "q_r", i)?,
            };
            let wake = timing.col("wake_latency_ns")?[i];
            mon.ingest_controller(&ControllerTelemetry {
                seq,
                k,
                wake_latency_ns: wake.max(0.0) as u64,
                signals,
                safe_stop_k: -1,
                flags: if traj.col("measured")?[i] != 0.0 {
                    FLAG_MEASURED
                } else {
                    0
                },
                ..Default::default()
            });
        }
        let sat = joints(&traj, "sat", i)?;
        mon.ingest_plant(&PlantTelemetry {
            seq,
            k,
            tick_ns: int("tick_ns")?,
            tick_lateness_ns: timing.col("tick_lateness_ns")?[i] as i64,
            publish_ns: int("publish_ns")?,
            cmd_recv_ns: int("cmd_recv_ns")?,
            ctrl_recv_ns: int("ctrl_recv_ns")?,
            ctrl_send_ns: int("ctrl_send_ns")?,
            ctrl_compute_ns: int("ctrl_compute_ns")?,
            y: joints(&traj, "y", i)?,
            q_r: joints(&traj, "q_r", i)?,
            q: joints(&traj, "q", i)?,
            qd: joints(&traj, "qd", i)?,
            tau_cmd: joints(&traj, "tau_cmd", i)?,
            tau_applied: joints(&traj, "tau_applied", i)?,
            saturated: sat.map(|s| (s != 0.0) as u8),
            brake_k: -1,
            flags: if timing.col("deadline_miss")?[i] != 0.0 {
                FLAG_DEADLINE_MISS
            } else {
                0
            },
            ..Default::default()
        });
    }
    mon.settle(true);
    mon.out.clear();
    let unknown = |last_k| ProcessReport {
        exit: PeerState::Unknown,
        last_k,
        loop_allocations: 0,
    };
    let mut report = mon.report(unknown(mon.last_plant_k), unknown(mon.last_controller_k));
    report.complete = false;
    let r = &mut report.recording;
    r.last_k = mon.last_plant_k;
    r.supervised_from_start = r.first_k == Some(0);
    r.rows_written = n as u64;
    r.csv_every = cfg.recording.csv_every;
    // The summary and footer a killed writer never wrote, before the
    // report: the report's presence means the other files are complete.
    let mcap = dir.join("run.mcap");
    if mcap.exists() {
        out.mcap = Some(
            rrr_supervisor::mcap_file::recover(&mcap)
                .map_err(|e| format!("cannot finish {}: {e}", mcap.display()))?,
        );
    }
    rrr_supervisor::outputs::write_report(dir, &report)?;
    out.report = report;
    Ok(out)
}
