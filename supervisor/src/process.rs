//! The supervisor process: at 1 kHz it drains both telemetry streams into
//! the [`Monitor`], sends the heartbeat (acknowledged k, safe-stop
//! command), and judges the peers' liveness. The loop is
//! [`SupervisorLoop::run`]; waiting for the plant and the report are
//! best-effort work around it.

use iceoryx2::node::Node;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::service::port_factory::PortFactory as _;
use rrr_common::msg::*;
use rrr_common::rt::{self, now_ns, sleep_until_ns, terminated};
use rrr_common::run_report::{
    ControllerDetected, LinkGap, LinkReport, PeerState, ProcessReport, Report, SupervisorUsage,
};
use rrr_common::transport::{self, Liveness, Names, Pub, Services, Sub, Svc};
use rrr_common::Config;

use crate::live::{LiveState, LiveView, RunState};
use crate::recorder::Recorder;
use crate::{Latency, Monitor};

pub const PROGRAM: &str = "rrr-supervisor";

/// The longest we oversleep before we stop catching up, in periods.
const CATCH_UP_PERIODS: u64 = 100;
/// A plant silent this long is looked up in iceoryx2's node list.
const SILENCE_NS: u64 = 20_000_000;
/// After end-of-run, wait this long for the controller's last telemetry.
const DRAIN_NS: u64 = 200_000_000;
/// Rounds (a plant and a controller message each) between two heartbeats
/// inside one drain (see `drain`).
const DRAIN_BEAT: u32 = 256;
/// Rounds between two batches to the recorder inside one drain: batches
/// of at most 64 records keep one allocation size, where growing ones
/// fragmented the heap (the supervisor's memory crept over long runs).
const HAND_OVER_ROUNDS: u32 = 32;

/// How the watch ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum End {
    /// The plant announced the end of the run.
    Finished,
    /// The plant announced it stopped early.
    PlantAborted,
    /// The plant went silent and its node is gone.
    PlantDead,
    /// SIGINT/SIGTERM to the supervisor.
    Terminated,
}

pub struct SupervisorLoop {
    names: Names,
    services: Services,
    plant_sub: Sub<PlantTelemetry>,
    ctrl_sub: Sub<ControllerTelemetry>,
    heartbeat: Pub<SupervisorMsg>,
    peer_timeout: f64,
    /// The loop wakes on absolute deadlines this far apart.
    period_ns: u64,
    controller_silence_ns: u64,
    pub mon: Monitor,
    recorder: Option<Recorder>,
    pub state: LiveState,
    view: LiveView,
    seq: u64,
    csv_every: u64,
    last_plant_ns: u64,
    last_ctrl_ns: u64,
    heartbeat_event: Notifier<Svc>,
    /// Over a bridge (`--remote`): the loop's nodes are not visible here.
    remote: Option<Remote>,
    /// y(k) published → received here.
    telemetry_age: Latency,
    /// A heartbeat sent → echoed in the plant's telemetry → received here,
    /// less its wait at the plant; and the last echo counted.
    heartbeat_rtt: Latency,
    last_echo_ns: u64,
    /// Supervisor messages the robot's bridge dropped, as the plant last said.
    link_rejected: u64,
}

/// A remote supervisor's view of the link: liveness from telemetry
/// silence only, with a network's threshold.
struct Remote {
    silence_ns: u64,
    gaps: Vec<LinkGap>,
    /// A silence longer than `silence_ns`, not yet over.
    open_gap: Option<usize>,
}

impl SupervisorLoop {
    /// Open the telemetry subscribers and the heartbeat publisher.
    pub fn new(cfg: &Config, node: &Node<Svc>) -> Result<Self, String> {
        let buffer = cfg.services.telemetry_buffer;
        let services = Services::of(node, &cfg.services)?;
        let names = services.names.clone();
        // The claim first: a refused supervisor leaves no subscriber behind.
        let heartbeat = transport::publisher(&services.supervisor, &names.supervisor())?;
        // The controller's stream first: the plant starts once it sees the
        // plant-telemetry subscriber, and a lockstep k = 0 follows at once.
        let ctrl_sub = transport::subscriber(
            &services.telemetry_controller,
            &names.telemetry_controller(),
            buffer,
        )?;
        let plant_sub =
            transport::subscriber(&services.telemetry_plant, &names.telemetry_plant(), buffer)?;
        let heartbeat_event =
            transport::notifier(&services.supervisor_event, &names.supervisor_event())?;
        Ok(Self {
            names,
            services,
            plant_sub,
            ctrl_sub,
            heartbeat,
            peer_timeout: cfg.timing.peer_timeout,
            // As the peers' sidecars poll: the ack's round trip is three of them.
            period_ns: rrr_common::sidecar::poll(cfg.timing.mode).as_nanos() as u64,
            controller_silence_ns: (cfg.safety.controller_silence * 1e9) as u64,
            mon: Monitor::new(cfg),
            recorder: None,
            state: LiveState::default(),
            view: LiveView::new(false, cfg.timing.ts),
            seq: 0,
            csv_every: cfg.recording.csv_every,
            last_plant_ns: 0,
            last_ctrl_ns: 0,
            heartbeat_event,
            remote: None,
            telemetry_age: Latency::default(),
            heartbeat_rtt: Latency::default(),
            last_echo_ns: 0,
            link_rejected: 0,
        })
    }

