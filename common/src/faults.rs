//! Fault injection: the `[faults]` config section, and the [`FaultPlan`]
//! that answers for each sample k which fault strikes. The loops ask the
//! plan around their critical step; none of them decides a fault itself.
//!
//! Every decision is a function of (seed, k), so a fault run is
//! reproducible and independent of scheduling.

use serde::{Deserialize, Serialize};

use crate::config::{check, Config, ConfigError, MAX_DELAY};

/// Injectable faults: every one off by default, seeded, and announced
/// loudly by the process that applies it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultConfig {
    /// Seed of the fault generator (independent of the encoder noise).
    pub seed: u64,
    /// Plant: fraction of encoder samples not published.
    pub drop_samples_rate: f64,
    /// Plant: `drop_samples_burst` consecutive samples not published from k = `drop_samples_at`.
    pub drop_samples_burst: u64,
    pub drop_samples_at: u64,
    /// Plant: fraction of torque commands lost on arrival.
    pub drop_commands_rate: f64,
    pub drop_commands_burst: u64,
    pub drop_commands_at: u64,
    /// Plant: measurement delay rises from p to p + `extra_delay` at k = `extra_delay_at`.
    pub extra_delay: usize,
    pub extra_delay_at: u64,
    /// Controller: extra compute time on a fraction of the samples \[s\].
    pub stall: f64,
    pub stall_fraction: f64,
    /// Controller: the command is held back this long before it is sent \[s\].
    pub transport_delay: f64,
    /// Controller: "none", "nan", "inf" or "huge" (20× the limits) torques ...
    pub bad_torque: BadTorque,
    /// ... on `bad_torque_count` samples from k = `bad_torque_at`.
    pub bad_torque_at: u64,
    pub bad_torque_count: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BadTorque {
    None,
    Nan,
    Inf,
    Huge,
}

impl FaultConfig {
    /// The faults the plant applies, for the loud announcement.
    pub fn active_plant(&self) -> Vec<String> {
        let rate = |r: f64, what: &str| {
            (r > 0.0).then(|| format!("dropping {:.1} % of {what}", 100.0 * r))
        };
        let burst = |n: u64, at: u64, what: &str| {
            (n > 0).then(|| format!("dropping {n} {what} from k = {at}"))
        };
        let (d, p) = (self.extra_delay, self.extra_delay_at);
        [
            rate(self.drop_samples_rate, "encoder samples"),
            burst(
                self.drop_samples_burst,
                self.drop_samples_at,
                "encoder samples",
            ),
            rate(self.drop_commands_rate, "torque commands"),
            burst(
                self.drop_commands_burst,
                self.drop_commands_at,
                "torque commands",
            ),
            (d > 0).then(|| format!("measurement delay +{d} samples from k = {p}")),
        ]
        .into_iter()
        .flatten()
        .collect()
    }

    /// The faults the controller applies, for the loud announcement.
    pub fn active_controller(&self) -> Vec<String> {
        let us = |t: f64| t * 1e6;
        let (t, f, b) = (self.stall, self.stall_fraction, self.bad_torque);
        let (n, at) = (self.bad_torque_count, self.bad_torque_at);
        [
            (t > 0.0 && f > 0.0)
                .then(|| format!("stalling {:.0} us on {:.0} % of samples", us(t), 100.0 * f)),
            (self.transport_delay > 0.0).then(|| {
                format!(
                    "holding each command back {:.0} us",
                    us(self.transport_delay)
                )
            }),
            (b != BadTorque::None && n > 0)
                .then(|| format!("sending {b:?} torques on {n} samples from k = {at}")),
        ]
        .into_iter()
        .flatten()
        .collect()
    }

    /// The rules of the `[faults]` section; `delay_samples` is the plant's p.
    pub fn validate(&self, delay_samples: usize) -> Result<(), ConfigError> {
        for (name, v) in [
            ("drop_samples_rate", self.drop_samples_rate),
            ("drop_commands_rate", self.drop_commands_rate),
            ("stall_fraction", self.stall_fraction),
        ] {
            check(
                v.is_finite() && (0.0..=1.0).contains(&v),
                format!("faults.{name}"),
                "must be in [0, 1]",
            )?;
        }
        check(
            self.stall.is_finite() && (0.0..1.0).contains(&self.stall),
            "faults.stall",
            "must be in [0, 1) s",
        )?;
        check(
            self.transport_delay.is_finite() && (0.0..1.0).contains(&self.transport_delay),
            "faults.transport_delay",
            "must be in [0, 1) s",
        )?;
        check(
            delay_samples + self.extra_delay <= MAX_DELAY,
            "faults.extra_delay",
            &format!("makes plant.delay_samples + extra_delay exceed {MAX_DELAY}"),
        )
    }
}

