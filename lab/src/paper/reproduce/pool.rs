//! The job slots of the reproduction: up to `jobs` lockstep trios and tool
//! calls at once, one worker thread per slot (slot `n` places its trio on
//! core `n mod cores`, `launch::placement`). Jobs start in the order they
//! were submitted; the first failure stops every worker and every trio
//! waiting on `stopped`, and is the run's one error line.

use std::collections::{HashSet, VecDeque};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use super::Pipeline;

/// One unit of lockstep work of a pipeline (the script's `job NAME …`).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub(super) enum Job {
    /// Fig. 3: the identification run, its gains and its FRF.
    Ident,
    /// Figs. 4–6: the DSMC run's figures.
    Fig6,
    /// The PD run's figures.
    PlotPd,
    /// Fig. 1 and the controller's gain table.
    Fig1,
    /// One lockstep run of the β sweep, β as it names its directory.
    Sweep(String),
}

impl Job {
    pub(super) fn name(&self) -> String {
        match self {
            Job::Ident => "ident".into(),
            Job::Fig6 => "fig6".into(),
            Job::PlotPd => "plot-pd".into(),
            Job::Fig1 => "fig1".into(),
            Job::Sweep(b) => format!("sweep-{b}"),
        }
    }
}

/// SIGINT or SIGTERM came: the run stops, its children killed.
fn signalled() -> Option<String> {
    rrr_common::rt::termination_signal().map(|s| format!("interrupted ({s})"))
}

#[derive(Default)]
struct State {
    queue: VecDeque<(Arc<Pipeline>, Job)>,
    /// (pipeline prefix, job) of every job that succeeded.
    done: HashSet<(String, Job)>,
    failed: Option<String>,
    closed: bool,
}

pub(super) struct Pool {
    pub jobs: usize,
    state: Mutex<State>,
    wake: Condvar,
}

/// How often a waiter looks at SIGINT/SIGTERM.
const POLL: Duration = Duration::from_millis(50);

impl Pool {
    pub(super) fn new(jobs: usize) -> Self {
        Self {
            jobs,
            state: Mutex::default(),
            wake: Condvar::new(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub(super) fn submit(&self, p: &Arc<Pipeline>, job: Job) {
        self.lock().queue.push_back((Arc::clone(p), job));
        self.wake.notify_all();
    }

    /// The first failure wins; later ones are its consequences (a signal
    /// is the cause of every failure after it).
    pub(super) fn fail(&self, msg: String) {
        self.lock().failed.get_or_insert(signalled().unwrap_or(msg));
        self.wake.notify_all();
    }

    /// Why the run stops: the first failure, or a signal.
    pub(super) fn failure(&self) -> Option<String> {
        self.lock().failed.clone().or_else(signalled)
    }

    /// A job failed or a signal came: every wait ends now.
    pub(super) fn stopped(&self) -> bool {
        self.failure().is_some()
    }

    /// No more jobs: the workers end once the queue is empty.
    pub(super) fn close(&self) {
        self.lock().closed = true;
        self.wake.notify_all();
    }

    /// Wait until `jobs` of `p` are done; Err once the run stops.
    pub(super) fn wait_for(&self, p: &Pipeline, jobs: &[Job]) -> Result<(), String> {
        let mut st = self.lock();
        loop {
            if let Some(e) = st.failed.clone() {
                return Err(e);
            }
            if let Some(s) = signalled() {
                return Err(s);
            }
            if jobs
                .iter()
                .all(|j| st.done.contains(&(p.prefix.clone(), j.clone())))
            {
                return Ok(());
            }
            st = self
                .wake
                .wait_timeout(st, POLL)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// The worker of `slot`: the next job, until the pool closes or stops.
    pub(super) fn work(&self, slot: usize) {
        loop {
            let (p, job) = {
                let mut st = self.lock();
                loop {
                    if st.failed.is_some() || signalled().is_some() {
                        return;
                    }
                    if let Some(next) = st.queue.pop_front() {
                        break next;
                    }
                    if st.closed {
                        return;
                    }
                    st = self
                        .wake
                        .wait_timeout(st, POLL)
                        .unwrap_or_else(|e| e.into_inner())
                        .0;
                }
            };
            match p.run_job(&job, slot, self) {
                Ok(()) => {
                    self.lock().done.insert((p.prefix.clone(), job));
                    self.wake.notify_all();
                }
                Err(e) => self.fail(format!("{}job {} failed: {e}", p.who(), job.name())),
            }
        }
    }
}
