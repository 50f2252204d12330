//! What a run leaves in its directory: the report, the CSVs, and
//! recordings that robotics and latency tools open: an MCAP file (Foxglove,
//! `mcap` CLI) and HdrHistogram `.hgrm` percentile distributions.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rrr_common::config::RobotConfig;
use rrr_common::run_report::Report;
use serde_json::json;

use rrr_common::msg::{ControllerTelemetry, PlantTelemetry};
use rrr_common::trajectory_csv::TrajectoryRow;

use crate::mcap_file::McapFile;
use crate::{Monitor, Record};

/// What the end of a run adds to the streamed recordings: the `.hgrm`
/// files, then `report.json`, written to a temporary name and renamed.
/// It goes last: its presence means the run's files are complete.
pub fn write_run(dir: &Path, mon: &Monitor, report: &Report) -> Result<(), String> {
    write_hgrms(dir, mon)?;
    write_report(dir, report)
}

/// `report.json`, atomically.
pub fn write_report(dir: &Path, report: &Report) -> Result<(), String> {
    let path = dir.join("report.json");
    let tmp = dir.join(".report.json.tmp");
    std::fs::write(&tmp, report.to_json())
        .and_then(|_| std::fs::rename(&tmp, &path))
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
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
        r.run.controller,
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
    if let Some(k) = r.recording.first_k.filter(|k| *k > 0) {
        let _ = writeln!(
            s,
            "  attached mid-run: supervised and recorded from k = {k} only"
        );
    }
    let _ = writeln!(
        s,
        "  deadline misses {} (longest run {}), late commands {}, lost telemetry {}",
        t.deadline_misses, t.longest_miss_run, t.late_commands, r.faults.lost_telemetry
    );
    if r.link.remote {
        let h = &r.link.heartbeat_rtt_ns;
        let _ = writeln!(
            s,
            "  link: heartbeat round trip p50 {} us, p99 {} us; {} supervisor messages dropped by the robot's bridge",
            us(h.p50),
            us(h.p99),
            r.link.rejected_supervisor_msgs
        );
    }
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
#[rustfmt::skip]
const FIELDS: &[(Chan, &str, Ty, &str)] = &[
    (Chan::Both, "k", Ty::Int, ""),
    (Chan::Both, "t", Ty::Num, "k*Ts [s]"),
    (Chan::Plant, "q_r", Ty::Joints, "reference in effect (the controller's, the stop profile after a safe stop) [rad]"),
    (Chan::Plant, "y", Ty::Joints, "encoder output y(k) [rad]"),
    (Chan::Plant, "q", Ty::Joints, "true joint position [rad]"),
    (Chan::Plant, "qd", Ty::Joints, "true joint speed [rad/s]"),
    (Chan::Plant, "e", Ty::Joints, "true error q - q_r [rad]"),
    (Chan::Plant, "tau_cmd", Ty::Joints, "[Nm]"),
    (Chan::Plant, "tau_applied", Ty::Joints, "after saturation [Nm]"),
    (Chan::Plant, "tick_lateness_ns", Ty::Int, ""),
    (Chan::Plant, "rtt_ns", Ty::Int, ""),
    (Chan::Plant, "deadline_miss", Ty::Bool, ""),
    (Chan::Plant, "braking", Ty::Bool, ""),
    (Chan::Plant, "flags", Ty::Int, ""),
    (Chan::Controller, "e_bar", Ty::Joints, "reconstructed error [rad] (eq. 13)"),
    (Chan::Controller, "ed_bar", Ty::Joints, "[rad/s]"),
    (Chan::Controller, "v_bar", Ty::Joints, "[rad/s^2]"),
    (Chan::Controller, "s", Ty::Joints, "switching function (eq. 15) [rad/s]"),
    (Chan::Controller, "s_bound", Ty::Joints, "half-width of S^rs (eq. 19a) [rad/s]"),
    (Chan::Controller, "s_ratio", Ty::Joints, "|s|/s_bound: inside S^rs below 1 (eq. 19)"),
    (Chan::Controller, "u_star", Ty::Joints, "[rad/s^2] (eq. 17)"),
    (Chan::Controller, "tau", Ty::Joints, "[Nm] (eq. 2)"),
    (Chan::Controller, "reconstruction", Ty::Joints, "y(k) - qbar(k-p) [rad]"),
    (Chan::Controller, "compute_ns", Ty::Int, ""),
    (Chan::Controller, "wake_latency_ns", Ty::Int, ""),
    (Chan::Controller, "safe_stop", Ty::Bool, ""),
];

fn fields(chan: Chan) -> impl Iterator<Item = &'static (Chan, &'static str, Ty, &'static str)> {
    FIELDS
        .iter()
        .filter(move |f| f.0 == chan || f.0 == Chan::Both)
}

