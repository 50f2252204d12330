//! The trio's iceoryx2 services, opened the same way by every process, so
//! that their settings always match.

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::config::WakeMode;
use crate::msg::{ControllerTelemetry, EncoderMsg, PlantTelemetry, SupervisorMsg, TorqueMsg};

pub type Svc = ipc::Service;
pub type Pub<T> = Publisher<Svc, T, ()>;
pub type Sub<T> = Subscriber<Svc, T, ()>;

/// iceoryx2 tells payload types apart by their type name: each message's is
/// its versioned `TYPE_NAME` from [`crate::msg`], so a peer built with
/// another layout is refused when it opens the service.
macro_rules! zero_copy_send {
    ($($t:ident),*) => {$(
        // SAFETY: a #[repr(C)] struct of integers and floats only (no
        // pointers, references or handles), size and alignment asserted in
        // msg.rs; the name changes with the layout version.
        unsafe impl ZeroCopySend for $t {
            unsafe fn type_name() -> &'static str {
                $t::TYPE_NAME
            }
        }
    )*};
}

zero_copy_send!(
    EncoderMsg,
    TorqueMsg,
    PlantTelemetry,
    ControllerTelemetry,
    SupervisorMsg
);

/// Samples an encoder or torque subscriber queues: a stalled reader loses
/// the oldest (safe overflow) and sees the gap in k.
pub const CONTROL_BUFFER: usize = 16;

/// The service names under one prefix.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Names {
    pub prefix: String,
}

impl Names {
    pub fn new(prefix: &str) -> Self {
        Self {
            prefix: prefix.to_string(),
        }
    }
    /// `<prefix>/<leaf>`: every service and node name.
    pub fn path(&self, leaf: &str) -> String {
        format!("{}/{leaf}", self.prefix)
    }

    pub fn node(&self, role: &str) -> String {
        self.path(role)
    }
}

/// The services of the trio, each `<prefix>/<leaf>`.
macro_rules! services {
    ($($name:ident: $leaf:literal),* $(,)?) => {
        impl Names {
            $(#[doc = concat!("`<prefix>/", $leaf, "`")]
            pub fn $name(&self) -> String {
                self.path($leaf)
            })*
        }
    };
}

#[rustfmt::skip]
services!(
    encoder: "encoder", encoder_event: "encoder/event",
    torque: "torque", torque_event: "torque/event",
    telemetry_plant: "telemetry/plant", telemetry_controller: "telemetry/controller",
    telemetry_event: "telemetry/event",
    supervisor: "supervisor", supervisor_event: "supervisor/event",
);

/// iceoryx2's settings for every rrr node: `config/iceoryx2.toml`, compiled
/// in so that no working directory or user file can split the trio across
/// two roots. The unit test `the_iceoryx2_settings_parse` guards the file.
pub fn iox2_config() -> &'static Config {
    static CONFIG: std::sync::OnceLock<Config> = std::sync::OnceLock::new();
    CONFIG.get_or_init(|| {
        toml::from_str(include_str!("../../config/iceoryx2.toml"))
            .expect("config/iceoryx2.toml parses (the_iceoryx2_settings_parse)")
    })
}

/// A node for `role`, with iceoryx2's own signal handling off (the
/// processes route SIGINT/SIGTERM to [`crate::rt`]). Creating it also
/// removes the resources of dead nodes left by a SIGKILL.
pub fn node(names: &Names, role: &str) -> Result<Node<Svc>, String> {
    set_log_level(LogLevel::Error);
    let config = iox2_config();
    let name: NodeName = names
        .node(role)
        .as_str()
        .try_into()
        .map_err(|e| format!("node name {:?}: {e:?}", names.node(role)))?;
    let node = NodeBuilder::new()
        .config(config)
        .name(&name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| format!("cannot create iceoryx2 node {}: {e:?}", names.node(role)))?;
    Ok(node)
}

