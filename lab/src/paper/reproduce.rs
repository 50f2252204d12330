//! `rrr-lab paper reproduce`: van der Zalm, Kostić, de Jager (CDC 2004)
//! reproduced with the trio, in eight steps: 1 the PD run (eq. 24) and
//! the μ calibration; 2 the DSMC run; 3 Fig. 1; 4 Fig. 3 from a lockstep
//! identification run; 5 the sensitivity; 6 Figs. 4–6; 7 a β sweep of
//! lockstep runs; 8 REPORT.md. Steps 1–2 keep the machine to themselves;
//! from then on up to `--jobs` lockstep trios and tool calls run at once
//! (`pool`), and the comparison plant's pipeline runs as a second
//! `Pipeline` beside this one: its realtime runs after ours, its lockstep
//! jobs in the same slots. Lockstep results do not depend on the slots.

mod pool;
mod pyfmt;
mod trio;

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::thread::{Scope, ScopedJoinHandle};
use std::time::{Duration, Instant};

use rrr_common::cli::{edit_config_text, CmdResult, Failure, OrFail};
use rrr_common::Config;

use super::fig1::Fig1Summary;
use super::frf::FrfSummary;
use super::sweep::SweepSummary;
use super::{fig6, mkdir, read_json as read_as, report_md, write};
use crate::launch::cores;
use crate::loop_analysis::LoopReport;
use pool::{Job, Pool};
use pyfmt::{py_g, py_opt, py_round2};
use trio::{controller_cmd, lab_cmd, RunSpec};

/// The reproduction's flags (scripts/reproduce-paper.sh is its door).
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Everything goes under DIR.
    #[arg(long, value_name = "DIR", default_value = "results/paper")]
    pub out: PathBuf,
    /// The experiment (config/rigid.toml for the rigid plant).
    #[arg(long, value_name = "FILE", default_value = "config/default.toml")]
    pub config: PathBuf,
    /// The same pipeline on a second plant into DIR/compare, its verdicts
    /// beside FILE's in REPORT.md; `none`: no comparison.
    #[arg(long, value_name = "FILE|none", default_value = "config/rigid.toml")]
    pub compare: String,
    /// A shortened reference and fewer β values (for the test suite).
    #[arg(long)]
    pub quick: bool,
    /// Steps 1–2 (PD, DSMC) in lockstep too: the whole reproduction is then
    /// deterministic (the μ calibration with it); the default runs them realtime.
    #[arg(long)]
    pub lockstep: bool,
    /// Lockstep runs and tool calls at once after the two realtime runs
    /// (1 to 64; default: the cores), each trio on a core of its own. The
    /// results are those of --jobs 1.
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub jobs: Option<String>,
}

/// How long the shortened and the whole experiment take.
struct Plan {
    realtime_limit: Duration,
    lockstep_limit: Duration,
    betas: &'static [&'static str],
    bisections: usize,
    id_duration: &'static str,
}

const QUICK: Plan = Plan {
    realtime_limit: Duration::from_secs(30),
    lockstep_limit: Duration::from_secs(30),
    betas: &["0.5", "5", "50", "10000"],
    bisections: 1,
    id_duration: "60.0",
};

const FULL: Plan = Plan {
    realtime_limit: Duration::from_secs(60),
    lockstep_limit: Duration::from_secs(60),
    betas: &[
        "0.5", "1", "2", "5", "12", "20", "30", "50", "100", "1000", "10000",
    ],
    bisections: 3,
    id_duration: "60.0",
};

/// The identification run (Fig. 3): a slow move, so that friction stays on
/// one branch, with a Schroeder multisine on q_r small enough to keep s_1
/// inside S^rs (the loop stays the linear PD (21)).
const ID_RMS: &str = "1.0e-5";
/// Its amplitude per band, raised below the crossover where the loop's own
/// disturbances (friction, cogging of motors 1 and 3 at 0.4–1.3 Hz during
/// the move) swamp the flat multisine in u: each line's acceleration about
/// twice the disturbance's there, so that every line from 1 to 100 Hz passes
/// the coherence rule (Pintelon & Schoukens, ch. 5: shape the excitation's
/// spectrum after the disturbance's). The lines stay far inside S^rs: at low
/// frequency |S| is small, so a large q_r line makes a small s.
const ID_BAND_HZ: &str = "[1.5, 2.5, 3.5, 4.5, 6.5, 9.5, 16.5, 40.5]";
const ID_BAND_GAIN: &str = "[8000.0, 2000.0, 500.0, 200.0, 80.0, 40.0, 15.0, 3.0, 1.0]";
const ID_DISTANCE: &str = "6.283185307179586";
/// Its bound: 61 s of simulated time, about 7 s of lockstep here unloaded
/// (the plans' lockstep bound is sized for the sweep's 5 s runs).
const ID_LIMIT: Duration = Duration::from_secs(120);

