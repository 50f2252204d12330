//! Fault scenarios through the real binaries: each injects one fault,
//! runs the trio, and checks the defined behaviour against the report.
//! `rrr-lab faults` and `scripts/fault-inject.sh` run them; so do the tests.
//! With `--jobs N` up to N scenarios run at once, each trio on a core of
//! its own, lockstep and realtime ones never together.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use rrr_common::cli::{CmdResult, Failure};
use rrr_common::run_report::{FaultsReport, PeerState, Report};
use serde::{Deserialize, Serialize};

use crate::csv::{k_column, Table};
use crate::launch::{cores, placement, Proc, Trio};

/// Something done to a process during the run.
#[derive(Clone, Copy, Debug)]
pub enum Action {
    None,
    /// Signal `role` `after` the plant started.
    Signal {
        role: &'static str,
        after_ms: u64,
        signal: i32,
    },
    /// SIGKILL each `(role, at_ms)` in turn, `at_ms` after the plant started.
    Kills(&'static [(&'static str, u64)]),
    /// SIGSTOP `role`, SIGCONT it `for_ms` later.
    Hang {
        role: &'static str,
        after_ms: u64,
        for_ms: u64,
    },
    /// Publish another payload type on `<prefix>/encoder` before the controller starts.
    WrongLayout,
}

pub struct Scenario {
    pub name: &'static str,
    pub fault: &'static str,
    pub mode: &'static str,
    pub edits: &'static [(&'static str, &'static str)],
    pub action: Action,
    pub expected: &'static str,
    /// Judges the run: Ok(response seen) or Err(why it fails the expectation).
    pub check: fn(&Run) -> Result<String, String>,
}

impl Scenario {
    /// A run leaves a report unless its supervisor is SIGKILLed or the run
    /// never starts (the controller refuses a foreign layout).
    fn leaves_report(&self) -> bool {
        match self.action {
            Action::Signal { role, signal, .. } => role != "supervisor" || signal != libc::SIGKILL,
            Action::Kills(kills) => kills.iter().all(|&(role, _)| role != "supervisor"),
            Action::WrongLayout => false,
            Action::None | Action::Hang { .. } => true,
        }
    }
}

/// What a scenario run left behind.
#[derive(Default)]
pub struct Run {
    /// All zero when the supervisor left no report.
    pub report: Report,
    pub exits: Vec<(String, Option<i32>, String)>,
    pub rows: Vec<u64>,
    pub samples: u64,
    /// The run's trajectory.csv, where it was written whole.
    pub trajectory: Option<Table>,
    /// The run's config, as the three processes read it.
    pub config: Option<rrr_common::Config>,
}

impl Run {
    pub fn exit(&self, name: &str) -> Option<i32> {
        self.exits.iter().find(|e| e.0 == name).and_then(|e| e.1)
    }
    pub fn stderr(&self, name: &str) -> &str {
        self.exits
            .iter()
            .find(|e| e.0 == name)
            .map_or("", |e| e.2.as_str())
    }
    pub fn faults(&self) -> &FaultsReport {
        &self.report.faults
    }
    pub fn max_e(&self) -> f64 {
        self.report.tracking.max_abs_error()
    }
    /// max|e| if it is at most `bound`, else why not.
    fn max_e_within(&self, bound: f64) -> Result<f64, String> {
        match self.max_e() {
            e if e <= bound => Ok(e),
            e => Err(format!("max|e| {e:e}")),
        }
    }
    /// Each joint's max|e| at most its `bound`, else which one is not.
    fn errors_within(&self, bound: [f64; 3]) -> Result<(), String> {
        let e = self.report.tracking.max_abs_error_rad;
        match (0..3).find(|&i| e[i].is_nan() || e[i] > bound[i]) {
            Some(i) => Err(format!(
                "joint {}: max|e| {:e} > {:e}",
                i + 1,
                e[i],
                bound[i]
            )),
            None => Ok(()),
        }
    }
    pub fn inside(&self) -> bool {
        self.report.sliding.all_inside()
    }
    pub fn safe_stop(&self) -> Option<(u64, String)> {
        self.faults()
            .safe_stop
            .as_ref()
            .map(|s| (s.k, s.reason.clone()))
    }
    pub fn misses(&self) -> u64 {
        self.report.timing.deadline_misses
    }
    fn all_ok(&self) -> Result<(), String> {
        self.exited_0(|_| true)
    }
    /// Each process `named` exited 0, else which did not and its last line.
    fn exited_0(&self, named: impl Fn(&str) -> bool) -> Result<(), String> {
        for (n, c, e) in self.exits.iter().filter(|x| named(&x.0)) {
            if *c != Some(0) {
                return Err(format!(
                    "{n} exited {c:?}: {}",
                    e.lines().last().unwrap_or("")
                ));
            }
        }
        Ok(())
    }
    fn complete(&self) -> Result<(), String> {
        if self.rows.first() != Some(&0) || !self.rows.windows(2).all(|w| w[1] == w[0] + 1) {
            return Err("trajectory.csv is not contiguous from k = 0".into());
        }
        Ok(())
    }
}

/// One line of the scenario table.
/// One row of `faults.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub scenario: String,
    pub fault: String,
    pub expected: String,
    pub detected: String,
    pub response: String,
    pub max_abs_error_rad: f64,
    pub s_inside_srs: bool,
    pub pass: bool,
    /// What the system did, without measured numbers (counts, k, times).
    /// A lockstep scenario's is the same on every run; a realtime one's can
    /// also name a host stall the supervisor saw (the controller hung).
    pub outcome: String,
}

