//! Small helpers shared by the command-line shells of every binary: exit
//! codes, and the one way to override a config (`--set`, applied to the
//! config text so that comments survive, then checked by
//! [`Config::from_toml_str`]).

use std::error::Error as _;
use std::fmt::Display;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use toml_edit::{DocumentMut, ImDocument, Item, Value};

use crate::config::ConfigError;
use crate::Config;

/// Where `--foxglove` with no address serves the live view: Foxglove's
/// own default for a WebSocket connection.
pub const FOXGLOVE_ADDR: &str = "127.0.0.1:8765";

/// How a binary ends. Every rrr binary and script uses these three codes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exit {
    Success,
    /// Something failed at run time: a peer, a file system, a signal.
    Runtime,
    /// Bad input: config, command line or message.
    BadInput,
}

impl Exit {
    pub const fn code(self) -> u8 {
        match self {
            Exit::Success => 0,
            Exit::Runtime => 1,
            Exit::BadInput => 2,
        }
    }

    /// Print `program: error: msg` once and give the exit code to return from `main`.
    pub fn fail(self, program: &str, msg: impl Display) -> ExitCode {
        eprintln!("{program}: error: {msg}");
        self.into()
    }

    /// As [`Exit::fail`], and end the process now (for helpers deep in a parser).
    pub fn exit(self, program: &str, msg: impl Display) -> ! {
        eprintln!("{program}: error: {msg}");
        std::process::exit(self.code().into())
    }
}

impl From<Exit> for ExitCode {
    fn from(e: Exit) -> Self {
        ExitCode::from(e.code())
    }
}

/// Why a command failed: its exit code and the one line that says why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Failure {
    pub exit: Exit,
    pub msg: String,
}

impl Failure {
    pub fn bad_input(msg: impl Display) -> Self {
        Failure {
            exit: Exit::BadInput,
            msg: msg.to_string(),
        }
    }

    pub fn runtime(msg: impl Display) -> Self {
        Failure {
            exit: Exit::Runtime,
            msg: msg.to_string(),
        }
    }
}

/// What a command of a binary returns; [`conclude`] turns it into the exit code.
pub type CmdResult = Result<(), Failure>;

/// Classify an error for `?`: the input's fault (2) or the run's (1).
pub trait OrFail<T> {
    fn or_bad_input(self) -> Result<T, Failure>;
    fn or_runtime(self) -> Result<T, Failure>;
}

impl<T, E: Display> OrFail<T> for Result<T, E> {
    fn or_bad_input(self) -> Result<T, Failure> {
        self.map_err(Failure::bad_input)
    }

    fn or_runtime(self) -> Result<T, Failure> {
        self.map_err(Failure::runtime)
    }
}

/// The last line of every `main`: 0, or one error line for `program` and 1 or 2.
pub fn conclude(program: &str, r: CmdResult) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => f.exit.fail(program, f.msg),
    }
}

/// Every binary's command line: one subcommand of `C`, `--help` and `--version`.
#[derive(clap::Parser)]
#[command(version)]
struct Cli<C: clap::Subcommand> {
    #[command(subcommand)]
    cmd: C,
}

/// Parse the command line of binary `name` into its subcommand; a bad one
/// is one line (see [`one_line`]) and exit code 2.
pub fn parse_command<C: clap::Subcommand>(name: &'static str, about: &'static str) -> C {
    use clap::{CommandFactory, FromArgMatches};
    let mut cmd = Cli::<C>::command().name(name).bin_name(name).about(about);
    let parsed = cmd
        .try_get_matches_from_mut(std::env::args_os())
        .and_then(|m| Cli::<C>::from_arg_matches(&m));
    match parsed {
        Ok(cli) => cli.cmd,
        Err(e) => bad_command_line(name, e.format(&mut cmd)),
    }
}

/// Parse this process's arguments into `P` (binaries without subcommands).
pub fn parse<P: clap::Parser>(program: &str) -> P {
    P::try_parse().unwrap_or_else(|e| bad_command_line(program, e))
}

