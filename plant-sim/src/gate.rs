//! The plant's command gate: which torque the plant integrates over
//! [k, k+1], whatever the controller sent or failed to send.
//!
//! τ(k) is integrated only if it arrived by the deadline, was not lost to
//! fault injection, and is finite and within 10× the torque limits. Else
//! τ(k−1) is held and, unless y(k) was never published, a deadline miss is
//! flagged. After `safety.watchdog_misses` consecutive samples without a
//! usable τ the plant brakes, τ = −b·q̇ saturated, latched to the end of
//! the run. It brakes the same way when its stop monitor ([`crate::stop`])
//! finds that a controlled stop does not stop (category 0), or, in
//! category 1, once the stop has reached rest.
//!
//! Deadlines are inclusive: a command taken exactly at the deadline is in
//! time, one nanosecond later it is late. Arrival times come from the
//! injected [`Clock`], so the same rules run on CLOCK_MONOTONIC in the
//! plant process and on simulated time in the in-process loop.

use rrr_common::clock::Clock;
use rrr_common::msg::{
    FLAG_BRAKING, FLAG_COMMAND_DROPPED, FLAG_COMMAND_REJECTED, FLAG_DEADLINE_MISS,
};
use rrr_common::run_report::StopReached;
use rrr_common::Config;

use crate::stop::StopMonitor;

/// τ(k) as the plant took it from the transport.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Arrival {
    pub tau: [f64; 3],
    /// When the plant took it, by the gate's clock \[ns\].
    pub at_ns: u64,
}

/// What the gate knows of sample k.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Input {
    pub k: u64,
    /// τ(k), if it came at all.
    pub command: Option<Arrival>,
    /// None in lockstep, which waits for τ(k) however long it takes.
    pub deadline_ns: Option<u64>,
    /// y(k) was never published (fault injection): no τ(k) can come, and
    /// its absence is no deadline miss.
    pub sample_dropped: bool,
    /// Fault injection loses τ(k) on arrival.
    pub drop_command: bool,
    /// True q(k) and q̇(k): the stop monitor's, and q̇ for the braking torque.
    pub q: [f64; 3],
    pub qd: [f64; 3],
    /// The k at which the controller's controlled stop began, once it did.
    pub stop_from: Option<u64>,
}

/// What became of τ(k).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    Accepted,
    /// Nothing arrived (by the deadline, or at all).
    Missing,
    /// Arrived after the deadline: discarded.
    Late,
    /// Lost to fault injection.
    Dropped,
    /// NaN, ±∞ or beyond 10× the limits: never integrated.
    Rejected,
}

/// The gate's decision for [k, k+1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gated {
    /// The torque to integrate, before saturation: τ(k), τ(k−1) held, or
    /// the braking torque.
    pub tau: [f64; 3],
    pub verdict: Verdict,
    /// `FLAG_DEADLINE_MISS`, `FLAG_COMMAND_DROPPED`, `FLAG_COMMAND_REJECTED`,
    /// `FLAG_BRAKING` of [`rrr_common::msg`].
    pub flags: u32,
}

/// Running counts of one run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Samples published whose τ(k) was not integrated.
    pub deadline_misses: u64,
    /// τ(k) after its deadline, and answers to earlier samples.
    pub late_commands: u64,
    pub dropped_commands: u64,
    pub rejected_commands: u64,
    /// First k of dynamic braking.
    pub brake_k: Option<u64>,
    /// The category a controlled stop reached, and when.
    pub stop: Option<StopReached>,
}

pub struct CommandGate<C> {
    clock: C,
    /// `timing.command_deadline` \[ns\].
    window_ns: u64,
    torque_limit: [f64; 3],
    brake_damping: [f64; 3],
    watchdog_misses: u32,
    consecutive_missing: u32,
    last_tau: [f64; 3],
    counters: Counters,
    stop: StopMonitor,
    watchdog_braked: bool,
}