fn detected(r: &Run) -> String {
    let f = r.faults();
    let mut d = Vec::new();
    for (key, n) in [
        ("dropped_samples", f.dropped_samples),
        ("dropped_commands", f.dropped_commands),
        ("rejected_commands", f.rejected_commands),
    ] {
        if n > 0 {
            d.push(format!("{key} {n}"));
        }
    }
    if r.misses() > 0 {
        d.push(format!(
            "deadline misses {}, late {}",
            r.misses(),
            r.report.timing.late_commands
        ));
    }
    if let Some(c) = &f.controller_detected {
        d.push(format!(
            "controller {} at k {} ({:.1} ms silent)",
            c.state, c.k, c.silence_ms
        ));
    }
    if d.is_empty() {
        d.push("nothing".into());
    }
    d.join("; ")
}

fn response(r: &Run) -> String {
    let f = r.faults();
    let mut v = Vec::new();
    if let Some((k, why)) = r.safe_stop() {
        v.push(format!("safe stop at k {k} ({why})"));
    }
    if let Some(k) = f.watchdog_brake_k {
        v.push(format!("plant brakes from k {k}"));
    }
    if let Some(k) = f.controlled_stop_k {
        v.push(format!("controlled stop from k {k}"));
    }
    if v.is_empty() {
        v.push("none needed".into());
    }
    v.join("; ")
}

/// The controller's detected state and the responses, by kind only: which
/// rule fired first and at which k are timing (a killed controller is
/// found dead, or its misses stop the run first, within the same ms).
fn outcome(r: &Run, pass: bool) -> String {
    let f = r.faults();
    let mut v = Vec::new();
    if let Some(c) = &f.controller_detected {
        v.push(format!("controller {}", c.state));
    }
    for (kind, seen) in [
        ("safe stop", f.safe_stop.is_some()),
        ("plant brakes", f.watchdog_brake_k.is_some()),
        ("controlled stop", f.controlled_stop_k.is_some()),
    ] {
        if seen {
            v.push(kind.to_string());
        }
    }
    if v.is_empty() {
        v.push("none needed".into());
    }
    format!("{}: {}", if pass { "PASS" } else { "FAIL" }, v.join("; "))
}

const NO_SAFE_STOP: fn(&Run) -> Result<(), String> = |r| match r.safe_stop() {
    None => Ok(()),
    Some((k, why)) => Err(format!("unexpected safe stop at k {k}: {why}")),
};