fn service_name(name: &str) -> Result<ServiceName, String> {
    name.try_into()
        .map_err(|e| format!("service name {name:?}: {e:?}"))
}

/// Open a service, or create it if it does not exist yet.
///
/// Not iceoryx2's `open_or_create`: when it loses the creation race to a
/// peer started at the same moment (the trio's usual start) it sleeps a fixed
/// 25 ms tick before it opens. Opening right after a lost race waits only as
/// long as the winner takes to finish, so the retry pause here is short.
fn open_or_create<T, OE: Debug, CE: Debug>(
    what: &str,
    mut open: impl FnMut() -> Result<T, OE>,
    mut create: impl FnMut() -> Result<T, CE>,
    fatal: impl Fn(&OE) -> Option<String>,
) -> Result<T, String> {
    let deadline = std::time::Instant::now() + Duration::from_secs(1);
    let mut open = || match open() {
        Ok(v) => Ok(Ok(v)),
        Err(e) => fatal(&e).map_or(Ok(Err(e)), Err),
    };
    loop {
        if let Ok(v) = open()? {
            return Ok(v);
        }
        let created = match create() {
            Ok(v) => return Ok(v),
            Err(c) => c,
        };
        let opened = match open()? {
            Ok(v) => return Ok(v),
            Err(e) => e,
        };
        if std::time::Instant::now() >= deadline {
            return Err(format!(
                "cannot open iceoryx2 service {what}: open: {opened:?}, create: {created:?}"
            ));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Publishers on the command path (encoder, torque, supervisor): exactly
/// one commander per prefix, enforced by iceoryx2.
pub const EXCLUSIVE: usize = 1;
/// Publishers a telemetry service allows.
pub const TELEMETRY_PUBLISHERS: usize = 4;

/// A publish-subscribe service with `buffer` samples per subscriber and
/// at most `max_publishers` publishers.
pub fn pubsub<T>(
    node: &Node<Svc>,
    name: &str,
    buffer: usize,
    max_publishers: usize,
) -> Result<PubSubFactory<Svc, T, ()>, String>
where
    T: Debug + ZeroCopySend + Copy + 'static,
{
    use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError as E;
    let sn = service_name(name)?;
    let builder = || {
        node.service_builder(&sn)
            .publish_subscribe::<T>()
            .history_size(0)
            .subscriber_max_buffer_size(buffer)
            .enable_safe_overflow(true)
            .max_publishers(max_publishers)
            .max_subscribers(8)
            .max_nodes(16)
    };
    open_or_create(
        name,
        || builder().open(),
        || builder().create(),
        |e| {
            matches!(e, E::IncompatibleTypes).then(|| format!(
                "iceoryx2 service {name} carries another message layout than {} (versioned type names differ): the peer comes from another build version",
                core::any::type_name::<T>()
            ))
        },
    )
}

pub fn event(node: &Node<Svc>, name: &str) -> Result<EventFactory<Svc>, String> {
    let sn = service_name(name)?;
    let builder = || {
        node.service_builder(&sn)
            .event()
            .max_nodes(16)
            .max_notifiers(8)
            .max_listeners(8)
    };
    open_or_create(name, || builder().open(), || builder().create(), |_| None)
}

/// Claim a publisher on `name`. On an exclusive service held by a dead
/// process (SIGKILL leaves its port behind) the dead nodes are cleaned up
/// and the claim retried for up to 1 s; a live holder is named.
pub fn publisher<T: Debug + ZeroCopySend + Copy + 'static>(
    f: &PubSubFactory<Svc, T, ()>,
    name: &str,
) -> Result<Pub<T>, String> {
    use iceoryx2::port::publisher::PublisherCreateError as E;
    let deadline = std::time::Instant::now() + Duration::from_secs(1);
    loop {
        match f.publisher_builder().max_loaned_samples(2).create() {
            Ok(p) => return Ok(p),
            Err(E::ExceedsMaxSupportedPublishers) if std::time::Instant::now() < deadline => {
                cleanup_dead_nodes();
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(E::ExceedsMaxSupportedPublishers) => {
                return Err(format!("cannot claim {name}: it is held by {}", holders(f)))
            }
            Err(e) => return Err(format!("cannot create publisher on {name}: {e:?}")),
        }
    }
}

/// Remove what dead nodes left behind (their ports, so a service they held
/// can be claimed again).
pub fn cleanup_dead_nodes() {
    let _ = Node::<Svc>::list(iox2_config(), |n| {
        if let NodeState::Dead(view) = n {
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
}

/// The nodes (name and pid) holding `f`'s publishers.
fn holders<T: Debug + ZeroCopySend + Copy + 'static>(f: &PubSubFactory<Svc, T, ()>) -> String {
    let mut ids = Vec::new();
    f.dynamic_config().list_publishers(|d| {
        ids.push(d.node_id);
        CallbackProgression::Continue
    });
    let mut names = vec![None; ids.len()];
    let _ = Node::<Svc>::list(iox2_config(), |n| {
        let view = match &n {
            NodeState::Alive(v) => (v.id(), v.details()),
            NodeState::Dead(v) => (v.id(), v.details()),
            _ => return CallbackProgression::Continue,
        };
        if let Some(i) = ids.iter().position(|id| id == view.0) {
            names[i] = view.1.as_ref().map(|d| d.name().to_string());
        }
        CallbackProgression::Continue
    });
    let who: Vec<String> = ids
        .iter()
        .zip(names)
        .map(|(id, name)| {
            format!(
                "node '{}' (pid {})",
                name.unwrap_or_else(|| "unknown".into()),
                id.pid::<Svc>()
                    .map_or("unknown".into(), |p| p.value().to_string())
            )
        })
        .collect();
    if who.is_empty() {
        "another process".into()
    } else {
        who.join(", ")
    }
}

pub fn subscriber<T: Debug + ZeroCopySend + Copy + 'static>(
    f: &PubSubFactory<Svc, T, ()>,
    name: &str,
    buffer: usize,
) -> Result<Sub<T>, String> {
    f.subscriber_builder()
        .buffer_size(buffer)
        .create()
        .map_err(|e| format!("cannot create subscriber on {name}: {e:?}"))
}

pub fn notifier(f: &EventFactory<Svc>, name: &str) -> Result<Notifier<Svc>, String> {
    f.notifier_builder()
        .create()
        .map_err(|e| format!("cannot create notifier on {name}: {e:?}"))
}

pub fn listener(f: &EventFactory<Svc>, name: &str) -> Result<Listener<Svc>, String> {
    f.listener_builder()
        .create()
        .map_err(|e| format!("cannot create listener on {name}: {e:?}"))
}

/// The raw fd a listener wakes on, for ppoll with a nanosecond deadline.
pub fn listener_fd(l: &Listener<Svc>) -> i32 {
    // SAFETY: the fd lives as long as the listener, which outlives every poll.
    unsafe { l.file_descriptor().native_handle() }
}

/// How a loop sleeps until its peer's event: a WaitSet with the watchdog
/// deadline, poll(2) on the listener's fd, or busy polling. The same wake-up
/// for the controller and the bench's pong, so the bench measures the trio's.
pub struct Waker<'w, 'a> {
    waitset: &'w WaitSet<Svc>,
    guard: WaitSetGuard<'w, 'a, Svc>,
    listener: &'a Listener<Svc>,
    fd: i32,
    mode: WakeMode,
    watchdog: Duration,
}

/// A WaitSet that leaves SIGINT/SIGTERM to [`crate::rt`].
pub fn waitset() -> Result<WaitSet<Svc>, String> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| format!("cannot create WaitSet: {e:?}"))
}

impl<'w, 'a> Waker<'w, 'a> {
    pub fn new(
        waitset: &'w WaitSet<Svc>,
        listener: &'a Listener<Svc>,
        mode: WakeMode,
        watchdog: Duration,
    ) -> Result<Self, String> {
        let guard = waitset
            .attach_deadline(listener, watchdog)
            .map_err(|e| format!("cannot attach the listener to the WaitSet: {e:?}"))?;
        let fd = listener_fd(listener);
        Ok(Self {
            waitset,
            guard,
            listener,
            fd,
            mode,
            watchdog,
        })
    }

    /// Sleep until the peer's event (true) or the watchdog deadline (false),
    /// then drain the event. Allocation-free.
    #[inline]
    pub fn wait(&self) -> bool {
        let woke = match self.mode {
            WakeMode::Waitset => {
                let mut event = false;
                let r = self.waitset.wait_and_process_once(|id| {
                    event |= id.has_event_from(&self.guard);
                    CallbackProgression::Continue
                });
                r.is_ok() && event
            }
            WakeMode::Event => {
                let deadline = crate::rt::now_ns() + self.watchdog.as_nanos() as u64;
                crate::rt::wait_readable_until(self.fd, deadline)
            }
            WakeMode::BusyPoll => true,
        };
        if woke {
            let _ = self.listener.try_wait(|_| {});
        }
        woke
    }
}

/// How the receiving end of the loop (the controller, the bench's pong) ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Served {
    /// The plant announced the end of the run.
    Finished,
    /// The plant stopped early (signal) and said so.
    PeerAborted,
    Terminated,
    /// No samples for [`WATCHDOG`], and a look at the node list then
    /// found the peer's node gone (known one [`WATCHDOG`] later).
    PeerLost,
}

/// The receiving end's loop: wake, hand every queued y(k) to `f` with its
/// receive time, until the end-of-run marker, a termination signal, or a
/// silent peer whose node `peer` finds gone. After each [`WATCHDOG`] of
/// silence it asks `peer` and reads the answer at the next. With a
/// `yield_ns` budget (lockstep) it first yields the core to the plant for
/// up to that long ([`crate::rt::yield_until`]) and sleeps only past it;
/// `sleeps` counts the sleeps.
#[inline]
pub fn serve(
    waker: &Waker,
    encoder: &Sub<EncoderMsg>,
    peer: &crate::watch::PeerWatch,
    yield_ns: u64,
    sleeps: &mut u64,
    mut f: impl FnMut(&EncoderMsg, u64),
) -> Served {
    use crate::msg::{FLAG_ABORTED, FLAG_END_OF_RUN};
    use crate::rt::{now_ns, terminated, yield_until};
    let mut last_sample_ns = now_ns();
    loop {
        let ready = || encoder.has_samples().unwrap_or(false);
        // Found by yielding, the plant's event is left pending: while it
        // is, iceoryx2 makes the plant's notify a no-op, so neither side
        // pays a socket syscall per sample. The next sleep drains it.
        if yield_ns == 0 || !yield_until(now_ns() + yield_ns, ready) {
            *sleeps += 1;
            waker.wait();
        }
        if terminated() {
            return Served::Terminated;
        }
        let mut any = false;
        while let Some(m) = take(encoder) {
            let recv_ns = now_ns();
            if m.flags & FLAG_END_OF_RUN != 0 {
                return if m.flags & FLAG_ABORTED != 0 {
                    Served::PeerAborted
                } else {
                    Served::Finished
                };
            }
            any = true;
            f(&m, recv_ns);
        }
        if any {
            last_sample_ns = now_ns();
        } else if now_ns() - last_sample_ns > WATCHDOG_NS {
            last_sample_ns = now_ns();
            if peer.silent_peer_gone() {
                return Served::PeerLost;
            }
        }
    }
}

/// The next sample by value, with the id of the publisher that sent it.
#[inline]
pub fn take_with_origin<T: Debug + ZeroCopySend + Copy + 'static>(
    s: &Sub<T>,
) -> Option<(T, iceoryx2::identifiers::UniquePublisherId)> {
    match s.receive() {
        Ok(Some(sample)) => Some((*sample.payload(), sample.origin())),
        _ => None,
    }
}

