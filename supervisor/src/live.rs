//! The live view: a ratatui dashboard at about 10 Hz on a terminal, or one
//! plain status line per second when stdout is not one. It runs in the
//! supervisor, outside the control path, and never waits on the terminal:
//! the loop fills one of two preallocated frames (the last 5 s of samples
//! from a fixed ring, decimated to the charts' width) and hands it to a
//! drawing thread. A slow or stalled terminal costs frames, not loop time.

use std::io::{IsTerminal, Stdout, Write};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ratatui::backend::CrosstermBackend;
use ratatui::crossterm::{cursor, execute, terminal};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{
    Axis, Block, Borders, Chart, Dataset, GraphType, Paragraph, Row, Table, Wrap,
};
use ratatui::Terminal;

use rrr_common::config::ClockMode;
use rrr_common::msg::FLAG_DEADLINE_MISS;
use rrr_common::rt;
use rrr_common::run_report::{ControllerDetected, PeerState};
use rrr_common::trajectory_csv::TrajectoryRow;

use crate::{Monitor, Record};

/// Where the run stands, as the dashboard says it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunState {
    WaitingForPeers,
    Running,
    SafeStopped,
    Finished,
    PlantDead,
    /// Ended otherwise (terminated, plant aborted).
    Stopped,
}

impl std::fmt::Display for RunState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RunState::WaitingForPeers => "waiting for peers",
            RunState::Running => "running",
            RunState::SafeStopped => "safe-stopped",
            RunState::Finished => "finished",
            RunState::PlantDead => "plant dead",
            RunState::Stopped => "stopped",
        })
    }
}

/// What the dashboard says about the run and the processes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LiveState {
    pub run: RunState,
    pub plant: PeerState,
    pub controller: PeerState,
}

impl Default for LiveState {
    fn default() -> Self {
        Self {
            run: RunState::WaitingForPeers,
            plant: PeerState::Waiting,
            controller: PeerState::Waiting,
        }
    }
}

/// The charts span this much run time.
const WINDOW_S: f64 = 5.0;
/// Ring slots at most: 5 s down to Ts = 0.25 ms; a shorter Ts spans less.
const RING_MAX: usize = 20_000;
/// Decimation buckets per chart at most: two per column (braille dots).
const MAX_BUCKETS: usize = 800;
/// Frames between the loop and the drawer: one being drawn, one filled.
const FRAMES: usize = 2;
const TTY_PERIOD_NS: u64 = 100_000_000;
const LINE_PERIOD_NS: u64 = 1_000_000_000;
/// A full repaint at least this often, and on every change of state: the
/// supervisor's own stderr lines land on the same terminal.
const REPAINT_NS: u64 = 5_000_000_000;
const JOINT_COLORS: [Color; 3] = [Color::Cyan, Color::Yellow, Color::Magenta];

/// One joined sample, as the charts need it.
#[derive(Clone, Copy, Debug, Default)]
struct Sample {
    k: u64,
    /// e = q − q_r (eq. 6) [rad].
    e: [f32; 3],
    /// |s_i| / s_bound,i: below 1 inside S^rs (eq. 19a); NaN if unanswered.
    s_ratio: [f32; 3],
    /// NaN in lockstep, which has no clock to be late against.
    late_us: f32,
    miss: bool,
}

/// The last `slots.len()` samples, oldest overwritten: allocated once, so
/// the view's memory does not grow with the run.
struct Ring {
    slots: Box<[Sample]>,
    next: usize,
    len: usize,
}

impl Ring {
    fn new(n: usize) -> Self {
        Self {
            slots: vec![Sample::default(); n].into_boxed_slice(),
            next: 0,
            len: 0,
        }
    }

    fn push(&mut self, s: Sample) {
        let cap = self.slots.len();
        if cap == 0 {
            return;
        }
        self.slots[self.next] = s;
        self.next = (self.next + 1) % cap;
        self.len = (self.len + 1).min(cap);
    }

    /// Oldest first.
    fn iter(&self) -> impl Iterator<Item = &Sample> {
        let cap = self.slots.len().max(1);
        let start = (self.next + cap - self.len) % cap;
        (0..self.len).map(move |i| &self.slots[(start + i) % cap])
    }

    fn last(&self) -> Option<&Sample> {
        let cap = self.slots.len();
        (self.len > 0).then(|| &self.slots[(self.next + cap - 1) % cap])
    }
}

/// One series' running min and max within its current bucket. Each bucket
/// keeps both, in the order they came: a spike survives decimation.
#[derive(Clone, Copy, Default)]
struct Envelope {
    b: usize,
    x: f64,
    n: u32,
    lo: (usize, f64),
    hi: (usize, f64),
}

impl Envelope {
    fn add(&mut self, b: usize, x: f64, i: usize, v: f64, out: &mut Vec<(f64, f64)>) {
        if self.n > 0 && b != self.b {
            self.flush(out);
        }
        if !v.is_finite() {
            return;
        }
        if self.n == 0 {
            *self = Self {
                b,
                x,
                n: 1,
                lo: (i, v),
                hi: (i, v),
            };
            return;
        }
        self.n += 1;
        if v < self.lo.1 {
            self.lo = (i, v);
        }
        if v > self.hi.1 {
            self.hi = (i, v);
        }
    }