/// `--help` and `--version` print and exit 0; anything else is one line, exit 2.
fn bad_command_line(program: &str, e: clap::Error) -> ! {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp
        | ErrorKind::DisplayVersion
        | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => e.exit(),
        _ => Exit::BadInput.exit(program, one_line(&e)),
    }
}

/// A clap error as `FLAG VALUE: RULE`, `FLAG: needs a value`,
/// `FLAG: required` or `unknown argument 'X' (see --help)`.
pub fn one_line(e: &clap::Error) -> String {
    use clap::error::{ContextKind, ContextValue, ErrorKind};
    let ctx = |k| match e.get(k) {
        Some(ContextValue::String(s)) => vec![s.clone()],
        Some(ContextValue::Strings(v)) => v.clone(),
        _ => Vec::new(),
    };
    // "--rounds <R>" is the flag "--rounds".
    let flags: Vec<String> = ctx(ContextKind::InvalidArg)
        .iter()
        .map(|a| a.split([' ', '=']).next().unwrap_or_default().to_string())
        .collect();
    let flag = flags.first().cloned().unwrap_or_default();
    let value = ctx(ContextKind::InvalidValue).concat();
    match e.kind() {
        ErrorKind::ValueValidation => {
            let rule = e.source().map_or("invalid".into(), |s| s.to_string());
            format!("{flag} {value}: {rule}")
        }
        ErrorKind::InvalidValue if value.is_empty() => format!("{flag}: needs a value"),
        ErrorKind::InvalidValue => {
            format!(
                "{flag} {value}: must be {}",
                or_list(&ctx(ContextKind::ValidValue))
            )
        }
        ErrorKind::UnknownArgument => format!("unknown argument '{flag}' (see --help)"),
        ErrorKind::MissingRequiredArgument => format!("{}: required", flags.join(", ")),
        _ => {
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or_default();
            first.trim_start_matches("error: ").to_string()
        }
    }
}

/// "a", "a or b", "a, b or c".
fn or_list(v: &[String]) -> String {
    match v {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

/// How every process of the trio starts: its config (with `--set`), one
/// loud line per fault it injects, the SIGINT/SIGTERM handler, and its
/// iceoryx2 node `<prefix>/<role>`.
pub fn start_process(
    program: &str,
    overrides: &Overrides,
    role: &str,
) -> Result<(Config, iceoryx2::node::Node<crate::transport::Svc>), Failure> {
    let cfg = overrides.load().or_bad_input()?;
    let faults = match role {
        "plant" => cfg.faults.active_plant(),
        "controller" => cfg.faults.active_controller(),
        _ => Vec::new(),
    };
    for fault in faults {
        eprintln!("{program}: FAULT INJECTION ON: {fault}");
    }
    crate::rt::install_termination_handler();
    let names = crate::transport::Names::new(&cfg.services.prefix);
    let node = crate::transport::node(&names, role).or_runtime()?;
    Ok((cfg, node))
}

/// Parse "a,b,c" into three finite numbers (a clap `value_parser`).
pub fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "expected 3 comma-separated numbers, got {}",
            parts.len()
        ));
    }
    let mut v = [0.0; 3];
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .parse::<f64>()
            .map_err(|_| format!("'{p}' is not a number"))?;
        if !v[i].is_finite() {
            return Err(format!("'{p}' is not a finite number"));
        }
    }
    Ok(v)
}

/// The config file and the `--set` edits every command that reads a config takes.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ConfigArgs {
    /// The experiment config.
    #[arg(long, default_value = "config/default.toml")]
    pub config: PathBuf,
    /// Override one config value (repeatable): a key the file has, and a TOML
    /// value, e.g. timing.ts=0.001, timing.mode="lockstep", rt.plant.core=1,
    /// controller.dsmc.lambda_p=[5,5,5], robot.link.0.mass=8.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<String>,
}

impl ConfigArgs {
    /// The config text with every edit applied, and the checked config.
    pub fn load(&self) -> Result<(String, Config), String> {
        self.load_with(self.edits()?, Check::Rules)
    }