/// The only publisher of an exclusive service, once it is there.
pub fn sole_publisher<T: Debug + ZeroCopySend + Copy + 'static>(
    f: &PubSubFactory<Svc, T, ()>,
) -> Option<iceoryx2::identifiers::UniquePublisherId> {
    let mut id = None;
    f.dynamic_config().list_publishers(|d| {
        id = Some(d.publisher_id);
        CallbackProgression::Stop
    });
    id
}

/// A message's bytes, as a bridge puts them on the wire (the link
/// tunnel's frame payload: the iceoryx2 sample as it lies in memory).
pub fn bytes_of<T: ZeroCopySend + Copy>(m: &T) -> &[u8] {
    // SAFETY: every message is #[repr(C)] of integers and floats with
    // explicit padding fields (msg.rs asserts its size), so all
    // size_of::<T>() bytes are initialized.
    unsafe { core::slice::from_raw_parts(m as *const T as *const u8, core::mem::size_of::<T>()) }
}

/// A message from wire bytes; None unless there are exactly size_of::<T>().
pub fn from_bytes<T: ZeroCopySend + Copy>(b: &[u8]) -> Option<T> {
    (b.len() == core::mem::size_of::<T>()).then(|| {
        // SAFETY: the length matches, any bit pattern is a valid message
        // (integers and floats only), and read_unaligned needs no alignment.
        unsafe { core::ptr::read_unaligned(b.as_ptr() as *const T) }
    })
}

