//! `rrr-bridge`: one prefix's telemetry and supervisor services joined to
//! zenoh, so that the operator's host supervises a loop that runs on the
//! robot's.
//!
//! It speaks iceoryx2's link tunnel: the zenoh carrier of
//! `iceoryx2-integrations-zenoh-link-carrier` (offers, channels keyed by
//! the service descriptor) and its frames (the sample's bytes as they lie
//! in shared memory), so that the upstream `iox2-link-tunnel-zenoh` can
//! stand on the other side. It does not use the tunnel's `Link`, which
//! opens a publisher and a subscriber on every bridged service: on the
//! operator's host that publisher would take the supervisor service's one
//! commander slot. Each side here opens only the direction it forwards,
//! through the trio's own `Services`, so buffers and publisher counts are
//! the trio's:
//!
//! | side     | out (iceoryx2 → zenoh)       | in (zenoh → iceoryx2)        |
//! |----------|------------------------------|------------------------------|
//! | robot    | `telemetry/plant`, `telemetry/controller` | `supervisor` (its one publisher) |
//! | operator | `supervisor`                 | `telemetry/plant`, `telemetry/controller` |
//!
//! Encoder and torque never cross: the 1 kHz loop stays on one host.

#![forbid(unsafe_code)]

pub mod check;
pub mod impair;
pub mod intrude;
pub mod tls;

use std::fmt::Debug;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Duration;

use zenoh::Wait;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::service::local_threadsafe;
use iceoryx2::service::messaging_pattern::MessagingPattern;
use iceoryx2_integrations_zenoh_link_carrier::{ZenohCarrier, ZenohChannel};
use iceoryx2_link_backend::service_description::{
    PublishSubscribeTypes, ServiceDescription, ServiceDescriptor, ServiceTypes,
};
use iceoryx2_link_backend::WakeHandle;
use iceoryx2_link_carrier::{Announcement, Carrier, Channel, Frame};
use serde::{Deserialize, Serialize};

use rrr_common::msg::{ControllerTelemetry, PlantTelemetry, SupervisorMsg};
use rrr_common::rt::{now_ns, terminated};
use rrr_common::transport::{self, Names, Pub, Services, Sub, Svc};

use crate::impair::{Impairer, Impairment};

pub const PROGRAM: &str = "rrr-bridge";

/// Which host this bridge stands on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// Beside the plant and the controller: telemetry out, supervisor in.
    Robot,
    /// Beside the supervisor: supervisor out, telemetry in.
    Operator,
}

/// How the zenoh session reaches the other side.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Endpoint {
    Listen(String),
    Connect(String),
}

/// The zenoh session: peer mode, one explicit endpoint, scouting
/// (multicast and gossip) only when asked for; over mutual TLS with `tls`,
/// and then with `acl`, zenoh's access control as JSON.
pub fn zenoh_config(
    endpoint: &Endpoint,
    scouting: bool,
    tls: Option<&tls::Identity>,
    acl: Option<&str>,
) -> Result<zenoh::Config, String> {
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| format!("zenoh config {key} = {value}: {e}"))
    };
    set(&mut c, "mode", "\"peer\"".into())?;
    set(&mut c, "scouting/multicast/enabled", scouting.to_string())?;
    set(&mut c, "scouting/gossip/enabled", scouting.to_string())?;
    match endpoint {
        Endpoint::Listen(e) => set(&mut c, "listen/endpoints", format!("[\"{e}\"]"))?,
        Endpoint::Connect(e) => {
            set(&mut c, "connect/endpoints", format!("[\"{e}\"]"))?;
            // Keep trying: the other side may start later, or the link may
            // be down for a while.
            set(&mut c, "connect/timeout_ms", "-1".into())?;
            set(&mut c, "listen/endpoints", "[]".into())?;
        }
    }
    if let Some(id) = tls {
        for (k, v) in tls::settings(id, matches!(endpoint, Endpoint::Listen(_))) {
            set(&mut c, &k, v)?;
        }
    }
    if let Some(acl) = acl {
        set(&mut c, "access_control", acl.to_string())?;
    }
    Ok(c)
}

