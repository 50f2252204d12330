//! `rrr-lab split` (scripts/run-split.sh): the experiment as two hosts on
//! one machine (root). Plant, controller and a bridge run in the `robot`
//! namespaces, a bridge and the supervisor in `operator`'s, joined by a
//! veth pair and zenoh; each side has its own /dev/shm and iceoryx2 root
//! (scripts/split-ns.sh), so nothing crosses but what the bridges carry.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use clap::Parser;
use rrr_common::cli::{config_values, CmdResult, ConfigArgs, Failure, OrFail, Overrides};
use rrr_common::config::BridgeCertFiles;

use crate::launch::{bin_dir, repo_root, run_bounded, trio_timeout, Proc, Trio};

const PROGRAM: &str = "rrr-lab split";

/// The flags of `rrr-lab split`.
#[derive(Parser, Debug)]
#[command(
    name = "rrr-lab split",
    about = "The trio as two hosts on one machine (root): robot and operator namespaces joined by rrr-bridge over zenoh"
)]
pub struct SplitArgs {
    /// Where report.json (the operator's), trajectory.csv, bridge-*.json and the logs go.
    #[arg(long, default_value = "results/split")]
    pub out: PathBuf,
    /// e.g. "delay=5ms,jitter=1ms,loss=1%": netem where the kernel has it,
    /// else rrr-bridge's own seeded impairment on what each bridge forwards.
    #[arg(long)]
    pub impair: Option<String>,
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The iceoryx2 prefix (default: split<pid>).
    #[arg(long)]
    pub prefix: Option<String>,
    /// The seed of rrr-bridge's impairment.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Take the link down S seconds after the plant starts (up again after DURATION).
    #[arg(long, value_name = "S[:DURATION]", value_parser = parse_cut, allow_hyphen_values = true)]
    pub cut_at: Option<Cut>,
    /// Press the operator's stop (SIGUSR1 to the supervisor) S seconds after the plant starts.
    #[arg(long, value_name = "S", value_parser = parse_secs, allow_hyphen_values = true)]
    pub stop_at: Option<f64>,
    /// The robot side's bridge: rrr-bridge, or iceoryx2's own
    /// iox2-link-tunnel-zenoh ($IOX2_TUNNEL or on PATH).
    #[arg(long, value_enum, default_value_t = RobotBridge::Rrr)]
    pub robot_bridge: RobotBridge,
    /// Pass --live to the supervisor.
    #[arg(long)]
    pub live: bool,
    /// Pass --foxglove [ADDR] to the supervisor on the operator's host:
    /// the remote robot live in Foxglove, from the operator's namespace.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = rrr_common::cli::FOXGLOVE_ADDR)]
    pub foxglove: Option<String>,
    /// Join the bridges over plain TCP, not mutual TLS with throw-away
    /// certificates (anyone who reaches the robot's endpoint joins).
    #[arg(long)]
    pub insecure: bool,
    /// A stranger dials the robot's bridge from the operator's host S
    /// seconds after the plant starts (repeatable): `anonymous` (no
    /// certificate) or `foreign` (another CA's) try to command a stop;
    /// `operator-telemetry` (the operator's certificate) forges telemetry;
    /// `forged-supervisor` (the same) sends messages the robot's check
    /// drops. Each leaves intruder-KIND.json.
    #[arg(long, value_name = "KIND@S", value_parser = parse_intrusion)]
    pub intrude: Vec<Intrusion>,
}

/// Who dials in, as `--intrude` names them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Intruder {
    Anonymous,
    Foreign,
    OperatorTelemetry,
    ForgedSupervisor,
}

impl Intruder {
    pub const ALL: [(&'static str, Intruder); 4] = [
        ("anonymous", Intruder::Anonymous),
        ("foreign", Intruder::Foreign),
        ("operator-telemetry", Intruder::OperatorTelemetry),
        ("forged-supervisor", Intruder::ForgedSupervisor),
    ];

    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(_, k)| *k == self)
            .map_or("", |(n, _)| n)
    }
}

/// `--intrude KIND@S`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrusion {
    pub kind: Intruder,
    pub at: f64,
}