/// The next sample by value; its slot goes back to the publisher at once.
#[inline]
pub fn take<T: Debug + ZeroCopySend + Copy + 'static>(s: &Sub<T>) -> Option<T> {
    match s.receive() {
        Ok(Some(sample)) => Some(*sample.payload()),
        _ => None,
    }
}

/// Publish one value (allocation-free: a loan from the shared-memory pool).
#[inline]
pub fn send<T: Debug + ZeroCopySend + Copy + 'static>(p: &Pub<T>, value: T) -> bool {
    match p.loan_uninit() {
        Ok(s) => s.write_payload(value).send().is_ok(),
        Err(_) => false,
    }
}

/// A controller (or the bench's pong) checks its peer's liveness after this
/// much silence.
pub const WATCHDOG_NS: u64 = 50_000_000;
pub const WATCHDOG: Duration = Duration::from_nanos(WATCHDOG_NS);

/// The controller's "set up: send k = 0", on torque/event once its
/// real-time set-up is done (mlockall takes 7–10 ms here, more on a loaded
/// machine). The plant starts its clock on it, not on the controller's
/// first port: on a cold controller the first samples' τ were all misses,
/// and at rest with τ = 0 the robot falls (CI: S^rs lost at k = 56).
pub const CONTROLLER_READY: EventId = EventId::new(1);