/// What one bridged service moved over the run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ServiceCount {
    pub service: String,
    /// "out": iceoryx2 → zenoh; "in": zenoh → iceoryx2.
    pub direction: String,
    pub frames: u64,
    /// Dropped by `--impair` loss (out only).
    pub impaired: u64,
    /// Frames that did not fit the service's types (in only).
    pub malformed: u64,
    /// Samples the local publisher could not take (in only).
    pub unpublished: u64,
    /// Arrivals dropped because the bridge fell `INBOX` frames behind (in only).
    pub overflowed: u64,
    /// Dropped by the robot's check of what reaches the supervisor service
    /// (`check::SupervisorCheck`; in only), by rule.
    pub rejected: check::Rejected,
}

/// `rrr-bridge`'s report, printed as JSON at the end (`--report`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BridgeReport {
    pub side: Option<Side>,
    pub prefix: String,
    pub impairment: Impairment,
    pub services: Vec<ServiceCount>,
    /// Times the bridge woke (events, arrivals, due frames).
    pub wakes: u64,
    /// Time from taking a sample off iceoryx2 to handing it to zenoh,
    /// impairment included \[ns\] (out only).
    pub hold_ns: rrr_common::run_report::Percentiles,
    /// Every frame that reached this side on any tunnel channel, by the
    /// prefix's service it belongs to: the audit that encoder and torque
    /// never cross, whatever bridge stands on the other side.
    pub wire: Vec<WireCount>,
}

/// Frames seen on the wire for one service (or `unknown`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WireCount {
    pub service: String,
    pub frames: u64,
}

/// Counts the frames of every channel key, resolved to the prefix's
/// service names through their hashes (the key is
/// `iox2/v1/channel/<service hash>/<fingerprint>`).
struct WireAudit {
    names: Vec<String>,
    counts: Arc<Vec<AtomicU64>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl WireAudit {
    fn start(session: &zenoh::Session, names: &Names) -> Result<Self, String> {
        let mut all = vec![
            (names.encoder(), MessagingPattern::PublishSubscribe),
            (names.torque(), MessagingPattern::PublishSubscribe),
            (names.telemetry_plant(), MessagingPattern::PublishSubscribe),
            (
                names.telemetry_controller(),
                MessagingPattern::PublishSubscribe,
            ),
            (names.supervisor(), MessagingPattern::PublishSubscribe),
        ];
        for e in [
            names.encoder_event(),
            names.torque_event(),
            names.telemetry_event(),
            names.supervisor_event(),
        ] {
            all.push((e, MessagingPattern::Event));
        }
        let mut service_names = Vec::new();
        let mut hashes = Vec::new();
        for (n, pattern) in all {
            let d = descriptor(&n, pattern)?;
            hashes.push(d.hash().as_str().to_string());
            service_names.push(n);
        }
        service_names.push("unknown".into());
        let counts: Arc<Vec<AtomicU64>> = Arc::new(
            (0..service_names.len())
                .map(|_| AtomicU64::new(0))
                .collect(),
        );
        let (c, h) = (counts.clone(), hashes);
        let subscriber = session
            .declare_subscriber("iox2/v1/channel/**")
            .callback(move |sample| {
                let key = sample.key_expr().as_str();
                let i = key
                    .split('/')
                    .nth(3)
                    .and_then(|hash| h.iter().position(|x| x == hash))
                    .unwrap_or(h.len());
                c[i].fetch_add(1, Ordering::Relaxed);
            })
            .wait()
            .map_err(|e| format!("cannot audit the wire: {e}"))?;
        Ok(Self {
            names: service_names,
            counts,
            _subscriber: subscriber,
        })
    }

    fn counts(&self) -> Vec<WireCount> {
        self.names
            .iter()
            .zip(self.counts.iter())
            .map(|(n, c)| WireCount {
                service: n.clone(),
                frames: c.load(Ordering::Relaxed),
            })
            .collect()
    }
}

/// The link tunnel's key of a service's frames, for any type fingerprint:
/// `iox2/v1/channel/<service hash>/*` (the carrier's `keys::channel`,
/// which is private to it).
pub(crate) fn channel_key(d: &ServiceDescription) -> String {
    format!("iox2/v1/channel/{}/*", d.hash().as_str())
}

/// A message type the bridge carries, with its descriptor as the tunnel
/// announces it.
pub(crate) fn descriptor(
    name: &str,
    pattern: MessagingPattern,
) -> Result<ServiceDescription, String> {
    let sn: ServiceName = name
        .try_into()
        .map_err(|e| format!("service name {name:?}: {e:?}"))?;
    let details =
        <Svc as iceoryx2::service::Service>::details(&sn, transport::iox2_config(), pattern)
            .map_err(|e| format!("cannot read the details of {name}: {e:?}"))?
            .ok_or_else(|| format!("service {name} does not exist"))?;
    ServiceDescription::try_from(&details.static_details)
        .map_err(|e| format!("service {name} cannot be described: {e}"))
}

fn pubsub_types(d: &ServiceDescription) -> Result<PublishSubscribeTypes, String> {
    match d.types() {
        ServiceTypes::PublishSubscribe(t) => Ok(t.clone()),
        _ => Err(format!("{} is not a publish-subscribe service", d.name())),
    }
}

/// iceoryx2 → zenoh for one service.
struct Outbound<T: Debug + ZeroCopySend + Copy + 'static> {
    count: ServiceCount,
    sub: Sub<T>,
    channel: ZenohChannel,
    impairer: Impairer,
}