fn parse_intrusion(s: &str) -> Result<Intrusion, String> {
    let names: Vec<_> = Intruder::ALL.iter().map(|(n, _)| *n).collect();
    let rule = || format!("must be KIND@S, KIND one of {}", names.join(", "));
    let (kind, at) = s.split_once('@').ok_or_else(rule)?;
    let kind = Intruder::ALL
        .iter()
        .find(|(n, _)| *n == kind)
        .map(|(_, k)| *k)
        .ok_or_else(rule)?;
    Ok(Intrusion {
        kind,
        at: parse_secs(at).map_err(|_| rule())?,
    })
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum RobotBridge {
    Rrr,
    Upstream,
}

/// `--cut-at S[:DURATION]`, in seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cut {
    pub at: f64,
    pub restore_after: Option<f64>,
}

fn parse_secs(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 && !s.starts_with('+') => Ok(v),
        _ => Err("must be seconds".into()),
    }
}

fn parse_cut(s: &str) -> Result<Cut, String> {
    let rule = || "must be S or S:DURATION in seconds".to_string();
    let (at, after) = match s.split_once(':') {
        Some((a, d)) => (a, Some(d)),
        None => (s, None),
    };
    Ok(Cut {
        at: parse_secs(at).map_err(|_| rule())?,
        restore_after: after.map(parse_secs).transpose().map_err(|_| rule())?,
    })
}

/// The flags after `rrr-lab split`, a bad one as one line naming it.
pub fn parse(args: &[String]) -> Result<Option<SplitArgs>, Failure> {
    match SplitArgs::try_parse_from(
        std::iter::once(PROGRAM.to_string()).chain(args.iter().cloned()),
    ) {
        Ok(a) => Ok(Some(a)),
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayHelp => {
            print!("{e}");
            Ok(None)
        }
        Err(e) => Err(Failure::bad_input(rrr_common::cli::one_line(&e))),
    }
}

/// netem's DELAY, JITTER and LOSS from `delay=5ms,jitter=1ms,loss=1%` (0 for any not given).
pub fn netem_args(impair: &str) -> [String; 3] {
    let get = |key: &str, zero: &str| {
        impair
            .split(',')
            .filter_map(|p| p.trim().split_once('='))
            .find(|(k, _)| k.trim() == key)
            .map_or(zero.to_string(), |(_, v)| v.trim().to_string())
    };
    [get("delay", "0ms"), get("jitter", "0ms"), get("loss", "0%")]
}

/// One side of the split.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Robot,
    Operator,
}

/// The two hosts of one run, as `split-ns.sh up` made them; torn down
/// (`split-ns.sh down`) when dropped, even after a failure.
#[derive(Debug)]
pub struct Hosts {
    pub name: String,
    pub robot_ip: String,
    pub operator_ip: String,
    pub robot_ns: String,
    pub operator_ns: String,
    pub robot_mnt: PathBuf,
    pub operator_mnt: PathBuf,
    torn_down: bool,
}

/// How long one namespace command may take (`down` waits up to ~4 s for processes).
const NS_LIMIT: Duration = Duration::from_secs(60);

/// `scripts/split-ns.sh` with `args`, bounded: its stdout, or its stderr as the error.
pub fn split_ns(args: &[&str]) -> Result<String, String> {
    let script = repo_root().join("scripts/split-ns.sh");
    let what = format!("split-ns.sh {}", args.join(" "));
    let out = run_bounded(Command::new(&script).args(args), &what, NS_LIMIT)?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    match out.status.success() {
        true => Ok(String::from_utf8_lossy(&out.stdout).into_owned()),
        false => Err(format!(
            "{what} failed: {}",
            stderr.trim().replace('\n', "; ")
        )),
    }
}

impl Hosts {
    /// Make run `name` ([a-z0-9]{1,10}): namespaces, veth, private shm.
    pub fn up(name: &str) -> Result<Self, String> {
        let text = split_ns(&["up", name])?;
        match Self::parse(name, &text) {
            Ok(mut h) => {
                h.torn_down = false;
                Ok(h)
            }
            Err(e) => Err(match split_ns(&["down", name]) {
                Ok(_) => e,
                Err(d) => format!("{e}; {d}"),
            }),
        }
    }

