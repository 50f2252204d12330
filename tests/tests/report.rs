//! report.json through the real binaries: it is exactly the typed
//! `Report`, and its tracking error is the one of trajectory.csv and
//! run.mcap, also after a safe stop switches the reference to the stop
//! profile.

use std::path::{Path, PathBuf};

use rrr_common::run_report::Report;
use rrr_tests::{report, serial, trajectory, Trio};

fn lockstep_run(t: &Trio) -> PathBuf {
    let _g = serial();
    t.run_ok("lockstep", "run")
}

#[test]
fn report_json_is_exactly_the_typed_report() {
    let t = Trio::new("golden", &[]);
    let dir = lockstep_run(&t);
    let text = std::fs::read_to_string(dir.join("report.json")).unwrap();
    let written: serde_json::Value = serde_json::from_str(&text).unwrap();
    let typed = Report::from_json(&text).unwrap();
    assert_eq!(serde_json::to_value(&typed).unwrap(), written);
    assert!(typed.run.complete(), "{:?}", typed.run);
}

/// Per joint max |q − q_r| over the rows of trajectory.csv.
fn csv_max_e(csv: &str) -> [f64; 3] {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (q, q_r): (Vec<usize>, Vec<usize>) = (1..=3)
        .map(|i| (col(&format!("q_{i}")), col(&format!("q_r_{i}"))))
        .unzip();
    let mut max = [0.0f64; 3];
    for line in lines {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        for i in 0..3 {
            max[i] = max[i].max((v[q[i]] - v[q_r[i]]).abs());
        }
    }
    max
}

/// Per joint max |e| over run.mcap's /rrr/plant messages (float32), and their count.
fn mcap_max_e(path: &Path) -> ([f64; 3], usize) {
    let bytes = std::fs::read(path).unwrap();
    let (mut max, mut n) = ([0.0f64; 3], 0);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != "/rrr/plant" {
            continue;
        }
        let v = rrr_supervisor::outputs::decode_message(&m.channel.topic, &m.data).unwrap();
        for (i, max) in max.iter_mut().enumerate() {
            *max = max.max(v["e"][i].as_f64().unwrap().abs());
        }
        n += 1;
    }
    (max, n)
}

#[test]
fn after_a_safe_stop_report_csv_and_mcap_agree_on_the_tracking_error() {
    // |e| > 0.1 mrad breaks the rule during the move: the supervisor
    // commands a safe stop and the controller's q_r becomes the stop profile.
    let t = Trio::new("one-e", &[("max_error = 0.05", "max_error = 0.0001")]);
    let dir = lockstep_run(&t);
    let r = report(&dir);
    let stop = r.faults.safe_stop.as_ref().expect("a safe stop");
    assert!(stop.reason.contains("|e| above"), "{stop:?}");
    assert!(r.faults.controlled_stop_k.is_some(), "{:?}", r.faults);
    assert!(r.run.complete(), "{:?}", r.run);

    let csv = trajectory(&dir);
    let (mcap, messages) = mcap_max_e(&dir.join("run.mcap"));
    assert_eq!(messages as u64, r.run.samples);
    assert_eq!(
        csv_max_e(&csv),
        r.tracking.max_abs_error_rad,
        "trajectory.csv"
    );
    // run.mcap is the viewer's record, in float32.
    assert_eq!(
        mcap,
        r.tracking.max_abs_error_rad.map(|e| e as f32 as f64),
        "run.mcap"
    );
}
