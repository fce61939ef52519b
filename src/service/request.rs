//! A job request: a JSON object whose fields are the CLI's flags of that command (`particles`,
//! `layers`, `target_error` or `target-error`, …), checked by the same parser and the same
//! library validation as the command line, so a request is refused with the CLI's message.
//!
//! `{"kind": "train", "particles": 90, "range": ["theta2=-18:18", "l2=69:154"]}` is
//! `psonn train --particles=90 --range=theta2=-18:18 --range=l2=69:154`. Strings and numbers
//! are a flag's value, `true` a switch, arrays repeat the flag, `null` leaves it out. Fields the
//! service owns (the results folder, the backend) are refused by name, and every flag whose
//! value is a path by its type: files come inline ([`INLINE_FILES`]), stored in the job's folder.

use std::path::Path;

use clap::{CommandFactory, Parser, ValueHint};
use serde_json::{Map, Value};

use crate::commands::identify::{self, IdentifyArgs};
use crate::commands::predict::{self, PredictArgs};
use crate::commands::reproduce::{self, ReproduceArgs};
use crate::commands::session::{Session, Workload};
use crate::commands::sweep::{self, SweepArgs};
use crate::commands::train::{self, TrainArgs};
use crate::commands::tune::{self, TuneCommand};
use psonn::jobs::train::Method;
use psonn::optim::Outcome;
use psonn::Error;

/// The commands the service runs, parsed exactly as the CLI parses them.
#[derive(Parser, Debug)]
#[command(name = "psonn", no_binary_name = true, args_override_self = true)]
pub enum JobCommand {
    /// `psonn train`.
    Train(Box<TrainArgs>),
    /// `psonn sweep`.
    Sweep(Box<SweepArgs>),
    /// `psonn identify`.
    Identify(Box<IdentifyArgs>),
    /// `psonn predict`.
    Predict(PredictArgs),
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
pub const KINDS: [&str; 6] = ["train", "sweep", "identify", "predict", "reproduce", "tune"];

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
            ("data_name", "the service names inline data data.csv"),
            ("resume", "the service resumes its own jobs after a restart"),
            (
                "stop_after",
                "the service runs jobs to the end (cancel with DELETE)",
            ),
        ],
        "identify" => &[
            ("data_name", "the service names inline data data.csv"),
            ("shard", "the service runs whole identifications"),
        ],
        "sweep" => &[
            (
                "config",
                "send the grid's fields (particles, hidden, seeds, …) in the request",
            ),
            ("shard", "the service runs whole sweeps"),
        ],
        _ => &[],
    }
}

/// A file a client sends as text in place of a path flag: the request's field that carries
/// it, the flag it stands for, and its name in the job's folder. Nothing the service reads is
/// named by the client: every path flag is refused (see [`JobRequest::parse`]), these
/// are the ones a client can fill with content of its own.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InlineFile {
    /// The request's field (`data_csv`).
    pub field: &'static str,
    /// The flag it fills (`data`).
    pub flag: &'static str,
    /// Its name in the job's folder (`data.csv`); a list's k-th file is `stem-k.ext`.
    pub file: &'static str,
    /// Whether the flag repeats, so the field may carry a list of files.
    pub many: bool,
}

/// Every path flag that takes inline content, by its field.
pub const INLINE_FILES: [InlineFile; 5] = [
    InlineFile {
        field: "data_csv",
        flag: "data",
        file: "data.csv",
        many: false,
    },
    InlineFile {
        field: "test_data_csv",
        flag: "test-data",
        file: "test-data.csv",
        many: false,
    },
    InlineFile {
        field: "init_from_json",
        flag: "init-from",
        file: "init-from.json",
        many: false,
    },
    InlineFile {
        field: "profile_csv",
        flag: "profile",
        file: "profile.csv",
        many: false,
    },
    InlineFile {
        field: "model_json",
        flag: "model",
        file: "input-model.json",
        many: true,
    },
];

