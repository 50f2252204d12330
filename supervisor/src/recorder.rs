//! The streaming recorder: a writer thread, away from the ingest path,
//! turns the monitor's [`Record`]s into `trajectory.csv`, `timing.csv`
//! and `run.mcap` while the run goes.
//!
//! Crash safety: each flush appends whole rows with one write per file
//! and closes one MCAP chunk, so a SIGKILL of the supervisor leaves CSVs
//! of complete rows up to the last flush and an MCAP readable up to its
//! last complete chunk. A failed write (disk full, RLIMIT_FSIZE) cuts the
//! file back to its last whole row, is reported once, and the rows that
//! follow are counted as unwritten: the supervision itself goes on.

use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TryRecvError, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rrr_common::config::ClockMode;
use rrr_common::msg::{ControllerTelemetry, PlantTelemetry, FLAG_DEADLINE_MISS};
use rrr_common::trajectory_csv::{self, TrajectoryRow};
use rrr_common::Config;

use crate::outputs::McapSink;
use crate::process::PROGRAM as PROGRAM_NAME;
use crate::Record;

/// Records (a row and a controller message per sample) the writer may
/// hold back: about 4 s at 1 kHz. Beyond it a realtime run drops rows
/// (counted).
const QUEUE_RECORDS: usize = 8192;
/// A lockstep run stops draining at this many instead, so that the plant
/// waits for the supervisor's credit and nothing is lost: off the clock a
/// queue buys no slack, and its peak was the supervisor's memory growth.
const LOCKSTEP_HOLD_RECORDS: usize = 512;
/// A flush also once this much waits in the buffers: a writer that runs
/// behind then writes as much per flush as one that keeps up, and its
/// buffers stay this size.
const FLUSH_BYTES: usize = 1 << 16;
/// The writer's own period: at lockstep's pace (about 40 records a
/// millisecond) it finds a few hundred records waiting, within the hold.
const WRITER_POLL: Duration = Duration::from_millis(2);

/// What the writer achieved; part of the report's `recording`.
#[derive(Clone, Debug, Default)]
pub struct Written {
    pub rows_written: u64,
    pub rows_unwritten: u64,
    pub last_k: Option<u64>,
    pub errors: Vec<String>,
    /// The live viewers' server, if it ran: the report's `viewer`.
    pub viewer: Option<rrr_common::run_report::ViewerReport>,
}

/// The header of `timing.csv`.
pub const TIMING_HEADER: &str = "k,tick_ns,tick_lateness_ns,publish_ns,ctrl_recv_ns,ctrl_send_ns,cmd_recv_ns,rtt_ns,ctrl_compute_ns,wake_latency_ns,deadline_miss\n";

/// One row of `timing.csv` (itoa, not `write!`: the recorder's per-sample cost).
pub fn timing_row(out: &mut String, p: &PlantTelemetry, c: Option<&ControllerTelemetry>) {
    let rtt = p.rtt_ns().unwrap_or(-1);
    let wake = c.map_or(-1, |c| c.wake_latency_ns as i64);
    let mut f = itoa::Buffer::new();
    out.push_str(f.format(p.k));
    for v in [
        p.tick_ns as i64,
        p.tick_lateness_ns,
        p.publish_ns as i64,
        p.ctrl_recv_ns as i64,
        p.ctrl_send_ns as i64,
        p.cmd_recv_ns as i64,
        rtt,
        p.ctrl_compute_ns as i64,
        wake,
    ] {
        out.push(',');
        out.push_str(f.format(v));
    }
    out.push_str(if p.flags & FLAG_DEADLINE_MISS != 0 {
        ",1\n"
    } else {
        ",0\n"
    });
}

/// An append-only CSV that only ever holds whole rows.
struct Csv {
    path: PathBuf,
    file: Option<File>,
    buf: String,
    buffered_rows: u64,
    len: u64,
    written: u64,
    unwritten: u64,
    error: Option<String>,
}

impl Csv {
    fn create(path: PathBuf, header: &str) -> Self {
        let mut csv = Self {
            path,
            file: None,
            buf: String::with_capacity(1 << 16),
            buffered_rows: 0,
            len: 0,
            written: 0,
            unwritten: 0,
            error: None,
        };
        match File::create(&csv.path) {
            Ok(f) => csv.file = Some(f),
            Err(e) => csv.fail(&e),
        }
        csv.buf.push_str(header);
        csv
    }

    fn fail(&mut self, e: &std::io::Error) {
        let msg = format!(
            "cannot write {}: {e}; its recording stops here, the supervision goes on",
            self.path.display()
        );
        eprintln!("{PROGRAM_NAME}: {msg}");
        self.error = Some(msg);
        self.file = None;
    }