    fn flush(&mut self, out: &mut Vec<(f64, f64)>) {
        if self.n == 0 {
            return;
        }
        let (a, b) = if self.lo.0 <= self.hi.0 {
            (self.lo, self.hi)
        } else {
            (self.hi, self.lo)
        };
        out.push((self.x, a.1));
        if b.0 != a.0 {
            out.push((self.x, b.1));
        }
        self.n = 0;
    }
}

/// The latest values per joint.
#[derive(Clone, Copy, Debug)]
struct JointNow {
    e: f64,
    e_bar: f64,
    tau: f64,
    s_ratio: f64,
}

const JOINT_NAN: JointNow = JointNow {
    e: f64::NAN,
    e_bar: f64::NAN,
    tau: f64::NAN,
    s_ratio: f64::NAN,
};

fn joints(mon: &Monitor) -> [JointNow; 3] {
    let (row, c) = (mon.last_row, mon.last_ctrl);
    core::array::from_fn(|i| JointNow {
        e: row.map_or(f64::NAN, |r| r.e()[i]),
        e_bar: c.map_or(f64::NAN, |c| c.signals.e_bar[i]),
        tau: row.map_or(f64::NAN, |r| r.tau_applied[i]),
        s_ratio: c.map_or(f64::NAN, |c| c.signals.s[i].abs() / c.signals.s_bound[i]),
    })
}

fn us(h: &crate::Latency, q: f64) -> f64 {
    if h.0.is_empty() {
        f64::NAN
    } else {
        h.0.value_at_quantile(q) as f64 / 1000.0
    }
}

/// The monitor's fault counters (the report's `faults` and misses).
#[derive(Clone, Copy, Debug, Default)]
struct Counters {
    lost_telemetry: u64,
    dropped_samples: u64,
    dropped_commands: u64,
    rejected_commands: u64,
    late_commands: u64,
    deadline_misses: u64,
    longest_miss_run: u64,
    unsupervised_ticks: u64,
    watchdog_brake_k: Option<u64>,
    controlled_stop_k: Option<u64>,
}

/// Everything one screen shows: filled by the loop, drawn by the drawer,
/// then handed back for reuse (its buffers are allocated once).
struct Frame {
    /// The last frame of the run: printed even within a second of the last line.
    force: bool,
    /// Since the supervisor started [ns]; `since`s count on this clock too.
    up_ns: u64,
    pid: u32,
    /// Bumped on every change of state: a full repaint.
    epoch: u64,
    run: (RunState, u64),
    plant: (PeerState, u64),
    controller: (PeerState, u64),
    mode: &'static str,
    law: &'static str,
    realtime: bool,
    k_done: u64,
    samples: u64,
    ts: f64,
    last_plant_k: Option<u64>,
    last_controller_k: Option<u64>,
    joints: [JointNow; 3],
    lateness: [f64; 3],
    rtt: [f64; 3],
    counters: Counters,
    safe_stop: Option<(u64, Option<usize>)>,
    reason: String,
    detected: Option<ControllerDetected>,
    /// The charts: their run-time span [s] and decimated points.
    x: [f64; 2],
    e: [Vec<(f64, f64)>; 3],
    s: [Vec<(f64, f64)>; 3],
    late: Vec<(f64, f64)>,
    miss: Vec<(f64, f64)>,
}

impl Frame {
    fn new() -> Self {
        let pts = || Vec::with_capacity(2 * MAX_BUCKETS);
        Self {
            force: false,
            up_ns: 0,
            pid: std::process::id(),
            epoch: 0,
            run: (RunState::WaitingForPeers, 0),
            plant: (PeerState::Waiting, 0),
            controller: (PeerState::Waiting, 0),
            mode: "",
            law: "",
            realtime: false,
            k_done: 0,
            samples: 0,
            ts: 0.0,
            last_plant_k: None,
            last_controller_k: None,
            joints: [JOINT_NAN; 3],
            lateness: [f64::NAN; 3],
            rtt: [f64::NAN; 3],
            counters: Counters::default(),
            safe_stop: None,
            reason: String::with_capacity(256),
            detected: None,
            x: [0.0, WINDOW_S],
            e: core::array::from_fn(|_| pts()),
            s: core::array::from_fn(|_| pts()),
            late: pts(),
            miss: Vec::with_capacity(MAX_BUCKETS),
        }
    }
}