pub fn scenarios() -> Vec<Scenario> {
    vec![
        Scenario {
            name: "drop-samples-1pct",
            fault: "1 % of encoder samples dropped (random, seeded)",
            mode: "lockstep",
            edits: &[("drop_samples_rate = 0.0", "drop_samples_rate = 0.01")],
            action: Action::None,
            expected: "prediction-only steps, drops counted, |e| within the paper's envelope, no safe stop",
            check: |r| {
                r.all_ok()?;
                r.complete()?;
                NO_SAFE_STOP(r)?;
                let d = r.faults().dropped_samples;
                if d == 0 || d > r.samples / 50 {
                    return Err(format!("{d} drops counted"));
                }
                r.errors_within(rrr_common::run_report::PAPER_ERROR_BOUND_RAD)?;
                Ok(format!("{d} prediction-only steps"))
            },
        },
        Scenario {
            name: "drop-samples-20pct",
            fault: "20 % of encoder samples dropped",
            mode: "lockstep",
            edits: &[("drop_samples_rate = 0.0", "drop_samples_rate = 0.2")],
            action: Action::None,
            expected: "graceful degradation: drops counted, |e| < 0.01 rad (a fifth of the safe stop's 0.05), no safe stop",
            check: |r| {
                r.all_ok()?;
                r.complete()?;
                NO_SAFE_STOP(r)?;
                let d = r.faults().dropped_samples;
                if d < r.samples / 10 || d > 3 * r.samples / 10 {
                    return Err(format!("{d} drops counted"));
                }
                let e = r.max_e_within(0.01)?;
                Ok(format!("bounded, max|e| {e:.2e} rad"))
            },
        },
        Scenario {
            name: "drop-samples-burst",
            fault: "8 consecutive encoder samples dropped at k = 1500",
            mode: "lockstep",
            edits: &[("drop_samples_burst = 0 ", "drop_samples_burst = 8 "), ("drop_samples_at = 0 ", "drop_samples_at = 1500 ")],
            action: Action::None,
            expected: "8 drops, no braking (watchdog at 10), no safe stop",
            check: |r| {
                r.all_ok()?;
                NO_SAFE_STOP(r)?;
                if r.faults().dropped_samples != 8 || r.faults().watchdog_brake_k.is_some() {
                    return Err(format!("drops {} brake {:?}", r.faults().dropped_samples, r.faults().watchdog_brake_k));
                }
                Ok("observer coasted over the burst".into())
            },
        },
        Scenario {
            name: "drop-commands-5pct",
            fault: "5 % of torque commands lost",
            mode: "lockstep",
            edits: &[("drop_commands_rate = 0.0", "drop_commands_rate = 0.05")],
            action: Action::None,
            expected: "plant holds tau(k-1), misses counted, no braking",
            check: |r| {
                r.all_ok()?;
                let d = r.faults().dropped_commands;
                if d == 0 || r.misses() != d {
                    return Err(format!("dropped {d}, misses {}", r.misses()));
                }
                if r.faults().watchdog_brake_k.is_some() {
                    return Err("braked".into());
                }
                Ok(format!("held tau(k-1) {d} times"))
            },
        },
        Scenario {
            name: "drop-commands-burst",
            fault: "30 consecutive torque commands lost at k = 1500",
            mode: "lockstep",
            edits: &[("drop_commands_burst = 0", "drop_commands_burst = 30"), ("drop_commands_at = 0", "drop_commands_at = 1500")],
            action: Action::None,
            expected: "watchdog brakes after 10 misses (k = 1509), latched",
            check: |r| {
                r.all_ok()?;
                match r.faults().watchdog_brake_k {
                    Some(1509) => Ok("dynamic braking".into()),
                    other => Err(format!("brake k {other:?}")),
                }
            },
        },
        Scenario {
            name: "delay-plus-1",
            fault: "measurement delay 2 -> 3 samples at k = 500 (observer keeps p = 2)",
            mode: "lockstep",
            edits: &[("extra_delay = 0 ", "extra_delay = 1 "), ("extra_delay_at = 0 ", "extra_delay_at = 500 ")],
            action: Action::None,
            expected: "stays stable (|e| < 5e-3), error growth reported; leaving S^rs is safe-stopped by policy",
            check: |r| {
                r.all_ok()?;
                if let Some((_, why)) = r.safe_stop() {
                    if !why.contains("S^rs") {
                        return Err(format!("safe stop: {why}"));
                    }
                }
                let e = r.max_e_within(rrr_common::run_report::DEGRADED_ERROR_BOUND_RAD)?;
                Ok(format!("stable, max|e| {e:.2e} rad"))
            },
        },
        Scenario {
            name: "delay-plus-8",
            fault: "measurement delay 2 -> 10 samples at k = 500",
            mode: "lockstep",
            edits: &[("extra_delay = 0 ", "extra_delay = 8 "), ("extra_delay_at = 0 ", "extra_delay_at = 500 ")],
            action: Action::None,
            expected: "the loop goes unstable: the supervisor's S^rs rule stops it within 200 samples, the controlled stop follows the lockstep credit + 1 (97) samples later, does not stop on the delayed loop, and the plant escalates it to braking (category 0) before any |e| reaches 0.05 rad",
            check: check_delayed_loop_stops,
        },
        Scenario {
            name: "controller-stall",
            fault: "controller stalls 700 us on 3 % of samples",
            mode: "realtime",
            edits: &[("stall = 0.0 ", "stall = 0.0007 "), ("stall_fraction = 1.0", "stall_fraction = 0.03")],
            action: Action::None,
            expected: "late commands counted and discarded; plant holds tau(k-1)",
            check: check_stalls_hold_tau,
        },
        Scenario {
            name: "transport-delay-300us",
            fault: "every command held back 300 us before it is sent",
            mode: "realtime",
            edits: &[("transport_delay = 0.0", "transport_delay = 0.0003")],
            action: Action::None,
            expected: "RTT p50 >= 300 us, inside the 500 us deadline margin",
            check: |r| {
                r.all_ok()?;
                let p50 = r.report.timing.rtt_ns.p50;
                if p50 < 300_000 {
                    return Err(format!("RTT p50 {p50} ns"));
                }
                Ok(format!("RTT p50 {:.0} us", p50 as f64 / 1e3))
            },
        },
        Scenario {
            name: "transport-delay-600us",
            fault: "every command held back 600 us: past the 500 us deadline",
            mode: "realtime",
            edits: &[("transport_delay = 0.0", "transport_delay = 0.0006")],
            action: Action::None,
            expected: "every command late; watchdog brakes at k = 9",
            check: |r| {
                r.all_ok()?;
                match r.faults().watchdog_brake_k {
                    Some(k) if k < 20 => Ok(format!("braking from k {k}")),
                    other => Err(format!("brake k {other:?}")),
                }
            },
        },
        Scenario {
            name: "kill-controller",
            fault: "SIGKILL to the controller at 1.5 s",
            mode: "realtime",
            edits: &[],
            action: Action::Signal { role: "controller", after_ms: 1500, signal: libc::SIGKILL },
            expected: "supervisor detects it within 50 ms, plant brakes, report says so",
            check: |r| {
                r.exited_0(|p| p != "rrr-controller")?;
                let c = &r.faults().controller_detected;
                if !c.as_ref().is_some_and(|c| c.state == PeerState::Dead && c.silence_ms <= 50.0) {
                    return Err(format!("detected {c:?}"));
                }
                if r.faults().watchdog_brake_k.is_none() || r.report.processes.controller.exit != PeerState::Dead {
                    return Err("no braking or not reported dead".into());
                }
                r.complete()?;
                Ok("detected dead, plant braked".into())
            },
        },
        Scenario {
            name: "kill-plant",
            fault: "SIGKILL to the plant at 1.5 s",
            mode: "realtime",
            edits: &[],
            action: Action::Signal { role: "plant", after_ms: 1500, signal: libc::SIGKILL },
            expected: "controller and supervisor exit non-zero with a clear message; files complete up to the crash",
            check: |r| {
                for p in ["rrr-controller", "rrr-supervisor"] {
                    if r.exit(p).unwrap_or(0) == 0 || !r.stderr(p).contains("plant") {
                        return Err(format!("{p} exited {:?}: {}", r.exit(p), r.stderr(p)));
                    }
                }
                r.complete()?;
                if r.rows.len() as u64 >= r.samples || r.rows.len() < 1000 {
                    return Err(format!("{} rows", r.rows.len()));
                }
                Ok(format!("both noticed; {} rows recorded", r.rows.len()))
            },
        },
        Scenario {
            name: "hung-controller",
            fault: "SIGSTOP to the controller at 1.5 s, SIGCONT 300 ms later",
            mode: "realtime",
            edits: &[],
            action: Action::Hang { role: "controller", after_ms: 1500, for_ms: 300 },
            expected: "detected as hung (not dead), safe stop, plant brakes; all exit 0",
            check: |r| {
                r.all_ok()?;
                let c = &r.faults().controller_detected;
                if !c.as_ref().is_some_and(|c| c.state == PeerState::Hung) {
                    return Err(format!("detected {c:?}"));
                }
                if r.safe_stop().is_none() || r.faults().watchdog_brake_k.is_none() {
                    return Err("no safe stop or no braking".into());
                }
                Ok("hung detected, safe stop".into())
            },
        },
        Scenario {
            name: "kill-supervisor",
            fault: "SIGKILL to the supervisor at 1.5 s",
            mode: "realtime",
            edits: &[],
            action: Action::Signal { role: "supervisor", after_ms: 1500, signal: libc::SIGKILL },
            expected: "plant and controller go on to the end and note the missing supervisor",
            check: |r| {
                r.exited_0(|p| p != "rrr-supervisor")?;
                if !r.stderr("rrr-plant-sim").contains("without a supervisor") || !r.stderr("rrr-plant-sim").contains("4501 of 4501") {
                    return Err(r.stderr("rrr-plant-sim").to_string());
                }
                Ok("loop undisturbed".into())
            },
        },
        Scenario {
            name: "supervisor-lost-stop-category-1",
            fault: "SIGKILL to the supervisor at 1.5 s, with on_supervisor_loss = \"stop\" and stop_category = 1",
            mode: "realtime",
            edits: &[
                ("on_supervisor_loss = \"continue\"", "on_supervisor_loss = \"stop\""),
                ("stop_category = 2 ", "stop_category = 1 "),
            ],
            action: Action::Signal { role: "supervisor", after_ms: 1500, signal: libc::SIGKILL },
            expected: "the controller stops on its own, the plant judges the stop from the controller's mode and brakes once it is at rest (category 1), with no escalation",
            check: |r| {
                r.exited_0(|p| p != "rrr-supervisor")?;
                // The supervisor is gone, so there is no report: the plant's own summary.
                let plant = r.stderr("rrr-plant-sim");
                match plant.lines().find(|l| l.contains("controlled stop: category")) {
                    Some(l) if l.contains("category 1 ") && l.contains("braking from") && !l.contains("escalated") => {
                        Ok(l.split("controlled stop: ").nth(1).unwrap_or(l).to_string())
                    }
                    other => Err(format!("plant: {other:?}")),
                }
            },
        },
        Scenario {
            name: "kill-controller-in-stop",
            fault: "SIGKILL to the supervisor at 1.5 s (on_supervisor_loss = \"stop\"), then to the controller at 1.6 s, in its controlled stop",
            mode: "realtime",
            edits: &[("on_supervisor_loss = \"continue\"", "on_supervisor_loss = \"stop\"")],
            action: Action::Kills(&[("supervisor", 1500), ("controller", 1600)]),
            expected: "the controller begins its controlled stop, dies in it, and the plant's watchdog brakes within watchdog_misses samples: the stop ends braking",
            check: |r| {
                r.exited_0(|p| p == "rrr-plant-sim")?;
                // The supervisor is gone, so there is no report: the plant's own summary.
                let plant = r.stderr("rrr-plant-sim");
                let line = plant.lines().find(|l| l.contains("watchdog: dynamic braking from k = "));
                let at = |l: &str, key: &str| -> Option<u64> {
                    l.split(key).nth(1)?.split(|c: char| !c.is_ascii_digit()).next()?.parse().ok()
                };
                match line.and_then(|l| Some((at(l, "braking from k = ")?, at(l, "controlled stop from k = ")?))) {
                    // The stop began on the supervisor's loss (killed 1.5 s after the
                    // plant's spawn, which k = 0 follows by up to tens of ms on a busy
                    // host: k 1488-1500 seen), and the brakes came before it could
                    // have ended (a stop from top speed lasts about 0.2 s).
                    Some((brake, from)) if from >= 1000 && brake > from && brake < from + 300 => {
                        Ok(format!("controlled stop from k {from}, cut short: the watchdog brakes from k {brake}"))
                    }
                    _ => Err(format!("plant: {plant}")),
                }
            },
        },
        Scenario {
            name: "bad-torque-nan",
            fault: "5 NaN torque commands at k = 1000",
            mode: "lockstep",
            edits: &[("bad_torque = \"none\"", "bad_torque = \"nan\""), ("bad_torque_at = 0 ", "bad_torque_at = 1000 "), ("bad_torque_count = 0 ", "bad_torque_count = 5 ")],
            action: Action::None,
            expected: "rejected (never integrated), counted as misses, no braking",
            check: check_bad_torque,
        },
        Scenario {
            name: "bad-torque-inf",
            fault: "5 infinite torque commands at k = 1000",
            mode: "lockstep",
            edits: &[("bad_torque = \"none\"", "bad_torque = \"inf\""), ("bad_torque_at = 0 ", "bad_torque_at = 1000 "), ("bad_torque_count = 0 ", "bad_torque_count = 5 ")],
            action: Action::None,
            expected: "rejected, counted, no braking",
            check: check_bad_torque,
        },
        Scenario {
            name: "bad-torque-huge",
            fault: "5 torque commands at 20x the limits at k = 1000",
            mode: "lockstep",
            edits: &[("bad_torque = \"none\"", "bad_torque = \"huge\""), ("bad_torque_at = 0 ", "bad_torque_at = 1000 "), ("bad_torque_count = 0 ", "bad_torque_count = 5 ")],
            action: Action::None,
            expected: "rejected, counted, no braking",
            check: check_bad_torque,
        },
        Scenario {
            name: "wrong-layout",
            fault: "a peer publishes another message layout on <prefix>/encoder",
            mode: "lockstep",
            edits: &[],
            action: Action::WrongLayout,
            expected: "the controller refuses at connection with a clear error",
            check: |r| {
                let err = r.stderr("rrr-controller");
                if r.exit("rrr-controller") == Some(0) || !err.contains("another message layout") {
                    return Err(format!("controller exited {:?}: {err}", r.exit("rrr-controller")));
                }
                Ok("refused: versioned type names differ".into())
            },
        },
    ]
}