    /// The `key=value` lines of `split-ns.sh up`.
    pub fn parse(name: &str, text: &str) -> Result<Self, String> {
        let mut h = Hosts {
            name: name.to_string(),
            robot_ip: String::new(),
            operator_ip: String::new(),
            robot_ns: String::new(),
            operator_ns: String::new(),
            robot_mnt: PathBuf::new(),
            operator_mnt: PathBuf::new(),
            // Only `up` makes something to tear down.
            torn_down: true,
        };
        for line in text.lines().filter(|l| !l.trim().is_empty()) {
            let (k, v) = line
                .split_once('=')
                .ok_or_else(|| format!("split-ns.sh up: not key=value: {line:?}"))?;
            let v = v.to_string();
            match k {
                "robot_ip" => h.robot_ip = v,
                "operator_ip" => h.operator_ip = v,
                "robot_ns" => h.robot_ns = v,
                "operator_ns" => h.operator_ns = v,
                "robot_mnt" => h.robot_mnt = v.into(),
                "operator_mnt" => h.operator_mnt = v.into(),
                _ => return Err(format!("split-ns.sh up: unknown key {k:?}")),
            }
        }
        let missing = [&h.robot_ip, &h.operator_ip, &h.robot_ns, &h.operator_ns]
            .iter()
            .any(|s| s.is_empty())
            || h.robot_mnt.as_os_str().is_empty()
            || h.operator_mnt.as_os_str().is_empty();
        match missing {
            true => Err(format!("split-ns.sh up: incomplete answer {text:?}")),
            false => Ok(h),
        }
    }

    /// `cmd` (program, arguments and environment) run on `side`: in its
    /// netns and mount ns, in this process's directory. nsenter execs it,
    /// so the child's pid is the command's own.
    pub fn enter(&self, side: Side, cmd: &Command) -> Command {
        let (ns, mnt) = match side {
            Side::Robot => (&self.robot_ns, &self.robot_mnt),
            Side::Operator => (&self.operator_ns, &self.operator_mnt),
        };
        let wd = cmd
            .get_current_dir()
            .map(Path::to_path_buf)
            .or_else(|| std::env::current_dir().ok())
            .unwrap_or_else(|| PathBuf::from("/"));
        let mut n = Command::new("nsenter");
        n.arg(format!("--net=/run/netns/{ns}"))
            .arg(format!("--mount={}", mnt.display()))
            .arg(format!("--wd={}", wd.display()))
            .arg("--")
            .arg(cmd.get_program())
            .args(cmd.get_args());
        for (k, v) in cmd.get_envs() {
            match v {
                Some(v) => n.env(k, v),
                None => n.env_remove(k),
            };
        }
        n
    }

    /// Cut (`false`) or restore (`true`) the link.
    pub fn link(&self, up: bool) -> Result<(), String> {
        split_ns(&[if up { "link-up" } else { "link-down" }, &self.name]).map(drop)
    }

    /// Tear everything of the run down now; Err if something is left.
    pub fn down(&mut self) -> Result<(), String> {
        self.torn_down = true;
        split_ns(&["down", &self.name])
            .or_else(|_| split_ns(&["down", &self.name]))
            .map(drop)
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        if !self.torn_down {
            if let Err(e) = self.down() {
                eprintln!("{PROGRAM}: teardown left something behind: {e}");
            }
        }
    }
}

/// A scratch directory removed when dropped.
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The flags' configs: the operator's, and the robot's, whose side judges
/// its supervisor lost by the network threshold (safety.remote_silence)
/// unless a --set says otherwise: heartbeats cross the network too.
fn configs(a: &SplitArgs, prefix: &str) -> Result<(String, String), Failure> {
    let load = |sets: Vec<String>| {
        Overrides {
            file: ConfigArgs {
                config: a.config.config.clone(),
                set: sets,
            },
            mode: Some("realtime".into()),
            controller: None,
            prefix: Some(prefix.to_string()),
        }
        .load_text()
        .or_bad_input()
    };
    let (operator, _) = load(a.config.set.clone())?;
    let silence = config_values(&operator, &["safety.remote_silence".to_string()])
        .or_bad_input()?
        .concat();
    let mut sets = vec![format!("safety.supervisor_silence={silence}")];
    sets.extend(a.config.set.iter().cloned());
    let (robot, _) = load(sets)?;
    Ok((operator, robot))
}

