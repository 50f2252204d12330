//! `rrr-controller`: observer + DSMC/PD + computed torque.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use rrr_common::cli::{bad_input, runtime_failure, ConfigArgs, Overrides};
use rrr_common::{rt, transport};
use rrr_controller::process::{ControllerLoop, Outcome};
use rrr_controller::{calibrate_cli, gains};

#[global_allocator]
static ALLOC: rrr_common::alloc::CountingAllocator = rrr_common::alloc::CountingAllocator;

const PROGRAM: &str = "rrr-controller";

#[derive(Parser)]
#[command(name = PROGRAM, version, about = "DSMC / PD controller of the rrr system")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run as the controller process of the trio: observer + DSMC/PD + computed torque.
    Run {
        #[command(flatten)]
        overrides: Overrides,
    },
    /// Section IV: mu_i = margin * max|vbar_i| from a PD run's trajectory.csv,
    /// sigma_i from condition (vi); writes the config with both set.
    Calibrate {
        /// Directory of the PD run (holds trajectory.csv).
        #[arg(long)]
        run: PathBuf,
        #[command(flatten)]
        config: ConfigArgs,
        /// The calibrated config to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Print the controller and observer gains as JSON, or with --beta-sweep
    /// the table of Fig. 1 (kappa_p, kappa_d and 2 sqrt(kappa_p) against beta).
    Gains {
        #[command(flatten)]
        config: ConfigArgs,
        #[arg(long)]
        beta_sweep: bool,
        /// With --beta-sweep: JSON instead of a text table.
        #[arg(long)]
        json: bool,
    },
}

fn run(overrides: Overrides) -> ExitCode {
    let cfg = match overrides.load() {
        Ok(c) => c,
        Err(e) => return bad_input(PROGRAM, e),
    };
    for fault in cfg.faults.active_controller() {
        eprintln!("{PROGRAM}: FAULT INJECTION ON: {fault}");
    }
    rt::install_termination_handler();
    let node = match transport::node(&transport::Names::new(&cfg.services.prefix), "controller") {
        Ok(n) => n,
        Err(e) => return runtime_failure(PROGRAM, e),
    };
    let mut lp = match ControllerLoop::new(&cfg, &node) {
        Ok(l) => l,
        Err(e) => return runtime_failure(PROGRAM, e),
    };
    if let Err(e) = lp.wait_for_plant(cfg.timing.peer_timeout) {
        return runtime_failure(PROGRAM, e);
    }
    let _rt = rt::setup(PROGRAM, &cfg.rt.controller);

    let outcome = match lp.run() {
        Ok(o) => o,
        Err(e) => return runtime_failure(PROGRAM, e),
    };

    let s = lp.stats;
    eprintln!(
        "{PROGRAM}: answered {} samples ({}), {} gaps, {} stale, {} loop allocations",
        s.answered,
        cfg.controller.law.name(),
        s.gaps,
        s.stale,
        lp.loop_allocations()
    );
    match outcome {
        Outcome::Finished => ExitCode::SUCCESS,
        Outcome::PlantAborted => {
            eprintln!("{PROGRAM}: the plant stopped the run early");
            ExitCode::SUCCESS
        }
        Outcome::Terminated => {
            eprintln!(
                "{PROGRAM}: stopped by {}",
                rt::termination_signal().unwrap_or("signal")
            );
            ExitCode::SUCCESS
        }
        Outcome::PlantLost => runtime_failure(
            PROGRAM,
            format!("the plant is gone (last sample k = {:?})", s.last_k),
        ),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Run { overrides } => run(overrides),
        Cmd::Calibrate { run, config, out } => calibrate_cmd(&run, &config, &out),
        Cmd::Gains {
            config,
            beta_sweep,
            json,
        } => gains_cmd(config, beta_sweep, json),
    }
}

fn calibrate_cmd(run: &std::path::Path, config: &ConfigArgs, out: &std::path::Path) -> ExitCode {
    // σ is recomputed, so the rules are checked on the calibrated config only.
    let (text, cfg) = match config.load_unchecked() {
        Ok(r) => r,
        Err(e) => return bad_input(PROGRAM, e),
    };
    let v_bar = match calibrate_cli::read_vbar(&run.join("trajectory.csv")) {
        Ok(v) => v,
        Err(e) => return bad_input(PROGRAM, format!("--run: {e}")),
    };
    // μ and σ meet condition (vi) by construction: any rule broken is the input's.
    let (new_text, mu, sigma) = match calibrate_cli::calibrated_config(&text, &cfg, &v_bar) {
        Ok(r) => r,
        Err(e) => return bad_input(PROGRAM, e),
    };
    if let Err(e) = rrr_common::cli::write_file(out, &new_text) {
        return runtime_failure(PROGRAM, e);
    }
    println!(
        "{}",
        serde_json::json!({ "samples": v_bar.len(), "margin": cfg.controller.calibration.margin, "mu": mu, "sigma": sigma, "out": out })
    );
    ExitCode::SUCCESS
}

fn gains_cmd(config: ConfigArgs, beta_sweep: bool, json: bool) -> ExitCode {
    let cfg = match config.load() {
        Ok((_, c)) => c,
        Err(e) => return bad_input(PROGRAM, e),
    };
    if beta_sweep {
        let (rows, crossing) = gains::beta_sweep(cfg.timing.ts);
        if json {
            let out =
                serde_json::json!({ "Ts": cfg.timing.ts, "rows": rows, "crossing_beta": crossing });
            println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
        } else {
            println!("# Fig. 1 at Ts = {} s: eq. (21b)", cfg.timing.ts);
            println!(
                "{:>12} {:>16} {:>16} {:>16}",
                "beta", "kappa_p", "kappa_d", "2*sqrt(kappa_p)"
            );
            for r in &rows {
                println!(
                    "{:>12.4} {:>16.6} {:>16.6} {:>16.6}",
                    r.beta, r.kappa_p, r.kappa_d, r.two_sqrt_kappa_p
                );
            }
            println!("# kappa_d = 2*sqrt(kappa_p) at beta = {crossing:.4}");
        }
    } else {
        match gains::gains(&cfg) {
            Ok(g) => println!("{}", serde_json::to_string_pretty(&g).unwrap_or_default()),
            Err(e) => return bad_input(PROGRAM, e),
        }
    }
    ExitCode::SUCCESS
}