/// delay-plus-8: the S^rs rule stops the unstable loop, the controlled
/// stop follows at the lockstep's fixed lag, and, as it runs on the same
/// unstable loop, the plant's stop monitor escalates it to braking
/// (category 0) before any |e_i| reaches 0.05 rad.
fn check_delayed_loop_stops(r: &Run) -> Result<String, String> {
    r.all_ok()?;
    let (k, why) = r.safe_stop().ok_or("no safe stop")?;
    if !(500..=700).contains(&k) || !why.contains("S^rs") {
        return Err(format!("safe stop at k {k}: {why}"));
    }
    // In lockstep the plant passes the stop on at exactly credit + 1
    // samples: the same k in every run.
    let cfg = r.config.as_ref().ok_or("no config")?;
    let lag = rrr_common::sidecar::lockstep_credit(cfg.services.telemetry_buffer) + 1;
    match r.faults().controlled_stop_k {
        Some(c) if c == k + lag && lag <= 100 => {}
        other => {
            return Err(format!(
                "controlled stop at k {other:?}, safe stop at {k}: expected {} (the lockstep credit + 1)",
                k + lag
            ))
        }
    }
    let stop = r
        .faults()
        .stop
        .ok_or("the plant reached no stop category")?;
    let brake = r.faults().watchdog_brake_k;
    if stop.category != 0 || brake != Some(stop.k) {
        return Err(format!(
            "stop {stop:?}, braking from {brake:?}: expected category 0"
        ));
    }
    let e = max_e_before(r, stop.k)?;
    // The supervisor's safe-stop bound, safety.max_error (0.05 rad).
    if e >= cfg.safety.max_error {
        return Err(format!(
            "max|e| {e:.3} rad before the plant braked at k {}",
            stop.k
        ));
    }
    Ok(format!(
        "S^rs stop at k {k}; controlled stop at k {}; escalated ({:?}) to braking at k {}, max|e| {e:.2e} rad before",
        k + lag,
        stop.escalation.ok_or("no escalation")?,
        stop.k
    ))
}