/// The upstream tunnel: $IOX2_TUNNEL, else iox2-link-tunnel-zenoh on PATH.
fn upstream_tunnel() -> Result<PathBuf, Failure> {
    use std::os::unix::fs::PermissionsExt;
    let exe = "iox2-link-tunnel-zenoh";
    let found = match std::env::var_os("IOX2_TUNNEL") {
        Some(p) => Some(PathBuf::from(p)),
        None => std::env::var_os("PATH").and_then(|p| {
            std::env::split_paths(&p)
                .map(|d| d.join(exe))
                .find(|p| p.is_file())
        }),
    };
    found
        .filter(|p| std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0))
        .ok_or_else(|| Failure::runtime(format!("--robot-bridge upstream: no {exe} (cargo install iceoryx2-integrations-zenoh-link-tunnel-cli --version 0.10.0, or set IOX2_TUNNEL)")))
}

/// This process runs as root (the effective uid of /proc/self/status).
fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status").is_ok_and(|s| {
        s.lines()
            .find_map(|l| l.strip_prefix("Uid:"))
            .and_then(|l| l.split_whitespace().nth(1))
            == Some("0")
    })
}

/// `rrr-lab split ARGS...`.
pub fn main(args: &[String]) -> CmdResult {
    let Some(a) = parse(args)? else {
        return Ok(());
    };
    if a.insecure && !a.intrude.is_empty() {
        return Err(Failure::bad_input(
            "--intrude: an --insecure link has no TLS to test",
        ));
    }
    if !is_root() {
        return Err(Failure::runtime(
            "needs root (network and mount namespaces)",
        ));
    }
    let limit = trio_timeout().or_bad_input()?;
    let pid = std::process::id();
    let prefix = a.prefix.clone().unwrap_or_else(|| format!("split{pid}"));
    let (operator_text, robot_text) = configs(&a, &prefix)?;
    let tunnel = match a.robot_bridge {
        RobotBridge::Upstream => Some(upstream_tunnel()?),
        RobotBridge::Rrr => None,
    };
    let out = std::fs::create_dir_all(&a.out)
        .and_then(|_| std::fs::canonicalize(&a.out))
        .map_err(|e| Failure::bad_input(format!("--out {}: {e}", a.out.display())))?;
    for old in std::fs::read_dir(&out).or_runtime()?.flatten() {
        let n = old.file_name().to_string_lossy().into_owned();
        if n == "report.json" || (n.starts_with("bridge-") && n.ends_with(".json")) {
            let _ = std::fs::remove_file(old.path());
        }
    }
    let scratch = Scratch(std::env::temp_dir().join(format!("rrr-split-{pid}")));
    let operator =
        Trio::from_text(&prefix, &scratch.0.join("operator"), &operator_text).or_runtime()?;
    let robot = Trio::from_text(&prefix, &scratch.0.join("robot"), &robot_text).or_runtime()?;

    rrr_common::rt::install_termination_handler();
    let hosts = Hosts::up(&format!("s{pid}").chars().take(10).collect::<String>())
        .map_err(|e| Failure::runtime(format!("cannot create the namespaces: {e}")))?;
    let (bridge_impair, link) = impairment(&a, &hosts);
    println!(
        "{PROGRAM}: robot {}, operator {}, prefix {prefix}, {link}",
        hosts.robot_ip, hosts.operator_ip
    );
    let certs = match a.insecure {
        true => None,
        false => Some(Certs::make(&scratch.0, &hosts, &operator)?),
    };
    let run = Run {
        hosts: &hosts,
        out: &out,
        prefix: &prefix,
        endpoint: format!(
            "{}/{}:7447",
            if certs.is_some() { "quic" } else { "tcp" },
            hosts.robot_ip
        ),
        certs: certs.as_ref(),
        config: &operator.config,
    };
    let mut procs = run.start(&a, &operator, &robot, tunnel.as_deref(), &bridge_impair)?;
    let t0 = Instant::now();
    let timers = run.timers(&a, procs[2].child.id() as i32);
    let intruders = run.intruders(&a);
    let mut failed = run.wait(&mut procs, t0, limit);
    drop(timers);
    for i in intruders {
        match i.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => failed.push(e),
            Err(_) => failed.push("an intruder's thread panicked".into()),
        }
    }
    if !out.join("report.json").is_file() {
        failed.push(format!("no report in {}", out.display()));
    }
    if let Ok(log) = std::fs::read_to_string(out.join("supervisor.log")) {
        print!("{log}");
    }
    drop(procs);
    drop(hosts);
    match failed.is_empty() {
        true => Ok(()),
        false => Err(Failure::runtime(format!(
            "the run failed: {}",
            failed.join("; ")
        ))),
    }
}

