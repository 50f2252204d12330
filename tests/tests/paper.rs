//! `scripts/reproduce-paper.sh --quick` (the door of `rrr-lab paper
//! reproduce`) end to end (issue 7): every file is
//! written, REPORT.md holds a measured value for every statement of the
//! paper, and Fig. 1's data cross at β = (√2 − 1)/Ts ≈ 414.21. Alone in its
//! file, so no other trio runs in this binary while its realtime runs go.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use rrr_common::config::ClockMode;
use rrr_lab::loop_analysis::LoopReport;
use rrr_lab::paper::frf::FrfSummary;
use rrr_lab::paper::sweep::SweepSummary;
use rrr_tests::repo_root;
use rrr_tests::{bin, bin_dir, report, run_bounded};

/// The script's own bound is a few minutes of child timeouts; this one is the test's.
const LIMIT: Duration = Duration::from_secs(600);

fn script() -> PathBuf {
    repo_root().join("scripts/reproduce-paper.sh")
}

/// Run the script in its own process group; on overrun stop the group and fail.
fn run_script(args: &[&str]) -> Output {
    for b in ["rrr-plant-sim", "rrr-controller", "rrr-supervisor"] {
        bin(b);
    }
    run_bounded(
        Command::new("bash")
            .arg(script())
            .args(args)
            .env("RRR_BIN_DIR", bin_dir())
            .current_dir(repo_root()),
        "reproduce-paper.sh",
        LIMIT,
    )
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The table row of REPORT.md whose statement contains `key`: its cells.
fn row<'a>(report: &'a str, key: &str) -> Vec<&'a str> {
    let line = report
        .lines()
        .find(|l| l.starts_with("| ") && l.contains(key))
        .unwrap_or_else(|| panic!("REPORT.md has no row with '{key}':\n{report}"));
    // Split on cell borders, not on the escaped \| inside cells.
    let mut cells = Vec::new();
    let (mut start, bytes) = (1usize, line.as_bytes());
    for i in 1..bytes.len() {
        if bytes[i] == b'|' && bytes[i - 1] != b'\\' {
            cells.push(line[start..i].trim());
            start = i + 1;
        }
    }
    cells
}

