//! Driving the real binaries: each test gets its own iceoryx2 prefix and
//! output directory, and every child is bounded in time and killed when
//! the test ends, passes or fails.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use rrr_common::report::Report;

use crate::fixtures::default_config_path;

/// `target/<profile>/`, where cargo put the binaries of this build.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    let dir = exe.parent().expect("the executable's directory");
    // Tests live in target/<profile>/deps, binaries one level up.
    if dir.file_name().is_some_and(|n| n == "deps") {
        dir.parent().unwrap_or(dir).to_path_buf()
    } else {
        dir.to_path_buf()
    }
}

pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.exists(),
        "{} is not built: run `cargo test --release --workspace`",
        p.display()
    );
    p
}

/// A child process that dies with its handle.
pub struct Proc {
    pub name: String,
    pub child: Child,
}

impl Proc {
    /// Wait up to `limit`; kill on overrun and fail.
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        let start = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait().expect("try_wait") {
                return st;
            }
            if start.elapsed() > limit {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!("{} did not exit within {limit:?}", self.name);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    pub fn signal(&self, sig: i32) {
        rrr_common::rt::send_signal(self.child.id() as i32, sig);
    }

    pub fn stderr_text(&mut self) -> String {
        use std::io::Read;
        let mut s = String::new();
        if let Some(e) = self.child.stderr.as_mut() {
            let _ = e.read_to_string(&mut s);
        }
        s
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

/// One trio test: a private prefix, config and output directory.
pub struct Trio {
    pub prefix: String,
    pub dir: PathBuf,
    pub config: PathBuf,
}

impl Trio {
    /// `edits` are (old line, new line) replacements on the default config.
    pub fn new(test: &str, edits: &[(&str, &str)]) -> Self {
        let prefix = format!("rrr-t{}-{test}", std::process::id());
        let dir = std::env::temp_dir().join(&prefix);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut text = std::fs::read_to_string(default_config_path()).unwrap();
        for (old, new) in edits {
            assert!(text.contains(old), "config has no line {old:?}");
            text = text.replacen(old, new, 1);
        }
        let config = dir.join("config.toml");
        std::fs::write(&config, text).unwrap();
        Self {
            prefix,
            dir,
            config,
        }
    }

    pub fn out(&self, run: &str) -> PathBuf {
        self.dir.join(run)
    }

    /// Start `role` ("plant", "controller", "supervisor") with extra flags.
    pub fn spawn(&self, role: &str, extra: &[&str]) -> Proc {
        let exe = match role {
            "plant" => "rrr-plant-sim",
            "controller" => "rrr-controller",
            "supervisor" => "rrr-supervisor",
            other => panic!("unknown role {other}"),
        };
        let mut cmd = Command::new(bin(exe));
        cmd.arg("run")
            .arg("--config")
            .arg(&self.config)
            .arg("--prefix")
            .arg(&self.prefix)
            .args(extra);
        cmd.stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        Proc {
            name: exe.to_string(),
            child: cmd.spawn().unwrap_or_else(|e| panic!("spawn {exe}: {e}")),
        }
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
        let mut res: Vec<(String, ExitStatus, String)> = Vec::new();
        for p in procs.iter_mut() {
            let st = p.wait(limit);
            res.push((p.name.clone(), st, p.stderr_text()));
        }
        res.try_into().unwrap()
    }
}

/// The report of a run directory.
pub fn report(dir: &Path) -> Report {
    Report::read(dir).unwrap_or_else(|e| panic!("{e}"))
}

pub fn trajectory(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("trajectory.csv")).unwrap()
}

/// The k column of a trajectory.csv.
pub fn ks(csv: &str) -> Vec<u64> {
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect()
}
