//! The topics a run publishes to Foxglove, defined once for `run.mcap`
//! and for the live viewer (`rrr-supervisor --foxglove`): their schemas,
//! and the one encoder that turns the monitor's [`Record`]s into their
//! messages.
//!
//! `/rrr/plant` and `/rrr/controller` are CDR with `ros2msg` schemas, one
//! message per sample. They are the viewer's record, which `trajectory.csv`
//! backs with every signal in f64: joint signals in float32, and none that
//! another field gives (q_r = q - e, the controller's τ = the plant's
//! `tau_cmd`, s = `s_ratio`·`s_bound`), nor the plant's true speed and the
//! observer's v̄. At 1 kHz a noisy float32 costs about 15 MB an hour after
//! zstd: the 48 joint values in f64 were 1.3 GB an hour, these 33 about
//! 0.55 GB.

use std::fmt::Write as _;

use rrr_common::config::RobotConfig;
use rrr_common::msg::{ControllerTelemetry, PlantTelemetry, FLAG_BRAKING, FLAG_DEADLINE_MISS};
use rrr_common::trajectory_csv::TrajectoryRow;
use serde_json::json;

use crate::foxglove as fg;
use crate::Record;

/// Every topic, in channel order (`Topic as usize`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Topic {
    Plant,
    Controller,
    Tf,
    Log,
    RobotDescription,
}

pub const TOPICS: [Topic; 5] = [
    Topic::Plant,
    Topic::Controller,
    Topic::Tf,
    Topic::Log,
    Topic::RobotDescription,
];

/// One channel as MCAP and the WebSocket protocol both describe it.
pub struct ChannelSpec {
    pub topic: &'static str,
    pub message_encoding: &'static str,
    pub schema_name: String,
    pub schema_encoding: &'static str,
    pub schema: Vec<u8>,
}

impl Topic {
    pub fn name(self) -> &'static str {
        match self {
            Topic::Plant => "/rrr/plant",
            Topic::Controller => "/rrr/controller",
            Topic::Tf => fg::TF_TOPIC,
            Topic::Log => fg::LOG_TOPIC,
            Topic::RobotDescription => fg::ROBOT_DESCRIPTION_TOPIC,
        }
    }

    pub fn from_name(topic: &str) -> Option<Self> {
        TOPICS.into_iter().find(|t| t.name() == topic)
    }

    pub fn spec(self) -> ChannelSpec {
        let cdr = |schema_name: &str, schema: String| ChannelSpec {
            topic: self.name(),
            message_encoding: "cdr",
            schema_name: schema_name.into(),
            schema_encoding: "ros2msg",
            schema: schema.into_bytes(),
        };
        let protobuf = |s: foxglove::Schema| ChannelSpec {
            topic: self.name(),
            message_encoding: "protobuf",
            schema_name: s.name,
            schema_encoding: "protobuf",
            schema: s.data.into_owned(),
        };
        match self {
            Topic::Plant => cdr("rrr/msg/PlantTelemetry", ros2msg_schema(Chan::Plant)),
            Topic::Controller => cdr(
                "rrr/msg/ControllerTelemetry",
                ros2msg_schema(Chan::Controller),
            ),
            Topic::Tf => protobuf(fg::schema::<fg::FrameTransforms>()),
            Topic::Log => protobuf(fg::schema::<fg::Log>()),
            Topic::RobotDescription => cdr("std_msgs/msg/String", "string data\n".into()),
        }
    }
}

/// `/robot_description`'s one message: the URDF as a CDR string (length
/// with its NUL, the bytes, the NUL), where Foxglove's 3D panel looks.
pub fn robot_description(urdf: &str) -> Vec<u8> {
    let mut desc = vec![0, 1, 0, 0];
    desc.extend_from_slice(&(urdf.len() as u32 + 1).to_le_bytes());
    desc.extend_from_slice(urdf.as_bytes());
    desc.push(0);
    desc
}

