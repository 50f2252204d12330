//! The best-effort half of a loop process (copper-rs style): a thread of
//! its own publishes the loop's telemetry and reads the supervisor.
//!
//! iceoryx2 updates a port's connections inside `send` and `receive`, and
//! that allocates whenever a peer joins: a bridge, a late supervisor, a
//! Python watcher. So the loop thread never touches a port whose peers can
//! change mid-run. It hands telemetry over through a lock-free bounded
//! queue and reads the supervisor's last word from atomics; the sidecar
//! does the iceoryx2 work, allocations and all, off the critical path.

use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::{JoinHandle, Thread};
use std::time::Duration;

use crossbeam_queue::ArrayQueue;
use iceoryx2::prelude::ZeroCopySend;

use crate::config::{ClockMode, RtConfig};
use crate::msg::{ControllerTelemetry, PlantTelemetry, SupervisorMsg, COMMAND_SAFE_STOP};
use crate::rt::now_ns;
use crate::transport::{self, Names, Services};

/// A telemetry message and the service it goes out on.
pub trait Telemetry: Debug + ZeroCopySend + Copy + Send + 'static {
    fn service(n: &Names) -> String;
    /// What the sidecar adds as it publishes at `now`, off the loop thread.
    fn stamp(&mut self, _view: &SupervisorView, _now: u64) {}
}

impl Telemetry for PlantTelemetry {
    fn service(n: &Names) -> String {
        n.telemetry_plant()
    }

    /// The latest supervisor message echoed back, and how long it sat on
    /// this host since the robot's bridge forwarded it (since the sidecar
    /// took it, on one host): the supervisor's heartbeat round trip then
    /// holds the link alone, not the wait for the next sample.
    fn stamp(&mut self, view: &SupervisorView, now: u64) {
        let heard = view.heard_ns();
        if heard != 0 {
            let relay = view.relay_ns.load(Ordering::Relaxed);
            let since = if relay != 0 { relay } else { heard };
            self.heartbeat_echo_ns = view.heartbeat_ns.load(Ordering::Relaxed);
            self.heartbeat_held_ns = now.saturating_sub(since);
        }
        self.link_rejected = view.link_rejected.load(Ordering::Relaxed);
    }
}

impl Telemetry for ControllerTelemetry {
    fn service(n: &Names) -> String {
        n.telemetry_controller()
    }
}

/// How far a lockstep plant may run ahead of the supervisor's
/// acknowledgement, in samples, and so how late it passes a safe stop on
/// (`credit + 1` samples after the supervisor's verdict, every run).
/// Under the 100 samples the fault scenarios allow a stop; about 5 ms of
/// lockstep, twice the ack's round trip (two sidecar [`poll`]s and
/// the supervisor's period), and no slower than 512 was. 512 let a stop come
/// up to 512 samples late, at a k that changed from run to run. At most
/// half the telemetry buffer, so that nothing overflows.
pub fn lockstep_credit(telemetry_buffer: usize) -> u64 {
    const LOCKSTEP_CREDIT: u64 = 96;
    LOCKSTEP_CREDIT.min(telemetry_buffer as u64 / 2)
}

/// The supervisor's last word, as the sidecar heard it.
pub struct SupervisorView {
    /// Local receive time of the latest message (0: never heard): the
    /// sender's clock is another host's when the supervisor is remote.
    heard_ns: AtomicU64,
    ack_plant_k: AtomicI64,
    ack_controller_k: AtomicI64,
    /// Latched: a safe stop once commanded stays commanded. Its k, or
    /// [`STOP_NONE`] (`i64::MAX`); a stop no sample triggered is 0.
    stop_k: AtomicI64,
    received: AtomicU64,
    /// The latest message's `heartbeat_ns` (the supervisor's clock),
    /// `link_rejected` and `relay_ns`.
    heartbeat_ns: AtomicU64,
    link_rejected: AtomicU64,
    relay_ns: AtomicU64,
}

/// [`SupervisorView::stop_k`] while no safe stop was commanded.
const STOP_NONE: i64 = i64::MAX;

impl Default for SupervisorView {
    fn default() -> Self {
        Self {
            heard_ns: AtomicU64::new(0),
            ack_plant_k: AtomicI64::new(-1),
            ack_controller_k: AtomicI64::new(-1),
            stop_k: AtomicI64::new(STOP_NONE),
            received: AtomicU64::new(0),
            heartbeat_ns: AtomicU64::new(0),
            link_rejected: AtomicU64::new(0),
            relay_ns: AtomicU64::new(0),
        }
    }
}

