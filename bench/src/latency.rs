//! The latency benchmark's plan, typed: which variants (wake × placement
//! × load) run, on which cores, in which order within a round, and how
//! long the trio runs. `rrr-bench-latency` carries it out.

use clap::ValueEnum;
use rrr_common::config::WakeMode;

use crate::results::{Machine, Skipped, Variant};

/// How the controller (and the pong) wait: `timing.controller_wake`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum Wake {
    Waitset,
    Event,
    BusyPoll,
}

/// The controller on the plant's core or on its own.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum Placement {
    Same,
    Cross,
}

/// Idle, or one normal-priority CPU hog per core.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum Load {
    Idle,
    Stress,
}

impl Wake {
    pub const ALL: [Wake; 3] = [Wake::Waitset, Wake::Event, Wake::BusyPoll];

    pub fn name(self) -> &'static str {
        match self {
            Wake::Waitset => "waitset",
            Wake::Event => "event",
            Wake::BusyPoll => "busy_poll",
        }
    }

    pub fn mode(self) -> WakeMode {
        match self {
            Wake::Waitset => WakeMode::Waitset,
            Wake::Event => WakeMode::Event,
            Wake::BusyPoll => WakeMode::BusyPoll,
        }
    }
}

impl Placement {
    pub const ALL: [Placement; 2] = [Placement::Same, Placement::Cross];

    pub fn name(self) -> &'static str {
        match self {
            Placement::Same => "same",
            Placement::Cross => "cross",
        }
    }
}

impl Load {
    pub const ALL: [Load; 2] = [Load::Idle, Load::Stress];

    pub fn name(self) -> &'static str {
        match self {
            Load::Idle => "idle",
            Load::Stress => "stress",
        }
    }
}

/// Why busy_poll + same is never run.
pub const BUSY_POLL_SAME: &str =
    "a spinning SCHED_FIFO controller starves the plant on a shared core";

/// The cores of one variant's processes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cores {
    /// The plant, the ping and the timer.
    pub plant: i32,
    /// The controller and the pong.
    pub controller: i32,
    pub supervisor: i32,
}

/// One combination of wake mode, placement and load.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Spec {
    pub wake: Wake,
    pub placement: Placement,
    pub load: Load,
}

impl Spec {
    /// `waitset-same-idle`: the directory and bench.json key of its rounds.
    pub fn name(&self) -> String {
        format!(
            "{}-{}-{}",
            self.wake.name(),
            self.placement.name(),
            self.load.name()
        )
    }

    /// The plant on 0; the controller on 0 (same) or 1 (cross); the
    /// supervisor on the other core, or on the plant's when a
    /// busy-polling controller owns core 1.
    pub fn cores(&self) -> Cores {
        let (controller, supervisor) = match (self.placement, self.wake) {
            (Placement::Same, _) => (0, 1),
            (Placement::Cross, Wake::BusyPoll) => (1, 0),
            (Placement::Cross, _) => (1, 1),
        };
        Cores {
            plant: 0,
            controller,
            supervisor,
        }
    }

    /// A spinning SCHED_FIFO thread never yields: on a shared core the plant would never run.
    pub fn skip_reason(&self) -> Option<&'static str> {
        (self.wake == Wake::BusyPoll && self.placement == Placement::Same).then_some(BUSY_POLL_SAME)
    }

    /// As bench.json's `settings.variants` lists it.
    pub fn variant(&self) -> Variant {
        let c = self.cores();
        Variant {
            name: self.name(),
            wake: self.wake.name().into(),
            placement: self.placement.name().into(),
            load: self.load.name().into(),
            plant_core: c.plant,
            controller_core: c.controller,
            supervisor_core: c.supervisor,
        }
    }
}

/// The variants to run and those skipped: every one (load, then wake,
/// then placement) with `all`, else `one`.
pub fn matrix(all: bool, one: Spec) -> (Vec<Spec>, Vec<Skipped>) {
    if !all {
        return (vec![one], Vec::new());
    }
    let every = Load::ALL.into_iter().flat_map(|load| {
        Wake::ALL.into_iter().flat_map(move |wake| {
            Placement::ALL.into_iter().map(move |placement| Spec {
                wake,
                placement,
                load,
            })
        })
    });
    let (mut run, mut skipped) = (Vec::new(), Vec::new());
    for s in every {
        match s.skip_reason() {
            Some(reason) => skipped.push(Skipped {
                variant: s.name(),
                reason: reason.into(),
            }),
            None => run.push(s),
        }
    }
    (run, skipped)
}

/// Rounds alternate which side goes first, so that a drift of the machine
/// favours neither: the baselines in odd rounds, the trio in even ones.
pub fn trio_first(round: u32) -> bool {
    round.is_multiple_of(2)
}

/// The trio's `reference.dwell_after` for a run of `seconds`: the rest of
/// it after the dwell before and the motion, never less than the
/// config's, so that the trio always runs the paper's whole motion.
/// Rounded to µs so that the sum is the decimal a person expects.
pub fn trio_dwell_after(seconds: f64, dwell_before: f64, motion: f64, dwell_after: f64) -> f64 {
    micro((seconds - dwell_before - motion).max(dwell_after))
}

/// `x` rounded to 1e-6.
pub fn micro(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

/// The processes that compete with a benchmark at its FIFO priorities
/// (names as /proc/PID/comm keeps them, 15 characters).
const RIVALS: [&str; 5] = [
    "rrr-plant-sim",
    "rrr-controller",
    "rrr-supervisor",
    "rrr-bench-pingp",
    "rrr-bench-timer",
];

/// How many other trio or benchmark processes run on the machine now.
pub fn rival_processes() -> u64 {
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return 0;
    };
    dir.filter_map(Result::ok)
        .filter_map(|e| proc_text(&format!("{}/comm", e.path().display())))
        .filter(|c| RIVALS.contains(&c.as_str()))
        .count() as u64
}