/// Frames one inbound service may hold before the bridge takes them: 4 s
/// of a 1 kHz stream (the carrier's own channel holds 64, and a bridge
/// descheduled for 64 ms on a loaded host would lose heartbeats).
const INBOX: usize = 4096;

/// What zenoh brings for one service, queued by its callback: the bridge's
/// own subscriber on the tunnel's channel key, so that an arrival is either
/// taken or counted as overflowed.
struct Arrivals {
    rx: mpsc::Receiver<zenoh::bytes::ZBytes>,
    overflowed: Arc<AtomicU64>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Arrivals {
    /// Frames from other peers on `d`'s channel key (any type
    /// fingerprint: `Frame::parse` judges the frame).
    fn open(
        session: &zenoh::Session,
        d: &ServiceDescription,
        wake: WakeHandle,
    ) -> Result<Self, String> {
        let key = channel_key(d);
        let (tx, rx) = mpsc::sync_channel(INBOX);
        let overflowed = Arc::new(AtomicU64::new(0));
        let o = overflowed.clone();
        let subscriber = session
            .declare_subscriber(key.clone())
            .allowed_origin(zenoh::sample::Locality::Remote)
            .callback(move |sample| {
                if tx.try_send(sample.payload().clone()).is_err() {
                    o.fetch_add(1, Ordering::Relaxed);
                }
                wake.signal();
            })
            .wait()
            .map_err(|e| format!("cannot subscribe to {key}: {e}"))?;
        Ok(Self {
            rx,
            overflowed,
            _subscriber: subscriber,
        })
    }
}

/// zenoh → iceoryx2 for one service.
struct Inbound<T: Debug + ZeroCopySend + Copy + 'static> {
    count: ServiceCount,
    publisher: Pub<T>,
    arrivals: Arrivals,
    types: PublishSubscribeTypes,
}