/// The quick reference: a quarter turn of every joint in 1 s.
const QUICK_BASE: [&str; 4] = [
    "reference.distance=[0.7853981633974483, 0.7853981633974483, 0.7853981633974483]",
    "reference.duration=1.0",
    "reference.dwell_before=0.2",
    "reference.dwell_after=0.3",
];

// ------------------------------------------------------ the command

/// `rrr-lab paper reproduce`: bad flags exit 2, a failed step or job 1.
pub fn main(args: &Args) -> CmdResult {
    let jobs = crate::faults::parse_jobs(args.jobs.as_deref())?;
    let compare = match args.compare.as_str() {
        "none" => None,
        c => Some(PathBuf::from(c)),
    };
    for (flag, path) in [
        ("--config", Some(&args.config)),
        ("--compare", compare.as_ref()),
    ] {
        if let Some(p) = path {
            Config::load(p).map_err(|e| Failure::bad_input(format!("{flag}: {e}")))?;
        }
    }
    rrr_common::rt::install_termination_handler();
    let setup = Setup {
        src: args.config.clone(),
        quick: args.quick,
        lockstep: args.lockstep,
        prefix: format!("rrr-paper-{}", std::process::id()),
        who: String::new(),
    };
    let ours = Arc::new(Pipeline::new(setup, &args.out, Box::new(std::io::stdout())).or_runtime()?);
    let pool = Pool::new(jobs);
    let ran = std::thread::scope(|s| {
        for slot in 0..jobs {
            let pool = &pool;
            s.spawn(move || pool.work(slot));
        }
        let r = ours.run(&pool, s, None, compare.as_deref());
        if let Err(e) = &r {
            pool.fail(e.clone());
        }
        pool.close();
        r
    });
    ran.map_err(|e| Failure::runtime(pool.failure().unwrap_or(e)))
}

/// What a pipeline reproduces, and as whom.
struct Setup {
    src: PathBuf,
    quick: bool,
    lockstep: bool,
    /// The iceoryx2 prefix of its trios (`<prefix>-<run>`).
    prefix: String,
    /// "" for ours, "the comparison run (FILE): " for the comparison's.
    who: String,
}

/// One reproduction into `out` (`--out` or DIR/compare).
struct Pipeline {
    out: PathBuf,
    src: PathBuf,
    quick: bool,
    lockstep: bool,
    plan: &'static Plan,
    prefix: String,
    who: String,
    t0: Instant,
    /// The step table of REPORT.md.
    times: Mutex<Vec<String>>,
    /// Where the step lines go: stdout, or DIR/logs/compare.log.
    sink: Mutex<Box<dyn std::io::Write + Send>>,
}

impl Pipeline {
    fn new(s: Setup, out: &Path, sink: Box<dyn std::io::Write + Send>) -> Result<Self, String> {
        mkdir(&out.join("config"))?;
        mkdir(&out.join("logs"))?;
        let out = out
            .canonicalize()
            .map_err(|e| format!("--out {}: {e}", out.display()))?;
        Ok(Self {
            out,
            src: s.src,
            quick: s.quick,
            lockstep: s.lockstep,
            plan: if s.quick { &QUICK } else { &FULL },
            prefix: s.prefix,
            who: s.who,
            t0: Instant::now(),
            times: Mutex::default(),
            sink: Mutex::new(sink),
        })
    }

    fn who(&self) -> &str {
        &self.who
    }

    fn path(&self, rel: &str) -> PathBuf {
        self.out.join(rel)
    }

    fn elapsed(&self) -> String {
        format!("{:.1}", self.t0.elapsed().as_secs_f64())
    }

    fn say(&self, line: &str) {
        let mut sink = self.sink.lock().unwrap_or_else(|e| e.into_inner());
        let _ = writeln!(sink, "{line}");
        let _ = sink.flush();
    }

    /// A step line (`[  12.3 s] step 1: …`) and its row of REPORT.md's table.
    fn step(&self, n: u32, what: &str) {
        let e = self.elapsed();
        self.times
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(format!("| {n} | {what} | {e} |"));
        self.say(&format!("[{e:>6} s] step {n}: {what}"));
    }

