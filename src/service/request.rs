//! A job request: a JSON object whose fields are the CLI's flags of that command (`particles`,
//! `layers`, `target_error` or `target-error`, …), checked by the same parser and the same
//! library validation as the command line, so a request is refused with the CLI's message.
//!
//! `{"kind": "train", "particles": 90, "range": ["theta2=-18:18", "l2=69:154"]}` is
//! `psonn train --particles=90 --range=theta2=-18:18 --range=l2=69:154`. Strings and numbers
//! are a flag's value, `true` a switch, arrays repeat the flag, `null` leaves it out. Fields the
//! service owns (the results folder, the backend, files on the server) are refused by name.

use std::path::Path;

use clap::{CommandFactory, Parser};
use serde_json::{Map, Value};

use crate::commands::reproduce::{self, ReproduceArgs};
use crate::commands::session::{Session, Workload};
use crate::commands::sweep::{self, SweepArgs};
use crate::commands::train::{self, TrainArgs, Trained};
use crate::commands::tune::{self, TuneCommand};
use psonn::Error;

/// The commands the service runs, parsed exactly as the CLI parses them.
#[derive(Parser, Debug)]
#[command(name = "psonn", no_binary_name = true, args_override_self = true)]
pub enum JobCommand {
    /// `psonn train`.
    Train(Box<TrainArgs>),
    /// `psonn sweep`.
    Sweep(Box<SweepArgs>),
    /// `psonn reproduce`.
    Reproduce(ReproduceArgs),
    /// `psonn tune scara|press`.
    #[command(subcommand)]
    Tune(TuneCommand),
}

/// The longest string a field takes (inline data aside: the body limit bounds it).
pub const MAX_FIELD_CHARS: usize = 4096;
/// The most items a list field takes.
pub const MAX_LIST_ITEMS: usize = 1000;

/// The job kinds, as `kind` in a request.
pub const KINDS: [&str; 4] = ["train", "sweep", "reproduce", "tune"];

/// Fields of every command that the service sets itself.
const OWNED: [(&str, &str); 7] = [
    ("out", "the service writes each job into its own folder"),
    ("json", "the service always answers in JSON"),
    ("quiet", "the service reports progress as events"),
    (
        "backend",
        "the service runs every job on its own backend (see GET /v1/health)",
    ),
    (
        "adapter",
        "the service runs every job on its own backend (see GET /v1/health)",
    ),
    (
        "gpu_kernel",
        "the service runs every job on its own backend (see GET /v1/health)",
    ),
    (
        "threads",
        "the service sets the threads of its workers (psonn serve --threads)",
    ),
];

/// Fields of one command that the service sets itself.
fn owned_by_kind(kind: &str) -> &'static [(&'static str, &'static str)] {
    match kind {
        "train" => &[
            ("data", "files on the server are not readable through the service; send the CSV text as data_csv"),
            ("data_name", "the service names inline data data.csv"),
            ("test_data", "files on the server are not readable through the service; send one CSV with a split column"),
            ("init_from", "files on the server are not readable through the service"),
            ("resume", "the service resumes its own jobs after a restart"),
            ("stop_after", "the service runs jobs to the end (cancel with DELETE)"),
        ],
        "sweep" => &[
            ("config", "send the grid's fields (particles, hidden, seeds, …) in the request"),
            ("shard", "the service runs whole sweeps"),
        ],
        _ => &[],
    }
}

/// Why a request is refused, with the HTTP status it earns.
#[derive(Debug)]
pub struct Refusal {
    /// 400 for a bad request, 413 for a job over the service's limits.
    pub status: u16,
    /// The message (the CLI's where the CLI would say it).
    pub message: String,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl Refusal {
    fn bad(message: impl Into<String>) -> Self {
        Self {
            status: 400,
            message: message.into(),
        }
    }

    fn too_large(message: impl Into<String>) -> Self {
        Self {
            status: 413,
            message: message.into(),
        }
    }
}

/// A request taken apart: its kind, its fields, and inline CSV data if any.
#[derive(Debug)]
pub struct JobRequest {
    /// train, sweep, reproduce or tune.
    pub kind: String,
    /// The fields, as stored (without the inline data).
    pub fields: Map<String, Value>,
    /// `data_csv`: a train job's data, written into the job's folder as `data.csv`.
    pub data_csv: Option<String>,
}

impl JobRequest {
    /// Parses a request body; refuses what is not an object with a known kind and known
    /// fields.
    pub fn parse(body: &[u8]) -> Result<Self, Refusal> {
        let value: Value = serde_json::from_slice(body)
            .map_err(|e| Refusal::bad(format!("malformed JSON: {e}")))?;
        let Value::Object(mut fields) = value else {
            return Err(Refusal::bad(
                "a job request is a JSON object with a \"kind\"",
            ));
        };
        let kind = match fields.get("kind") {
            Some(Value::String(k)) if KINDS.contains(&k.as_str()) => k.clone(),
            Some(other) => {
                return Err(Refusal::bad(format!(
                    "kind: expected one of {}, got {other}",
                    KINDS.join(", ")
                )))
            }
            None => {
                return Err(Refusal::bad(format!(
                    "a job request needs \"kind\": one of {}",
                    KINDS.join(", ")
                )))
            }
        };
        let data_csv = match fields.remove("data_csv") {
            None | Some(Value::Null) => None,
            Some(Value::String(text)) if kind == "train" => Some(text),
            Some(Value::String(_)) => {
                return Err(Refusal::bad(format!(
                    "data_csv: only train jobs take inline data, not {kind}"
                )))
            }
            Some(_) => return Err(Refusal::bad("data_csv: expected the CSV text as a string")),
        };
        let request = Self {
            kind,
            fields,
            data_csv,
        };
        request.argv(None)?;
        Ok(request)
    }