/// Decimate the ring's last `WINDOW_S` (or less: what the ring holds) into
/// `buckets` columns per chart.
fn decimate(ring: &Ring, ts: f64, buckets: usize, f: &mut Frame) {
    let buckets = buckets.clamp(1, MAX_BUCKETS);
    let span = (ring.slots.len() as f64 * ts).min(WINDOW_S);
    let t_last = ring.last().map_or(0.0, |s| s.k as f64 * ts);
    let x1 = t_last.max(span);
    let x0 = x1 - span;
    f.x = [x0, x1];
    for v in f.e.iter_mut().chain(f.s.iter_mut()) {
        v.clear();
    }
    f.late.clear();
    f.miss.clear();
    if span.is_nan() || span <= 0.0 {
        return;
    }
    let w = span / buckets as f64;
    let mut env = [Envelope::default(); 7];
    let mut miss_bucket = None;
    for (i, s) in ring.iter().enumerate() {
        let t = s.k as f64 * ts;
        if t < x0 {
            continue;
        }
        let b = (((t - x0) / w) as usize).min(buckets - 1);
        let x = x0 + (b as f64 + 0.5) * w;
        for j in 0..3 {
            env[j].add(b, x, i, s.e[j] as f64, &mut f.e[j]);
            env[3 + j].add(b, x, i, s.s_ratio[j] as f64, &mut f.s[j]);
        }
        env[6].add(b, x, i, s.late_us as f64, &mut f.late);
        if s.miss && miss_bucket != Some(b) {
            f.miss.push((x, 0.0));
            miss_bucket = Some(b);
        }
    }
    for j in 0..3 {
        env[j].flush(&mut f.e[j]);
        env[3 + j].flush(&mut f.s[j]);
    }
    env[6].flush(&mut f.late);
}

/// A state and since when it holds (ns after the supervisor started).
fn track<S: PartialEq + Copy>(held: &mut (S, u64), now: S, t: u64, epoch: &mut u64) {
    if held.0 != now {
        *held = (now, t);
        *epoch += 1;
    }
}

pub struct LiveView {
    enabled: bool,
    tty: bool,
    start_ns: u64,
    last_ns: Option<u64>,
    ts: f64,
    ring: Ring,
    run: (RunState, u64),
    plant: (PeerState, u64),
    controller: (PeerState, u64),
    stopped: (bool, u64),
    epoch: u64,
    frames: Option<SyncSender<Box<Frame>>>,
    free: Option<Receiver<Box<Frame>>>,
    columns: Arc<AtomicUsize>,
    drawer: Option<JoinHandle<()>>,
}

impl LiveView {
    /// `enabled`: `--live` was given; `ts` sizes the ring (5 s of samples).
    /// On a terminal it takes the alternate screen (no raw mode, so Ctrl-C
    /// still sends SIGINT).
    pub fn new(enabled: bool, ts: f64) -> Self {
        let mut v = Self {
            enabled: false,
            tty: false,
            start_ns: rt::now_ns(),
            last_ns: None,
            ts,
            ring: Ring::new(0),
            run: (RunState::WaitingForPeers, 0),
            plant: (PeerState::Waiting, 0),
            controller: (PeerState::Waiting, 0),
            stopped: (false, 0),
            epoch: 0,
            frames: None,
            free: None,
            columns: Arc::new(AtomicUsize::new(1)),
            drawer: None,
        };
        if !enabled {
            return v;
        }
        v.tty = std::io::stdout().is_terminal();
        if v.tty {
            let slots = if ts > 0.0 {
                (WINDOW_S / ts).ceil().min(RING_MAX as f64) as usize
            } else {
                RING_MAX
            };
            v.ring = Ring::new(slots.max(1));
            let width = terminal::size().map_or(120, |(w, _)| w);
            v.columns.store(chart_buckets(width / 3), Ordering::Relaxed);
        }
        let (tx, rx) = mpsc::sync_channel::<Box<Frame>>(FRAMES);
        let (free_tx, free_rx) = mpsc::sync_channel::<Box<Frame>>(FRAMES);
        for _ in 0..FRAMES {
            let _ = free_tx.try_send(Box::new(Frame::new()));
        }
        let (tty, columns) = (v.tty, v.columns.clone());
        match std::thread::Builder::new()
            .name("live-view".into())
            .spawn(move || drawer(tty, rx, free_tx, columns))
        {
            Ok(h) => {
                v.drawer = Some(h);
                v.frames = Some(tx);
                v.free = Some(free_rx);
                v.enabled = true;
            }
            Err(e) => eprintln!("{}: no live view: {e}", crate::process::PROGRAM),
        }
        v
    }

    /// Take the charts' samples from the rows the monitor joined since the
    /// last drain (before the recorder takes them).
    pub fn observe(&mut self, mon: &Monitor) {
        if !self.enabled || !self.tty {
            return;
        }
        let realtime = mon.mode == ClockMode::Realtime;
        for r in &mon.out {
            let Record::Row { plant, ctrl } = r else {
                continue;
            };
            let e = TrajectoryRow::from_telemetry(plant, ctrl.as_ref(), mon.ts).e();
            let s_ratio = ctrl.as_ref().map_or([f32::NAN; 3], |c| {
                core::array::from_fn(|i| (c.signals.s[i].abs() / c.signals.s_bound[i]) as f32)
            });
            self.ring.push(Sample {
                k: plant.k,
                e: e.map(|v| v as f32),
                s_ratio,
                late_us: if realtime {
                    plant.tick_lateness_ns as f32 / 1e3
                } else {
                    f32::NAN
                },
                miss: plant.flags & FLAG_DEADLINE_MISS != 0,
            });
        }
    }

