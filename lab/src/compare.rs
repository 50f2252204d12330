//! `rrr-lab compare` (issue 30, item 4): every registered control law
//! through the trio on the same experiment, side by side. Per law a
//! lockstep run (the measures, `measure`) and a realtime run (the
//! controller's compute time), the stability limit of its knob (`knob`)
//! from a bisection of lockstep runs, and beside it the margins predicted
//! from the identified FRF (`predict`). Writes compare.json (`types`),
//! COMPARE.md (`render`, from the json's types) and compare.png.

pub mod knob;
pub mod measure;
pub mod predict;
pub mod render;
pub mod runs;
pub mod types;

use std::path::{Path, PathBuf};
use std::time::Duration;

use rrr_common::cli::{edit_config_text, CmdResult, Failure, OrFail};
use rrr_common::Config;
use rrr_controller::laws;

use crate::loop_analysis::{read_frf_csv, Frf};
use crate::paper::{pretty, write, Run};
use knob::Knob;
use runs::{Runner, Spec};
use types::{Compare, KnobPoint, LawResult, Prediction};

/// Laws the comparison knows a knob for, registered on this branch or not:
/// asking for one that is not registered is a note, not an error.
const KNOWN: [&str; 4] = ["dsmc", "pd", "dsmc-flex", "pid-notch"];

/// max|e| above this is no longer "bounded" \[rad\].
pub const MAX_E_BOUND: f64 = 0.05;

/// The quick experiment: a quarter turn of every joint in 1 s.
const QUICK_SETS: [&str; 4] = [
    "reference.distance=[0.7853981633974483, 0.7853981633974483, 0.7853981633974483]",
    "reference.duration=1.0",
    "reference.dwell_before=0.2",
    "reference.dwell_after=0.3",
];

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// A short experiment and a coarse knob grid (the smoke test).
    #[arg(long)]
    pub quick: bool,
    #[arg(long, value_name = "DIR", default_value = "results/compare")]
    pub out: PathBuf,
    /// Laws to compare, separated by commas (default: every registered law).
    #[arg(long, value_name = "a,b,…", value_delimiter = ',')]
    pub laws: Option<Vec<String>>,
    /// Lockstep trios at once (1 to 64; default: the cores).
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub jobs: Option<String>,
    /// Joint 1's identified FRF (`paper frf`'s frf.csv): the predicted
    /// margins. pid-notch's designs take joints 2–3's from DIR/joint2/frf.csv
    /// and DIR/joint3/frf.csv beside it (`paper reproduce` writes them), or
    /// joint 1's when absent.
    #[arg(long, value_name = "DIR/frf.csv")]
    pub frf: Option<PathBuf>,
    /// The experiment.
    #[arg(long, value_name = "FILE", default_value = "config/default.toml")]
    pub config: PathBuf,
    /// The iceoryx2 prefix of its trios (`<prefix>-<run>`).
    #[arg(long)]
    pub prefix: Option<String>,
}

/// What the comparison runs on.
struct Setup {
    laws: Vec<&'static laws::Entry>,
    notes: Vec<String>,
    /// Each joint's FRF (`sibling_frfs`): joint 1's for the predictions,
    /// all three for the designs the knob runs.
    frfs: Option<[Frf; 3]>,
    base_text: String,
    cfg: Config,
    jobs: usize,
}

/// The registered laws `asked` names (all by default), and a note per known one not registered.
fn pick_laws(
    asked: Option<&[String]>,
) -> Result<(Vec<&'static laws::Entry>, Vec<String>), Failure> {
    let Some(asked) = asked else {
        return Ok((laws::LAWS.iter().collect(), Vec::new()));
    };
    let mut picked = Vec::new();
    let mut notes = Vec::new();
    for name in asked {
        match laws::entry(name) {
            Some(e) => picked.push(e),
            None if KNOWN.contains(&name.as_str()) => {
                notes.push(format!("{name}: not registered in this build, skipped"))
            }
            None => {
                return Err(Failure::bad_input(format!(
                    "--laws {name}: no such law (laws: {})",
                    laws::names()
                )))
            }
        }
    }
    if picked.is_empty() {
        return Err(Failure::bad_input("--laws: no registered law named"));
    }
    Ok((picked, notes))
}