/// max_i |q_r,i − q_i| over the samples before k, from trajectory.csv.
fn max_e_before(r: &Run, k: u64) -> Result<f64, String> {
    let t = r.trajectory.as_ref().ok_or("no whole trajectory.csv")?;
    let (q_r, q) = (t.joints("q_r")?, t.joints("q")?);
    let end = (k as usize).min(t.rows());
    Ok((0..end)
        .flat_map(|i| (0..3).map(move |j| (q_r[j][i] - q[j][i]).abs()))
        .fold(0.0, f64::max))
}

/// Every sample the fault plan stalls (700 us, past the 500 us deadline)
/// is a miss at which the plant held tau(k-1), and each is a late command
/// counted: the injector's own samples, not the host's noise.
fn check_stalls_hold_tau(r: &Run) -> Result<String, String> {
    r.all_ok()?;
    r.complete()?;
    let t = r.trajectory.as_ref().ok_or("no whole trajectory.csv")?;
    let plan = rrr_common::faults::FaultPlan::new(r.config.as_ref().ok_or("no config")?);
    let (miss, tau) = (t.col("deadline_miss")?, t.joints("tau_applied")?);
    let mut stalled = 0;
    for k in 1..t.rows() {
        if plan.stall_ns(k as u64).is_none() {
            continue;
        }
        stalled += 1;
        if miss[k] != 1.0 {
            return Err(format!("k {k}: a stalled sample is not a deadline miss"));
        }
        if (0..3).any(|j| tau[j][k] != tau[j][k - 1]) {
            return Err(format!("k {k}: the plant did not hold tau(k-1)"));
        }
    }
    let late = r.report.timing.late_commands;
    if stalled == 0 || late < stalled {
        return Err(format!("{stalled} stalled samples, {late} late commands"));
    }
    Ok(format!(
        "held tau(k-1) at all {stalled} stalled samples; {late} late commands discarded"
    ))
}

fn check_bad_torque(r: &Run) -> Result<String, String> {
    r.all_ok()?;
    if r.faults().rejected_commands != 5 || r.faults().watchdog_brake_k.is_some() {
        return Err(format!(
            "rejected {}, brake {:?}",
            r.faults().rejected_commands,
            r.faults().watchdog_brake_k
        ));
    }
    Ok("5 commands rejected".into())
}

const LIMIT: Duration = Duration::from_secs(60);

/// Run one scenario under `prefix`-unique names, writing into `out`, in
/// the config's process layout.
pub fn run_scenario(s: &Scenario, tag: &str, out: &std::path::Path) -> Verdict {
    run_scenario_placed(s, tag, out, &[])
}

/// As `run_scenario`, with `sets` (`--set` flags, see `placement`) given to
/// all three processes.
pub fn run_scenario_placed(
    s: &Scenario,
    tag: &str,
    out: &std::path::Path,
    sets: &[String],
) -> Verdict {
    let (result, run) = match inject(s, tag, out, sets) {
        Ok(run) => ((s.check)(&run), run),
        Err(e) => (Err(e), Run::default()),
    };
    let pass = match &result {
        Ok(_) => true,
        Err(e) => {
            eprintln!("scenario {}: FAIL: {e}", s.name);
            false
        }
    };
    Verdict {
        scenario: s.name.into(),
        fault: s.fault.into(),
        expected: s.expected.into(),
        detected: detected(&run),
        response: match &result {
            Ok(r) => format!("{}; {r}", response(&run)),
            Err(_) => response(&run),
        },
        max_abs_error_rad: run.max_e(),
        s_inside_srs: run.inside(),
        pass,
        outcome: outcome(&run, pass),
    }
}

