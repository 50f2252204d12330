//! The motion task of Fig. 4: every joint moves `distance` in `duration`
//! on a quintic profile, with zero speed and acceleration at both ends.
//! For long runs, `cycles` repeats it forward and back, each move
//! followed by the `dwell_after` rest.

use nalgebra::Vector3;

use crate::config::{ReferenceConfig, EXCITATION_MAX_BANDS};

/// q_r(t), q̇_r(t), q̈_r(t), exact at any t (rest at q0 for t < dwell).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    start: Vector3<f64>,
    distance: Vector3<f64>,
    duration: f64,
    t_begin: f64,
    /// Moves in the run: 1 (the paper's), or 2·cycles.
    moves: u64,
    /// A move and the rest after it \[s\].
    period: f64,
    excitation: Option<Multisine>,
}

/// Σ a_i·sin(2π f_i t + φ_i) with Schroeder phases φ_i = −π i(i−1)/N (low
/// crest factor, no random generator), shifted per joint to decorrelate them;
/// a_i is the flat `amplitude` times the gain of f_i's band.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Multisine {
    amplitude: f64,
    f0: f64,
    lines: usize,
    /// Band edges \[Hz\] (the first `bands`) and the gain of each band.
    edges: [f64; EXCITATION_MAX_BANDS],
    gains: [f64; EXCITATION_MAX_BANDS + 1],
    bands: usize,
    fade: f64,
}

impl Multisine {
    fn new(c: &ReferenceConfig) -> Self {
        let lines = (c.excitation_max_hz / c.excitation_min_hz).floor().max(1.0) as usize;
        let (mut edges, mut gains) = ([0.0; EXCITATION_MAX_BANDS], [1.0; EXCITATION_MAX_BANDS + 1]);
        let bands = c.excitation_band_hz.len().min(EXCITATION_MAX_BANDS);
        edges[..bands].copy_from_slice(&c.excitation_band_hz[..bands]);
        for (g, &x) in gains.iter_mut().zip(&c.excitation_band_gain) {
            *g = x;
        }
        Self {
            amplitude: c.excitation_rms * (2.0 / lines as f64).sqrt(),
            f0: c.excitation_min_hz,
            lines,
            edges,
            gains,
            bands,
            fade: c.excitation_fade_s,
        }
    }

    /// Line i's amplitude \[rad\].
    #[inline]
    fn line_amplitude(&self, i: usize) -> f64 {
        let f = self.f0 * i as f64;
        let band = self.edges[..self.bands].iter().filter(|&&e| f >= e).count();
        self.amplitude * self.gains[band]
    }

    #[inline]
    fn at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let (mut q, mut qd, mut qdd) = (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        let n = self.lines as f64;
        for i in 1..=self.lines {
            let w = 2.0 * std::f64::consts::PI * self.f0 * i as f64;
            let a = self.line_amplitude(i);
            for j in 0..3 {
                let m = (i + 7 * j) as f64;
                let phi = -std::f64::consts::PI * m * (m - 1.0) / n;
                let (s, c) = (w * t + phi).sin_cos();
                q[j] += a * s;
                qd[j] += a * w * c;
                qdd[j] -= a * w * w * s;
            }
        }
        if self.fade > 0.0 && t < self.fade {
            // x·h with h = (1 − cos(πt/T))/2, 0 before t = 0, and its derivatives.
            let k = std::f64::consts::PI / self.fade;
            let (sn, cs) = (k * t.max(0.0)).sin_cos();
            let (h, hd, hdd) = (0.5 * (1.0 - cs), 0.5 * k * sn, 0.5 * k * k * cs);
            if t <= 0.0 {
                return (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
            }
            return (q * h, qd * h + q * hd, qdd * h + qd * (2.0 * hd) + q * hdd);
        }
        (q, qd, qdd)
    }
}

/// Reference position, speed and acceleration at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefPoint {
    pub q: Vector3<f64>,
    pub qd: Vector3<f64>,
    pub qdd: Vector3<f64>,
}

impl Reference {
    pub fn from_config(c: &ReferenceConfig) -> Self {
        Self {
            start: Vector3::from(c.start),
            distance: Vector3::from(c.distance),
            duration: c.duration,
            t_begin: c.dwell_before,
            moves: c.moves(),
            period: c.duration + c.dwell_after,
            excitation: (c.excitation_rms > 0.0).then(|| Multisine::new(c)),
        }
    }