fn count(service: &str, direction: &str) -> ServiceCount {
    ServiceCount {
        service: service.into(),
        direction: direction.into(),
        ..Default::default()
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Outbound<T> {
    /// Offer `name` on zenoh and open its channel.
    fn open(
        carrier: &mut ZenohCarrier,
        name: &str,
        sub: Sub<T>,
        impairer: Impairer,
    ) -> Result<Self, String> {
        let desc = ServiceDescriptor::from(&descriptor(name, MessagingPattern::PublishSubscribe)?);
        carrier
            .announce(Announcement::Offered {
                descriptor: desc.clone(),
            })
            .map_err(|e| format!("cannot announce {name}: {e}"))?;
        let channel = carrier
            .open_channel(&desc)
            .map_err(|e| format!("cannot open the zenoh channel of {name}: {e}"))?;
        Ok(Self {
            count: count(name, "out"),
            sub,
            channel,
            impairer,
        })
    }

    /// Take what iceoryx2 holds into the impairer, then send what is due.
    fn pump(&mut self, h: &mut hdr::Hist) -> bool {
        let now = now_ns();
        let mut any = false;
        while let Some(m) = transport::take(&self.sub) {
            // Frame: no user header (the trio's is `()`), then the payload.
            let mut bytes = Vec::with_capacity(8 + core::mem::size_of::<T>());
            bytes.extend_from_slice(&now.to_le_bytes());
            bytes.extend_from_slice(transport::bytes_of(&m));
            self.impairer.offer(now, bytes);
            any = true;
        }
        let now = now_ns();
        while let Some(held) = self.impairer.due(now) {
            let taken = u64::from_le_bytes(held[..8].try_into().unwrap_or([0; 8]));
            let frame = Frame {
                header: &[],
                payload: &held[8..],
            };
            if self.channel.send(frame).is_ok() {
                self.count.frames += 1;
                h.record(now_ns().saturating_sub(taken));
            }
        }
        self.count.impaired = self.impairer.dropped;
        any
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Inbound<T> {
    /// Subscribe to `name`'s frames from other peers.
    fn open(
        session: &zenoh::Session,
        name: &str,
        publisher: Pub<T>,
        wake: WakeHandle,
    ) -> Result<Self, String> {
        let d = descriptor(name, MessagingPattern::PublishSubscribe)?;
        let arrivals = Arrivals::open(session, &d, wake)?;
        let types = pubsub_types(&d)?;
        Ok(Self {
            count: count(name, "in"),
            publisher,
            arrivals,
            types,
        })
    }

    /// Publish every frame zenoh holds that `admit` lets through (it may
    /// stamp the message). True if any was published.
    fn pump(&mut self, admit: &mut dyn FnMut(&mut T) -> bool) -> bool {
        let mut any = false;
        while let Ok(bytes) = self.arrivals.rx.try_recv() {
            let got = Frame::parse(&bytes.to_bytes(), &self.types)
                .ok()
                .and_then(|f| transport::from_bytes::<T>(f.payload));
            let Some(mut m) = got else {
                self.count.malformed += 1;
                continue;
            };
            if !admit(&mut m) {
                continue;
            }
            if transport::send(&self.publisher, m) {
                self.count.frames += 1;
                any = true;
            } else {
                self.count.unpublished += 1;
            }
        }
        self.count.overflowed = self.arrivals.overflowed.load(Ordering::Relaxed);
        any
    }
}

/// Hold-time histogram (the bridge is not on the loop's path: it may
/// allocate, but records into one fixed histogram).
mod hdr {
    pub struct Hist(hdrhistogram::Histogram<u64>);
    impl Hist {
        pub fn new() -> Self {
            Self(rrr_common::hgrm::histogram())
        }
        pub fn record(&mut self, ns: u64) {
            rrr_common::hgrm::record(&mut self.0, ns as i64);
        }
        pub fn percentiles(&self) -> rrr_common::run_report::Percentiles {
            rrr_common::run_report::Percentiles::of(&self.0)
        }
    }
}

/// The bridge of one side, ready to run.
pub struct Bridge {
    side: Side,
    names: Names,
    audit: WireAudit,
    /// The local event this side wakes on (news to send out).
    local_wake: Listener<Svc>,
    /// Signalled by the carrier when zenoh brings something.
    remote_wake: Listener<local_threadsafe::Service>,
    _wake_node: Node<local_threadsafe::Service>,
    fwd: Forwarders,
    /// Closed before the last pass, so that the audit and the inbound
    /// subscribers stop together and every frame either counts is counted.
    session: zenoh::Session,
    _carrier: ZenohCarrier,
    _services: Services,
    _node: Node<Svc>,
}

/// The channels of one side: each side fills the ones it forwards.
struct Forwarders {
    out_plant: Option<Outbound<PlantTelemetry>>,
    out_controller: Option<Outbound<ControllerTelemetry>>,
    out_supervisor: Option<Outbound<SupervisorMsg>>,
    in_plant: Option<Inbound<PlantTelemetry>>,
    in_controller: Option<Inbound<ControllerTelemetry>>,
    in_supervisor: Option<Inbound<SupervisorMsg>>,
    telemetry_event: Notifier<Svc>,
    /// The robot's judge of what reaches its supervisor service.
    check: check::SupervisorCheck,
    report: BridgeReport,
    hold: hdr::Hist,
}

/// The in-process iceoryx2 event through which the carrier signals arrivals:
/// its node (kept alive by the bridge), the bridge's listener and the
/// carrier's notifier.
type WakeEvent = (
    Node<local_threadsafe::Service>,
    Listener<local_threadsafe::Service>,
    Notifier<local_threadsafe::Service>,
);

fn wake_event(names: &Names) -> Result<WakeEvent, String> {
    let wake_node = NodeBuilder::new()
        .config(transport::iox2_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<local_threadsafe::Service>()
        .map_err(|e| format!("cannot create the wake node: {e:?}"))?;
    let wake_name: ServiceName = format!("{}/bridge/wake", names.prefix)
        .as_str()
        .try_into()
        .map_err(|e| format!("wake service name: {e:?}"))?;
    let wake_service = wake_node
        .service_builder(&wake_name)
        .event()
        .open_or_create()
        .map_err(|e| format!("cannot create the wake service: {e:?}"))?;
    let remote_wake = wake_service
        .listener_builder()
        .create()
        .map_err(|e| format!("cannot create the wake listener: {e:?}"))?;
    let wake_notifier = wake_service
        .notifier_builder()
        .create()
        .map_err(|e| format!("cannot create the wake notifier: {e:?}"))?;
    Ok((wake_node, remote_wake, wake_notifier))
}

/// Everything `Bridge::start` needs.
pub struct BridgeArgs {
    pub side: Side,
    pub endpoint: Endpoint,
    /// Mutual TLS with this identity, and the access control by common name.
    pub tls: Option<tls::Identity>,
    pub scouting: bool,
    pub impairment: Impairment,
    pub seed: u64,
}

impl Bridge {
    /// Open the prefix's services with the trio's settings, the zenoh
    /// session, and the channels this side forwards; announce what it
    /// offers. Exit 1 material: a local supervisor already holding the
    /// supervisor service on the robot's host refuses this bridge.
    pub fn start(cfg: &rrr_common::Config, args: &BridgeArgs) -> Result<Self, String> {
        let names = Names::new(&cfg.services.prefix);
        let node = transport::node(&names, "bridge")?;
        let services = Services::of(&node, &cfg.services)?;
        let buffer = cfg.services.telemetry_buffer;
        let acl = match args.tls {
            Some(_) => Some(tls::access_control(args.side, &names, &cfg.bridge)?),
            None => None,
        };
        let zc = zenoh_config(
            &args.endpoint,
            args.scouting,
            args.tls.as_ref(),
            acl.as_deref(),
        )?;
        let session = zenoh::open(zc)
            .wait()
            .map_err(|e| format!("cannot open the zenoh session on {:?}: {e}", args.endpoint))?;
        let audit = WireAudit::start(&session, &names)?;
        let mut carrier = ZenohCarrier::open(session.clone())
            .map_err(|e| format!("cannot start the link-tunnel carrier: {e}"))?;

        let (wake_node, remote_wake, wake_notifier) = wake_event(&names)?;
        let wake = WakeHandle::new(wake_notifier);
        iceoryx2_link_backend::Reactive::attach(&mut carrier, wake.clone());

        let impairer = |n: u64| Impairer::new(args.impairment, args.seed.wrapping_add(n));

        let mut b = (None, None, None, None, None, None);
        let (tp, tc, sv) = (
            names.telemetry_plant(),
            names.telemetry_controller(),
            names.supervisor(),
        );
        let local_wake = match args.side {
            Side::Robot => {
                // The claim first: a local supervisor already commanding
                // this prefix refuses the bridge (exactly one commander).
                let publisher = transport::publisher(&services.supervisor, &sv)?;
                b.5 = Some(Inbound::open(&session, &sv, publisher, wake.clone())?);
                let sub = transport::subscriber(&services.telemetry_plant, &tp, buffer)?;
                b.0 = Some(Outbound::open(&mut carrier, &tp, sub, impairer(1))?);
                let sub = transport::subscriber(&services.telemetry_controller, &tc, buffer)?;
                b.1 = Some(Outbound::open(&mut carrier, &tc, sub, impairer(2))?);
                transport::listener(&services.telemetry_event, &names.telemetry_event())?
            }
            Side::Operator => {
                let sub =
                    transport::subscriber(&services.supervisor, &sv, transport::CONTROL_BUFFER)?;
                b.2 = Some(Outbound::open(&mut carrier, &sv, sub, impairer(3))?);
                let publisher = transport::publisher(&services.telemetry_plant, &tp)?;
                b.3 = Some(Inbound::open(&session, &tp, publisher, wake.clone())?);
                let publisher = transport::publisher(&services.telemetry_controller, &tc)?;
                b.4 = Some(Inbound::open(&session, &tc, publisher, wake.clone())?);
                transport::listener(&services.supervisor_event, &names.supervisor_event())?
            }
        };
        let telemetry_event =
            transport::notifier(&services.telemetry_event, &names.telemetry_event())?;
        let fwd = Forwarders {
            report: BridgeReport {
                side: Some(args.side),
                prefix: names.prefix.clone(),
                impairment: args.impairment,
                ..Default::default()
            },
            out_plant: b.0,
            out_controller: b.1,
            out_supervisor: b.2,
            in_plant: b.3,
            in_controller: b.4,
            in_supervisor: b.5,
            telemetry_event,
            check: check::SupervisorCheck::default(),
            hold: hdr::Hist::new(),
        };
        Ok(Self {
            side: args.side,
            names,
            audit,
            local_wake,
            remote_wake,
            _wake_node: wake_node,
            fwd,
            session,
            _carrier: carrier,
            _services: services,
            _node: node,
        })
    }

    pub fn side(&self) -> Side {
        self.side
    }

    pub fn prefix(&self) -> &str {
        &self.names.prefix
    }

    /// Forward until SIGINT/SIGTERM: wake on the local event, on zenoh's
    /// arrivals, or when a held (impaired) frame falls due; never on a
    /// poll, except a 50 ms look at the termination flag.
    pub fn run(&mut self) -> Result<(), String> {
        let waitset = transport::waitset()?;
        let _local = waitset
            .attach_notification(&self.local_wake)
            .map_err(|e| format!("cannot attach the local event: {e:?}"))?;
        let _remote = waitset
            .attach_notification(&self.remote_wake)
            .map_err(|e| format!("cannot attach the zenoh wake: {e:?}"))?;
        let fwd = &mut self.fwd;
        while !terminated() {
            fwd.pump();
            let now = now_ns();
            let next = [
                fwd.out_plant
                    .as_ref()
                    .and_then(|o| o.impairer.next_due_ns()),
                fwd.out_controller
                    .as_ref()
                    .and_then(|o| o.impairer.next_due_ns()),
                fwd.out_supervisor
                    .as_ref()
                    .and_then(|o| o.impairer.next_due_ns()),
            ]
            .into_iter()
            .flatten()
            .min();
            let timeout = match next {
                Some(due) => Duration::from_nanos(due.saturating_sub(now).max(1)),
                None => Duration::from_millis(50),
            }
            .min(Duration::from_millis(50));
            let _ = waitset
                .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout);
            let _ = self.local_wake.try_wait(|_| {});
            let _ = self.remote_wake.try_wait(|_| {});
            fwd.report.wakes += 1;
        }
        fwd.pump();
        let _ = self.session.close().wait();
        fwd.pump();
        Ok(())
    }

    /// What it moved, per service.
    pub fn report(&self) -> BridgeReport {
        BridgeReport {
            wire: self.audit.counts(),
            ..self.fwd.report()
        }
    }
}

impl Forwarders {
    /// One pass in both directions.
    fn pump(&mut self) {
        if let Some(o) = self.out_plant.as_mut() {
            o.pump(&mut self.hold);
        }
        if let Some(o) = self.out_controller.as_mut() {
            o.pump(&mut self.hold);
        }
        if let Some(o) = self.out_supervisor.as_mut() {
            o.pump(&mut self.hold);
        }
        let mut telemetry = false;
        if let Some(i) = self.in_plant.as_mut() {
            telemetry |= i.pump(&mut |_| true);
        }
        if let Some(i) = self.in_controller.as_mut() {
            telemetry |= i.pump(&mut |_| true);
        }
        if let Some(i) = self.in_supervisor.as_mut() {
            let check = &mut self.check;
            i.pump(&mut |m| {
                let now = now_ns();
                let through = check.step(m, now).is_ok();
                m.link_rejected = check.rejected.total();
                m.relay_ns = now;
                through
            });
            i.count.rejected = check.rejected;
        }
        if telemetry {
            let _ = self.telemetry_event.notify();
        }
    }

    /// What it moved, per service.
    pub fn report(&self) -> BridgeReport {
        let mut r = self.report.clone();
        let outs = [
            self.out_plant.as_ref().map(|o| o.count.clone()),
            self.out_controller.as_ref().map(|o| o.count.clone()),
            self.out_supervisor.as_ref().map(|o| o.count.clone()),
            self.in_plant.as_ref().map(|i| i.count.clone()),
            self.in_controller.as_ref().map(|i| i.count.clone()),
            self.in_supervisor.as_ref().map(|i| i.count.clone()),
        ];
        r.services = outs.into_iter().flatten().collect();
        r.hold_ns = self.hold.percentiles();
        r
    }
}
