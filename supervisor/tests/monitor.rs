//! The supervisor's bookkeeping, in-process, and its CLI's bad input.

use std::path::PathBuf;
use std::process::Command;

use rrr_common::msg::*;
use rrr_common::Config;
use rrr_supervisor::Monitor;

fn cfg() -> Config {
    Config::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/default.toml")).unwrap()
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
    let out = Command::new(env!("CARGO_BIN_EXE_rrr-supervisor"))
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
