//! The test kit (dev-only): the launcher of `rrr_lab::launch` with the
//! asserts of a test around it. Each test gets its own iceoryx2 prefix and
//! output directory, and every child is bounded in time and killed when
//! the test ends, passes or fails.

use std::ffi::OsStr;
use std::ops::{Deref, DerefMut};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output};
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

use rrr_common::run_report::{Percentiles, Report, TimingReport};
use rrr_common::Config;
use rrr_lab::launch;

pub use rrr_common::lcg::Lcg;
pub use rrr_lab::launch::{bin_dir, default_config_path, repo_root, ROLES as ORDER};

/// `config/default.toml`, the paper's experiment.
pub fn default_config() -> Config {
    Config::load(&default_config_path()).expect("config/default.toml must load")
}

/// The per-machine cache that scripts/test.sh fills: `$RRR_CACHE`, else
/// `$XDG_CACHE_HOME/rrr`, else `~/.cache/rrr`.
pub fn tool_cache() -> PathBuf {
    let var = |v: &str| {
        std::env::var_os(v)
            .filter(|s| !s.is_empty())
            .map(PathBuf::from)
    };
    var("RRR_CACHE")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("rrr")))
        .or_else(|| var("HOME").map(|d| d.join(".cache/rrr")))
        .unwrap_or_else(|| repo_root().join("target/rrr-cache"))
}

/// A tool of the cache: `$env` if set, else `path` under `tool_cache()`;
/// fail, saying how to get it, when it is missing.
pub fn cached_tool(env: &str, path: &str) -> PathBuf {
    let p = std::env::var_os(env)
        .map(PathBuf::from)
        .unwrap_or_else(|| tool_cache().join(path));
    assert!(
        p.exists(),
        "{} is missing: scripts/test.sh installs it (scripts/tools.sh); or set {env}",
        p.display()
    );
    p
}

pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.exists(),
        "{} is not built: run `cargo build --release --workspace --all-targets`",
        p.display()
    );
    p
}

/// How long a trio test waits for each process of a run.
pub const LIMIT: Duration = Duration::from_secs(60);

/// One trio run at a time in the test binary: realtime runs must not share
/// the two cores with each other or with lockstep runs.
pub fn serial() -> MutexGuard<'static, ()> {
    static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// A child of a test: the launcher's `Proc` (killed when dropped), whose
/// overrun fails the test.
pub struct Proc(launch::Proc);

impl Deref for Proc {
    type Target = launch::Proc;
    fn deref(&self) -> &launch::Proc {
        &self.0
    }
}

impl DerefMut for Proc {
    fn deref_mut(&mut self) -> &mut launch::Proc {
        &mut self.0
    }
}

impl Proc {
    pub fn new(name: &str, child: Child) -> Self {
        Self(launch::Proc::new(name, child))
    }

    /// Its exit within `limit`; on overrun it is killed and the test fails.
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        let st = self.0.wait(limit);
        assert!(
            !self.0.timed_out(),
            "{} did not exit within {limit:?}",
            self.0.name
        );
        st
    }

    /// Wait up to `limit` (see `wait`): its name, exit and stderr.
    pub fn finish(&mut self, limit: Duration) -> (String, ExitStatus, String) {
        let st = self.wait(limit);
        (self.0.name.clone(), st, self.0.stderr_text())
    }
}

/// One trio test: the launcher's trio, whose failures fail the test.
pub struct Trio(launch::Trio);

impl Deref for Trio {
    type Target = launch::Trio;
    fn deref(&self) -> &launch::Trio {
        &self.0
    }
}

impl Trio {
    /// `edits` are (old line, new line) replacements on the default config.
    pub fn new(test: &str, edits: &[(&str, &str)]) -> Self {
        Self(launch::Trio::new(test, edits).unwrap_or_else(|e| panic!("{e}")))
    }

    /// Start `role` ("plant", "controller", "supervisor") with extra flags.
    pub fn spawn(&self, role: &str, extra: &[&str]) -> Proc {
        Proc(self.0.spawn(role, extra).unwrap_or_else(|e| panic!("{e}")))
    }

    /// Start the supervisor in `mode` writing into `out` (with
    /// `supervisor_extra`), then, 100 ms later, the controller and the plant.
    pub fn start(&self, mode: &str, out: &Path, supervisor_extra: &[&str]) -> Running {
        let mut args = vec!["--mode", mode, "--out", out.to_str().unwrap()];
        args.extend_from_slice(supervisor_extra);
        let supervisor = self.spawn("supervisor", &args);
        std::thread::sleep(Duration::from_millis(100));
        let controller = self.spawn("controller", &["--mode", mode]);
        let plant = self.spawn("plant", &["--mode", mode]);
        Running {
            supervisor,
            controller,
            plant,
            out: out.to_path_buf(),
        }
    }

    /// A realtime run into `out` (as `start`), and `after_ms` into it
    /// `sig` to `role`.
    pub fn start_and_signal(&self, out: &Path, after_ms: u64, role: &str, sig: i32) -> Running {
        let trio = self.start("realtime", out, &[]);
        std::thread::sleep(Duration::from_millis(after_ms));
        trio.get(role).signal(sig);
        trio
    }