impl SupervisorView {
    /// The stop is stored before the acknowledgements, and they release
    /// it: a loop that reads an ack of k also sees a stop triggered at k
    /// (the supervisor sends no ack of k before it judged sample k).
    fn take(&self, m: &SupervisorMsg, now: u64) {
        if m.command == COMMAND_SAFE_STOP && self.stop_k.load(Ordering::Relaxed) == STOP_NONE {
            self.stop_k.store(m.stop_k.max(0), Ordering::Relaxed);
        }
        self.ack_controller_k
            .store(m.ack_controller_k, Ordering::Release);
        self.ack_plant_k.store(m.ack_plant_k, Ordering::Release);
        self.received.fetch_add(1, Ordering::Relaxed);
        self.heartbeat_ns.store(m.heartbeat_ns, Ordering::Relaxed);
        self.link_rejected.store(m.link_rejected, Ordering::Relaxed);
        self.relay_ns.store(m.relay_ns, Ordering::Relaxed);
        self.heard_ns.store(now, Ordering::Release);
    }
    /// When the latest message arrived (0: never).
    #[inline]
    pub fn heard_ns(&self) -> u64 {
        self.heard_ns.load(Ordering::Acquire)
    }
    /// The last sample the supervisor judged in both streams, −1 for none.
    #[inline]
    pub fn ack_k(&self) -> i64 {
        if self.heard_ns() == 0 {
            return -1;
        }
        let p = self.ack_plant_k.load(Ordering::Acquire);
        p.min(self.ack_controller_k.load(Ordering::Acquire))
    }
    #[inline]
    pub fn ack_plant_k(&self) -> i64 {
        if self.heard_ns() == 0 {
            return -1;
        }
        self.ack_plant_k.load(Ordering::Acquire)
    }
    /// The k of the commanded safe stop, if one was commanded.
    #[inline]
    pub fn safe_stop_k(&self) -> Option<u64> {
        let k = self.stop_k.load(Ordering::Relaxed);
        (k != STOP_NONE).then_some(k as u64)
    }
    pub fn received(&self) -> u64 {
        self.received.load(Ordering::Relaxed)
    }
    /// Supervisor messages the robot's bridge dropped, as it last said.
    pub fn link_rejected(&self) -> u64 {
        self.link_rejected.load(Ordering::Relaxed)
    }
}

struct Shared {
    view: SupervisorView,
    stop: AtomicBool,
    sent: AtomicU64,
}

/// What the sidecar did over the run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SidecarStats {
    pub sent: u64,
    /// Telemetry the loop could not hand over (queue full).
    pub dropped: u64,
}

/// The loop's handle on its sidecar thread.
pub struct Sidecar<T: Telemetry> {
    queue: Arc<ArrayQueue<T>>,
    shared: Arc<Shared>,
    thread: Thread,
    join: Option<JoinHandle<()>>,
    dropped: u64,
    wake_on_push: bool,
}

/// The sidecar wakes at least this often to read the supervisor.
const POLL: Duration = Duration::from_millis(1);

/// How often a sidecar (and the supervisor) wakes in `mode`. A lockstep
/// loop that hands over by yielding runs a sample in about 17 µs, so the
/// credit's 96 samples last under 2 ms: with 1 ms polls on both ends of
/// the ack's round trip the plant waited for its credit on a third of its
/// samples. A quarter of it keeps the round trip under 1 ms, for about
/// 4 000 wake-ups a second per thread on the supervisor's core.
pub fn poll(mode: ClockMode) -> Duration {
    match mode {
        ClockMode::Realtime => POLL,
        ClockMode::Lockstep => POLL / 4,
    }
}