    /// A row was appended to `buf` (or would have been).
    fn row_added(&mut self) {
        if self.file.is_some() {
            self.buffered_rows += 1;
        } else {
            self.buf.clear();
            self.unwritten += 1;
        }
    }

    fn flush(&mut self) {
        let Some(f) = self.file.as_mut() else {
            self.buf.clear();
            return;
        };
        if self.buf.is_empty() {
            return;
        }
        match f.write_all(self.buf.as_bytes()) {
            Ok(()) => {
                self.len += self.buf.len() as u64;
                self.written += self.buffered_rows;
            }
            Err(e) => {
                // Keep whole rows only: cut back what this write left.
                let _ = f.set_len(self.len);
                self.unwritten += self.buffered_rows;
                self.fail(&e);
            }
        }
        self.buf.clear();
        self.buffered_rows = 0;
    }
}

/// The files of one run, written by the writer thread.
struct Sinks {
    every: u64,
    mcap_every: u64,
    trajectory: Option<Csv>,
    timing: Option<Csv>,
    mcap: Option<McapSink>,
    ts: f64,
    #[cfg(feature = "live-viewer")]
    viewer: Option<crate::viewer::LiveServer>,
    last_k: Option<u64>,
}

impl Sinks {
    fn write(&mut self, r: &Record) {
        let k = match r {
            Record::Row { plant, .. } => plant.k,
            Record::Controller(c) => c.k,
            Record::Log { .. } => 0,
        };
        if let Some(m) = self.mcap.as_mut().filter(|_| k % self.mcap_every == 0) {
            m.write(r);
        }
        #[cfg(feature = "live-viewer")]
        if let Some(v) = self.viewer.as_mut().filter(|v| k % v.every() == 0) {
            v.offer(r);
        }
        let Record::Row { plant, ctrl } = r else {
            return;
        };
        if self.every == 0 || plant.k % self.every != 0 {
            return;
        }
        if let Some(t) = self.trajectory.as_mut() {
            TrajectoryRow::from_telemetry(plant, ctrl.as_ref(), self.ts).write_csv(&mut t.buf);
            t.row_added();
        }
        if let Some(t) = self.timing.as_mut() {
            timing_row(&mut t.buf, plant, ctrl.as_ref());
            t.row_added();
        }
        self.last_k = Some(plant.k);
    }

    fn buffered_bytes(&self) -> usize {
        let csv = [&self.trajectory, &self.timing]
            .into_iter()
            .flatten()
            .map(|c| c.buf.len());
        csv.sum::<usize>() + self.mcap.as_ref().map_or(0, McapSink::buffered_bytes)
    }

    fn flush(&mut self) {
        for csv in [&mut self.trajectory, &mut self.timing]
            .into_iter()
            .flatten()
        {
            csv.flush();
        }
        if let Some(m) = self.mcap.as_mut() {
            m.flush();
        }
    }

    fn finish(mut self) -> Written {
        self.flush();
        let mut w = Written {
            last_k: self.last_k,
            ..Default::default()
        };
        if let Some(t) = &self.trajectory {
            w.rows_written = t.written;
            w.rows_unwritten = t.unwritten;
        }
        for csv in [&self.trajectory, &self.timing].into_iter().flatten() {
            w.errors.extend(csv.error.clone());
        }
        if let Some(m) = self.mcap.take() {
            w.errors.extend(m.finish());
        }
        #[cfg(feature = "live-viewer")]
        {
            w.viewer = self.viewer.take().map(crate::viewer::LiveServer::finish);
        }
        w
    }
}

/// The writer thread: batches into the files, a flush at least every
/// `flush`, until the ingest side hangs up. It wakes on its own every
/// [`WRITER_POLL`] and takes what waits: a writer blocked in `recv` made
/// each hand-over a futex wake-up and a context switch, a quarter of the
/// ingest loop's CPU in lockstep.
fn write_until_closed(
    mut sinks: Sinks,
    rx: &Receiver<Vec<Record>>,
    queued: &AtomicUsize,
    flush: Duration,
) -> Written {
    let mut last = Instant::now();
    loop {
        let open = loop {
            match rx.try_recv() {
                Ok(batch) => {
                    for r in &batch {
                        sinks.write(r);
                        if sinks.buffered_bytes() >= FLUSH_BYTES {
                            sinks.flush();
                            last = Instant::now();
                        }
                    }
                    queued.fetch_sub(batch.len(), Ordering::Relaxed);
                }
                Err(TryRecvError::Empty) => break true,
                Err(TryRecvError::Disconnected) => break false,
            }
        };
        if !open {
            break;
        }
        if last.elapsed() >= flush {
            sinks.flush();
            last = Instant::now();
        }
        std::thread::sleep(WRITER_POLL);
    }
    sinks.finish()
}