    /// At time t \[s\]; before the first move it rests at q0, after an
    /// even-numbered (forward) move at q0 + distance, after a backward one
    /// at q0.
    #[inline]
    pub fn at(&self, t: f64) -> RefPoint {
        let since = t - self.t_begin;
        let m = if since > 0.0 {
            ((since / self.period) as u64).min(self.moves - 1)
        } else {
            0
        };
        let local = since - m as f64 * self.period;
        let tau = (local / self.duration).clamp(0.0, 1.0);
        let inside = local > 0.0 && local < self.duration;
        let (base, dir) = if m % 2 == 0 {
            (self.start, 1.0)
        } else {
            (self.start + self.distance, -1.0)
        };
        // s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its derivatives.
        let t2 = tau * tau;
        let t3 = t2 * tau;
        let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
        let (ds, dds) = if inside {
            let d = self.duration;
            (
                30.0 * t2 * (1.0 - tau) * (1.0 - tau) / d,
                60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (d * d),
            )
        } else {
            (0.0, 0.0)
        };
        let mut r = RefPoint {
            q: base + self.distance * (dir * s),
            qd: self.distance * (dir * ds),
            qdd: self.distance * (dir * dds),
        };
        if let Some(m) = &self.excitation {
            let (q, qd, qdd) = m.at(t);
            r.q += q;
            r.qd += qd;
            r.qdd += qdd;
        }
        r
    }

    /// At sample k (t = k·Ts); negative k is the rest before the experiment.
    #[inline]
    pub fn at_sample(&self, k: i64, ts: f64) -> RefPoint {
        self.at(k as f64 * ts)
    }
}

/// The controlled stop: from the reference state at k0, every joint's speed
/// goes to zero at a bounded deceleration, then the position is held. The
/// controller tracks it; the plant's stop monitor (`plant-sim` `stop`)
/// judges the stop against the same profile.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StopProfile {
    pub k0: u64,
    pub q0: Vector3<f64>,
    pub qd0: Vector3<f64>,
    pub deceleration: f64,
}

impl StopProfile {
    /// (q_r, q̇_r, q̈_r) at t seconds after k0.
    #[inline]
    pub fn at(&self, t: f64) -> RefPoint {
        let mut r = RefPoint {
            q: self.q0,
            qd: Vector3::zeros(),
            qdd: Vector3::zeros(),
        };
        for i in 0..3 {
            let v0 = self.qd0[i];
            let a = -v0.signum() * self.deceleration;
            let t_stop = v0.abs() / self.deceleration;
            let tt = t.clamp(0.0, t_stop);
            r.q[i] = self.q0[i] + v0 * tt + 0.5 * a * tt * tt;
            if t < t_stop {
                r.qd[i] = v0 + a * t;
                r.qdd[i] = a;
            }
        }
        r
    }