/// A field's type in the schema.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Ty {
    I64,
    I32,
    U32,
    Bool,
    /// One float32 per joint.
    Joints,
}

/// Which telemetry topic carries a field.
#[derive(Clone, Copy, PartialEq)]
enum Chan {
    Plant,
    Controller,
    Both,
}

/// Every field of the two telemetry topics: topic, name, type, description.
#[rustfmt::skip]
const FIELDS: &[(Chan, &str, Ty, &str)] = &[
    (Chan::Both, "k", Ty::I64, "sample; its time k*Ts is the log time"),
    (Chan::Plant, "y", Ty::Joints, "encoder output y(k) [rad]"),
    (Chan::Plant, "q", Ty::Joints, "true joint position [rad]"),
    (Chan::Plant, "e", Ty::Joints, "true error q - q_r, q_r the reference in effect (the stop profile's after a safe stop) [rad]"),
    (Chan::Plant, "tau_cmd", Ty::Joints, "the command tau(k) of eq. 2 the plant applied [Nm]"),
    (Chan::Plant, "tau_applied", Ty::Joints, "after saturation [Nm]"),
    (Chan::Plant, "tick_lateness_ns", Ty::I32, ""),
    (Chan::Plant, "rtt_ns", Ty::I32, "-1: no command in time"),
    (Chan::Plant, "deadline_miss", Ty::Bool, ""),
    (Chan::Plant, "braking", Ty::Bool, ""),
    (Chan::Plant, "flags", Ty::U32, ""),
    (Chan::Controller, "e_bar", Ty::Joints, "reconstructed error [rad] (eq. 13)"),
    (Chan::Controller, "ed_bar", Ty::Joints, "[rad/s] (eq. 13)"),
    (Chan::Controller, "s_bound", Ty::Joints, "half-width of S^rs (eq. 19a) [rad/s]"),
    (Chan::Controller, "s_ratio", Ty::Joints, "s/s_bound, s of eq. 15: inside S^rs within +-1 (eq. 19)"),
    (Chan::Controller, "u_star", Ty::Joints, "[rad/s^2] (eq. 17)"),
    (Chan::Controller, "reconstruction", Ty::Joints, "y(k) - qbar(k-p) [rad]"),
    (Chan::Controller, "compute_ns", Ty::I32, ""),
    (Chan::Controller, "wake_latency_ns", Ty::I32, ""),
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
            Ty::I64 => "int64",
            Ty::I32 => "int32",
            Ty::U32 => "uint32",
            Ty::Bool => "bool",
            Ty::Joints => "float32[3]",
        };
        let _ = writeln!(s, "{ty} {name}");
    }
    s
}

/// One field's value, in [`FIELDS`] order: what [`encode_cdr`] writes.
#[derive(Clone, Copy)]
enum Val {
    I64(i64),
    I32(i32),
    U32(u32),
    Bool(bool),
    Joints([f64; 3]),
}

/// A nanosecond count as int32, saturated (2.1 s is far beyond any figure here).
fn ns32(ns: i64) -> Val {
    Val::I32(ns.clamp(i32::MIN as i64, i32::MAX as i64) as i32)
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
            (Ty::I64, Val::I64(x)) => {
                align(out, 8);
                out.extend_from_slice(&x.to_le_bytes());
            }
            (Ty::I32, Val::I32(x)) => {
                align(out, 4);
                out.extend_from_slice(&x.to_le_bytes());
            }
            (Ty::U32, Val::U32(x)) => {
                align(out, 4);
                out.extend_from_slice(&x.to_le_bytes());
            }
            (Ty::Bool, Val::Bool(b)) => out.push(b as u8),
            (Ty::Joints, Val::Joints(x)) => {
                align(out, 4);
                for x in x {
                    out.extend_from_slice(&(x as f32).to_le_bytes());
                }
            }
            _ => debug_assert!(false, "{name}: value of the wrong type"),
        }
    }
}