/// The machine's CPU time so far, all CPUs, in clock ticks: (total,
/// steal), from the first line of /proc/stat. None where it cannot be read.
pub fn cpu_ticks() -> Option<(u64, u64)> {
    cpu_ticks_of(&proc_text("/proc/stat")?)
}

/// (total, steal) of a /proc/stat text: the `cpu` line's fields are user,
/// nice, system, idle, iowait, irq, softirq, steal, guest, guest_nice, and
/// guest time is already counted in user.
fn cpu_ticks_of(stat: &str) -> Option<(u64, u64)> {
    let line = stat.lines().find(|l| l.starts_with("cpu "))?;
    let f: Vec<u64> = line
        .split_whitespace()
        .skip(1)
        .take(8)
        .map(|x| x.parse().ok())
        .collect::<Option<_>>()?;
    (f.len() == 8).then(|| (f.iter().sum(), f[7]))
}

/// The share of CPU time the hypervisor stole between two [`cpu_ticks`]
/// readings, in percent (`vmstat`'s `st`).
pub fn steal_pct(before: Option<(u64, u64)>, after: Option<(u64, u64)>) -> Option<f64> {
    let ((t0, s0), (t1, s1)) = (before?, after?);
    let total = t1.checked_sub(t0).filter(|t| *t > 0)?;
    Some(((s1.saturating_sub(s0)) as f64 / total as f64 * 1000.0).round() / 10.0)
}

fn proc_text(path: &str) -> Option<String> {
    std::fs::read_to_string(path)
        .ok()
        .map(|s| s.trim().to_string())
}

/// The machine a benchmark ran on, read from /proc.
pub fn machine(fifo_permitted: bool, rivals: u64) -> Machine {
    let cpuinfo = proc_text("/proc/cpuinfo").unwrap_or_default();
    let cpu_model = cpuinfo
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map_or("unknown".to_string(), |(_, m)| m.trim().to_string());
    let cpus = match cpuinfo
        .lines()
        .filter(|l| l.starts_with("processor"))
        .count()
    {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    let int = |p: &str| proc_text(p).and_then(|s| s.parse().ok()).unwrap_or(-1);
    let load = proc_text("/proc/loadavg")
        .and_then(|s| s.split_whitespace().next().and_then(|x| x.parse().ok()))
        .unwrap_or(-1.0);
    Machine {
        cpu_model,
        cpus,
        kernel: proc_text("/proc/sys/kernel/osrelease").unwrap_or_default(),
        kernel_version: proc_text("/proc/sys/kernel/version").unwrap_or_default(),
        sched_fifo_permitted: fifo_permitted,
        sched_rt_runtime_us: int("/proc/sys/kernel/sched_rt_runtime_us"),
        sched_rt_period_us: int("/proc/sys/kernel/sched_rt_period_us"),
        loadavg_1m_at_end: load,
        other_rrr_processes_at_start: rivals,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steal_is_the_share_of_stolen_ticks_between_two_readings() {
        let a = cpu_ticks_of("cpu  100 0 50 800 0 0 0 50 0 0\ncpu0 1 2 3 4 5 6 7 8 9 10\n");
        let b = cpu_ticks_of("cpu  200 0 100 1500 0 0 0 200 30 0\n");
        assert_eq!(a, Some((1000, 50)));
        assert_eq!(b, Some((2000, 200)));
        assert_eq!(steal_pct(a, b), Some(15.0));
        assert_eq!(steal_pct(b, a), None, "time does not run back");
        assert_eq!(steal_pct(a, a), None, "no time passed");
        assert_eq!(cpu_ticks_of("cpu  1 2 3\n"), None, "a short line");
        assert!(cpu_ticks().is_some(), "this machine's /proc/stat");
    }

    #[test]
    fn all_runs_eleven_variants_and_skips_busy_poll_on_a_shared_core() {
        let one = Spec {
            wake: Wake::Event,
            placement: Placement::Cross,
            load: Load::Stress,
        };
        assert_eq!(matrix(false, one), (vec![one], vec![]));
        let (run, skipped) = matrix(true, one);
        assert_eq!(run.len(), 10);
        assert_eq!(run[0].name(), "waitset-same-idle");
        assert_eq!(run[9].name(), "busy_poll-cross-stress");
        let names: Vec<&str> = skipped.iter().map(|s| s.variant.as_str()).collect();
        assert_eq!(names, ["busy_poll-same-idle", "busy_poll-same-stress"]);
        assert_eq!(skipped[0].reason, BUSY_POLL_SAME);
    }

    #[test]
    fn cores_keep_a_spinning_controller_alone() {
        let c = |wake, placement| {
            let c = Spec {
                wake,
                placement,
                load: Load::Idle,
            }
            .cores();
            (c.plant, c.controller, c.supervisor)
        };
        assert_eq!(c(Wake::Waitset, Placement::Same), (0, 0, 1));
        assert_eq!(c(Wake::Event, Placement::Cross), (0, 1, 1));
        assert_eq!(c(Wake::BusyPoll, Placement::Cross), (0, 1, 0));
    }

    #[test]
    fn rounds_alternate_and_the_trio_runs_the_whole_motion() {
        assert_eq!(
            (1..=4).map(trio_first).collect::<Vec<_>>(),
            [false, true, false, true]
        );
        assert_eq!(trio_dwell_after(2.0, 0.5, 3.0, 1.0), 1.0);
        assert_eq!(trio_dwell_after(20.0, 0.5, 3.0, 1.0), 16.5);
        assert_eq!(trio_dwell_after(5.1, 0.5, 3.0, 1.0), 1.6);
    }
}
