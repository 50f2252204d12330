//! `rrr-supervisor`: watches the trio from outside the control path while
//! a writer thread streams `trajectory.csv`, `timing.csv` and `run.mcap`;
//! `report.json` comes last.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use rrr_common::cli::{conclude, start_process, CmdResult, Failure, OrFail, Overrides};
use rrr_common::rt;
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
    /// The loop runs on another host, its telemetry comes over rrr-bridge:
    /// liveness from telemetry silence (safety.remote_silence) only.
    #[arg(long)]
    remote: bool,
    /// Serve the run live to Foxglove (its WebSocket protocol) on ADDR
    /// (default 127.0.0.1:8765): the topics of run.mcap, the config as
    /// parameters, the URDF. Telemetry at every recording.foxglove_every-th sample.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = rrr_common::cli::FOXGLOVE_ADDR)]
    foxglove: Option<String>,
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
    let r = match cli.cmd {
        Some(Cmd::Run { args }) => run(args),
        None => run(cli.run),
    };
    conclude(PROGRAM, r)
}

fn run(args: RunArgs) -> CmdResult {
    let RunArgs {
        overrides,
        out,
        live,
        remote,
        foxglove,
    } = args;
    let foxglove = foxglove
        .as_deref()
        .map(|a| {
            a.parse::<std::net::SocketAddr>().map_err(|e| {
                Failure::bad_input(format!(
                    "--foxglove {a}: must be HOST:PORT, an IP address and a port ({e})"
                ))
            })
        })
        .transpose()?;
    if foxglove.is_some() && !cfg!(feature = "live-viewer") {
        return Err(Failure::bad_input(
            "--foxglove: this rrr-supervisor was built without its live-viewer feature",
        ));
    }
    let (cfg, node) = start_process(PROGRAM, &overrides, "supervisor")?;
    rrr_controller::laws::check(&cfg).map_err(|e| Failure::bad_input(e.to_string()))?;
    std::fs::create_dir_all(&out).map_err(|e| {
        Failure::bad_input(format!(
            "--out {}: cannot create directory: {e}",
            out.display()
        ))
    })?;
    let mut sup = SupervisorLoop::new(&cfg, &node).or_runtime()?;
    if remote {
        sup.set_remote(&cfg);
    }
    rt::ignore_file_size_signal();
    rt::install_operator_stop_handler();
    sup.record_to(&out, &cfg, foxglove).or_runtime()?;
    let _rt = rt::setup(PROGRAM, &cfg.rt.supervisor);
    sup.open_live_view(live);
    if !sup.wait_for_plant().or_runtime()? {
        return Ok(());
    }

    let end = sup.run();

    let report = sup.finish(end);
    outputs::write_run(&out, &sup.mon, &report).or_runtime()?;
    print!("{}", outputs::summary(&report, &out));
    let rec = &report.recording;
    if rec.rows_unwritten > 0 || !rec.errors.is_empty() {
        return Err(Failure::runtime(format!(
            "{} rows could not be recorded: {}",
            rec.rows_unwritten,
            rec.errors.join("; ")
        )));
    }
    match end {
        End::Finished | End::PlantAborted | End::Terminated => Ok(()),
        End::PlantDead => Err(Failure::runtime(format!(
            "the plant died at k = {:?}; recordings are complete up to it",
            report.processes.plant.last_k
        ))),
    }
}
