//! The comparison's trios, through the one launcher (`launch::Trio`):
//! up to `jobs` lockstep trios at once, one per job slot placed on a core
//! of its own (`launch::placement`), each bounded and killed on failure.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use crate::launch::{await_all, placement, Trio, ROLES};

/// One trio run: its directory under DIR/runs, law, mode and config edits.
#[derive(Clone, Debug)]
pub struct Spec {
    pub name: String,
    pub law: String,
    pub mode: &'static str,
    pub sets: Vec<String>,
}

/// Where the runs go and what they start from.
pub struct Runner {
    pub out: PathBuf,
    pub config: PathBuf,
    pub prefix: String,
    pub limit: Duration,
}

impl Runner {
    pub fn dir(&self, name: &str) -> PathBuf {
        self.out.join("runs").join(name)
    }

    fn log(&self, name: &str, role: &str) -> PathBuf {
        self.out.join("logs").join(format!("{name}.{role}.log"))
    }

    /// `spec` in job slot `slot` of `jobs`: its run directory, or why it
    /// failed (a run whose supervisor wrote report.json counts as run).
    pub fn run(&self, spec: &Spec, slot: usize, jobs: usize) -> Result<PathBuf, String> {
        let dir = self.dir(&spec.name);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let prefix = format!("{}-{}", self.prefix, spec.name);
        let scratch = std::env::temp_dir().join(&prefix);
        let sets: Vec<String> = spec.sets.clone();
        let trio = Trio::from_config(&prefix, &scratch, &self.config, &sets)?
            .placed(placement(slot, jobs, spec.mode));
        let ran = self.wait(&trio, spec, &dir);
        let _ = std::fs::remove_dir_all(&scratch);
        match (ran, dir.join("report.json").is_file()) {
            (_, true) => Ok(dir),
            (Err(e), false) => Err(e),
            (Ok(()), false) => Err(format!("{}: no report.json", spec.name)),
        }
    }

    fn wait(&self, trio: &Trio, spec: &Spec, dir: &Path) -> Result<(), String> {
        let d = dir.to_str().ok_or("--out: not UTF-8")?;
        let mut procs = Vec::new();
        for role in ROLES {
            let mut extra = vec!["--mode", spec.mode, "--controller", &spec.law];
            if role == "supervisor" {
                extra.extend(["--out", d]);
            }
            procs.push(trio.spawn_logged(role, &extra, &self.log(&spec.name, role))?);
        }
        if let Some(sig) = await_all(&mut procs, self.limit) {
            return Err(format!("interrupted ({sig})"));
        }
        let failed: Vec<String> = procs
            .iter_mut()
            .zip(ROLES)
            .filter_map(|(p, role)| match p.child.try_wait().ok().flatten() {
                Some(st) if st.success() => None,
                st => Some(format!(
                    "{}: {} {}, see {}",
                    spec.name,
                    p.name,
                    st.map_or(format!("did not end within {:?}", self.limit), |s| {
                        format!("failed ({s})")
                    }),
                    self.log(&spec.name, role).display()
                )),
            })
            .collect();
        match failed.is_empty() {
            true => Ok(()),
            false => Err(failed.join("; ")),
        }
    }

    /// Every spec, up to `jobs` at once; the results in the specs' order.
    pub fn run_all(&self, specs: &[Spec], jobs: usize) -> Vec<Result<PathBuf, String>> {
        let next = AtomicUsize::new(0);
        let done = Mutex::new(vec![None; specs.len()]);
        let jobs = jobs.clamp(1, specs.len().max(1));
        std::thread::scope(|s| {
            for slot in 0..jobs {
                let (next, done) = (&next, &done);
                s.spawn(move || loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(spec) = specs.get(i) else { break };
                    let r = match rrr_common::rt::termination_signal() {
                        Some(sig) => Err(format!("interrupted ({sig})")),
                        None => self.run(spec, slot, jobs),
                    };
                    if let Some(d) = done.lock().unwrap_or_else(|e| e.into_inner()).get_mut(i) {
                        *d = Some(r);
                    }
                });
            }
        });
        done.into_inner()
            .unwrap_or_else(|e| e.into_inner())
            .into_iter()
            .map(|r| r.unwrap_or_else(|| Err("not run".into())))
            .collect()
    }
}
