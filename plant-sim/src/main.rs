//! `rrr-plant-sim`: the simulated RRR robot. It owns the 1 kHz clock,
//! publishes encoder samples and applies torque commands.

#![forbid(unsafe_code)]

use std::process::ExitCode;
use std::time::Duration;

use clap::Subcommand;
use nalgebra::Vector3;
use rrr_common::cli::{
    conclude, parse_command, parse_vec3, start_process, CmdResult, ConfigArgs, Failure, OrFail,
    Overrides,
};
use rrr_common::config::ClockMode;
use rrr_common::{rt, Robot};
use rrr_plant_sim::process::{self, Outcome, PlantLoop};
use serde_json::json;

const ABOUT: &str = "Simulated direct-drive RRR robot (plant of the rrr system)";
const PROGRAM: &str = "rrr-plant-sim";

#[global_allocator]
static ALLOC: rrr_common::alloc::CountingAllocator = rrr_common::alloc::CountingAllocator;

#[derive(Subcommand)]
enum Cmd {
    /// Run the experiment as the plant process of the trio.
    Run(Overrides),
    /// Print the nominal model at one state as JSON: M, bias, friction, tau (eq. 1).
    Model {
        #[command(flatten)]
        config: ConfigArgs,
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

fn model(config: ConfigArgs, q: [f64; 3], qd: [f64; 3], qdd: [f64; 3]) -> CmdResult {
    let (_, cfg) = config.load().or_bad_input()?;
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
    Ok(())
}

fn run(overrides: Overrides) -> CmdResult {
    let (cfg, node) = start_process(PROGRAM, &overrides, "plant")?;
    let mut lp = PlantLoop::new(&cfg, &node).or_runtime()?;
    let supervised = lp
        .wait_for_peers(cfg.timing.peer_timeout, cfg.timing.supervisor_wait)
        .or_runtime()?;
    if !supervised {
        eprintln!("{PROGRAM}: note: no supervisor connected; running unsupervised");
    }
    let _rt = process::setup_realtime(&cfg);

    let outcome = lp.run();

    lp.finish(outcome, Duration::from_secs(2));
    let s = lp.stats();
    let side = lp.sidecar_stats();
    if side.dropped > 0 {
        eprintln!(
            "{PROGRAM}: {} telemetry messages dropped: the sidecar's queue was full",
            side.dropped
        );
    }
    eprintln!(
        "{PROGRAM}: {} of {} samples ({}), {} deadline misses, {} late commands, {} loop allocations, max tick lateness {} us",
        s.ticks,
        lp.samples(),
        cfg.timing.mode.name(),
        s.commands.deadline_misses,
        s.commands.late_commands,
        lp.loop_allocations(),
        s.max_lateness_ns / 1000
    );
    if cfg.timing.mode == ClockMode::Lockstep {
        eprintln!(
            "{PROGRAM}: lockstep: slept for τ on {} samples, waited for the supervisor's credit on {}",
            s.command_sleeps, s.supervisor_waits
        );
    }
    if s.dropped_samples + s.commands.dropped_commands + s.commands.rejected_commands > 0 {
        eprintln!(
            "{PROGRAM}: faults: {} samples dropped, {} commands dropped, {} commands rejected",
            s.dropped_samples, s.commands.dropped_commands, s.commands.rejected_commands
        );
    }
    match (s.commands.stop, s.commands.brake_k) {
        (Some(stop), brake) => {
            let why = stop
                .escalation
                .map_or(String::new(), |e| format!(", escalated: {e:?}"));
            let braking = brake.map_or(String::new(), |b| format!("; braking from k = {b}"));
            eprintln!(
                "{PROGRAM}: controlled stop: category {} from k = {}{why}{braking}",
                stop.category, stop.k
            );
        }
        (None, Some(k)) => {
            let cut = lp.stop_began().map_or(String::new(), |k0| {
                format!("; it cut short the controlled stop from k = {k0}")
            });
            eprintln!(
                "{PROGRAM}: watchdog: dynamic braking from k = {k} ({} consecutive missing commands){cut}",
                cfg.safety.watchdog_misses
            )
        }
        (None, None) => {}
    }
    if lp.link_rejected() > 0 {
        eprintln!(
            "{PROGRAM}: link: the robot's bridge dropped {} supervisor messages (stale seq, unknown command or implausible heartbeat)",
            lp.link_rejected()
        );
    }
    if s.unsupervised_ticks > 0 {
        eprintln!(
            "{PROGRAM}: note: {} ticks ran without a supervisor",
            s.unsupervised_ticks
        );
    }
    match outcome {
        Outcome::Finished => Ok(()),
        Outcome::Terminated => {
            eprintln!(
                "{PROGRAM}: stopped by {} at k = {}",
                rt::termination_signal().unwrap_or("signal"),
                s.ticks
            );
            Ok(())
        }
        Outcome::ControllerLost => Err(Failure::runtime(format!(
            "the controller stopped answering at k = {} and its node is gone",
            s.ticks
        ))),
    }
}

fn main() -> ExitCode {
    let r = match parse_command::<Cmd>(PROGRAM, ABOUT) {
        Cmd::Run(overrides) => run(overrides),
        Cmd::Model { config, q, qd, qdd } => model(config, q, qd, qdd),
    };
    conclude(PROGRAM, r)
}
