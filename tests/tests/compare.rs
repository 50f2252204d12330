//! `rrr-lab compare --quick` (issue 30, item 4) as a smoke test: dsmc and
//! pd through the trio, COMPARE.md's table holds exactly compare.json's
//! numbers, and a bad flag is one line with exit 2.

use std::f64::consts::PI;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

use rrr_lab::compare::render::{num, COLUMNS};
use rrr_lab::compare::types::{Compare, JointMeasures};
use rrr_lab::paper::frf_estimate::C64;
use rrr_tests::{assert_bad_input, assert_success, bin, repo_root, run_bounded, serial};

const LIMIT: Duration = Duration::from_secs(240);

/// The rigid joint at rest, u* → y: Ts²/2·(z+1)/(z−1)²·z⁻², as frf.csv's lines.
fn write_frf(path: &Path) {
    let mut csv = String::from("f_hz,mag_y,phase_y_deg,reliable\n");
    for f in 1..=100 {
        let z = C64::from_polar(1.0, 2.0 * PI * f as f64 * 0.001);
        let p = 0.5e-6 * (z + 1.0) / ((z - 1.0) * (z - 1.0)) / (z * z);
        csv.push_str(&format!("{f},{},{},1\n", p.norm(), p.arg().to_degrees()));
    }
    std::fs::write(path, csv).unwrap();
}

fn compare(args: &[&str]) -> std::process::Output {
    run_bounded(
        Command::new(bin("rrr-lab"))
            .arg("compare")
            .args(args)
            .current_dir(repo_root()),
        "rrr-lab compare",
        LIMIT,
    )
}

/// The numbers of a table row's cells from column 3 on, and the json's.
fn json_cells(j: &JointMeasures, p50: u64, p99: u64) -> Vec<String> {
    let mut v: Vec<String> = [
        j.max_e_motion,
        j.rms_e_motion,
        j.max_e_rest,
        j.rms_e_rest,
        j.e_band_energy,
        j.tau_band_energy,
        j.tau_rms,
        j.tau_variation,
    ]
    .map(num)
    .to_vec();
    v.push(j.inside_srs.map_or("-".into(), num));
    v.extend([p50.to_string(), p99.to_string()]);
    v
}

#[test]
fn quick_compare_of_dsmc_and_pd_writes_a_table_that_is_its_json() {
    let _g = serial();
    for b in ["rrr-plant-sim", "rrr-controller", "rrr-supervisor"] {
        bin(b);
    }
    let dir = std::env::temp_dir().join(format!("rrr-test-compare-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let frf = dir.join("frf.csv");
    write_frf(&frf);
    let out = dir.join("out");
    let prefix = format!("rrr-test-cmp-{}", std::process::id());
    let (o, f) = (out.to_str().unwrap(), frf.to_str().unwrap());
    let args = [
        "--quick", "--out", o, "--laws", "dsmc,pd", "--jobs", "2", "--frf", f, "--prefix", &prefix,
    ];
    assert_success(&compare(&args), "rrr-lab compare --quick");
    let c: Compare =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    let md = std::fs::read_to_string(out.join("COMPARE.md")).unwrap();
    assert_eq!(
        c.laws.iter().map(|l| l.name.as_str()).collect::<Vec<_>>(),
        ["dsmc", "pd"]
    );
    let rows: Vec<Vec<&str>> = md
        .lines()
        .skip_while(|l| !l.starts_with("| law | joint"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| l.trim_matches('|').split('|').map(str::trim).collect())
        .collect();
    assert_eq!(rows.len(), 6, "{md}");
    for (row, (law, joint)) in rows.iter().zip(
        c.laws
            .iter()
            .flat_map(|l| l.joints.iter().enumerate().map(move |(i, j)| (l, (i, j)))),
    ) {
        assert_eq!(row.len(), COLUMNS.len() - 1, "{row:?}");
        assert_eq!(
            (row[0], row[1]),
            (law.name.as_str(), &*(joint.0 + 1).to_string())
        );
        let want = json_cells(joint.1, law.compute_p50_ns, law.compute_p99_ns);
        assert_eq!(row[2..], want[..], "{} joint {}", law.name, joint.0 + 1);
        for (cell, w) in row[2..].iter().zip(&want) {
            if *w != "-" {
                cell.parse::<f64>().unwrap();
            }
        }
    }
    let dsmc = &c.laws[0];
    assert!(dsmc.joints.iter().all(|j| j.inside_srs.is_some()));
    assert!(c.laws[1].joints.iter().all(|j| j.inside_srs.is_none()));
    assert!(dsmc.compute_p99_ns > 0 && dsmc.compute_p99_ns >= dsmc.compute_p50_ns);
    let lim = dsmc.limit.as_ref().expect("dsmc's β limit");
    assert!(lim.points.len() >= 3 && lim.points.iter().all(|p| p.predicted.is_some()));
    assert!(c.laws[1].limit.is_none() && c.laws[1].predicted.is_some());
    assert!(out.join("compare.png").is_file());
    // A law no build knows is bad input.
    let bad = compare(&["--quick", "--out", o, "--laws", "nope"]);
    assert_bad_input(&bad, "compare --laws nope", "--laws nope: no such law");
    let _ = std::fs::remove_dir_all(&dir);
}