/// Run the trio of `s` with its fault: what it left behind.
fn inject(s: &Scenario, tag: &str, out: &std::path::Path, sets: &[String]) -> Result<Run, String> {
    let trio = Trio::new(&format!("{tag}-{}", s.name), s.edits)?.placed(sets.to_vec());
    let dir = out.join(s.name);
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().ok_or("--out: not UTF-8")?.to_string();
    let mode = ["--mode", s.mode];
    let _layout_guard = match s.action {
        Action::WrongLayout => Some(wrong_layout_publisher(&trio.prefix)?),
        _ => None,
    };
    let mut sup = trio.spawn("supervisor", &[&mode[..], &["--out", &d]].concat())?;
    std::thread::sleep(Duration::from_millis(100));
    let mut ctl = trio.spawn("controller", &mode)?;
    let mut plant = trio.spawn("plant", &mode)?;
    match s.action {
        Action::Signal {
            role,
            after_ms,
            signal,
        } => {
            std::thread::sleep(Duration::from_millis(after_ms));
            pick(role, &plant, &ctl, &sup).signal(signal);
        }
        Action::Kills(kills) => {
            let start = std::time::Instant::now();
            for &(role, at_ms) in kills {
                std::thread::sleep(Duration::from_millis(at_ms).saturating_sub(start.elapsed()));
                pick(role, &plant, &ctl, &sup).signal(libc::SIGKILL);
            }
        }
        Action::Hang {
            role,
            after_ms,
            for_ms,
        } => {
            std::thread::sleep(Duration::from_millis(after_ms));
            pick(role, &plant, &ctl, &sup).signal(libc::SIGSTOP);
            std::thread::sleep(Duration::from_millis(for_ms));
            pick(role, &plant, &ctl, &sup).signal(libc::SIGCONT);
        }
        Action::None => {}
        Action::WrongLayout => {
            // The plant and supervisor would wait for a controller that never comes.
            ctl.wait(Duration::from_secs(20));
            std::thread::sleep(Duration::from_millis(50));
            plant.signal(libc::SIGTERM);
            sup.signal(libc::SIGTERM);
        }
    }
    let mut exits = Vec::new();
    for p in [&mut plant, &mut ctl, &mut sup] {
        let st = p.wait(LIMIT);
        exits.push((p.name.clone(), st.code(), p.stderr_text()));
    }
    // Without a report where one is due, the checks would judge zeros.
    let report = match Report::read(&dir) {
        Ok(r) => r,
        Err(_) if !s.leaves_report() => Report::default(),
        Err(e) => return Err(format!("no report: {e}")),
    };
    let rows = std::fs::read_to_string(dir.join("trajectory.csv"))
        .map(|t| k_column(&t))
        .unwrap_or_default();
    let config = rrr_common::Config::load(&trio.config).ok();
    Ok(Run {
        report,
        exits,
        rows,
        samples: config.as_ref().map_or(0, |c| c.samples()),
        trajectory: Table::read(&dir.join("trajectory.csv")).ok(),
        config,
    })
}

fn pick<'a>(role: &str, plant: &'a Proc, ctl: &'a Proc, sup: &'a Proc) -> &'a Proc {
    match role {
        "plant" => plant,
        "controller" => ctl,
        _ => sup,
    }
}

/// A service `<prefix>/encoder` with a u64 payload: what an old or foreign
/// build would leave behind.
fn wrong_layout_publisher(prefix: &str) -> Result<impl Drop, String> {
    use iceoryx2::prelude::*;
    set_log_level(LogLevel::Error);
    let node = NodeBuilder::new()
        .config(rrr_common::transport::iox2_config())
        .create::<ipc::Service>()
        .map_err(|e| format!("the foreign node: {e:?}"))?;
    let name: ServiceName = format!("{prefix}/encoder")
        .as_str()
        .try_into()
        .map_err(|e| format!("{prefix}/encoder: {e:?}"))?;
    let service = node
        .service_builder(&name)
        .publish_subscribe::<u64>()
        .open_or_create()
        .map_err(|e| format!("the foreign service: {e:?}"))?;
    let publisher = service
        .publisher_builder()
        .create()
        .map_err(|e| format!("the foreign publisher: {e:?}"))?;
    struct Guard(#[allow(dead_code)] Box<dyn std::any::Any>);
    impl Drop for Guard {
        fn drop(&mut self) {}
    }
    Ok(Guard(Box::new((publisher, service, node))))
}

/// The table a person reads: one row per scenario.
pub fn table(v: &[Verdict]) -> String {
    let mut s = String::from("| scenario | fault | detected | response | max|e| [rad] | s in S^rs | result |\n|---|---|---|---|---|---|---|\n");
    for x in v {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.2e} | {} | {} |\n",
            x.scenario,
            x.fault,
            x.detected,
            x.response,
            x.max_abs_error_rad,
            if x.s_inside_srs { "yes" } else { "no" },
            if x.pass { "PASS" } else { "FAIL" }
        ));
    }
    s
}

/// The most jobs `--jobs` takes: beyond this the trios only queue for cores.
pub const MAX_JOBS: usize = 64;

/// The default `--jobs`: the cores, at most `MAX_JOBS`.
pub fn default_jobs() -> usize {
    cores().min(MAX_JOBS)
}

/// `--jobs N`: an integer from 1 to `MAX_JOBS`; absent, `default_jobs()`.
pub fn parse_jobs(arg: Option<&str>) -> Result<usize, Failure> {
    match arg {
        None => Ok(default_jobs()),
        Some(a) => match a.trim().parse::<usize>() {
            Ok(n) if (1..=MAX_JOBS).contains(&n) => Ok(n),
            _ => Err(Failure::bad_input(format!(
                "--jobs {a}: must be an integer from 1 to {MAX_JOBS}"
            ))),
        },
    }
}

/// The scenarios `which` names: `all`, or names separated by commas.
pub fn select<'a>(all: &'a [Scenario], which: &str) -> Result<Vec<&'a Scenario>, Failure> {
    if which == "all" {
        return Ok(all.iter().collect());
    }
    let mut chosen = Vec::new();
    for name in which.split(',').map(str::trim) {
        match all.iter().find(|s| s.name == name) {
            Some(s) if !chosen.iter().any(|c: &&Scenario| c.name == name) => chosen.push(s),
            Some(_) => {}
            None => {
                return Err(Failure::bad_input(format!(
                    "no scenario '{name}' (see 'rrr-lab faults list')"
                )))
            }
        }
    }
    Ok(chosen)
}