    /// Redraw if due: every 100 ms on a terminal, every second as a line.
    /// Never waits for the drawer, except for the last frame (`force`).
    pub fn update(&mut self, mon: &Monitor, st: &LiveState, now_ns: u64, force: bool) {
        if !self.enabled {
            return;
        }
        let t = now_ns.saturating_sub(self.start_ns);
        track(&mut self.run, st.run, t, &mut self.epoch);
        track(&mut self.plant, st.plant, t, &mut self.epoch);
        track(&mut self.controller, st.controller, t, &mut self.epoch);
        let stopped = mon.faults.safe_stop.is_some();
        track(&mut self.stopped, stopped, t, &mut self.epoch);
        let period = if self.tty {
            TTY_PERIOD_NS
        } else {
            LINE_PERIOD_NS
        };
        if !force
            && self
                .last_ns
                .is_some_and(|l| now_ns.saturating_sub(l) < period)
        {
            return;
        }
        let Some(free) = self.free.as_ref() else {
            return;
        };
        let frame = if force {
            free.recv_timeout(Duration::from_millis(500)).ok()
        } else {
            free.try_recv().ok()
        };
        // None: the drawer is behind (a slow terminal); skip this frame.
        let Some(mut f) = frame else {
            return;
        };
        self.last_ns = Some(now_ns);
        self.fill(&mut f, mon, t, force);
        if let Some(tx) = self.frames.as_ref() {
            let _ = tx.try_send(f);
        }
    }

    fn fill(&self, f: &mut Frame, mon: &Monitor, up_ns: u64, force: bool) {
        f.force = force;
        f.up_ns = up_ns;
        f.epoch = self.epoch;
        (f.run, f.plant, f.controller) = (self.run, self.plant, self.controller);
        f.mode = mon.mode.name();
        f.law = mon.law;
        f.realtime = mon.mode == ClockMode::Realtime;
        f.k_done = mon.last_plant_k.map_or(0, |k| k + 1);
        f.samples = mon.samples;
        f.ts = mon.ts;
        f.last_plant_k = mon.last_plant_k;
        f.last_controller_k = mon.last_controller_k;
        f.joints = joints(mon);
        let t = &mon.timing;
        f.lateness = [0.5, 0.99, 1.0].map(|q| us(&t.tick_lateness, q));
        f.rtt = [0.5, 0.99, 1.0].map(|q| us(&t.rtt, q));
        let fl = &mon.faults;
        f.counters = Counters {
            lost_telemetry: fl.lost_plant_telemetry + fl.lost_controller_telemetry,
            dropped_samples: fl.dropped_samples,
            dropped_commands: fl.dropped_commands,
            rejected_commands: fl.rejected_commands,
            late_commands: mon.late_commands,
            deadline_misses: mon.deadline_misses,
            longest_miss_run: mon.longest_miss_run,
            unsupervised_ticks: fl.unsupervised_ticks,
            watchdog_brake_k: fl.watchdog_brake_k,
            controlled_stop_k: fl.controlled_stop_k,
        };
        f.reason.clear();
        f.safe_stop = fl.safe_stop.as_ref().map(|s| (s.k, s.joint));
        if let Some(s) = &fl.safe_stop {
            f.reason.push_str(&s.reason);
        }
        f.detected = fl.controller_detected.clone();
        if self.tty {
            let buckets = self.columns.load(Ordering::Relaxed);
            decimate(&self.ring, self.ts, buckets, f);
        }
    }

    /// Give the terminal back: the drawer draws what it holds and leaves
    /// the alternate screen. A terminal stalled for a second is left as is.
    pub fn finish(&mut self) {
        self.enabled = false;
        self.frames = None;
        self.free = None;
        if let Some(h) = self.drawer.take() {
            let deadline = Instant::now() + Duration::from_secs(1);
            while !h.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(2));
            }
            if h.is_finished() {
                let _ = h.join();
            }
        }
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.finish();
    }
}

/// The alternate screen, left when dropped (also on a panic in drawing).
struct Screen {
    term: Terminal<CrosstermBackend<Stdout>>,
}

impl Screen {
    fn open() -> Option<Self> {
        let mut out = std::io::stdout();
        execute!(out, terminal::EnterAlternateScreen, cursor::Hide).ok()?;
        match Terminal::new(CrosstermBackend::new(std::io::stdout())) {
            Ok(term) => Some(Self { term }),
            Err(_) => {
                let _ = execute!(out, cursor::Show, terminal::LeaveAlternateScreen);
                None
            }
        }
    }
}

impl Drop for Screen {
    fn drop(&mut self) {
        let _ = execute!(
            std::io::stdout(),
            cursor::Show,
            terminal::LeaveAlternateScreen
        );
    }
}

