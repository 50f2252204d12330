//! `rrr-supervisor`: watches the trio from outside the control path, then
//! writes `report.json`, `trajectory.csv` and `timing.csv`.

#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use iceoryx2::service::port_factory::PortFactory as _;
use rrr_common::cli::{bad_input, runtime_failure, Overrides};
use rrr_common::msg::*;
use rrr_common::rt::{self, now_ns, sleep_until_ns, terminated};
use rrr_common::transport::{self, Liveness, Names, Services};
use rrr_common::Config;
use rrr_supervisor::live::{LiveState, LiveView};
use rrr_supervisor::{Monitor, ProcessReport};

const PROGRAM: &str = "rrr-supervisor";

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

/// A peer silent this long is looked up in iceoryx2's node list.
const SILENCE_NS: u64 = 20_000_000;
/// After end-of-run, wait this long for the controller's last telemetry.
const DRAIN_NS: u64 = 200_000_000;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum End {
    Finished,
    PlantAborted,
    PlantDead,
    Terminated,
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
    let names = Names::new(&cfg.services.prefix);
    let node = match transport::node(&names, "supervisor") {
        Ok(n) => n,
        Err(e) => return runtime_failure(PROGRAM, e),
    };
    let services = match Services::open(&node, &names, cfg.services.telemetry_buffer) {
        Ok(s) => s,
        Err(e) => return runtime_failure(PROGRAM, e),
    };
    let ports = (|| -> Result<_, String> {
        Ok((
            transport::subscriber(
                &services.telemetry_plant,
                &names.telemetry_plant(),
                cfg.services.telemetry_buffer,
            )?,
            transport::subscriber(
                &services.telemetry_controller,
                &names.telemetry_controller(),
                cfg.services.telemetry_buffer,
            )?,
            transport::publisher(&services.supervisor, &names.supervisor())?,
        ))
    })();
    let (plant_sub, ctrl_sub, heartbeat) = match ports {
        Ok(p) => p,
        Err(e) => return runtime_failure(PROGRAM, e),
    };
    let _rt = rt::setup(PROGRAM, &cfg.rt.supervisor);

    let mut mon = Monitor::new(&cfg);
    let mut view = LiveView::new(live);
    let mut state = LiveState {
        run: "waiting for peers".into(),
        plant: "waiting".into(),
        controller: "waiting".into(),
    };
    // Wait for the plant, bounded.
    let start = now_ns();
    while services
        .telemetry_plant
        .dynamic_config()
        .number_of_publishers()
        == 0
    {
        if terminated() {
            return ExitCode::SUCCESS;
        }
        if now_ns() - start > (cfg.timing.peer_timeout * 1e9) as u64 {
            view.finish();
            return runtime_failure(
                PROGRAM,
                format!(
                    "no plant publishes on {} within {} s (timing.peer_timeout)",
                    names.telemetry_plant(),
                    cfg.timing.peer_timeout
                ),
            );
        }
        view.update(&mon, &state, now_ns(), false);
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    state.plant = "alive".into();
    let silence_ns = (cfg.safety.controller_silence * 1e9) as u64;
    let mut seq = 0u64;
    let mut last_plant_ns = now_ns();
    let mut last_ctrl_ns = now_ns();
    let mut end_seen_ns = None;
    let mut controller_state = "unknown";
    let period = 1_000_000u64;
    let mut next = now_ns();
    let end = loop {
        next += period;
        if !sleep_until_ns(next) || terminated() {
            break End::Terminated;
        }
        let now = now_ns();
        if now > next + 100 * period {
            next = now; // we were stopped: do not try to catch up
        }
        while let Ok(Some(s)) = plant_sub.receive() {
            mon.ingest_plant(s.payload());
            last_plant_ns = now;
        }
        while let Ok(Some(s)) = ctrl_sub.receive() {
            mon.ingest_controller(s.payload());
            last_ctrl_ns = now;
        }
        seq += 1;
        let ack_plant = match &mon.end {
            Some(e) => e.k as i64,
            None => mon.last_plant_k.map_or(-1, |k| k as i64),
        };
        transport::send(
            &heartbeat,
            SupervisorMsg {
                seq,
                heartbeat_ns: now,
                ack_plant_k: ack_plant,
                ack_controller_k: mon.last_controller_k.map_or(-1, |k| k as i64),
                command: if mon.safe_stop.is_some() {
                    COMMAND_SAFE_STOP
                } else {
                    COMMAND_RUN
                },
                joint: mon
                    .safe_stop
                    .as_ref()
                    .and_then(|s| s.joint)
                    .map_or(u32::MAX, |j| j as u32),
            },
        );
        state.run = if mon.safe_stop.is_some() {
            "safe-stopped"
        } else {
            "running"
        }
        .into();
        state.controller = match controller_state {
            "running" => "alive",
            "unknown" => "waiting",
            s => s,
        }
        .into();
        view.update(&mon, &state, now, false);
        if let Some(e) = &mon.end {
            let t = *end_seen_ns.get_or_insert(now);
            let caught_up = e.k == 0 || mon.last_controller_k.is_some_and(|k| k + 1 >= e.k);
            if caught_up || now - t > DRAIN_NS {
                break if e.flags & FLAG_ABORTED != 0 {
                    End::PlantAborted
                } else {
                    End::Finished
                };
            }
            continue;
        }
        if now - last_plant_ns > SILENCE_NS
            && transport::liveness(&names, "plant") != Liveness::Alive
        {
            break End::PlantDead;
        }
        // Dead or hung: the plant's ticks go on, the controller's telemetry does not.
        let plant_running = now - last_plant_ns < SILENCE_NS / 2;
        if plant_running && now - last_ctrl_ns > silence_ns && mon.last_plant_k.is_some() {
            let state = match transport::liveness(&names, "controller") {
                Liveness::Alive => "hung",
                Liveness::Dead | Liveness::Absent => "dead",
            };
            if controller_state != state {
                let k = mon.last_plant_k.unwrap_or(0);
                let silent_ms = (now - last_ctrl_ns) as f64 / 1e6;
                eprintln!(
                    "{PROGRAM}: controller {state} at k = {k}: no telemetry for {silent_ms:.1} ms"
                );
                mon.controller_detected = Some((k, state.to_string(), silent_ms));
                mon.trigger(
                    k,
                    format!("controller {state}: no telemetry for {silent_ms:.1} ms"),
                    None,
                );
            }
            controller_state = state;
        } else if mon.last_controller_k.is_some() && now - last_ctrl_ns < silence_ns {
            controller_state = "running";
        }
    };
    // A last drain: whatever is still queued belongs in the record.
    while let Ok(Some(s)) = plant_sub.receive() {
        mon.ingest_plant(s.payload());
    }
    while let Ok(Some(s)) = ctrl_sub.receive() {
        mon.ingest_controller(s.payload());
    }

    let plant = ProcessReport {
        exit: match end {
            End::Finished => "end_of_run",
            End::PlantAborted => "aborted",
            End::PlantDead => "dead",
            End::Terminated => "unknown",
        }
        .into(),
        last_k: mon.last_plant_k,
        loop_allocations: mon.plant_allocations,
    };
    let controller_exit = match (end, controller_state) {
        (End::Finished | End::PlantAborted, "running" | "unknown") => "finished",
        (_, s) => s,
    };
    let controller = ProcessReport {
        exit: controller_exit.into(),
        last_k: mon.last_controller_k,
        loop_allocations: mon.controller_allocations,
    };
    state.run = match (end, mon.safe_stop.is_some()) {
        (_, true) => "safe-stopped",
        (End::Finished, _) => "finished",
        (End::PlantDead, _) => "plant dead",
        _ => "stopped",
    }
    .into();
    state.plant = plant.exit.clone();
    state.controller = controller.exit.clone();
    view.update(&mon, &state, now_ns(), true);
    view.finish();
    let report = mon.report(plant, controller);
    if let Err(e) = write_outputs(&out, &mon, &report) {
        return runtime_failure(PROGRAM, e);
    }
    print_summary(&cfg, &mon, &report, &out);
    match end {
        End::Finished | End::PlantAborted | End::Terminated => ExitCode::SUCCESS,
        End::PlantDead => runtime_failure(
            PROGRAM,
            format!(
                "the plant died at k = {:?}; recordings are complete up to it",
                mon.last_plant_k
            ),
        ),
    }
}

fn write_outputs(dir: &Path, mon: &Monitor, report: &serde_json::Value) -> Result<(), String> {
    let write = |name: &str, text: &str| {
        let path = dir.join(name);
        let tmp = dir.join(format!(".{name}.tmp"));
        std::fs::write(&tmp, text)
            .and_then(|_| std::fs::rename(&tmp, &path))
            .map_err(|e| format!("cannot write {}: {e}", path.display()))
    };
    write("config.toml", &mon.config_toml)?;
    write("trajectory.csv", &mon.trajectory_csv())?;
    write("timing.csv", &mon.timing_csv())?;
    rrr_supervisor::outputs::write_hgrms(dir, mon)?;
    rrr_supervisor::outputs::write_mcap(&dir.join("run.mcap"), mon)?;
    // The report goes last: its presence means every other file is complete.
    write(
        "report.json",
        &(serde_json::to_string_pretty(report).unwrap_or_default() + "\n"),
    )?;
    Ok(())
}

fn us(v: &serde_json::Value) -> String {
    format!("{:.1}", v.as_u64().unwrap_or(0) as f64 / 1000.0)
}

fn print_summary(cfg: &Config, mon: &Monitor, r: &serde_json::Value, out: &Path) {
    let t = &r["timing"];
    println!(
        "rrr run: {} {} , {} of {} samples, Ts = {} s",
        cfg.timing.mode.name(),
        cfg.controller.law.name(),
        mon.recorded(),
        mon.samples,
        cfg.timing.ts
    );
    for (name, key) in [
        ("tick lateness", "tick_lateness_ns"),
        ("round trip", "rtt_ns"),
        ("controller compute", "controller_compute_ns"),
        ("plant -> controller", "plant_to_controller_ns"),
        ("controller -> plant", "controller_to_plant_ns"),
    ] {
        let h = &t[key];
        println!(
            "  {name:<20} p50 {:>8} us  p99 {:>8} us  p999 {:>8} us  max {:>8} us",
            us(&h["p50"]),
            us(&h["p99"]),
            us(&h["p999"]),
            us(&h["max"])
        );
    }
    println!(
        "  deadline misses {} (longest run {}), late commands {}, lost telemetry {}",
        t["deadline_misses"],
        t["longest_miss_run"],
        t["late_commands"],
        r["faults"]["lost_telemetry"]
    );
    for (i, j) in r["sliding"]["joints"]
        .as_array()
        .into_iter()
        .flatten()
        .enumerate()
    {
        println!(
            "  joint {}: max|e| {:.3e} rad, s inside S^rs {:.2} %, max|s|/s_bound {:.3}, max|y - qbar(k-p)| {:.2e} rad",
            i + 1,
            r["tracking"]["max_abs_error_rad"][i].as_f64().unwrap_or(f64::NAN),
            100.0 * j["inside_fraction"].as_f64().unwrap_or(0.0),
            j["max_abs_s_over_bound"].as_f64().unwrap_or(f64::NAN),
            r["observer"]["max_abs_reconstruction_error_rad"][i].as_f64().unwrap_or(f64::NAN),
        );
    }
    println!(
        "  plant: {}, controller: {}; files in {}",
        r["processes"]["plant"]["exit"],
        r["processes"]["controller"]["exit"],
        out.display()
    );
}