    /// When the last joint's reference comes to rest, after k0 \[s\].
    pub fn duration(&self) -> f64 {
        self.qd0.abs().max() / self.deceleration
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn reference(cycles: u32) -> (Reference, ReferenceConfig) {
        let mut c = Config::paper().reference;
        c.cycles = cycles;
        (Reference::from_config(&c), c)
    }

    #[test]
    fn cycles_go_forward_and_back_and_end_at_rest_at_q0() {
        let (r, c) = reference(2);
        let q0 = Vector3::from(c.start);
        let q1 = q0 + Vector3::from(c.distance);
        let period = c.duration + c.dwell_after;
        let end_of = |m: f64| c.dwell_before + m * period + c.duration;
        for (m, want) in [(0.0, q1), (1.0, q0), (2.0, q1), (3.0, q0)] {
            let p = r.at(end_of(m));
            assert!((p.q - want).norm() < 1e-12, "move {m}: {:?}", p.q);
            assert_eq!(p.qd, Vector3::zeros());
            // Mid-move: halfway, moving the right way.
            let mid = r.at(end_of(m) - 0.5 * c.duration);
            assert!((mid.q - 0.5 * (q0 + q1)).norm() < 1e-9);
            assert!(mid.qd[0] * if m % 2.0 == 0.0 { 1.0 } else { -1.0 } > 0.0);
        }
        assert!((r.at(1e9).q - q0).norm() < 1e-12);
        let mut cfg = Config::paper();
        cfg.reference.cycles = 2;
        let total = c.dwell_before + 4.0 * period;
        assert_eq!(cfg.samples(), (total / cfg.timing.ts).round() as u64 + 1);
    }

    #[test]
    fn band_gains_scale_each_line_and_gain_one_is_the_flat_multisine() {
        let mut c = Config::paper().reference;
        c.excitation_rms = 1e-5;
        let flat = Multisine::new(&c);
        c.excitation_band_hz = vec![3.0, 13.0];
        c.excitation_band_gain = vec![1.0, 1.0, 1.0];
        let ones = Multisine::new(&c);
        c.excitation_band_gain = vec![40.0, 5.0, 1.0];
        let shaped = Multisine::new(&c);
        for i in 1..=100 {
            assert_eq!(ones.line_amplitude(i), flat.line_amplitude(i));
            let want =
                flat.line_amplitude(i) * [40.0, 5.0, 1.0][(i >= 3) as usize + (i >= 13) as usize];
            assert_eq!(shaped.line_amplitude(i), want, "line {i}");
        }
        for k in 0..200 {
            let t = k as f64 * 1.3e-3;
            assert_eq!(ones.at(t), flat.at(t));
        }
        // One line alone: its amplitude comes out of the sum.
        c.excitation_max_hz = 1.0;
        c.excitation_band_gain = vec![7.0, 1.0, 1.0];
        let one = Multisine::new(&c);
        let peak = (0..1000)
            .map(|k| one.at(k as f64 * 1e-3).0[0].abs())
            .fold(0.0, f64::max);
        assert!(
            (peak - 7.0 * c.excitation_rms * 2f64.sqrt()).abs() < 1e-9,
            "{peak}"
        );
    }

    #[test]
    fn the_fade_in_starts_at_rest_and_ends_on_the_multisine() {
        let mut c = Config::paper().reference;
        c.excitation_rms = 1e-5;
        let plain = Multisine::new(&c);
        c.excitation_fade_s = 0.5;
        let faded = Multisine::new(&c);
        let (q, qd, qdd) = faded.at(0.0);
        assert_eq!((q, qd), (Vector3::zeros(), Vector3::zeros()));
        assert_eq!(qdd, Vector3::zeros());
        for t in [0.5, 0.7, 3.0] {
            assert_eq!(faded.at(t), plain.at(t));
        }
        // Its speed is the derivative of its position.
        let (h, t) = (1e-6, 0.2);
        let dq = (faded.at(t + h).0 - faded.at(t - h).0) / (2.0 * h);
        let ddq = (faded.at(t + h).1 - faded.at(t - h).1) / (2.0 * h);
        assert!((dq - faded.at(t).1).norm() < 1e-6 * faded.at(t).1.norm().max(1e-9));
        assert!((ddq - faded.at(t).2).norm() < 1e-5 * faded.at(t).2.norm().max(1e-9));
    }

    #[test]
    fn band_rules_are_checked() {
        let bad = |edges: Vec<f64>, gains: Vec<f64>| {
            let mut cfg = Config::paper();
            cfg.reference.excitation_band_hz = edges;
            cfg.reference.excitation_band_gain = gains;
            cfg.validate().err().map(|e| e.field)
        };
        assert_eq!(bad(vec![], vec![1.0]), None);
        assert_eq!(bad(vec![2.0, 13.0], vec![9.0, 3.0, 1.0]), None);
        for (edges, gains, field) in [
            (
                vec![13.0, 2.0],
                vec![1.0; 3],
                "reference.excitation_band_hz",
            ),
            (vec![0.0], vec![1.0; 2], "reference.excitation_band_hz"),
            (vec![1.0; 9], vec![1.0; 10], "reference.excitation_band_hz"),
            (vec![2.0], vec![1.0], "reference.excitation_band_gain"),
            (vec![2.0], vec![0.0, 1.0], "reference.excitation_band_gain"),
            (vec![], vec![f64::NAN], "reference.excitation_band_gain"),
        ] {
            assert_eq!(bad(edges, gains).as_deref(), Some(field));
        }
    }

    #[test]
    fn zero_cycles_is_the_papers_single_move_bit_for_bit() {
        let (r, c) = reference(0);
        let t_end = c.dwell_before + c.duration;
        for i in 0..=5000 {
            let t = i as f64 * 1e-3;
            // The paper's profile, written out.
            let tau = ((t - c.dwell_before) / c.duration).clamp(0.0, 1.0);
            let (t2, t3) = (tau * tau, tau * tau * tau);
            let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
            let q = Vector3::from(c.start) + Vector3::from(c.distance) * s;
            assert_eq!(r.at(t).q, q, "t = {t}");
            if t > t_end {
                assert_eq!(r.at(t).qd, Vector3::zeros());
            }
        }
    }
}
