//! The one launcher of a trio. Every run of the three processes (the fault
//! campaign, the soak, the lockstep bench, the tests) starts them here: a
//! private iceoryx2 prefix and directory, the config with its edits, the
//! `--set` flags of its core placement, a bound on every wait, and every
//! child killed when its handle drops. Nothing here panics: a failure to
//! start is an `Err`, an overrun a killed child.

use std::ffi::OsStr;
use std::io::Read;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

use rrr_common::cli::edit_config_text;

/// The repository root (the workspace holding `config/`), where this build came from.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `config/default.toml`, the paper's experiment.
pub fn default_config_path() -> PathBuf {
    repo_root().join("config/default.toml")
}

/// Where the binaries are: `$RRR_BIN_DIR`, else beside this executable
/// (`target/<profile>/`; a test runs from its `deps/`, one level down).
pub fn bin_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("RRR_BIN_DIR") {
        return PathBuf::from(d);
    }
    let exe = std::env::current_exe().unwrap_or_default();
    let dir = exe.parent().map(Path::to_path_buf).unwrap_or_default();
    match dir.file_name() {
        Some(n) if n == "deps" => dir.parent().map(Path::to_path_buf).unwrap_or(dir),
        _ => dir,
    }
}

/// The three processes of a trio, in the start order of most runs: the
/// supervisor first (it records from k = 0), the plant (the clock) last.
pub const ROLES: [&str; 3] = ["supervisor", "controller", "plant"];

/// The binary of `role` ("plant", "controller", "supervisor"); any other
/// name is taken as a binary's own name (`rrr-lab`, a bench tool).
pub fn exe_of(role: &str) -> &str {
    match role {
        "plant" => "rrr-plant-sim",
        "controller" => "rrr-controller",
        "supervisor" => "rrr-supervisor",
        other => other,
    }
}

/// A child process that dies with its handle.
pub struct Proc {
    pub name: String,
    pub child: Child,
    timed_out: bool,
}

impl Proc {
    pub fn new(name: &str, child: Child) -> Self {
        Self {
            name: name.to_string(),
            child,
            timed_out: false,
        }
    }

