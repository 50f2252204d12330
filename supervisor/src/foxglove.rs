//! Foxglove's well-known messages in `run.mcap`, JSON-encoded with their
//! JSON schemas (<https://docs.foxglove.dev/docs/visualization/message-schemas>):
//! `foxglove.FrameTransforms` puts the URDF's links where q(k) has them,
//! `foxglove.Log` tells the faults and the safe stop. Readers (the tests)
//! decode them back into these same types.

use serde::{Deserialize, Serialize};

use rrr_common::config::RobotConfig;
use rrr_common::urdf;

pub const FRAME_TRANSFORMS: &str = "foxglove.FrameTransforms";
pub const LOG: &str = "foxglove.Log";
pub const TF_TOPIC: &str = "/tf";
pub const LOG_TOPIC: &str = "/log";
/// The URDF as `std_msgs/String`, where Foxglove's 3D panel looks for it.
pub const ROBOT_DESCRIPTION_TOPIC: &str = "/robot_description";
/// The 3D panel's rate: a robot drawn at 50 Hz looks smooth, and `/tf` at
/// every sample was a quarter of the supervisor's CPU and of `run.mcap`.
pub const TF_RATE_HZ: f64 = 50.0;

/// `/tf` goes out at every `tf_every(ts, every)`-th sample: [`TF_RATE_HZ`],
/// as a multiple of the recording's own decimation `every`.
pub fn tf_every(ts: f64, every: u64) -> u64 {
    let every = every.max(1);
    every * ((1.0 / (TF_RATE_HZ * ts * every as f64)).round() as u64).max(1)
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameTransforms {
    pub transforms: Vec<FrameTransform>,
}

impl FrameTransforms {
    /// Every joint of the URDF at joint positions `q` and time `ns`.
    pub fn at(robot: &RobotConfig, q: &[f64; 3], ns: u64) -> Self {
        let timestamp = Time::from_ns(ns);
        Self {
            transforms: urdf::frames(robot)
                .iter()
                .map(|f| {
                    let (t, [x, y, z, w]) = f.pose(q);
                    FrameTransform {
                        timestamp,
                        parent_frame_id: f.parent.into(),
                        child_frame_id: f.child.into(),
                        translation: Vector3 {
                            x: t[0],
                            y: t[1],
                            z: t[2],
                        },
                        rotation: Quaternion { x, y, z, w },
                    }
                })
                .collect(),
        }
    }
}

/// `foxglove.LogLevel`, as its integer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(into = "u8", try_from = "u8")]
pub enum LogLevel {
    Info = 2,
    Warning = 3,
    Error = 4,
}

impl From<LogLevel> for u8 {
    fn from(l: LogLevel) -> u8 {
        l as u8
    }
}

impl TryFrom<u8> for LogLevel {
    type Error = String;
    fn try_from(v: u8) -> Result<Self, String> {
        match v {
            2 => Ok(Self::Info),
            3 => Ok(Self::Warning),
            4 => Ok(Self::Error),
            _ => Err(format!("log level {v}: rrr writes 2, 3 or 4")),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Log {
    pub timestamp: Time,
    pub level: LogLevel,
    pub message: String,
    pub name: String,
    pub file: String,
    pub line: u32,
}

/// JSON schema of `foxglove.Time`, used by both messages.
const TIME: &str = r#"{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#;

/// `foxglove.FrameTransforms`' JSON schema.
pub fn frame_transforms_schema() -> String {
    let xyz = |title: &str, w: bool| {
        let mut props =
            String::from(r#""x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}"#);
        let mut req = String::from(r#""x","y","z""#);
        if w {
            props.push_str(r#","w":{"type":"number"}"#);
            req.push_str(r#","w""#);
        }
        format!(
            r#"{{"title":"{title}","type":"object","properties":{{{props}}},"required":[{req}]}}"#
        )
    };
    format!(
        r#"{{"title":"foxglove.FrameTransforms","description":"An array of FrameTransform messages","type":"object","properties":{{"transforms":{{"type":"array","items":{{"title":"foxglove.FrameTransform","description":"The child frame's pose in the parent frame: translation first, then rotation","type":"object","properties":{{"timestamp":{TIME},"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{},"rotation":{}}},"required":["timestamp","parent_frame_id","child_frame_id","translation","rotation"]}}}}}},"required":["transforms"]}}"#,
        xyz("foxglove.Vector3", false),
        xyz("foxglove.Quaternion", true)
    )
}

/// `foxglove.Log`'s JSON schema.
pub fn log_schema() -> String {
    let levels = ["UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"]
        .iter()
        .enumerate()
        .map(|(i, t)| format!(r#"{{"title":"{t}","const":{i}}}"#))
        .collect::<Vec<_>>()
        .join(",");
    format!(
        r#"{{"title":"foxglove.Log","description":"A log message","type":"object","properties":{{"timestamp":{TIME},"level":{{"title":"foxglove.LogLevel","oneOf":[{levels}]}},"message":{{"type":"string"}},"name":{{"type":"string"}},"file":{{"type":"string"}},"line":{{"type":"integer","minimum":0}}}},"required":["timestamp","level","message","name","file","line"]}}"#
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transforms_go_at_50_hz_on_recorded_samples() {
        assert_eq!(tf_every(1e-3, 1), 20);
        assert_eq!(tf_every(1e-3, 3), 21);
        assert_eq!(tf_every(1e-3, 50), 50);
        assert_eq!(tf_every(0.05, 1), 1);
    }

    #[test]
    fn schemas_are_json_and_messages_round_trip() {
        for s in [frame_transforms_schema(), log_schema()] {
            serde_json::from_str::<serde_json::Value>(&s).unwrap();
        }
        let cfg = rrr_common::Config::paper();
        let tf = FrameTransforms::at(&cfg.robot, &[0.1, 0.2, 0.3], 1_500_000_000);
        assert_eq!(tf.transforms.len(), 6);
        assert_eq!(
            tf.transforms[0].timestamp,
            Time {
                sec: 1,
                nsec: 500_000_000
            }
        );
        let back: FrameTransforms =
            serde_json::from_str(&serde_json::to_string(&tf).unwrap()).unwrap();
        assert_eq!(back, tf);
        let log = Log {
            timestamp: Time::default(),
            level: LogLevel::Error,
            message: "safe stop".into(),
            name: "rrr-supervisor".into(),
            file: String::new(),
            line: 0,
        };
        let json = serde_json::to_string(&log).unwrap();
        assert!(json.contains(r#""level":4"#), "{json}");
        assert_eq!(serde_json::from_str::<Log>(&json).unwrap(), log);
    }
}