/// The three joints' FRFs for the designs: joint 1's, and joints 2–3's
/// where `paper reproduce` writes them beside it (DIR/joint2/frf.csv,
/// DIR/joint3/frf.csv), else joint 1's.
fn sibling_frfs(joint1: &Path, f1: &Frf) -> Result<[Frf; 3], String> {
    let dir = joint1.parent().unwrap_or(Path::new("."));
    let other = |j: usize| -> Result<Frf, String> {
        let p = dir.join(format!("joint{j}")).join("frf.csv");
        match p.is_file() {
            true => read_frf_csv(&p).map_err(|e| format!("{}: {e}", p.display())),
            false => Ok(f1.clone()),
        }
    };
    Ok([f1.clone(), other(2)?, other(3)?])
}

fn setup(a: &Args) -> Result<Setup, Failure> {
    let jobs = crate::faults::parse_jobs(a.jobs.as_deref())?;
    let (laws, notes) = pick_laws(a.laws.as_deref())?;
    let text = std::fs::read_to_string(&a.config)
        .map_err(|e| Failure::bad_input(format!("--config {}: {e}", a.config.display())))?;
    let quick: Vec<String> = match a.quick {
        true => QUICK_SETS.map(String::from).to_vec(),
        false => Vec::new(),
    };
    let base_text = edit_config_text(&text, &quick).map_err(Failure::bad_input)?;
    let cfg = Config::from_toml_str(&base_text)
        .map_err(|e| Failure::bad_input(format!("--config {}: {e}", a.config.display())))?;
    let frf = a
        .frf
        .as_ref()
        .map(|p| read_frf_csv(p).map_err(|e| Failure::bad_input(format!("--frf: {e}"))))
        .transpose()?;
    if frf.as_ref().is_some_and(Vec::is_empty) {
        return Err(Failure::bad_input("--frf: no reliable line"));
    }
    let frfs = match (&a.frf, &frf) {
        (Some(p), Some(f1)) => Some(sibling_frfs(p, f1).map_err(Failure::bad_input)?),
        _ => None,
    };
    Ok(Setup {
        laws,
        notes,
        frfs,
        base_text,
        cfg,
        jobs,
    })
}

/// `rrr-lab compare`: bad flags exit 2, a failed run 1.
pub fn main(a: &Args) -> CmdResult {
    run(a)?;
    println!("{}", a.out.join("COMPARE.md").display());
    Ok(())
}

/// The whole comparison into `a.out` (also `paper reproduce`'s "Beyond the paper").
pub fn run(a: &Args) -> Result<Compare, Failure> {
    let s = setup(a)?;
    rrr_common::rt::install_termination_handler();
    compare(a, s).or_runtime()
}