    /// As [`ConfigArgs::load`], but the config need only parse: for a
    /// command that sets values the rules depend on and checks its result
    /// (calibrate replaces the σ of condition (vi)).
    pub fn load_unchecked(&self) -> Result<(String, Config), String> {
        self.load_with(self.edits()?, Check::Types)
    }

    fn edits(&self) -> Result<Vec<Edit>, String> {
        self.set.iter().map(|s| Edit::parse(s)).collect()
    }

    fn load_with(&self, edits: Vec<Edit>, check: Check) -> Result<(String, Config), String> {
        let path = &self.config;
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read config {}: {e}", path.display()))?;
        edit_and_check(&text, &edits, check).map_err(|e| match e {
            EditError::Edit(msg) => msg,
            EditError::Config(e) if edits.is_empty() => format!("{e} [in {}]", path.display()),
            EditError::Config(e) => {
                let with: Vec<&str> = edits.iter().map(|e| e.origin.as_str()).collect();
                format!("{e} [in {} with {}]", path.display(), with.join(", "))
            }
        })
    }
}

/// Flags every process of the trio takes on top of its config file.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct Overrides {
    #[command(flatten)]
    pub file: ConfigArgs,
    /// Override timing.mode: realtime or lockstep (= --set timing.mode="…").
    #[arg(long)]
    pub mode: Option<String>,
    /// Override controller.law: a registered law, e.g. dsmc or pd (= --set controller.law="…").
    #[arg(long)]
    pub controller: Option<String>,
    /// Override services.prefix, each test uses its own (= --set services.prefix="…").
    #[arg(long)]
    pub prefix: Option<String>,
}

impl Overrides {
    /// The config with the convenience flags, then every `--set`, applied and checked.
    pub fn load(&self) -> Result<Config, String> {
        self.load_text().map(|(_, cfg)| cfg)
    }

    /// As [`Overrides::load`], with the edited text (comments kept).
    pub fn load_text(&self) -> Result<(String, Config), String> {
        let mut edits = Vec::new();
        for (flag, key, v) in [
            ("--mode", "timing.mode", &self.mode),
            ("--controller", "controller.law", &self.controller),
            ("--prefix", "services.prefix", &self.prefix),
        ] {
            if let Some(v) = v {
                edits.push(Edit {
                    path: key.split('.').map(String::from).collect(),
                    value: Value::from(v.as_str()),
                    origin: format!("{flag} {v}"),
                });
            }
        }
        for s in &self.file.set {
            edits.push(Edit::parse(s)?);
        }
        self.file.load_with(edits, Check::Rules)
    }
}

/// `text` with each `SECTION.KEY=VALUE` of `sets` applied in order (comments
/// and layout kept), checked as a whole by [`Config::from_toml_str`]. The
/// error is one line naming the key, or the field and the rule it breaks.
pub fn edit_config_text(text: &str, sets: &[String]) -> Result<String, String> {
    let edits = sets
        .iter()
        .map(|s| Edit::parse(s))
        .collect::<Result<Vec<_>, _>>()?;
    edit_and_check(text, &edits, Check::Rules)
        .map(|(t, _)| t)
        .map_err(|e| e.to_string())
}

/// The values of `keys` in `text`, in TOML syntax, one per key.
pub fn config_values(text: &str, keys: &[String]) -> Result<Vec<String>, String> {
    let doc = ImDocument::parse(text).map_err(|e| first_line(&e.to_string()))?;
    keys.iter()
        .map(|k| {
            let path: Vec<String> = k.split('.').map(|s| s.trim().to_string()).collect();
            let item = lookup(doc.as_item(), &path).map_err(|e| format!("--get {k}: {e}"))?;
            Ok(item
                .as_value()
                .map(|v| v.clone().decorated("", "").to_string())
                .unwrap_or_else(|| item.to_string().trim().to_string()))
        })
        .collect()
}

