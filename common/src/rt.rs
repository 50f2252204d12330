//! Real-time plumbing shared by the processes: the monotonic clock,
//! absolute-deadline sleep, SCHED_FIFO, core pinning, mlockall, and
//! termination signals. Nothing here allocates after set-up.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

use crate::config::RtConfig;

/// CLOCK_MONOTONIC in nanoseconds.
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer to a timespec; CLOCK_MONOTONIC always exists.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn timespec(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    }
}

/// This process's CPU time (user + system, every thread) \[s\], from
/// `getrusage(RUSAGE_SELF)`, and peak resident set \[KiB\], from
/// /proc/self/status's VmHWM. Not `ru_maxrss`: Linux carries that over
/// execve from the forked parent's memory, so a supervisor spawned by a
/// 128 MB test process reported 128 MB.
pub fn self_usage() -> (f64, u64) {
    // SAFETY: rusage is plain integers, for which zero is valid.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage only writes the struct it is given.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return (0.0, 0);
    }
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    let hwm = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|st| vm_hwm_kib(&st))
        .unwrap_or(u.ru_maxrss.max(0) as u64);
    (s(u.ru_utime) + s(u.ru_stime), hwm)
}

/// VmHWM of a /proc/<pid>/status text \[KiB\].
fn vm_hwm_kib(status: &str) -> Option<u64> {
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Sleep until the absolute CLOCK_MONOTONIC time `deadline_ns`
/// (clock_nanosleep with TIMER_ABSTIME: no drift). Returns false if a
/// termination signal arrived first.
#[inline]
pub fn sleep_until_ns(deadline_ns: u64) -> bool {
    let ts = timespec(deadline_ns);
    loop {
        // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if terminated() {
            return false;
        }
        if rc != libc::EINTR {
            return true;
        }
    }
}

/// Wait until `fd` is readable or CLOCK_MONOTONIC reaches `deadline_ns`
/// (ppoll: nanosecond timeout, no allocation). True when readable.
#[inline]
pub fn wait_readable_until(fd: i32, deadline_ns: u64) -> bool {
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    loop {
        let now = now_ns();
        let left = deadline_ns.saturating_sub(now);
        let ts = timespec(left);
        // SAFETY: one valid pollfd, valid timespec, no signal mask change.
        let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        if rc > 0 {
            return true;
        }
        if rc == 0 || terminated() || now_ns() >= deadline_ns {
            return false;
        }
    }
}

static TERMINATED: AtomicBool = AtomicBool::new(false);
static OPERATOR_STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_operator_stop(_: libc::c_int) {
    OPERATOR_STOP.store(true, Ordering::SeqCst);
}

/// SIGUSR1 is the operator's stop button (the supervisor's safe stop).
pub fn install_operator_stop_handler() {
    // SAFETY: the handler only stores to an atomic (async-signal-safe).
    unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_operator_stop as *const () as usize;
        libc::sigemptyset(&mut sa.sa_mask);
        sa.sa_flags = libc::SA_RESTART;
        libc::sigaction(libc::SIGUSR1, &sa, std::ptr::null_mut());
    }
}

/// Whether SIGUSR1 came since the last call.
pub fn take_operator_stop() -> bool {
    OPERATOR_STOP.swap(false, Ordering::SeqCst)
}
static SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_termination(sig: libc::c_int) {
    SIGNAL.store(sig, Ordering::SeqCst);
    TERMINATED.store(true, Ordering::SeqCst);
}

/// Route SIGINT and SIGTERM to a flag the loops poll. No SA_RESTART, so
/// blocking calls return EINTR and the loop sees the flag at once.
pub fn install_termination_handler() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: the handler only stores to atomics (async-signal-safe).
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_termination as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            sa.sa_flags = 0;
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

/// A file that outgrows RLIMIT_FSIZE raises SIGXFSZ, which kills by
/// default: ignored, the write fails with EFBIG instead and the writer
/// reports it (a full disk must not end the supervision).
pub fn ignore_file_size_signal() {
    // SAFETY: setting a signal's disposition to SIG_IGN has no preconditions.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
}

/// How a wait for a peer ended without it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unready {
    Terminated,
    TimedOut,
}