    /// Start the three in `order`, `gap` apart, and wait for all.
    pub fn run(
        &self,
        order: &[&str],
        gap: Duration,
        mode: &str,
        out: &Path,
        limit: Duration,
    ) -> [(String, ExitStatus, String); 3] {
        let out_s = out.to_str().unwrap().to_string();
        let mut procs: Vec<Proc> = Vec::new();
        for (i, role) in order.iter().enumerate() {
            if i > 0 {
                std::thread::sleep(gap);
            }
            let mut args = vec!["--mode", mode];
            if *role == "supervisor" {
                args.extend(["--out", out_s.as_str()]);
            }
            procs.push(self.spawn(role, &args));
        }
        let res: Vec<_> = procs.iter_mut().map(|p| p.finish(limit)).collect();
        res.try_into().unwrap()
    }

    /// A run in `mode` into `self.out(run)`, started in `ORDER` 100 ms
    /// apart: every process exits 0 without a panic. Its directory.
    pub fn run_ok(&self, mode: &str, run: &str) -> PathBuf {
        let out = self.out(run);
        let res = self.run(&ORDER, Duration::from_millis(100), mode, &out, LIMIT);
        assert_all_ok(&res, mode);
        out
    }
}

/// The three processes of one run, as `Trio::start` started them.
pub struct Running {
    pub supervisor: Proc,
    pub controller: Proc,
    pub plant: Proc,
    /// Where the supervisor writes.
    pub out: PathBuf,
}

impl Running {
    /// The process of `role` ("plant", "controller", "supervisor").
    pub fn get(&self, role: &str) -> &Proc {
        match role {
            "plant" => &self.plant,
            "controller" => &self.controller,
            "supervisor" => &self.supervisor,
            other => panic!("unknown role {other}"),
        }
    }

    /// Wait for the plant, the controller and the supervisor, each up to
    /// `limit`: name, exit and stderr of each.
    pub fn wait_all(&mut self, limit: Duration) -> [(String, ExitStatus, String); 3] {
        [&mut self.plant, &mut self.controller, &mut self.supervisor].map(|p| p.finish(limit))
    }
}

/// Every process of a run (`what`) exited 0 without a panic.
pub fn assert_all_ok(res: &[(String, ExitStatus, String)], what: &str) {
    for (name, st, err) in res {
        assert!(st.success(), "{what}: {name} exited {st}: {err}");
        assert!(!err.contains("panicked"), "{what}: {name}: {err}");
    }
}

/// The report of a run directory.
pub fn report(dir: &Path) -> Report {
    Report::read(dir).unwrap_or_else(|e| panic!("{e}"))
}

/// No safe stop, unless the plant braked first: a realtime loop that a
/// loaded host stalls for `safety.watchdog_misses` samples brakes, rightly,
/// and the supervisor then stops on S^rs (CI once stalled a late-join run
/// that long). Lockstep has no deadline, so it never brakes: there this is
/// "no safe stop".
pub fn assert_no_safe_stop_unless_braked(r: &Report, what: &str) {
    assert!(
        r.faults.safe_stop.is_none() || r.faults.watchdog_brake_k.is_some(),
        "{what}: {:?}",
        r.faults
    );
}

pub fn trajectory(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("trajectory.csv")).unwrap()
}

/// The k column of a trajectory.csv.
pub fn ks(csv: &str) -> Vec<u64> {
    rrr_lab::csv::k_column(csv)
}

/// {count, p50, p99, p999, max, mean}: samples in it, in order.
pub fn assert_percentiles(p: &Percentiles, what: &str) {
    assert!(p.count > 0, "{what} recorded nothing: {p:?}");
    assert!(
        p.p50 <= p.p99 && p.p99 <= p.p999 && p.p999 <= p.max,
        "{what} out of order: {p:?}"
    );
    assert!(p.mean > 0.0, "{what}: {p:?}");
}

/// The trio's five latencies of `report.json` (`what`.<field>), each by
/// `assert_percentiles`.
pub fn assert_latencies(t: &TimingReport, what: &str) {
    for (key, p) in t.latencies() {
        assert_percentiles(p, &format!("{what}.{key}_ns"));
    }
}

/// An .hgrm file in HdrHistogram's percentile format (empty or not): its text.
pub fn read_hgrm(path: &Path) -> String {
    let t = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        t.starts_with("       Value     Percentile TotalCount 1/(1-Percentile)"),
        "{}: {t}",
        path.display()
    );
    assert!(t.contains("#[Max     ="), "{}", path.display());
    t
}

/// An .hgrm file (`read_hgrm`) with samples, to its 100 % row: its text.
pub fn assert_hgrm(path: &Path) -> String {
    let t = read_hgrm(path);
    assert!(
        t.lines()
            .any(|l| l.split_whitespace().nth(1) == Some("1.000000000000")),
        "{} has no 100 % row",
        path.display()
    );
    t
}