/// The drawing thread: draws (or prints) each frame it gets and hands it
/// back, until the view closes its channel.
fn drawer(
    tty: bool,
    frames: Receiver<Box<Frame>>,
    free: SyncSender<Box<Frame>>,
    columns: Arc<AtomicUsize>,
) {
    let mut screen = if tty { Screen::open() } else { None };
    let mut last_line: Option<u64> = None;
    let mut painted: Option<(u64, u64)> = None;
    while let Ok(f) = frames.recv() {
        match screen.as_mut() {
            Some(s) => {
                let repaint = painted
                    .is_none_or(|(e, t)| e != f.epoch || f.up_ns.saturating_sub(t) >= REPAINT_NS);
                if repaint {
                    let _ = s.term.clear();
                    painted = Some((f.epoch, f.up_ns));
                }
                let _ = s.term.draw(|fr| {
                    let cols = draw(fr, &f);
                    columns.store(cols, Ordering::Relaxed);
                });
            }
            None => {
                if f.force || last_line.is_none_or(|t| f.up_ns.saturating_sub(t) >= LINE_PERIOD_NS)
                {
                    last_line = Some(f.up_ns);
                    let mut out = std::io::stdout().lock();
                    let _ = writeln!(out, "{}", status_line(&f));
                    let _ = out.flush();
                }
            }
        }
        let _ = free.try_send(f);
    }
}

/// HH:MM:SS.d of the supervisor's clock.
fn clock(ns: u64) -> String {
    let ds = ns / 100_000_000;
    format!(
        "{:02}:{:02}:{:02}.{}",
        ds / 36_000,
        ds / 600 % 60,
        ds / 10 % 60,
        ds % 10
    )
}

fn since(held: (impl std::fmt::Display, u64), up_ns: u64) -> String {
    format!(
        "{} since {} (for {:.1} s)",
        held.0,
        clock(held.1),
        up_ns.saturating_sub(held.1) as f64 / 1e9
    )
}

/// The non-terminal form: one line with the run, the processes, the joints,
/// the timing and, once they happen, the safe stop and the faults.
fn status_line(f: &Frame) -> String {
    let mut s = format!(
        "[live] {} k {}/{} | plant {} controller {}",
        f.run.0,
        f.k_done,
        f.samples,
        since(f.plant, f.up_ns),
        since(f.controller, f.up_ns)
    );
    for (i, j) in f.joints.iter().enumerate() {
        s.push_str(&format!(
            " | joint {} e {:+.2e} ebar {:+.2e} tau {:+.2} |s|/s_bound {:.2}{}",
            i + 1,
            j.e,
            j.e_bar,
            j.tau,
            j.s_ratio,
            if j.s_ratio >= 1.0 { " OUT" } else { "" }
        ));
    }
    let [l50, l99, lmax] = f.lateness;
    let [r50, r99, rmax] = f.rtt;
    s.push_str(&format!(
        " | lateness p50/p99/max {l50:.1}/{l99:.1}/{lmax:.1} us | rtt p50/p99/max {r50:.1}/{r99:.1}/{rmax:.1} us | misses {}",
        f.counters.deadline_misses
    ));
    if let Some((k, joint)) = f.safe_stop {
        s.push_str(&format!(
            " | SAFE STOP at k {k}{}: {}",
            on_joint(joint),
            f.reason
        ));
    }
    let nonzero: Vec<String> = counters(&f.counters)
        .iter()
        .filter(|(_, v, hot)| *hot && !v.is_empty())
        .map(|(name, v, _)| format!("{name} {v}"))
        .collect();
    if !nonzero.is_empty() {
        s.push_str(&format!(" | faults: {}", nonzero.join(", ")));
    }
    s
}

fn on_joint(joint: Option<usize>) -> String {
    joint.map_or(String::new(), |j| format!(" (joint {})", j + 1))
}

/// Name, value and whether it is nonzero (highlighted), in display order.
fn counters(c: &Counters) -> [(&'static str, String, bool); 10] {
    let n = |v: u64| (v.to_string(), v > 0);
    let at = |k: Option<u64>| k.map_or(("-".into(), false), |k| (k.to_string(), true));
    let rows = [
        ("lost telemetry", n(c.lost_telemetry)),
        ("dropped samples", n(c.dropped_samples)),
        ("dropped commands", n(c.dropped_commands)),
        ("rejected commands", n(c.rejected_commands)),
        ("late commands", n(c.late_commands)),
        ("deadline misses", n(c.deadline_misses)),
        ("longest miss run", n(c.longest_miss_run)),
        ("unsupervised ticks", n(c.unsupervised_ticks)),
        ("watchdog brake k", at(c.watchdog_brake_k)),
        ("controlled stop k", at(c.controlled_stop_k)),
    ];
    rows.map(|(name, (v, hot))| (name, v, hot))
}

fn peer_color(s: PeerState) -> Color {
    match s {
        PeerState::Alive | PeerState::Finished | PeerState::EndOfRun => Color::Green,
        PeerState::Waiting | PeerState::Unknown => Color::Yellow,
        PeerState::Hung | PeerState::Dead | PeerState::Aborted => Color::Red,
    }
}

fn run_color(s: RunState) -> Color {
    match s {
        RunState::Running | RunState::Finished => Color::Green,
        RunState::WaitingForPeers => Color::Yellow,
        RunState::SafeStopped | RunState::PlantDead | RunState::Stopped => Color::Red,
    }
}

/// A panel of the dashboard: a bordered block with a title.
fn framed<'a>(title: impl Into<Line<'a>>) -> Block<'a> {
    Block::default().borders(Borders::ALL).title(title)
}

