//! What the robot's bridge lets through to the supervisor service: the
//! one network path into the loop's host. A peer the access control
//! admits (the operator's certificate) can still be replayed, buggy or
//! stolen, so each `SupervisorMsg` is judged against the last one let
//! through before the plant and the controller see it.

use serde::{Deserialize, Serialize};

use rrr_common::msg::{SupervisorMsg, COMMAND_RUN, COMMAND_SAFE_STOP};

/// How far a heartbeat may advance beyond the time that passed here
/// between two arrivals: the link's delay variation (a burst after a
/// stall brings heartbeats 1 ms apart with no time between them).
pub const HEARTBEAT_SLACK_NS: u64 = 250_000_000;

/// Why a `SupervisorMsg` was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rejection {
    /// `seq` not above the last one let through (a replay, or a stale copy).
    Seq,
    /// `command` is none of the known commands.
    Command,
    /// `heartbeat_ns` went back, or ran ahead of the time that passed.
    Heartbeat,
}

/// Counts of dropped messages, by rule.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejected {
    pub seq: u64,
    pub command: u64,
    pub heartbeat: u64,
}

impl Rejected {
    pub fn total(&self) -> u64 {
        self.seq + self.command + self.heartbeat
    }
}

/// The last message let through, and what was dropped.
#[derive(Clone, Debug, Default)]
pub struct SupervisorCheck {
    /// (seq, heartbeat_ns, arrival here \[ns\]) of the last one let through.
    last: Option<(u64, u64, u64)>,
    pub rejected: Rejected,
}

impl SupervisorCheck {
    /// Judge `m`, arrived at `now_ns` (this host's clock). The first
    /// message is taken as it is: the hosts' clocks are not compared, only
    /// their rates.
    pub fn step(&mut self, m: &SupervisorMsg, now_ns: u64) -> Result<(), Rejection> {
        let verdict = self.judge(m, now_ns);
        match verdict {
            Ok(()) => self.last = Some((m.seq, m.heartbeat_ns, now_ns)),
            Err(Rejection::Seq) => self.rejected.seq += 1,
            Err(Rejection::Command) => self.rejected.command += 1,
            Err(Rejection::Heartbeat) => self.rejected.heartbeat += 1,
        }
        verdict
    }

    fn judge(&self, m: &SupervisorMsg, now_ns: u64) -> Result<(), Rejection> {
        if !matches!(m.command, COMMAND_RUN | COMMAND_SAFE_STOP) {
            return Err(Rejection::Command);
        }
        let Some((seq, heartbeat, arrived)) = self.last else {
            return Ok(());
        };
        if m.seq <= seq {
            return Err(Rejection::Seq);
        }
        let elapsed = now_ns.saturating_sub(arrived);
        match m.heartbeat_ns.checked_sub(heartbeat) {
            Some(d) if d > 0 && d <= elapsed.saturating_add(HEARTBEAT_SLACK_NS) => Ok(()),
            _ => Err(Rejection::Heartbeat),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(seq: u64, heartbeat_ns: u64, command: u32) -> SupervisorMsg {
        SupervisorMsg {
            seq,
            heartbeat_ns,
            command,
            ..Default::default()
        }
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn a_steady_stream_passes_and_a_burst_after_a_stall_too() {
        let mut c = SupervisorCheck::default();
        for i in 0..100 {
            assert_eq!(
                c.step(&msg(i, 5_000 * MS + i * MS, COMMAND_RUN), i * MS),
                Ok(())
            );
        }
        // 200 heartbeats held by the link for 0.2 s, then all at once.
        for i in 100..300 {
            assert_eq!(
                c.step(&msg(i, 5_000 * MS + i * MS, COMMAND_RUN), 300 * MS),
                Ok(())
            );
        }
        assert_eq!(
            c.step(&msg(300, 5_300 * MS, COMMAND_SAFE_STOP), 301 * MS),
            Ok(())
        );
        assert_eq!(c.rejected, Rejected::default());
    }

    #[test]
    fn each_rule_drops_and_counts_and_the_stream_goes_on() {
        let mut c = SupervisorCheck::default();
        assert_eq!(c.step(&msg(10, 1_000 * MS, COMMAND_RUN), 0), Ok(()));
        // A replay, and a copy under an older seq.
        assert_eq!(
            c.step(&msg(10, 1_001 * MS, COMMAND_RUN), MS),
            Err(Rejection::Seq)
        );
        assert_eq!(
            c.step(&msg(3, 1_001 * MS, COMMAND_RUN), MS),
            Err(Rejection::Seq)
        );
        assert_eq!(c.step(&msg(11, 1_001 * MS, 7), MS), Err(Rejection::Command));
        // A heartbeat that went back, stood still, or leapt a minute ahead.
        assert_eq!(
            c.step(&msg(11, 999 * MS, COMMAND_RUN), MS),
            Err(Rejection::Heartbeat)
        );
        assert_eq!(
            c.step(&msg(11, 1_000 * MS, COMMAND_RUN), MS),
            Err(Rejection::Heartbeat)
        );
        assert_eq!(
            c.step(&msg(11, 61_000 * MS, COMMAND_RUN), 2 * MS),
            Err(Rejection::Heartbeat)
        );
        assert_eq!(c.step(&msg(11, 1_002 * MS, COMMAND_RUN), 2 * MS), Ok(()));
        assert_eq!(
            c.rejected,
            Rejected {
                seq: 2,
                command: 1,
                heartbeat: 3
            }
        );
        assert_eq!(c.rejected.total(), 6);
    }

    #[test]
    fn the_first_message_sets_no_clock_but_its_command_is_judged() {
        let mut c = SupervisorCheck::default();
        assert_eq!(c.step(&msg(0, 0, u32::MAX), 123), Err(Rejection::Command));
        assert_eq!(c.step(&msg(0, u64::MAX / 2, COMMAND_RUN), 123), Ok(()));
    }
}