/// `chan`'s message definition in ROS 2's `.msg` syntax (schema encoding
/// `ros2msg`), which Foxglove and the ROS 2 tools decode from CDR.
fn ros2msg_schema(chan: Chan) -> String {
    let mut s = String::new();
    for &(_, name, ty, desc) in fields(chan) {
        if !desc.is_empty() {
            let _ = writeln!(s, "# {desc}");
        }
        let ty = match ty {
            Ty::Int => "int64",
            Ty::Num => "float64",
            Ty::Bool => "bool",
            Ty::Joints => "float64[3]",
        };
        let _ = writeln!(s, "{ty} {name}");
    }
    s
}

/// The channel of an MCAP topic.
fn chan_of(topic: &str) -> Option<Chan> {
    match topic {
        "/rrr/plant" => Some(Chan::Plant),
        "/rrr/controller" => Some(Chan::Controller),
        _ => None,
    }
}

/// One field's value, in [`FIELDS`] order: what [`encode_cdr`] writes.
#[derive(Clone, Copy)]
enum Val {
    Int(i64),
    Num(f64),
    Bool(bool),
    Joints([f64; 3]),
}

/// CDR (XCDR1, little endian): a 4-byte encapsulation header, then each
/// field aligned to its size, counted from the end of the header. `vals`
/// are `chan`'s fields in order, each with its name: typed, not a JSON
/// object, since building one per message was about a third of the
/// recorder's cost in lockstep. The names and types match the schema:
/// debug builds assert it here, and a unit test in every build.
fn encode_cdr(chan: Chan, vals: &[(&str, Val)], out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&[0, 1, 0, 0]);
    let align = |out: &mut Vec<u8>, n: usize| {
        while !(out.len() - 4).is_multiple_of(n) {
            out.push(0);
        }
    };
    debug_assert_eq!(fields(chan).count(), vals.len());
    for (&(_, name, ty, _), &(given, v)) in fields(chan).zip(vals) {
        debug_assert_eq!(name, given);
        match (ty, v) {
            (Ty::Int, Val::Int(x)) => {
                align(out, 8);
                out.extend_from_slice(&x.to_le_bytes());
            }
            (Ty::Num, Val::Num(x)) => {
                align(out, 8);
                out.extend_from_slice(&x.to_le_bytes());
            }
            (Ty::Bool, Val::Bool(b)) => out.push(b as u8),
            (Ty::Joints, Val::Joints(x)) => {
                align(out, 8);
                for x in x {
                    out.extend_from_slice(&x.to_le_bytes());
                }
            }
            _ => debug_assert!(false, "{name}: value of the wrong type"),
        }
    }
}