fn compare(a: &Args, mut s: Setup) -> Result<Compare, String> {
    for d in ["runs", "logs", "config"] {
        crate::paper::mkdir(&a.out.join(d))?;
    }
    let out = a.out.canonicalize().map_err(|e| format!("--out: {e}"))?;
    let config = out.join("config/base.toml");
    write(&config, &s.base_text)?;
    let runner = Runner {
        out: out.clone(),
        config,
        prefix: a
            .prefix
            .clone()
            .unwrap_or_else(|| format!("rrr-cmp-{}", std::process::id())),
        limit: Duration::from_secs(if a.quick { 30 } else { 120 }),
    };
    let spec = |law: &str, mode: &'static str| Spec {
        name: format!("{law}-{mode}"),
        law: law.into(),
        mode,
        sets: Vec::new(),
    };
    let lockstep: Vec<Spec> = s.laws.iter().map(|e| spec(e.name, "lockstep")).collect();
    let realtime: Vec<Spec> = s.laws.iter().map(|e| spec(e.name, "realtime")).collect();
    let ran = runner.run_all(&lockstep, s.jobs);
    // One realtime trio at a time, on the config's layout: its compute
    // time is the machine's, not a neighbour's.
    let rt = runner.run_all(&realtime, 1);
    let move_end = s.cfg.reference.dwell_before + s.cfg.reference.duration;
    let mut results = Vec::new();
    for ((e, l), r) in s.laws.iter().zip(ran).zip(rt) {
        let run = Run::load(&l?)?;
        let rep = Run::load(&r?)?
            .report
            .ok_or("the realtime run has no report")?;
        let p = &rep.timing.controller_compute_ns;
        let predicted = predicted(&s, e.name, &[])?;
        results.push(LawResult {
            name: e.name.into(),
            sliding: e.sliding,
            joints: measure::measure(&run, move_end, e.sliding)?,
            compute_p50_ns: p.p50,
            compute_p99_ns: p.p99,
            predicted,
            limit: None,
        });
    }
    s.notes.extend(sweep(a.quick, &s, &runner, &mut results)?);
    let c = Compare {
        quick: a.quick,
        config: a.config.display().to_string(),
        frf: a.frf.as_ref().map(|p| p.display().to_string()),
        move_end_s: move_end,
        laws: results,
        notes: std::mem::take(&mut s.notes),
    };
    write(&out.join("compare.json"), &pretty(&c))?;
    write(&out.join("COMPARE.md"), &render::compare_md(&c))?;
    plot(&runner, &c, &out.join("compare.png"))?;
    Ok(c)
}

/// The config of `law` on the base text with `sets`.
fn law_cfg(base: &str, law: &str, sets: &[String]) -> Result<Config, String> {
    let mut all = vec![format!("controller.law={law:?}")];
    all.extend_from_slice(sets);
    Config::from_toml_str(&edit_config_text(base, &all)?).map_err(|e| e.to_string())
}

/// One knob point from its run (or why it failed) and its prediction.
fn point(v: f64, run: Result<PathBuf, String>, sliding: bool, p: Option<Prediction>) -> KnobPoint {
    let mut pt = KnobPoint {
        value: v,
        stable: false,
        why: None,
        max_e: f64::NAN,
        predicted: p,
    };
    let rep = match run.and_then(|d| Run::load(&d)).map(|r| r.report) {
        Ok(Some(rep)) => rep,
        Ok(None) => {
            pt.why = Some("no report".into());
            return pt;
        }
        Err(e) => {
            pt.why = Some(e);
            return pt;
        }
    };
    pt.max_e = rep.tracking.max_abs_error();
    pt.why = if !rep.run.complete() {
        Some("incomplete run".into())
    } else if rep.faults.safe_stop.is_some() {
        Some("safe stop".into())
    } else if pt.max_e.is_nan() || pt.max_e > MAX_E_BOUND {
        Some(format!("max|e| {:.3e} > {MAX_E_BOUND}", pt.max_e))
    } else if sliding && !rep.sliding.all_inside() {
        Some("left S^rs".into())
    } else {
        None
    };
    pt.stable = pt.why.is_none();
    pt
}

