//! The plant's stop monitor: it judges a controlled stop against the stop's
//! own reference ([`StopProfile`], the one the controller tracks) from the
//! plant's true state, and decides the stop category (IEC 60204-1) itself,
//! so that neither a diverging controller nor a lost supervisor can keep the
//! robot from braking.
//!
//! - Category 1: the controlled stop reaches rest, then the plant brakes.
//! - Category 2: the controlled stop reaches rest, then the controller holds.
//! - Category 0 (escalation): the plant brakes, latched, when the stop has
//!   not brought every joint to standstill `safety.stop_timeout` after its
//!   deceleration allows, when some |e_i| exceeds `safety.stop_max_error`,
//!   or when some |q̇_i| above `safety.rest_speed` rises
//!   `safety.stop_rising_samples` samples in a row once its reference is at
//!   rest.
//!
//! Standstill is a position window, as a drive's standstill monitoring
//! (IEC 61800-5-2, safe operating stop) has it: every joint within
//! `safety.standstill_window` of where the stop's reference came to rest. A
//! hold that chatters in place (delay-plus-1: 1 mrad at 25 Hz, 0.15 rad/s)
//! is at standstill; a speed threshold would call it moving.
//!
//! Time is k·Ts, so the same stop gives the same verdict in every run mode.

use rrr_common::reference::StopProfile;
use rrr_common::run_report::{StopEscalation as Escalation, StopReached};
use rrr_common::{Config, Reference};

#[derive(Clone, Debug)]
pub struct StopMonitor {
    reference: Reference,
    ts: f64,
    deceleration: f64,
    category: u8,
    timeout: f64,
    max_error: f64,
    rising_samples: u32,
    rest_speed: f64,
    standstill_window: f64,
    profile: Option<StopProfile>,
    last_speed: [f64; 3],
    rising: [u32; 3],
    outcome: Option<StopReached>,
}

impl StopMonitor {
    pub fn new(cfg: &Config) -> Self {
        let s = &cfg.safety;
        Self {
            reference: Reference::from_config(&cfg.reference),
            ts: cfg.timing.ts,
            deceleration: s.stop_deceleration,
            category: s.stop_category,
            timeout: s.stop_timeout,
            max_error: s.stop_max_error,
            rising_samples: s.stop_rising_samples,
            rest_speed: s.rest_speed,
            standstill_window: s.standstill_window,
            profile: None,
            last_speed: [0.0; 3],
            rising: [0; 3],
            outcome: None,
        }
    }

    pub fn outcome(&self) -> Option<StopReached> {
        self.outcome
    }

    /// The k at which the stop it judges began.
    pub fn began(&self) -> Option<u64> {
        self.profile.map(|p| p.k0)
    }

    /// The outcome's `PlantTelemetry::flags`: `FLAG_STOP_AT_REST` or the
    /// escalation's bit, from its k on.
    pub fn flags(&self, k: u64) -> u32 {
        match self.outcome {
            Some(o) if k >= o.k => o
                .escalation
                .map_or(rrr_common::msg::FLAG_STOP_AT_REST, |e| e.flag()),
            _ => 0,
        }
    }