    /// The whole pipeline; with `compare`, the comparison's beside it.
    /// `cue` hears when steps 1–2 (the realtime runs) are done.
    fn run<'s, 'e>(
        self: &Arc<Self>,
        pool: &'e Pool,
        s: &'s Scope<'s, 'e>,
        cue: Option<mpsc::Sender<()>>,
        compare: Option<&Path>,
    ) -> Result<(), String> {
        let base = self.path("config/base.toml");
        match self.quick {
            true => config(&self.src, &base, &QUICK_BASE.map(String::from))?,
            false => std::fs::copy(&self.src, &base)
                .map(drop)
                .map_err(|e| format!("cannot read --config {}: {e}", self.src.display()))?,
        }
        self.realtime_steps(pool, &base)?;
        if let Some(c) = cue {
            let _ = c.send(());
        }
        // With more than one job the comparison starts now: its realtime
        // runs keep the machine to themselves, after ours.
        let mut beside = match compare {
            Some(c) if pool.jobs > 1 => Some(self.start_compare(pool, s, c)?),
            _ => None,
        };
        self.start_jobs(pool)?;
        self.await_steps_3_to_6(pool)?;
        self.sweep_step(pool, &base)?;
        if let Some(c) = compare {
            match beside.take() {
                Some(h) => h.join().unwrap_or_else(|_| Err("panicked".into())),
                None => self.compare(c).and_then(|p| p.run(pool, s, None, None)),
            }
            .map_err(|e| format!("the comparison run ({}) failed: {e}", c.display()))?;
        }
        if self.who.is_empty() {
            self.laws_step(pool, &base)?;
        }
        self.report_step(compare)
    }

    /// The comparison's pipeline: DIR/compare, its step lines in DIR/logs/compare.log.
    fn compare(&self, src: &Path) -> Result<Arc<Pipeline>, String> {
        let log = self.path("logs/compare.log");
        let sink = std::fs::File::create(&log)
            .map_err(|e| format!("cannot write {}: {e}", log.display()))?;
        let setup = Setup {
            src: src.to_path_buf(),
            quick: self.quick,
            lockstep: self.lockstep,
            prefix: format!("{}c", self.prefix),
            who: format!("the comparison run ({}): ", src.display()),
        };
        Ok(Arc::new(Pipeline::new(
            setup,
            &self.path("compare"),
            Box::new(sink),
        )?))
    }