/// How --impair is applied: netem on the veth where the kernel has it,
/// else the bridges' own flags; and the words for it.
fn impairment(a: &SplitArgs, hosts: &Hosts) -> (Vec<String>, String) {
    let Some(imp) = &a.impair else {
        return (Vec::new(), "no impairment".into());
    };
    let [d, j, l] = netem_args(imp);
    let netem =
        split_ns(&["netem-available"]).and_then(|_| split_ns(&["netem", &hosts.name, &d, &j, &l]));
    match netem {
        Ok(_) => (Vec::new(), format!("netem {imp}")),
        Err(_) => (
            ["--impair", imp, "--seed", &a.seed.to_string()]
                .map(String::from)
                .to_vec(),
            format!("rrr-bridge --impair {imp} (no netem in this kernel)"),
        ),
    }
}

/// One split run's places: its hosts, output directory, prefix and zenoh
/// endpoint, its certificates (none: plain TCP), and the config the
/// bridges read.
struct Run<'a> {
    hosts: &'a Hosts,
    out: &'a Path,
    prefix: &'a str,
    endpoint: String,
    certs: Option<&'a Certs>,
    config: &'a Path,
}

/// A run's throw-away certificates (`rrr-bridge certs`): the robot's and
/// the operator's, and another CA's set, for the `foreign` intruder.
struct Certs {
    own: BridgeCertFiles,
    foreign: BridgeCertFiles,
}

impl Certs {
    /// Both sets in `dir`, the robot's naming its address in `hosts`.
    fn make(dir: &Path, hosts: &Hosts, cfg: &Trio) -> Result<Self, Failure> {
        let make = |leaf: &str| -> Result<BridgeCertFiles, Failure> {
            let mut c = Command::new(bin_dir().join("rrr-bridge"));
            c.arg("certs")
                .arg("--config")
                .arg(&cfg.config)
                .arg("--out")
                .arg(dir.join(leaf))
                .args(["--robot-host", &hosts.robot_ip]);
            let out =
                run_bounded(&mut c, "rrr-bridge certs", NS_LIMIT).map_err(Failure::runtime)?;
            if !out.status.success() {
                return Err(Failure::runtime(format!(
                    "rrr-bridge certs failed: {}",
                    String::from_utf8_lossy(&out.stderr).trim()
                )));
            }
            serde_json::from_slice(&out.stdout).map_err(|e| {
                Failure::runtime(format!("rrr-bridge certs printed no file list: {e}"))
            })
        };
        Ok(Self {
            own: make("certs")?,
            foreign: make("foreign")?,
        })
    }

    /// The `--set`s that give one side's bridge its identity.
    fn sets(&self, side: Side) -> Vec<String> {
        let c = &self.own;
        let (cert, key) = match side {
            Side::Robot => (&c.robot_certificate, &c.robot_private_key),
            Side::Operator => (&c.operator_certificate, &c.operator_private_key),
        };
        [("ca", &c.ca), ("certificate", cert), ("private_key", key)]
            .into_iter()
            .flat_map(|(k, p)| {
                [
                    "--set".to_string(),
                    format!("bridge.{k}={:?}", p.display().to_string()),
                ]
            })
            .collect()
    }
}

/// Names of the five processes, in the order `Run::start` starts them.
const LOGS: [&str; 5] = [
    "bridge-robot",
    "bridge-operator",
    "supervisor",
    "controller",
    "plant",
];

