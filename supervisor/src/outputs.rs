//! What a run leaves in its directory: the report, the CSVs, and
//! recordings that robotics and latency tools open: an MCAP file (Foxglove,
//! `mcap` CLI) and HdrHistogram `.hgrm` percentile distributions.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use rrr_common::report::Report;
use serde_json::json;

use crate::Monitor;

/// Every file of a run. Each is written to a temporary name and renamed;
/// the report goes last, so its presence means the others are complete.
pub fn write_run(dir: &Path, mon: &Monitor, report: &Report) -> Result<(), String> {
    let write = |name: &str, text: &str| {
        let path = dir.join(name);
        let tmp = dir.join(format!(".{name}.tmp"));
        std::fs::write(&tmp, text)
            .and_then(|_| std::fs::rename(&tmp, &path))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))
    };
    write("config.toml", &mon.config_toml)?;
    write("trajectory.csv", &mon.trajectory_csv())?;
    write("timing.csv", &mon.timing_csv())?;
    write_hgrms(dir, mon)?;
    write_mcap(&dir.join("run.mcap"), mon)?;
    write("report.json", &report.to_json())
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

/// The summary the supervisor prints at the end of a run.
pub fn summary(r: &Report, out: &Path) -> String {
    let mut s = String::new();
    let t = &r.timing;
    let _ = writeln!(
        s,
        "rrr run: {} {} , {} of {} samples, Ts = {} s",
        r.run.mode.name(),
        r.run.controller.name(),
        r.run.samples,
        r.run.planned_samples,
        r.run.ts
    );
    for (name, h) in t.latencies() {
        let _ = writeln!(
            s,
            "  {name:<20} p50 {:>8} us  p99 {:>8} us  p999 {:>8} us  max {:>8} us",
            us(h.p50),
            us(h.p99),
            us(h.p999),
            us(h.max)
        );
    }
    let _ = writeln!(
        s,
        "  deadline misses {} (longest run {}), late commands {}, lost telemetry {}",
        t.deadline_misses, t.longest_miss_run, t.late_commands, r.faults.lost_telemetry
    );
    for (i, j) in r.sliding.joints.iter().enumerate() {
        let _ = writeln!(
            s,
            "  joint {}: max|e| {:.3e} rad, s inside S^rs {:.2} %, max|s|/s_bound {:.3}, max|y - qbar(k-p)| {:.2e} rad",
            i + 1,
            r.tracking.max_abs_error_rad[i],
            100.0 * j.inside_fraction,
            j.max_abs_s_over_bound,
            r.observer.max_abs_reconstruction_error_rad[i],
        );
    }
    let _ = writeln!(
        s,
        "  plant: {}, controller: {}; files in {}",
        r.processes.plant.exit,
        r.processes.controller.exit,
        out.display()
    );
    s
}

/// JSON-schema type of one MCAP message field.
#[derive(Clone, Copy)]
enum Ty {
    Int,
    Num,
    Bool,
    /// One value per joint.
    Joints,
}

/// Which channel of `run.mcap` carries a field.
#[derive(Clone, Copy, PartialEq)]
enum Chan {
    Plant,
    Controller,
    Both,
}

/// Every field of the two MCAP channels: channel, name, type, description.
const FIELDS: &[(Chan, &str, Ty, &str)] = &[
    (Chan::Both, "k", Ty::Int, ""),
    (Chan::Both, "t", Ty::Num, "k*Ts [s]"),
    (
        Chan::Plant,
        "q_r",
        Ty::Joints,
        "reference in effect (the controller's, the stop profile after a safe stop) [rad]",
    ),
    (Chan::Plant, "y", Ty::Joints, "encoder output y(k) [rad]"),
    (Chan::Plant, "q", Ty::Joints, "true joint position [rad]"),
    (Chan::Plant, "qd", Ty::Joints, "true joint speed [rad/s]"),
    (Chan::Plant, "e", Ty::Joints, "true error q - q_r [rad]"),
    (Chan::Plant, "tau_cmd", Ty::Joints, "[Nm]"),
    (
        Chan::Plant,
        "tau_applied",
        Ty::Joints,
        "after saturation [Nm]",
    ),
    (Chan::Plant, "tick_lateness_ns", Ty::Int, ""),
    (Chan::Plant, "rtt_ns", Ty::Int, ""),
    (Chan::Plant, "deadline_miss", Ty::Bool, ""),
    (Chan::Plant, "braking", Ty::Bool, ""),
    (Chan::Plant, "flags", Ty::Int, ""),
    (
        Chan::Controller,
        "e_bar",
        Ty::Joints,
        "reconstructed error [rad] (eq. 13)",
    ),
    (Chan::Controller, "ed_bar", Ty::Joints, "[rad/s]"),
    (Chan::Controller, "v_bar", Ty::Joints, "[rad/s^2]"),
    (
        Chan::Controller,
        "s",
        Ty::Joints,
        "switching function (eq. 15) [rad/s]",
    ),
    (
        Chan::Controller,
        "s_bound",
        Ty::Joints,
        "half-width of S^rs (eq. 19a) [rad/s]",
    ),
    (Chan::Controller, "u_star", Ty::Joints, "[rad/s^2] (eq. 17)"),
    (Chan::Controller, "tau", Ty::Joints, "[Nm] (eq. 2)"),
    (
        Chan::Controller,
        "reconstruction",
        Ty::Joints,
        "y(k) - qbar(k-p) [rad]",
    ),
    (Chan::Controller, "compute_ns", Ty::Int, ""),
    (Chan::Controller, "wake_latency_ns", Ty::Int, ""),
    (Chan::Controller, "safe_stop", Ty::Bool, ""),
];