fn bold(c: Color) -> Style {
    Style::default().fg(c).add_modifier(Modifier::BOLD)
}

/// Draw one frame; returns the buckets a chart's plot has room for (the
/// next frame's decimation).
fn draw(fr: &mut ratatui::Frame, f: &Frame) -> usize {
    let area = fr.area();
    let wide = area.width >= 110;
    let rows = Layout::vertical([
        Constraint::Length(4),
        Constraint::Length(if wide { 6 } else { 11 }),
        Constraint::Min(8),
        Constraint::Length(if wide { 5 } else { 7 }),
    ])
    .split(area);
    draw_header(fr, f, rows[0]);
    let top = if wide {
        Layout::horizontal([Constraint::Length(57), Constraint::Min(0)]).split(rows[1])
    } else {
        Layout::vertical([Constraint::Length(6), Constraint::Length(5)]).split(rows[1])
    };
    draw_joints(fr, f, top[0]);
    draw_processes(fr, f, top[1]);
    let charts = Layout::horizontal([Constraint::Ratio(1, 3); 3]).split(rows[2]);
    draw_charts(fr, f, [charts[0], charts[1], charts[2]]);
    draw_faults(fr, f, rows[3]);
    chart_buckets(charts[0].width)
}

/// A chart `width` wide has about `width` − 11 plot columns (borders and
/// y labels off), two braille dots each.
fn chart_buckets(width: u16) -> usize {
    2 * (width as usize).saturating_sub(11).max(1)
}

fn draw_header(fr: &mut ratatui::Frame, f: &Frame, area: Rect) {
    let (run, run_since) = f.run;
    let lines = vec![
        Line::from(vec![
            Span::styled(format!(" {run} "), bold(run_color(run))),
            Span::raw(format!(
                " since {}   {} {}   k {}/{}   t {:.3} s   Ts {} s   up {}",
                clock(run_since),
                f.mode,
                f.law,
                f.k_done,
                f.samples,
                f.k_done as f64 * f.ts,
                f.ts,
                clock(f.up_ns)
            )),
        ]),
        Line::from(format!(
            " tick lateness p50 {:.1} p99 {:.1} max {:.1} us   round trip p50 {:.1} p99 {:.1} max {:.1} us",
            f.lateness[0], f.lateness[1], f.lateness[2], f.rtt[0], f.rtt[1], f.rtt[2]
        )),
    ];
    fr.render_widget(
        Paragraph::new(lines).block(framed(" rrr supervisor ")),
        area,
    );
}

fn draw_joints(fr: &mut ratatui::Frame, f: &Frame, area: Rect) {
    let rows = f.joints.iter().enumerate().map(|(i, j)| {
        Row::new(vec![
            format!("joint {}", i + 1),
            format!("{:+.3e}", j.e),
            format!("{:+.3e}", j.e_bar),
            format!("{:+8.3}", j.tau),
            format!("{:.3}", j.s_ratio),
        ])
        .style(Style::default().fg(if j.s_ratio >= 1.0 {
            Color::Red
        } else {
            Color::Reset
        }))
    });
    let table = Table::new(
        rows,
        [
            Constraint::Length(8),
            Constraint::Length(11),
            Constraint::Length(11),
            Constraint::Length(9),
            Constraint::Length(11),
        ],
    )
    .header(
        Row::new(vec!["", "e [rad]", "ē [rad]", "τ [Nm]", "|s|/s_bound"])
            .style(Style::default().add_modifier(Modifier::BOLD)),
    )
    .block(framed(" joints (red: outside S^rs) "));
    fr.render_widget(table, area);
}

fn draw_processes(fr: &mut ratatui::Frame, f: &Frame, area: Rect) {
    let peer = |name: &str, (state, at): (PeerState, u64)| {
        let head = format!(" {name}: ");
        let pad = 21usize.saturating_sub(head.len() + state.name().len());
        Line::from(vec![
            Span::raw(head),
            Span::styled(state.name(), bold(peer_color(state))),
            Span::raw(format!(
                "{:pad$} since {} (for {:.1} s)",
                "",
                clock(at),
                f.up_ns.saturating_sub(at) as f64 / 1e9
            )),
        ])
    };
    let k = |k: Option<u64>| k.map_or("-".into(), |k| k.to_string());
    let lines = vec![
        peer("plant", f.plant),
        peer("controller", f.controller),
        peer("supervisor", (PeerState::Alive, 0)),
        Line::from(format!(
            " last k: plant {}, controller {}; supervisor pid {}",
            k(f.last_plant_k),
            k(f.last_controller_k),
            f.pid
        ))
        .style(Style::default().fg(Color::DarkGray)),
    ];
    fr.render_widget(Paragraph::new(lines).block(framed(" processes ")), area);
}

