//! `rrr-bridge intrude`: a stranger on the wire, for proving the link's
//! defences (`rrr-lab split --intrude`). It dials a bridge's `quic/…`
//! endpoint with whatever identity it is given, reports whether the
//! session joined, and publishes forged frames on the tunnel's channel
//! keys: telemetry (which only the robot may publish), or supervisor
//! messages the robot's check must drop (a stale `seq`, an unknown
//! command, a heartbeat an hour ahead), each asking for a safe stop.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use iceoryx2::service::messaging_pattern::MessagingPattern;
use iceoryx2_link_carrier::Frame;
use serde::{Deserialize, Serialize};
use zenoh::Wait;

use rrr_common::msg::{PlantTelemetry, SupervisorMsg, COMMAND_SAFE_STOP};
use rrr_common::rt::now_ns;
use rrr_common::transport::{self, Names};

/// What the intruder publishes once it has tried to join.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Forge {
    /// `PlantTelemetry` on the plant's telemetry key.
    Telemetry,
    /// `SupervisorMsg`s on the supervisor key, in turn: a stale `seq`, an
    /// unknown command, a `heartbeat_ns` an hour ahead.
    Supervisor,
}

/// Who the intruder claims to be: the CA it trusts the listener by, and
/// its own certificate and key, if any.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Claim {
    pub ca: PathBuf,
    pub identity: Option<(PathBuf, PathBuf)>,
}

/// `rrr-bridge intrude`'s typed result.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct IntruderReport {
    pub endpoint: String,
    /// Showed a certificate (`Claim::identity`).
    pub certificate: bool,
    /// A zenoh session with the listener was established.
    pub joined: bool,
    pub forged: Option<Forge>,
    /// Frames put on the wire (whether or not anyone took them).
    pub sent: u64,
}

/// How long a join may take before the intruder counts itself refused.
const JOIN_WAIT: Duration = Duration::from_secs(3);

/// Dial `endpoint` as `claim`, then forge `forge` at 1 kHz for `duration`.
pub fn intrude(
    prefix: &str,
    endpoint: &str,
    claim: &Claim,
    forge: Forge,
    duration: Duration,
) -> Result<IntruderReport, String> {
    let mut c = zenoh::Config::default();
    let tls = "transport/link/tls";
    let path = |p: &PathBuf| serde_json::Value::String(p.display().to_string()).to_string();
    let mut sets = vec![
        ("mode".to_string(), "\"peer\"".to_string()),
        ("scouting/multicast/enabled".into(), "false".into()),
        ("scouting/gossip/enabled".into(), "false".into()),
        ("connect/endpoints".into(), format!("[\"{endpoint}\"]")),
        ("connect/timeout_ms".into(), "2000".into()),
        ("connect/exit_on_failure".into(), "false".into()),
        ("listen/endpoints".into(), "[]".into()),
        (format!("{tls}/root_ca_certificate"), path(&claim.ca)),
        (format!("{tls}/verify_name_on_connect"), "false".into()),
    ];
    if let Some((cert, key)) = &claim.identity {
        sets.push((format!("{tls}/connect_certificate"), path(cert)));
        sets.push((format!("{tls}/connect_private_key"), path(key)));
        sets.push((format!("{tls}/enable_mtls"), "true".into()));
    }
    for (k, v) in sets {
        c.insert_json5(&k, &v)
            .map_err(|e| format!("zenoh config {k} = {v}: {e}"))?;
    }
    let session = zenoh::open(c)
        .wait()
        .map_err(|e| format!("cannot open the zenoh session: {e}"))?;
    let t0 = Instant::now();
    let peers = || session.info().peers_zid().wait().count();
    while peers() == 0 && t0.elapsed() < JOIN_WAIT {
        std::thread::sleep(Duration::from_millis(20));
    }
    let names = Names::new(prefix);
    let service = match forge {
        Forge::Telemetry => names.telemetry_plant(),
        Forge::Supervisor => names.supervisor(),
    };
    let d = crate::descriptor(&service, MessagingPattern::PublishSubscribe)?;
    // Any fingerprint matches the channel key's `*`.
    let key = crate::channel_key(&d).replace('*', "forged");
    let mut report = IntruderReport {
        endpoint: endpoint.into(),
        certificate: claim.identity.is_some(),
        joined: peers() > 0,
        forged: Some(forge),
        sent: 0,
    };
    let start = Instant::now();
    while start.elapsed() < duration {
        let i = report.sent;
        let payload = match forge {
            Forge::Telemetry => {
                let m = PlantTelemetry {
                    seq: 1 << 40 | i,
                    k: 1 << 40 | i,
                    ..Default::default()
                };
                transport::bytes_of(&m).to_vec()
            }
            Forge::Supervisor => transport::bytes_of(&forged_supervisor(i)).to_vec(),
        };
        let frame = Frame {
            header: &[],
            payload: &payload,
        };
        if session.put(&key, frame.to_bytes()).wait().is_ok() {
            report.sent += 1;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let _ = session.close().wait();
    Ok(report)
}

/// The `i`-th forged supervisor message: each breaks one rule of
/// `check::SupervisorCheck`, and would stop the robot if let through.
pub fn forged_supervisor(i: u64) -> SupervisorMsg {
    let now = now_ns();
    let m = SupervisorMsg {
        command: COMMAND_SAFE_STOP,
        stop_k: 0,
        ack_plant_k: -1,
        ack_controller_k: -1,
        joint: 0,
        ..Default::default()
    };
    match i % 3 {
        // A replay of an early message.
        0 => SupervisorMsg {
            seq: 1,
            heartbeat_ns: now,
            ..m
        },
        1 => SupervisorMsg {
            seq: u64::MAX / 2 + i,
            heartbeat_ns: now,
            command: 0xdead,
            ..m
        },
        _ => SupervisorMsg {
            seq: u64::MAX / 2 + i,
            heartbeat_ns: now + 3_600_000_000_000,
            ..m
        },
    }
}