/// `config`: the config with every `--set` applied and checked, written to
/// `--out` (comments kept), or some of its values printed.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ConfigCmd {
    #[command(flatten)]
    pub overrides: Overrides,
    /// Write the edited config to this file instead of stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the value of this key (TOML syntax) instead, one line per --get,
    /// in order (repeatable). With --out, the file is written too.
    #[arg(long, value_name = "SECTION.KEY")]
    pub get: Vec<String>,
}

/// Run [`ConfigCmd`].
pub fn config_command(c: &ConfigCmd) -> CmdResult {
    let (text, _) = c.overrides.load_text().or_bad_input()?;
    let values = config_values(&text, &c.get).or_bad_input()?;
    if let Some(out) = &c.out {
        write_file(out, &text).or_runtime()?;
    } else if c.get.is_empty() {
        print!("{text}");
    }
    values.iter().for_each(|v| println!("{v}"));
    Ok(())
}

/// Write `text` to `path`, or the error line naming it.
pub fn write_file(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// One override: the key's path, the new value, and how the user wrote it.
struct Edit {
    path: Vec<String>,
    value: Value,
    origin: String,
}

impl Edit {
    fn parse(s: &str) -> Result<Self, String> {
        let origin = format!("--set {s}");
        let (key, value) = s
            .split_once('=')
            .ok_or_else(|| format!("{origin}: must be SECTION.KEY=VALUE"))?;
        let (key, value) = (key.trim(), value.trim());
        let path: Vec<String> = key.split('.').map(|p| p.trim().to_string()).collect();
        if path.iter().any(String::is_empty) {
            return Err(format!("{origin}: '{key}' is not a SECTION.KEY path"));
        }
        let value = value.parse::<Value>().map_err(|_| {
            format!("{origin}: '{value}' is not a TOML value (a string needs quotes: {key}=\"{value}\")")
        })?;
        Ok(Self {
            path,
            value,
            origin,
        })
    }
}

enum EditError {
    /// An edit that cannot apply, or whose value the config rejects: names the edit.
    Edit(String),
    /// The edited config breaks a rule: names the field.
    Config(ConfigError),
}

impl Display for EditError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EditError::Edit(m) => write!(f, "{m}"),
            EditError::Config(e) => write!(f, "{e}"),
        }
    }
}

fn first_line(s: &str) -> String {
    s.lines().next().unwrap_or_default().trim().to_string()
}

/// How much of the config check an edited text must pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Check {
    /// Every rule of [`Config::validate`].
    Rules,
    /// Only the types: for a command that computes values the rules depend on.
    Types,
}

fn edit_and_check(text: &str, edits: &[Edit], check: Check) -> Result<(String, Config), EditError> {
    let out = if edits.is_empty() {
        text.to_string()
    } else {
        // A file toml_edit cannot read is no config either: say it as the config check does.
        let mut doc = text.parse::<DocumentMut>().map_err(|e| {
            EditError::Config(
                Config::from_toml_str(text)
                    .err()
                    .unwrap_or_else(|| ConfigError::new("", first_line(&e.to_string()))),
            )
        })?;
        for e in edits {
            set(doc.as_item_mut(), e).map_err(|m| EditError::Edit(format!("{}: {m}", e.origin)))?;
        }
        doc.to_string()
    };
    let parsed = match check {
        Check::Rules => Config::from_toml_str(&out),
        Check::Types => toml::from_str::<Config>(&out).map_err(|_| {
            // The same parse fails again, worded as the config check words it.
            Config::from_toml_str(&out)
                .err()
                .unwrap_or_else(|| ConfigError::new("", "invalid config"))
        }),
    };
    match parsed {
        Ok(cfg) => Ok((out, cfg)),
        Err(err) => Err(blame(&out, edits).unwrap_or(EditError::Config(err))),
    }
}

/// The edit whose value the parser rejected, if it was one of ours.
fn blame(text: &str, edits: &[Edit]) -> Option<EditError> {
    let err = toml::from_str::<Config>(text).err()?;
    let at = err.span()?;
    let doc = ImDocument::parse(text).ok()?;
    let e = edits.iter().rev().find(|e| {
        lookup(doc.as_item(), &e.path)
            .ok()
            .and_then(Item::span)
            .is_some_and(|s| s.start <= at.start && at.start < s.end.max(s.start + 1))
    })?;
    Some(EditError::Edit(format!(
        "{}: {}",
        e.origin,
        reword(err.message())
    )))
}