/// One file a request brings inline: which kind, its place in a list, and its text (None once
/// stored in the job's folder).
#[derive(Debug)]
pub struct Inline {
    /// The field and flag it fills.
    pub file: InlineFile,
    /// Its place (from 1) in a field that carries a list.
    pub index: Option<usize>,
    /// Its text, until stored.
    pub text: Option<String>,
}

impl Inline {
    /// Its name in the job's folder.
    pub fn name(&self) -> String {
        match (self.index, self.file.file.rsplit_once('.')) {
            (Some(k), Some((stem, ext))) => format!("{stem}-{k}.{ext}"),
            _ => self.file.file.to_string(),
        }
    }

    fn marker(&self) -> Value {
        Value::String(format!("<inline, {}>", self.name()))
    }
}

/// The values of a path flag that name something built in, not a file (`--profile ram`,
/// `--dataset circle`): the only values the service passes to a path flag.
fn built_in_values(flag: &str) -> &'static [&'static str] {
    match flag {
        "profile" => &crate::commands::press::BUILT_IN_PROFILES,
        "dataset" => &psonn::plants::hydraulic::datasets::Builtin::NAMES,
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

/// A request taken apart: its kind, its fields, and the files it sends inline.
#[derive(Debug)]
pub struct JobRequest {
    /// train, sweep, reproduce or tune.
    pub kind: String,
    /// The fields, as stored (without the inline files).
    pub fields: Map<String, Value>,
    /// The inline files it brings.
    pub inline: Vec<Inline>,
}

impl JobRequest {
    /// Parses a request body; refuses what is not an object with a known kind and known
    /// fields.
    pub fn parse(body: &[u8]) -> Result<Self, Refusal> {
        let value: Value = serde_json::from_slice(body)
            .map_err(|e| Refusal::bad(format!("malformed JSON: {e}")))?;
        let Value::Object(fields) = value else {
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
        let mut request = Self {
            kind,
            fields,
            inline: Vec::new(),
        };
        let flags = Flags::of(&request.command_path()?);
        for file in INLINE_FILES {
            let takes = flags.paths.iter().any(|p| p == file.flag);
            let value = request.fields.remove(file.field);
            if takes && !matches!(value, None | Some(Value::Null)) && request.has_field(file.flag) {
                return Err(Refusal::bad(format!(
                    "{}: given with {}; send one of them",
                    file.field,
                    file.flag.replace('-', "_")
                )));
            }
            match value {
                None | Some(Value::Null) => {}
                Some(Value::String(text)) if takes => request.inline.push(Inline {
                    file,
                    index: None,
                    text: Some(text),
                }),
                Some(Value::Array(items)) if takes && file.many => {
                    if items.is_empty() || items.len() > MAX_LIST_ITEMS {
                        return Err(Refusal::bad(format!(
                            "{}: expected 1 to {MAX_LIST_ITEMS} files' texts, got {}",
                            file.field,
                            items.len()
                        )));
                    }
                    for (k, item) in items.into_iter().enumerate() {
                        let Value::String(text) = item else {
                            return Err(Refusal::bad(format!(
                                "{}[{k}]: expected the file's text as a string",
                                file.field
                            )));
                        };
                        request.inline.push(Inline {
                            file,
                            index: Some(k + 1),
                            text: Some(text),
                        });
                    }
                }
                Some(Value::String(_) | Value::Array(_)) if !takes => {
                    return Err(Refusal::bad(format!(
                        "{}: a {} job has no --{}",
                        file.field, request.kind, file.flag
                    )))
                }
                Some(_) => {
                    let what = if file.many {
                        "the file's text as a string, or a list of files' texts"
                    } else {
                        "the file's text as a string"
                    };
                    return Err(Refusal::bad(format!("{}: expected {what}", file.field)));
                }
            }
        }
        request.argv(None)?;
        Ok(request)
    }

    /// The request as stored: the fields, and which files it brought.
    pub fn stored(&self) -> Value {
        let mut fields = self.fields.clone();
        for inline in &self.inline {
            let field = inline.file.field.to_string();
            match inline.index {
                None => {
                    fields.insert(field, inline.marker());
                }
                Some(_) => {
                    let list = fields
                        .entry(field)
                        .or_insert_with(|| Value::Array(Vec::new()));
                    if let Value::Array(items) = list {
                        items.push(inline.marker());
                    }
                }
            }
        }
        Value::Object(fields)
    }

    /// Rebuilds a request from its stored form (for a worker, after a restart).
    pub fn from_stored(stored: &Value) -> Result<Self, Refusal> {
        let Value::Object(fields) = stored else {
            return Err(Refusal::bad("stored request is not an object"));
        };
        let mut fields = fields.clone();
        let mut inline = Vec::new();
        for file in INLINE_FILES {
            match fields.remove(file.field) {
                None => {}
                Some(Value::Array(items)) => inline.extend((1..=items.len()).map(|k| Inline {
                    file,
                    index: Some(k),
                    text: None,
                })),
                Some(_) => inline.push(Inline {
                    file,
                    index: None,
                    text: None,
                }),
            }
        }
        let kind = fields
            .get("kind")
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_string();
        Ok(Self {
            kind,
            fields,
            inline,
        })
    }

    /// The command and subcommand the request names (`tune press`).
    fn command_path(&self) -> Result<Vec<String>, Refusal> {
        let mut path = vec![self.kind.clone()];
        if self.kind == "tune" {
            match self.fields.get("plant").and_then(Value::as_str) {
                Some(p @ ("scara" | "press")) => path.push(p.to_string()),
                _ => {
                    return Err(Refusal::bad(
                        "plant: a tune job needs \"plant\": \"scara\" or \"press\"",
                    ))
                }
            }
        }
        Ok(path)
    }

    /// The command line this request stands for; `dir` is the job's folder (for its inline
    /// files).
    fn argv(&self, dir: Option<&Path>) -> Result<Vec<String>, Refusal> {
        let mut argv = self.command_path()?;
        let flags = Flags::of(&argv);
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
            if !flags.known.contains(&flag) {
                return Err(Refusal::bad(format!(
                    "unknown field '{}' for a {} job (fields: {})",
                    super::excerpt(name, 80),
                    argv.join(" "),
                    flags.known.join(", ")
                )));
            }
            if flags.paths.contains(&flag) {
                refuse_a_path(name, &flag, value)?;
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
            if values.len() > 1 && !flags.repeatable.contains(&flag) {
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
        for inline in &self.inline {
            let name = inline.name();
            let path = dir.map_or_else(|| name.clone().into(), |d| d.join(&name));
            argv.push(format!("--{}={}", inline.file.flag, path.display()));
            if inline.file.flag == "data" && self.kind != "predict" {
                argv.push(format!("--data-name={name}"));
            }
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
            // The message up to clap's usage lines: its first line and what it lists under it
            // ("the following required arguments were not provided:" and the flags).
            let text = e.to_string();
            let said: Vec<&str> = text
                .lines()
                .map(str::trim)
                .take_while(|l| !l.is_empty())
                .collect();
            let said = said.join(" ");
            let said = said.strip_prefix("error: ").unwrap_or(&said);
            Refusal::bad(
                if said.is_empty() {
                    "invalid request"
                } else {
                    said
                }
                .to_string(),
            )
        })
    }

    /// A train job of a swarm alone (pso, the default, or clpso): the kind that checkpoints
    /// and resumes.
    /// The gradient methods train one network on the host in seconds and start over instead.
    pub fn is_swarm_training(&self) -> bool {
        self.kind == "train"
            && self.fields.get("method").is_none_or(|m| {
                m.as_str()
                    .and_then(|m| Method::parse(m).ok())
                    .is_some_and(Method::is_plain_swarm)
            })
    }

    /// Whether the user chose the checkpoint interval.
    pub fn has_field(&self, name: &str) -> bool {
        self.fields
            .keys()
            .any(|k| k.replace('_', "-") == name.replace('_', "-"))
    }
}

/// Refuses a path flag's value unless it names something built in, exactly as spelled
/// (`" arbitrary"` is a file name to the CLI, so it is refused here). The value is never
/// quoted: what the client names on the server is not answered about.
fn refuse_a_path(name: &str, flag: &str, value: &Value) -> Result<(), Refusal> {
    let built_in = built_in_values(flag);
    let items: Vec<&Value> = match value {
        Value::Array(items) => items.iter().collect(),
        one => vec![one],
    };
    let names_a_file = items.iter().any(|v| match v {
        Value::Null | Value::Bool(false) => false,
        // A list flag (`dataset`) takes commas as well as arrays.
        Value::String(text) => text.split(',').any(|item| !built_in.contains(&item)),
        _ => true,
    });
    if !names_a_file {
        return Ok(());
    }
    let twin = INLINE_FILES.iter().find(|f| f.flag == flag);
    let instead = match (twin, built_in.is_empty()) {
        (Some(f), true) => format!("; send the file's text as {}", f.field),
        (Some(f), false) => format!(
            "; send the file's text as {}, or one of the built-in values: {}",
            f.field,
            built_in.join(", ")
        ),
        (None, false) => format!("; use one of the built-in values: {}", built_in.join(", ")),
        (None, true) => String::new(),
    };
    let message = format!(
        "{name}: names a file on the server, and the service reads no file a client names{instead}"
    );
    Err(Refusal::bad(message))
}

/// What a command's flag definitions say: its long flags, those that repeat, and those whose
/// value is a path (a `PathBuf` value or a path hint), found from the definitions so that a
/// path flag added later is refused without anyone listing it.
struct Flags {
    known: Vec<String>,
    repeatable: Vec<String>,
    paths: Vec<String>,
}

impl Flags {
    /// The flags of the command `argv` names.
    fn of(argv: &[String]) -> Self {
        let mut cmd = JobCommand::command();
        for name in argv {
            match cmd.find_subcommand(name) {
                Some(sub) => cmd = sub.clone(),
                None => break,
            }
        }
        let long = |a: &clap::Arg| a.get_long().map(str::to_string);
        let names = |keep: &dyn Fn(&clap::Arg) -> bool| {
            cmd.get_arguments()
                .filter(|a| keep(a))
                .filter_map(long)
                .collect()
        };
        Self {
            known: names(&|_| true),
            repeatable: names(&|a| matches!(a.get_action(), clap::ArgAction::Append)),
            paths: names(&|a| {
                matches!(
                    a.get_value_hint(),
                    ValueHint::AnyPath
                        | ValueHint::FilePath
                        | ValueHint::DirPath
                        | ValueHint::ExecutablePath
                )
            }),
        }
    }
}

impl JobCommand {
    /// The same checks the CLI makes before running (data loaded, every value validated) and
    /// the job's size.
    pub fn check(&self) -> Result<Workload, Error> {
        match self {
            JobCommand::Train(a) => train::check(a).map(|(_, w)| w),
            JobCommand::Sweep(a) => sweep::check(a),
            JobCommand::Identify(a) => identify::check(a),
            JobCommand::Predict(a) => predict::check(a),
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
                Outcome::Finished(r) => json(&r.summary).map(Some),
                Outcome::Paused(_) => Ok(None),
            },
            JobCommand::Sweep(a) => json(&sweep::execute(a, session)?).map(Some),
            JobCommand::Identify(a) => identify::execute(a, session).map(Some),
            JobCommand::Predict(a) => predict::execute(a).map(Some),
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

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// Every command a request can name.
    const COMMANDS: [&[&str]; 7] = [
        &["train"],
        &["sweep"],
        &["identify"],
        &["predict"],
        &["reproduce"],
        &["tune", "scara"],
        &["tune", "press"],
    ];

    fn path_flags(command: &[&str]) -> Vec<String> {
        let argv: Vec<String> = command.iter().map(|s| s.to_string()).collect();
        Flags::of(&argv).paths
    }

    /// A request of `command` with `field` set to `value`.
    fn request(command: &[&str], field: &str, value: Value) -> Result<JobRequest, Refusal> {
        let mut body = json!({"kind": command[0]});
        if let Some(plant) = command.get(1) {
            body["plant"] = json!(plant);
        }
        body[field] = value;
        JobRequest::parse(body.to_string().as_bytes())
    }

    #[test]
    fn the_path_flags_are_found_from_the_flag_definitions() {
        for (command, expected) in [
            (
                &["train"][..],
                &["data", "test-data", "init-from", "resume", "out"][..],
            ),
            (&["sweep"], &["dataset", "config", "out"]),
            (&["reproduce"], &["out"]),
            (&["tune", "scara"], &["out"]),
            (&["tune", "press"], &["profile", "out"]),
        ] {
            let found = path_flags(command);
            for flag in expected {
                assert!(found.iter().any(|f| f == flag), "{command:?}: {found:?}");
            }
        }
    }

    #[test]
    fn every_path_flag_of_every_kind_is_refused_whatever_path_it_names() {
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("hostname.csv");
        std::os::unix::fs::symlink("/etc/hostname", &link).unwrap();
        let values = [
            json!("/etc/hostname"),
            json!("data.csv"),
            json!("../../etc/passwd"),
            json!("/proc/self/environ"),
            json!("/dev/zero"),
            json!(link.display().to_string()),
            json!(["arbitrary", "/etc/hostname"]),
            json!(" arbitrary"),
            json!("circle,/etc/hostname"),
            json!(7),
        ];
        let mut checked = 0;
        for command in COMMANDS {
            for flag in path_flags(command) {
                for value in &values {
                    for field in [flag.clone(), flag.replace('-', "_")] {
                        let refused = request(command, &field, value.clone())
                            .expect_err(&format!("{command:?} {field}={value}"));
                        assert_eq!(refused.status, 400, "{command:?} {field}={value}");
                        for named in ["/etc", "../", "/proc", "/dev", "hostname"] {
                            assert!(
                                !refused.message.contains(named),
                                "the refusal quotes the path: {}",
                                refused.message
                            );
                        }
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked >= 200, "{checked} cases");
    }

    #[test]
    fn a_path_flags_built_in_value_passes_exactly_as_spelled() {
        assert!(request(&["tune", "press"], "profile", json!("ram")).is_ok());
        assert!(request(&["sweep"], "dataset", json!("arbitrary,circle")).is_ok());
        assert!(request(&["sweep"], "dataset", json!(["circle", "arbitrary"])).is_ok());
        for spelled in [" arbitrary", "arbitrary, circle", "Circle", ""] {
            let refused = request(&["sweep"], "dataset", json!(spelled)).unwrap_err();
            assert!(refused.message.contains("arbitrary, circle"), "{refused}");
        }
    }

    #[test]
    fn a_refused_path_flag_names_its_inline_twin() {
        for (command, field, twin) in [
            (&["train"][..], "data", "data_csv"),
            (&["train"], "test_data", "test_data_csv"),
            (&["train"], "init_from", "init_from_json"),
            (&["tune", "press"], "profile", "profile_csv"),
        ] {
            let refused = request(command, field, json!("/etc/hostname")).unwrap_err();
            assert!(refused.message.contains(twin), "{refused}");
        }
    }

    #[test]
    fn an_inline_file_fills_its_flag_from_the_jobs_folder() {
        let r = request(&["tune", "press"], "profile_csv", json!("t,x\n0,0\n")).unwrap();
        let dir = Path::new("/srv/jobs/7");
        let argv = r.argv(Some(dir)).unwrap();
        assert!(
            argv.contains(&"--profile=/srv/jobs/7/profile.csv".to_string()),
            "{argv:?}"
        );
        assert_eq!(r.stored()["profile_csv"], "<inline, profile.csv>");
        let again = JobRequest::from_stored(&r.stored()).unwrap();
        assert_eq!(again.argv(Some(dir)).unwrap(), argv);
    }

    #[test]
    fn an_inline_file_for_a_flag_the_kind_lacks_is_refused() {
        let refused = request(&["sweep"], "profile_csv", json!("t,x\n")).unwrap_err();
        assert!(refused.message.contains("has no --profile"), "{refused}");
        let refused = request(&["train"], "data_csv", json!(5)).unwrap_err();
        assert!(refused.message.contains("as a string"), "{refused}");
    }
}