#[test]
fn quick_reproduction_writes_every_figure_and_a_measured_report() {
    let _g = rrr_tests::serial();
    let out = std::env::temp_dir().join(format!("rrr-paper-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let res = run_script(&["--quick", "--out", out.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&res.stdout);
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert!(
        res.status.success(),
        "reproduce-paper.sh failed: {:?}\nstdout:\n{stdout}\nstderr:\n{stderr}",
        res.status
    );

    assert_step_lines(&stdout);
    assert!(out.join("sweep/beta_15.81/trajectory.csv").is_file());
    assert_every_file(&out);
    let misses = assert_runs_are_the_papers(&out);
    assert_statements(&out, &misses);
    assert_fig1_data(&out);
    assert_frf_and_sweep(&out);
    assert_loop_analysis(&out);

    let _ = std::fs::remove_dir_all(&out);
}

fn assert_step_lines(stdout: &str) {
    // One progress line per step, with the elapsed time.
    for n in 1..=8 {
        let prefix = format!("step {n}: ");
        let line = stdout
            .lines()
            .find(|l| l.contains(&prefix))
            .unwrap_or_else(|| panic!("no progress line for step {n}:\n{stdout}"));
        assert!(line.starts_with('[') && line.contains(" s] "), "{line}");
    }
    // Values the steps read back from the results, formatted as the script
    // (Python) did: the bisection's β = √(5·50) names its directory.
    assert!(
        stdout.contains("(crossing κd = 2√κp at β = 414.21)"),
        "{stdout}"
    );
    assert!(
        stdout.contains(
            "inside S^rs up to β = 5.0, first out at 15.81; linear loop: unstable from β = 8.66"
        ),
        "{stdout}"
    );
}

fn assert_every_file(out: &Path) {
    // Every file.
    for f in [
        "REPORT.md",
        "paper.json",
        "fig1.png",
        "fig1.csv",
        "fig1.json",
        "fig3.png",
        "frf.csv",
        "frf.json",
        "sensitivity.png",
        "sensitivity.csv",
        "compare.png",
        "laws/COMPARE.md",
        "laws/compare.json",
        "fig4.png",
        "fig5.png",
        "fig6.png",
        "pd_vs_dsmc.png",
        "beta_sweep.png",
        "beta_sweep.csv",
        "beta_sweep.json",
        "loop.json",
        "pd/report.json",
        "pd/trajectory.csv",
        "dsmc/report.json",
        "dsmc/trajectory.csv",
        "ident/report.json",
        "config/dsmc.toml",
    ] {
        let p = out.join(f);
        let len = std::fs::metadata(&p)
            .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
            .len();
        assert!(len > 0, "{} is empty", p.display());
        if f.ends_with(".png") {
            let bytes = std::fs::read(&p).unwrap();
            assert!(
                bytes.starts_with(b"\x89PNG\r\n\x1a\n") && len > 10_000,
                "{} is no drawn PNG ({len} bytes)",
                p.display()
            );
        }
    }
}

fn assert_runs_are_the_papers(out: &Path) -> Vec<u64> {
    // The runs are the paper's: PD realtime, DSMC realtime, complete.
    let mut misses = Vec::new();
    for dir in ["pd", "dsmc"] {
        let r = report(&out.join(dir));
        misses.push(r.timing.deadline_misses);
        assert_eq!(r.run.mode, ClockMode::Realtime, "{dir}");
        assert_eq!(r.run.controller, dir);
        assert!(r.run.complete(), "{dir}: {:?}", r.run);
    }
    misses
}

fn assert_statements(out: &Path, misses: &[u64]) {
    // REPORT.md: every statement with a measured value and a verdict.
    // Statements measured on the two realtime runs (PD, DSMC: rows 1-4, 8,
    // 10) may go either way on a loaded machine (a missed deadline is felt
    // as a real robot would feel it): their verdict is only `yes|no`. The
    // others hold by construction or come from lockstep runs (Fig. 1's
    // algebra, the β sweep, the identification run's FRF), bit-identical
    // for the same config: their exact verdict, here and on the rigid plant.
    const EITHER: Option<(&str, &str)> = None;
    let report = read(&out.join("REPORT.md"));
    assert!(
        report.contains("\n## Beyond the paper\n") && report.contains("| dsmc | beta [rad/s] |"),
        "{report}"
    );
    for (key, exact) in [
        ("Errors of joints 1 and 2", EITHER),
        ("Joint 3's error peaks", EITHER),
        ("State reconstruction", EITHER),
        ("remains within S_i^rs", EITHER),
        ("κd > 2√κp", Some(("yes", "yes"))),
        ("κp < κd for β < 1", Some(("yes", "yes"))),
        ("β_i ≤ 12", Some(("yes", "**no**"))),
        ("Oscillation around 20 Hz", EITHER),
        (
            "peaking around 20 Hz of the sensitivity",
            Some(("**no**", "**no**")),
        ),
        ("chattering", EITHER),
        // The identification run is the full one's (60 s), so its FRF shows
        // the base mode; the rigid plant has none.
        ("A resonance around 28 Hz", Some(("yes", "**no**"))),
        ("time delay ψ = 2Ts", Some(("yes", "yes"))),
    ] {
        let cells = row(&report, key);
        // #, statement, where, measured and verdict here, then the same two
        // on the comparison (rigid) plant.
        assert_eq!(cells.len(), 7, "row '{key}': {cells:?}");
        let (measured, holds) = (cells[3], cells[4]);
        assert!(
            cells[5].chars().any(|c| c.is_ascii_digit()),
            "row '{key}' has no comparison: {cells:?}"
        );
        assert!(
            measured.chars().any(|c| c.is_ascii_digit()),
            "row '{key}' has no measured value: {measured}"
        );
        assert!(!measured.contains("missing"), "row '{key}': {measured}");
        match exact {
            Some(want) => assert_eq!((holds, cells[6]), want, "row '{key}': {cells:?}"),
            None => assert!(
                [holds, cells[6]]
                    .iter()
                    .all(|h| *h == "yes" || *h == "**no**"),
                "row '{key}' has no verdict: {cells:?}"
            ),
        }
    }
    let statements = report
        .split("## Discussion")
        .next()
        .unwrap_or_default()
        .lines()
        .filter(|l| {
            l.split('|')
                .nth(1)
                .is_some_and(|c| c.trim().parse::<u32>().is_ok())
        })
        .count();
    assert_eq!(
        statements, 12,
        "a new statement needs its verdict rule above"
    );
    assert!(
        report.contains("## Discussion") && report.contains("Quick mode"),
        "{report}"
    );
    assert!(report.contains("## Steps and elapsed time"), "{report}");
    assert!(
        report.contains("the same pipeline on the comparison plant (no flexibility"),
        "the rigid plant beside the flexible one: {report}"
    );
    assert!(out.join("compare/REPORT.md").is_file() && out.join("compare/paper.json").is_file());
    assert!(
        row(&report, "β_i ≤ 12")[3].contains("the linear loop at q0"),
        "the predicted limit beside the measured one"
    );
    // The DSMC's error bound holds in any run whose realtime loops met
    // their deadlines.
    if misses == [0, 0] {
        assert_eq!(row(&report, "Errors of joints 1 and 2")[4], "yes");
    } else {
        eprintln!("deadline misses (pd, dsmc) {misses:?}: the error bound is not asserted");
    }
}

fn assert_fig1_data(out: &Path) {
    // Fig. 1's data: κd − 2√κp changes sign at β ≈ 414.21.
    let csv = read(&out.join("fig1.csv"));
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("beta,kappa_p,kappa_d,two_sqrt_kappa_p"));
    let rows: Vec<[f64; 4]> = lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect();
    assert!(
        rows.windows(2).all(|w| w[1][0] > w[0][0]),
        "β must increase"
    );
    let crossing = rows
        .windows(2)
        .find_map(|w| {
            let (a, b) = (w[0][2] - w[0][3], w[1][2] - w[1][3]);
            (a > 0.0 && b <= 0.0).then(|| w[0][0] + (w[1][0] - w[0][0]) * a / (a - b))
        })
        .expect("κd and 2√κp cross in fig1.csv");
    assert!(
        (crossing - 414.21).abs() < 0.5,
        "crossing at β = {crossing}"
    );
    assert!(
        rows.iter().filter(|r| r[0] < 400.0).all(|r| r[2] > r[3]),
        "κd > 2√κp below the crossing"
    );
    assert!(
        rows.iter().any(|r| r[0] <= 1.5) && rows.iter().any(|r| r[0] >= 1e4 * 0.999),
        "the three panels' ranges"
    );
}

fn assert_frf_and_sweep(out: &Path) {
    // The FRF found a resonance and the delay's phase lag; the sweep ran.
    let frf: FrfSummary = serde_json::from_str(&read(&out.join("frf.json"))).unwrap();
    assert!(frf.resonance.is_some(), "{frf:?}");
    let d = frf.delay_samples_y.unwrap();
    assert!(d > 1.5 && d < 3.5, "delay {d} samples");
    // Every line of the multisine, 1 to 100 Hz, passes the reliability rule
    // (the shaped excitation reaches the loop below the crossover too).
    assert_eq!(frf.lines, 100, "{frf:?}");
    assert_eq!(
        frf.reliable_lines, frf.lines,
        "unreliable lines: {:?} Hz",
        frf.unreliable_hz
    );
    let sweep: SweepSummary = serde_json::from_str(&read(&out.join("beta_sweep.json"))).unwrap();
    assert!(sweep.runs >= 4, "{sweep:?}");
}

fn assert_loop_analysis(out: &Path) {
    // The linear loop analysis on both plants, with each one's identified FRF.
    let analyse = |config: &str, frf: &Path| -> LoopReport {
        let res = run_bounded(
            Command::new(bin("rrr-lab"))
                .args([
                    "loop",
                    "--beta-sweep",
                    "--json",
                    "--config",
                    config,
                    "--frf",
                ])
                .arg(frf)
                .current_dir(repo_root()),
            "rrr-lab loop",
            Duration::from_secs(60),
        );
        assert!(
            res.status.success(),
            "{}",
            String::from_utf8_lossy(&res.stderr)
        );
        serde_json::from_slice(&res.stdout).unwrap()
    };
    let flex = analyse("config/default.toml", &out.join("frf.csv"));
    let rigid = analyse("config/rigid.toml", &out.join("compare/frf.csv"));
    assert_eq!(flex.modes_hz.len(), 3, "{flex:?}");
    assert!(flex.predicted_unstable_min.is_some(), "{flex:?}");
    assert!(
        rigid.modes_hz.is_empty() && rigid.predicted_unstable_min.is_none(),
        "{rigid:?}"
    );
    for r in [&flex, &rigid] {
        let fit = r.frf_fit.expect("a two-mass fit to the identified FRF");
        assert!(fit.rms_rel_error.is_finite() && fit.gain > 0.0, "{fit:?}");
    }
    for p in flex.points.iter().chain(&rigid.points) {
        assert!(p.frf_fit_spectral_radius.is_some_and(|r| r > 0.0), "{p:?}");
        assert!(
            p.frf_s_peak.is_some_and(|s| s.0 >= 1.0) && p.model_s_peak.0 >= 1.0,
            "{p:?}"
        );
    }
}

#[test]
fn bad_arguments_exit_2() {
    let res = run_script(&["--bogus"]);
    assert_eq!(
        res.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&res.stderr)
    );
    assert!(String::from_utf8_lossy(&res.stderr).contains("'--bogus'"));
    let res = run_script(&["--out"]);
    assert_eq!(res.status.code(), Some(2));
}