/// serde's "unknown variant `x`, expected `a` or `b`" as "must be a or b".
fn reword(msg: &str) -> String {
    let msg = msg.trim();
    match msg.split_once(", expected ") {
        Some((head, choices)) if head.starts_with("unknown variant") => {
            format!("must be {}", choices.replace('`', ""))
        }
        _ => msg.to_string(),
    }
}

/// The item at `path`, or what is wrong with the path.
fn lookup<'a>(root: &'a Item, path: &[String]) -> Result<&'a Item, String> {
    let mut item = root;
    for (i, seg) in path.iter().enumerate() {
        let here = path[..i].join(".");
        // A list of tables or an array is indexed 0 … len − 1.
        let list = match item {
            Item::ArrayOfTables(a) => Some((a.len(), "tables")),
            Item::Value(Value::Array(a)) => Some((a.len(), "values")),
            _ => None,
        };
        let next = match list {
            Some((len, kind)) => match seg.parse::<usize>() {
                Ok(n) if n < len => item.get(n),
                _ => {
                    let last = len.saturating_sub(1);
                    return Err(if kind == "tables" {
                        format!("{here} is a list of {len} tables: use {here}.0 … {here}.{last}")
                    } else {
                        format!("{here} is an array of {len}: index it with 0 … {last}")
                    });
                }
            },
            None if item.is_table_like() => item.get(seg.as_str()),
            None => return Err(format!("{here} is a value, not a table")),
        };
        item = match next {
            Some(n) if !n.is_none() => n,
            _ => {
                let keys = item
                    .as_table_like()
                    .map(|t| t.iter().map(|(k, _)| k).collect::<Vec<_>>().join(", "))
                    .unwrap_or_default();
                let key = path[..=i].join(".");
                return Err(if here.is_empty() {
                    format!("the config has no [{key}] (it has {keys})")
                } else {
                    format!("the config has no {key} ([{here}] has {keys})")
                });
            }
        };
    }
    Ok(item)
}