    /// Sample k, at the true q(k), q̇(k); `stop_from`: the k at which the
    /// controlled stop began, if it did. True: the plant brakes from k on.
    #[inline]
    pub fn step(&mut self, k: u64, stop_from: Option<u64>, q: &[f64; 3], qd: &[f64; 3]) -> bool {
        let Some(k0) = stop_from.filter(|&k0| k >= k0) else {
            return false;
        };
        if let Some(o) = self.outcome.filter(|o| o.category < 2) {
            return k >= o.k;
        }
        let profile = *self.profile.get_or_insert_with(|| {
            // The controller's profile: from the nominal reference at k0.
            let r = self.reference.at_sample(k0 as i64, self.ts);
            StopProfile {
                k0,
                q0: r.q,
                qd0: r.qd,
                deceleration: self.deceleration,
            }
        });
        let t = (k - k0) as f64 * self.ts;
        let r = profile.at(t);
        let done = t >= profile.duration();
        let mut escalation = None;
        let mut standstill = done;
        for i in 0..3 {
            let (e, speed) = ((r.q[i] - q[i]).abs(), qd[i].abs());
            standstill &= e <= self.standstill_window;
            if e > self.max_error {
                escalation = Some(Escalation::Error);
            }
            let reference_at_rest = t >= profile.qd0[i].abs() / self.deceleration;
            let rises = reference_at_rest && speed > self.rest_speed && speed > self.last_speed[i];
            self.rising[i] = if rises { self.rising[i] + 1 } else { 0 };
            if self.rising[i] >= self.rising_samples {
                escalation.get_or_insert(Escalation::Rising);
            }
            self.last_speed[i] = speed;
        }
        if !standstill && t > profile.duration() + self.timeout {
            escalation.get_or_insert(Escalation::Timeout);
        }
        if let Some(e) = escalation {
            self.outcome = Some(StopReached {
                category: 0,
                k,
                escalation: Some(e),
            });
            return true;
        }
        if standstill && self.outcome.is_none() {
            self.outcome = Some(StopReached {
                category: self.category,
                k,
                escalation: None,
            });
            return self.category == 1;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default config, stopped at k0 = 1500 (mid-move), and a plant at
    /// `state(profile, k)` from k0 on; the monitor and its first braking k.
    fn run(
        category: u8,
        samples: u64,
        state: impl Fn(&StopProfile, u64) -> ([f64; 3], [f64; 3]),
    ) -> (StopMonitor, Option<u64>) {
        let mut cfg = Config::paper();
        cfg.safety.stop_category = category;
        let k0 = 1500;
        let r = Reference::from_config(&cfg.reference).at_sample(k0 as i64, cfg.timing.ts);
        let profile = StopProfile {
            k0,
            q0: r.q,
            qd0: r.qd,
            deceleration: cfg.safety.stop_deceleration,
        };
        let mut m = StopMonitor::new(&cfg);
        let mut first = None;
        for k in 0..samples {
            // Far off before k0: the monitor is idle until the stop begins.
            let (q, qd) = if k < k0 {
                ([9.0; 3], [9.0; 3])
            } else {
                state(&profile, k)
            };
            let brake = m.step(k, (k >= 1200).then_some(k0), &q, &qd);
            assert!(!brake || k >= k0, "no braking before the stop: k {k}");
            if brake && first.is_none() {
                first = Some(k);
            }
            if first.is_some() {
                assert!(brake, "latched: k {k}");
            }
        }
        assert_eq!(m.profile, Some(profile), "the controller's profile");
        (m, first)
    }

    /// A plant that tracks the profile exactly.
    fn follows(p: &StopProfile, k: u64) -> ([f64; 3], [f64; 3]) {
        let r = p.at((k - p.k0) as f64 * 0.001);
        (r.q.into(), r.qd.into())
    }

    fn rest_k(p: &StopProfile) -> u64 {
        p.k0 + (p.duration() / 0.001).ceil() as u64
    }

    #[test]
    fn a_stop_that_reaches_rest_holds_in_category_2_and_brakes_in_category_1() {
        let (m, brake) = run(2, 3000, follows);
        let p = m.profile.unwrap();
        assert!(
            p.duration() > 0.05,
            "a stop from mid-move: {}",
            p.duration()
        );
        let o = m.outcome().unwrap();
        assert_eq!((o.category, o.escalation, brake), (2, None, None));
        assert!(o.k >= rest_k(&p) && o.k <= rest_k(&p) + 1, "{o:?}");
        let (m, brake) = run(1, 3000, follows);
        let o = m.outcome().unwrap();
        assert_eq!((o.category, o.escalation, brake), (1, None, Some(o.k)));
    }

    #[test]
    fn an_error_past_the_bound_escalates_at_once() {
        let (m, brake) = run(2, 3000, |p, k| {
            let (mut q, qd) = follows(p, k);
            // The error grows 0.7 mrad a sample from k0 + 10.
            q[1] += (k.saturating_sub(p.k0 + 10)) as f64 * 0.7e-3;
            (q, qd)
        });
        let o = m.outcome().unwrap();
        // |e| = 0.0301 > 0.03 rad at k0 + 53 (0.0294 the sample before).
        assert_eq!((o.category, o.escalation), (0, Some(Escalation::Error)));
        assert_eq!((o.k, brake), (1553, Some(1553)));
    }

    #[test]
    fn a_stop_short_of_standstill_after_its_time_escalates_on_the_timeout() {
        let (m, brake) = run(2, 3000, |p, k| {
            let (mut q, qd) = follows(p, k);
            // Joint 3 held 0.01 rad off: outside the 0.005 rad window,
            // inside the 0.03 rad error bound.
            q[2] += 0.01;
            (q, qd)
        });
        let p = m.profile.unwrap();
        let o = m.outcome().unwrap();
        assert_eq!((o.category, o.escalation), (0, Some(Escalation::Timeout)));
        let due = p.k0 + ((p.duration() + 0.5) / 0.001) as u64;
        assert!(o.k >= due && o.k <= due + 2, "{o:?}, due {due}");
        assert_eq!(brake, Some(o.k));
    }

    #[test]
    fn a_speed_rising_at_rest_escalates_after_n_samples() {
        let start = 2000;
        let (m, brake) = run(2, 3000, |p, k| {
            let (q, mut qd) = follows(p, k);
            if k >= start {
                qd[0] = 0.02 + (k - start) as f64 * 1e-4;
            }
            (q, qd)
        });
        let o = m.outcome().unwrap();
        assert_eq!((o.category, o.escalation), (0, Some(Escalation::Rising)));
        // Rising from start (from rest to 0.02 rad/s): the 50th in a row.
        assert_eq!((o.k, brake), (start + 49, Some(start + 49)));
    }

    #[test]
    fn a_hold_that_chatters_in_its_window_is_at_standstill() {
        let (m, brake) = run(2, 3000, |p, k| {
            let (mut q, mut qd) = follows(p, k);
            // delay-plus-1's hold: 1 mrad at 25 Hz on joint 1.
            let w = 2.0 * std::f64::consts::PI * 25.0;
            let t = k as f64 * 0.001;
            q[0] += 1e-3 * (w * t).sin();
            qd[0] += 1e-3 * w * (w * t).cos();
            (q, qd)
        });
        let o = m.outcome().unwrap();
        assert_eq!((o.category, o.escalation, brake), (2, None, None));
    }

    #[test]
    fn no_stop_no_verdict() {
        let mut m = StopMonitor::new(&Config::paper());
        for k in 0..5000 {
            assert!(!m.step(k, None, &[1.0; 3], &[5.0; 3]));
        }
        assert_eq!(m.outcome(), None);
    }
}