/// Deterministic per-sample fault decisions: a hash of (seed, stream, k),
/// so a fault run is reproducible and independent of scheduling.
pub fn fault_draw(seed: u64, stream: u64, k: u64) -> f64 {
    let mut z =
        seed ^ stream.wrapping_mul(0xA24B_AED4_963E_E407) ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// `fault_draw` streams: one per decision, so the decisions are independent.
const STREAM_DROP_SAMPLE: u64 = 1;
const STREAM_DROP_COMMAND: u64 = 2;
const STREAM_STALL: u64 = 3;

/// The faults of one run, answered per sample k. Pure and allocation-free.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultPlan {
    f: FaultConfig,
    /// The plant's measurement delay p without faults.
    p: usize,
    torque_limit: [f64; 3],
    stall_ns: u64,
    transport_delay_ns: u64,
}

impl FaultPlan {
    pub fn new(cfg: &Config) -> Self {
        let f = cfg.faults.clone();
        Self {
            p: cfg.plant.delay_samples,
            torque_limit: cfg.robot.torque_limit,
            stall_ns: (f.stall * 1e9) as u64,
            transport_delay_ns: (f.transport_delay * 1e9) as u64,
            f,
        }
    }

    /// Plant: y(k) is not published.
    #[inline]
    pub fn drop_sample(&self, k: u64) -> bool {
        let f = &self.f;
        let rate = (f.drop_samples_rate, STREAM_DROP_SAMPLE);
        self.dropped(k, (f.drop_samples_at, f.drop_samples_burst), rate)
    }

    /// Plant: τ(k) is lost on arrival.
    #[inline]
    pub fn drop_command(&self, k: u64) -> bool {
        let f = &self.f;
        let rate = (f.drop_commands_rate, STREAM_DROP_COMMAND);
        self.dropped(k, (f.drop_commands_at, f.drop_commands_burst), rate)
    }

    /// In the burst (from, length), or drawn at the rate from its own stream.
    #[inline]
    fn dropped(&self, k: u64, (at, len): (u64, u64), (rate, stream): (f64, u64)) -> bool {
        in_burst(k, at, len) || (rate > 0.0 && fault_draw(self.f.seed, stream, k) < rate)
    }

    /// Plant: the measurement delay that takes effect at k (p + extra_delay
    /// from `extra_delay_at` on), if it changes now.
    #[inline]
    pub fn delay_change(&self, k: u64) -> Option<usize> {
        let f = &self.f;
        (f.extra_delay > 0 && k == f.extra_delay_at).then_some(self.p + f.extra_delay)
    }

    /// Controller: the extra compute time of sample k \[ns\], counted from
    /// the receipt of y(k).
    #[inline]
    pub fn stall_ns(&self, k: u64) -> Option<u64> {
        let f = &self.f;
        (f.stall > 0.0
            && f.stall_fraction > 0.0
            && fault_draw(f.seed, STREAM_STALL, k) < f.stall_fraction)
            .then_some(self.stall_ns)
    }

    /// Controller: the torque sent instead of τ(k).
    #[inline]
    pub fn bad_torque(&self, k: u64) -> Option<[f64; 3]> {
        let f = &self.f;
        if f.bad_torque == BadTorque::None || !in_burst(k, f.bad_torque_at, f.bad_torque_count) {
            return None;
        }
        Some(match f.bad_torque {
            BadTorque::Nan => [f64::NAN; 3],
            BadTorque::Inf => [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY],
            _ => self.torque_limit.map(|l| 20.0 * l),
        })
    }

    /// Controller: how long every command is held back before it is sent \[ns\].
    #[inline]
    pub fn transport_delay_ns(&self) -> Option<u64> {
        (self.f.transport_delay > 0.0).then_some(self.transport_delay_ns)
    }
}