/// Poll `ready` every 250 µs until it holds, for at most `timeout` s;
/// SIGINT or SIGTERM end the wait early. For set-up, never the loop: a
/// trio's start chains several such waits (the plant's for the
/// controller, its ready signal and the supervisor), each of which found
/// its peer half a poll late on average.
pub fn wait_until(timeout: f64, mut ready: impl FnMut() -> bool) -> Result<(), Unready> {
    let start = now_ns();
    while !ready() {
        if terminated() {
            return Err(Unready::Terminated);
        }
        if now_ns() - start > (timeout * 1e9) as u64 {
            return Err(Unready::TimedOut);
        }
        std::thread::sleep(std::time::Duration::from_micros(250));
    }
    Ok(())
}

/// [`wait_until`] for `what`, with the one-line error naming `setting`,
/// the config key or flag that sets `timeout`.
pub fn wait_for(
    what: &str,
    timeout: f64,
    setting: &str,
    ready: impl FnMut() -> bool,
) -> Result<(), String> {
    wait_until(timeout, ready).map_err(|e| match e {
        Unready::Terminated => format!("terminated while waiting for {what}"),
        Unready::TimedOut => format!("no {what} within {timeout} s ({setting})"),
    })
}

/// Busy-wait until `t_ns`: an injected stall or transport delay must hold
/// the CPU like real work would, not sleep.
#[inline]
pub fn spin_until(t_ns: u64) {
    while now_ns() < t_ns {
        std::hint::spin_loop();
    }
}

/// How long a lockstep loop yields for its input before it sleeps on the
/// peer's event: ten times the plant's longest step here, so that a peer
/// on the same core always answers within it, and a peer placed on
/// another core costs a bounded spin, not a stall.
pub const LOCKSTEP_YIELD_NS: u64 = 200_000;

/// Lockstep's hand-over between the two loops on one core: until `ready`
/// or `deadline_ns`, give the core to whoever else is runnable there
/// (sched_yield), which is the peer computing our input. A round trip
/// costs about 3.7 µs this way on this 2-vCPU VM, against about 30 µs for
/// two event wake-ups. Past the deadline (a peer on another core, or
/// gone) the caller sleeps on its event as before. Allocation-free.
#[inline]
pub fn yield_until(deadline_ns: u64, mut ready: impl FnMut() -> bool) -> bool {
    loop {
        if ready() {
            return true;
        }
        if now_ns() >= deadline_ns || terminated() {
            return false;
        }
        // SAFETY: no arguments; it cannot fail on Linux.
        unsafe { libc::sched_yield() };
    }
}

#[inline]
pub fn terminated() -> bool {
    TERMINATED.load(Ordering::Relaxed)
}

/// The signal that requested termination, if any ("SIGINT"/"SIGTERM").
pub fn termination_signal() -> Option<&'static str> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s if s == libc::SIGINT => Some("SIGINT"),
        s if s == libc::SIGTERM => Some("SIGTERM"),
        _ => Some("signal"),
    }
}

/// Send `sig` to process `pid` (a negative pid: its process group), as
/// kill(2); false if the kernel refused. Tests and the lab use it on their
/// own children, so that no other crate needs `unsafe`.
pub fn send_signal(pid: i32, sig: i32) -> bool {
    // SAFETY: kill(2) takes plain integers and touches no memory of ours.
    unsafe { libc::kill(pid, sig) == 0 }
}

/// What real-time set-up achieved; the warnings were printed once.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RtStatus {
    pub pinned_core: Option<usize>,
    pub fifo_priority: Option<u8>,
    pub memory_locked: bool,
    pub warnings: Vec<String>,
}

/// Pin the calling thread, raise it to SCHED_FIFO, lock and prefault
/// memory, as `cfg` asks. Where the OS refuses, print one warning and go on.
pub fn setup(program: &str, cfg: &RtConfig) -> RtStatus {
    let mut st = RtStatus::default();
    if cfg.core >= 0 {
        let core = cfg.core as usize;
        let ids = core_affinity::get_core_ids().unwrap_or_default();
        match ids.into_iter().find(|c| c.id == core) {
            Some(id) if core_affinity::set_for_current(id) => st.pinned_core = Some(core),
            _ => st
                .warnings
                .push(format!("cannot pin to core {core}: running unpinned")),
        }
    }
    if cfg.fifo_priority > 0 {
        let prio = cfg.fifo_priority.clamp(1, 99) as u8;
        match set_fifo(prio) {
            Ok(()) => st.fifo_priority = Some(prio),
            Err(e) => st.warnings.push(format!(
                "SCHED_FIFO {prio} not permitted ({e}): running with normal scheduling"
            )),
        }
    }
    if cfg.mlockall {
        // SAFETY: plain syscall.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc == 0 {
            st.memory_locked = true;
            prefault_stack();
            crate::alloc::prefault_pool();
        } else {
            st.warnings.push(format!(
                "mlockall failed ({}): memory may page",
                std::io::Error::last_os_error()
            ));
        }
    }
    for w in &st.warnings {
        eprintln!("{program}: warning: {w}");
    }
    st
}