/// The legend of a per-joint chart, in its title: each joint in its color.
fn joint_title(name: &str) -> Line<'_> {
    let mut spans = vec![Span::raw(format!(" {name} "))];
    for (j, c) in JOINT_COLORS.iter().enumerate() {
        spans.push(Span::styled(
            format!("─{} ", j + 1),
            Style::default().fg(*c),
        ));
    }
    Line::from(spans)
}

fn line_set<'a>(name: String, color: Color, data: &'a [(f64, f64)]) -> Dataset<'a> {
    Dataset::default()
        .name(name)
        .marker(Marker::Braille)
        .graph_type(GraphType::Line)
        .style(Style::default().fg(color))
        .data(data)
}

fn extent(sets: &[&[(f64, f64)]]) -> (f64, f64) {
    let ys = sets.iter().flat_map(|s| s.iter().map(|p| p.1));
    ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
        (lo.min(y), hi.max(y))
    })
}

fn chart<'a>(
    title: Line<'a>,
    sets: Vec<Dataset<'a>>,
    x: [f64; 2],
    y: [f64; 2],
    y_labels: [String; 3],
) -> Chart<'a> {
    let axis = Style::default().fg(Color::DarkGray);
    Chart::new(sets)
        .block(framed(title))
        .legend_position(None)
        .x_axis(
            Axis::default()
                .style(axis)
                .bounds(x)
                .labels([format!("{:.1} s", x[0]), format!("{:.1} s", x[1])]),
        )
        .y_axis(Axis::default().style(axis).bounds(y).labels(y_labels))
}

fn draw_charts(fr: &mut ratatui::Frame, f: &Frame, areas: [Rect; 3]) {
    let x = f.x;
    // e_i (eq. 6): symmetric about 0.
    let (lo, hi) = extent(&[&f.e[0], &f.e[1], &f.e[2]]);
    let m = lo.abs().max(hi.abs());
    let m = if m.is_finite() && m > 0.0 {
        m * 1.1
    } else {
        1e-6
    };
    let sets = (0..3)
        .map(|j| line_set(format!("e{}", j + 1), JOINT_COLORS[j], &f.e[j]))
        .collect();
    let title = joint_title("e_i [rad], last 5 s");
    let labels = [format!("{:+.1e}", -m), "0".into(), format!("{m:+.1e}")];
    fr.render_widget(chart(title, sets, x, [-m, m], labels), areas[0]);

    // |s_i|/s_bound with the edge of S^rs at 1 (eq. 19a).
    let edge = [(x[0], 1.0), (x[1], 1.0)];
    let (_, hi) = extent(&[&f.s[0], &f.s[1], &f.s[2]]);
    let top = if hi.is_finite() {
        (hi * 1.05).max(1.2)
    } else {
        1.2
    };
    let mut sets: Vec<Dataset> = vec![line_set("S^rs".into(), Color::Red, &edge)];
    sets.extend((0..3).map(|j| line_set(format!("s{}", j + 1), JOINT_COLORS[j], &f.s[j])));
    let title = joint_title("|s_i|/s_bound (S^rs: < 1)");
    let labels = ["0".into(), "1".into(), format!("{top:.2}")];
    fr.render_widget(chart(title, sets, x, [0.0, top], labels), areas[1]);

    // Tick lateness, with the deadline misses as red dots along the top.
    let (lo, hi) = extent(&[&f.late]);
    let (lo, hi) = if lo.is_finite() {
        (lo.min(0.0), (hi * 1.1).max(1.0))
    } else {
        (0.0, 1.0)
    };
    let miss: Vec<(f64, f64)> = f.miss.iter().map(|p| (p.0, hi)).collect();
    let sets = vec![
        line_set("lateness".into(), Color::Green, &f.late),
        Dataset::default()
            .name("miss")
            .marker(Marker::Dot)
            .graph_type(GraphType::Scatter)
            .style(bold(Color::Red))
            .data(&miss),
    ];
    let title = Line::from(vec![
        Span::raw(if f.realtime {
            " tick lateness [us] "
        } else {
            " tick lateness [us] (none in lockstep) "
        }),
        Span::styled("• deadline miss ", Style::default().fg(Color::Red)),
    ]);
    let labels = [format!("{lo:.0}"), String::new(), format!("{hi:.0}")];
    fr.render_widget(chart(title, sets, x, [lo, hi], labels), areas[2]);
}

