//! `rrr-lab soak --minutes M --out DIR` (`scripts/soak.sh`): the trio in
//! realtime for about M minutes (`reference.cycles` forward and back
//! moves), sampling each process's resident memory, then `soak.json`:
//! deadline misses per 10^6 samples, lost telemetry, RSS at start and
//! end, latency percentiles and the recordings' size.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use rrr_common::run_report::{ProcessRss, Report, SoakReport};
use rrr_common::Config;

use crate::launch::{exe_of, Proc, Trio};

/// VmRSS of `pid` \[KiB\], if it still runs.
fn rss_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The forward-and-back cycles that last about `minutes`.
pub fn cycles_for(cfg: &Config, minutes: f64) -> u32 {
    let r = &cfg.reference;
    let cycle = 2.0 * (r.duration + r.dwell_after);
    ((minutes * 60.0 - r.dwell_before) / cycle).round().max(1.0) as u32
}

struct Watched {
    proc: Proc,
    rss: ProcessRss,
    started: Instant,
}

/// Run the soak (the binaries: `launch::bin_dir`). `config` is the base
/// experiment; `csv_every` thins the CSVs of a long run.
pub fn soak(
    config: &Path,
    minutes: f64,
    csv_every: u64,
    mcap_every: u64,
    out: &Path,
) -> Result<SoakReport, String> {
    if !(minutes > 0.0 && minutes <= 24.0 * 60.0) {
        return Err(format!("--minutes {minutes}: must be > 0 and <= 1440"));
    }
    let text = std::fs::read_to_string(config)
        .map_err(|e| format!("cannot read {}: {e}", config.display()))?;
    let base = Config::from_toml_str(&text).map_err(|e| e.to_string())?;
    let cycles = cycles_for(&base, minutes);
    let sets = [
        format!("reference.cycles={cycles}"),
        format!("recording.csv_every={csv_every}"),
        format!("recording.mcap_every={mcap_every}"),
        "timing.mode=\"realtime\"".to_string(),
    ];
    let prefix = format!("rrr-soak-{}", std::process::id());
    let trio = Trio::from_config(&prefix, out, config, &sets)?;
    let cfg = Config::load(&trio.config).map_err(|e| e.to_string())?;
    let run_dir = out.join("run");
    let spawn = |role: &str, extra: &[&str]| -> Result<Watched, String> {
        let log = out.join(format!("{}.log", exe_of(role)));
        Ok(Watched {
            proc: trio.spawn_logged(role, extra, &log)?,
            rss: ProcessRss {
                process: exe_of(role).to_string(),
                ..Default::default()
            },
            started: Instant::now(),
        })
    };
    // SIGINT or SIGTERM to the soak stops its children cleanly, not orphans them.
    rrr_common::rt::install_termination_handler();
    let run_s = run_dir.to_string_lossy().to_string();
    let mut procs = vec![spawn("supervisor", &["--out", &run_s])?];
    std::thread::sleep(Duration::from_millis(200));
    procs.push(spawn("controller", &[])?);
    procs.push(spawn("plant", &[])?);
    let limit = Duration::from_secs_f64(cfg.samples() as f64 * cfg.timing.ts + 120.0);
    let t0 = Instant::now();
    let mut codes = [None; 3];
    let mut next_minute = 0.0;
    while codes.iter().any(Option::is_none) {
        let elapsed = t0.elapsed().as_secs_f64();
        for (p, code) in procs.iter_mut().zip(codes.iter_mut()) {
            if code.is_some() {
                continue;
            }
            if let Ok(Some(st)) = p.proc.child.try_wait() {
                *code = Some(st.code().unwrap_or(-1));
                continue;
            }
            if let Some(kib) = rss_kib(p.proc.child.id()) {
                let r = &mut p.rss;
                if r.start_kib == 0 && p.started.elapsed() > Duration::from_secs(3) {
                    r.start_kib = kib;
                }
                r.end_kib = kib;
                r.max_kib = r.max_kib.max(kib);
                if elapsed >= next_minute {
                    r.per_minute.push((elapsed, kib));
                }
            }
        }
        if elapsed >= next_minute {
            next_minute += 60.0;
        }
        if let Some(sig) = rrr_common::rt::termination_signal() {
            for p in &procs {
                rrr_common::rt::send_signal(p.proc.child.id() as i32, libc::SIGTERM);
            }
            for p in &mut procs {
                let asked = Instant::now();
                while matches!(p.proc.child.try_wait(), Ok(None)) {
                    if asked.elapsed() > Duration::from_secs(10) {
                        let _ = p.proc.child.kill();
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
            return Err(format!(
                "{sig}: the soak was stopped; its recordings in {} end where it stopped",
                run_dir.display()
            ));
        }
        if t0.elapsed() > limit {
            for p in &mut procs {
                let _ = p.proc.child.kill();
                let _ = p.proc.child.wait();
            }
            return Err(format!("the soak run did not end within {limit:?}"));
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let report = Report::read(&run_dir)?;
    let size = |p: PathBuf| std::fs::metadata(p).map_or(0, |m| m.len());
    let mcap_bytes = size(run_dir.join("run.mcap"));
    let seconds = report.run.samples as f64 * cfg.timing.ts;
    let t = &report.timing;
    Ok(SoakReport {
        minutes: seconds / 60.0,
        cycles,
        samples: report.run.samples,
        deadline_misses: t.deadline_misses,
        deadline_misses_per_million: t.deadline_misses_per_million,
        lost_telemetry: report.faults.lost_telemetry,
        rows_unwritten: report.recording.rows_unwritten,
        csv_every,
        mcap_every,
        rss: procs.into_iter().map(|p| p.rss).collect(),
        tick_lateness_ns: t.tick_lateness_ns.clone(),
        rtt_ns: t.rtt_ns.clone(),
        controller_compute_ns: t.controller_compute_ns.clone(),
        mcap_bytes,
        trajectory_csv_bytes: size(run_dir.join("trajectory.csv")),
        mcap_bytes_per_hour: mcap_bytes as f64 * 3600.0 / seconds.max(1e-9),
        ok: codes.iter().all(|c| *c == Some(0)) && report.run.complete(),
    })
}