    /// Watch over a bridge: liveness from telemetry silence only
    /// (`safety.remote_silence`), never from iceoryx2's node list.
    pub fn set_remote(&mut self, cfg: &Config) {
        self.remote = Some(Remote {
            silence_ns: (cfg.safety.remote_silence * 1e9) as u64,
            gaps: Vec::new(),
            open_gap: None,
        });
    }

    /// Stream the recordings into `dir` from now on (writer thread), and
    /// serve live viewers on `foxglove` if given.
    pub fn record_to(
        &mut self,
        dir: &std::path::Path,
        cfg: &Config,
        foxglove: Option<std::net::SocketAddr>,
    ) -> Result<(), String> {
        self.recorder = Some(Recorder::start(dir, cfg, &self.mon.config_toml, foxglove)?);
        Ok(())
    }

    /// Show the live view (`--live`) from now on.
    pub fn open_live_view(&mut self, enabled: bool) {
        self.view = LiveView::new(enabled, self.mon.ts);
    }

    /// Wait until a plant publishes telemetry, at most `timing.peer_timeout`.
    /// Ok(false): terminated while waiting.
    pub fn wait_for_plant(&mut self) -> Result<bool, String> {
        let remote = self.remote.is_some();
        let waited = rt::wait_until(self.peer_timeout, || {
            // The plant waits for a heartbeat before its k = 0.
            self.send_heartbeat(now_ns());
            self.view.update(&self.mon, &self.state, now_ns(), false);
            if remote {
                // The bridge's publisher is there before any plant is.
                self.plant_sub.has_samples().unwrap_or(false)
            } else {
                self.services
                    .telemetry_plant
                    .dynamic_config()
                    .number_of_publishers()
                    > 0
            }
        });
        match waited {
            Ok(()) => {
                self.state.plant = PeerState::Alive;
                Ok(true)
            }
            Err(rt::Unready::Terminated) => Ok(false),
            Err(rt::Unready::TimedOut) => {
                self.view.finish();
                Err(format!(
                    "no plant publishes on {} within {} s (timing.peer_timeout)",
                    self.names.telemetry_plant(),
                    self.peer_timeout
                ))
            }
        }
    }

    /// Watch until the plant ends the run, dies, or we are terminated.
    pub fn run(&mut self) -> End {
        let start = now_ns();
        (self.last_plant_ns, self.last_ctrl_ns) = (start, start);
        let mut end_seen_ns = None;
        let mut next = start;
        loop {
            next += self.period_ns;
            if !sleep_until_ns(next) || terminated() {
                return End::Terminated;
            }
            let now = now_ns();
            if now > next + CATCH_UP_PERIODS * self.period_ns {
                next = now; // we were stopped: do not try to catch up
            }
            self.drain(now);
            if rt::take_operator_stop() {
                let k = self.mon.last_plant_k.unwrap_or(0);
                eprintln!("{PROGRAM}: operator stop (SIGUSR1) at k = {k}");
                self.mon.trigger(k, "operator stop (SIGUSR1)", None);
            }
            self.send_heartbeat(now);
            self.state.run = if self.mon.faults.safe_stop.is_some() {
                RunState::SafeStopped
            } else {
                RunState::Running
            };
            self.view.update(&self.mon, &self.state, now, false);
            if self.writer_behind() {
                // The backlog waits for the writer, not for the peers: their
                // silence is ours (a node list read each period cost 6 %).
                end_seen_ns = None;
                (self.last_plant_ns, self.last_ctrl_ns) = (now, now);
            }
            if let Some(e) = &self.mon.end {
                let t = *end_seen_ns.get_or_insert(now);
                let caught_up =
                    e.k == 0 || self.mon.last_controller_k.is_some_and(|k| k + 1 >= e.k);
                if caught_up || now - t > DRAIN_NS {
                    return if e.flags & FLAG_ABORTED != 0 {
                        End::PlantAborted
                    } else {
                        End::Finished
                    };
                }
                continue;
            }
            if let Some(end) = self.judge_plant(now) {
                return end;
            }
            self.judge_controller(now);
        }
    }