/// The deadline of τ(k): `window_ns` (`timing.command_deadline`) after the
/// later of the ideal tick and the actual publish, so that a tick that woke
/// late (VM pause, preemption) still gives the controller the whole window.
/// The one miss rule of the plant and of the ping-pong baseline.
#[inline]
pub fn command_deadline_ns(tick_ns: u64, publish_ns: u64, window_ns: u64) -> u64 {
    tick_ns.max(publish_ns) + window_ns
}
/// τ(k) taken from the transport at `at_ns` came too late for its
/// deadline: the one judgement of the plant's gate and of the ping-pong
/// baseline. It goes by the time the answer was taken, not by whether a
/// wait for it timed out: a loop that the VM stalls inside that wait finds
/// the answer there when it resumes, after the deadline.
#[inline]
pub fn arrived_late(at_ns: u64, deadline_ns: u64) -> bool {
    at_ns > deadline_ns
}

impl<C: Clock> CommandGate<C> {
    pub fn new(cfg: &Config, clock: C) -> Self {
        Self {
            clock,
            window_ns: (cfg.timing.command_deadline * 1e9).round() as u64,
            torque_limit: cfg.robot.torque_limit,
            brake_damping: cfg.safety.brake_damping,
            watchdog_misses: cfg.safety.watchdog_misses,
            consecutive_missing: 0,
            last_tau: [0.0; 3],
            counters: Counters::default(),
            stop: StopMonitor::new(cfg),
            watchdog_braked: false,
        }
    }

    pub fn clock(&self) -> &C {
        &self.clock
    }

    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The k at which the controlled stop the stop monitor judges began.
    pub fn stop_began(&self) -> Option<u64> {
        self.stop.began()
    }

    /// The deadline of τ(k): [`command_deadline_ns`].
    #[inline]
    pub fn deadline_ns(&self, tick_ns: u64, publish_ns: u64) -> u64 {
        command_deadline_ns(tick_ns, publish_ns, self.window_ns)
    }

    /// τ(k), taken from the transport now.
    #[inline]
    pub fn arrive(&self, tau: [f64; 3]) -> Arrival {
        Arrival {
            tau,
            at_ns: self.clock.now_ns(),
        }
    }

    /// An answer to an earlier sample turned up: discarded, counted late.
    #[inline]
    pub fn stale(&mut self) {
        self.counters.late_commands += 1;
    }

    /// A command from a publisher other than the one paired at start
    /// (exclusive command): counted as rejected, never applied.
    pub fn foreign(&mut self) {
        self.counters.rejected_commands += 1;
    }

    /// Decide the torque of [k, k+1].
    #[inline]
    pub fn step(&mut self, input: &Input) -> Gated {
        let mut flags = 0;
        let c = &mut self.counters;
        let (verdict, tau) = match input.command {
            None => (Verdict::Missing, None),
            Some(a) if input.deadline_ns.is_some_and(|d| arrived_late(a.at_ns, d)) => {
                c.late_commands += 1;
                (Verdict::Late, None)
            }
            Some(_) if input.drop_command => {
                c.dropped_commands += 1;
                flags |= FLAG_COMMAND_DROPPED;
                (Verdict::Dropped, None)
            }
            Some(a) if !acceptable(&a.tau, &self.torque_limit) => {
                c.rejected_commands += 1;
                flags |= FLAG_COMMAND_REJECTED;
                (Verdict::Rejected, None)
            }
            Some(a) => (Verdict::Accepted, Some(a.tau)),
        };
        let tau = match tau {
            Some(t) => {
                self.consecutive_missing = 0;
                t
            }
            None => {
                self.consecutive_missing += 1;
                if !input.sample_dropped {
                    c.deadline_misses += 1;
                    flags |= FLAG_DEADLINE_MISS;
                }
                self.last_tau
            }
        };
        if c.brake_k.is_none() && self.consecutive_missing >= self.watchdog_misses {
            c.brake_k = Some(input.k);
            self.watchdog_braked = true;
        }
        // Once the watchdog brakes, a stop it cut short is no longer judged.
        if !self.watchdog_braked {
            let stop_brakes = self
                .stop
                .step(input.k, input.stop_from, &input.q, &input.qd);
            c.stop = self.stop.outcome();
            if stop_brakes {
                c.brake_k.get_or_insert(input.k);
            }
        }
        flags |= self.stop.flags(input.k);
        let tau = if c.brake_k.is_some() {
            flags |= FLAG_BRAKING;
            core::array::from_fn(|i| {
                (-self.brake_damping[i] * input.qd[i])
                    .clamp(-self.torque_limit[i], self.torque_limit[i])
            })
        } else {
            tau
        };
        self.last_tau = tau;
        Gated {
            tau,
            verdict,
            flags,
        }
    }
}

