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
            (30.0 * t2 * (1.0 - tau) * (1.0 - tau) / d, 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (d * d))
        } else {
            (0.0, 0.0)
        };
        RefPoint { q: self.start + self.distance * s, qd: self.distance * ds, qdd: self.distance * dds }
    }

    /// At sample k (t = k·Ts); negative k is the rest before the experiment.
    #[inline]
    pub fn at_sample(&self, k: i64, ts: f64) -> RefPoint {
        self.at(k as f64 * ts)
    }
}