    /// Locally a silent plant whose node is gone is dead. Remotely a
    /// silence is a gap (the link or the plant, nobody here can tell);
    /// one longer than `timing.peer_timeout` ends the watch.
    fn judge_plant(&mut self, now: u64) -> Option<End> {
        let silent_ns = now.saturating_sub(self.last_plant_ns);
        let Some(remote) = self.remote.as_mut() else {
            return (silent_ns > SILENCE_NS
                && transport::liveness(&self.names, "plant") != Liveness::Alive)
                .then_some(End::PlantDead);
        };
        match remote.open_gap {
            None if silent_ns > remote.silence_ns => {
                let last_k = self.mon.last_plant_k;
                eprintln!(
                    "{PROGRAM}: no telemetry for {:.0} ms after k = {last_k:?}: link or plant lost (remote)",
                    silent_ns as f64 / 1e6
                );
                remote.gaps.push(LinkGap {
                    last_k,
                    resumed_k: None,
                    silence_s: silent_ns as f64 / 1e9,
                });
                remote.open_gap = Some(remote.gaps.len() - 1);
                self.state.plant = PeerState::Hung;
            }
            Some(i) => {
                remote.gaps[i].silence_s = silent_ns as f64 / 1e9;
                if silent_ns as f64 > self.peer_timeout * 1e9 {
                    return Some(End::PlantDead);
                }
            }
            None => {}
        }
        None
    }

    /// Telemetry came again after a gap.
    fn resume(&mut self, now: u64) {
        if let Some(remote) = self.remote.as_mut() {
            if let Some(i) = remote.open_gap.take() {
                let g = &mut remote.gaps[i];
                g.resumed_k = self.mon.last_plant_k;
                eprintln!(
                    "{PROGRAM}: telemetry resumed at k = {:?} after {:.0} ms",
                    g.resumed_k,
                    g.silence_s * 1e3
                );
                self.state.plant = PeerState::Alive;
                // Both streams come back through the link, the controller's
                // a moment after the plant's: its silence counts from now.
                self.last_ctrl_ns = now;
            }
        }
    }

    /// Take whatever is still queued, settle both exits, draw the last
    /// view and build the report.
    pub fn finish(&mut self, end: End) -> Report {
        self.drain(now_ns());
        while self.writer_behind() {
            sleep_until_ns(now_ns() + self.period_ns);
            self.drain(now_ns());
        }
        self.mon.settle(true);
        self.view.observe(&self.mon);
        let written = self
            .recorder
            .take()
            .map(|r| r.finish(&mut self.mon.out))
            .unwrap_or_default();
        self.state = settle(
            end,
            self.state.controller,
            self.mon.faults.safe_stop.is_some(),
        );
        self.view.update(&self.mon, &self.state, now_ns(), true);
        self.view.finish();
        let mut report = self.mon.report(
            ProcessReport {
                exit: self.state.plant,
                last_k: self.mon.last_plant_k,
                loop_allocations: self.mon.plant_allocations,
            },
            ProcessReport {
                exit: self.state.controller,
                last_k: self.mon.last_controller_k,
                loop_allocations: self.mon.controller_allocations,
            },
        );
        let r = &mut report.recording;
        (r.last_k, r.rows_written, r.rows_unwritten, r.errors) = (
            written.last_k,
            written.rows_written,
            written.rows_unwritten,
            written.errors,
        );
        r.csv_every = self.csv_every;
        report.viewer = written.viewer;
        let (cpu_s, peak_rss_kib) = rt::self_usage();
        report.processes.supervisor = SupervisorUsage {
            cpu_s,
            cpu_per_sample_ns: cpu_s * 1e9 / self.mon.recorded().max(1) as f64,
            peak_rss_kib,
        };
        let gaps = self
            .remote
            .as_ref()
            .map(|r| r.gaps.clone())
            .unwrap_or_default();
        report.link = LinkReport {
            remote: self.remote.is_some(),
            telemetry_age_ns: self.telemetry_age.percentiles(),
            heartbeat_rtt_ns: self.heartbeat_rtt.percentiles(),
            rejected_supervisor_msgs: self.link_rejected,
            lost_telemetry: report.faults.lost_telemetry,
            supervised_throughout: report.recording.supervised_from_start && gaps.is_empty(),
            gaps,
        };
        report
    }