/// k in [at, at + len).
#[inline]
fn in_burst(k: u64, at: u64, len: u64) -> bool {
    len > 0 && k >= at && k < at + len
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> Config {
        Config::paper()
    }

    #[test]
    fn the_default_config_injects_nothing() {
        let cfg = config();
        let plan = FaultPlan::new(&cfg);
        for k in 0..cfg.samples() {
            assert!(!plan.drop_sample(k) && !plan.drop_command(k), "k = {k}");
            assert_eq!(plan.delay_change(k), None);
            assert_eq!(plan.stall_ns(k), None);
            assert_eq!(plan.bad_torque(k), None);
        }
        assert_eq!(plan.transport_delay_ns(), None);
        assert!(cfg.faults.active_plant().is_empty() && cfg.faults.active_controller().is_empty());
    }

    #[test]
    fn bursts_cover_exactly_their_samples() {
        let mut cfg = config();
        let f = &mut cfg.faults;
        (f.drop_samples_burst, f.drop_samples_at) = (8, 1500);
        (f.drop_commands_burst, f.drop_commands_at) = (3, 10);
        let plan = FaultPlan::new(&cfg);
        let samples: Vec<u64> = (0..4000).filter(|&k| plan.drop_sample(k)).collect();
        assert_eq!(samples, (1500..1508).collect::<Vec<_>>());
        let commands: Vec<u64> = (0..4000).filter(|&k| plan.drop_command(k)).collect();
        assert_eq!(commands, vec![10, 11, 12]);
    }

    #[test]
    fn rates_are_seeded_and_streams_independent() {
        let mut cfg = config();
        (cfg.faults.drop_samples_rate, cfg.faults.drop_commands_rate) = (0.2, 0.2);
        let plan = FaultPlan::new(&cfg);
        let n = 20_000;
        let samples: Vec<bool> = (0..n).map(|k| plan.drop_sample(k)).collect();
        let commands: Vec<bool> = (0..n).map(|k| plan.drop_command(k)).collect();
        let rate = samples.iter().filter(|d| **d).count() as f64 / n as f64;
        assert!((rate - 0.2).abs() < 0.01, "drop rate {rate}");
        assert_ne!(
            samples, commands,
            "two streams must not drop the same samples"
        );
        let fresh = |cfg: &Config| -> Vec<bool> {
            (0..n).map(|k| FaultPlan::new(cfg).drop_sample(k)).collect()
        };
        assert_eq!(samples, fresh(&cfg));
        cfg.faults.seed += 1;
        assert_ne!(samples, fresh(&cfg));
    }

    #[test]
    fn delay_changes_once_at_its_sample() {
        let mut cfg = config();
        (cfg.faults.extra_delay, cfg.faults.extra_delay_at) = (8, 500);
        let plan = FaultPlan::new(&cfg);
        let changes: Vec<(u64, usize)> = (0..2000)
            .filter_map(|k| plan.delay_change(k).map(|d| (k, d)))
            .collect();
        assert_eq!(changes, vec![(500, cfg.plant.delay_samples + 8)]);
    }

    #[test]
    fn controller_faults() {
        let mut cfg = config();
        let f = &mut cfg.faults;
        (f.stall, f.stall_fraction, f.transport_delay) = (700e-6, 0.03, 300e-6);
        (f.bad_torque, f.bad_torque_at, f.bad_torque_count) = (BadTorque::Huge, 1000, 5);
        let plan = FaultPlan::new(&cfg);
        let stalls: Vec<u64> = (0..10_000).filter_map(|k| plan.stall_ns(k)).collect();
        assert!(
            (200..400).contains(&stalls.len()),
            "{} stalls",
            stalls.len()
        );
        assert!(stalls.iter().all(|&s| s == 700_000));
        assert_eq!(plan.transport_delay_ns(), Some(300_000));
        let limit = cfg.robot.torque_limit;
        assert_eq!(plan.bad_torque(999), None);
        assert_eq!(plan.bad_torque(1000), Some(limit.map(|l| 20.0 * l)));
        assert_eq!(plan.bad_torque(1004), Some(limit.map(|l| 20.0 * l)));
        assert_eq!(plan.bad_torque(1005), None);
        cfg.faults.bad_torque = BadTorque::Nan;
        assert!(FaultPlan::new(&cfg)
            .bad_torque(1000)
            .unwrap()
            .iter()
            .all(|t| t.is_nan()));
        cfg.faults.bad_torque = BadTorque::Inf;
        let inf = FaultPlan::new(&cfg).bad_torque(1000).unwrap();
        assert!(inf.iter().all(|t| t.is_infinite()));
        assert_eq!(cfg.faults.active_controller().len(), 3);
    }

    #[test]
    fn the_section_names_the_field_it_breaks() {
        let mut f = config().faults;
        f.stall_fraction = 1.5;
        let e = f.validate(2).unwrap_err();
        assert_eq!(e.to_string(), "faults.stall_fraction must be in [0, 1]");
        f.stall_fraction = 0.0;
        f.extra_delay = MAX_DELAY;
        let e = f.validate(2).unwrap_err();
        assert_eq!(e.field, "faults.extra_delay");
    }
}