/// The most realtime trios that run at once: each needs a core for its
/// loop and one for its supervisor. Two on two cores, one core each, miss
/// deadlines under the host's load, and a SIGKILLed controller's run then
/// stops on misses before the supervisor judges it dead: the verdict would
/// depend on `--jobs`.
fn realtime_jobs() -> usize {
    (cores() / 2).max(1)
}

/// Run `chosen` with up to `jobs` at once (realtime ones: at most
/// [`realtime_jobs`]), into `out`: their verdicts in `chosen`'s order. The
/// lockstep ones first, then the realtime ones, so that no realtime run
/// shares the machine with a lockstep run, which keeps its core busy.
pub fn run_campaign(
    chosen: &[&Scenario],
    jobs: usize,
    tag: &str,
    out: &std::path::Path,
) -> Vec<Verdict> {
    let done = Mutex::new(Vec::with_capacity(chosen.len()));
    for mode in ["lockstep", "realtime"] {
        let queue: Vec<usize> = (0..chosen.len())
            .filter(|&i| chosen[i].mode == mode)
            .collect();
        let n = match mode {
            "realtime" => jobs.min(realtime_jobs()),
            _ => jobs,
        }
        .min(queue.len());
        let next = AtomicUsize::new(0);
        std::thread::scope(|scope| {
            for slot in 0..n {
                let (queue, next, done) = (&queue, &next, &done);
                scope.spawn(move || {
                    let sets = placement(slot, n, mode);
                    while let Some(&i) = queue.get(next.fetch_add(1, Ordering::Relaxed)) {
                        let s = chosen[i];
                        eprintln!("rrr-lab faults: {} ({}) ...", s.name, s.mode);
                        let v = run_scenario_placed(s, tag, out, &sets);
                        done.lock().unwrap_or_else(|e| e.into_inner()).push((i, v));
                    }
                });
            }
        });
    }
    let mut done = done.into_inner().unwrap_or_else(|e| e.into_inner());
    done.sort_by_key(|d| d.0);
    done.into_iter().map(|d| d.1).collect()
}