/// How long a one-shot command (a CLI call, not a run) may take.
pub const CLI_LIMIT: Duration = Duration::from_secs(30);

/// `cmd` (`what`) bounded by `limit` (`launch::run_bounded`); an overrun fails.
pub fn run_bounded(cmd: &mut Command, what: &str, limit: Duration) -> Output {
    launch::run_bounded(cmd, what, limit).unwrap_or_else(|e| panic!("{e}"))
}

/// `exe` with `args`, bounded by `CLI_LIMIT`.
pub fn run_cli(exe: impl AsRef<OsStr>, args: &[&str]) -> Output {
    launch::run_cli_within(exe, args, CLI_LIMIT).unwrap_or_else(|e| panic!("{e}"))
}

/// `what` exited 0; else fail with its stderr.
pub fn assert_success(out: &Output, what: &str) {
    assert!(
        out.status.success(),
        "{what} exited {}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `what` exited 0 and printed JSON: the JSON.
pub fn success_json(out: &Output, what: &str) -> serde_json::Value {
    typed(out, what)
}

/// The command succeeded and its stdout is a `T` (a result read as its type).
pub fn typed<T: serde::de::DeserializeOwned>(out: &Output, what: &str) -> T {
    assert_success(out, what);
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{what}: stdout is not its JSON: {e}"))
}

/// Exit code 2 (bad input) without a panic: the stderr.
pub fn assert_exit_2(out: &Output, what: &str) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{what}: {err}");
    assert!(!err.contains("panicked"), "{what}: {err}");
    err
}

/// Bad input: exit code 2, no panic and one stderr line naming `want`.
/// The stderr, for more checks.
pub fn assert_bad_input(out: &Output, what: &str, want: &str) -> String {
    let err = assert_exit_2(out, what);
    assert!(err.contains(want), "{what}: want {want:?} in {err:?}");
    assert_eq!(err.trim().lines().count(), 1, "{what}: {err}");
    err
}

/// Rows identical up to the first realtime deadline miss (there are none
/// on an idle machine); the test reports any miss and never skips.
pub fn compare_until_first_miss(realtime: &str, reference: &str) -> (usize, Option<u64>) {
    let header_and_rows: Vec<&str> = realtime.lines().collect();
    let reference: Vec<&str> = reference.lines().collect();
    let miss_col = header_and_rows[0]
        .split(',')
        .position(|c| c == "deadline_miss")
        .unwrap();
    let mut compared = 0;
    for (i, line) in header_and_rows.iter().enumerate() {
        if i > 0 && line.split(',').nth(miss_col) == Some("1") {
            let k = ks(&format!("h\n{line}"))[0];
            eprintln!(
                "realtime run missed a deadline at k = {k}: compared {compared} rows before it"
            );
            return (compared, Some(k));
        }
        assert_eq!(Some(line), reference.get(i), "row {i} differs");
        compared += 1;
    }
    assert_eq!(header_and_rows.len(), reference.len());
    (compared, None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_safe_stop_passes_only_after_the_plants_brake() {
        let mut r = Report::default();
        assert_no_safe_stop_unless_braked(&r, "clean");
        r.faults.safe_stop = Some(rrr_common::run_report::SafeStop::default());
        let unbraked = std::panic::catch_unwind(|| assert_no_safe_stop_unless_braked(&r, "x"));
        assert!(unbraked.is_err(), "a safe stop without a brake must fail");
        r.faults.watchdog_brake_k = Some(3625);
        assert_no_safe_stop_unless_braked(&r, "braked");
    }

    fn sh(script: &str) -> Output {
        run_cli("sh", &["-c", script])
    }

    #[test]
    #[should_panic(expected = "did not finish within")]
    fn an_overrunning_command_is_stopped_and_fails() {
        run_bounded(
            Command::new("sleep").arg("30"),
            "sleep 30",
            Duration::from_millis(200),
        );
    }

    #[test]
    #[should_panic(expected = "sleep did not exit within")]
    fn an_overrunning_child_fails_the_test() {
        let child = Command::new("sleep").arg("30").spawn().unwrap();
        Proc::new("sleep", child).wait(Duration::from_millis(100));
    }

    #[test]
    fn bad_input_is_exit_2_and_one_line_naming_the_field() {
        let err = assert_bad_input(&sh("echo 'x.y: must be > 0' >&2; exit 2"), "sh", "x.y");
        assert_eq!(err, "x.y: must be > 0\n");
    }

    #[test]
    #[should_panic(expected = "sh: ")]
    fn two_lines_are_not_bad_input() {
        assert_bad_input(
            &sh("echo 'x.y: bad' >&2; echo more >&2; exit 2"),
            "sh",
            "x.y",
        );
    }

    #[test]
    #[should_panic(expected = "sh: ")]
    fn exit_1_is_not_bad_input() {
        assert_bad_input(&sh("echo 'x.y: bad' >&2; exit 1"), "sh", "x.y");
    }
}
