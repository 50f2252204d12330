//! `rrr-bridge`: the robot's host and the operator's, joined over zenoh.
//! Telemetry goes out from the robot, the supervisor's heartbeat and
//! commands come in; the loop's own traffic never leaves its host. Off
//! loopback the link is mutual TLS with access control by certificate.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Args, Parser, Subcommand};
use rrr_bridge::impair::Impairment;
use rrr_bridge::intrude::{self, Claim, Forge};
use rrr_bridge::{tls, Bridge, BridgeArgs, Endpoint, Side, PROGRAM};
use rrr_common::cli::{conclude, CmdResult, Failure, OrFail, Overrides};

#[derive(Parser)]
#[command(
    name = PROGRAM,
    version,
    about = "Bridge one rrr prefix's telemetry and supervisor services to zenoh (iceoryx2 link tunnel wire format), over mutual TLS off loopback",
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    bridge: BridgeCli,
}

#[derive(Subcommand)]
enum Command {
    /// Make a throw-away CA and a robot and an operator certificate:
    /// ca.pem, robot.pem/robot.key, operator.pem/operator.key.
    Certs(CertsCli),
    /// Dial a bridge as a stranger and forge frames (the split runner's --intrude).
    Intrude(IntrudeCli),
}

#[derive(Args)]
struct BridgeCli {
    #[command(flatten)]
    overrides: Overrides,
    /// Which host this is: `robot` (beside plant and controller) or `operator` (beside the supervisor).
    #[arg(long, value_enum, required = true)]
    side: Option<Side>,
    /// Listen on this endpoint: [PROTOCOL/]HOST:PORT, e.g. 10.0.0.1:7447 (quic/ off loopback, tcp/ on it).
    #[arg(long, conflicts_with = "connect", required_unless_present = "connect")]
    listen: Option<String>,
    /// Connect to this endpoint, as --listen (retried until it answers).
    #[arg(long)]
    connect: Option<String>,
    /// Allow plain tcp/ off loopback: anyone who reaches the endpoint joins.
    #[arg(long)]
    insecure: bool,
    /// Also find peers by zenoh's multicast and gossip scouting (off: only the endpoint).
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

#[derive(Args)]
struct CertsCli {
    #[command(flatten)]
    overrides: Overrides,
    /// Where the five PEM files go.
    #[arg(long)]
    out: PathBuf,
    /// An address or DNS name the robot's bridge listens on, which the
    /// operator checks (repeatable; localhost and 127.0.0.1 always).
    #[arg(long = "robot-host")]
    robot_hosts: Vec<String>,
}

#[derive(Args)]
struct IntrudeCli {
    #[command(flatten)]
    overrides: Overrides,
    /// The bridge to dial, e.g. quic/10.0.0.1:7447.
    #[arg(long)]
    connect: String,
    /// The CA the intruder trusts the listener by.
    #[arg(long)]
    ca: PathBuf,
    /// The certificate it shows (none: it shows none).
    #[arg(long, requires = "private_key")]
    certificate: Option<PathBuf>,
    #[arg(long, requires = "certificate")]
    private_key: Option<PathBuf>,
    #[arg(long, value_enum)]
    forge: Forge,
    /// How long it forges, at 1 kHz [s].
    #[arg(long = "for", default_value_t = 0.5)]
    duration: f64,
    /// Write the typed report (JSON) here.
    #[arg(long)]
    report: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // zenoh's own warnings (a refused handshake, a denied message, a
    // dropped frame) into this process's log; RUST_LOG refines them.
    zenoh::init_log_from_env_or("warn");
    conclude(
        PROGRAM,
        match cli.command {
            Some(Command::Certs(c)) => certs(c),
            Some(Command::Intrude(c)) => intruder(c),
            None => run(cli.bridge),
        },
    )
}

fn run(cli: BridgeCli) -> CmdResult {
    let cfg = cli.overrides.load().or_bad_input()?;
    let impairment = Impairment::parse(&cli.impair).map_err(Failure::bad_input)?;
    let (flag, given) = match (&cli.listen, &cli.connect) {
        (Some(e), None) => ("--listen", e),
        (None, Some(e)) => ("--connect", e),
        _ => return Err(Failure::bad_input("give one of --listen or --connect")),
    };
    let e = tls::endpoint(given).map_err(|e| Failure::bad_input(format!("{flag} {e}")))?;
    let identity = tls::security(&e, &cfg.bridge, cli.insecure)
        .map_err(|e| Failure::bad_input(format!("{flag} {e}")))?;
    if identity.is_none() && !tls::on_loopback(&e) {
        eprintln!("{PROGRAM}: warning: --insecure: {e} is plain, unauthenticated: anyone who reaches it can command this prefix's supervisor service and read or forge its telemetry");
    }
    let endpoint = match flag {
        "--listen" => Endpoint::Listen(e),
        _ => Endpoint::Connect(e),
    };
    rrr_common::rt::install_termination_handler();
    let args = BridgeArgs {
        side: cli
            .side
            .ok_or_else(|| Failure::bad_input("--side is required"))?,
        endpoint: endpoint.clone(),
        tls: identity,
        scouting: cli.scouting,
        impairment,
        seed: cli.seed,
    };
    let secured = if args.tls.is_some() {
        ", mutual TLS"
    } else {
        ""
    };
    let mut bridge = Bridge::start(&cfg, &args).or_runtime()?;
    eprintln!(
        "{PROGRAM}: {:?} side of {} on {endpoint:?}{secured}{}",
        bridge.side(),
        bridge.prefix(),
        if impairment.is_none() {
            String::new()
        } else {
            format!(", impaired {impairment:?}")
        }
    );

    bridge.run().or_runtime()?;

    write_json(&bridge.report(), cli.report.as_ref())
}

fn certs(cli: CertsCli) -> CmdResult {
    let cfg = cli.overrides.load().or_bad_input()?;
    let files = tls::certs(&cli.out, &cli.robot_hosts, &cfg.bridge).map_err(Failure::runtime)?;
    write_json(&files, None)
}

fn intruder(cli: IntrudeCli) -> CmdResult {
    let cfg = cli.overrides.load().or_bad_input()?;
    if !(cli.duration.is_finite() && (0.0..=60.0).contains(&cli.duration)) {
        return Err(Failure::bad_input("--for must be 0 to 60 seconds"));
    }
    let claim = Claim {
        ca: cli.ca,
        identity: cli.certificate.zip(cli.private_key),
    };
    let duration = Duration::from_secs_f64(cli.duration);
    let report = intrude::intrude(
        &cfg.services.prefix,
        &cli.connect,
        &claim,
        cli.forge,
        duration,
    )
    .map_err(Failure::runtime)?;
    write_json(&report, cli.report.as_ref())
}

/// A typed result as JSON: to `path`, or to stdout.
fn write_json<T: serde::Serialize>(value: &T, path: Option<&PathBuf>) -> CmdResult {
    let json = serde_json::to_string_pretty(value).map_err(Failure::runtime)?;
    match path {
        Some(p) => std::fs::write(p, json + "\n")
            .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", p.display()))),
        None => {
            println!("{json}");
            Ok(())
        }
    }
}