/// All the factories of one prefix, with the sizes every process agrees on.
pub struct Services {
    pub names: Names,
    pub encoder: PubSubFactory<Svc, EncoderMsg, ()>,
    pub encoder_event: EventFactory<Svc>,
    pub torque: PubSubFactory<Svc, TorqueMsg, ()>,
    pub torque_event: EventFactory<Svc>,
    pub telemetry_plant: PubSubFactory<Svc, PlantTelemetry, ()>,
    pub telemetry_controller: PubSubFactory<Svc, ControllerTelemetry, ()>,
    /// Fired after telemetry is published, so that a bridge or a watcher
    /// wakes on news instead of polling.
    pub telemetry_event: EventFactory<Svc>,
    pub supervisor: PubSubFactory<Svc, SupervisorMsg, ()>,
    /// Fired after each heartbeat, for a bridge to wake on.
    pub supervisor_event: EventFactory<Svc>,
    pub telemetry_buffer: usize,
}

impl Services {
    /// The services of `cfg.prefix`, with its telemetry buffer.
    pub fn of(node: &Node<Svc>, cfg: &crate::config::ServicesConfig) -> Result<Self, String> {
        Self::open(node, &Names::new(&cfg.prefix), cfg.telemetry_buffer)
    }

    pub fn open(node: &Node<Svc>, names: &Names, telemetry_buffer: usize) -> Result<Self, String> {
        Ok(Self {
            encoder: pubsub(node, &names.encoder(), CONTROL_BUFFER, EXCLUSIVE)?,
            encoder_event: event(node, &names.encoder_event())?,
            torque: pubsub(node, &names.torque(), CONTROL_BUFFER, EXCLUSIVE)?,
            torque_event: event(node, &names.torque_event())?,
            telemetry_plant: Self::open_telemetry(
                node,
                &names.telemetry_plant(),
                telemetry_buffer,
            )?,
            telemetry_controller: Self::open_telemetry(
                node,
                &names.telemetry_controller(),
                telemetry_buffer,
            )?,
            telemetry_event: Self::open_telemetry_event(node, names)?,
            supervisor: Self::open_supervisor(node, names)?,
            supervisor_event: event(node, &names.supervisor_event())?,
            names: names.clone(),
            telemetry_buffer,
        })
    }

