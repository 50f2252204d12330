//! The Python client (clients/python) through the official iceoryx2
//! bindings, in the venv that scripts/test.sh creates in its cache (venv-iceoryx2-0.10.0)
//! (`RRR_PYTHON` names another interpreter).
//!
//! The layout check keeps the ctypes mirror from drifting from msg.rs; the
//! watch test runs watch.py against a realtime trio and holds its rows
//! against the supervisor's trajectory.csv.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use rrr_common::msg::{layouts, Layouts};
use rrr_tests::{
    assert_all_ok, assert_bad_input, bin, run_cli, serial, trajectory, Proc, Trio, LIMIT,
};
use rrr_tests::{default_config, repo_root};

/// The venv's interpreter; fail, saying how to get it, when it is missing.
fn python() -> PathBuf {
    rrr_tests::cached_tool("RRR_PYTHON", "venv-iceoryx2-0.10.0/bin/python")
}

fn script(name: &str) -> String {
    let p = repo_root().join("clients/python").join(name);
    p.to_str().unwrap().to_string()
}

fn layouts_of(out: &Output, what: &str) -> Layouts {
    assert!(
        out.status.success(),
        "{what} exited {}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{what}: not the layout schema: {e}"))
}

#[test]
fn the_ctypes_mirror_has_the_rust_layout() {
    let rust = layouts_of(
        &run_cli(bin("rrr-lab"), &["msg-layout", "--json"]),
        "rrr-lab msg-layout --json",
    );
    assert_eq!(rust, layouts(), "rrr-lab prints another layout than msg.rs");
    let py = layouts_of(
        &run_cli(python(), &[&script("rrr_msgs.py"), "--layout-json"]),
        "rrr_msgs.py --layout-json",
    );
    // Message by message first, for a failure that names the drifted one.
    let names = |l: &Layouts| {
        l.messages
            .iter()
            .map(|m| m.name.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(names(&py), names(&rust), "the mirror's messages");
    for (p, r) in py.messages.iter().zip(&rust.messages) {
        assert_eq!(p, r, "{}: the ctypes mirror differs", r.name);
    }
    assert_eq!(py, rust);
    let fields: usize = rust.messages.iter().map(|m| m.fields.len()).sum();
    eprintln!(
        "layout check: {} messages, {fields} fields (offset, size, kind), {} constants: equal",
        rust.messages.len(),
        rust.constants.len()
    );
}

#[test]
fn watch_py_refuses_bad_arguments() {
    let py = python();
    let watch = script("watch.py");
    for (args, flag) in [
        (vec!["--csv", "x.csv"], "--prefix"),
        (vec!["--prefix", "p", "--timeout", "0"], "--timeout"),
        (vec!["--prefix", "p", "--timeout", "soon"], "--timeout"),
        (vec!["--prefix", "p", "--buffer", "4"], "--buffer"),
        (vec!["--prefix", "p", "--bogus"], "--bogus"),
    ] {
        let mut all = vec![watch.as_str()];
        all.extend(&args);
        assert_bad_input(&run_cli(&py, &all), &format!("watch.py {args:?}"), flag);
    }
    assert_bad_input(
        &run_cli(&py, &[&script("rrr_msgs.py"), "--json"]),
        "rrr_msgs.py --json",
        "--json",
    );
}

/// A CSV by k: its header and each row's cells.
fn by_k(csv: &str, what: &str) -> (Vec<String>, BTreeMap<u64, Vec<String>>) {
    let mut lines = csv.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or_else(|| panic!("{what} is empty"))
        .split(',')
        .map(String::from)
        .collect();
    assert_eq!(header[0], "k", "{what}");
    let mut rows = BTreeMap::new();
    for l in lines {
        let cells: Vec<String> = l.split(',').map(String::from).collect();
        assert_eq!(cells.len(), header.len(), "{what}: {l}");
        let k: u64 = cells[0].parse().unwrap();
        assert!(rows.insert(k, cells).is_none(), "{what}: k = {k} twice");
    }
    (header, rows)
}

/// Equal floats: the same bits, or both NaN.
fn same(a: &str, b: &str) -> bool {
    match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(x), Ok(y)) => x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()),
        _ => false,
    }
}

