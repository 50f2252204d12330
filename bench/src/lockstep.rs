//! `lockstep.json`, typed: how fast the experiment runs off the clock,
//! through the three processes and in one, timed as whole processes
//! (start included) over repeated runs.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::results::Spread;

/// What `scripts/bench-lockstep.sh` (`rrr-bench-lockstep`) writes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LockstepBench {
    pub config: String,
    /// Simulated time of one experiment: samples × Ts \[s\].
    pub robot_seconds: f64,
    pub samples: u64,
    pub runs: u32,
    /// The three processes in lockstep: from the first spawn to the last exit.
    pub trio: Side,
    /// `rrr-lab run`: plant and controller libraries in one process.
    pub in_process: Side,
    /// The targets: ≥ 30× real time through the trio, ≥ 60× in process.
    pub targets: Vec<SpeedTarget>,
    pub date: String,
}

/// One way of running the experiment, over every run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Side {
    /// Wall time of each run, in order \[s\].
    pub wall_s: Vec<f64>,
    pub wall: Option<Spread>,
    /// robot_seconds / wall, over the runs.
    pub speed: Option<Spread>,
}

impl Side {
    pub fn of(wall_s: Vec<f64>, robot_seconds: f64) -> Self {
        Self {
            wall: Spread::of(wall_s.iter().copied()),
            speed: Spread::of(wall_s.iter().map(|w| robot_seconds / w)),
            wall_s,
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SpeedTarget {
    pub figure: String,
    /// At least this many times real time.
    pub min_speed: f64,
    pub median_speed: Option<f64>,
    pub met: bool,
}

pub const TARGET_TRIO_SPEED: f64 = 30.0;
pub const TARGET_IN_PROCESS_SPEED: f64 = 60.0;

impl LockstepBench {
    /// Fill in the targets from the sides' medians.
    pub fn judge(&mut self) {
        self.targets = [
            (
                "lockstep trio, process start included",
                TARGET_TRIO_SPEED,
                &self.trio,
            ),
            (
                "in-process loop (rrr-lab run)",
                TARGET_IN_PROCESS_SPEED,
                &self.in_process,
            ),
        ]
        .into_iter()
        .map(|(figure, min_speed, side)| {
            let median_speed = side.speed.as_ref().map(|s| s.median);
            SpeedTarget {
                figure: figure.into(),
                min_speed,
                median_speed,
                met: median_speed.is_some_and(|s| s >= min_speed),
            }
        })
        .collect();
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }

    pub fn markdown(&self) -> String {
        let mut md = String::from("# rrr off the clock: lockstep trio and in-process loop\n\n");
        let _ = writeln!(
            md,
            "{} ({} samples, {:.3} s of robot time), {} runs each, interleaved, timed as whole processes. {}\n",
            self.config, self.samples, self.robot_seconds, self.runs, self.date
        );
        md.push_str(
            "| how | wall median (range) | speed median (range) | runs [s] |\n|---|---|---|---|\n",
        );
        for (name, s) in [
            ("trio, lockstep", &self.trio),
            ("in process", &self.in_process),
        ] {
            let f = |x: &Option<Spread>, unit: &str, digits: usize| {
                x.as_ref().map_or("–".into(), |x| {
                    format!(
                        "{:.*}{unit} ({:.*}–{:.*})",
                        digits, x.median, digits, x.min, digits, x.max
                    )
                })
            };
            let runs: Vec<String> = s.wall_s.iter().map(|w| format!("{w:.3}")).collect();
            let _ = writeln!(
                md,
                "| {name} | {} | {} | {} |",
                f(&s.wall, " s", 3),
                f(&s.speed, "×", 1),
                runs.join(", ")
            );
        }
        md.push('\n');
        for t in &self.targets {
            let _ = writeln!(
                md,
                "- {}: {} (at least {}×) — {}",
                t.figure,
                t.median_speed.map_or("–".into(), |v| format!("{v:.1}×")),
                t.min_speed,
                if t.met { "met" } else { "**not met**" }
            );
        }
        md
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speeds_are_robot_time_over_wall_time_judged_on_the_median() {
        let mut b = LockstepBench {
            robot_seconds: 4.5,
            runs: 3,
            trio: Side::of(vec![0.10, 0.20, 0.15], 4.5),
            in_process: Side::of(vec![0.09, 0.05, 0.06], 4.5),
            ..Default::default()
        };
        b.judge();
        assert_eq!(b.trio.speed.as_ref().unwrap().median, 4.5 / 0.15);
        assert_eq!(b.in_process.wall.as_ref().unwrap().median, 0.06);
        assert_eq!(
            b.targets.iter().map(|t| t.met).collect::<Vec<_>>(),
            [true, true]
        );
        b.in_process = Side::of(vec![0.09], 4.5);
        b.judge();
        assert!(!b.targets[1].met);
        let md = b.markdown();
        assert!(
            md.contains("| trio, lockstep | 0.150 s (0.100–0.200) | 30.0× (22.5–45.0) |"),
            "{md}"
        );
        assert!(md.contains("**not met**"), "{md}");
        let back: LockstepBench = serde_json::from_str(&b.to_json()).unwrap();
        assert_eq!(back, b);
    }
}