    /// Start the comparison on its own thread; return once its realtime runs are done.
    fn start_compare<'s, 'e>(
        &self,
        pool: &'e Pool,
        s: &'s Scope<'s, 'e>,
        src: &Path,
    ) -> Result<ScopedJoinHandle<'s, Result<(), String>>, String> {
        let cmp = self.compare(src)?;
        let (tx, rx) = mpsc::channel();
        let h = s.spawn(move || cmp.run(pool, s, Some(tx), None));
        loop {
            match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(()) => return Ok(h),
                Err(RecvTimeoutError::Timeout) if !pool.stopped() => {}
                Err(RecvTimeoutError::Timeout) => return Err(pool.failure().unwrap_or_default()),
                Err(RecvTimeoutError::Disconnected) => {
                    let e = h.join().unwrap_or_else(|_| Err("panicked".into()));
                    return Err(format!(
                        "the comparison run ({}) failed: {}",
                        src.display(),
                        e.err().unwrap_or_default()
                    ));
                }
            }
        }
    }

    fn mode(&self) -> &'static str {
        match self.lockstep {
            true => "lockstep",
            false => "realtime",
        }
    }

    /// Steps 1–2: the PD run and the μ calibration, then the DSMC run.
    fn realtime_steps(&self, pool: &Pool, base: &Path) -> Result<(), String> {
        let (mode, limit) = (self.mode(), self.plan.realtime_limit);
        let pd = RunSpec {
            config: base,
            mode,
            law: "pd",
            dir: "pd",
            name: "pd".into(),
            limit,
            slot: None,
        };
        self.trio(pool, &pd)
            .map_err(|e| format!("the PD run failed: {e}"))?;
        let dsmc_cfg = self.path("config/dsmc.toml");
        self.calibrate(base, &dsmc_cfg, &[], "calibrate")
            .map_err(|e| format!("calibration failed: {e}"))?;
        self.step(
            1,
            &format!(
                "PD experiment (eq. 24, {mode}) in {}; μ calibrated into {}",
                self.path("pd").display(),
                dsmc_cfg.display()
            ),
        );
        let dsmc = RunSpec {
            config: &dsmc_cfg,
            law: "dsmc",
            dir: "dsmc",
            name: "dsmc".into(),
            ..pd
        };
        self.trio(pool, &dsmc)
            .map_err(|e| format!("the DSMC run failed: {e}"))?;
        self.step(
            2,
            &format!(
                "DSMC experiment (λp = 5, λd = 1, ρ = 0, {mode}) in {}",
                self.path("dsmc").display()
            ),
        );
        Ok(())
    }

    /// The identification run's config, then every job of steps 3–7; the
    /// longest (the identification run) first.
    fn start_jobs(self: &Arc<Self>, pool: &Pool) -> Result<(), String> {
        let d = ID_DISTANCE;
        config(
            &self.path("config/dsmc.toml"),
            &self.path("config/ident.toml"),
            &[
                format!("reference.excitation_rms={ID_RMS}"),
                format!("reference.excitation_band_hz={ID_BAND_HZ}"),
                format!("reference.excitation_band_gain={ID_BAND_GAIN}"),
                "reference.excitation_fade_s=0.5".into(),
                format!("reference.distance=[{d}, {d}, {d}]"),
                format!("reference.duration={}", self.plan.id_duration),
                "reference.dwell_before=0.5".into(),
                "reference.dwell_after=0.5".into(),
                "safety.supervisor_policy=false".into(),
            ],
        )?;
        for job in [Job::Ident, Job::Fig6, Job::PlotPd, Job::Fig1] {
            pool.submit(self, job);
        }
        let sweep = self.path("sweep");
        let _ = std::fs::remove_dir_all(&sweep);
        mkdir(&sweep)?;
        for b in self.plan.betas {
            pool.submit(self, Job::Sweep(b.to_string()));
        }
        Ok(())
    }

    /// Steps 3–6 as their jobs end.
    fn await_steps_3_to_6(&self, pool: &Pool) -> Result<(), String> {
        pool.wait_for(self, &[Job::Fig1])?;
        let fig1: Fig1Summary = read_as(&self.path("fig1.json"))?;
        let crossing = fig1
            .crossing_beta_from_table
            .map_or("None".into(), py_round2);
        self.step(
            3,
            &format!("Fig. 1: fig1.png, fig1.csv (crossing κd = 2√κp at β = {crossing})"),
        );
        pool.wait_for(self, &[Job::Ident])?;
        self.step(
            4,
            &format!(
                "Fig. 3: FRF of joint 1 from the identification run (lockstep, multisine {ID_RMS} rad rms raised per band below the crossover, {} s move) in {}",
                self.plan.id_duration,
                self.path("ident").display()
            ),
        );
        let s = read_as::<FrfSummary>(&self.path("frf.json"))?.sensitivity;
        // In frf.json's key order (sorted): S_meas, S_obs, S_pd.
        let peaks: Vec<String> = [("S_meas", s.S_meas), ("S_obs", s.S_obs), ("S_pd", s.S_pd)]
            .into_iter()
            .filter_map(|(k, p)| p.map(|p| format!("{k} peak {:.2} at {:.0} Hz", p.value, p.f_hz)))
            .collect();
        self.step(5, &format!("sensitivity.png: {}", peaks.join("; ")));
        pool.wait_for(self, &[Job::Fig6, Job::PlotPd])?;
        self.step(
            6,
            "Figs. 4, 5, 6 of the DSMC run: fig4.png, fig5.png, fig6.png",
        );
        Ok(())
    }

    /// The sweep's runs so far, summarized (beta_sweep.*).
    fn summarize(&self) -> Result<SweepSummary, String> {
        let mut runs = self.sweep_runs()?;
        runs.sort();
        super::sweep::sweep(&runs, &self.out)
            .map_err(|e| format!("summarizing the sweep failed: {e}"))?;
        read_as(&self.path("beta_sweep.json"))
    }

    fn sweep_runs(&self) -> Result<Vec<PathBuf>, String> {
        let dir = self.path("sweep");
        let entries =
            std::fs::read_dir(&dir).map_err(|e| format!("cannot read {}: {e}", dir.display()))?;
        Ok(entries
            .filter_map(Result::ok)
            .filter(|e| e.file_name().to_string_lossy().starts_with("beta_"))
            .map(|e| e.path())
            .collect())
    }

    /// Step 7: the sweep's jobs, the bisection (each β from the runs
    /// before it, one run at a time: the geometric mean of the last β
    /// inside S^rs and the first out), and the linear loop's prediction.
    fn sweep_step(self: &Arc<Self>, pool: &Pool, base: &Path) -> Result<(), String> {
        let all: Vec<Job> = self
            .plan
            .betas
            .iter()
            .map(|b| Job::Sweep(b.to_string()))
            .collect();
        pool.wait_for(self, &all)?;
        for _ in 0..self.plan.bisections {
            let s = self.summarize()?;
            let next = match (s.stable_max, s.unstable_min) {
                (Some(a), Some(b)) if a != 0.0 && b != 0.0 => py_g((a * b).sqrt(), 4),
                _ => break,
            };
            if self.path(&format!("sweep/beta_{next}")).exists() {
                break;
            }
            pool.submit(self, Job::Sweep(next.clone()));
            pool.wait_for(self, &[Job::Sweep(next)])?;
        }
        let s = self.summarize()?;
        let out = self
            .tool(
                lab_cmd("loop")
                    .arg("--config")
                    .arg(base)
                    .args(["--beta-sweep", "--frf"])
                    .arg(self.path("frf.csv"))
                    .arg("--json"),
                "rrr-lab loop",
            )
            .map_err(|e| format!("the loop analysis failed: {e}"))?;
        write(
            &self.path("loop.json"),
            &String::from_utf8_lossy(&out.stdout),
        )?;
        let lp: LoopReport = read_as(&self.path("loop.json"))?;
        self.step(
            7,
            &format!(
                "β sweep ({} lockstep runs): inside S^rs up to β = {}, first out at {}; linear loop: unstable from β = {}",
                self.sweep_runs()?.len(),
                py_opt(s.stable_max),
                py_opt(s.unstable_min),
                lp.predicted_unstable_min.map_or("none".into(), |v| py_g(v, 3))
            ),
        );
        Ok(())
    }

    /// Beyond the paper: every registered law through `rrr-lab compare`
    /// on the same experiment and the identified FRF, into laws/ (its
    /// figure as compare.png); after the paper's runs, which it leaves as they are.
    fn laws_step(&self, pool: &Pool, base: &Path) -> Result<(), String> {
        let args = crate::compare::Args {
            quick: self.quick,
            out: self.path("laws"),
            laws: None,
            jobs: Some(pool.jobs.to_string()),
            frf: Some(self.path("frf.csv")),
            config: base.to_path_buf(),
            prefix: Some(format!("{}-laws", self.prefix)),
        };
        crate::compare::run(&args).map_err(|e| format!("rrr-lab compare failed: {}", e.msg))?;
        std::fs::copy(self.path("laws/compare.png"), self.path("compare.png"))
            .map_err(|e| format!("cannot copy compare.png: {e}"))?;
        self.say(&format!(
            "[{:>6} s] beyond the paper: the laws compared in {}",
            self.elapsed(),
            self.path("laws/COMPARE.md").display()
        ));
        Ok(())
    }

    /// Step 8: REPORT.md (beside the comparison's), then the step table.
    fn report_step(&self, compare: Option<&Path>) -> Result<(), String> {
        let cmp_out = compare.map(|_| self.path("compare"));
        report_md::report(
            &self.path("pd"),
            &self.path("dsmc"),
            &self.out,
            self.quick,
            cmp_out.as_deref(),
        )?;
        let md_path = self.path("REPORT.md");
        let md = std::fs::read_to_string(&md_path)
            .map_err(|e| format!("cannot read {}: {e}", md_path.display()))?
            + &report_md::beyond_the_paper(&self.path("laws"))?.unwrap_or_default();
        let holds = md
            .lines()
            .filter_map(|l| l.strip_suffix('.'))
            .find(|l| is_holds_line(l))
            .unwrap_or_default();
        let beside = compare.map_or(String::new(), |c| format!(" (beside {})", c.display()));

        self.step(8, &format!("REPORT.md: {holds}{beside}"));
        let mut table = String::from(
            "\n## Steps and elapsed time\n\n| step | what | elapsed [s] |\n|---|---|---|\n",
        );
        for row in self.times.lock().unwrap_or_else(|e| e.into_inner()).iter() {
            let _ = writeln!(table, "{row}");
        }
        let _ = write!(
            table,
            "\nTotal: {} s on {} cores.\n",
            self.elapsed(),
            cores()
        );
        write(&md_path, &(md + &table))?;
        self.say(&format!(
            "done in {} s: {}",
            self.elapsed(),
            md_path.display()
        ));
        Ok(())
    }

    /// One job of the pool, in job slot `slot`.
    fn run_job(&self, job: &Job, slot: usize, pool: &Pool) -> Result<(), String> {
        match job {
            Job::Ident => {
                let cfg = self.path("config/ident.toml");
                let spec = RunSpec {
                    limit: ID_LIMIT,
                    ..self.lockstep_run(&cfg, "ident", "ident".into(), slot)
                };
                self.trio(pool, &spec)
                    .map_err(|e| format!("the identification run failed: {e}"))?;
                let ident = self.path("ident");
                let gains = ident.join("gains.json");
                let out = self.tool(
                    controller_cmd("gains")
                        .arg("--config")
                        .arg(ident.join("config.toml")),
                    "rrr-controller gains",
                )?;
                write(&gains, &String::from_utf8_lossy(&out.stdout))?;
                // Joints 2 and 3 from the same run, for the laws designed
                // on each joint's identified mode (dsmc-flex, pid-notch).
                for j in [2, 3] {
                    super::frf::frf(&ident, &gains, &self.path(&format!("joint{j}")), j, 0.3)?;
                }
                super::frf::frf(&ident, &gains, &self.out, 1, 0.3).map(drop)
            }
            Job::Fig6 => {
                let dsmc = self.path("dsmc");
                plot(&dsmc)?;
                for (from, to) in [("reference.png", "fig4.png"), ("errors.png", "fig5.png")] {
                    std::fs::copy(dsmc.join(from), self.path(to))
                        .map_err(|e| format!("cannot copy {from} to {to}: {e}"))?;
                }
                fig6::fig6(&dsmc, &self.out).map(drop)
            }
            Job::PlotPd => plot(&self.path("pd")),
            Job::Fig1 => {
                let gains = self.path("fig1_gains.json");
                let out = self.tool(
                    controller_cmd("gains").args(["--beta-sweep", "--json"]),
                    "rrr-controller gains --beta-sweep",
                )?;
                write(&gains, &String::from_utf8_lossy(&out.stdout))?;
                super::fig1::fig1(&self.out, Some(&gains), 0.001).map(drop)
            }
            Job::Sweep(b) => {
                let cfg = self.path(&format!("config/sweep_beta_{b}.toml"));
                // λp = β, λd = 1, the supervisor only watches; μ from the
                // PD run again and σ_i = factor·(0.5Ts·β + 1)·μ_i by
                // condition (vi): the calibration of step 1 for these λ.
                let sets = [
                    format!("controller.dsmc.lambda_p=[{b}, {b}, {b}]"),
                    "controller.dsmc.lambda_d=[1.0, 1.0, 1.0]".into(),
                    "safety.supervisor_policy=false".into(),
                ];
                self.calibrate(
                    &self.path("config/dsmc.toml"),
                    &cfg,
                    &sets,
                    &format!("sweep_config_{b}"),
                )
                .map_err(|e| format!("cannot write {}: {e}", cfg.display()))?;
                let dir = format!("sweep/beta_{b}");
                let spec = self.lockstep_run(&cfg, &dir, format!("sweep-{b}"), slot);
                self.trio(pool, &spec)
                    .map_err(|e| format!("the sweep run β = {b} failed: {e}"))
            }
        }
    }
}

/// "N of M statements hold" (REPORT.md's summary line, without its period).
fn is_holds_line(l: &str) -> bool {
    let w: Vec<&str> = l.split(' ').collect();
    w.len() == 5
        && [w[0], w[2]]
            .iter()
            .all(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
        && w[1] == "of"
        && w[3..] == ["statements", "hold"]
}

/// `dst` = `src` with `sets` applied (comments kept) and checked.
fn config(src: &Path, dst: &Path, sets: &[String]) -> Result<(), String> {
    let text =
        std::fs::read_to_string(src).map_err(|e| format!("cannot read {}: {e}", src.display()))?;
    let text = edit_config_text(&text, sets).map_err(|e| format!("{}: {e}", src.display()))?;
    write(dst, &text)
}

fn plot(dir: &Path) -> Result<(), String> {
    crate::run_figures::plot_run(dir)
        .map(drop)
        .map_err(|e| format!("plotting {} failed: {e}", dir.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_line_of_the_report() {
        assert!(is_holds_line("9 of 11 statements hold"));
        assert!(!is_holds_line("nine of 11 statements hold"));
        assert!(!is_holds_line("9 of 11 statements hold here"));
    }
}