#[test]
fn watch_py_records_every_sample_as_the_supervisor_does() {
    let py = python();
    let _one = serial();
    let t = Trio::new("python-watch", &[]);
    let cfg = default_config();
    let csv = t.dir.join("watch.csv");
    let buffer = cfg.services.telemetry_buffer.to_string();
    // Started first: it creates the telemetry services, which the trio
    // must then open with its own settings.
    let mut child = Command::new(&py)
        .arg(script("watch.py"))
        .args(["--prefix", &t.prefix, "--csv", csv.to_str().unwrap()])
        .args(["--timeout", "120", "--buffer", &buffer])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("spawn {}: {e}", py.display()));
    let stderr = child.stderr.take().unwrap();
    let mut watch = Proc::new("watch.py", child);
    let (tx, rx) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line.clone());
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    loop {
        match rx.recv_timeout(Duration::from_secs(30)) {
            Ok(l) if l.contains("subscribed to") => break,
            Ok(_) => {}
            Err(_) => {
                drop(watch);
                panic!(
                    "watch.py never subscribed: {}",
                    reader.join().unwrap_or_default()
                );
            }
        }
    }
    let out = t.out("run");
    let mut trio = t.start("realtime", &out, &[]);
    let res = trio.wait_all(LIMIT);
    assert_all_ok(&res, "realtime trio watched by watch.py");
    let st = watch.wait(LIMIT);
    let err = reader.join().unwrap_or_default();
    assert!(st.success(), "watch.py exited {st}: {err}");
    assert!(err.contains("end of run"), "watch.py: {err}");

    let (th, trows) = by_k(&trajectory(&out), "trajectory.csv");
    let (wh, wrows) = by_k(
        &std::fs::read_to_string(&csv).unwrap(),
        csv.to_str().unwrap(),
    );
    // Every column of trajectory.csv but t (= k·Ts, not in the telemetry).
    let common: Vec<(usize, usize, &str)> = th
        .iter()
        .enumerate()
        .filter_map(|(i, c)| wh.iter().position(|w| w == c).map(|j| (i, j, c.as_str())))
        .collect();
    let missing: Vec<&String> = th.iter().filter(|c| !wh.contains(c)).collect();
    assert_eq!(
        missing,
        ["t"],
        "watch.csv lacks these trajectory.csv columns"
    );

    let samples = cfg.samples();
    let all: Vec<u64> = (0..samples).collect();
    let wks: Vec<u64> = wrows.keys().copied().collect();
    let lost: Vec<&u64> = all.iter().filter(|k| !wrows.contains_key(k)).collect();
    assert!(
        wks == all,
        "watch.py recorded {} of the run's {samples} samples; missing k {:?}{}; its account: {err}",
        wks.len(),
        &lost[..lost.len().min(20)],
        if lost.len() > 20 { " …" } else { "" },
    );
    let tks: Vec<u64> = trows.keys().copied().collect();
    assert!(
        tks == all,
        "trajectory.csv holds {} of {samples} samples: the supervisor lost some",
        tks.len()
    );
    let mut cells = 0;
    for (k, tr) in &trows {
        let wr = &wrows[k];
        for &(i, j, name) in &common {
            assert!(
                same(&tr[i], &wr[j]),
                "k = {k}, {name}: trajectory.csv {} but watch.py {}",
                tr[i],
                wr[j]
            );
            cells += 1;
        }
    }
    eprintln!(
        "watch.py: {} samples (every k of the run) equal trajectory.csv in {} columns ({cells} values)",
        trows.len(),
        common.len()
    );
}