    // One service each, for a process that needs only a few (a sidecar):
    // every open reads the service's records.

    /// A telemetry service, `name` of [`Names`] for its message `T`.
    pub fn open_telemetry<T: Debug + ZeroCopySend + Copy + 'static>(
        node: &Node<Svc>,
        name: &str,
        telemetry_buffer: usize,
    ) -> Result<PubSubFactory<Svc, T, ()>, String> {
        pubsub(node, name, telemetry_buffer, TELEMETRY_PUBLISHERS)
    }

    pub fn open_telemetry_event(
        node: &Node<Svc>,
        names: &Names,
    ) -> Result<EventFactory<Svc>, String> {
        event(node, &names.telemetry_event())
    }

    pub fn open_supervisor(
        node: &Node<Svc>,
        names: &Names,
    ) -> Result<PubSubFactory<Svc, SupervisorMsg, ()>, String> {
        pubsub(node, &names.supervisor(), CONTROL_BUFFER, EXCLUSIVE)
    }
}

/// The plant's end of the control loop: it sends y(k) and receives τ(k).
pub struct PlantPorts {
    pub encoder: Pub<EncoderMsg>,
    pub encoder_event: Notifier<Svc>,
    pub torque: Sub<TorqueMsg>,
    pub torque_event: Listener<Svc>,
}

/// The controller's end of the control loop: it receives y(k) and sends τ(k).
pub struct ControllerPorts {
    pub encoder: Sub<EncoderMsg>,
    pub encoder_event: Listener<Svc>,
    pub torque: Pub<TorqueMsg>,
    pub torque_event: Notifier<Svc>,
}

impl Services {
    pub fn plant_ports(&self) -> Result<PlantPorts, String> {
        let n = &self.names;
        // The claim first: a refused plant leaves no port behind.
        let encoder = publisher(&self.encoder, &n.encoder())?;
        Ok(PlantPorts {
            encoder,
            encoder_event: notifier(&self.encoder_event, &n.encoder_event())?,
            torque: subscriber(&self.torque, &n.torque(), CONTROL_BUFFER)?,
            torque_event: listener(&self.torque_event, &n.torque_event())?,
        })
    }

    pub fn controller_ports(&self) -> Result<ControllerPorts, String> {
        let (torque, torque_event) = self.controller_claim()?;
        let (encoder, encoder_event) = self.controller_inbox()?;
        Ok(ControllerPorts {
            encoder,
            encoder_event,
            torque,
            torque_event,
        })
    }

    /// The controller's first ports: the claim on τ. A refused controller
    /// goes no further.
    pub fn controller_claim(&self) -> Result<(Pub<TorqueMsg>, Notifier<Svc>), String> {
        let n = &self.names;
        let torque = publisher(&self.torque, &n.torque())?;
        Ok((torque, notifier(&self.torque_event, &n.torque_event())?))
    }

