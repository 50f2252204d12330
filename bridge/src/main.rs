//! `rrr-bridge`: the robot's host and the operator's, joined over zenoh.
//! Telemetry goes out from the robot, the supervisor's heartbeat and
//! commands come in; the loop's own traffic never leaves its host.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use rrr_bridge::impair::Impairment;
use rrr_bridge::{Bridge, BridgeArgs, Endpoint, Side, PROGRAM};
use rrr_common::cli::{conclude, CmdResult, Failure, OrFail, Overrides};

#[derive(Parser)]
#[command(name = PROGRAM, version, about = "Bridge one rrr prefix's telemetry and supervisor services to zenoh (iceoryx2 link tunnel wire format)")]
struct Cli {
    #[command(flatten)]
    overrides: Overrides,
    /// Which host this is: `robot` (beside plant and controller) or `operator` (beside the supervisor).
    #[arg(long, value_enum)]
    side: Side,
    /// Listen on this zenoh endpoint, e.g. tcp/10.0.0.1:7447.
    #[arg(long, conflicts_with = "connect", required_unless_present = "connect")]
    listen: Option<String>,
    /// Connect to this zenoh endpoint, e.g. tcp/10.0.0.1:7447 (retried until it answers).
    #[arg(long)]
    connect: Option<String>,
    /// Also find peers by zenoh's multicast scouting (off: only the endpoint).
    #[arg(long)]
    scouting: bool,
    /// Impair what this side forwards: "delay=5ms,jitter=1ms,loss=1%".
    #[arg(long, default_value = "")]
    impair: String,
    /// Seed of the impairment's draws.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write the typed report (JSON) here at the end.
    #[arg(long)]
    report: Option<PathBuf>,
}

fn main() -> ExitCode {
    conclude(PROGRAM, run(Cli::parse()))
}

fn run(cli: Cli) -> CmdResult {
    let cfg = cli.overrides.load().or_bad_input()?;
    let impairment = Impairment::parse(&cli.impair).map_err(Failure::bad_input)?;
    let endpoint = match (cli.listen, cli.connect) {
        (Some(e), None) => Endpoint::Listen(e),
        (None, Some(e)) => Endpoint::Connect(e),
        _ => return Err(Failure::bad_input("give one of --listen or --connect")),
    };
    let (Endpoint::Listen(e) | Endpoint::Connect(e)) = &endpoint;
    if !e.contains('/') {
        return Err(Failure::bad_input(format!(
            "--listen/--connect {e}: a zenoh endpoint is PROTOCOL/ADDRESS, e.g. tcp/10.0.0.1:7447"
        )));
    }
    rrr_common::rt::install_termination_handler();
    let args = BridgeArgs {
        side: cli.side,
        endpoint: endpoint.clone(),
        scouting: cli.scouting,
        impairment,
        seed: cli.seed,
    };
    let mut bridge = Bridge::start(&cfg, &args).or_runtime()?;
    eprintln!(
        "{PROGRAM}: {:?} side of {} on {endpoint:?}{}",
        bridge.side(),
        bridge.prefix(),
        if impairment.is_none() {
            String::new()
        } else {
            format!(", impaired {impairment:?}")
        }
    );

    bridge.run().or_runtime()?;

    let report = bridge.report();
    let json = serde_json::to_string_pretty(&report).map_err(Failure::runtime)?;
    match cli.report {
        Some(p) => std::fs::write(&p, json + "\n")
            .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", p.display())))?,
        None => println!("{json}"),
    }
    Ok(())
}