/// `rrr-lab faults SCENARIO[,SCENARIO…]|all|list [--out DIR] [--jobs N]`:
/// run the chosen scenarios, up to N at once, print the table, write
/// `faults.json`; exit 1 if any fails.
pub fn main(which: &str, out: &std::path::Path, jobs: Option<&str>) -> CmdResult {
    let all = scenarios();
    let jobs = parse_jobs(jobs)?;
    if which == "list" {
        for s in &all {
            println!("{:<24} {:<9} {}", s.name, s.mode, s.fault);
        }
        return Ok(());
    }
    let chosen = select(&all, which)?;
    std::fs::create_dir_all(out)
        .map_err(|e| Failure::bad_input(format!("--out {}: {e}", out.display())))?;
    let verdicts = run_campaign(&chosen, jobs, &format!("f{}", std::process::id()), out);
    let json = serde_json::to_string_pretty(&verdicts).unwrap_or_default();
    std::fs::write(out.join("faults.json"), json + "\n")
        .map_err(|e| Failure::runtime(format!("cannot write faults.json: {e}")))?;
    print!("{}", table(&verdicts));
    let failed = verdicts.iter().filter(|v| !v.pass).count();
    if failed > 0 {
        return Err(Failure::runtime(format!(
            "{failed} of {} scenarios failed (see the table)",
            verdicts.len()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rrr_common::run_report::SafeStop;
    use rrr_common::run_report::{StopEscalation, StopReached};

    #[test]
    fn jobs_are_an_integer_from_1_to_64() {
        assert_eq!(parse_jobs(Some("1")), Ok(1));
        assert_eq!(parse_jobs(Some("64")), Ok(64));
        assert_eq!(parse_jobs(None), Ok(default_jobs()));
        assert!((1..=MAX_JOBS).contains(&default_jobs()));
        for bad in ["0", "65", "-1", "1.5", "x", "", "99999999999999999999999"] {
            let e = parse_jobs(Some(bad)).unwrap_err();
            assert_eq!(e.exit, rrr_common::cli::Exit::BadInput, "{bad}");
            assert!(
                e.msg.starts_with("--jobs ") && !e.msg.contains('\n'),
                "{e:?}"
            );
        }
    }

    #[test]
    fn scenarios_are_chosen_by_name_in_the_order_given() {
        let all = scenarios();
        assert_eq!(select(&all, "all").unwrap().len(), all.len());
        let names = |w: &str| -> Vec<&str> {
            select(&all, w)
                .unwrap()
                .iter()
                .map(|s| s.name)
                .collect::<Vec<_>>()
        };
        assert_eq!(
            names("kill-plant,drop-samples-1pct,kill-plant"),
            ["kill-plant", "drop-samples-1pct"]
        );
        let Err(e) = select(&all, "kill-plant,nope") else {
            panic!("an unknown name was accepted");
        };
        assert!(e.msg.contains("'nope'"), "{e:?}");
    }

    /// The check of scenario `name`.
    fn check_of(name: &str) -> fn(&Run) -> Result<String, String> {
        scenarios()
            .into_iter()
            .find(|s| s.name == name)
            .unwrap()
            .check
    }

    /// A whole lockstep run of `n` samples with `report`: every process exited 0.
    fn run_with(n: u64, report: Report) -> Run {
        Run {
            report,
            rows: (0..n).collect(),
            samples: n,
            ..Default::default()
        }
    }

    #[test]
    fn a_nan_error_fails_every_bound() {
        let mut report = Report::default();
        report.tracking.max_abs_error_rad = [1e-4, f64::NAN, 1e-4];
        let r = run_with(10, report);
        assert!(r.max_e().is_nan());
        assert!(r.max_e_within(1.0).is_err());
        assert!(r.errors_within([1.0; 3]).is_err());
    }

    #[test]
    fn only_a_killed_supervisor_or_a_refused_start_may_leave_no_report() {
        let none: Vec<&str> = scenarios()
            .into_iter()
            .filter(|s| !s.leaves_report())
            .map(|s| s.name)
            .collect();
        assert_eq!(
            none,
            [
                "kill-supervisor",
                "supervisor-lost-stop-category-1",
                "kill-controller-in-stop",
                "wrong-layout"
            ]
        );
    }

    #[test]
    fn a_diverging_loop_fails_the_degradation_check_even_without_a_stop() {
        let check = check_of("drop-samples-20pct");
        let mut report = Report::default();
        report.faults.dropped_samples = 900;
        report.tracking.max_abs_error_rad = [4e-3, 1e-3, 1e-3];
        assert!(check(&run_with(4501, report.clone())).is_ok());
        // Below the supervisor's 0.05 rad, so no stop would hide it.
        report.tracking.max_abs_error_rad[0] = 0.04;
        assert!(check(&run_with(4501, report.clone())).is_err());
        report.tracking.max_abs_error_rad[0] = 4e-3;
        report.faults.safe_stop = Some(SafeStop::default());
        assert!(check(&run_with(4501, report)).is_err());
    }

    /// A trajectory.csv of 2000 samples with |e_1| = 0.01 rad, and 0.06 at
    /// `peak`.
    fn errors_with_one_peak(peak: usize) -> Table {
        let mut csv = String::from("k,q_r_1,q_r_2,q_r_3,q_1,q_2,q_3\n");
        for k in 0..2000 {
            let e = if k == peak { 0.06 } else { 0.01 };
            csv += &format!("{k},{e},0,0,0,0,0\n");
        }
        Table::parse(&csv, "trajectory.csv").unwrap()
    }

    #[test]
    fn the_delayed_loop_must_be_stopped_by_its_srs_rule_and_then_stop() {
        let check = check_of("delay-plus-8");
        let stop = |k, reason: &str| {
            let mut report = Report::default();
            report.faults.safe_stop = Some(SafeStop {
                k,
                reason: reason.into(),
                joint: Some(0),
            });
            report.faults.controlled_stop_k = Some(k + 97);
            report.faults.stop = Some(StopReached {
                category: 0,
                k: 1300,
                escalation: Some(StopEscalation::Timeout),
            });
            report.faults.watchdog_brake_k = Some(1300);
            Run {
                config: Some(
                    rrr_common::Config::load(&crate::launch::default_config_path()).unwrap(),
                ),
                trajectory: Some(errors_with_one_peak(1400)),
                ..run_with(4501, report)
            }
        };
        let srs = "s outside S^rs for more than 50 consecutive samples";
        assert!(check(&stop(648, srs)).is_ok());
        let mut late_brake = stop(648, srs);
        late_brake.trajectory = Some(errors_with_one_peak(1299));
        assert!(
            check(&late_brake).is_err(),
            "|e| reached 0.05 before braking"
        );
        let mut held = stop(648, srs);
        held.report.faults.stop = Some(StopReached {
            category: 2,
            k: 1300,
            escalation: None,
        });
        assert!(check(&held).is_err(), "a stop that holds is not escalated");
        let mut never = stop(648, srs);
        never.report.faults.watchdog_brake_k = None;
        assert!(check(&never).is_err(), "no braking");
        let mut early = stop(648, srs);
        early.report.faults.controlled_stop_k = Some(648 + 39);
        assert!(check(&early).is_err(), "a lockstep stop off its fixed lag");
        assert!(check(&stop(648, "|e| above 0.05 rad")).is_err());
        assert!(check(&stop(900, srs)).is_err());
        let mut late = stop(648, srs);
        late.report.faults.controlled_stop_k = None;
        assert!(check(&late).is_err());
        assert!(check(&run_with(4501, Report::default())).is_err());
    }

    /// A trajectory in which the plant holds τ at every stalled sample of
    /// `plan`, and where `broken` is, applies another torque.
    fn stall_run(cfg: &rrr_common::Config, n: u64, mark_miss: bool, broken: Option<u64>) -> Run {
        let plan = rrr_common::faults::FaultPlan::new(cfg);
        let mut csv = String::from("k,deadline_miss,tau_applied_1,tau_applied_2,tau_applied_3\n");
        let mut tau = 0.0;
        for k in 0..n {
            let stalled = k > 0 && plan.stall_ns(k).is_some();
            if !stalled || broken == Some(k) {
                tau += 1.0;
            }
            let miss = u8::from(stalled && mark_miss);
            csv.push_str(&format!("{k},{miss},{tau},{tau},{tau}\n"));
        }
        let mut report = Report::default();
        report.timing.late_commands = n;
        Run {
            trajectory: Some(Table::parse(&csv, "trajectory.csv").unwrap()),
            config: Some(cfg.clone()),
            ..run_with(n, report)
        }
    }

    #[test]
    fn the_stall_check_fails_where_the_plant_did_not_hold_tau() {
        let check = check_of("controller-stall");
        let mut cfg = rrr_common::Config::load(&crate::launch::default_config_path()).unwrap();
        (cfg.faults.stall, cfg.faults.stall_fraction) = (700e-6, 0.03);
        let n = 2000;
        assert!(check(&stall_run(&cfg, n, true, None)).is_ok());
        let plan = rrr_common::faults::FaultPlan::new(&cfg);
        let first = (1..n).find(|&k| plan.stall_ns(k).is_some()).unwrap();
        let e = check(&stall_run(&cfg, n, true, Some(first))).unwrap_err();
        assert!(e.contains("did not hold"), "{e}");
        let e = check(&stall_run(&cfg, n, false, None)).unwrap_err();
        assert!(e.contains("not a deadline miss"), "{e}");
        // No stall injected: nothing to show.
        cfg.faults.stall = 0.0;
        assert!(check(&stall_run(&cfg, n, true, None)).is_err());
    }
}
