//! The child processes of a pipeline: its trios through the launcher
//! (`launch::Trio`, placed by `launch::placement` in a job slot), and its
//! tool calls (`rrr-controller calibrate`, `gains`, `rrr-lab loop`), each
//! bounded in time and killed when the run stops.

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use super::pool::Pool;
use super::{mkdir, Pipeline};
use crate::launch::{bin_dir, placement, Trio, ROLES};

/// A tool call (not a trio process) is bounded too.
const TOOL_LIMIT: Duration = Duration::from_secs(120);

/// One trio run of a pipeline.
pub(super) struct RunSpec<'a> {
    pub(super) config: &'a Path,
    pub(super) mode: &'static str,
    pub(super) law: &'static str,
    /// Its directory under DIR, and its name (prefix, logs).
    pub(super) dir: &'a str,
    pub(super) name: String,
    pub(super) limit: Duration,
    /// The job slot it runs in (placed), or none (the config's layout).
    pub(super) slot: Option<usize>,
}

impl Pipeline {
    /// A lockstep DSMC run in job slot `slot`.
    pub(super) fn lockstep_run<'a>(
        &self,
        config: &'a Path,
        dir: &'a str,
        name: String,
        slot: usize,
    ) -> RunSpec<'a> {
        RunSpec {
            config,
            mode: "lockstep",
            law: "dsmc",
            dir,
            name,
            limit: self.plan.lockstep_limit,
            slot: Some(slot),
        }
    }

    /// `rrr-controller calibrate` from the PD run: `dst` = `src` with `sets`
    /// and the calibrated μ, σ; its output in logs/`log`.log.
    pub(super) fn calibrate(
        &self,
        src: &Path,
        dst: &Path,
        sets: &[String],
        log: &str,
    ) -> Result<(), String> {
        let mut cmd = controller_cmd("calibrate");
        cmd.arg("--run")
            .arg(self.path("pd"))
            .arg("--config")
            .arg(src)
            .arg("--out")
            .arg(dst);
        for s in sets {
            cmd.args(["--set", s]);
        }
        let log = self.path(&format!("logs/{log}.log"));
        let r = launch_tool(&mut cmd, "rrr-controller calibrate");
        if let Ok(out) = &r {
            let _ = std::fs::write(&log, [&out.stdout[..], &out.stderr[..]].concat());
        }
        checked(r, "rrr-controller calibrate")
            .map(drop)
            .map_err(|e| format!("{e}, see {}", log.display()))
    }

    /// A bounded tool call that must succeed.
    pub(super) fn tool(&self, cmd: &mut Command, what: &str) -> Result<Output, String> {
        checked(launch_tool(cmd, what), what)
    }

    /// The three processes of `r` through the launcher, their output in
    /// logs/NAME.ROLE.log, each bounded by `r.limit`; they are killed as
    /// soon as the run stops (`Pool::stopped`).
    pub(super) fn trio(&self, pool: &Pool, r: &RunSpec) -> Result<(), String> {
        let dir = self.path(r.dir);
        mkdir(&dir)?;
        let _ = std::fs::remove_file(dir.join("report.json"));
        let prefix = format!("{}-{}", self.prefix, r.name);
        let scratch = std::env::temp_dir().join(&prefix);
        let place = r
            .slot
            .map_or_else(Vec::new, |s| placement(s, pool.jobs, r.mode));
        let trio = Trio::from_config(&prefix, &scratch, r.config, &[])?.placed(place);
        let ran = self.wait_trio(&trio, pool, r, &dir);
        let _ = std::fs::remove_dir_all(&scratch);
        ran?;
        match dir.join("report.json").is_file() {
            true => Ok(()),
            false => Err(format!("{}: no report.json in {}", r.name, dir.display())),
        }
    }

    fn wait_trio(&self, trio: &Trio, pool: &Pool, r: &RunSpec, dir: &Path) -> Result<(), String> {
        let d = dir.to_str().ok_or("--out: not UTF-8")?;
        let log = |role: &str| self.path(&format!("logs/{}.{role}.log", r.name));
        let mut procs = Vec::new();
        for role in ROLES {
            let mut extra = vec!["--mode", r.mode, "--controller", r.law];
            if role == "supervisor" {
                extra.extend(["--out", d]);
            }
            procs.push((role, trio.spawn_logged(role, &extra, &log(role))?));
        }
        let t0 = Instant::now();
        let mut exits = [None; 3];
        while exits.iter().any(Option::is_none) && t0.elapsed() <= r.limit {
            if pool.stopped() {
                return Err("stopped".into());
            }
            for ((_, p), e) in procs.iter_mut().zip(exits.iter_mut()) {
                if e.is_none() {
                    *e = p.child.try_wait().ok().flatten();
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let failed: Vec<String> = procs
            .iter()
            .zip(exits)
            .rev()
            .filter_map(|((role, p), e)| {
                let why = match e {
                    Some(st) if st.success() => return None,
                    Some(st) => format!("failed ({st})"),
                    None => format!("did not end within {:?}", r.limit),
                };
                Some(format!(
                    "{}: {} {why}, see {}",
                    r.name,
                    p.name,
                    log(role).display()
                ))
            })
            .collect();
        match failed.is_empty() {
            true => Ok(()),
            false => Err(failed.join("; ")),
        }
    }
}

pub(super) fn controller_cmd(sub: &str) -> Command {
    let mut c = Command::new(bin_dir().join("rrr-controller"));
    c.arg(sub);
    c
}

pub(super) fn lab_cmd(sub: &str) -> Command {
    let mut c = Command::new(bin_dir().join("rrr-lab"));
    c.arg(sub);
    c
}

fn launch_tool(cmd: &mut Command, what: &str) -> Result<Output, String> {
    crate::launch::run_bounded(cmd, what, TOOL_LIMIT)
}

/// A tool's output, or why it failed (its last stderr line).
fn checked(r: Result<Output, String>, what: &str) -> Result<Output, String> {
    let out = r?;
    if out.status.success() {
        return Ok(out);
    }
    let err = String::from_utf8_lossy(&out.stderr);
    Err(format!(
        "{what} failed ({}): {}",
        out.status,
        err.trim().lines().last().unwrap_or_default()
    ))
}
