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

/// `t` as RFC 3339 in UTC to the second (`2024-02-29T01:02:03Z`), for the
/// wall-clock stamps of reports and figures.
pub fn utc_rfc3339(t: std::time::SystemTime) -> String {
    humantime::format_rfc3339_seconds(t).to_string()
}

#[cfg(test)]
mod civil_tests {
    #[test]
    fn civil_dates() {
        use super::utc_rfc3339;
        use std::time::{Duration, UNIX_EPOCH};
        let at = |s: u64| utc_rfc3339(UNIX_EPOCH + Duration::from_secs(s));
        assert_eq!(at(0), "1970-01-01T00:00:00Z");
        assert_eq!(at(951_868_800), "2000-03-01T00:00:00Z");
        assert_eq!(at(1_709_164_800), "2024-02-29T00:00:00Z");
    }
}
