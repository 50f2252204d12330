//! `rrr-supervisor`: watches the trio from outside the control path, then
//! writes `report.json`, `trajectory.csv`, `timing.csv` and the recordings.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use rrr_common::cli::{apply_overrides, bad_input, Overrides};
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
    /// Draw the figures of a run directory (PNG and SVG, written into it).
    Plot {
        /// A directory written by `run --out`.
        #[arg(long)]
        run: PathBuf,
    },
    /// The paper's figures and REPORT.md from run directories (scripts/reproduce-paper.sh).
    Paper {
        #[command(subcommand)]
        cmd: rrr_supervisor::paper::PaperCmd,
    },
}

fn fail(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("{PROGRAM}: error: {msg}");
    ExitCode::from(1)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Some(Cmd::Run { args }) => run(args),
        Some(Cmd::Plot { run }) => plot(run),
        Some(Cmd::Paper { cmd }) => rrr_supervisor::paper::main(cmd),
        None => run(cli.run),
    }
}

fn plot(run: PathBuf) -> ExitCode {
    match rrr_supervisor::plot::plot_run(&run) {
        Ok(files) => {
            files.iter().for_each(|f| println!("{}", f.display()));
            ExitCode::SUCCESS
        }
        Err(e) => bad_input(PROGRAM, e),
    }
}

fn run(args: RunArgs) -> ExitCode {
    let RunArgs {
        overrides,
        out,
        live,
    } = args;
    let cfg = match apply_overrides(&overrides) {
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
        Err(e) => return fail(e),
    };
    let mut sup = match SupervisorLoop::new(&cfg, &node) {
        Ok(s) => s,
        Err(e) => return fail(e),
    };
    let _rt = rt::setup(PROGRAM, &cfg.rt.supervisor);
    sup.open_live_view(live);
    match sup.wait_for_plant() {
        Ok(true) => {}
        Ok(false) => return ExitCode::SUCCESS,
        Err(e) => return fail(e),
    }

    let end = sup.run();

    let report = sup.finish(end);
    if let Err(e) = outputs::write_run(&out, &sup.mon, &report) {
        return fail(e);
    }
    print!("{}", outputs::summary(&report, &out));
    match end {
        End::Finished | End::PlantAborted | End::Terminated => ExitCode::SUCCESS,
        End::PlantDead => fail(format!(
            "the plant died at k = {:?}; recordings are complete up to it",
            report.processes.plant.last_k
        )),
    }
}