/// `/rrr/plant`'s fields of sample k, in [`FIELDS`] order.
#[rustfmt::skip]
fn plant_vals(p: &PlantTelemetry, c: Option<&ControllerTelemetry>, ts: f64) -> [(&'static str, Val); 11] {
    use Val::*;
    let row = TrajectoryRow::from_telemetry(p, c, ts);
    let flag = |f: u32| Bool(p.flags & f != 0);
    [
        ("k", I64(p.k as i64)), ("y", Joints(p.y)), ("q", Joints(p.q)), ("e", Joints(row.e())),
        ("tau_cmd", Joints(p.tau_cmd)), ("tau_applied", Joints(p.tau_applied)),
        ("tick_lateness_ns", ns32(p.tick_lateness_ns)), ("rtt_ns", ns32(p.rtt_ns().unwrap_or(-1))),
        ("deadline_miss", flag(FLAG_DEADLINE_MISS)), ("braking", flag(FLAG_BRAKING)),
        ("flags", U32(p.flags)),
    ]
}

/// `/rrr/controller`'s fields of sample k, in [`FIELDS`] order.
#[rustfmt::skip]
fn controller_vals(c: &ControllerTelemetry) -> [(&'static str, Val); 10] {
    use Val::*;
    let g = &c.signals;
    let s_ratio: [f64; 3] = core::array::from_fn(|i| g.s[i] / g.s_bound[i]);
    [
        ("k", I64(c.k as i64)), ("e_bar", Joints(g.e_bar)), ("ed_bar", Joints(g.ed_bar)),
        ("s_bound", Joints(g.s_bound)), ("s_ratio", Joints(s_ratio)),
        ("u_star", Joints(g.u_star)), ("reconstruction", Joints(g.reconstruction)),
        ("compute_ns", ns32(c.compute_ns as i64)), ("wake_latency_ns", ns32(c.wake_latency_ns as i64)),
        ("safe_stop", Bool(c.safe_stop_k >= 0)),
    ]
}

/// A telemetry message of `topic` back as a JSON object with the schema's
/// fields (joint values widened to f64 exactly; NaN as null): the inverse
/// of the encoding.
pub fn decode_message(topic: &str, data: &[u8]) -> Result<serde_json::Value, String> {
    let chan = match Topic::from_name(topic) {
        Some(Topic::Plant) => Chan::Plant,
        Some(Topic::Controller) => Chan::Controller,
        _ => return Err(format!("no rrr telemetry topic {topic}")),
    };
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
        let x = f32::from_le_bytes(b.try_into().unwrap_or([0; 4]));
        if x.is_finite() {
            json!(x as f64)
        } else {
            serde_json::Value::Null
        }
    };
    let mut m = serde_json::Map::new();
    for &(_, name, ty, _) in fields(chan) {
        let v = match ty {
            Ty::I64 => json!(i64::from_le_bytes(take(8, 8)?.try_into().unwrap_or([0; 8]))),
            Ty::I32 => json!(i32::from_le_bytes(take(4, 4)?.try_into().unwrap_or([0; 4]))),
            Ty::U32 => json!(u32::from_le_bytes(take(4, 4)?.try_into().unwrap_or([0; 4]))),
            Ty::Bool => json!(take(1, 1)?[0] != 0),
            Ty::Joints => {
                let b = take(12, 4)?;
                json!([f(&b[..4]), f(&b[4..8]), f(&b[8..])])
            }
        };
        m.insert(name.to_string(), v);
    }
    Ok(serde_json::Value::Object(m))
}

/// Turns records into the topics' messages: one encoder, so that
/// `run.mcap` and a live viewer carry the same bytes.
pub struct Encoder {
    robot: RobotConfig,
    ts: f64,
    ts_ns: u64,
    /// `/tf` at k a multiple of this ([`fg::tf_every`]).
    tf_every: u64,
    buf: Vec<u8>,
}

impl Encoder {
    pub fn new(robot: &RobotConfig, ts: f64, tf_every: u64) -> Self {
        Self {
            robot: robot.clone(),
            ts,
            ts_ns: (ts * 1e9).round() as u64,
            tf_every: tf_every.max(1),
            buf: Vec::with_capacity(1024),
        }
    }

    /// The messages of `r` on the topics `wants` takes, each given to
    /// `emit` as (topic, log time k·Ts, publish time, bytes).
    pub fn encode(
        &mut self,
        r: &Record,
        wants: impl Fn(Topic) -> bool,
        mut emit: impl FnMut(Topic, u64, u64, &[u8]),
    ) {
        let ts_ns = self.ts_ns;
        match r {
            Record::Row { plant: p, ctrl } => {
                if wants(Topic::Plant) {
                    let vals = plant_vals(p, ctrl.as_ref(), self.ts);
                    encode_cdr(Chan::Plant, &vals, &mut self.buf);
                    emit(Topic::Plant, p.k * ts_ns, p.publish_ns, &self.buf);
                }
                if p.k % self.tf_every == 0 && wants(Topic::Tf) {
                    let tf = fg::frame_transforms(&self.robot, &p.q, p.k * ts_ns);
                    fg::encode(&tf, &mut self.buf);
                    emit(Topic::Tf, p.k * ts_ns, p.publish_ns, &self.buf);
                }
            }
            Record::Controller(c) => {
                if wants(Topic::Controller) {
                    encode_cdr(Chan::Controller, &controller_vals(c), &mut self.buf);
                    emit(Topic::Controller, c.k * ts_ns, c.send_ns, &self.buf);
                }
            }
            Record::Log { k, level, message } => {
                if wants(Topic::Log) {
                    fg::encode(&fg::log(*level, message, k * ts_ns), &mut self.buf);
                    emit(Topic::Log, k * ts_ns, k * ts_ns, &self.buf);
                }
            }
        }
    }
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
            (Chan::Plant, plant_vals(&p, Some(&c), 1e-3).to_vec()),
            (Chan::Controller, controller_vals(&c).to_vec()),
        ] {
            let names: Vec<&str> = fields(chan).map(|f| f.1).collect();
            let given: Vec<&str> = vals.iter().map(|v| v.0).collect();
            assert_eq!(names, given);
            for (f, (_, v)) in fields(chan).zip(vals) {
                let ok = matches!(
                    (f.2, v),
                    (Ty::I64, Val::I64(_))
                        | (Ty::I32, Val::I32(_))
                        | (Ty::U32, Val::U32(_))
                        | (Ty::Bool, Val::Bool(_))
                        | (Ty::Joints, Val::Joints(_))
                );
                assert!(ok, "{}: value of the wrong type", f.1);
            }
        }
    }

    /// What is encoded decodes to the telemetry it came from, at float32;
    /// NaN as null.
    #[test]
    fn a_plant_message_decodes_to_its_telemetry() {
        let p = PlantTelemetry {
            k: 42,
            q: [0.5, -1.25, 0.1],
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
        assert_eq!(v["q"], json!([0.5, -1.25, 0.1f32 as f64]));
        assert_eq!(v["tau_cmd"], json!([1.0, null, -2.0]));
        assert_eq!(v["tick_lateness_ns"], json!(-7));
        assert_eq!(v["rtt_ns"], json!(250));
        assert_eq!(v["deadline_miss"], json!(true));
        assert_eq!(v["braking"], json!(false));
        assert_eq!(v["flags"], json!(rrr_common::msg::FLAG_DEADLINE_MISS));
    }

    #[test]
    fn the_ratio_keeps_the_sign_of_s() {
        let mut c = ControllerTelemetry::default();
        c.signals.s = [-0.5, 0.25, 0.0];
        c.signals.s_bound = [1.0, 0.5, 2.0];
        let mut buf = Vec::new();
        encode_cdr(Chan::Controller, &controller_vals(&c), &mut buf);
        let v = decode_message("/rrr/controller", &buf).unwrap();
        assert_eq!(v["s_ratio"], json!([-0.5, 0.5, 0.0]));
    }
}
