//! Foxglove's well-known messages, as the official SDK (`foxglove`)
//! defines and encodes them (protobuf, with its schemas), in `run.mcap`
//! and to a live viewer: `foxglove.FrameTransforms` puts the URDF's links
//! where q(k) has them, `foxglove.Log` tells the faults and the safe stop.
//! Readers (the tests) decode them with the same SDK.

use foxglove::messages::log::Level;
pub use foxglove::messages::{
    FrameTransform, FrameTransforms, Log, Quaternion, Timestamp, Vector3,
};
use foxglove::{Encode, Schema};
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

/// `foxglove.Time` of `ns` nanoseconds.
pub fn time(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

/// Every joint of the URDF at joint positions `q` and time `ns`.
pub fn frame_transforms(robot: &RobotConfig, q: &[f64; 3], ns: u64) -> FrameTransforms {
    let timestamp = Some(time(ns));
    FrameTransforms {
        transforms: urdf::frames(robot)
            .iter()
            .map(|f| {
                let (t, [x, y, z, w]) = f.pose(q);
                FrameTransform {
                    timestamp,
                    parent_frame_id: f.parent.into(),
                    child_frame_id: f.child.into(),
                    translation: Some(Vector3 {
                        x: t[0],
                        y: t[1],
                        z: t[2],
                    }),
                    rotation: Some(Quaternion { x, y, z, w }),
                }
            })
            .collect(),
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

/// A `foxglove.Log` from rrr's supervisor at time `ns`.
pub fn log(level: LogLevel, message: &str, ns: u64) -> Log {
    Log {
        timestamp: Some(time(ns)),
        level: match level {
            LogLevel::Info => Level::Info,
            LogLevel::Warning => Level::Warning,
            LogLevel::Error => Level::Error,
        } as i32,
        message: message.into(),
        name: crate::process::PROGRAM.into(),
        file: String::new(),
        line: 0,
    }
}

/// A message's protobuf bytes into `out` (cleared first).
pub fn encode(msg: &impl Encode, out: &mut Vec<u8>) {
    out.clear();
    // A Vec grows as needed: encoding into it cannot run out of room.
    let _ = msg.encode(out);
}

/// The SDK's schema of `T`: name, encoding ("protobuf") and its
/// FileDescriptorSet.
pub fn schema<T: Encode>() -> Schema {
    T::get_schema().unwrap_or_else(|| Schema::new("", "", &[][..]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use foxglove::Decode as _;

    #[test]
    fn transforms_go_at_50_hz_on_recorded_samples() {
        assert_eq!(tf_every(1e-3, 1), 20);
        assert_eq!(tf_every(1e-3, 3), 21);
        assert_eq!(tf_every(1e-3, 10), 20);
        assert_eq!(tf_every(1e-3, 50), 50);
        assert_eq!(tf_every(0.05, 1), 1);
    }

    #[test]
    fn messages_round_trip_through_the_sdk_and_carry_its_schemas() {
        let cfg = rrr_common::Config::paper();
        let tf = frame_transforms(&cfg.robot, &[0.1, 0.2, 0.3], 1_500_000_000);
        assert_eq!(tf.transforms.len(), 6);
        assert_eq!(
            tf.transforms[0].timestamp,
            Some(Timestamp::new(1, 500_000_000))
        );
        let mut buf = Vec::new();
        encode(&tf, &mut buf);
        assert_eq!(FrameTransforms::decode(&buf[..]).unwrap(), tf);
        let l = log(LogLevel::Error, "safe stop", 0);
        encode(&l, &mut buf);
        let back = Log::decode(&buf[..]).unwrap();
        assert_eq!((back.level, back.message.as_str()), (4, "safe stop"));
        let s = schema::<FrameTransforms>();
        assert_eq!(
            (s.name.as_str(), s.encoding.as_str()),
            (FRAME_TRANSFORMS, "protobuf")
        );
        assert!(!s.data.is_empty());
        assert_eq!(schema::<Log>().name, LOG);
    }
}