    /// The request as stored: the fields, and whether it brought data.
    pub fn stored(&self) -> Value {
        let mut fields = self.fields.clone();
        if self.data_csv.is_some() {
            fields.insert(
                "data_csv".into(),
                Value::String("<inline, data.csv>".into()),
            );
        }
        Value::Object(fields)
    }

    /// Rebuilds a request from its stored form (for a worker, after a restart).
    pub fn from_stored(stored: &Value) -> Result<Self, Refusal> {
        let Value::Object(fields) = stored else {
            return Err(Refusal::bad("stored request is not an object"));
        };
        let mut fields = fields.clone();
        let has_data = fields.remove("data_csv").is_some();
        let kind = fields
            .get("kind")
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_string();
        Ok(Self {
            kind,
            fields,
            data_csv: has_data.then(String::new),
        })
    }

    /// The command line this request stands for; `dir` is the job's folder (for its data).
    fn argv(&self, dir: Option<&Path>) -> Result<Vec<String>, Refusal> {
        let mut argv = vec![self.kind.clone()];
        if self.kind == "tune" {
            match self.fields.get("plant").and_then(Value::as_str) {
                Some(p @ ("scara" | "press")) => argv.push(p.to_string()),
                _ => {
                    return Err(Refusal::bad(
                        "plant: a tune job needs \"plant\": \"scara\" or \"press\"",
                    ))
                }
            }
        }
        let (known, repeatable) = known_flags(&argv);
        for (name, value) in &self.fields {
            if name == "kind" || (self.kind == "tune" && name == "plant") {
                continue;
            }
            let flag = name.replace('_', "-");
            if let Some((_, why)) = OWNED
                .iter()
                .chain(owned_by_kind(&self.kind))
                .find(|(n, _)| n.replace('_', "-") == flag)
            {
                return Err(Refusal::bad(format!("{name}: not accepted here: {why}")));
            }
            if !known.contains(&flag) {
                return Err(Refusal::bad(format!(
                    "unknown field '{}' for a {} job (fields: {})",
                    super::excerpt(name, 80),
                    argv.join(" "),
                    known.join(", ")
                )));
            }
            let values: Vec<&Value> = match value {
                Value::Array(items) => items.iter().collect(),
                one => vec![one],
            };
            if values.len() > MAX_LIST_ITEMS {
                return Err(Refusal::too_large(format!(
                    "{name}: {} items, over the limit of {MAX_LIST_ITEMS}",
                    values.len()
                )));
            }
            // Like the CLI, which refuses a flag given twice unless it repeats.
            if values.len() > 1 && !repeatable.contains(&flag) {
                return Err(Refusal::bad(format!(
                    "{name}: takes one value, got a list of {}",
                    values.len()
                )));
            }
            for v in values {
                if let Value::String(text) = v {
                    let chars = text.chars().count();
                    if chars > MAX_FIELD_CHARS {
                        return Err(Refusal::too_large(format!(
                            "{name}: a string of {chars} characters, over the limit of {MAX_FIELD_CHARS}"
                        )));
                    }
                }
                match v {
                    Value::Null | Value::Bool(false) => {}
                    Value::Bool(true) => argv.push(format!("--{flag}")),
                    Value::String(s) => argv.push(format!("--{flag}={s}")),
                    Value::Number(n) => argv.push(format!("--{flag}={n}")),
                    Value::Array(_) | Value::Object(_) => {
                        return Err(Refusal::bad(format!(
                            "{name}: expected a string, number, boolean or an array of them"
                        )))
                    }
                }
            }
        }
        if self.kind == "sweep" {
            if let Some(path) = dataset_names(self.fields.get("dataset"))
                .into_iter()
                .find(|n| !matches!(n.as_str(), "arbitrary" | "circle"))
            {
                return Err(Refusal::bad(format!(
                    "dataset: '{path}': the service sweeps the built-in data sets (arbitrary, circle) only; files on the server are not readable through it"
                )));
            }
        }
        if self.data_csv.is_some() {
            let path = dir.map_or_else(|| "data.csv".into(), |d| d.join("data.csv"));
            argv.push(format!("--data={}", path.display()));
            argv.push("--data-name=data.csv".to_string());
        }
        argv.push(format!(
            "--out={}",
            dir.map_or_else(|| ".".into(), |d| d.display().to_string())
        ));
        Ok(argv)
    }

