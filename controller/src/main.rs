//! `rrr-controller`: observer + DSMC/PD + computed torque.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use rrr_common::cli::{bad_input, load_config};
use rrr_controller::gains;

const PROGRAM: &str = "rrr-controller";

#[derive(Parser)]
#[command(name = PROGRAM, version, about = "DSMC / PD controller of the rrr system")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Print the controller and observer gains as JSON, or with --beta-sweep
    /// the table of Fig. 1 (kappa_p, kappa_d and 2 sqrt(kappa_p) against beta).
    Gains {
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        #[arg(long)]
        beta_sweep: bool,
        /// With --beta-sweep: JSON instead of a text table.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Gains { config, beta_sweep, json } => {
            let cfg = match load_config(&config) {
                Ok(c) => c,
                Err(e) => return bad_input(PROGRAM, e),
            };
            if beta_sweep {
                let (rows, crossing) = gains::beta_sweep(cfg.timing.ts);
                if json {
                    let out = serde_json::json!({ "Ts": cfg.timing.ts, "rows": rows, "crossing_beta": crossing });
                    println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
                } else {
                    println!("# Fig. 1 at Ts = {} s: eq. (21b)", cfg.timing.ts);
                    println!("{:>12} {:>16} {:>16} {:>16}", "beta", "kappa_p", "kappa_d", "2*sqrt(kappa_p)");
                    for r in &rows {
                        println!("{:>12.4} {:>16.6} {:>16.6} {:>16.6}", r.beta, r.kappa_p, r.kappa_d, r.two_sqrt_kappa_p);
                    }
                    println!("# kappa_d = 2*sqrt(kappa_p) at beta = {crossing:.4}");
                }
            } else {
                match gains::gains(&cfg) {
                    Ok(g) => println!("{}", serde_json::to_string_pretty(&g).unwrap_or_default()),
                    Err(e) => return bad_input(PROGRAM, e),
                }
            }
        }
    }
    ExitCode::SUCCESS
}