/// `/rrr/plant`'s fields of sample k, in [`FIELDS`] order.
#[rustfmt::skip]
fn plant_vals(p: &PlantTelemetry, c: Option<&ControllerTelemetry>, ts: f64) -> [(&'static str, Val); 14] {
    use rrr_common::msg::{FLAG_BRAKING, FLAG_DEADLINE_MISS};
    use Val::*;
    let row = TrajectoryRow::from_telemetry(p, c, ts);
    let rtt = p.rtt_ns().unwrap_or(-1);
    let flag = |f: u32| Bool(p.flags & f != 0);
    [
        ("k", Int(p.k as i64)), ("t", Num(p.k as f64 * ts)), ("q_r", Joints(row.q_r)),
        ("y", Joints(p.y)), ("q", Joints(p.q)), ("qd", Joints(p.qd)), ("e", Joints(row.e())),
        ("tau_cmd", Joints(p.tau_cmd)), ("tau_applied", Joints(p.tau_applied)),
        ("tick_lateness_ns", Int(p.tick_lateness_ns)), ("rtt_ns", Int(rtt)),
        ("deadline_miss", flag(FLAG_DEADLINE_MISS)), ("braking", flag(FLAG_BRAKING)),
        ("flags", Int(p.flags as i64)),
    ]
}

/// `/rrr/controller`'s fields of sample k, in [`FIELDS`] order.
#[rustfmt::skip]
fn controller_vals(c: &ControllerTelemetry, ts: f64) -> [(&'static str, Val); 14] {
    use Val::*;
    let g = &c.signals;
    let s_ratio: [f64; 3] = core::array::from_fn(|i| g.s[i].abs() / g.s_bound[i]);
    [
        ("k", Int(c.k as i64)), ("t", Num(c.k as f64 * ts)), ("e_bar", Joints(g.e_bar)),
        ("ed_bar", Joints(g.ed_bar)), ("v_bar", Joints(g.v_bar)), ("s", Joints(g.s)),
        ("s_bound", Joints(g.s_bound)), ("s_ratio", Joints(s_ratio)), ("u_star", Joints(g.u_star)),
        ("tau", Joints(g.tau)), ("reconstruction", Joints(g.reconstruction)),
        ("compute_ns", Int(c.compute_ns as i64)), ("wake_latency_ns", Int(c.wake_latency_ns as i64)),
        ("safe_stop", Bool(c.safe_stop_k >= 0)),
    ]
}

/// A `run.mcap` message of `topic` back as a JSON object with the
/// schema's fields (NaN as null): the inverse of the encoding.
pub fn decode_message(topic: &str, data: &[u8]) -> Result<serde_json::Value, String> {
    let chan = chan_of(topic).ok_or_else(|| format!("no rrr channel {topic}"))?;
    if data.get(..4) != Some(&[0, 1, 0, 0]) {
        return Err(format!("{topic}: not little-endian CDR"));
    }
    let mut at: usize = 4;
    let mut take = |n: usize, align: usize| -> Result<&[u8], String> {
        while !(at - 4).is_multiple_of(align) {
            at += 1;
        }
        let b = data
            .get(at..at + n)
            .ok_or_else(|| format!("{topic}: message too short"))?;
        at += n;
        Ok(b)
    };
    let f = |b: &[u8]| {
        let x = f64::from_le_bytes(b.try_into().unwrap_or([0; 8]));
        if x.is_finite() {
            json!(x)
        } else {
            serde_json::Value::Null
        }
    };
    let mut m = serde_json::Map::new();
    for &(_, name, ty, _) in fields(chan) {
        let v = match ty {
            Ty::Int => json!(i64::from_le_bytes(take(8, 8)?.try_into().unwrap_or([0; 8]))),
            Ty::Num => f(take(8, 8)?),
            Ty::Bool => json!(take(1, 1)?[0] != 0),
            Ty::Joints => {
                let b = take(24, 8)?;
                json!([f(&b[..8]), f(&b[8..16]), f(&b[16..])])
            }
        };
        m.insert(name.to_string(), v);
    }
    Ok(serde_json::Value::Object(m))
}

/// `run.mcap`, streamed: channels `/rrr/plant` and `/rrr/controller`, one
/// message per sample k on each, log time = k·Ts. Messages are CDR with
/// `ros2msg` schemas (binary, as Foxglove reads them); chunks are
/// zstd-compressed, and each flush closes one, so a chunk holds at most
/// one flush interval or 64 KiB. No message indexes: the chunk indexes
/// locate time.
/// For Foxglove's 3D panel: the URDF as the attachment `robot.urdf` and on
/// `/robot_description` (`std_msgs/String`, once, at t = 0), the links'
/// frames at 50 Hz on `/tf` (`foxglove.FrameTransforms`), and faults and
/// the safe stop on `/log` (`foxglove.Log`), both JSON.
pub struct McapSink {
    path: PathBuf,
    w: Option<McapFile>,
    robot: RobotConfig,
    plant_ch: u16,
    ctrl_ch: u16,
    tf_ch: u16,
    /// `/tf` at k a multiple of this ([`crate::foxglove::tf_every`]).
    tf_every: u64,
    log_ch: u16,
    /// Per-channel sequence numbers, by channel id.
    seq: [u32; crate::mcap_file::MAX_CHANNELS],
    buf: Vec<u8>,
    error: Option<String>,
}

impl McapSink {
    pub fn create(
        path: &Path,
        robot: &RobotConfig,
        urdf: &str,
        tf_every: u64,
    ) -> Result<Self, String> {
        use crate::foxglove as fg;
        let err = |e: std::io::Error| format!("cannot write {}: {e}", path.display());
        let mut w = McapFile::create(path).map_err(err)?;
        w.attachment("robot.urdf", "application/xml", urdf.as_bytes())
            .map_err(err)?;
        let mut cdr = |name: &str, topic: &str, chan: Chan| {
            w.add_channel(
                name,
                "ros2msg",
                ros2msg_schema(chan).as_bytes(),
                topic,
                "cdr",
            )
            .map_err(err)
        };
        let plant_ch = cdr("rrr/msg/PlantTelemetry", "/rrr/plant", Chan::Plant)?;
        let ctrl_ch = cdr(
            "rrr/msg/ControllerTelemetry",
            "/rrr/controller",
            Chan::Controller,
        )?;
        let mut json = |name: &str, schema: String, topic: &str| {
            w.add_channel(name, "jsonschema", schema.as_bytes(), topic, "json")
                .map_err(err)
        };
        let tf_ch = json(
            fg::FRAME_TRANSFORMS,
            fg::frame_transforms_schema(),
            fg::TF_TOPIC,
        )?;
        let log_ch = json(fg::LOG, fg::log_schema(), fg::LOG_TOPIC)?;
        let desc_ch = w
            .add_channel(
                "std_msgs/msg/String",
                "ros2msg",
                b"string data\n",
                fg::ROBOT_DESCRIPTION_TOPIC,
                "cdr",
            )
            .map_err(err)?;
        // CDR string: length with its NUL, the bytes, the NUL.
        let mut desc = vec![0, 1, 0, 0];
        desc.extend_from_slice(&(urdf.len() as u32 + 1).to_le_bytes());
        desc.extend_from_slice(urdf.as_bytes());
        desc.push(0);
        w.message(desc_ch, 0, 0, 0, &desc);
        Ok(Self {
            path: path.to_path_buf(),
            w: Some(w),
            robot: robot.clone(),
            plant_ch,
            ctrl_ch,
            tf_ch,
            tf_every,
            log_ch,
            seq: [0; crate::mcap_file::MAX_CHANNELS],
            buf: Vec::with_capacity(512),
            error: None,
        })
    }

    fn fail(&mut self, e: std::io::Error) {
        let msg = format!(
            "cannot write {}: {e}; its recording stops here, the supervision goes on",
            self.path.display()
        );
        eprintln!("{}: {msg}", crate::process::PROGRAM);
        self.error = Some(msg);
        // The file keeps its whole chunks: readers read it up to the last.
        self.w = None;
    }

    fn put(&mut self, channel_id: u16, log_time: u64, publish_time: u64) {
        let Some(w) = self.w.as_mut() else { return };
        let seq = &mut self.seq[channel_id as usize];
        w.message(channel_id, *seq, log_time, publish_time, &self.buf);
        *seq += 1;
    }

    pub fn write(&mut self, r: &Record, ts: f64) {
        use crate::foxglove as fg;
        if self.w.is_none() {
            return;
        }
        let ts_ns = (ts * 1e9).round() as u64;
        match r {
            Record::Row { plant: p, ctrl } => {
                encode_cdr(
                    Chan::Plant,
                    &plant_vals(p, ctrl.as_ref(), ts),
                    &mut self.buf,
                );
                self.put(self.plant_ch, p.k * ts_ns, p.publish_ns);
                if p.k % self.tf_every != 0 {
                    return;
                }
                let tf = fg::FrameTransforms::at(&self.robot, &p.q, p.k * ts_ns);
                self.buf.clear();
                if serde_json::to_writer(&mut self.buf, &tf).is_ok() {
                    self.put(self.tf_ch, p.k * ts_ns, p.publish_ns);
                }
            }
            Record::Controller(c) => {
                encode_cdr(Chan::Controller, &controller_vals(c, ts), &mut self.buf);
                self.put(self.ctrl_ch, c.k * ts_ns, c.send_ns);
            }
            Record::Log { k, level, message } => {
                let log = fg::Log {
                    timestamp: fg::Time::from_ns(k * ts_ns),
                    level: *level,
                    message: message.clone(),
                    name: crate::process::PROGRAM.into(),
                    file: String::new(),
                    line: 0,
                };
                self.buf.clear();
                if serde_json::to_writer(&mut self.buf, &log).is_ok() {
                    self.put(self.log_ch, k * ts_ns, k * ts_ns);
                }
            }
        }
    }

    /// Bytes in the open chunk, uncompressed.
    pub fn buffered_bytes(&self) -> usize {
        self.w.as_ref().map_or(0, McapFile::buffered_bytes)
    }

    /// Close the current chunk and push it to the file.
    pub fn flush(&mut self) {
        if let Some(Err(e)) = self.w.as_mut().map(|w| w.flush()) {
            self.fail(e);
        }
    }

    /// Write the summary; the first error, if any.
    pub fn finish(mut self) -> Option<String> {
        if let Some(Err(e)) = self.w.take().map(McapFile::finish) {
            self.fail(e);
        }
        self.error.take()
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Each typed message names the schema's fields in the schema's order,
    /// each with a value of its type (release builds do not check).
    #[test]
    fn the_typed_messages_follow_the_schema() {
        let p = PlantTelemetry::default();
        let c = ControllerTelemetry::default();
        for (chan, vals) in [
            (Chan::Plant, plant_vals(&p, Some(&c), 1e-3)),
            (Chan::Controller, controller_vals(&c, 1e-3)),
        ] {
            let names: Vec<&str> = fields(chan).map(|f| f.1).collect();
            let given: Vec<&str> = vals.iter().map(|v| v.0).collect();
            assert_eq!(names, given);
            for (f, (_, v)) in fields(chan).zip(vals) {
                let ok = matches!(
                    (f.2, v),
                    (Ty::Int, Val::Int(_))
                        | (Ty::Num, Val::Num(_))
                        | (Ty::Bool, Val::Bool(_))
                        | (Ty::Joints, Val::Joints(_))
                );
                assert!(ok, "{}: value of the wrong type", f.1);
            }
        }
    }

    /// What is encoded decodes to the telemetry it came from; NaN as null.
    #[test]
    fn a_plant_message_decodes_to_its_telemetry() {
        let p = PlantTelemetry {
            k: 42,
            q: [0.5, -1.25, 3.0],
            tau_cmd: [1.0, f64::NAN, -2.0],
            tick_lateness_ns: -7,
            publish_ns: 1_000,
            cmd_recv_ns: 1_250,
            flags: rrr_common::msg::FLAG_DEADLINE_MISS,
            ..Default::default()
        };
        let mut buf = Vec::new();
        encode_cdr(Chan::Plant, &plant_vals(&p, None, 1e-3), &mut buf);
        let v = decode_message("/rrr/plant", &buf).unwrap();
        assert_eq!(v["k"], json!(42));
        assert_eq!(v["t"], json!(0.042));
        assert_eq!(v["q"], json!([0.5, -1.25, 3.0]));
        assert_eq!(v["tau_cmd"], json!([1.0, null, -2.0]));
        assert_eq!(v["tick_lateness_ns"], json!(-7));
        assert_eq!(v["rtt_ns"], json!(250));
        assert_eq!(v["deadline_miss"], json!(true));
        assert_eq!(v["braking"], json!(false));
        assert_eq!(v["flags"], json!(rrr_common::msg::FLAG_DEADLINE_MISS));
    }
}