    /// Parses the command for a job in `dir` (where `data.csv` already is); `extra` flags the
    /// service adds (checkpoints, resume).
    pub fn command(&self, dir: &Path, extra: &[String]) -> Result<JobCommand, Refusal> {
        let mut argv = self.argv(Some(dir))?;
        argv.extend(extra.iter().cloned());
        JobCommand::try_parse_from(&argv).map_err(|e| {
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("invalid request").trim();
            Refusal::bad(first.strip_prefix("error: ").unwrap_or(first).to_string())
        })
    }

    /// A train job of the swarm (the default method): the kind that checkpoints and resumes.
    /// The gradient methods train one network on the host in seconds and start over instead.
    pub fn is_swarm_training(&self) -> bool {
        self.kind == "train"
            && self
                .fields
                .get("method")
                .is_none_or(|m| m.as_str() == Some("pso"))
    }

    /// Whether the user chose the checkpoint interval.
    pub fn has_field(&self, name: &str) -> bool {
        self.fields
            .keys()
            .any(|k| k.replace('_', "-") == name.replace('_', "-"))
    }
}

/// The data sets a sweep request names (a string with commas, or an array of them).
fn dataset_names(value: Option<&Value>) -> Vec<String> {
    let items: Vec<&Value> = match value {
        Some(Value::Array(items)) => items.iter().collect(),
        Some(one) => vec![one],
        None => Vec::new(),
    };
    items
        .iter()
        .filter_map(|v| v.as_str())
        .flat_map(|s| s.split(','))
        .map(|s| s.trim().to_string())
        .collect()
}

/// The long flags of the command `argv` names.
/// The long flags of the command `argv` names, and those of them that may repeat.
fn known_flags(argv: &[String]) -> (Vec<String>, Vec<String>) {
    let mut cmd = JobCommand::command();
    for name in argv {
        match cmd.find_subcommand(name) {
            Some(sub) => cmd = sub.clone(),
            None => break,
        }
    }
    let long = |a: &clap::Arg| a.get_long().map(str::to_string);
    let known = cmd.get_arguments().filter_map(long).collect();
    let repeatable = cmd
        .get_arguments()
        .filter(|a| matches!(a.get_action(), clap::ArgAction::Append))
        .filter_map(long)
        .collect();
    (known, repeatable)
}

impl JobCommand {
    /// The same checks the CLI makes before running (data loaded, every value validated) and
    /// the job's size.
    pub fn check(&self) -> Result<Workload, Error> {
        match self {
            JobCommand::Train(a) => train::check(a).map(|(_, w)| w),
            JobCommand::Sweep(a) => sweep::check(a),
            JobCommand::Reproduce(a) => reproduce::check(a),
            JobCommand::Tune(TuneCommand::Scara(a)) => tune::check_scara(a),
            JobCommand::Tune(TuneCommand::Press(a)) => tune::check_press(a),
        }
    }

    /// Runs the job in `session`; its summary (what `--json` prints), or None when it stopped
    /// early on a stop request.
    pub fn execute(&self, session: &Session) -> Result<Option<String>, Error> {
        // The summary as the CLI writes it (`summary.json`, `--json`): the same text, every
        // number as written, not re-parsed.
        use psonn::report::output::json;
        match self {
            JobCommand::Train(a) => match train::execute(a, session)? {
                Trained::Finished(r) => json(&r.summary).map(Some),
                Trained::Stopped(_) => Ok(None),
            },
            JobCommand::Sweep(a) => json(&sweep::execute(a, session)?).map(Some),
            JobCommand::Reproduce(a) => json(&reproduce::execute(a, session)?).map(Some),
            JobCommand::Tune(TuneCommand::Scara(a)) => {
                json(&tune::execute_scara(a, session)?.summary).map(Some)
            }
            JobCommand::Tune(TuneCommand::Press(a)) => {
                json(&tune::execute_press(a, session)?).map(Some)
            }
        }
    }
}
