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

use crate::tls;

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
    // The bridge's own session, dialling once for a while rather than
    // forever, and trusting any name the CA signed: it wants to get in.
    let mut c = crate::zenoh_config(
        &crate::Endpoint::Connect(endpoint.into()),
        false,
        None,
        None,
    )?;
    let mut sets = vec![
        ("connect/timeout_ms".to_string(), "2000".to_string()),
        ("connect/exit_on_failure".into(), "false".into()),
        (
            tls::key_of("root_ca_certificate"),
            tls::json_path(&claim.ca),
        ),
        (tls::key_of("verify_name_on_connect"), "false".into()),
    ];
    if let Some((cert, key)) = &claim.identity {
        sets.push((tls::key_of("connect_certificate"), tls::json_path(cert)));
        sets.push((tls::key_of("connect_private_key"), tls::json_path(key)));
        sets.push((tls::key_of("enable_mtls"), "true".into()));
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
