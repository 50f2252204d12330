//! What a run leaves in its directory: the report, the CSVs, and
//! recordings that robotics and latency tools open: an MCAP file (Foxglove,
//! `mcap` CLI) and HdrHistogram `.hgrm` percentile distributions.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rrr_common::config::RobotConfig;
use rrr_common::run_report::Report;

use crate::mcap_file::McapFile;
use crate::topics::{self, Encoder, Topic, TOPICS};
use crate::{Monitor, Record};

/// What the end of a run adds to the streamed recordings: the `.hgrm`
/// files, then `report.json`, written to a temporary name and renamed.
/// It goes last: its presence means the run's files are complete.
pub fn write_run(dir: &Path, mon: &Monitor, report: &Report) -> Result<(), String> {
    write_hgrms(dir, mon)?;
    write_report(dir, report)
}

/// `report.json`, atomically.
pub fn write_report(dir: &Path, report: &Report) -> Result<(), String> {
    let path = dir.join("report.json");
    let tmp = dir.join(".report.json.tmp");
    std::fs::write(&tmp, report.to_json())
        .and_then(|_| std::fs::rename(&tmp, &path))
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

/// The summary the supervisor prints at the end of a run.
pub fn summary(r: &Report, out: &Path) -> String {
    let mut s = String::new();
    let t = &r.timing;
    let _ = writeln!(
        s,
        "rrr run: {} {} , {} of {} samples, Ts = {} s",
        r.run.mode.name(),
        r.run.controller,
        r.run.samples,
        r.run.planned_samples,
        r.run.ts
    );
    for (name, h) in t.latencies() {
        let _ = writeln!(
            s,
            "  {name:<20} p50 {:>8} us  p99 {:>8} us  p999 {:>8} us  max {:>8} us",
            us(h.p50),
            us(h.p99),
            us(h.p999),
            us(h.max)
        );
    }
    if let Some(k) = r.recording.first_k.filter(|k| *k > 0) {
        let _ = writeln!(
            s,
            "  attached mid-run: supervised and recorded from k = {k} only"
        );
    }
    let _ = writeln!(
        s,
        "  deadline misses {} (longest run {}), late commands {}, lost telemetry {}",
        t.deadline_misses, t.longest_miss_run, t.late_commands, r.faults.lost_telemetry
    );
    if r.link.remote {
        let h = &r.link.heartbeat_rtt_ns;
        let _ = writeln!(
            s,
            "  link: heartbeat round trip p50 {} us, p99 {} us; {} supervisor messages dropped by the robot's bridge",
            us(h.p50),
            us(h.p99),
            r.link.rejected_supervisor_msgs
        );
    }
    for (i, j) in r.sliding.joints.iter().enumerate() {
        let _ = writeln!(
            s,
            "  joint {}: max|e| {:.3e} rad, s inside S^rs {:.2} %, max|s|/s_bound {:.3}, max|y - qbar(k-p)| {:.2e} rad",
            i + 1,
            r.tracking.max_abs_error_rad[i],
            100.0 * j.inside_fraction,
            j.max_abs_s_over_bound,
            r.observer.max_abs_reconstruction_error_rad[i],
        );
    }
    let _ = writeln!(
        s,
        "  plant: {}, controller: {}; files in {}",
        r.processes.plant.exit,
        r.processes.controller.exit,
        out.display()
    );
    s
}

pub use crate::topics::decode_message;

/// `run.mcap`, streamed: the [`crate::topics`], one message per sample k
/// on each telemetry topic, log time = k·Ts; chunks are zstd-compressed,
/// and each flush closes one, so a chunk holds at most one flush interval
/// or 64 KiB. No message indexes: the chunk indexes locate time.
/// For Foxglove's 3D panel: the URDF as the attachment `robot.urdf` and on
/// `/robot_description` (once, at t = 0), the links' frames at 50 Hz on
/// `/tf`, and faults and the safe stop on `/log`.
pub struct McapSink {
    path: PathBuf,
    w: Option<McapFile>,
    enc: Encoder,
    /// MCAP channel ids, by topic.
    channel: [u16; TOPICS.len()],
    /// Per-channel sequence numbers, by channel id.
    seq: [u32; crate::mcap_file::MAX_CHANNELS],
    error: Option<String>,
}

impl McapSink {
    pub fn create(
        path: &Path,
        robot: &RobotConfig,
        urdf: &str,
        ts: f64,
        tf_every: u64,
    ) -> Result<Self, String> {
        let err = |e: std::io::Error| format!("cannot write {}: {e}", path.display());
        let mut w = McapFile::create(path).map_err(err)?;
        w.attachment("robot.urdf", "application/xml", urdf.as_bytes())
            .map_err(err)?;
        let mut channel = [0; TOPICS.len()];
        for t in TOPICS {
            let c = t.spec();
            channel[t as usize] = w
                .add_channel(
                    &c.schema_name,
                    c.schema_encoding,
                    &c.schema,
                    c.topic,
                    c.message_encoding,
                )
                .map_err(err)?;
        }
        let desc = channel[Topic::RobotDescription as usize];
        w.message(desc, 0, 0, 0, &topics::robot_description(urdf));
        Ok(Self {
            path: path.to_path_buf(),
            w: Some(w),
            enc: Encoder::new(robot, ts, tf_every),
            channel,
            seq: [0; crate::mcap_file::MAX_CHANNELS],
            error: None,
        })
    }

    fn fail(&mut self, e: std::io::Error) {
        let msg = format!(
            "cannot write {}: {e}; its recording stops here, the supervision goes on",
            self.path.display()
        );
        eprintln!("{}: {msg}", crate::process::PROGRAM);
        self.error = Some(msg);
        // The file keeps its whole chunks: readers read it up to the last.
        self.w = None;
    }

    pub fn write(&mut self, r: &Record) {
        let Some(w) = self.w.as_mut() else { return };
        let (channel, seq) = (&self.channel, &mut self.seq);
        self.enc.encode(
            r,
            |_| true,
            |topic, log_time, publish_time, data| {
                let id = channel[topic as usize];
                let n = &mut seq[id as usize];
                w.message(id, *n, log_time, publish_time, data);
                *n += 1;
            },
        );
    }

    /// Bytes in the open chunk, uncompressed.
    pub fn buffered_bytes(&self) -> usize {
        self.w.as_ref().map_or(0, McapFile::buffered_bytes)
    }

    /// Close the current chunk and push it to the file.
    pub fn flush(&mut self) {
        if let Some(Err(e)) = self.w.as_mut().map(|w| w.flush()) {
            self.fail(e);
        }
    }

    /// Write the summary; the first error, if any.
    pub fn finish(mut self) -> Option<String> {
        if let Some(Err(e)) = self.w.take().map(McapFile::finish) {
            self.fail(e);
        }
        self.error.take()
    }
}

/// One `.hgrm` per latency: tick lateness, RTT, compute, both transport legs.
pub fn write_hgrms(dir: &Path, mon: &Monitor) -> Result<Vec<PathBuf>, String> {
    let mut written = Vec::new();
    for (name, h) in mon.timing.latencies() {
        let path = dir.join(format!("{name}.hgrm"));
        std::fs::write(&path, rrr_common::hgrm::hgrm_text(&h.0))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}
