//! The supervisor's bookkeeping, in-process, and its CLI's bad input.

use std::process::Command;

use rrr_common::msg::*;
use rrr_common::Config;
use rrr_supervisor::Monitor;
use rrr_tests::bin;

fn cfg() -> Config {
    rrr_tests::default_config()
}

fn plant(seq: u64, k: u64, flags: u32) -> PlantTelemetry {
    PlantTelemetry {
        seq,
        k,
        publish_ns: 1000,
        cmd_recv_ns: 21_000,
        ctrl_recv_ns: 6000,
        ctrl_send_ns: 8000,
        ctrl_compute_ns: 2000,
        tick_lateness_ns: 5000,
        flags,
        ..Default::default()
    }
}

#[test]
fn gaps_in_sequence_numbers_count_as_lost_telemetry() {
    let mut m = Monitor::new(&cfg());
    for (seq, k) in [(1, 0), (2, 1), (5, 4), (6, 5)] {
        m.ingest_plant(&plant(seq, k, 0));
    }
    assert_eq!(m.faults.lost_plant_telemetry, 2);
    // Rows wait for their controller messages until the run ends.
    m.settle(true);
    assert_eq!(m.recorded(), 4);
    let r = m.report(Default::default(), Default::default());
    assert_eq!(r.faults.lost_telemetry, 2);
    assert_eq!(r.timing.rtt_ns.p50 / 100, 200);
    assert_eq!(r.timing.plant_to_controller_ns.max / 10, 500);
}

#[test]
fn deadline_misses_and_their_longest_run_are_counted() {
    let mut m = Monitor::new(&cfg());
    let flags = [
        0,
        FLAG_DEADLINE_MISS,
        FLAG_DEADLINE_MISS,
        0,
        FLAG_DEADLINE_MISS,
        FLAG_DEADLINE_MISS,
        FLAG_DEADLINE_MISS,
        0,
    ];
    for (k, f) in flags.iter().enumerate() {
        m.ingest_plant(&plant(k as u64 + 1, k as u64, *f));
    }
    assert_eq!(m.deadline_misses, 5);
    assert_eq!(m.longest_miss_run, 3);
}

#[test]
fn sliding_fraction_counts_from_the_first_entry() {
    let mut m = Monitor::new(&cfg());
    let s = [2.0, 0.5, 0.5, 1.5, 0.5];
    for (k, v) in s.iter().enumerate() {
        m.ingest_controller(&ControllerTelemetry {
            seq: k as u64 + 1,
            k: k as u64,
            signals: ControlSignals {
                s: [*v; 3],
                s_bound: [1.0; 3],
                ..Default::default()
            },
            ..Default::default()
        });
    }
    let j = &m.sliding()[0];
    assert_eq!(j.first_entry_k, Some(1));
    assert_eq!(j.inside_fraction, 0.75);
    assert_eq!(j.max_abs_s_over_bound, 1.5);
}

#[test]
fn bad_input_exits_2() {
    let out = Command::new(bin("rrr-supervisor"))
        .args(["run", "--config", "/nonexistent.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cannot read config /nonexistent.toml") && !err.contains("panicked"),
        "{err}"
    );
}

/// The stop the policy latched: its k, reason and joint.
fn stop(m: &Monitor) -> (u64, String, Option<usize>) {
    let s = m.faults.safe_stop.as_ref().expect("no safe stop");
    (s.k, s.reason.clone(), s.joint)
}

#[test]
fn more_misses_than_the_limit_within_the_window_stop_the_run() {
    let c = cfg();
    let limit = u64::from(c.safety.miss_limit);
    let window = (c.safety.miss_window / c.timing.ts).round() as u64;
    // `limit` misses in every window, spread out: never a stop.
    let mut spread = Monitor::new(&c);
    for k in 0..10 * window {
        let miss = k % (window / limit) == 0;
        spread.ingest_plant(&plant(k + 1, k, if miss { FLAG_DEADLINE_MISS } else { 0 }));
    }
    assert!(spread.deadline_misses >= 10 * limit);
    assert_eq!(spread.faults.safe_stop, None);
    // One more within a window: the stop, at that miss.
    let mut m = Monitor::new(&c);
    for k in 0..=limit {
        assert_eq!(m.faults.safe_stop, None, "stopped before miss {k}");
        m.ingest_plant(&plant(k + 1, k, FLAG_DEADLINE_MISS));
    }
    let (k, reason, joint) = stop(&m);
    assert_eq!((k, joint), (limit, None));
    assert_eq!(
        reason,
        format!("more than {limit} deadline misses within {window} samples")
    );
}

#[test]
fn torque_saturated_longer_than_the_limit_stops_the_run_naming_the_joint() {
    let c = cfg();
    let limit = (c.safety.saturation_time / c.timing.ts).round() as u64;
    let saturated = |seq, k, on: bool| PlantTelemetry {
        saturated: [0, u8::from(on), 0],
        ..plant(seq, k, 0)
    };
    let mut m = Monitor::new(&c);
    // A run of `limit` saturated samples, broken by one free sample: no stop.
    let mut k = 0;
    for on in std::iter::repeat_n(true, limit as usize).chain([false]) {
        m.ingest_plant(&saturated(k + 1, k, on));
        k += 1;
    }
    assert_eq!(m.faults.safe_stop, None);
    for _ in 0..=limit {
        assert_eq!(m.faults.safe_stop, None);
        m.ingest_plant(&saturated(k + 1, k, true));
        k += 1;
    }
    let (at, reason, joint) = stop(&m);
    assert_eq!((at, joint), (k - 1, Some(1)));
    assert_eq!(
        reason,
        format!("torque saturated for more than {limit} samples")
    );
}

#[test]
fn s_outside_srs_longer_than_the_limit_stops_the_run_naming_the_joint() {
    let c = cfg();
    let limit = u64::from(c.safety.srs_exit_samples);
    let sample = |k: u64, s2: f64| ControllerTelemetry {
        seq: k + 1,
        k,
        safe_stop_k: -1,
        signals: ControlSignals {
            s: [0.5, 0.5, s2],
            s_bound: [1.0; 3],
            ..Default::default()
        },
        ..Default::default()
    };
    let mut m = Monitor::new(&c);
    // Outside before the first entry does not count (eq. 19: reaching S^rs).
    for k in 0..2 * limit {
        m.ingest_controller(&sample(k, 2.0));
    }
    m.ingest_controller(&sample(2 * limit, 0.5));
    assert_eq!(m.faults.safe_stop, None);
    let first = 2 * limit + 1;
    for k in first..=first + limit {
        assert_eq!(m.faults.safe_stop, None, "stopped at k {k}");
        m.ingest_controller(&sample(k, -2.0));
    }
    let (at, reason, joint) = stop(&m);
    assert_eq!((at, joint), (first + limit, Some(2)));
    assert_eq!(
        reason,
        format!("s outside S^rs for more than {limit} consecutive samples")
    );
}
