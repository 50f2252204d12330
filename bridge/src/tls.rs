//! Nobody else on the wire: the bridge's zenoh link is mutual TLS off
//! loopback (each host shows a certificate the shared CA signed), and
//! zenoh's access control lets each host publish only what its side
//! forwards, by the certificate's common name.
//!
//! The TLS is QUIC's (TLS 1.3, `quic/…`), not zenoh's `tls/…` link: in
//! zenoh 1.10 that link reads and writes one rustls connection from two
//! tasks at once through an `UnsafeCell` (eclipse-zenoh/zenoh#2557). Here
//! it lost telemetry in bursts of 15–26 frames (up to half a run) and once
//! aborted the operator's bridge on a corrupted rustls error; QUIC's link
//! keeps the connection behind quinn's own lock.

use std::net::IpAddr;
use std::path::{Path, PathBuf};

use rrr_common::config::{BridgeCertFiles as CertFiles, BridgeConfig};
use rrr_common::transport::Names;

use crate::Side;

/// This host's PEM files for a mutual-TLS (`quic/…`) link.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Identity {
    pub ca: PathBuf,
    pub certificate: PathBuf,
    pub private_key: PathBuf,
}

/// The secure protocol: mutual TLS 1.3 inside QUIC.
pub const SECURE: &str = "quic";

/// `--listen`/`--connect` as given: `PROTOCOL/HOST:PORT`, or `HOST:PORT`,
/// which means `quic/` off loopback and `tcp/` on it.
pub fn endpoint(text: &str) -> Result<String, String> {
    let (proto, addr) = match text.split_once('/') {
        Some((p, a)) => (Some(p), a),
        None => (None, text),
    };
    let host = host_of(addr).ok_or_else(|| {
        format!("{text}: a zenoh endpoint is [PROTOCOL/]HOST:PORT, e.g. quic/10.0.0.1:7447")
    })?;
    Ok(match proto {
        Some("tls") => {
            return Err(format!("{text}: zenoh 1.10's tls/ link is memory-unsafe under traffic both ways (eclipse-zenoh/zenoh#2557); use quic/{addr}, mutual TLS 1.3"))
        }
        Some(_) => text.to_string(),
        None if is_loopback(host) => format!("tcp/{addr}"),
        None => format!("{SECURE}/{addr}"),
    })
}

/// HOST of `HOST:PORT` (`[V6]:PORT` too), zenoh's `?`/`#` suffixes cut.
fn host_of(addr: &str) -> Option<&str> {
    let addr = addr.split(['?', '#']).next()?;
    let (host, port) = match addr.strip_prefix('[') {
        Some(v6) => v6.split_once("]:")?,
        None => addr.rsplit_once(':')?,
    };
    (!host.is_empty() && port.parse::<u16>().is_ok()).then_some(host)
}

/// `PROTOCOL/HOST:PORT` names a loopback host.
pub fn on_loopback(endpoint: &str) -> bool {
    let addr = endpoint.split_once('/').map_or(endpoint, |(_, a)| a);
    host_of(addr).is_some_and(is_loopback)
}