/// [`setup`] for a loop (plant or controller) in `mode`. Lockstep runs off
/// the clock, with no deadline for a page fault to break: memory stays
/// unlocked there. mlockall would populate every iceoryx2 segment mapped so
/// far (11 MB, mostly telemetry buffers the run never fills), 7 ms of each
/// loop's start on the core both share, before k = 0.
///
/// Nor does lockstep run the loops SCHED_FIFO: they hand the core to each
/// other by [`yield_until`], which yields only to equals, and a FIFO
/// controller above the plant would spin its whole yield budget away each
/// sample. Under normal scheduling the hand-over also costs half as much
/// (3.7 µs a round trip here, against 8.2 µs between two FIFO equals).
pub fn setup_loop(program: &str, cfg: &RtConfig, mode: crate::config::ClockMode) -> RtStatus {
    let mut cfg = cfg.clone();
    let realtime = mode == crate::config::ClockMode::Realtime;
    cfg.mlockall &= realtime;
    if !realtime {
        cfg.fifo_priority = 0;
    }
    setup(program, &cfg)
}

fn set_fifo(prio: u8) -> Result<(), String> {
    use thread_priority::unix::{
        set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy,
        ThreadSchedulePolicy,
    };
    use thread_priority::{ThreadPriority, ThreadPriorityValue};
    ThreadPriorityValue::try_from(prio)
        .map_err(|e| format!("{e:?}"))
        .and_then(|v| {
            set_thread_priority_and_policy(
                thread_native_id(),
                ThreadPriority::Crossplatform(v),
                ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
            )
            .map_err(|e| format!("{e:?}"))
        })
}

/// A loop's best-effort thread: off the loop's core (in lockstep the loop
/// and its peer keep that core busy), at normal priority. Not SCHED_FIFO:
/// in lockstep a sidecar is woken faster than it parks, and a FIFO thread
/// that never blocks starves its equals and the supervisor on that core.
/// Silent where refused: the loop's own set-up already warned.
pub fn setup_sidecar(loop_cfg: &RtConfig) {
    sidecar_priority();
    sidecar_core(loop_cfg);
}

/// Normal scheduling, whatever the spawning thread had: a FIFO sidecar
/// woken faster than it parks starves its peers (see sidecar.rs).
pub fn sidecar_priority() {
    let normal = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain syscall on the calling thread with a valid parameter.
    unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &normal) };
}

/// Off the loop's core, where [`setup_sidecar`] puts a sidecar.
pub fn sidecar_core(loop_cfg: &RtConfig) {
    let ids = core_affinity::get_core_ids().unwrap_or_default();
    if loop_cfg.core >= 0 {
        if let Some(other) = ids.into_iter().find(|c| c.id != loop_cfg.core as usize) {
            core_affinity::set_for_current(other);
        }
    }
}

/// Touch 512 KiB of stack so the loop never page-faults on it.
#[inline(never)]
fn prefault_stack() {
    let mut buf = [0u8; 512 * 1024];
    for i in (0..buf.len()).step_by(4096) {
        // SAFETY: in-bounds volatile write, keeps the page from being optimised away.
        unsafe { std::ptr::write_volatile(&mut buf[i], 1) };
    }
    std::hint::black_box(&buf);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_rss_is_this_processs_vm_hwm() {
        let st = "Name:\trrr\nVmPeak:\t  200000 kB\nVmHWM:\t   12544 kB\nVmRSS:\t   12000 kB\n";
        assert_eq!(vm_hwm_kib(st), Some(12544));
        assert_eq!(vm_hwm_kib("Name:\trrr\n"), None);
        let (_, hwm) = self_usage();
        assert!(hwm > 0, "this process has a resident set");
    }
}
