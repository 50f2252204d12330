//! `rrr-plant-sim`: the simulated RRR robot.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use nalgebra::Vector3;
use rrr_common::cli::{bad_input, load_config, parse_vec3};
use rrr_common::Robot;
use serde_json::json;

const PROGRAM: &str = "rrr-plant-sim";

#[derive(Parser)]
#[command(name = PROGRAM, version, about = "Simulated direct-drive RRR robot (plant of the rrr system)")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Print the nominal model at one state as JSON: M, bias, friction, tau (eq. 1).
    Model {
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Joint positions q1,q2,q3 [rad].
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
        q: [f64; 3],
        /// Joint speeds [rad/s].
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, default_value = "0,0,0")]
        qd: [f64; 3],
        /// Joint accelerations [rad/s^2].
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, default_value = "0,0,0")]
        qdd: [f64; 3],
    },
}

fn rows(m: &nalgebra::Matrix3<f64>) -> [[f64; 3]; 3] {
    core::array::from_fn(|i| core::array::from_fn(|j| m[(i, j)]))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Model { config, q, qd, qdd } => {
            let cfg = match load_config(&config) {
                Ok(c) => c,
                Err(e) => return bad_input(PROGRAM, e),
            };
            let robot = Robot::from_config(&cfg.robot);
            let (q, qd, qdd) = (Vector3::from(q), Vector3::from(qd), Vector3::from(qdd));
            let m = robot.mass_matrix(&q);
            let bias = robot.bias(&q, &qd);
            let friction = robot.friction.torque(&qd);
            let tau = m * qdd + bias + friction;
            let v = |x: Vector3<f64>| [x[0], x[1], x[2]];
            let out = json!({
                "q": v(q), "qd": v(qd), "qdd": v(qdd),
                "M": rows(&m),
                "bias": v(bias),
                "gravity": v(robot.gravity_torque(&q)),
                "friction": v(friction),
                "tau": v(tau),
                "tool_point": v(robot.tool_point(&q)),
            });
            println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
        }
    }
    ExitCode::SUCCESS
}
