//! The plant process: owns the 1 kHz clock, publishes y(k), applies τ(k).
//!
//! The critical path is [`PlantLoop::tick`]; start-up and reporting are
//! best-effort work around it.

use std::time::Duration;

use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::service::port_factory::PortFactory as _;
use rrr_common::clock::Monotonic;
use rrr_common::config::{ClockMode, Config};
use rrr_common::faults::FaultPlan;
use rrr_common::msg::*;
use rrr_common::rt::{self, now_ns, sleep_until_ns, terminated, wait_readable_until};
use rrr_common::sidecar::{lockstep_credit, Sidecar, SidecarStats};
use rrr_common::transport::{self, PlantPorts, Services, Svc};
use rrr_common::watch::PeerWatch;
use rrr_common::{alloc, Reference};

use crate::gate::{self, CommandGate, Verdict};
use crate::{EncoderSample, Plant};

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    Finished,
    /// SIGINT/SIGTERM.
    Terminated,
    /// The controller stopped answering in lockstep and its node is gone.
    ControllerLost,
}

/// Counters of one run.
#[derive(Clone, Copy, Debug, Default)]
pub struct Stats {
    pub ticks: u64,
    pub max_lateness_ns: i64,
    /// Lockstep samples whose τ did not come within the yield budget.
    pub command_sleeps: u64,
    pub supervisor_waits: u64,
    pub dropped_samples: u64,
    pub unsupervised_ticks: u64,
    /// The command gate's: misses, late, dropped, rejected, braking.
    pub commands: gate::Counters,
}

pub struct PlantLoop {
    plant: Plant,
    faults: FaultPlan,
    gate: CommandGate<Monotonic>,
    reference: Reference,
    mode: ClockMode,
    ts_ns: u64,
    samples: u64,
    telemetry_buffer: usize,
    ports: PlantPorts,
    torque_fd: i32,
    /// Publishes the telemetry and reads the supervisor, off the loop thread.
    sidecar: Sidecar<PlantTelemetry>,
    /// Looks a silent lockstep controller up, off the loop thread.
    controller_watch: PeerWatch,
    services: Services,
    seq: u64,
    alloc_base: u64,
    stats: Stats,
    sidecar_stats: SidecarStats,
    /// The torque publisher paired with at start: the only one obeyed.
    paired: Option<iceoryx2::identifiers::UniquePublisherId>,
    /// The supervisor's safe stop went out with a y(k) (latched).
    stop_passed: bool,
    /// Where the controlled stop began: the first y(k) that carried the
    /// supervisor's stop, or the first τ(k) in the controller's stop mode
    /// (its own, on a lost supervisor). The gate's stop monitor judges it.
    stop_from: Option<u64>,
    /// y(k+1), published ahead by the pipelined lockstep.
    ahead: Option<Sent>,
}

/// A sample as the loop published it (or, by the fault plan, dropped it).
#[derive(Clone, Copy, Debug)]
struct Sent {
    y: EncoderSample,
    publish_ns: u64,
    dropped: bool,
}

impl PlantLoop {
    /// Open every port. Allocates; runs before the real-time set-up.
    pub fn new(cfg: &Config, node: &iceoryx2::node::Node<Svc>) -> Result<Self, String> {
        let services = Services::of(node, &cfg.services)?;
        let ports = services.plant_ports()?;
        Ok(Self {
            plant: Plant::new(cfg),
            faults: FaultPlan::new(cfg),
            gate: CommandGate::new(cfg, Monotonic),
            reference: Reference::from_config(&cfg.reference),
            mode: cfg.timing.mode,
            ts_ns: (cfg.timing.ts * 1e9).round() as u64,
            samples: cfg.samples(),
            telemetry_buffer: cfg.services.telemetry_buffer,
            torque_fd: transport::listener_fd(&ports.torque_event),
            ports,
            sidecar: Sidecar::start(
                &services.names,
                "plant",
                cfg.services.telemetry_buffer,
                &cfg.rt.plant,
                // Realtime: after τ(k) came, off the round trip. Lockstep:
                // the sidecar drains at each of its polls instead.
                cfg.timing.mode == ClockMode::Realtime,
                rrr_common::sidecar::poll(cfg.timing.mode),
            )?,
            controller_watch: PeerWatch::start(&services.names, "controller", &cfg.rt.plant)?,
            services,
            seq: 0,
            alloc_base: 0,
            stats: Stats::default(),
            sidecar_stats: SidecarStats::default(),
            paired: None,
            stop_passed: false,
            stop_from: None,
            ahead: None,
        })
    }

