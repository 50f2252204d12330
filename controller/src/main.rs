//! `rrr-controller`: observer + a registered control law + computed torque.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;
use rrr_common::cli::{
    conclude, parse_command, start_process, CmdResult, ConfigArgs, Failure, OrFail, Overrides,
};
use rrr_common::config::ClockMode;
use rrr_common::rt;
use rrr_controller::process::{ControllerLoop, Outcome};
use rrr_controller::{calibrate_cli, gains, laws};

#[global_allocator]
static ALLOC: rrr_common::alloc::CountingAllocator = rrr_common::alloc::CountingAllocator;

const ABOUT: &str =
    "The controller of the rrr system: observer, a control law (dsmc, pd, …) and computed torque";
const PROGRAM: &str = "rrr-controller";

#[derive(Subcommand)]
enum Cmd {
    /// Run as the controller process of the trio: observer + the control law of controller.law + computed torque.
    Run(Overrides),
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

fn run(overrides: Overrides) -> CmdResult {
    let (cfg, node) = start_process(PROGRAM, &overrides, "controller")?;
    laws::check(&cfg).map_err(|e| Failure::bad_input(e.to_string()))?;
    let mut lp = ControllerLoop::new(&cfg, &node).or_runtime()?;
    lp.wait_for_plant(cfg.timing.peer_timeout).or_runtime()?;
    let _rt = rt::setup_loop(PROGRAM, &cfg.rt.controller, cfg.timing.mode);
    lp.announce_ready().or_runtime()?;

    let outcome = lp.run().or_runtime()?;

    let s = lp.stats;
    eprintln!(
        "{PROGRAM}: answered {} samples ({}), {} gaps, {} stale, {} loop allocations",
        s.answered,
        cfg.controller.law,
        s.gaps,
        s.stale,
        lp.loop_allocations()
    );
    if cfg.timing.mode == ClockMode::Lockstep {
        eprintln!(
            "{PROGRAM}: lockstep: slept on the plant's event {} times",
            s.sleeps
        );
    }
    if let Some(k) = s.supervisor_lost_k {
        eprintln!(
            "{PROGRAM}: supervisor lost at k = {k} (no heartbeat for {} s): {}",
            cfg.safety.supervisor_silence,
            match cfg.safety.on_supervisor_loss {
                rrr_common::config::SupervisorLoss::Stop => "controlled stop",
                rrr_common::config::SupervisorLoss::Continue => "continuing unsupervised",
            }
        );
    }
    match outcome {
        Outcome::Finished => {}
        Outcome::PeerAborted => eprintln!("{PROGRAM}: the plant stopped the run early"),
        Outcome::Terminated => eprintln!(
            "{PROGRAM}: stopped by {}",
            rt::termination_signal().unwrap_or("signal")
        ),
        Outcome::PeerLost => {
            return Err(Failure::runtime(format!(
                "the plant is gone (last sample k = {:?})",
                s.last_k
            )))
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let r = match parse_command::<Cmd>(PROGRAM, ABOUT) {
        Cmd::Run(overrides) => run(overrides),
        Cmd::Calibrate { run, config, out } => calibrate_cmd(&run, &config, &out),
        Cmd::Gains {
            config,
            beta_sweep,
            json,
        } => gains_cmd(config, beta_sweep, json),
    };
    conclude(PROGRAM, r)
}

fn calibrate_cmd(run: &std::path::Path, config: &ConfigArgs, out: &std::path::Path) -> CmdResult {
    // σ is recomputed, so the rules are checked on the calibrated config only.
    let (text, cfg) = config.load_unchecked().or_bad_input()?;
    let v_bar = calibrate_cli::read_vbar(&run.join("trajectory.csv"))
        .map_err(|e| Failure::bad_input(format!("--run: {e}")))?;
    // μ and σ meet condition (vi) by construction: any rule broken is the input's.
    let (new_text, mu, sigma) =
        calibrate_cli::calibrated_config(&text, &cfg, &v_bar).or_bad_input()?;
    rrr_common::cli::write_file(out, &new_text).or_runtime()?;
    println!(
        "{}",
        serde_json::json!({ "samples": v_bar.len(), "margin": cfg.controller.calibration.margin, "mu": mu, "sigma": sigma, "out": out })
    );
    Ok(())
}

fn gains_cmd(config: ConfigArgs, beta_sweep: bool, json: bool) -> CmdResult {
    let (_, cfg) = config.load().or_bad_input()?;
    if beta_sweep {
        let (rows, crossing) = gains::beta_sweep(cfg.timing.ts);
        if json {
            let out = gains::BetaSweep {
                ts: cfg.timing.ts,
                crossing_beta: crossing,
                rows,
            };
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
        let g = gains::gains(&cfg).or_bad_input()?;
        println!("{}", serde_json::to_string_pretty(&g).unwrap_or_default());
    }
    Ok(())
}