/// Replace the value at `e.path`, keeping the old value's surrounding
/// whitespace and comment.
fn set(root: &mut Item, e: &Edit) -> Result<(), String> {
    let key = e.path.join(".");
    match lookup(root, &e.path)? {
        Item::Value(_) => {}
        _ => return Err(format!("{key} is a table: set one of its keys")),
    }
    let mut item = root;
    for seg in &e.path {
        // Every segment exists (looked up above), so indexing inserts nothing.
        item = match seg.parse::<usize>() {
            Ok(n) if item.is_array_of_tables() || item.is_array() => item.get_mut(n),
            _ => item.get_mut(seg.as_str()),
        }
        .ok_or_else(|| format!("{key}: not found"))?;
    }
    let mut value = e.value.clone();
    if let Item::Value(old) = item {
        *value.decor_mut() = old.decor().clone();
    }
    *item = Item::Value(value);
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn or_list_joins_the_last_with_or() {
        let v = |s: &[&str]| s.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        assert_eq!(super::or_list(&v(&["a"])), "a");
        assert_eq!(super::or_list(&v(&["a", "b", "c"])), "a, b or c");
    }

    use super::*;

    fn default_text() -> String {
        crate::config::PAPER_TOML.to_string()
    }

    /// `--set set` fails with one line that contains `want`.
    fn assert_rejected(text: &str, set: &str, want: &str) {
        let e = edit_config_text(text, &sets(&[set])).unwrap_err();
        assert!(e.contains(want), "{set}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }

    /// `config/default.toml` copied into a directory of its own (`tag` keeps tests apart).
    fn default_file(tag: &str) -> (PathBuf, PathBuf) {
        let dir = std::env::temp_dir().join(format!("rrr-cli-unit-{tag}{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("c.toml");
        std::fs::write(&path, default_text()).unwrap();
        (dir, path)
    }

    fn sets(s: &[&str]) -> Vec<String> {
        s.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn an_edit_changes_only_its_value_and_keeps_every_comment() {
        let text = default_text();
        let out = edit_config_text(
            &text,
            &sets(&[
                "timing.mode=\"lockstep\"",
                "rt.plant.core=1",
                "controller.dsmc.lambda_p=[7,7,7]",
            ]),
        )
        .unwrap();
        let cfg = Config::from_toml_str(&out).unwrap();
        assert_eq!(cfg.timing.mode, crate::config::ClockMode::Lockstep);
        assert_eq!(cfg.rt.plant.core, 1);
        assert_eq!(cfg.controller.dsmc.lambda_p, [7.0; 3]);
        assert!(out.contains(
            "mode = \"lockstep\"                 # \"realtime\" (1 kHz wall clock) or \"lockstep\""
        ));
        assert!(out.contains("lambda_p = [7,7,7]        # section IV\n"));
        // Every other line is untouched.
        let changed: Vec<(&str, &str)> = text
            .lines()
            .zip(out.lines())
            .filter(|(a, b)| a != b)
            .collect();
        assert_eq!(changed.len(), 3, "{changed:?}");
        assert_eq!(text.lines().count(), out.lines().count());
    }

    #[test]
    fn no_edit_is_the_identity() {
        let text = default_text();
        assert_eq!(edit_config_text(&text, &[]).unwrap(), text);
    }

    #[test]
    fn later_edits_win_and_tables_of_arrays_and_arrays_are_indexed() {
        let out = edit_config_text(
            &default_text(),
            &sets(&[
                "timing.ts=0.002",
                "timing.ts=0.001",
                "robot.link.1.mass=6.5",
                "controller.dsmc.rho.2=0.5",
            ]),
        )
        .unwrap();
        let cfg = Config::from_toml_str(&out).unwrap();
        assert_eq!(cfg.timing.ts, 0.001);
        assert_eq!(cfg.robot.link[1].mass, 6.5);
        assert_eq!(cfg.robot.link[0].mass, 8.0);
        assert_eq!(cfg.controller.dsmc.rho, [0.0, 0.0, 0.5]);
    }

    #[test]
    fn a_key_the_file_lacks_is_named() {
        let text = default_text();
        for (set, want) in [
            (
                "timing.tss=0.001",
                "--set timing.tss=0.001: the config has no timing.tss ([timing] has ts, mode,",
            ),
            (
                "timin.ts=0.001",
                "--set timin.ts=0.001: the config has no [timin] (it has timing,",
            ),
            (
                "rt.plant.cores=1",
                "the config has no rt.plant.cores ([rt.plant] has core, fifo_priority, mlockall)",
            ),
            ("timing.ts.x=1", "timing.ts is a value, not a table"),
            (
                "timing=1",
                "--set timing=1: timing is a table: set one of its keys",
            ),
            (
                "robot.link.3.mass=1",
                "robot.link is a list of 3 tables: use robot.link.0 … robot.link.2",
            ),
            ("robot.link.mass=1", "robot.link is a list of 3 tables"),
            ("timing.ts", "--set timing.ts: must be SECTION.KEY=VALUE"),
            ("timing..ts=1", "'timing..ts' is not a SECTION.KEY path"),
        ] {
            assert_rejected(&text, set, want);
        }
    }

    #[test]
    fn a_value_of_the_wrong_type_or_syntax_is_named() {
        let text = default_text();
        for (set, want) in [
            ("timing.ts=\"fast\"", "--set timing.ts=\"fast\": invalid type: string \"fast\""),
            ("timing.ts=abc", "--set timing.ts=abc: 'abc' is not a TOML value (a string needs quotes: timing.ts=\"abc\")"),
            ("timing.mode=lockstep", "'lockstep' is not a TOML value"),
            ("timing.mode=\"fast\"", "--set timing.mode=\"fast\": must be realtime or lockstep"),
            ("controller.dsmc.lambda_p=[5,5]", "--set controller.dsmc.lambda_p=[5,5]: invalid length 2"),
            ("controller.dsmc.lambda_p=[5,\"a\",5]", "--set controller.dsmc.lambda_p=[5,\"a\",5]: invalid type"),
            ("plant.substeps=2.5", "--set plant.substeps=2.5: invalid type: floating point"),
        ] {
            assert_rejected(&text, set, want);
        }
    }

    #[test]
    fn the_edited_config_is_checked_again_by_every_rule() {
        let e = edit_config_text(&default_text(), &sets(&["timing.command_deadline=0.002"]))
            .unwrap_err();
        assert!(
            e.starts_with("timing.command_deadline must be > 0 and < Ts"),
            "{e}"
        );
        let e = edit_config_text(
            &default_text(),
            &sets(&["controller.dsmc.lambda_p=[5,-5,5]"]),
        )
        .unwrap_err();
        assert!(e.contains("beta must be > 0 (eq. 23)"), "{e}");
    }

    #[test]
    fn the_convenience_flags_are_edits_of_the_same_file() {
        let (dir, path) = default_file("");
        let o = |mode: Option<&str>, set: &[&str]| Overrides {
            file: ConfigArgs {
                config: path.clone(),
                set: sets(set),
            },
            mode: mode.map(String::from),
            controller: Some("pd".into()),
            prefix: Some("rrr-x\"y".into()),
        };
        let e = o(Some("fast"), &[]).load().unwrap_err();
        assert_eq!(e, "--mode fast: must be realtime or lockstep");
        // The quote is a TOML string's, not the file's; the prefix rule then names the field.
        let e = o(Some("lockstep"), &[]).load().unwrap_err();
        assert!(e.starts_with("services.prefix must be"), "{e}");
        assert!(
            e.ends_with(&format!(
                "[in {} with --mode lockstep, --controller pd, --prefix rrr-x\"y]",
                path.display()
            )),
            "{e}"
        );
        let cfg = o(
            Some("lockstep"),
            &["services.prefix=\"rrr-unit\"", "timing.mode=\"realtime\""],
        )
        .load()
        .unwrap();
        assert_eq!(cfg.timing.mode, crate::config::ClockMode::Realtime);
        assert_eq!(cfg.controller.law, "pd");
        assert_eq!(cfg.services.prefix, "rrr-unit");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn unchecked_loading_checks_types_but_no_rule() {
        let (dir, path) = default_file("u");
        let args = |set: &str| ConfigArgs {
            config: path.clone(),
            set: sets(&[set]),
        };
        // λp = 50 with the old σ breaks condition (vi): only the checked load says so.
        let big = args("controller.dsmc.lambda_p=[50,50,50]");
        assert!(big.load().unwrap_err().contains("condition vi"));
        let (text, cfg) = big.load_unchecked().unwrap();
        assert_eq!(cfg.controller.dsmc.lambda_p, [50.0; 3]);
        assert!(text.contains("lambda_p = [50,50,50]        # section IV"));
        let e = args("controller.dsmc.lambda_p=[50,50]")
            .load_unchecked()
            .unwrap_err();
        assert!(
            e.starts_with("--set controller.dsmc.lambda_p=[50,50]: invalid length 2"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn values_are_read_back_in_toml_syntax() {
        let out =
            edit_config_text(&default_text(), &sets(&["reference.dwell_after=16.5"])).unwrap();
        let v = config_values(
            &out,
            &sets(&[
                "rt.plant.fifo_priority",
                "reference.dwell_after",
                "timing.mode",
                "controller.dsmc.lambda_d",
            ]),
        )
        .unwrap();
        assert_eq!(v, ["80", "16.5", "\"realtime\"", "[1.0, 1.0, 1.0]"]);
        let e = config_values(&out, &sets(&["reference.nope"])).unwrap_err();
        assert!(
            e.starts_with("--get reference.nope: the config has no reference.nope"),
            "{e}"
        );
    }
}