impl Run<'_> {
    /// `cmd` on `side`, its stdout and stderr into `<out>/<log>.log`.
    fn spawn(&self, side: Side, log: &str, cmd: &Command) -> Result<Proc, Failure> {
        let path = self.out.join(format!("{log}.log"));
        let file = std::fs::File::create(&path)
            .map_err(|e| Failure::runtime(format!("{}: {e}", path.display())))?;
        let mut n = self.hosts.enter(side, cmd);
        n.stdin(Stdio::null())
            .stdout(file.try_clone().or_runtime()?)
            .stderr(file);
        let child = n
            .spawn()
            .map_err(|e| Failure::runtime(format!("cannot start {log}: {e}")))?;
        Ok(Proc::new(log, child))
    }

    /// The two bridges, then the supervisor, the controller and the plant (the clock), as `LOGS`.
    fn start(
        &self,
        a: &SplitArgs,
        operator: &Trio,
        robot: &Trio,
        tunnel: Option<&Path>,
        impair: &[String],
    ) -> Result<Vec<Proc>, Failure> {
        let bridge = |side: Side, flag: &str| {
            let name = match side {
                Side::Robot => "robot",
                Side::Operator => "operator",
            };
            let mut c = Command::new(bin_dir().join("rrr-bridge"));
            c.args(["--side", name, flag, &self.endpoint])
                .arg("--config")
                .arg(&operator.config)
                .args(["--prefix", self.prefix])
                .args(impair)
                .arg("--report")
                .arg(self.out.join(format!("bridge-{name}.json")));
            match self.certs {
                Some(certs) => c.args(certs.sets(side)),
                None => c.arg("--insecure"),
            };
            c
        };
        let robot_bridge = match tunnel {
            Some(t) => self.upstream(t)?,
            None => bridge(Side::Robot, "--listen"),
        };
        let out = self
            .out
            .to_str()
            .ok_or_else(|| Failure::bad_input("--out: not UTF-8"))?;
        let mut sup = vec!["--remote", "--out", out];
        if a.live {
            sup.push("--live");
        }
        if let Some(addr) = &a.foxglove {
            sup.extend(["--foxglove", addr.as_str()]);
        }
        let cmds = [
            (Side::Robot, robot_bridge),
            (Side::Operator, bridge(Side::Operator, "--connect")),
            (Side::Operator, operator.command("supervisor", &sup)),
            (Side::Robot, robot.command("controller", &[])),
            (Side::Robot, robot.command("plant", &[])),
        ];
        cmds.iter()
            .zip(LOGS)
            .map(|((side, cmd), log)| self.spawn(*side, log, cmd))
            .collect()
    }

    /// iceoryx2's iox2-link-tunnel-zenoh for the robot, listening where
    /// the operator's rrr-bridge connects.
    fn upstream(&self, tunnel: &Path) -> Result<Command, Failure> {
        let conf = self.out.join("zenoh-robot.json5");
        // Mutual TLS as rrr-bridge's robot side has it (not its access
        // control: the upstream tunnel forwards what it is told to).
        let tls = match self.certs {
            Some(c) => format!(
                ", transport: {{ link: {{ tls: {{ root_ca_certificate: {:?}, listen_certificate: {:?}, listen_private_key: {:?}, enable_mtls: true }} }} }}",
                c.own.ca.display().to_string(),
                c.own.robot_certificate.display().to_string(),
                c.own.robot_private_key.display().to_string()
            ),
            None => String::new(),
        };
        let text = format!(
            "{{ mode: \"peer\", listen: {{ endpoints: [\"{}\"] }}, scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }}{tls} }}\n",
            self.endpoint
        );
        std::fs::write(&conf, text)
            .map_err(|e| Failure::runtime(format!("{}: {e}", conf.display())))?;
        let p = self.prefix;
        let mut c = Command::new(tunnel);
        c.arg("-z").arg(&conf).args([
            "--allow",
            &format!("{p}/telemetry/*"),
            "--allow",
            &format!("{p}/supervisor"),
            "--reactive",
            "--listener",
            &format!("{p}/telemetry/event"),
            "--poll",
            "10",
        ]);
        Ok(c)
    }

    /// Each `--intrude` on the operator's host at its time from now (the
    /// plant's start), bounded; its report and log in the output directory.
    fn intruders(&self, a: &SplitArgs) -> Vec<std::thread::JoinHandle<Result<(), String>>> {
        let mut threads = Vec::new();
        let Some(certs) = self.certs.filter(|_| !a.intrude.is_empty()) else {
            return threads;
        };
        let t0 = Instant::now();
        for i in &a.intrude {
            let name = i.kind.name();
            let mut c = Command::new(bin_dir().join("rrr-bridge"));
            c.arg("intrude")
                .arg("--config")
                .arg(self.config)
                .args(["--prefix", self.prefix, "--connect", &self.endpoint])
                .arg("--ca")
                .arg(&certs.own.ca)
                .arg("--report")
                .arg(self.out.join(format!("intruder-{name}.json")));
            let (who, forge) = match i.kind {
                Intruder::Anonymous => (None, "supervisor"),
                Intruder::Foreign => (Some(&certs.foreign), "supervisor"),
                Intruder::OperatorTelemetry => (Some(&certs.own), "telemetry"),
                Intruder::ForgedSupervisor => (Some(&certs.own), "supervisor"),
            };
            if let Some(f) = who {
                c.arg("--certificate")
                    .arg(&f.operator_certificate)
                    .arg("--private-key")
                    .arg(&f.operator_private_key);
            }
            c.args(["--forge", forge]);
            let mut cmd = self.hosts.enter(Side::Operator, &c);
            let (at, log) = (i.at, self.out.join(format!("intruder-{name}.log")));
            threads.push(std::thread::spawn(move || {
                std::thread::sleep(Duration::from_secs_f64(at).saturating_sub(t0.elapsed()));
                let what = format!("intruder {name}");
                let out = run_bounded(&mut cmd, &what, Duration::from_secs(30))?;
                let text = [out.stdout, out.stderr].concat();
                let _ = std::fs::write(&log, &text);
                match out.status.success() {
                    true => Ok(()),
                    false => Err(format!(
                        "{what} failed ({}), see {}",
                        out.status,
                        log.display()
                    )),
                }
            }));
        }
        threads
    }

    /// The link cut and restore, and the operator's stop (SIGUSR1 to the
    /// supervisor `supervisor` only), at their times from now (the plant's
    /// start); cancelled when the returned sender drops.
    fn timers(&self, a: &SplitArgs, supervisor: i32) -> mpsc::Sender<()> {
        #[derive(Clone, Copy)]
        enum Act {
            Down,
            Up,
            Stop,
        }
        let mut acts: Vec<(f64, Act)> = Vec::new();
        if let Some(c) = a.cut_at {
            acts.push((c.at, Act::Down));
            if let Some(d) = c.restore_after {
                acts.push((c.at + d, Act::Up));
            }
        }
        if let Some(s) = a.stop_at {
            acts.push((s, Act::Stop));
        }
        acts.sort_by(|x, y| x.0.total_cmp(&y.0));
        let (tx, rx) = mpsc::channel::<()>();
        let name = self.hosts.name.clone();
        let t0 = Instant::now();
        std::thread::spawn(move || {
            for (at, act) in acts {
                let wait = Duration::from_secs_f64(at).saturating_sub(t0.elapsed());
                if rx.recv_timeout(wait) != Err(mpsc::RecvTimeoutError::Timeout) {
                    return;
                }
                let r = match act {
                    Act::Down => {
                        split_ns(&["link-down", &name]).map(|_| format!("link down at +{at} s"))
                    }
                    Act::Up => split_ns(&["link-up", &name]).map(|_| "link up again".to_string()),
                    Act::Stop => Ok(
                        match rrr_common::rt::send_signal(supervisor, libc::SIGUSR1) {
                            true => format!("operator stop at +{at} s"),
                            false => format!("operator stop at +{at} s: the supervisor is gone"),
                        },
                    ),
                };
                match r {
                    Ok(m) => eprintln!("{PROGRAM}: {m}"),
                    Err(e) => eprintln!("{PROGRAM}: {e}"),
                }
            }
        });
        tx
    }

    /// Wait for the trio (each within `limit` of `t0`), then stop the
    /// bridges (SIGTERM) and wait for them: what failed, one phrase each.
    fn wait(&self, procs: &mut [Proc], t0: Instant, limit: Duration) -> Vec<String> {
        let mut failed = Vec::new();
        let mut check = |p: &mut Proc, within: Duration| {
            let st = p.wait(within);
            let log = self.out.join(format!("{}.log", p.name));
            if p.timed_out() {
                failed.push(format!(
                    "{} did not end within {limit:?}, see {}",
                    p.name,
                    log.display()
                ));
            } else if !st.success() {
                failed.push(format!("{} failed ({st}), see {}", p.name, log.display()));
            }
        };
        let (bridges, trio) = procs.split_at_mut(2);
        // A SIGINT or SIGTERM to us is passed on, and the teardown still runs.
        let signal = crate::launch::await_all(trio, limit.saturating_sub(t0.elapsed()));
        for p in trio.iter_mut().rev() {
            match signal {
                None => check(p, Duration::ZERO),
                Some(_) => drop(p.wait(Duration::ZERO)),
            }
        }
        bridges.iter().for_each(|b| b.signal(libc::SIGTERM));
        for b in bridges.iter_mut() {
            check(b, Duration::from_secs(10));
        }
        if let Some(sig) = signal {
            failed.push(format!("stopped by {sig}"));
        }
        failed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(a: &[&str]) -> Result<Option<SplitArgs>, Failure> {
        parse(&a.iter().map(|s| s.to_string()).collect::<Vec<_>>())
    }

    #[test]
    fn a_bad_flag_is_one_line_naming_it() {
        for (flags, names) in [
            (&["--robot-bridge", "ros"][..], "--robot-bridge"),
            (&["--cut-at", "soon"], "--cut-at"),
            (&["--cut-at", "1:x"], "--cut-at"),
            (&["--stop-at", "-1"], "--stop-at"),
            (&["--bogus"], "--bogus"),
        ] {
            let e = args(flags).unwrap_err();
            assert_eq!(e.exit, rrr_common::cli::Exit::BadInput, "{flags:?}");
            assert!(
                e.msg.contains(names) && !e.msg.contains('\n'),
                "{flags:?}: {}",
                e.msg
            );
        }
    }

    #[test]
    fn the_flags_parse_into_their_types() {
        let a = args(&[
            "--cut-at",
            "1.5:0.5",
            "--stop-at",
            "2",
            "--robot-bridge",
            "upstream",
        ])
        .unwrap()
        .unwrap();
        assert_eq!(
            a.cut_at,
            Some(Cut {
                at: 1.5,
                restore_after: Some(0.5)
            })
        );
        assert_eq!(
            (a.stop_at, a.robot_bridge, a.seed),
            (Some(2.0), RobotBridge::Upstream, 1)
        );
        assert_eq!(
            args(&["--cut-at", "3"])
                .unwrap()
                .unwrap()
                .cut_at
                .unwrap()
                .restore_after,
            None
        );
    }

    #[test]
    fn netem_takes_each_impairment_or_zero() {
        assert_eq!(
            netem_args("delay=5ms,jitter=1ms,loss=1%"),
            ["5ms", "1ms", "1%"]
        );
        assert_eq!(netem_args("loss=2%"), ["0ms", "0ms", "2%"]);
    }

    #[test]
    fn the_hosts_are_read_from_split_ns_up() {
        let text = "robot_ip=10.1.0.1\noperator_ip=10.1.0.2\nrobot_ns=rrr-a-robot\n\
                    operator_ns=rrr-a-operator\nrobot_mnt=/run/rrr-split/a/robot.mnt\n\
                    operator_mnt=/run/rrr-split/a/operator.mnt\n";
        let h = Hosts::parse("a", text).unwrap();
        assert_eq!(
            (h.robot_ip.as_str(), h.operator_ns.as_str()),
            ("10.1.0.1", "rrr-a-operator")
        );
        let cmd = h.enter(
            Side::Robot,
            Command::new("true").arg("x").current_dir("/tmp"),
        );
        let argv: Vec<_> = cmd
            .get_args()
            .map(|s| s.to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            argv,
            [
                "--net=/run/netns/rrr-a-robot",
                "--mount=/run/rrr-split/a/robot.mnt",
                "--wd=/tmp",
                "--",
                "true",
                "x"
            ]
        );
        assert!(Hosts::parse("a", "robot_ip=1\n").is_err());
        assert!(Hosts::parse("a", "nonsense\n").is_err());
    }
}
