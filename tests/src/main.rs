//! `rrr-inprocess`: the closed loop in one process, for calibration and
//! sweeps without the process trio.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use rrr_common::cli::{bad_input, runtime_failure, ConfigArgs, Overrides};

const PROGRAM: &str = "rrr-inprocess";

#[derive(Parser)]
#[command(
    name = PROGRAM,
    about = "Run the RRR experiment in one process (plant + controller libraries)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the experiment and print a JSON summary.
    Run {
        #[command(flatten)]
        overrides: Overrides,
        /// Also write every sample as CSV.
        #[arg(long)]
        csv: Option<PathBuf>,
    },
    /// Section IV: PD run, then mu and sigma; prints the calibrated [controller.dsmc].
    Calibrate {
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Closed-loop DSMC runs over beta = lambda_p / lambda_d.
    BetaSweep {
        #[command(flatten)]
        config: ConfigArgs,
        #[arg(long, value_delimiter = ',')]
        betas: Option<Vec<f64>>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Run { overrides, csv } => {
            let cfg = match overrides.load() {
                Ok(c) => c,
                Err(e) => return bad_input(PROGRAM, e),
            };
            let run = match rrr_tests::run(&cfg) {
                Ok(r) => r,
                Err(e) => return bad_input(PROGRAM, e),
            };
            let s = rrr_tests::summarize(&cfg, &run);
            if let Some(path) = csv {
                if let Err(e) = std::fs::write(&path, rrr_tests::to_csv(&run)) {
                    return runtime_failure(
                        PROGRAM,
                        format!("cannot write {}: {e}", path.display()),
                    );
                }
            }
            println!("{}", serde_json::to_string_pretty(&s).unwrap_or_default());
        }
        Cmd::Calibrate { config } => {
            let cfg = match config.load() {
                Ok((_, c)) => c,
                Err(e) => return bad_input(PROGRAM, e),
            };
            let (cal, pd) = match rrr_tests::calibrate_in_process(&cfg) {
                Ok(r) => r,
                Err(e) => return bad_input(PROGRAM, e),
            };
            let s = rrr_tests::summarize(&cfg, &pd);
            eprintln!(
                "PD run: max|e| = {:?} rad, max|vbar| = {:?} rad/s^2",
                s.max_abs_error_rad, s.max_abs_vbar
            );
            let d = &cal.controller.dsmc;
            println!("mu = {:?}\nsigma = {:?}", d.mu, d.sigma);
        }
        Cmd::BetaSweep { config, betas } => {
            let cfg = match config.load() {
                Ok((_, c)) => c,
                Err(e) => return bad_input(PROGRAM, e),
            };
            let betas = betas.unwrap_or_else(|| {
                vec![
                    0.5, 1.0, 2.0, 5.0, 10.0, 12.0, 20.0, 50.0, 100.0, 200.0, 414.0, 1000.0,
                    2000.0, 5000.0, 10000.0,
                ]
            });
            match rrr_tests::beta_sweep(&cfg, &betas) {
                Ok(points) => {
                    println!(
                        "{:>10} {:>8} {:>7} {:>12} {:>12} {:>12} {:>8} {:>8} {:>8}",
                        "beta",
                        "bounded",
                        "stable",
                        "max|e1|",
                        "max|e2|",
                        "max|e3|",
                        "in1",
                        "in2",
                        "in3"
                    );
                    for p in &points {
                        println!(
                            "{:>10.3} {:>8} {:>7} {:>12.3e} {:>12.3e} {:>12.3e} {:>8.4} {:>8.4} {:>8.4}",
                            p.beta, p.bounded, p.stable, p.max_abs_error_rad[0], p.max_abs_error_rad[1], p.max_abs_error_rad[2],
                            p.inside_fraction[0], p.inside_fraction[1], p.inside_fraction[2]
                        );
                    }
                    match rrr_tests::beta_limit(&points) {
                        Some(b) => println!("# stable within S^rs up to beta = {b}"),
                        None => println!("# not stable within S^rs at the smallest beta"),
                    }
                }
                Err(e) => return bad_input(PROGRAM, e),
            }
        }
    }
    ExitCode::SUCCESS
}
