//! `rrr-supervisor`: watches the trio from outside the control path, then
//! writes `report.json`, `trajectory.csv`, `timing.csv` and the recordings.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use rrr_common::cli::{apply_overrides, bad_input, Overrides};
use rrr_common::report::Report;
use rrr_common::rt;
use rrr_common::transport::{self, Names};
use rrr_supervisor::process::{End, SupervisorLoop, PROGRAM};
use rrr_supervisor::Monitor;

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
    if let Err(e) = write_outputs(&out, &sup.mon, &report) {
        return fail(e);
    }
    print_summary(&report, &out);
    match end {
        End::Finished | End::PlantAborted | End::Terminated => ExitCode::SUCCESS,
        End::PlantDead => fail(format!(
            "the plant died at k = {:?}; recordings are complete up to it",
            report.processes.plant.last_k
        )),
    }
}

fn write_outputs(dir: &Path, mon: &Monitor, report: &Report) -> Result<(), String> {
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
    write("report.json", &report.to_json())?;
    Ok(())
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

fn print_summary(r: &Report, out: &Path) {
    let t = &r.timing;
    println!(
        "rrr run: {} {} , {} of {} samples, Ts = {} s",
        r.run.mode.name(),
        r.run.controller.name(),
        r.run.samples,
        r.run.planned_samples,
        r.run.ts
    );
    for (name, h) in [
        ("tick lateness", &t.tick_lateness_ns),
        ("round trip", &t.rtt_ns),
        ("controller compute", &t.controller_compute_ns),
        ("plant -> controller", &t.plant_to_controller_ns),
        ("controller -> plant", &t.controller_to_plant_ns),
    ] {
        println!(
            "  {name:<20} p50 {:>8} us  p99 {:>8} us  p999 {:>8} us  max {:>8} us",
            us(h.p50),
            us(h.p99),
            us(h.p999),
            us(h.max)
        );
    }
    println!(
        "  deadline misses {} (longest run {}), late commands {}, lost telemetry {}",
        t.deadline_misses, t.longest_miss_run, t.late_commands, r.faults.lost_telemetry
    );
    for (i, j) in r.sliding.joints.iter().enumerate() {
        println!(
            "  joint {}: max|e| {:.3e} rad, s inside S^rs {:.2} %, max|s|/s_bound {:.3}, max|y - qbar(k-p)| {:.2e} rad",
            i + 1,
            r.tracking.max_abs_error_rad[i],
            100.0 * j.inside_fraction,
            j.max_abs_s_over_bound,
            r.observer.max_abs_reconstruction_error_rad[i],
        );
    }
    println!(
        "  plant: {}, controller: {}; files in {}",
        r.processes.plant.exit,
        r.processes.controller.exit,
        out.display()
    );
}
