//! The controller process: wakes on each encoder sample and answers τ(k).
//!
//! The critical path is [`ControllerLoop::handle`]: observer, control law,
//! computed torque, two sends. Waiting, liveness and reporting sit outside it.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::service::port_factory::PortFactory as _;

use rrr_common::alloc;
use rrr_common::config::{ClockMode, Config, SupervisorLoss, WakeMode};
use rrr_common::faults::FaultPlan;
use rrr_common::msg::*;
use rrr_common::rt::{self, now_ns, spin_until};
use rrr_common::sidecar::Sidecar;
use rrr_common::transport::{self, Pub, Services, Sub, Svc, Waker, WATCHDOG};
use rrr_common::watch::PeerWatch;

use crate::Controller;

pub use transport::Served as Outcome;

#[derive(Clone, Copy, Debug, Default)]
pub struct Stats {
    pub answered: u64,
    pub gaps: u64,
    pub stale: u64,
    pub last_k: Option<u64>,
    /// k at which the supervisor's heartbeat was found lost.
    pub supervisor_lost_k: Option<u64>,
    /// Times the loop slept on the plant's event (lockstep: its yield
    /// budget ran out; realtime: every sample).
    pub sleeps: u64,
}

pub struct ControllerLoop {
    controller: Controller,
    wake: WakeMode,
    /// Lockstep: yield to the plant this long before sleeping (0: realtime).
    yield_ns: u64,
    services: Services,
    /// y(k) and its event, taken by `run`, which lends them to the WaitSet.
    inbox: Option<(Sub<EncoderMsg>, Listener<Svc>)>,
    torque: Pub<TorqueMsg>,
    torque_event: Notifier<Svc>,
    /// Publishes the telemetry and reads the supervisor, off the loop thread.
    sidecar: Sidecar<ControllerTelemetry>,
    /// Looks the plant up when it falls silent, off the loop thread; taken
    /// by `run`.
    plant_watch: Option<PeerWatch>,
    faults: FaultPlan,
    expected_k: u64,
    seq: u64,
    mode: u32,
    alloc_base: u64,
    armed: bool,
    pub stats: Stats,
    on_loss: SupervisorLoss,
    silence_ns: u64,
}

impl ControllerLoop {
    pub fn new(cfg: &Config, node: &iceoryx2::node::Node<Svc>) -> Result<Self, String> {
        let services = Services::of(node, &cfg.services)?;
        let (torque, torque_event) = services.controller_claim()?;
        // The sidecar's segments exist before a realtime run's mlockall,
        // so it populates them.
        let controller = Controller::new(cfg)?;
        let sidecar = Sidecar::start(
            &services.names,
            "controller",
            cfg.services.telemetry_buffer,
            &cfg.rt.controller,
            false,
            rrr_common::sidecar::poll(cfg.timing.mode),
        )?;
        let plant_watch = PeerWatch::start(&services.names, "plant", &cfg.rt.controller)?;
        Ok(Self {
            controller,
            plant_watch: Some(plant_watch),
            wake: cfg.timing.controller_wake,
            yield_ns: match cfg.timing.mode {
                ClockMode::Lockstep => rt::LOCKSTEP_YIELD_NS,
                ClockMode::Realtime => 0,
            },
            inbox: Some(services.controller_inbox()?),
            torque,
            torque_event,
            sidecar,
            faults: FaultPlan::new(cfg),
            services,
            expected_k: 0,
            seq: 0,
            mode: MODE_TRACKING,
            alloc_base: 0,
            armed: false,
            stats: Stats::default(),
            on_loss: cfg.safety.on_supervisor_loss,
            silence_ns: (cfg.safety.supervisor_silence * 1e9) as u64,
        })
    }

    /// Wait until a plant publishes samples and listens for τ.
    pub fn wait_for_plant(&self, timeout: f64) -> Result<(), String> {
        let what = format!("plant publishing on {}", self.services.names.encoder());
        let s = &self.services;
        rt::wait_for(&what, timeout, "timing.peer_timeout", || {
            s.encoder.dynamic_config().number_of_publishers() > 0
                && s.torque.dynamic_config().number_of_subscribers() > 0
                && s.torque_event.dynamic_config().number_of_listeners() > 0
        })?;
        // Map the plant's data segment now, not in the first receive: cold,
        // under mlockall, that cost k = 0 its deadline.
        if let Some((sub, _)) = &self.inbox {
            let _ = sub.has_samples();
        }
        Ok(())
    }