    /// Both streams in turn, so that a backlog of one does not outrun the
    /// other and samples join (see [`Monitor::settle`]) without waiting.
    fn drain(&mut self, now: u64) {
        let heard_before = self.last_plant_ns;
        let mut taken = 0u32;
        loop {
            // Inside a long backlog, a heartbeat every DRAIN_BEAT rounds: a
            // lockstep plant that hears nothing for 100 ms counts us lost
            // and stops waiting for our credit, and the overflow that
            // follows loses telemetry (the 60 s identification run lost
            // 14358 messages that way).
            taken += 1;
            if taken.is_multiple_of(HAND_OVER_ROUNDS) {
                self.hand_over();
            }
            if taken.is_multiple_of(DRAIN_BEAT) {
                self.send_heartbeat(now_ns());
            }
            if self.writer_behind() {
                break;
            }
            let mut any = false;
            if let Ok(Some(s)) = self.plant_sub.receive() {
                let m = s.payload();
                if m.publish_ns != 0 {
                    self.telemetry_age
                        .record(now_ns() as i64 - m.publish_ns as i64);
                }
                if m.heartbeat_echo_ns != 0 && m.heartbeat_echo_ns != self.last_echo_ns {
                    self.last_echo_ns = m.heartbeat_echo_ns;
                    let rtt = now_ns() as i64 - m.heartbeat_echo_ns as i64;
                    self.heartbeat_rtt.record(rtt - m.heartbeat_held_ns as i64);
                }
                self.link_rejected = self.link_rejected.max(m.link_rejected);
                if self.mon.last_plant_k.is_none() && self.mon.last_controller_k.is_none() {
                    // Before k = 0 a controller has nothing to say: its
                    // silence counts from the loop's first sample, not from
                    // our start (CI: a cold first cycle on a loaded machine
                    // was once judged "hung" 48 ms after we started).
                    self.last_ctrl_ns = now;
                }
                self.mon.ingest_plant(m);
                self.last_plant_ns = now;
                any = true;
            }
            if let Ok(Some(s)) = self.ctrl_sub.receive() {
                self.mon.ingest_controller(s.payload());
                self.last_ctrl_ns = now;
                any = true;
            }
            if !any {
                break;
            }
        }
        if self.last_plant_ns != heard_before {
            self.resume(now);
        }
        self.view.observe(&self.mon);
        self.hand_over();
    }

    /// In lockstep a writer that fell behind holds the drain back, and with
    /// it our credit to the plant: the run slows down and loses nothing,
    /// and the queue stays bounded. A realtime run never waits for it.
    fn writer_behind(&self) -> bool {
        self.recorder.as_ref().is_some_and(Recorder::holds_back)
    }

    /// The monitor's new records, to the recorder.
    fn hand_over(&mut self) {
        match self.recorder.as_mut() {
            Some(r) => r.take(&mut self.mon.out),
            None => self.mon.out.clear(),
        }
    }

    /// The acknowledgements keep a lockstep plant within the telemetry
    /// buffer; the command carries a latched safe stop.
    fn send_heartbeat(&mut self, now: u64) {
        self.seq += 1;
        let mon = &self.mon;
        let ack_plant_k = match &mon.end {
            Some(e) => e.k as i64,
            None => mon.last_plant_k.map_or(-1, |k| k as i64),
        };
        transport::send(
            &self.heartbeat,
            SupervisorMsg {
                seq: self.seq,
                heartbeat_ns: now,
                ack_plant_k,
                ack_controller_k: mon.last_controller_k.map_or(-1, |k| k as i64),
                stop_k: mon.faults.safe_stop.as_ref().map_or(-1, |s| s.k as i64),
                command: if mon.faults.safe_stop.is_some() {
                    COMMAND_SAFE_STOP
                } else {
                    COMMAND_RUN
                },
                joint: mon
                    .faults
                    .safe_stop
                    .as_ref()
                    .and_then(|s| s.joint)
                    .map_or(u32::MAX, |j| j as u32),
                link_rejected: 0,
                relay_ns: 0,
            },
        );
        let _ = self.heartbeat_event.notify();
    }