    fn controller_connected(&self) -> bool {
        self.services.torque.dynamic_config().number_of_publishers() > 0
            && self
                .services
                .encoder
                .dynamic_config()
                .number_of_subscribers()
                > 0
    }

    /// A subscriber is there, and (once running) its heartbeat is fresh: a
    /// SIGKILLed supervisor leaves its port behind until someone cleans up.
    fn supervisor_connected(&self) -> bool {
        let heard = self.sidecar.supervisor().heard_ns();
        self.supervisor_port() && (heard == 0 || now_ns().saturating_sub(heard) < 100_000_000)
    }

    /// A supervisor's subscriber is on our telemetry.
    fn supervisor_port(&self) -> bool {
        self.services
            .telemetry_plant
            .dynamic_config()
            .number_of_subscribers()
            > 0
    }

    /// Wait for the controller (required) and the supervisor (optional).
    pub fn wait_for_peers(&self, peer_timeout: f64, supervisor_wait: f64) -> Result<bool, String> {
        let what = format!("controller connected to {}", self.services.names.torque());
        rt::wait_for(&what, peer_timeout, "timing.peer_timeout", || {
            self.controller_connected()
        })?;
        let what = format!(
            "ready signal from the controller on {}",
            self.services.names.torque_event()
        );
        let mut ready = false;
        rt::wait_for(&what, peer_timeout, "timing.peer_timeout", || {
            let _ = self
                .ports
                .torque_event
                .try_wait(|a| ready |= a.id == transport::CONTROLLER_READY);
            ready
        })?;
        // Connect to the controller's ports before k = 0, not in the first
        // send and receive.
        let _ = self.ports.torque.has_samples();
        let _ = self.ports.encoder.update_connections();
        let _ = self.ports.encoder_event.update_connections();
        // A heartbeat, not only a subscriber: over a bridge the subscriber
        // is there before the link is, and k = 0 must not be sent into it.
        let heard = || self.supervisor_connected() && self.sidecar.supervisor().heard_ns() != 0;
        match rt::wait_until(supervisor_wait, heard) {
            Err(rt::Unready::Terminated) => {
                Err("terminated while waiting for the supervisor".into())
            }
            _ => Ok(self.supervisor_connected()),
        }
    }

    /// Run the experiment from k = 0 to the end, or until stopped.
    pub fn run(&mut self) -> Outcome {
        let t0 = (now_ns() / self.ts_ns + 20) * self.ts_ns;
        self.paired = transport::sole_publisher(&self.services.torque);
        self.alloc_base = alloc::count();
        let mut outcome = Outcome::Finished;
        for k in 0..self.samples {
            if let Err(o) = self.tick(k, t0 + k * self.ts_ns) {
                outcome = o;
                break;
            }
            if k == 0 {
                // Warm-up done: from here on every allocation is counted.
                alloc::arm();
                self.alloc_base = alloc::count();
            }
        }
        alloc::disarm();
        outcome
    }

    /// The telemetry fields every plant message carries: sequence number,
    /// k, flags and the running counters.
    #[inline]
    fn telemetry_counters(&self, k: u64, flags: u32) -> PlantTelemetry {
        let c = self.gate.counters();
        PlantTelemetry {
            seq: self.seq,
            k,
            deadline_misses: c.deadline_misses,
            late_commands: c.late_commands,
            dropped_samples: self.stats.dropped_samples,
            dropped_commands: c.dropped_commands,
            rejected_commands: c.rejected_commands,
            brake_k: c.brake_k.map_or(-1, |b| b as i64),
            loop_allocations: self.loop_allocations(),
            flags,
            ..Default::default()
        }
    }

