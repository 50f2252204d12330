//! A silent peer's liveness, looked up off the loop thread.
//!
//! iceoryx2's node list reads a directory and allocates, so a loop must
//! not call [`transport::liveness`] itself. It asks a [`PeerWatch`]: a
//! parked thread that looks the peer up once per question and leaves the
//! answer in an atomic. While the peer talks nobody asks, and the thread
//! never runs.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::{JoinHandle, Thread};

use crate::config::RtConfig;
use crate::transport::{self, Liveness, Names};

const ALIVE: u64 = 1;
const DEAD: u64 = 2;
const ABSENT: u64 = 3;

/// Questions are numbered: an answer counts only for the question it
/// answers, so a slow look-up cannot answer a later one.
#[derive(Default)]
struct Inner {
    asked: AtomicU64,
    /// `question << 8 | verdict`.
    answer: AtomicU64,
    stop: AtomicBool,
}

/// The loop's handle on the thread that watches one peer's node.
pub struct PeerWatch {
    inner: Arc<Inner>,
    thread: Thread,
    join: Option<JoinHandle<()>>,
}

impl PeerWatch {
    /// Watch the node of `peer_role` on `names`, from a thread at normal
    /// priority off the core of the loop that `loop_rt` configures.
    pub fn start(names: &Names, peer_role: &str, loop_rt: &RtConfig) -> Result<Self, String> {
        let inner = Arc::new(Inner::default());
        let (i, names, peer) = (inner.clone(), names.clone(), peer_role.to_string());
        let rt = loop_rt.clone();
        let join = std::thread::Builder::new()
            .name(format!("{peer}-watch"))
            // Under mlockall a thread's whole stack is locked in; the node
            // list needs little of it.
            .stack_size(256 * 1024)
            .spawn(move || {
                crate::rt::setup_sidecar(&rt);
                let mut answered = 0;
                loop {
                    std::thread::park();
                    if i.stop.load(Ordering::Acquire) {
                        return;
                    }
                    let question = i.asked.load(Ordering::Acquire);
                    if question != answered {
                        let verdict = match transport::liveness(&names, &peer) {
                            Liveness::Alive => ALIVE,
                            Liveness::Dead => DEAD,
                            Liveness::Absent => ABSENT,
                        };
                        i.answer.store(question << 8 | verdict, Ordering::Release);
                        answered = question;
                    }
                }
            })
            .map_err(|e| format!("cannot start the {peer_role} watch thread: {e}"))?;
        Ok(Self {
            thread: join.thread().clone(),
            inner,
            join: Some(join),
        })
    }

    /// Ask for a fresh look, forgetting the last answer. Lock-free and
    /// allocation-free: a futex wake.
    #[inline]
    pub fn ask(&self) {
        self.inner.asked.fetch_add(1, Ordering::AcqRel);
        self.thread.unpark();
    }

    /// The answer to the last [`PeerWatch::ask`], once the thread looked.
    #[inline]
    pub fn answer(&self) -> Option<Liveness> {
        let answer = self.inner.answer.load(Ordering::Acquire);
        if answer >> 8 != self.inner.asked.load(Ordering::Acquire) {
            return None;
        }
        match answer & 0xff {
            ALIVE => Some(Liveness::Alive),
            DEAD => Some(Liveness::Dead),
            ABSENT => Some(Liveness::Absent),
            _ => None,
        }
    }

    /// True once an answer says the peer is gone (dead or absent).
    #[inline]
    pub fn peer_lost(&self) -> bool {
        matches!(self.answer(), Some(Liveness::Dead | Liveness::Absent))
    }

    /// The loops' rule for each watchdog period of silence: gone if the
    /// last look found the peer's node gone; else look again.
    #[inline]
    pub fn silent_peer_gone(&self) -> bool {
        if self.peer_lost() {
            return true;
        }
        self.ask();
        false
    }
}

impl Drop for PeerWatch {
    fn drop(&mut self) {
        self.inner.stop.store(true, Ordering::Release);
        self.thread.unpark();
        if let Some(j) = self.join.take() {
            let _ = j.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    const UNPINNED: RtConfig = RtConfig {
        core: -1,
        fifo_priority: 0,
        mlockall: false,
    };

    fn answer_within(w: &PeerWatch, limit: Duration) -> Option<Liveness> {
        let start = Instant::now();
        while Instant::now() - start < limit {
            if let Some(a) = w.answer() {
                return Some(a);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        None
    }

    #[test]
    fn an_absent_peer_is_reported_lost_only_once_asked() {
        let names = Names::new("rrr_watch_absent_test");
        let w = PeerWatch::start(&names, "plant", &UNPINNED).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(w.answer(), None, "nobody asked yet");
        w.ask();
        assert_eq!(
            answer_within(&w, Duration::from_secs(10)),
            Some(Liveness::Absent)
        );
        assert!(w.peer_lost());
    }

    #[test]
    fn a_live_peer_is_reported_alive_and_each_ask_forgets_the_last_answer() {
        let names = Names::new("rrr_watch_alive_test");
        let _node = transport::node(&names, "plant").unwrap();
        let w = PeerWatch::start(&names, "plant", &UNPINNED).unwrap();
        for _ in 0..3 {
            w.ask();
            assert_eq!(
                answer_within(&w, Duration::from_secs(10)),
                Some(Liveness::Alive)
            );
            assert!(!w.peer_lost());
        }
    }
}