fn is_loopback(host: &str) -> bool {
    host == "localhost" || host.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// Whether `endpoint` (already through [`endpoint`]) runs over mutual TLS,
/// with which files: the config's, which must all be given for `quic/`.
/// Plain TCP off loopback needs `insecure`. Err: one line naming the
/// flag or key and the rule.
pub fn security(
    endpoint: &str,
    cfg: &BridgeConfig,
    insecure: bool,
) -> Result<Option<Identity>, String> {
    let proto = endpoint.split_once('/').map_or("", |(p, _)| p);
    if proto == SECURE {
        let file = |path: &str, key: &str| {
            match path.is_empty() {
            true => Err(format!("bridge.{key} must be given for {endpoint} (mutual TLS; `rrr-bridge certs --out DIR` makes a set to try)")),
            false if !Path::new(path).is_file() => Err(format!("bridge.{key}: {path} is not a file")),
            false => Ok(PathBuf::from(path)),
        }
        };
        return Ok(Some(Identity {
            ca: file(&cfg.ca, "ca")?,
            certificate: file(&cfg.certificate, "certificate")?,
            private_key: file(&cfg.private_key, "private_key")?,
        }));
    }
    match on_loopback(endpoint) || insecure {
        true => Ok(None),
        false => Err(format!(
            "{endpoint}: off loopback the link is {SECURE}/… (mutual TLS); plain {proto} needs --insecure"
        )),
    }
}

/// The channel key of one publish-subscribe service.
fn channel_key(service: &str) -> Result<String, String> {
    use iceoryx2::service::messaging_pattern::MessagingPattern;
    crate::descriptor(service, MessagingPattern::PublishSubscribe).map(|d| crate::channel_key(&d))
}

/// zenoh's access control for `side`, as JSON: the other host (by its
/// certificate's common name) may publish only what this side takes in,
/// this side publishes to it only what it sends out, and both may declare
/// the tunnel's subscribers and offers. Everything else, from anyone
/// else, is denied.
pub fn access_control(side: Side, names: &Names, cfg: &BridgeConfig) -> Result<String, String> {
    let telemetry = [
        channel_key(&names.telemetry_plant())?,
        channel_key(&names.telemetry_controller())?,
    ];
    let supervisor = [channel_key(&names.supervisor())?];
    let (peer, ingress, egress) = match side {
        Side::Robot => (&cfg.operator_name, &supervisor[..], &telemetry[..]),
        Side::Operator => (&cfg.robot_name, &telemetry[..], &supervisor[..]),
    };
    let acl = serde_json::json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": [
            {"id": "in", "messages": ["put"], "flows": ["ingress"],
             "permission": "allow", "key_exprs": ingress},
            {"id": "out", "messages": ["put"], "flows": ["egress"],
             "permission": "allow", "key_exprs": egress},
            {"id": "tunnel", "messages": ["declare_subscriber", "liveliness_token",
             "declare_liveliness_subscriber", "liveliness_query", "reply"],
             "flows": ["ingress", "egress"], "permission": "allow", "key_exprs": ["iox2/v1/**"]},
        ],
        "subjects": [{"id": "peer", "cert_common_names": [peer]}],
        "policies": [{"rules": ["in", "out", "tunnel"], "subjects": ["peer"]}],
    });
    Ok(acl.to_string())
}

/// The zenoh settings of mutual TLS with `id`, for a listening or a
/// connecting side. The connecting side checks that the listener's
/// certificate names the address it dialled.
pub fn settings(id: &Identity, listen: bool) -> Vec<(String, String)> {
    let (cert, key) = match listen {
        true => ("listen_certificate", "listen_private_key"),
        false => ("connect_certificate", "connect_private_key"),
    };
    [
        ("root_ca_certificate", json_path(&id.ca)),
        (cert, json_path(&id.certificate)),
        (key, json_path(&id.private_key)),
        ("enable_mtls", "true".into()),
        ("verify_name_on_connect", "true".into()),
    ]
    .map(|(k, v)| (key_of(k), v))
    .to_vec()
}

/// The zenoh config key of one TLS setting (QUIC's link reads them too).
pub(crate) fn key_of(setting: &str) -> String {
    format!("transport/link/tls/{setting}")
}

/// A path as a zenoh config value (a JSON string).
pub(crate) fn json_path(p: &Path) -> String {
    serde_json::Value::String(p.display().to_string()).to_string()
}