fn draw_faults(fr: &mut ratatui::Frame, f: &Frame, area: Rect) {
    let mut lines = Vec::with_capacity(3);
    let mut first = match f.safe_stop {
        Some((k, joint)) => vec![Span::styled(
            format!(
                " SAFE STOP at k {k} (t {:.3} s){}: {}",
                k as f64 * f.ts,
                on_joint(joint),
                f.reason
            ),
            bold(Color::Red),
        )],
        None => vec![Span::styled(
            " no safe stop",
            Style::default().fg(Color::Green),
        )],
    };
    if let Some(d) = &f.detected {
        first.push(Span::styled(
            format!(
                "   controller {} at k {}: no telemetry for {:.1} ms",
                d.state, d.k, d.silence_ms
            ),
            bold(Color::Red),
        ));
    }
    lines.push(Line::from(first));
    let cs = counters(&f.counters);
    let mut any = f.safe_stop.is_some() || f.detected.is_some();
    for half in [&cs[..5], &cs[5..]] {
        let mut spans = Vec::with_capacity(2 * half.len());
        for (name, v, hot) in half {
            any |= *hot;
            let style = if *hot {
                bold(Color::Red)
            } else {
                Style::default().fg(Color::DarkGray)
            };
            spans.push(Span::styled(format!(" {name} {v}  "), style));
        }
        lines.push(Line::from(spans));
    }
    let title = if any {
        Span::styled(" faults ", bold(Color::Red))
    } else {
        Span::raw(" faults ")
    };
    fr.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(framed(title)),
        area,
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use ratatui::backend::TestBackend;

    fn sample(k: u64, v: f32) -> Sample {
        Sample {
            k,
            e: [v, -v, 0.0],
            s_ratio: [v.abs(), 0.5, f32::NAN],
            late_us: v.abs() * 10.0,
            miss: k.is_multiple_of(1000),
        }
    }

    #[test]
    fn the_ring_keeps_the_last_samples_in_order_and_never_grows() {
        let mut r = Ring::new(100);
        for k in 0..1000 {
            r.push(sample(k, 0.0));
        }
        assert_eq!(r.slots.len(), 100);
        let ks: Vec<u64> = r.iter().map(|s| s.k).collect();
        assert_eq!(ks, (900..1000).collect::<Vec<_>>());
        assert_eq!(r.last().map(|s| s.k), Some(999));
    }

    #[test]
    fn decimation_bounds_the_points_and_keeps_a_spike() {
        let mut r = Ring::new(5000);
        for k in 0..12_000 {
            let v = if k == 11_111 { 1.0 } else { 1e-4 };
            r.push(sample(k, v));
        }
        let mut f = Frame::new();
        decimate(&r, 1e-3, 40, &mut f);
        assert!((f.x[1] - 11.999).abs() < 1e-9 && (f.x[1] - f.x[0] - 5.0).abs() < 1e-9);
        for pts in f.e.iter().chain(&f.s[..2]).chain([&f.late]) {
            assert!(!pts.is_empty() && pts.len() <= 80, "{}", pts.len());
        }
        assert!(f.s[2].is_empty(), "NaN is no point");
        assert!(f.e[0].iter().any(|p| p.1 == 1.0));
        assert!(f.e[1].iter().any(|p| p.1 == -1.0));
        assert_eq!(f.miss.len(), 5);
        assert!(f.e[0].capacity() == 2 * MAX_BUCKETS, "no reallocation");
    }

    fn screen(f: &Frame, w: u16, h: u16) -> String {
        let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
        t.draw(|fr| {
            draw(fr, f);
        })
        .unwrap();
        let buf = t.backend().buffer();
        (0..h)
            .map(|y| (0..w).map(|x| buf[(x, y)].symbol()).collect::<String>() + "\n")
            .collect()
    }

    #[test]
    fn the_dashboard_shows_charts_liveness_and_the_safe_stop() {
        let mut r = Ring::new(5000);
        for k in 0..3000 {
            r.push(sample(k, (k as f32 * 0.01).sin() * 1e-4));
        }
        let mut f = Frame::new();
        f.realtime = true;
        f.ts = 1e-3;
        f.up_ns = 3_200_000_000;
        f.run = (RunState::SafeStopped, 3_100_000_000);
        f.plant = (PeerState::Alive, 300_000_000);
        f.controller = (PeerState::Hung, 3_000_000_000);
        f.safe_stop = Some((2900, None));
        f.reason.push_str("operator stop (SIGUSR1)");
        f.counters.dropped_samples = 7;
        decimate(&r, 1e-3, 30, &mut f);
        let s = screen(&f, 120, 32);
        for want in [
            "e_i [rad], last 5 s",
            "|s_i|/s_bound",
            "tick lateness [us]",
            "plant: alive",
            "since 00:00:00.3 (for 2.9 s)",
            "controller: hung",
            "supervisor: alive",
            "SAFE STOP at k 2900",
            "operator stop (SIGUSR1)",
            "dropped samples 7",
            "controlled stop k -",
        ] {
            assert!(s.contains(want), "no '{want}' in\n{s}");
        }
        // Tiny or odd terminals draw without a panic.
        for (w, h) in [(1, 1), (20, 5), (80, 24), (300, 80)] {
            screen(&f, w, h);
        }
        assert!(status_line(&f).contains("SAFE STOP at k 2900: operator stop (SIGUSR1)"));
        assert!(status_line(&f).contains("faults: dropped samples 7"));
    }
}
