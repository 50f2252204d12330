//! `--jobs N`: the paper's reproduction and the fault campaign give the
//! results of one job at a time. Lockstep runs are bit-deterministic, so
//! the reproduction with `--lockstep` (PD and DSMC runs too) is compared
//! byte for byte: the calibration, the β sweep's tables and every run's
//! trajectory.csv; lockstep fault scenarios by verdict (pass and outcome),
//! realtime ones by pass: a host stall can add a detection to their outcome
//! with any number of jobs.
//! The two long tests take turns with every trio of the suite (`serial`):
//! their realtime runs must not share the cores.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use rrr_common::config::ClockMode;
use rrr_lab::faults::{scenarios, Verdict};
use rrr_tests::repo_root;
use rrr_tests::{assert_bad_input, bin, bin_dir, report, run_bounded, run_cli, serial};

/// Per script run; the script bounds its children itself.
const LIMIT: Duration = Duration::from_secs(300);

/// A fresh directory of this test process.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rrr-parallel-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn reproduce(args: &[&str]) -> Output {
    for b in [
        "rrr-plant-sim",
        "rrr-controller",
        "rrr-supervisor",
        "rrr-lab",
    ] {
        bin(b);
    }
    run_bounded(
        Command::new("bash")
            .arg(repo_root().join("scripts/reproduce-paper.sh"))
            .args(args)
            .env("RRR_BIN_DIR", bin_dir())
            .current_dir(repo_root()),
        "reproduce-paper.sh",
        LIMIT,
    )
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The names of the run directories in `dir/sweep`, sorted.
fn sweep_runs(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir.join("sweep"))
        .unwrap_or_else(|e| panic!("{}/sweep: {e}", dir.display()))
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// `--quick --lockstep --compare none --jobs N` into `out`; it succeeded
/// and printed the eight step lines in order.
fn reproduce_with(jobs: &str, out: &Path) {
    let res = reproduce(&[
        "--quick",
        "--lockstep",
        "--compare",
        "none",
        "--jobs",
        jobs,
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&res.stdout);
    assert!(
        res.status.success(),
        "--jobs {jobs}: {:?}\nstdout:\n{stdout}\nstderr:\n{}",
        res.status,
        String::from_utf8_lossy(&res.stderr)
    );
    let steps: Vec<usize> = (1..=8)
        .map(|n| {
            stdout
                .find(&format!("] step {n}: "))
                .unwrap_or_else(|| panic!("--jobs {jobs}: no step {n}:\n{stdout}"))
        })
        .collect();
    assert!(
        steps.windows(2).all(|w| w[0] < w[1]),
        "--jobs {jobs}: steps out of order:\n{stdout}"
    );
}

#[test]
fn the_sweep_with_two_jobs_is_the_sweep_with_one() {
    let _g = serial();
    let (one, two) = (scratch("paper-1"), scratch("paper-2"));
    reproduce_with("1", &one);
    reproduce_with("2", &two);
    for d in [&one, &two] {
        for run in ["pd", "dsmc"] {
            assert_eq!(report(&d.join(run)).run.mode, ClockMode::Lockstep, "{run}");
        }
    }

    for f in [
        "pd/trajectory.csv",
        "config/dsmc.toml",
        "dsmc/trajectory.csv",
        "beta_sweep.json",
        "beta_sweep.csv",
        "ident/trajectory.csv",
        "frf.json",
        "loop.json",
    ] {
        assert!(
            read(&one.join(f)) == read(&two.join(f)),
            "{f} differs between --jobs 1 and --jobs 2"
        );
    }
    let runs = sweep_runs(&one);
    assert!(runs.len() >= 4, "{runs:?}");
    assert_eq!(runs, sweep_runs(&two), "the sweeps ran different β");
    for r in &runs {
        let f = format!("sweep/{r}/trajectory.csv");
        let a = read(&one.join(&f));
        assert!(a.len() > 1000, "{f} is empty");
        assert!(
            a == read(&two.join(&f)),
            "{f} differs between --jobs 1 and --jobs 2"
        );
    }
    let _ = std::fs::remove_dir_all(&one);
    let _ = std::fs::remove_dir_all(&two);
}

/// Lockstep ones and realtime ones: the campaign runs the two kinds apart.
const SCENARIOS: &str =
    "drop-samples-burst,drop-commands-burst,bad-torque-nan,kill-controller,transport-delay-600us";

fn campaign(jobs: &str, out: &Path) -> Vec<Verdict> {
    let res = run_bounded(
        Command::new(bin("rrr-lab"))
            .args(["faults", SCENARIOS, "--jobs", jobs, "--out"])
            .arg(out)
            .current_dir(repo_root()),
        "rrr-lab faults",
        LIMIT,
    );
    // Exit 1 if a scenario failed: then the verdicts say which.
    assert!(
        matches!(res.status.code(), Some(0 | 1)),
        "--jobs {jobs}: {:?}: {}",
        res.status,
        String::from_utf8_lossy(&res.stderr)
    );
    serde_json::from_slice(&read(&out.join("faults.json"))).unwrap()
}

#[test]
fn fault_verdicts_with_two_jobs_are_those_with_one() {
    let _g = serial();
    let (one, two) = (scratch("faults-1"), scratch("faults-2"));
    let a = campaign("1", &one);
    let b = campaign("2", &two);
    let names: Vec<&str> = SCENARIOS.split(',').collect();
    for v in [&a, &b] {
        assert_eq!(
            v.iter().map(|x| x.scenario.as_str()).collect::<Vec<_>>(),
            names,
            "faults.json in the order asked"
        );
    }
    let all = scenarios();
    for (x, y) in a.iter().zip(&b) {
        let lockstep = all
            .iter()
            .any(|s| s.name == x.scenario && s.mode == "lockstep");
        // A lockstep verdict is deterministic: it must pass, or two campaigns
        // that fail alike would agree.
        if lockstep {
            assert!(x.pass && y.pass, "{}: {x:?}\n{y:?}", x.scenario);
        }
        let what = |v: &Verdict| (v.pass, lockstep.then(|| v.outcome.clone()));
        assert_eq!(
            what(x),
            what(y),
            "{}: --jobs 1 {x:?}\n--jobs 2 {y:?}",
            x.scenario
        );
    }
    let _ = std::fs::remove_dir_all(&one);
    let _ = std::fs::remove_dir_all(&two);
}

#[test]
fn bad_jobs_exit_2_naming_the_flag() {
    for bad in ["0", "65", "-1", "two", "1.5", "99999999999999999999"] {
        let res = reproduce(&["--jobs", bad, "--out", "/nonexistent/never-written"]);
        assert_bad_input(&res, &format!("reproduce-paper.sh --jobs {bad}"), "--jobs");
        let res = run_cli(
            bin("rrr-lab"),
            &["faults", "all", "--jobs", bad, "--out", "/nonexistent"],
        );
        assert_bad_input(&res, &format!("rrr-lab faults --jobs {bad}"), "--jobs");
    }
    let res = run_cli(
        bin("rrr-lab"),
        &["faults", "kill-plant,no-such", "--jobs", "1"],
    );
    assert_bad_input(&res, "rrr-lab faults kill-plant,no-such", "no-such");
}
