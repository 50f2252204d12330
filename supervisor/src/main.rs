//! `rrr-supervisor`: watches the trio from outside the control path, then
//! writes `report.json`, `trajectory.csv`, `timing.csv` and the recordings.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use rrr_common::cli::{bad_input, runtime_failure, Overrides};
use rrr_common::rt;
use rrr_common::transport::{self, Names};
use rrr_supervisor::outputs;
use rrr_supervisor::process::{End, SupervisorLoop, PROGRAM};

#[derive(Parser)]
#[command(name = PROGRAM, version, about = "Supervisor of the rrr trio: timing, S^rs, tracking, liveness; report and recordings")]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    /// Without a subcommand: `run` with these flags (e.g. `rrr-supervisor --live`).
    #[command(flatten)]
    run: RunArgs,
}

#[derive(clap::Args, Clone, Debug, Default)]
struct RunArgs {
    #[command(flatten)]
    overrides: Overrides,
    /// Where report.json, trajectory.csv, timing.csv, run.mcap and the .hgrm files go.
    #[arg(long, default_value = "results/run")]
    out: PathBuf,
    /// Live view: a terminal dashboard at ~10 Hz, or a status line per second when stdout is no terminal.
    #[arg(long)]
    live: bool,
}

#[derive(Subcommand)]
enum Cmd {
    /// Watch one run and write its report and recordings.
    Run {
        #[command(flatten)]
        args: RunArgs,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Some(Cmd::Run { args }) => run(args),
        None => run(cli.run),
    }
}

fn run(args: RunArgs) -> ExitCode {
    let RunArgs {
        overrides,
        out,
        live,
    } = args;
    let cfg = match overrides.load() {
        Ok(c) => c,
        Err(e) => return bad_input(PROGRAM, e),
    };
    if let Err(e) = std::fs::create_dir_all(&out) {
        return bad_input(
            PROGRAM,
            format!("--out {}: cannot create directory: {e}", out.display()),
        );
    }
    rt::install_termination_handler();
    let node = match transport::node(&Names::new(&cfg.services.prefix), "supervisor") {
        Ok(n) => n,
        Err(e) => return runtime_failure(PROGRAM, e),
    };
    let mut sup = match SupervisorLoop::new(&cfg, &node) {
        Ok(s) => s,
        Err(e) => return runtime_failure(PROGRAM, e),
    };
    let _rt = rt::setup(PROGRAM, &cfg.rt.supervisor);
    sup.open_live_view(live);
    match sup.wait_for_plant() {
        Ok(true) => {}
        Ok(false) => return ExitCode::SUCCESS,
        Err(e) => return runtime_failure(PROGRAM, e),
    }

    let end = sup.run();

    let report = sup.finish(end);
    if let Err(e) = outputs::write_run(&out, &sup.mon, &report) {
        return runtime_failure(PROGRAM, e);
    }
    print!("{}", outputs::summary(&report, &out));
    match end {
        End::Finished | End::PlantAborted | End::Terminated => ExitCode::SUCCESS,
        End::PlantDead => runtime_failure(
            PROGRAM,
            format!(
                "the plant died at k = {:?}; recordings are complete up to it",
                report.processes.plant.last_k
            ),
        ),
    }
}