    /// The controller's last ports, y(k) and its event. The plant starts
    /// k = 0 only on [`CONTROLLER_READY`], sent once the controller is set up.
    pub fn controller_inbox(&self) -> Result<(Sub<EncoderMsg>, Listener<Svc>), String> {
        let n = &self.names;
        Ok((
            subscriber(&self.encoder, &n.encoder(), CONTROL_BUFFER)?,
            listener(&self.encoder_event, &n.encoder_event())?,
        ))
    }

    /// The supervisor's commands, as the plant and the controller read them.
    pub fn supervisor_subscriber(&self) -> Result<Sub<SupervisorMsg>, String> {
        supervisor_subscriber(&self.supervisor, &self.names)
    }
}

/// A subscriber to the supervisor's commands on `f`, the service of
/// [`Services::open_supervisor`].
pub fn supervisor_subscriber(
    f: &PubSubFactory<Svc, SupervisorMsg, ()>,
    names: &Names,
) -> Result<Sub<SupervisorMsg>, String> {
    subscriber(f, &names.supervisor(), CONTROL_BUFFER)
}

/// Liveness of the node `<prefix>/<role>` as iceoryx2 sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Liveness {
    Alive,
    Dead,
    Absent,
}

/// Look `role`'s node up in iceoryx2's node list (allocates; not for the
/// hot path: a loop asks a [`crate::watch::PeerWatch`]).
pub fn liveness(names: &Names, role: &str) -> Liveness {
    let want = names.node(role);
    let mut state = Liveness::Absent;
    let _ = Node::<Svc>::list(iox2_config(), |n| {
        let (name, s) = match &n {
            NodeState::Alive(v) => (
                v.details().as_ref().map(|d| d.name().to_string()),
                Liveness::Alive,
            ),
            NodeState::Dead(v) => (
                v.details().as_ref().map(|d| d.name().to_string()),
                Liveness::Dead,
            ),
            _ => (None, Liveness::Absent),
        };
        if name.as_deref() == Some(want.as_str()) && state != Liveness::Alive {
            state = s;
        }
        CallbackProgression::Continue
    });
    state
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_iceoryx2_settings_parse() {
        let root = iox2_config().global.root_path().to_string();
        assert_ne!(root, Config::default().global.root_path().to_string());
        // Its records are fsynced: the root must lie on tmpfs, not a disk.
        let parent = std::path::Path::new(&root)
            .parent()
            .unwrap()
            .to_str()
            .unwrap();
        let parent = std::ffi::CString::new(parent).unwrap();
        // SAFETY: statfs is plain data; all zeroes is a valid value.
        let mut fs: libc::statfs = unsafe { std::mem::zeroed() };
        // SAFETY: a valid C string and a statfs buffer of the right size.
        let rc = unsafe { libc::statfs(parent.as_ptr(), &mut fs) };
        assert_eq!(rc, 0, "{root}");
        assert_eq!(fs.f_type, libc::TMPFS_MAGIC, "{root} is not on tmpfs");
    }

    #[test]
    fn iceoryx2_sees_the_versioned_type_names() {
        // SAFETY: type_name only returns a static string.
        let names = unsafe {
            [
                <EncoderMsg as ZeroCopySend>::type_name(),
                <TorqueMsg as ZeroCopySend>::type_name(),
                <PlantTelemetry as ZeroCopySend>::type_name(),
                <ControllerTelemetry as ZeroCopySend>::type_name(),
                <SupervisorMsg as ZeroCopySend>::type_name(),
            ]
        };
        assert_eq!(
            names,
            [
                EncoderMsg::TYPE_NAME,
                TorqueMsg::TYPE_NAME,
                PlantTelemetry::TYPE_NAME,
                ControllerTelemetry::TYPE_NAME,
                SupervisorMsg::TYPE_NAME,
            ]
        );
    }
}
