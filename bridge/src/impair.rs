//! A seeded network impairment on what the bridge forwards: delay, jitter,
//! loss. Kernels without the netem qdisc (these VMs) still get a link
//! that bites; where netem exists, `scripts/run-split.sh` uses it instead.

use std::collections::VecDeque;

use rrr_common::lcg::Lcg;
use serde::{Deserialize, Serialize};

/// `delay=5ms,jitter=1ms,loss=1%`: each key optional, SI units in f64.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Impairment {
    /// One-way delay added to every frame \[s\].
    pub delay: f64,
    /// Uniform in ±jitter around the delay \[s\]; order is kept, as a
    /// reliable zenoh link keeps it.
    pub jitter: f64,
    /// Probability that a frame is dropped, in [0, 1].
    pub loss: f64,
}

impl Impairment {
    /// Parse the `--impair` flag. Errors name the key and the rule.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut imp = Self::default();
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| format!("--impair: '{part}' is not key=value"))?;
            match key {
                "delay" => imp.delay = duration(key, value)?,
                "jitter" => imp.jitter = duration(key, value)?,
                "loss" => {
                    let v = value.strip_suffix('%').ok_or_else(|| {
                        format!("--impair loss: '{value}' must be a percentage such as 1%")
                    })?;
                    let p: f64 = v
                        .parse()
                        .map_err(|_| format!("--impair loss: '{value}' is not a number"))?;
                    if !(0.0..=100.0).contains(&p) {
                        return Err(format!("--impair loss: {value} must be within 0%..100%"));
                    }
                    imp.loss = p / 100.0;
                }
                _ => {
                    return Err(format!(
                        "--impair: unknown key '{key}' (delay, jitter, loss)"
                    ))
                }
            }
        }
        if imp.jitter > imp.delay {
            return Err("--impair jitter: must not exceed the delay".into());
        }
        Ok(imp)
    }

    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }
}

fn duration(key: &str, value: &str) -> Result<f64, String> {
    let (num, scale) = if let Some(v) = value.strip_suffix("ms") {
        (v, 1e-3)
    } else if let Some(v) = value.strip_suffix("us") {
        (v, 1e-6)
    } else if let Some(v) = value.strip_suffix('s') {
        (v, 1.0)
    } else {
        return Err(format!(
            "--impair {key}: '{value}' needs a unit (s, ms, us)"
        ));
    };
    let v: f64 = num
        .parse()
        .map_err(|_| format!("--impair {key}: '{value}' is not a number"))?;
    if !v.is_finite() || v < 0.0 {
        return Err(format!("--impair {key}: {value} must be >= 0 and finite"));
    }
    Ok(v * scale)
}

/// Frames held back until their due time, in order, or dropped.
pub struct Impairer {
    imp: Impairment,
    rng: Lcg,
    held: VecDeque<(u64, Vec<u8>)>,
    last_due_ns: u64,
    pub dropped: u64,
}

impl Impairer {
    pub fn new(imp: Impairment, seed: u64) -> Self {
        Self {
            imp,
            rng: Lcg(seed),
            held: VecDeque::new(),
            last_due_ns: 0,
            dropped: 0,
        }
    }

    /// A frame to forward at `now_ns`: dropped, or held until due.
    pub fn offer(&mut self, now_ns: u64, frame: Vec<u8>) {
        if self.imp.loss > 0.0 && self.rng.uniform(0.0, 1.0) < self.imp.loss {
            self.dropped += 1;
            return;
        }
        let jitter = if self.imp.jitter > 0.0 {
            self.rng.uniform(-self.imp.jitter, self.imp.jitter)
        } else {
            0.0
        };
        let due = now_ns + ((self.imp.delay + jitter).max(0.0) * 1e9) as u64;
        self.last_due_ns = self.last_due_ns.max(due);
        self.held.push_back((self.last_due_ns, frame));
    }

    /// The next frame due by `now_ns`.
    pub fn due(&mut self, now_ns: u64) -> Option<Vec<u8>> {
        match self.held.front() {
            Some((due, _)) if *due <= now_ns => self.held.pop_front().map(|(_, f)| f),
            _ => None,
        }
    }

    /// When the next held frame falls due.
    pub fn next_due_ns(&self) -> Option<u64> {
        self.held.front().map(|(d, _)| *d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_flag_parses_and_bad_values_name_their_key() {
        let i = Impairment::parse("delay=5ms,jitter=1ms,loss=1%").unwrap();
        assert_eq!(
            i,
            Impairment {
                delay: 5e-3,
                jitter: 1e-3,
                loss: 0.01
            }
        );
        assert!(Impairment::parse("").unwrap().is_none());
        for (bad, key) in [
            ("delay=5", "delay"),
            ("loss=1", "loss"),
            ("loss=200%", "loss"),
            ("jitter=2ms,delay=1ms", "jitter"),
            ("speed=1ms", "speed"),
            ("delay=-1ms", "delay"),
        ] {
            let e = Impairment::parse(bad).unwrap_err();
            assert!(e.contains(key), "{bad}: {e}");
        }
    }

    #[test]
    fn frames_come_out_in_order_after_the_delay_and_loss_is_seeded() {
        let imp = Impairment {
            delay: 5e-3,
            jitter: 1e-3,
            loss: 0.1,
        };
        let run = |seed| {
            let mut i = Impairer::new(imp, seed);
            let mut out = Vec::new();
            for n in 0..1000u32 {
                let now = n as u64 * 1_000_000;
                i.offer(now, n.to_le_bytes().to_vec());
                while let Some(f) = i.due(now) {
                    out.push((now, u32::from_le_bytes(f.try_into().unwrap())));
                }
            }
            (out, i.dropped)
        };
        let (out, dropped) = run(7);
        assert_eq!(run(7), (out.clone(), dropped));
        assert!(
            (60..140).contains(&dropped),
            "{dropped} of 1000 dropped at 10 %"
        );
        assert!(out.windows(2).all(|w| w[0].1 < w[1].1), "reordered");
        // Released no earlier than delay − jitter after it was offered.
        assert!(out
            .iter()
            .all(|(t, n)| *t >= *n as u64 * 1_000_000 + 4_000_000));
    }
}
