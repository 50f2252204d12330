//! `trajectory.csv`: one row per sample k, simulation quantities only, so
//! two runs compare with `cmp`. The supervisor writes it from telemetry,
//! the in-process loop from its own samples: one format, defined here.

use std::fmt::Write;

use crate::msg::{
    ControlSignals, ControllerTelemetry, PlantTelemetry, FLAG_DEADLINE_MISS, FLAG_MEASURED,
};

/// Tracking error e = q − q_r (eq. 6).
#[inline]
pub fn tracking_error(q: &[f64; 3], q_r: &[f64; 3]) -> [f64; 3] {
    core::array::from_fn(|i| q[i] - q_r[i])
}

/// One row of `trajectory.csv`. Units: rad, rad/s, rad/s², Nm, s.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrajectoryRow {
    pub k: u64,
    /// t = k·Ts \[s\]
    pub t: f64,
    /// The reference in effect: the controller's (the stop profile after a
    /// safe stop) when it answered k, else the plant's copy.
    pub q_r: [f64; 3],
    pub y: [f64; 3],
    /// True q(k) and q̇(k) at tick k.
    pub q: [f64; 3],
    pub qd: [f64; 3],
    /// The controller's signals at k; NaN where it did not answer.
    pub ctrl: ControlSignals,
    /// τ the plant took (τ(k−1) held on a miss) and applied after saturation.
    pub tau_cmd: [f64; 3],
    pub tau_applied: [f64; 3],
    pub saturated: [bool; 3],
    pub deadline_miss: bool,
    /// y(k) reached the controller (false: prediction-only step).
    pub measured: bool,
}

/// The header row.
pub fn header() -> String {
    let mut h = String::from("k,t");
    for (g, _) in TrajectoryRow::default().columns() {
        for i in 1..=3 {
            let _ = write!(h, ",{g}_{i}");
        }
    }
    h.push_str(",sat_1,sat_2,sat_3,deadline_miss,measured\n");
    h
}

impl TrajectoryRow {
    /// e(k) = q(k) − q_r(k) (eq. 6) against the reference in effect: the one
    /// tracking error of the report, the recordings and the live view.
    pub fn e(&self) -> [f64; 3] {
        tracking_error(&self.q, &self.q_r)
    }

    /// The per-joint columns of `trajectory.csv` in order, by name.
    #[rustfmt::skip]
    fn columns(&self) -> [(&'static str, [f64; 3]); 13] {
        let c = &self.ctrl;
        [
            ("q_r", self.q_r), ("y", self.y), ("q", self.q), ("qd", self.qd),
            ("e_bar", c.e_bar), ("ed_bar", c.ed_bar), ("v_bar", c.v_bar),
            ("s", c.s), ("s_bound", c.s_bound), ("u_star", c.u_star),
            ("tau_cmd", self.tau_cmd), ("tau_applied", self.tau_applied),
            ("reconstruction", c.reconstruction),
        ]
    }

    /// Append this row; f64 in shortest round-trip form (NaN and inf as
    /// std writes them), so equal rows are equal bytes. zmij, not `{:?}`:
    /// std's float formatting was the supervisor's largest cost in lockstep.
    pub fn write_csv(&self, out: &mut String) {
        let mut f = zmij::Buffer::new();
        out.push_str(itoa::Buffer::new().format(self.k));
        out.push(',');
        out.push_str(f.format(self.t));
        for (_, g) in self.columns() {
            for v in g {
                out.push(',');
                out.push_str(f.format(v));
            }
        }
        for b in self
            .saturated
            .into_iter()
            .chain([self.deadline_miss, self.measured])
        {
            out.push_str(if b { ",1" } else { ",0" });
        }
        out.push('\n');
    }

    /// The row of sample k from the two telemetry streams. Without the
    /// controller's message (lost or never sent) its columns are NaN.
    pub fn from_telemetry(p: &PlantTelemetry, c: Option<&ControllerTelemetry>, ts: f64) -> Self {
        let ctrl = c.map_or(ControlSignals::NAN, |c| c.signals);
        Self {
            k: p.k,
            t: p.k as f64 * ts,
            q_r: c.map_or(p.q_r, |_| ctrl.q_r),
            y: p.y,
            q: p.q,
            qd: p.qd,
            ctrl,
            tau_cmd: p.tau_cmd,
            tau_applied: p.tau_applied,
            saturated: p.saturated.map(|s| s != 0),
            deadline_miss: p.flags & FLAG_DEADLINE_MISS != 0,
            measured: c.is_some_and(|c| c.flags & FLAG_MEASURED != 0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn e_is_taken_against_the_controllers_reference_when_it_answered() {
        let p = PlantTelemetry {
            k: 7,
            q: [1.0, 2.0, 3.0],
            q_r: [0.5, 0.5, 0.5],
            ..Default::default()
        };
        let mut c = ControllerTelemetry {
            k: 7,
            ..Default::default()
        };
        c.signals.q_r = [1.0, 1.5, 3.5];
        let joined = TrajectoryRow::from_telemetry(&p, Some(&c), 1e-3);
        assert_eq!(joined.q_r, c.signals.q_r);
        assert_eq!(joined.e(), [0.0, 0.5, -0.5]);
        let alone = TrajectoryRow::from_telemetry(&p, None, 1e-3);
        assert_eq!(alone.e(), [0.5, 1.5, 2.5]);
        assert!(alone.ctrl.e_bar[0].is_nan());
    }
}
