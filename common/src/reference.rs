//! The motion task of Fig. 4: every joint moves `distance` in `duration`
//! on a quintic profile, with zero speed and acceleration at both ends.

use nalgebra::Vector3;

use crate::config::ReferenceConfig;

/// q_r(t), q̇_r(t), q̈_r(t), exact at any t (rest at q0 for t < dwell).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    start: Vector3<f64>,
    distance: Vector3<f64>,
    duration: f64,
    t_begin: f64,
    excitation: Option<Multisine>,
}

/// Σ a·sin(2π f_i t + φ_i) with Schroeder phases φ_i = −π i(i−1)/N (low
/// crest factor, no random generator), shifted per joint to decorrelate them.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Multisine {
    amplitude: f64,
    f0: f64,
    lines: usize,
}

impl Multisine {
    #[inline]
    fn at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let (mut q, mut qd, mut qdd) = (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        let n = self.lines as f64;
        for i in 1..=self.lines {
            let w = 2.0 * std::f64::consts::PI * self.f0 * i as f64;
            for j in 0..3 {
                let m = (i + 7 * j) as f64;
                let phi = -std::f64::consts::PI * m * (m - 1.0) / n;
                let (s, c) = (w * t + phi).sin_cos();
                q[j] += self.amplitude * s;
                qd[j] += self.amplitude * w * c;
                qdd[j] -= self.amplitude * w * w * s;
            }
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
            excitation: (c.excitation_rms > 0.0).then(|| {
                let lines = (c.excitation_max_hz / c.excitation_min_hz).floor().max(1.0) as usize;
                Multisine {
                    amplitude: c.excitation_rms * (2.0 / lines as f64).sqrt(),
                    f0: c.excitation_min_hz,
                    lines,
                }
            }),
        }
    }

    /// At time t \[s\]; before the move it rests at q0, after it at q0 + distance.
    #[inline]
    pub fn at(&self, t: f64) -> RefPoint {
        let tau = ((t - self.t_begin) / self.duration).clamp(0.0, 1.0);
        let inside = t > self.t_begin && t < self.t_begin + self.duration;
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
            q: self.start + self.distance * s,
            qd: self.distance * ds,
            qdd: self.distance * dds,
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