impl<T: Telemetry> Sidecar<T> {
    /// Start the sidecar of `role` on `names`: its own iceoryx2 node, the
    /// telemetry publisher and the supervisor subscriber. Returns once
    /// its ports exist, so that peers see them before the run begins.
    ///
    /// `wake_on_push`: each [`Sidecar::push`] wakes the thread (a futex
    /// wake, an inter-processor interrupt on a VM). The realtime plant takes
    /// it once τ(k) came, off the round trip. A realtime controller must not
    /// pay it: on a shared core the plant runs only once the controller
    /// blocks, so every instruction after the torque send is round trip.
    /// Nor does lockstep, where the loop runs flat out and each wake costs
    /// one sample's round trip (the trio's loop took 200 ms with it, 150 ms
    /// without); the [`lockstep_credit`] covers the lag of its [`poll`].
    /// Without it the sidecar drains every `poll`.
    pub fn start(
        names: &Names,
        role: &str,
        telemetry_buffer: usize,
        loop_rt: &RtConfig,
        wake_on_push: bool,
        poll: Duration,
    ) -> Result<Self, String> {
        let queue = Arc::new(ArrayQueue::<T>::new(telemetry_buffer.max(64)));
        let shared = Arc::new(Shared {
            view: SupervisorView::default(),
            stop: AtomicBool::new(false),
            sent: AtomicU64::new(0),
        });
        let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel::<Result<(), String>>(1);
        let rt = loop_rt.clone();
        let (q, s, names, who) = (
            queue.clone(),
            shared.clone(),
            names.clone(),
            role.to_string(),
        );
        let join = std::thread::Builder::new()
            .name(format!("{role}-sidecar"))
            .spawn(move || {
                // Its own core only once its ports are up: meanwhile the
                // loop waits for it, and the loop's core is the idle one.
                crate::rt::sidecar_priority();
                let ports = (|| {
                    // Its three services only, not all nine.
                    let node = transport::node(&names, &format!("{who}/sidecar"))?;
                    let service = T::service(&names);
                    let telemetry =
                        Services::open_telemetry::<T>(&node, &service, telemetry_buffer)?;
                    let publisher = transport::publisher(&telemetry, &service)?;
                    let news = Services::open_telemetry_event(&node, &names)?;
                    let event = transport::notifier(&news, &names.telemetry_event())?;
                    let commands = Services::open_supervisor(&node, &names)?;
                    let supervisor = transport::supervisor_subscriber(&commands, &names)?;
                    Ok((
                        node,
                        (telemetry, news, commands),
                        publisher,
                        event,
                        supervisor,
                    ))
                })();
                crate::rt::sidecar_core(&rt);
                let (_node, _services, publisher, event, supervisor) = match ports {
                    Ok(p) => {
                        let _ = ready_tx.send(Ok(()));
                        p
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                loop {
                    let stopping = s.stop.load(Ordering::Acquire);
                    while let Some(m) = transport::take(&supervisor) {
                        s.view.take(&m, now_ns());
                    }
                    let mut sent = 0;
                    while let Some(mut m) = q.pop() {
                        m.stamp(&s.view, now_ns());
                        sent += transport::send(&publisher, m) as u64;
                    }
                    if sent > 0 {
                        s.sent.fetch_add(sent, Ordering::Relaxed);
                        let _ = event.notify();
                    }
                    if stopping {
                        return;
                    }
                    std::thread::park_timeout(poll);
                }
            })
            .map_err(|e| format!("cannot start the {role} sidecar thread: {e}"))?;
        let thread = join.thread().clone();
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(_) => return Err(format!("the {role} sidecar thread ended at start-up")),
        }
        Ok(Self {
            queue,
            shared,
            thread,
            join: Some(join),
            dropped: 0,
            wake_on_push,
        })
    }

    /// Hand one message over, and wake the sidecar if it was started so:
    /// lock-free, no allocation (a futex wake at most). A full queue drops
    /// and counts.
    #[inline]
    pub fn push(&mut self, m: T) {
        if self.queue.push(m).is_err() {
            self.dropped += 1;
        }
        if self.wake_on_push {
            self.thread.unpark();
        }
    }

    /// Wake the sidecar to look at the supervisor now.
    #[inline]
    pub fn poke(&self) {
        self.thread.unpark();
    }

    #[inline]
    pub fn supervisor(&self) -> &SupervisorView {
        &self.shared.view
    }

    /// Publish what is still queued, then end the thread.
    pub fn finish(&mut self) -> SidecarStats {
        self.shared.stop.store(true, Ordering::Release);
        self.thread.unpark();
        if let Some(j) = self.join.take() {
            let _ = j.join();
        }
        SidecarStats {
            sent: self.shared.sent.load(Ordering::Relaxed),
            dropped: self.dropped,
        }
    }
}

impl<T: Telemetry> Drop for Sidecar<T> {
    fn drop(&mut self) {
        self.finish();
    }
}