    /// The k at which the controlled stop the gate judges began.
    pub fn stop_began(&self) -> Option<u64> {
        self.gate.stop_began()
    }

    pub fn loop_allocations(&self) -> u64 {
        alloc::count() - self.alloc_base
    }

    pub fn stats(&self) -> Stats {
        Stats {
            commands: *self.gate.counters(),
            ..self.stats
        }
    }

    /// Tick k: publish y(k), wait for τ(k) until the command deadline,
    /// integrate [k, k+1], report. Pipelined in lockstep: y(k+1) goes out
    /// before [k, k+1] is integrated ([`Self::publish_ahead`]).
    #[inline]
    fn tick(&mut self, k: u64, ideal_ns: u64) -> Result<(), Outcome> {
        let lateness = if self.mode == ClockMode::Realtime {
            if !sleep_until_ns(ideal_ns) {
                return Err(Outcome::Terminated);
            }
            now_ns() as i64 - ideal_ns as i64
        } else {
            0
        };
        if terminated() {
            return Err(Outcome::Terminated);
        }
        let sent = match self.ahead.take() {
            Some(a) if a.y.k == k => a,
            _ => {
                if let Some(p) = self.faults.delay_change(k) {
                    self.plant.set_delay(p);
                }
                let y = self.plant.output();
                self.publish(y, ideal_ns)
            }
        };
        let (y, publish_ns, drop_sample) = (sent.y, sent.publish_ns, sent.dropped);
        let mut flags = 0;
        let (cmd, deadline_ns) = if drop_sample {
            // Not published: the controller never sees y(k), so no τ(k) comes.
            self.stats.dropped_samples += 1;
            flags |= FLAG_SAMPLE_DROPPED;
            (None, None)
        } else {
            let deadline_ns = (self.mode == ClockMode::Realtime)
                .then(|| self.gate.deadline_ns(ideal_ns, publish_ns));
            (self.await_command(k, deadline_ns)?, deadline_ns)
        };
        let (q, qd) = (self.plant.q(), self.plant.qd());
        if cmd.is_some_and(|(m, _)| m.mode == MODE_SAFE_STOP) {
            self.stop_from.get_or_insert(k);
        }
        let gated = self.gate.step(&gate::Input {
            k,
            command: cmd.map(|(_, a)| a),
            deadline_ns,
            sample_dropped: drop_sample,
            drop_command: self.faults.drop_command(k),
            q,
            qd,
            stop_from: self.stop_from,
        });
        flags |= gated.flags;
        let tau = gated.tau;
        let supervised = self.supervisor_connected();
        if self.mode == ClockMode::Lockstep {
            if supervised {
                self.await_supervisor_credit(k)?;
            }
            if k + 1 < self.samples {
                self.ahead = self.publish_ahead(k + 1, ideal_ns + self.ts_ns);
            }
        }
        let applied = self.plant.step(&tau);
        if applied.saturated.iter().any(|s| *s) {
            flags |= FLAG_SATURATED;
        }
        if !supervised {
            flags |= FLAG_NO_SUPERVISOR;
            self.stats.unsupervised_ticks += 1;
        }
        let r = self.reference.at_sample(k as i64, self.plant.ts());
        // A late command is reported as none.
        let (c, cmd_recv_ns) = match cmd {
            Some((m, a)) if gated.verdict != Verdict::Late => (m, a.at_ns),
            _ => (TorqueMsg::default(), 0),
        };
        self.seq += 1;
        self.sidecar.push(PlantTelemetry {
            tick_ns: ideal_ns,
            tick_lateness_ns: lateness,
            publish_ns,
            cmd_recv_ns,
            ctrl_recv_ns: c.recv_ns,
            ctrl_send_ns: c.send_ns,
            ctrl_compute_ns: c.compute_ns,
            y: y.y,
            q_r: [r.q[0], r.q[1], r.q[2]],
            q,
            qd,
            tau_cmd: tau,
            tau_applied: applied.tau,
            saturated: applied.saturated.map(|s| s as u8),
            _pad0: [0; 5],
            ..self.telemetry_counters(k, flags)
        });
        self.stats.ticks = k + 1;
        self.stats.max_lateness_ns = self.stats.max_lateness_ns.max(lateness);
        Ok(())
    }