    /// Its exit, waiting up to `limit`; on overrun it is killed (see `timed_out`).
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        let start = Instant::now();
        loop {
            match self.child.try_wait() {
                Ok(Some(st)) => return st,
                Ok(None) if start.elapsed() <= limit => {}
                _ => {
                    self.timed_out = true;
                    let _ = self.child.kill();
                    if let Ok(st) = self.child.wait() {
                        return st;
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Its last `wait` overran, and it was killed.
    pub fn timed_out(&self) -> bool {
        self.timed_out
    }

    pub fn signal(&self, sig: i32) {
        rrr_common::rt::send_signal(self.child.id() as i32, sig);
    }

    /// What it wrote to a piped stderr (empty if not piped).
    pub fn stderr_text(&mut self) -> String {
        let mut s = String::new();
        if let Some(e) = self.child.stderr.as_mut() {
            let _ = e.read_to_string(&mut s);
        }
        if self.timed_out {
            s.push_str(&format!(
                "\n{} did not exit in time and was killed",
                self.name
            ));
        }
        s
    }

    /// Wait up to `limit` (see `wait`): its name, exit and stderr.
    pub fn finish(&mut self, limit: Duration) -> (String, ExitStatus, String) {
        let st = self.wait(limit);
        (self.name.clone(), st, self.stderr_text())
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// One trio: a private prefix, config and directory, and the `--set`
/// flags every process of it gets (`placement`).
pub struct Trio {
    pub prefix: String,
    pub dir: PathBuf,
    pub config: PathBuf,
    pub bin_dir: PathBuf,
    pub sets: Vec<String>,
}

impl Trio {
    /// A trio named `name` on the default config, with `edits` (old line,
    /// new line) replacements, in a fresh directory under the temp dir.
    pub fn new(name: &str, edits: &[(&str, &str)]) -> Result<Self, String> {
        let prefix = format!("rrr-t{}-{name}", std::process::id());
        let dir = std::env::temp_dir().join(&prefix);
        let base = default_config_path();
        let mut text = std::fs::read_to_string(&base)
            .map_err(|e| format!("cannot read {}: {e}", base.display()))?;
        for (old, new) in edits {
            if !text.contains(old) {
                return Err(format!("{}: no line {old:?} to edit", base.display()));
            }
            text = text.replacen(old, new, 1);
        }
        let _ = std::fs::remove_dir_all(&dir);
        Self::from_text(&prefix, &dir, &text)
    }

    /// A trio with prefix `prefix` in `dir`, on `config` with `sets`
    /// (`SECTION.KEY=VALUE`) written into its text.
    pub fn from_config(
        prefix: &str,
        dir: &Path,
        config: &Path,
        sets: &[String],
    ) -> Result<Self, String> {
        let text = std::fs::read_to_string(config)
            .map_err(|e| format!("cannot read {}: {e}", config.display()))?;
        let text = edit_config_text(&text, sets)?;
        Self::from_text(prefix, dir, &text)
    }

    /// A trio with prefix `prefix` in `dir`, on the config `config_text`.
    pub fn from_text(prefix: &str, dir: &Path, config_text: &str) -> Result<Self, String> {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        // Not config.toml: a supervisor writing into `dir` puts its own there.
        let config = dir.join("trio.toml");
        std::fs::write(&config, config_text)
            .map_err(|e| format!("cannot write {}: {e}", config.display()))?;
        Ok(Self {
            prefix: prefix.to_string(),
            dir: dir.to_path_buf(),
            config,
            bin_dir: bin_dir(),
            sets: Vec::new(),
        })
    }

    /// The same trio with `sets` (`--set` flag pairs, as `placement` gives) on every process.
    pub fn placed(mut self, sets: Vec<String>) -> Self {
        self.sets = sets;
        self
    }

    pub fn out(&self, run: &str) -> PathBuf {
        self.dir.join(run)
    }

    /// `run` of `role` on this config and prefix, with extra flags.
    pub fn command(&self, role: &str, extra: &[&str]) -> Command {
        let mut cmd = Command::new(self.bin_dir.join(exe_of(role)));
        cmd.arg("run")
            .arg("--config")
            .arg(&self.config)
            .arg("--prefix")
            .arg(&self.prefix)
            .args(&self.sets)
            .args(extra);
        cmd
    }

    /// Start `role` with extra flags, its stdout and stderr piped.
    pub fn spawn(&self, role: &str, extra: &[&str]) -> Result<Proc, String> {
        let mut cmd = self.command(role, extra);
        cmd.stdout(Stdio::piped()).stderr(Stdio::piped());
        start(role, cmd)
    }

    /// Start `role` with extra flags, its stdout and stderr into `log`.
    pub fn spawn_logged(&self, role: &str, extra: &[&str], log: &Path) -> Result<Proc, String> {
        let file = std::fs::File::create(log).map_err(|e| format!("{}: {e}", log.display()))?;
        let mut cmd = self.command(role, extra);
        cmd.stdout(file.try_clone().map_err(|e| e.to_string())?)
            .stderr(file);
        start(role, cmd)
    }

    /// The trio's run into `out` as a user starts it: the supervisor first
    /// (it records from k = 0), the controller, then the plant, with this
    /// process's stdout and stderr, each bounded by `limit` (then killed),
    /// a SIGINT or SIGTERM to this process passed on as SIGTERM. Err names
    /// each process that failed. `supervisor` are the supervisor's flags
    /// beyond `--out`.
    pub fn run_to_end(
        &self,
        out: &Path,
        supervisor: &[&str],
        limit: Duration,
    ) -> Result<(), String> {
        let d = out.to_str().ok_or("--out: not UTF-8")?;
        rrr_common::rt::install_termination_handler();
        let sup = [&["--out", d][..], supervisor].concat();
        let mut procs = Vec::new();
        for (role, extra) in [
            ("supervisor", &sup[..]),
            ("controller", &[]),
            ("plant", &[]),
        ] {
            procs.push(start(role, self.command(role, extra))?);
        }
        await_all(&mut procs, limit);
        let exits: Vec<Option<ExitStatus>> = procs
            .iter_mut()
            .map(|p| p.child.try_wait().ok().flatten())
            .collect();
        let failed: Vec<String> = procs
            .iter()
            .zip(exits)
            .rev()
            .filter_map(|(p, e)| match e {
                Some(st) if st.success() => None,
                Some(st) => Some(format!("{} failed ({st})", p.name)),
                None => Some(format!("{} did not end within {limit:?}", p.name)),
            })
            .collect();
        match failed.is_empty() {
            true => Ok(()),
            false => Err(failed.join("; ")),
        }
    }
}

fn start(role: &str, mut cmd: Command) -> Result<Proc, String> {
    let exe = exe_of(role);
    cmd.stdin(Stdio::null());
    let child = cmd
        .spawn()
        .map_err(|e| format!("cannot start {exe}: {e}"))?;
    Ok(Proc::new(exe, child))
}

/// The `--set` flags of job `slot` of `jobs` running at once: its plant,
/// controller and supervisor on core `slot mod cores` (a wake across cores
/// costs 2-3x one on the same core), so that concurrent trios share no
/// core while `jobs` <= cores. A lockstep loop keeps its core busy: at
/// SCHED_FIFO it would starve the supervisor beside it and the sidecars of
/// the trio on the next core, so it runs under normal scheduling (its
/// results do not depend on scheduling). A realtime loop sleeps most of
/// each period and keeps its priorities. One job keeps the config's layout.
pub fn placement(slot: usize, jobs: usize, mode: &str) -> Vec<String> {
    if jobs <= 1 {
        return Vec::new();
    }
    let core = slot % cores();
    let mut sets: Vec<String> = ["plant", "controller", "supervisor"]
        .iter()
        .map(|role| format!("rt.{role}.core={core}"))
        .collect();
    if mode == "lockstep" {
        sets.extend(
            ["rt.plant.fifo_priority=0", "rt.controller.fifo_priority=0"].map(String::from),
        );
    }
    sets.into_iter()
        .flat_map(|s| ["--set".to_string(), s])
        .collect()
}

/// Cores this process may use (`nproc`).
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Grace between SIGTERM and SIGKILL of an overrunning command.
const GRACE: Duration = Duration::from_secs(10);

/// Run `cmd` (`what`) in its own process group, its pipes drained on
/// threads so a chatty child cannot block. Past `limit`: SIGTERM to the
/// group (a script's trap stops its children), SIGKILL after a grace, and Err.
pub fn run_bounded(cmd: &mut Command, what: &str, limit: Duration) -> Result<Output, String> {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()
        .map_err(|e| format!("cannot start {what}: {e}"))?;
    let group = -(child.id() as i32);
    let stdout = drain(child.stdout.take());
    let stderr = drain(child.stderr.take());
    let start = Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(st)) => break st,
            Ok(None) if start.elapsed() <= limit => {}
            _ => {
                rrr_common::rt::send_signal(group, libc::SIGTERM);
                let term = Instant::now();
                while term.elapsed() < GRACE && matches!(child.try_wait(), Ok(None)) {
                    std::thread::sleep(Duration::from_millis(20));
                }
                rrr_common::rt::send_signal(group, libc::SIGKILL);
                let _ = child.wait();
                return Err(format!("{what} did not finish within {limit:?}"));
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    Ok(Output {
        status,
        stdout: stdout.join().unwrap_or_default(),
        stderr: stderr.join().unwrap_or_default(),
    })
}

/// All of `pipe`, read on a thread.
fn drain<R: Read + Send + 'static>(pipe: Option<R>) -> std::thread::JoinHandle<Vec<u8>> {
    std::thread::spawn(move || {
        let mut s = Vec::new();
        if let Some(mut p) = pipe {
            let _ = p.read_to_end(&mut s);
        }
        s
    })
}

/// `exe` with `args`, bounded by `limit` (see `run_bounded`).
pub fn run_cli_within(
    exe: impl AsRef<OsStr>,
    args: &[&str],
    limit: Duration,
) -> Result<Output, String> {
    let exe = exe.as_ref();
    let what = format!("{} {args:?}", Path::new(exe).display());
    run_bounded(Command::new(exe).args(args), &what, limit)
}

/// How long a stopping child may take once a SIGINT or SIGTERM is passed on.
pub const STOP_GRACE: Duration = Duration::from_secs(10);

/// Wait until every child has ended, for at most `limit`. A SIGINT or
/// SIGTERM to this process (rrr_common::rt's handler) is passed on to them
/// as SIGTERM, and they get [`STOP_GRACE`] more; the signal is returned.
/// Children still running at the end are left to the caller.
pub fn await_all(procs: &mut [Proc], limit: Duration) -> Option<&'static str> {
    let mut deadline = Instant::now() + limit;
    let mut signal = None;
    while Instant::now() < deadline
        && procs
            .iter_mut()
            .any(|p| matches!(p.child.try_wait(), Ok(None)))
    {
        if signal.is_none() {
            signal = rrr_common::rt::termination_signal();
            if signal.is_some() {
                procs.iter().for_each(|p| p.signal(libc::SIGTERM));
                deadline = deadline.min(Instant::now() + STOP_GRACE);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    signal.or_else(rrr_common::rt::termination_signal)
}

/// How long a user-started trio's processes may run: $RRR_TRIO_TIMEOUT
/// seconds, 120 if unset.
pub fn trio_timeout() -> Result<Duration, String> {
    match std::env::var("RRR_TRIO_TIMEOUT") {
        Ok(s) => s
            .parse::<u64>()
            .ok()
            .filter(|&s| s > 0)
            .map(Duration::from_secs)
            .ok_or_else(|| format!("RRR_TRIO_TIMEOUT={s}: must be a whole number of seconds > 0")),
        Err(_) => Ok(Duration::from_secs(120)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_overrunning_command_is_stopped_with_an_error() {
        let r = run_bounded(
            Command::new("sleep").arg("30"),
            "sleep 30",
            Duration::from_millis(200),
        );
        assert_eq!(r.unwrap_err(), "sleep 30 did not finish within 200ms");
    }

    #[test]
    fn an_overrunning_child_is_killed_and_says_so() {
        let child = Command::new("sleep")
            .arg("30")
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut p = Proc::new("sleep", child);
        let st = p.wait(Duration::from_millis(100));
        assert!(!st.success() && p.timed_out());
        assert!(p.stderr_text().contains("sleep did not exit in time"));
    }

    #[test]
    fn one_job_keeps_the_layout_more_share_no_core() {
        assert!(placement(0, 1, "lockstep").is_empty());
        let p = placement(1, 2, "realtime");
        let core = 1 % cores();
        assert!(p.contains(&format!("rt.supervisor.core={core}")), "{p:?}");
        assert!(!p.iter().any(|s| s.contains("fifo_priority")), "{p:?}");
        let l = placement(0, 2, "lockstep");
        assert!(l.contains(&"rt.plant.fifo_priority=0".to_string()), "{l:?}");
        assert_eq!(l.iter().filter(|s| *s == "--set").count(), l.len() / 2);
    }

    #[test]
    fn a_trio_refuses_an_edit_of_a_line_the_config_lacks() {
        let e = Trio::new("launch-unit-edit", &[("no such line", "x")])
            .err()
            .unwrap();
        assert!(e.contains("no line \"no such line\""), "{e}");
    }
}