    /// Dead or hung: the plant's ticks go on without fresh torques, and the
    /// controller's telemetry is silent; iceoryx2's node list tells the two
    /// apart. Silent telemetry alone (a starved sidecar, a lossy link) is no
    /// fault of the loop: in lockstep it once stopped a healthy run.
    fn judge_controller(&mut self, now: u64) {
        let plant_running = now.saturating_sub(self.last_plant_ns) < SILENCE_NS / 2;
        let silent_ns = now.saturating_sub(self.last_ctrl_ns);
        if plant_running
            && silent_ns > self.controller_silence_ns
            && self.mon.torques_missing()
            && self.mon.last_plant_k.is_some()
        {
            // Remotely the node list is not ours to read: silent is all we know.
            let state = match self.remote {
                Some(_) => PeerState::Hung,
                None => match transport::liveness(&self.names, "controller") {
                    Liveness::Alive => PeerState::Hung,
                    Liveness::Dead | Liveness::Absent => PeerState::Dead,
                },
            };
            if self.state.controller != state {
                let k = self.mon.last_plant_k.unwrap_or(0);
                let silence_ms = silent_ns as f64 / 1e6;
                eprintln!(
                    "{PROGRAM}: controller {state} at k = {k}: no telemetry for {silence_ms:.1} ms"
                );
                self.mon.faults.controller_detected = Some(ControllerDetected {
                    k,
                    state,
                    silence_ms,
                });
                self.mon.trigger(
                    k,
                    format!("controller {state}: no telemetry for {silence_ms:.1} ms"),
                    None,
                );
            }
            self.state.controller = state;
        } else if self.mon.last_controller_k.is_some() && silent_ns < self.controller_silence_ns {
            self.state.controller = PeerState::Alive;
        }
    }
}

/// The run's and both processes' final states, from how the watch ended
/// and the controller's last judged state.
fn settle(end: End, controller: PeerState, safe_stopped: bool) -> LiveState {
    let plant = match end {
        End::Finished => PeerState::EndOfRun,
        End::PlantAborted => PeerState::Aborted,
        End::PlantDead => PeerState::Dead,
        End::Terminated => PeerState::Unknown,
    };
    let controller = match (end, controller) {
        (End::Finished | End::PlantAborted, PeerState::Alive | PeerState::Waiting) => {
            PeerState::Finished
        }
        (_, PeerState::Waiting) => PeerState::Unknown,
        (_, s) => s,
    };
    let run = match (end, safe_stopped) {
        (_, true) => RunState::SafeStopped,
        (End::Finished, _) => RunState::Finished,
        (End::PlantDead, _) => RunState::PlantDead,
        _ => RunState::Stopped,
    };
    LiveState {
        run,
        plant,
        controller,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (end, controller before, safe stopped) → (run, plant, controller);
    /// a plant of `None` is left unchecked.
    type Case = (End, PeerState, bool, RunState, Option<PeerState>, PeerState);

    fn assert_settles(cases: &[Case]) {
        for &(end, before, stopped, run, plant, controller) in cases {
            let s = settle(end, before, stopped);
            let got = (s.run, plant.map(|_| s.plant), s.controller);
            assert_eq!(
                got,
                (run, plant, controller),
                "{end:?} {before:?} {stopped}"
            );
        }
    }

    #[test]
    fn a_controller_alive_at_the_end_of_the_run_finished_and_a_silent_one_stays_so() {
        use PeerState::*;
        assert_settles(&[
            (
                End::Finished,
                Alive,
                false,
                RunState::Finished,
                Some(EndOfRun),
                Finished,
            ),
            (End::Finished, Dead, true, RunState::SafeStopped, None, Dead),
            (
                End::PlantAborted,
                Hung,
                false,
                RunState::Stopped,
                Some(Aborted),
                Hung,
            ),
        ]);
    }

    #[test]
    fn a_watch_cut_short_does_not_claim_the_run_finished() {
        use PeerState::*;
        assert_settles(&[
            (
                End::Terminated,
                Waiting,
                false,
                RunState::Stopped,
                Some(Unknown),
                Unknown,
            ),
            (
                End::PlantDead,
                Alive,
                false,
                RunState::PlantDead,
                Some(Dead),
                Alive,
            ),
        ]);
    }
}
