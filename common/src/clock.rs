//! Time for code that judges deadlines: CLOCK_MONOTONIC in the processes,
//! a settable simulated clock in the in-process loop and in tests, so the
//! judging code stays pure.

use std::cell::Cell;

/// A source of nanosecond timestamps on one time base.
pub trait Clock {
    fn now_ns(&self) -> u64;
}

/// CLOCK_MONOTONIC, the time base every process of the trio shares.
#[derive(Clone, Copy, Debug, Default)]
pub struct Monotonic;

impl Clock for Monotonic {
    #[inline]
    fn now_ns(&self) -> u64 {
        crate::rt::now_ns()
    }
}

/// Simulated time: it stands where it was last set.
#[derive(Clone, Debug, Default)]
pub struct SimClock {
    now_ns: Cell<u64>,
}

impl SimClock {
    pub fn new(now_ns: u64) -> Self {
        Self {
            now_ns: Cell::new(now_ns),
        }
    }

    #[inline]
    pub fn set(&self, now_ns: u64) {
        self.now_ns.set(now_ns);
    }

    #[inline]
    pub fn advance(&self, ns: u64) {
        self.now_ns.set(self.now_ns.get() + ns);
    }
}

impl Clock for SimClock {
    #[inline]
    fn now_ns(&self) -> u64 {
        self.now_ns.get()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sim_clock_moves_only_when_told() {
        let c = SimClock::new(5);
        assert_eq!(c.now_ns(), 5);
        c.advance(10);
        assert_eq!(c.now_ns(), 15);
        c.set(3);
        assert_eq!(c.now_ns(), 3);
    }

    #[test]
    fn the_monotonic_clock_never_goes_back() {
        let (a, b) = (Monotonic.now_ns(), Monotonic.now_ns());
        assert!(b >= a && a > 0);
    }
}