/// The ingest side: collects the monitor's records into batches and hands
/// them to the writer thread without ever waiting for it.
pub struct Recorder {
    tx: Option<SyncSender<Vec<Record>>>,
    thread: Option<JoinHandle<Written>>,
    batch: Vec<Record>,
    /// Records handed over and not yet written.
    queued: Arc<AtomicUsize>,
    /// Lockstep: [`LOCKSTEP_HOLD_RECORDS`]; realtime never holds.
    hold_at: Option<usize>,
    /// Rows dropped because the writer's queue was full.
    dropped_rows: u64,
}

impl Recorder {
    /// Create the run's files in `dir` (config.toml at once), start the
    /// live viewers' server on `foxglove` if given, and start the writer
    /// thread.
    pub fn start(
        dir: &Path,
        config: &Config,
        config_toml: &str,
        foxglove: Option<std::net::SocketAddr>,
    ) -> Result<Self, String> {
        let (cfg, ts) = (&config.recording, config.timing.ts);
        let urdf = rrr_common::urdf::urdf(&config.robot);
        for (name, text) in [("config.toml", config_toml), ("robot.urdf", &urdf)] {
            let path = dir.join(name);
            std::fs::write(&path, text)
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        }
        // A previous run's report in this directory would claim this run complete.
        let _ = std::fs::remove_file(dir.join("report.json"));
        let csv = |name: &str, header: &str| {
            (cfg.csv_every > 0).then(|| Csv::create(dir.join(name), header))
        };
        let sinks = Sinks {
            every: cfg.csv_every,
            trajectory: csv("trajectory.csv", &trajectory_csv::header()),
            timing: csv("timing.csv", TIMING_HEADER),
            mcap_every: cfg.mcap_every,
            mcap: if cfg.mcap_every > 0 {
                Some(McapSink::create(
                    &dir.join("run.mcap"),
                    &config.robot,
                    &urdf,
                    ts,
                    crate::foxglove::tf_every(ts, cfg.mcap_every),
                )?)
            } else {
                None
            },
            ts,
            #[cfg(feature = "live-viewer")]
            viewer: foxglove
                .map(|a| crate::viewer::LiveServer::start(a, config, &urdf))
                .transpose()?,
            last_k: None,
        };
        // rrr-supervisor refuses --foxglove as bad input in such a build.
        #[cfg(not(feature = "live-viewer"))]
        let _ = foxglove;
        let flush = Duration::from_secs_f64(cfg.flush_interval);
        // Every batch holds at least one record: the queue's bound in
        // records bounds the channel as well.
        let (tx, rx) = mpsc::sync_channel::<Vec<Record>>(QUEUE_RECORDS);
        let queued = Arc::new(AtomicUsize::new(0));
        let written = queued.clone();
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write_until_closed(sinks, &rx, &written, flush))
            .map_err(|e| format!("cannot start the recorder thread: {e}"))?;
        Ok(Self {
            tx: Some(tx),
            thread: Some(thread),
            batch: Vec::with_capacity(64),
            queued,
            hold_at: (config.timing.mode == ClockMode::Lockstep).then_some(LOCKSTEP_HOLD_RECORDS),
            dropped_rows: 0,
        })
    }

    /// A lockstep writer is [`LOCKSTEP_HOLD_RECORDS`] behind: the drain
    /// waits for it.
    pub fn holds_back(&self) -> bool {
        self.hold_at
            .is_some_and(|n| self.queued.load(Ordering::Relaxed) >= n)
    }

    /// Take the monitor's new records; hand them over.
    pub fn take(&mut self, out: &mut Vec<Record>) {
        self.batch.append(out);
        if self.batch.is_empty() {
            return;
        }
        let Some(tx) = &self.tx else { return };
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(64));
        let n = batch.len();
        let sent = if self.queued.load(Ordering::Relaxed) < QUEUE_RECORDS {
            self.queued.fetch_add(n, Ordering::Relaxed);
            tx.try_send(batch).inspect_err(|_| {
                self.queued.fetch_sub(n, Ordering::Relaxed);
            })
        } else {
            Err(TrySendError::Full(batch))
        };
        match sent {
            Ok(()) => {}
            Err(TrySendError::Full(b) | TrySendError::Disconnected(b)) => {
                self.dropped_rows +=
                    b.iter().filter(|r| matches!(r, Record::Row { .. })).count() as u64;
            }
        }
    }

    /// Flush and close every file; what was written.
    pub fn finish(mut self, out: &mut Vec<Record>) -> Written {
        self.take(out);
        drop(self.tx.take());
        let mut w = self
            .thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        if self.dropped_rows > 0 {
            w.rows_unwritten += self.dropped_rows;
            w.errors.push(format!(
                "{} rows dropped: the writer fell behind",
                self.dropped_rows
            ));
        }
        w
    }
}
