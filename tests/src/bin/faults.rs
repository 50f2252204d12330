//! `rrr-faults SCENARIO|all|list [--out DIR]`: inject one named fault (or
//! all), run the trio through the real binaries, and judge the behaviour.

use std::path::PathBuf;
use std::process::ExitCode;

use rrr_common::cli::{bad_input, runtime_failure, Exit};
use rrr_tests::faults::{run_scenario, scenarios, table};

const PROGRAM: &str = "rrr-faults";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut which = None;
    let mut out = PathBuf::from("results/faults");
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--out" if i + 1 < args.len() => {
                out = PathBuf::from(&args[i + 1]);
                i += 1;
            }
            a if !a.starts_with('-') && which.is_none() => which = Some(a.to_string()),
            a => {
                return bad_input(
                    PROGRAM,
                    format!("unexpected argument '{a}' (usage: rrr-faults SCENARIO|all|list [--out DIR])"),
                );
            }
        }
        i += 1;
    }
    let all = scenarios();
    let Some(which) = which else {
        return bad_input(PROGRAM, "name a scenario, 'all' or 'list'");
    };
    if which == "list" {
        for s in &all {
            println!("{:<24} {:<9} {}", s.name, s.mode, s.fault);
        }
        return ExitCode::SUCCESS;
    }
    let chosen: Vec<_> = all
        .iter()
        .filter(|s| which == "all" || s.name == which)
        .collect();
    if chosen.is_empty() {
        return bad_input(
            PROGRAM,
            format!("no scenario '{which}' (see 'rrr-faults list')"),
        );
    }
    if let Err(e) = std::fs::create_dir_all(&out) {
        return bad_input(PROGRAM, format!("--out {}: {e}", out.display()));
    }
    let mut verdicts = Vec::new();
    for s in chosen {
        eprintln!("rrr-faults: {} ({}) ...", s.name, s.mode);
        verdicts.push(run_scenario(s, &format!("f{}", std::process::id()), &out));
    }
    let json = serde_json::to_string_pretty(&verdicts).unwrap_or_default();
    if let Err(e) = std::fs::write(out.join("faults.json"), json + "\n") {
        return runtime_failure(PROGRAM, format!("cannot write faults.json: {e}"));
    }
    print!("{}", table(&verdicts));
    if verdicts.iter().all(|v| v.pass) {
        ExitCode::SUCCESS
    } else {
        // The table says which scenario failed.
        Exit::Runtime.into()
    }
}