    /// Publish y(k) (`y.k`) with its tick and the stop flag, unless the
    /// fault plan drops it.
    #[inline]
    fn publish(&mut self, y: EncoderSample, ideal_ns: u64) -> Sent {
        let dropped = self.faults.drop_sample(y.k);
        let publish_ns = now_ns();
        if !dropped {
            let stop = self.pass_on_stop(y.k);
            transport::send(
                &self.ports.encoder,
                EncoderMsg {
                    k: y.k,
                    tick_ns: ideal_ns,
                    publish_ns,
                    y: y.y,
                    counts: y.counts,
                    resolution: y.resolution,
                    flags: stop,
                    _pad: 0,
                },
            );
            let _ = self.ports.encoder_event.notify();
        }
        Sent {
            y,
            publish_ns,
            dropped,
        }
    }

    /// The pipelined lockstep (issue 31): y(k+1) = quantize(q(k+1−p))
    /// (eq. 10) does not depend on τ(k) when p ≥ 1, so it goes out as soon
    /// as τ(k) is taken, and a controller on a core of its own computes
    /// τ(k+1) while the plant integrates [k, k+1]. The delay fault of k+1
    /// applies first, as at tick k+1. None for p = 0: tick k+1 publishes in
    /// order.
    #[inline]
    fn publish_ahead(&mut self, k: u64, ideal_ns: u64) -> Option<Sent> {
        if let Some(p) = self.faults.delay_change(k) {
            self.plant.set_delay(p);
        }
        let y = self.plant.output_ahead()?;
        Some(self.publish(y, ideal_ns))
    }

    /// Drain the torque subscriber: τ(k), stamped on arrival, once it is
    /// there. Answers to earlier samples are late: discarded and counted.
    #[inline]
    fn take_command(&mut self, k: u64) -> Option<(TorqueMsg, gate::Arrival)> {
        let mut found = None;
        while let Some((m, origin)) = transport::take_with_origin(&self.ports.torque) {
            if self.paired.is_some_and(|p| p != origin) {
                self.gate.foreign();
            } else if m.k == k {
                found = Some((m, self.gate.arrive(m.tau)));
            } else if m.k < k {
                self.gate.stale();
            }
        }
        found
    }

    /// Wait for τ(k) until `deadline_ns` (realtime), or for as long as it
    /// takes (lockstep: None, yielding the core to the controller first).
    /// Whether it came in time the gate judges.
    #[inline]
    fn await_command(
        &mut self,
        k: u64,
        deadline_ns: Option<u64>,
    ) -> Result<Option<(TorqueMsg, gate::Arrival)>, Outcome> {
        if deadline_ns.is_none() {
            let torque = &self.ports.torque;
            let ready = || torque.has_samples().unwrap_or(false);
            // As the controller's serve: the event stays pending, and the
            // controller's notifies cost no syscall while it does.
            if rt::yield_until(now_ns() + rt::LOCKSTEP_YIELD_NS, ready) {
                if let Some(found) = self.take_command(k) {
                    return Ok(Some(found));
                }
            }
            self.stats.command_sleeps += 1;
        }
        loop {
            let _ = self.ports.torque_event.try_wait(|_| {});
            if let Some(found) = self.take_command(k) {
                return Ok(Some(found));
            }
            if let Some(deadline) = deadline_ns {
                if now_ns() >= deadline || !wait_readable_until(self.torque_fd, deadline) {
                    // One last look: the answer may have landed with the deadline.
                    let _ = self.ports.torque_event.try_wait(|_| {});
                    return Ok(self.take_command(k));
                }
            } else if !wait_readable_until(self.torque_fd, now_ns() + 100_000_000) {
                // Lockstep has no deadline, but a dead controller must not hang us.
                if terminated() {
                    return Err(Outcome::Terminated);
                }
                if self.controller_watch.silent_peer_gone() {
                    return Err(Outcome::ControllerLost);
                }
            }
        }
    }

    #[inline]
    fn credit(&self) -> u64 {
        lockstep_credit(self.telemetry_buffer)
    }