/// The knob sweeps of every law that has one: the grid of every law at
/// once, then one bisection value per law per round.
fn sweep(
    quick: bool,
    s: &Setup,
    runner: &Runner,
    results: &mut [LawResult],
) -> Result<Vec<String>, String> {
    let mut work: Vec<(usize, Knob, Vec<KnobPoint>)> = Vec::new();
    let mut notes = Vec::new();
    for (i, r) in results.iter().enumerate() {
        match knob::knob(&r.name) {
            Some(k) => work.push((i, k, Vec::new())),
            None => notes.push(format!("{}: no knob to sweep", r.name)),
        }
    }
    let (grid_runs, rounds) = (
        |k: Knob| k.grid(quick).0.to_vec(),
        work.iter().map(|w| w.1.grid(quick).1).max().unwrap_or(0),
    );
    let mut todo: Vec<(usize, f64)> = work
        .iter()
        .enumerate()
        .flat_map(|(w, (_, k, _))| grid_runs(*k).into_iter().map(move |v| (w, v)))
        .collect();
    for round in 0..=rounds {
        let mut specs = Vec::new();
        let mut keep = Vec::new();
        for (w, v) in todo.drain(..) {
            let (i, k, _) = &work[w];
            let law = &results[*i].name;
            match k.sets(&s.cfg, v, s.frfs.as_ref()) {
                Ok(sets) => {
                    specs.push(Spec {
                        name: format!("{law}-{}-{v}", k.name()),
                        law: law.clone(),
                        mode: "lockstep",
                        sets,
                    });
                    keep.push((w, v));
                }
                Err(e) => notes.push(format!("{law}: {} {v}: {e}", k.name())),
            }
        }
        let ran = runner.run_all(&specs, s.jobs);
        for ((w, v), (r, spec)) in keep.into_iter().zip(ran.into_iter().zip(&specs)) {
            let (i, _, pts) = &mut work[w];
            let p = predicted(s, &spec.law, &spec.sets)?;
            pts.push(point(v, r, results[*i].sliding, p));
            pts.sort_by(|a, b| a.value.total_cmp(&b.value));
        }
        if round < rounds {
            todo = work
                .iter()
                .enumerate()
                .filter(|(_, (_, k, _))| round < k.grid(quick).1)
                .filter_map(|(w, (_, _, pts))| knob::bisect(pts).map(|v| (w, v)))
                .collect();
        }
    }
    for (i, k, pts) in work {
        let mut grid = Vec::new();
        for v in k.prediction_grid(quick) {
            let sets = k.sets(&s.cfg, v, s.frfs.as_ref());
            if let (Ok(sets), Some(_)) = (sets, &s.frfs) {
                if let Some(p) = predicted(s, &results[i].name, &sets)? {
                    grid.push((v, p));
                }
            }
        }
        if !pts.is_empty() {
            results[i].limit = Some(knob::limit(k, pts, &grid));
        }
    }
    Ok(notes)
}

/// The prediction of `law` with `sets` on the FRF, if there is one.
fn predicted(s: &Setup, law: &str, sets: &[String]) -> Result<Option<Prediction>, String> {
    s.frfs
        .as_ref()
        .map(|[f, ..]| predict::predict(&law_cfg(&s.base_text, law, sets)?, f))
        .transpose()
}

/// compare.png: each law's joint-1 error, and its cumulative power spectrum.
fn plot(runner: &Runner, c: &Compare, png: &Path) -> Result<(), String> {
    use crate::chart::{self, Layout, Line, Panel, BLUE, GREEN, ORANGE, PURPLE, RED};
    const COLORS: [plotters::style::RGBColor; 5] = [BLUE, ORANGE, GREEN, RED, PURPLE];
    let mut top = Panel::new("joint 1: e = q − q_r", "t [s]", "e [rad]");
    let mut bottom = Panel::new(
        "joint 1: cumulative power spectrum of e",
        "f [Hz]",
        "CPS [rad²]",
    )
    .log_x();
    for (n, l) in c.laws.iter().enumerate() {
        let run = Run::load(&runner.dir(&format!("{}-lockstep", l.name)))?;
        let t = run.traj.col("t")?;
        let (e, _) = crate::paper::measures::errors(&run, 0)?;
        let fs = 1.0 / (t[1] - t[0]);
        let (f, cps) = crate::welch::cps(&e, fs, 8)?;
        let color = COLORS[n % COLORS.len()];
        top.lines.push(Line::new(
            l.name.clone(),
            chart::zip(t, e.iter().copied()),
            color,
            1,
        ));
        bottom.lines.push(Line::new(
            l.name.clone(),
            f.into_iter().zip(cps).filter(|(f, _)| *f > 0.0).collect(),
            color,
            2,
        ));
    }
    chart::figure(
        png,
        (1100, 900),
        "The laws compared: lockstep trio runs",
        Layout::Grid(2, 1),
        &[top, bottom],
    )
}