/// A command the plant may integrate: finite and within 10× the limits.
#[inline]
fn acceptable(tau: &[f64; 3], limit: &[f64; 3]) -> bool {
    (0..3).all(|i| tau[i].is_finite() && tau[i].abs() <= 10.0 * limit[i])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rrr_common::clock::SimClock;

    const TS_NS: u64 = 1_000_000;

    fn config() -> Config {
        Config::paper()
    }

    fn gate() -> CommandGate<SimClock> {
        CommandGate::new(&config(), SimClock::default())
    }

    /// Tick k with the ideal publish, τ arriving `after_ns` into the window.
    fn tick(g: &mut CommandGate<SimClock>, k: u64, tau: Option<[f64; 3]>, after_ns: u64) -> Gated {
        let tick_ns = k * TS_NS;
        let deadline = g.deadline_ns(tick_ns, tick_ns);
        g.clock().set(tick_ns + after_ns);
        let command = tau.map(|t| g.arrive(t));
        g.step(&Input {
            k,
            command,
            deadline_ns: Some(deadline),
            sample_dropped: false,
            drop_command: false,
            q: [0.0; 3],
            qd: [1.0, -2.0, 100.0],
            stop_from: None,
        })
    }

    const T1: [f64; 3] = [1.0, 2.0, 3.0];
    const T2: [f64; 3] = [-4.0, 5.0, -6.0];

    #[test]
    fn a_command_in_time_is_integrated() {
        let mut g = gate();
        let out = tick(&mut g, 0, Some(T1), 14_000);
        assert_eq!(
            out,
            Gated {
                tau: T1,
                verdict: Verdict::Accepted,
                flags: 0
            }
        );
        assert_eq!(*g.counters(), Counters::default());
    }

    #[test]
    fn exactly_at_the_deadline_is_in_time_one_ns_later_is_late() {
        let mut g = gate();
        let window = g.window_ns;
        assert_eq!(window, 500_000, "timing.command_deadline of default.toml");
        assert_eq!(tick(&mut g, 0, Some(T1), window).verdict, Verdict::Accepted);
        let late = tick(&mut g, 1, Some(T2), window + 1);
        assert_eq!(late.verdict, Verdict::Late);
        assert_eq!(late.tau, T1, "tau(k-1) held");
        assert_eq!(late.flags, FLAG_DEADLINE_MISS);
        assert_eq!(g.counters().late_commands, 1);
        assert_eq!(g.counters().deadline_misses, 1);
    }

    #[test]
    fn the_window_starts_at_the_later_publish() {
        let g = gate();
        assert_eq!(g.deadline_ns(1_000_000, 1_000_100), 1_500_100);
        assert_eq!(g.deadline_ns(1_000_000, 999_000), 1_500_000);
    }

    #[test]
    fn a_stale_answer_counts_late_but_misses_nothing() {
        let mut g = gate();
        g.stale();
        assert_eq!(tick(&mut g, 0, Some(T1), 0).verdict, Verdict::Accepted);
        assert_eq!(g.counters().late_commands, 1);
        assert_eq!(g.counters().deadline_misses, 0);
    }

    #[test]
    fn lockstep_has_no_deadline() {
        let mut g = gate();
        g.clock().set(u64::MAX / 2);
        let out = g.step(&Input {
            k: 0,
            command: Some(g.arrive(T1)),
            deadline_ns: None,
            sample_dropped: false,
            drop_command: false,
            q: [0.0; 3],
            qd: [0.0; 3],
            stop_from: None,
        });
        assert_eq!(out.verdict, Verdict::Accepted);
    }

    #[test]
    fn nan_infinite_and_huge_commands_are_rejected() {
        let limit = config().robot.torque_limit;
        let bad = [
            [f64::NAN, 0.0, 0.0],
            [0.0, f64::INFINITY, 0.0],
            [0.0, 0.0, f64::NEG_INFINITY],
            [10.0 * limit[0] * (1.0 + 1e-12), 0.0, 0.0],
        ];
        let mut g = gate();
        tick(&mut g, 0, Some(T1), 0);
        for (i, t) in bad.iter().enumerate() {
            let out = tick(&mut g, 1 + i as u64, Some(*t), 0);
            assert_eq!(out.verdict, Verdict::Rejected, "{t:?}");
            assert_eq!(out.tau, T1, "never integrated: tau(k-1) held");
            assert_eq!(out.flags, FLAG_COMMAND_REJECTED | FLAG_DEADLINE_MISS);
        }
        assert_eq!(g.counters().rejected_commands, 4);
        assert_eq!(g.counters().deadline_misses, 4);
        let edge = limit.map(|l| -10.0 * l);
        assert_eq!(
            tick(&mut g, 9, Some(edge), 0).verdict,
            Verdict::Accepted,
            "10x is allowed"
        );
    }

    #[test]
    fn a_dropped_command_is_held_over_and_counted() {
        let mut g = gate();
        tick(&mut g, 0, Some(T1), 0);
        g.clock().set(TS_NS);
        let out = g.step(&Input {
            k: 1,
            command: Some(g.arrive(T2)),
            deadline_ns: Some(g.deadline_ns(TS_NS, TS_NS)),
            sample_dropped: false,
            drop_command: true,
            q: [0.0; 3],
            qd: [0.0; 3],
            stop_from: None,
        });
        assert_eq!(out.verdict, Verdict::Dropped);
        assert_eq!(out.tau, T1);
        assert_eq!(out.flags, FLAG_COMMAND_DROPPED | FLAG_DEADLINE_MISS);
        assert_eq!(g.counters().dropped_commands, 1);
    }

    #[test]
    fn a_dropped_sample_holds_tau_without_a_miss() {
        let mut g = gate();
        tick(&mut g, 0, Some(T1), 0);
        let out = g.step(&Input {
            k: 1,
            command: None,
            deadline_ns: None,
            sample_dropped: true,
            drop_command: false,
            q: [0.0; 3],
            qd: [0.0; 3],
            stop_from: None,
        });
        assert_eq!((out.verdict, out.tau, out.flags), (Verdict::Missing, T1, 0));
        assert_eq!(g.counters().deadline_misses, 0);
    }

    #[test]
    fn the_watchdog_brakes_after_n_consecutive_misses_and_latches() {
        let cfg = config();
        let n = cfg.safety.watchdog_misses as u64;
        let (b, limit) = (cfg.safety.brake_damping, cfg.robot.torque_limit);
        let mut g = gate();
        tick(&mut g, 0, Some(T1), 0);
        // n − 1 misses, an answer, then n − 1 misses again: no braking.
        for k in 1..n {
            assert_eq!(tick(&mut g, k, None, 0).flags, FLAG_DEADLINE_MISS);
        }
        tick(&mut g, n, Some(T1), 0);
        for k in n + 1..2 * n {
            assert_eq!(tick(&mut g, k, None, 0).flags & FLAG_BRAKING, 0);
        }
        assert_eq!(g.counters().brake_k, None);
        let late = g.window_ns + 1;
        let out = tick(&mut g, 2 * n, Some(T2), late);
        assert_eq!(
            out.verdict,
            Verdict::Late,
            "a late answer counts as missing"
        );
        assert_eq!(out.flags, FLAG_DEADLINE_MISS | FLAG_BRAKING);
        assert_eq!(g.counters().brake_k, Some(2 * n));
        // −b·q̇ with q̇ = [1, −2, 100], saturated.
        let brake = [
            -b[0],
            2.0 * b[1],
            (-100.0 * b[2]).clamp(-limit[2], limit[2]),
        ];
        assert_eq!(out.tau, brake);
        assert_eq!(out.tau[2], -limit[2]);
        let later = tick(&mut g, 2 * n + 1, Some(T1), 0);
        assert_eq!(later.verdict, Verdict::Accepted);
        assert_eq!(
            later.flags, FLAG_BRAKING,
            "latched: a good command does not release it"
        );
        assert_eq!(later.tau, brake);
        assert_eq!(g.counters().brake_k, Some(2 * n));
    }
}