    /// [`FLAG_SAFE_STOP`] once the supervisor commanded a safe stop. In
    /// realtime at once. In lockstep at exactly `stop_k + credit + 1`: y(k)
    /// never goes out before an acknowledgement of k − 1 − credit (the
    /// credit wait of tick k − 1 comes first), and an ack of `stop_k`
    /// carries the stop, so every run stops at the same k whatever the
    /// processes' timing.
    #[inline]
    fn pass_on_stop(&mut self, k: u64) -> u32 {
        if !self.stop_passed {
            if let Some(s) = self.sidecar.supervisor().safe_stop_k() {
                self.stop_passed =
                    self.mode == ClockMode::Realtime || k > s.saturating_add(self.credit());
                if self.stop_passed {
                    self.stop_from.get_or_insert(k);
                }
            }
        }
        if self.stop_passed {
            FLAG_SAFE_STOP
        } else {
            0
        }
    }

    /// Lockstep backpressure, once τ(k) is taken and before y(k+1) goes
    /// out: never run more than [`Self::credit`] samples ahead of what the
    /// supervisor judged in both streams. A supervisor silent for 0.5 s no
    /// longer holds the loop back.
    fn await_supervisor_credit(&mut self, k: u64) -> Result<(), Outcome> {
        let limit = self.credit();
        let mut waited = false;
        let since = now_ns();
        while (k as i64 - self.sidecar.supervisor().ack_k()) as u64 > limit {
            // Silence alone ends the wait, after 0.5 s, not the realtime
            // rule's 100 ms: a supervisor starved that long on a busy host
            // let the plant run ahead and lose telemetry (398 samples in a
            // loaded full suite). A port gone ends it at once.
            let heard = self.sidecar.supervisor().heard_ns().max(since);
            if now_ns() - heard > 500_000_000 || !self.supervisor_port() {
                break;
            }
            if terminated() {
                return Err(Outcome::Terminated);
            }
            waited = true;
            self.sidecar.poke();
            sleep_until_ns(now_ns() + 100_000);
        }
        self.stats.supervisor_waits += waited as u64;
        Ok(())
    }

    /// Tell the controller and the supervisor that the run is over, then
    /// give the supervisor up to `linger` to take the last telemetry.
    pub fn finish(&mut self, outcome: Outcome, linger: Duration) {
        let flags = FLAG_END_OF_RUN
            | if outcome == Outcome::Finished {
                0
            } else {
                FLAG_ABORTED
            };
        let k = self.stats.ticks;
        transport::send(
            &self.ports.encoder,
            EncoderMsg {
                k,
                publish_ns: now_ns(),
                flags,
                ..Default::default()
            },
        );
        let _ = self.ports.encoder_event.notify();
        self.seq += 1;
        let end = self.telemetry_counters(k, flags);
        self.sidecar.push(end);
        let start = now_ns();
        let mut waited_ms = 0;
        while self.supervisor_connected()
            && self.sidecar.supervisor().ack_plant_k() < k as i64
            && now_ns() - start < linger.as_nanos() as u64
        {
            self.sidecar.poke();
            std::thread::sleep(Duration::from_millis(1));
            waited_ms += 1;
            // A lossy link may drop the marker: again, under the same seq.
            if waited_ms % 100 == 0 {
                self.sidecar.push(end);
            }
        }
        self.sidecar_stats = self.sidecar.finish();
    }

    /// The sidecar's account, once the run is finished.
    pub fn sidecar_stats(&self) -> SidecarStats {
        self.sidecar_stats
    }

    /// Supervisor messages the robot's bridge dropped before they reached
    /// this host's supervisor service, as its last message said.
    pub fn link_rejected(&self) -> u64 {
        self.sidecar.supervisor().link_rejected()
    }

    pub fn samples(&self) -> u64 {
        self.samples
    }
}

/// Set up real time for the plant as its config and clock mode ask.
pub fn setup_realtime(cfg: &Config) -> rt::RtStatus {
    rt::setup_loop("rrr-plant-sim", &cfg.rt.plant, cfg.timing.mode)
}
