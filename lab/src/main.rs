//! `rrr-lab`: the experimenter's offline bench. The in-process closed
//! loop, section IV's calibration, the β sweep, the figures of a run, the
//! paper's reproduction and the fault campaign.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;
use rrr_common::cli::{
    conclude, config_command, parse_command, CmdResult, ConfigArgs, ConfigCmd, OrFail, Overrides,
};
use rrr_lab::faults;

const ABOUT: &str = "Offline work on the rrr system: in-process runs, calibration, sweeps, figures, the paper, fault campaigns";
const PROGRAM: &str = "rrr-lab";

#[derive(Subcommand)]
enum Cmd {
    /// The whole experiment in one process (plant and controller libraries); JSON summary.
    Run {
        #[command(flatten)]
        overrides: Overrides,
        /// Also write every sample as trajectory.csv rows.
        #[arg(long)]
        csv: Option<PathBuf>,
    },
    /// Section IV: the PD run (eq. 24), then μ and σ; prints the calibrated values.
    Calibrate {
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Closed-loop DSMC runs over β = λp/λd: bounded, stable within S^rs, max|e|.
    BetaSweep {
        #[command(flatten)]
        config: ConfigArgs,
        #[arg(long, value_delimiter = ',')]
        betas: Option<Vec<f64>>,
    },
    /// The linear closed loop (flexible plant at q0 with ZOH and delay p,
    /// observer (13), equivalent PD (21b)): spectral radius and sensitivity
    /// against β, the predicted β limit, and the limit read from an
    /// sensitivity from an identified FRF as the paper used Fig. 3.
    Loop {
        #[command(flatten)]
        config: ConfigArgs,
        /// Analyse the β grid, not only the config's β = λp/λd of joint 1.
        #[arg(long)]
        beta_sweep: bool,
        /// frf.csv of `paper frf` (an identification run): its FRF u → y.
        #[arg(long)]
        frf: Option<PathBuf>,
        /// Print the result as JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// dsmc-flex's mode per joint: the two-mass fit to each identified FRF
    /// (`paper frf`'s frf.csv), written as [controller.dsmc_flex] into a copy of the config.
    FlexFit {
        #[command(flatten)]
        config: ConfigArgs,
        /// Joint 1's identified FRF u* → y.
        #[arg(long)]
        frf: PathBuf,
        /// Joint 2's and 3's; a joint without one keeps the config's values.
        #[arg(long)]
        frf2: Option<PathBuf>,
        #[arg(long)]
        frf3: Option<PathBuf>,
        /// The config with the section written.
        #[arg(long)]
        out: PathBuf,
    },
    /// Tune `pid-notch` on identified FRFs u* → y at a crossover (PM >= 35°,
    /// GM >= 6 dB, ||S||inf <= 6 dB): prints the margins per joint, writes
    /// --config with [controller.pid_notch] replaced to --out.
    LoopShape(rrr_lab::loop_shape::LoopShapeArgs),
    /// Draw the figures of a run directory (PNG and SVG, written into it).
    Plot {
        /// A directory written by `rrr-supervisor run --out`.
        #[arg(long)]
        run: PathBuf,
    },
    /// The paper's figures and REPORT.md from run directories (scripts/reproduce-paper.sh).
    Paper {
        #[command(subcommand)]
        cmd: rrr_lab::paper::PaperCmd,
    },
    /// The config with every --set applied and checked (comments kept): written
    /// to --out, printed, or some values shown with --get.
    Config(ConfigCmd),
    /// The trio in realtime for about --minutes (reference.cycles forward and
    /// back moves): deadline misses, lost telemetry, RSS, latencies; writes soak.json.
    Soak {
        #[arg(long)]
        minutes: f64,
        /// The experiment (its cycles, mode and prefix are set by the soak).
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// trajectory.csv and timing.csv keep every n-th sample (the MCAP keeps all).
        #[arg(long, default_value_t = 10)]
        csv_every: u64,
        /// run.mcap keeps every n-th sample.
        #[arg(long, default_value_t = 1)]
        mcap_every: u64,
        #[arg(long, default_value = "results/soak")]
        out: PathBuf,
    },
    /// Each message's iceoryx2 type name, size, alignment and field offsets
    /// (what a foreign mirror such as clients/python/rrr_msgs.py must match).
    MsgLayout {
        /// Print JSON (typed `rrr_common::msg::Layouts`) instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Rebuild report.json (marked "complete": false) of a run whose supervisor
    /// died, from the trajectory.csv and timing.csv it streamed.
    Recover {
        /// The run directory (`rrr-supervisor --out`).
        #[arg(long)]
        run: PathBuf,
    },
    /// The robot's URDF (DH frames, link inertias, geometry from DH a and d),
    /// printed or written to --out; the supervisor writes it as robot.urdf
    /// beside each run.
    Urdf {
        #[command(flatten)]
        config: ConfigArgs,
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The trio (supervisor, controller, plant) on one config until the run
    /// ends: report.json, trajectory.csv, timing.csv and the figures in --out
    /// (scripts/run-trio.sh). Each process is bounded by $RRR_TRIO_TIMEOUT s (120).
    Trio {
        #[command(flatten)]
        overrides: Overrides,
        #[arg(long, default_value = "results/run")]
        out: PathBuf,
        /// Pass --foxglove [ADDR] to the supervisor: the run live in Foxglove.
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = rrr_common::cli::FOXGLOVE_ADDR)]
        foxglove: Option<String>,
    },
    /// The trio as two hosts on one machine (root): robot and operator
    /// namespaces joined by rrr-bridge over zenoh (scripts/run-split.sh;
    /// its flags: `rrr-lab split --help`).
    #[command(disable_help_flag = true)]
    Split {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Every control law through the trio side by side: errors, band
    /// energies, torques, compute time, the knob's stability limit measured
    /// and predicted from the FRF; COMPARE.md and compare.json in --out.
    Compare {
        #[command(flatten)]
        args: rrr_lab::compare::Args,
    },
    /// Inject named faults into the real trio and judge the response; writes faults.json.
    Faults {
        /// A scenario name, several separated by commas, `all` or `list`.
        scenario: String,
        #[arg(long, default_value = "results/faults")]
        out: PathBuf,
        /// Scenarios run at once, each trio on its own core (1 to 64;
        /// default: the number of cores).
        #[arg(long, allow_hyphen_values = true)]
        jobs: Option<String>,
    },
}

fn main() -> ExitCode {
    let r = match parse_command::<Cmd>(PROGRAM, ABOUT) {
        Cmd::Run { overrides, csv } => run(&overrides, csv),
        Cmd::Calibrate { config } => calibrate(config),
        Cmd::BetaSweep { config, betas } => beta_sweep(config, betas),
        Cmd::Loop {
            config,
            beta_sweep,
            frf,
            json,
        } => loop_analysis(config, beta_sweep, frf, json),
        Cmd::FlexFit {
            config,
            frf,
            frf2,
            frf3,
            out,
        } => flex_fit(config, [Some(frf), frf2, frf3], out),
        Cmd::LoopShape(a) => rrr_lab::loop_shape::main(&a),
        Cmd::Plot { run } => rrr_lab::run_figures::plot_run(&run)
            .or_bad_input()
            .map(|files| {
                files.iter().for_each(|f| println!("{}", f.display()));
            }),
        Cmd::Paper { cmd } => rrr_lab::paper::main(cmd),
        Cmd::Compare { args } => rrr_lab::compare::main(&args),
        Cmd::Config(c) => config_command(&c),
        Cmd::MsgLayout { json } => rrr_lab::msg_layout::main(json),
        Cmd::Faults {
            scenario,
            out,
            jobs,
        } => faults::main(&scenario, &out, jobs.as_deref()),
        Cmd::Recover { run } => recover(&run),
        Cmd::Trio {
            overrides,
            out,
            foxglove,
        } => trio(&overrides, &out, foxglove.as_deref()),
        Cmd::Split { args } => rrr_lab::split::main(&args),
        Cmd::Urdf { config, out } => urdf(&config, out),
        Cmd::Soak {
            minutes,
            config,
            csv_every,
            mcap_every,
            out,
        } => soak(minutes, &config, csv_every, mcap_every, &out),
    };
    conclude(PROGRAM, r)
}

fn run(overrides: &Overrides, csv: Option<PathBuf>) -> CmdResult {
    let cfg = overrides.load().or_bad_input()?;
    let run = rrr_lab::run(&cfg).or_bad_input()?;
    let s = rrr_lab::summarize(&cfg, &run);
    if let Some(path) = csv {
        rrr_common::cli::write_file(&path, &rrr_lab::to_csv(&run)).or_runtime()?;
    }
    println!("{}", serde_json::to_string_pretty(&s).unwrap_or_default());
    Ok(())
}

fn trio(overrides: &Overrides, out: &std::path::Path, foxglove: Option<&str>) -> CmdResult {
    use rrr_common::cli::Failure;
    let (text, cfg) = overrides.load_text().or_bad_input()?;
    let limit = rrr_lab::launch::trio_timeout().or_bad_input()?;
    std::fs::create_dir_all(out)
        .map_err(|e| Failure::bad_input(format!("--out {}: {e}", out.display())))?;
    let scratch = std::env::temp_dir().join(format!("rrr-trio-{}", std::process::id()));
    let trio =
        rrr_lab::launch::Trio::from_text(&cfg.services.prefix, &scratch, &text).or_runtime()?;
    let sup: Vec<&str> = foxglove.map(|a| vec!["--foxglove", a]).unwrap_or_default();
    let ran = trio.run_to_end(out, &sup, limit);
    let _ = std::fs::remove_dir_all(&scratch);
    let mut failed: Vec<String> = ran.err().into_iter().collect();
    if !out.join("report.json").is_file() {
        failed.push(format!("no report in {}", out.display()));
    }
    if out.join("trajectory.csv").is_file() {
        match rrr_lab::run_figures::plot_run(out) {
            Ok(_) => println!(
                "figures: {}/{{reference,errors,torques,sliding,latency}}.png",
                out.display()
            ),
            Err(e) => failed.push(format!("plotting failed: {e}")),
        }
    }
    match failed.is_empty() {
        true => Ok(()),
        false => Err(Failure::runtime(format!(
            "the run failed: {}",
            failed.join("; ")
        ))),
    }
}

fn soak(
    minutes: f64,
    config: &std::path::Path,
    csv_every: u64,
    mcap_every: u64,
    out: &std::path::Path,
) -> CmdResult {
    use rrr_common::cli::Failure;
    if !(minutes > 0.0 && minutes <= 1440.0) {
        return Err(Failure::bad_input(format!(
            "--minutes {minutes}: must be > 0 and <= 1440"
        )));
    }
    rrr_common::Config::load(config).or_bad_input()?;
    let r = rrr_lab::soak::soak(config, minutes, csv_every, mcap_every, out).or_runtime()?;
    let json = serde_json::to_string_pretty(&r).unwrap_or_default();
    rrr_common::cli::write_file(&out.join("soak.json"), &json).or_runtime()?;
    println!("{json}");
    if !r.ok {
        return Err(Failure::runtime(format!(
            "the soak run failed: see the logs in {}",
            out.display()
        )));
    }
    Ok(())
}

fn urdf(config: &ConfigArgs, out: Option<PathBuf>) -> CmdResult {
    let (_, cfg) = config.load().or_bad_input()?;
    let doc = rrr_common::urdf::urdf(&cfg.robot);
    match out {
        Some(path) => rrr_common::cli::write_file(&path, &doc).or_runtime(),
        None => {
            print!("{doc}");
            Ok(())
        }
    }
}

fn recover(dir: &std::path::Path) -> CmdResult {
    let r = rrr_lab::recover::recover(dir).or_bad_input()?;
    let rec = &r.report.recording;
    println!(
        "{}: report.json rebuilt (complete: false) from {} rows, k {} to {}{}",
        dir.display(),
        rec.rows_written,
        rec.first_k.map_or("-".into(), |k| k.to_string()),
        rec.last_k.map_or("-".into(), |k| k.to_string()),
        if r.trimmed_bytes > 0 {
            format!(
                "; an unfinished last row ({} bytes) was cut",
                r.trimmed_bytes
            )
        } else {
            String::new()
        }
    );
    match r.mcap {
        Some(m) if m.already_complete => println!("run.mcap: already complete"),
        Some(m) => println!(
            "run.mcap: finished with its summary and footer: {} chunks, {} messages; {} bytes of a torn last record cut",
            m.chunks, m.messages, m.cut_bytes
        ),
        None => {}
    }
    Ok(())
}

fn flex_fit(config: ConfigArgs, frf: [Option<PathBuf>; 3], out: PathBuf) -> CmdResult {
    let (text, cfg) = config.load().or_bad_input()?;
    let (text, fit) = rrr_lab::flex_fit::fit(&text, &cfg, frf).or_bad_input()?;
    rrr_common::cli::write_file(&out, &text).or_runtime()?;
    print!("{}", rrr_lab::flex_fit::table(&fit));
    Ok(())
}

fn calibrate(config: ConfigArgs) -> CmdResult {
    let (_, cfg) = config.load().or_bad_input()?;
    let (cal, pd) = rrr_lab::calibrate_in_process(&cfg).or_bad_input()?;
    let s = rrr_lab::summarize(&cfg, &pd);
    eprintln!(
        "PD run: max|e| = {:?} rad, max|vbar| = {:?} rad/s^2",
        s.tracking.max_abs_error_rad, s.max_abs_vbar
    );
    let d = &cal.controller.dsmc;
    println!("mu = {:?}\nsigma = {:?}", d.mu, d.sigma);
    Ok(())
}

/// β values of the default sweep: both sides of the paper's β ≤ 12 and of the κd = 2√κp crossing.
const DEFAULT_BETAS: [f64; 15] = [
    0.5, 1.0, 2.0, 5.0, 10.0, 12.0, 20.0, 50.0, 100.0, 200.0, 414.0, 1000.0, 2000.0, 5000.0,
    10000.0,
];

fn beta_sweep(config: ConfigArgs, betas: Option<Vec<f64>>) -> CmdResult {
    let (_, cfg) = config.load().or_bad_input()?;
    let betas = betas.unwrap_or_else(|| DEFAULT_BETAS.to_vec());
    let points = rrr_lab::beta_sweep(&cfg, &betas).or_bad_input()?;
    println!(
        "{:>10} {:>8} {:>7} {:>12} {:>12} {:>12} {:>8} {:>8} {:>8}",
        "beta", "bounded", "stable", "max|e1|", "max|e2|", "max|e3|", "in1", "in2", "in3"
    );
    for p in &points {
        let (e, f) = (p.max_abs_error_rad, p.inside_fraction);
        println!(
            "{:>10.3} {:>8} {:>7} {:>12.3e} {:>12.3e} {:>12.3e} {:>8.4} {:>8.4} {:>8.4}",
            p.beta, p.bounded, p.stable, e[0], e[1], e[2], f[0], f[1], f[2]
        );
    }
    match rrr_lab::beta_limit(&points) {
        Some(b) => println!("# stable within S^rs up to beta = {b}"),
        None => println!("# not stable within S^rs at the smallest beta"),
    }
    Ok(())
}

/// β grid of `loop --beta-sweep`: fine around the paper's β ≤ 12.
fn loop_betas() -> Vec<f64> {
    let mut b: Vec<f64> = (0..=48).map(|i| 10f64.powf(i as f64 / 16.0)).collect();
    b.extend([2000.0, 5000.0, 10000.0]);
    b
}

fn loop_analysis(config: ConfigArgs, sweep: bool, frf: Option<PathBuf>, json: bool) -> CmdResult {
    use rrr_lab::loop_analysis::{analyse, read_frf_csv};
    let (_, cfg) = config.load().or_bad_input()?;
    let frf = frf.map(|p| read_frf_csv(&p)).transpose().or_bad_input()?;
    let d = &cfg.controller.dsmc;
    let betas = if sweep {
        loop_betas()
    } else {
        vec![d.lambda_p[0] / d.lambda_d[0]]
    };
    let r = analyse(&cfg, &betas, frf.as_ref()).or_bad_input()?;
    if json {
        println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
        return Ok(());
    }
    let hz = |v: &[f64]| {
        v.iter()
            .map(|f| format!("{f:.1}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!(
        "# passive modes at q0, motors free: [{}] Hz",
        hz(&r.modes_hz)
    );
    println!(
        "{:>10} {:>10} {:>9} {:>8} {:>17} {:>17} {:>8}",
        "beta", "kappa_p", "kappa_d", "rho", "model |S| @ Hz", "FRF |S| @ Hz", "rho fit"
    );
    for p in &r.points {
        let frf_s = p
            .frf_s_peak
            .map_or("-".into(), |(s, f)| format!("{s:8.2} @ {f:5.0}"));
        println!(
            "{:>10.3} {:>10.1} {:>9.1} {:>8.5} {:>8.2} @ {:>5.0} {:>17} {:>8}",
            p.beta,
            p.kappa_p,
            p.kappa_d,
            p.spectral_radius,
            p.model_s_peak.0,
            p.model_s_peak.1,
            frf_s,
            p.frf_fit_spectral_radius
                .map_or("-".into(), |r| format!("{r:.5}")),
        );
    }
    let b = |v: Option<f64>| v.map_or("none".into(), |x| format!("{x:.3}"));
    println!(
        "# predicted (spectral radius): stable up to beta = {}, unstable from {}",
        b(r.predicted_stable_max),
        b(r.predicted_unstable_min)
    );
    if let Some(m) = &r.frf_fit {
        println!(
            "# two-mass fit to the identified FRF: pole {:.1} Hz, zeta {:.4}, M/J_b {:.2}, gain {:.3} (rms relative error {:.2}); its loop is unstable from beta = {}",
            m.pole_hz,
            m.zeta,
            m.ratio,
            m.gain,
            m.rms_rel_error,
            b(r.frf_fit_unstable_min)
        );
    }
    Ok(())
}