/// A throw-away CA and a robot and an operator certificate it signs, in
/// `dir`: `ca.pem`, `robot.pem`/`robot.key`, `operator.pem`/`operator.key`
/// (keys readable by the owner only). The robot's names the addresses it
/// listens on (`robot_hosts`: IPs or DNS names, localhost always), since
/// the operator checks them. The CA's key is not kept: nothing more can
/// be signed with it.
pub fn certs(dir: &Path, robot_hosts: &[String], cfg: &BridgeConfig) -> Result<CertFiles, String> {
    use rcgen::{
        BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer,
        KeyPair, KeyUsagePurpose,
    };
    fn e(what: &str) -> impl Fn(rcgen::Error) -> String + '_ {
        move |err| format!("cannot make the {what}: {err}")
    }
    let mut ca = CertificateParams::new(Vec::<String>::new()).map_err(e("CA"))?;
    ca.distinguished_name
        .push(DnType::CommonName, "rrr bridge CA");
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    let ca_key = KeyPair::generate().map_err(e("CA key"))?;
    let ca_pem = ca.self_signed(&ca_key).map_err(e("CA"))?.pem();
    let issuer = Issuer::new(ca, ca_key);

    let host = |name: &str, sans: Vec<String>| -> Result<(String, String), String> {
        let mut p = CertificateParams::new(sans).map_err(e(name))?;
        p.distinguished_name.push(DnType::CommonName, name);
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        let key = KeyPair::generate().map_err(e(name))?;
        let cert = p.signed_by(&key, &issuer).map_err(e(name))?;
        Ok((cert.pem(), key.serialize_pem()))
    };
    let mut sans: Vec<String> = vec!["localhost".into(), "127.0.0.1".into()];
    sans.extend(robot_hosts.iter().cloned());
    let robot = host(&cfg.robot_name, sans)?;
    let operator = host(&cfg.operator_name, vec![])?;

    std::fs::create_dir_all(dir).map_err(|err| format!("{}: {err}", dir.display()))?;
    let files = CertFiles {
        ca: dir.join("ca.pem"),
        robot_certificate: dir.join("robot.pem"),
        robot_private_key: dir.join("robot.key"),
        operator_certificate: dir.join("operator.pem"),
        operator_private_key: dir.join("operator.key"),
    };
    for (path, text, secret) in [
        (&files.ca, &ca_pem, false),
        (&files.robot_certificate, &robot.0, false),
        (&files.robot_private_key, &robot.1, true),
        (&files.operator_certificate, &operator.0, false),
        (&files.operator_private_key, &operator.1, true),
    ] {
        write(path, text, secret)?;
    }
    Ok(files)
}

fn write(path: &Path, text: &str, secret: bool) -> Result<(), String> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let _ = std::fs::remove_file(path);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(if secret { 0o600 } else { 0o644 })
        .open(path)
        .and_then(|mut f| f.write_all(text.as_bytes()))
        .map_err(|err| format!("cannot write {}: {err}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bare_address_is_tls_off_loopback_and_tcp_on_it() {
        assert_eq!(endpoint("10.0.0.1:7447").unwrap(), "quic/10.0.0.1:7447");
        assert_eq!(endpoint("robot.lan:7447").unwrap(), "quic/robot.lan:7447");
        assert!(endpoint("tls/10.0.0.1:7447")
            .unwrap_err()
            .contains("quic/10.0.0.1:7447"));
        assert_eq!(endpoint("127.0.0.1:7447").unwrap(), "tcp/127.0.0.1:7447");
        assert_eq!(endpoint("[::1]:7447").unwrap(), "tcp/[::1]:7447");
        assert_eq!(endpoint("localhost:7447").unwrap(), "tcp/localhost:7447");
        assert_eq!(endpoint("tcp/10.0.0.1:7447").unwrap(), "tcp/10.0.0.1:7447");
        for bad in ["10.0.0.1", "quic/10.0.0.1", ":7447", "h:99999"] {
            assert!(endpoint(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn plain_tcp_off_loopback_needs_insecure_and_tls_needs_every_file() {
        let cfg = BridgeConfig::default();
        assert_eq!(security("tcp/127.0.0.1:7447", &cfg, false), Ok(None));
        let e = security("tcp/10.0.0.1:7447", &cfg, false).unwrap_err();
        assert!(e.contains("--insecure") && !e.contains('\n'), "{e}");
        assert_eq!(security("tcp/10.0.0.1:7447", &cfg, true), Ok(None));
        let e = security("quic/10.0.0.1:7447", &cfg, true).unwrap_err();
        assert!(e.starts_with("bridge.ca must be given"), "{e}");

        let dir = std::env::temp_dir().join(format!("rrr-tls-unit-{}", std::process::id()));
        let f = certs(&dir, &["10.0.0.1".into()], &cfg).unwrap();
        let mut c = cfg.clone();
        c.ca = f.ca.display().to_string();
        c.certificate = f.robot_certificate.display().to_string();
        let e = security("quic/10.0.0.1:7447", &c, false).unwrap_err();
        assert!(e.starts_with("bridge.private_key must be given"), "{e}");
        c.private_key = dir.join("missing.key").display().to_string();
        let e = security("quic/10.0.0.1:7447", &c, false).unwrap_err();
        assert!(
            e.starts_with("bridge.private_key: ") && e.ends_with("is not a file"),
            "{e}"
        );
        c.private_key = f.robot_private_key.display().to_string();
        assert!(security("quic/10.0.0.1:7447", &c, false).unwrap().is_some());
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&f.robot_private_key)
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