/// The JSON schema of `chan`'s messages.
fn json_schema(title: &str, chan: Chan) -> String {
    let props: serde_json::Map<String, serde_json::Value> = FIELDS
        .iter()
        .filter(|f| f.0 == chan || f.0 == Chan::Both)
        .map(|&(_, name, ty, desc)| {
            let mut v = match ty {
                Ty::Int => json!({"type": "integer"}),
                Ty::Num => json!({"type": "number"}),
                Ty::Bool => json!({"type": "boolean"}),
                Ty::Joints => json!({"type": "array", "items": {"type": "number"}}),
            };
            if !desc.is_empty() {
                v["description"] = json!(desc);
            }
            (name.to_string(), v)
        })
        .collect();
    json!({"type": "object", "title": title, "properties": props}).to_string()
}

fn finite(v: [f64; 3]) -> serde_json::Value {
    // JSON has no NaN: a missing value is null.
    json!(v.map(|x| if x.is_finite() { Some(x) } else { None }))
}

/// `run.mcap`: channels `/rrr/plant` and `/rrr/controller`, JSON messages
/// with JSON schemas, one message per sample k on each, log time = k·Ts.
pub fn write_mcap(path: &Path, mon: &Monitor) -> Result<(), String> {
    let err = |e: mcap::McapError| format!("cannot write {}: {e}", path.display());
    let file = std::fs::File::create(path)
        .map_err(|e| format!("cannot create {}: {e}", path.display()))?;
    let mut w = mcap::Writer::new(BufWriter::new(file)).map_err(err)?;
    let plant_schema = w
        .add_schema(
            "rrr.PlantTelemetry",
            "jsonschema",
            json_schema("rrr.PlantTelemetry", Chan::Plant).as_bytes(),
        )
        .map_err(err)?;
    let ctrl_schema = w
        .add_schema(
            "rrr.ControllerTelemetry",
            "jsonschema",
            json_schema("rrr.ControllerTelemetry", Chan::Controller).as_bytes(),
        )
        .map_err(err)?;
    let meta = BTreeMap::new();
    let plant_ch = w
        .add_channel(plant_schema, "/rrr/plant", "json", &meta)
        .map_err(err)?;
    let ctrl_ch = w
        .add_channel(ctrl_schema, "/rrr/controller", "json", &meta)
        .map_err(err)?;
    let ts_ns = (mon.ts * 1e9).round() as u64;
    // rows() yields one row per plant sample, in the same order.
    for (seq, (p, row)) in mon.plant.iter().flatten().zip(mon.rows()).enumerate() {
        let rtt = if p.cmd_recv_ns != 0 {
            p.cmd_recv_ns as i64 - p.publish_ns as i64
        } else {
            -1
        };
        let msg = json!({
            "k": p.k, "t": p.k as f64 * mon.ts, "q_r": finite(row.q_r), "y": finite(p.y), "q": finite(p.q), "qd": finite(p.qd),
            "e": finite(row.e()), "tau_cmd": finite(p.tau_cmd), "tau_applied": finite(p.tau_applied),
            "tick_lateness_ns": p.tick_lateness_ns, "rtt_ns": rtt,
            "deadline_miss": p.flags & rrr_common::msg::FLAG_DEADLINE_MISS != 0,
            "braking": p.flags & rrr_common::msg::FLAG_BRAKING != 0, "flags": p.flags,
        });
        let header = mcap::records::MessageHeader {
            channel_id: plant_ch,
            sequence: seq as u32,
            log_time: p.k * ts_ns,
            publish_time: p.publish_ns,
        };
        w.write_to_known_channel(&header, msg.to_string().as_bytes())
            .map_err(err)?;
    }
    for (seq, c) in mon.controller.iter().flatten().enumerate() {
        let msg = json!({
            "k": c.k, "t": c.k as f64 * mon.ts, "e_bar": finite(c.signals.e_bar), "ed_bar": finite(c.signals.ed_bar), "v_bar": finite(c.signals.v_bar),
            "s": finite(c.signals.s), "s_bound": finite(c.signals.s_bound), "u_star": finite(c.signals.u_star), "tau": finite(c.signals.tau),
            "reconstruction": finite(c.signals.reconstruction), "compute_ns": c.compute_ns, "wake_latency_ns": c.wake_latency_ns,
            "safe_stop": c.safe_stop_k >= 0,
        });
        let header = mcap::records::MessageHeader {
            channel_id: ctrl_ch,
            sequence: seq as u32,
            log_time: c.k * ts_ns,
            publish_time: c.send_ns,
        };
        w.write_to_known_channel(&header, msg.to_string().as_bytes())
            .map_err(err)?;
    }
    w.finish().map_err(err)?;
    Ok(())
}

/// One `.hgrm` per latency: tick lateness, RTT, compute, both transport legs.
pub fn write_hgrms(dir: &Path, mon: &Monitor) -> Result<Vec<PathBuf>, String> {
    let mut written = Vec::new();
    for (name, h) in mon.timing.latencies() {
        let path = dir.join(format!("{name}.hgrm"));
        std::fs::write(&path, rrr_common::hgrm::hgrm_text(&h.0))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}
