//! `rrr-faults SCENARIO|all|list [--out DIR]`: inject one named fault (or
//! all), run the trio through the real binaries, and judge the behaviour.

use std::path::PathBuf;
use std::process::ExitCode;

use rrr_tests::faults::{run_scenario, scenarios, table};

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
                eprintln!("rrr-faults: error: unexpected argument '{a}' (usage: rrr-faults SCENARIO|all|list [--out DIR])");
                return ExitCode::from(2);
            }
        }
        i += 1;
    }
    let all = scenarios();
    let Some(which) = which else {
        eprintln!("rrr-faults: error: name a scenario, 'all' or 'list'");
        return ExitCode::from(2);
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
        eprintln!("rrr-faults: error: no scenario '{which}' (see 'rrr-faults list')");
        return ExitCode::from(2);
    }
    if let Err(e) = std::fs::create_dir_all(&out) {
        eprintln!("rrr-faults: error: --out {}: {e}", out.display());
        return ExitCode::from(2);
    }
    let mut verdicts = Vec::new();
    for s in chosen {
        eprintln!("rrr-faults: {} ({}) ...", s.name, s.mode);
        verdicts.push(run_scenario(s, &format!("f{}", std::process::id()), &out));
    }
    let json = serde_json::to_string_pretty(&verdicts).unwrap_or_default();
    if let Err(e) = std::fs::write(out.join("faults.json"), json + "\n") {
        eprintln!("rrr-faults: error: cannot write faults.json: {e}");
        return ExitCode::from(1);
    }
    print!("{}", table(&verdicts));
    if verdicts.iter().all(|v| v.pass) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