    /// Once set up for real time: connect to the plant's τ ports now, not
    /// in the first send, and let the plant start k = 0.
    pub fn announce_ready(&self) -> Result<(), String> {
        let _ = self.torque.update_connections();
        let _ = self.torque_event.update_connections();
        self.torque_event
            .notify_with_custom_event_id(transport::CONTROLLER_READY)
            .map(|_| ())
            .map_err(|e| format!("cannot tell the plant it is ready: {e:?}"))
    }

    pub fn loop_allocations(&self) -> u64 {
        alloc::count() - self.alloc_base
    }

    /// Serve samples until the plant ends the run.
    pub fn run(&mut self) -> Result<Outcome, String> {
        let waitset = transport::waitset()?;
        let (encoder, listener) = self.inbox.take().ok_or("the controller loop runs once")?;
        let waker = Waker::new(&waitset, &listener, self.wake, WATCHDOG)?;
        let watch = self
            .plant_watch
            .take()
            .ok_or("the controller loop runs once")?;
        self.alloc_base = alloc::count();
        let mut sleeps = 0;
        let outcome = transport::serve(
            &waker,
            &encoder,
            &watch,
            self.yield_ns,
            &mut sleeps,
            |m, recv_ns| self.handle(m, recv_ns),
        );
        self.stats.sleeps = sleeps;
        alloc::disarm();
        self.sidecar.finish();
        Ok(outcome)
    }

    /// The supervisor's safe stop, which the plant passes on with y(k)
    /// (so that a lockstep stop falls on the same k every run), starts the
    /// controlled stop; so does the supervisor's silence, with
    /// `safety.on_supervisor_loss = "stop"`.
    #[inline]
    fn read_supervisor(&mut self, m: &EncoderMsg, now_ns: u64) {
        let k = m.k;
        if m.flags & FLAG_SAFE_STOP != 0 {
            self.safe_stop(k);
        }
        let heard = self.sidecar.supervisor().heard_ns();
        let silent = heard != 0 && now_ns.saturating_sub(heard) > self.silence_ns;
        if silent && self.stats.supervisor_lost_k.is_none() {
            self.stats.supervisor_lost_k = Some(k);
            if self.on_loss == SupervisorLoss::Stop {
                self.safe_stop(k);
            }
        }
    }

    #[inline]
    fn safe_stop(&mut self, k: u64) {
        if self.controller.safe_stop().is_none() {
            self.controller.begin_safe_stop(k);
            self.mode = MODE_SAFE_STOP;
        }
    }

    /// y(k) in, τ(k) out. Samples the plant published but we never saw get
    /// prediction-only observer steps first.
    #[inline]
    fn handle(&mut self, m: &EncoderMsg, recv_ns: u64) {
        if m.k < self.expected_k {
            self.stats.stale += 1;
            return;
        }
        while self.expected_k < m.k {
            self.controller.coast();
            self.expected_k += 1;
            self.stats.gaps += 1;
        }
        self.read_supervisor(m, recv_ns);
        let mut out = self.controller.step(m.k, &m.y);
        if let Some(stall_ns) = self.faults.stall_ns(m.k) {
            spin_until(recv_ns + stall_ns);
        }
        if let Some(tau) = self.faults.bad_torque(m.k) {
            out.signals.tau = tau;
        }
        let compute_ns = now_ns() - recv_ns;
        if let Some(delay_ns) = self.faults.transport_delay_ns() {
            spin_until(now_ns() + delay_ns);
        }
        let send_ns = now_ns();
        transport::send(
            &self.torque,
            TorqueMsg {
                k: m.k,
                recv_ns,
                send_ns,
                sample_publish_ns: m.publish_ns,
                tau: out.signals.tau,
                compute_ns,
                mode: self.mode,
                _pad: 0,
            },
        );
        let _ = self.torque_event.notify();
        self.seq += 1;
        self.sidecar.push(ControllerTelemetry {
            seq: self.seq,
            k: m.k,
            recv_ns,
            send_ns,
            wake_latency_ns: recv_ns.saturating_sub(m.publish_ns),
            compute_ns,
            signals: out.signals,
            safe_stop_k: self.controller.safe_stop().map_or(-1, |s| s.k0 as i64),
            gaps: self.stats.gaps,
            loop_allocations: alloc::count() - self.alloc_base,
            mode: self.mode,
            flags: FLAG_MEASURED,
        });
        self.expected_k = m.k + 1;
        self.stats.answered += 1;
        self.stats.last_k = Some(m.k);
        if !self.armed {
            // Warm-up done after the first answer: count from here on.
            self.armed = true;
            alloc::arm();
            self.alloc_base = alloc::count();
        }
    }
}
