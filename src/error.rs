//! The library's error types, one per layer, gathered in [`Error`] for callers that run whole
//! jobs. Each message names what is wrong and where; the CLI and the service print it once.

use std::path::PathBuf;

pub use crate::vocabulary::Vocabulary;

/// A configuration value outside what psonn accepts (a flag, a config field, a request field).
/// Displayed in the command line's words; [`Error::message`] words it for another edge.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid {field}: {}", Vocabulary::Flags.words(reason))]
pub struct ConfigError {
    /// The flag or field, spelled as on the command line without dashes (`particles`).
    pub field: String,
    /// Why it is refused, with the value and the accepted range; other settings it names are
    /// marked ([`crate::vocabulary`]).
    pub reason: String,
}

impl ConfigError {
    /// A refusal of `field` for `reason`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// Bad input data: files, columns, cells, ranges. Displayed in the command line's words; a
/// message names the settings it suggests marked ([`crate::vocabulary`]).
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// Something wrong at a place in a file: `line` is 1-based and counts the header.
    #[error("{}", self.render(Vocabulary::Flags))]
    At {
        /// The file (or `<built-in: …>`).
        path: String,
        /// 1-based line.
        line: u64,
        /// 1-based column, where one is known.
        column: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// Something wrong with the data as a whole.
    #[error("{}", self.render(Vocabulary::Flags))]
    Whole {
        /// The file (or `<built-in: …>`).
        path: String,
        /// What is wrong.
        message: String,
    },
}

impl DataError {
    /// The message in `vocabulary`'s words.
    pub fn render(&self, vocabulary: Vocabulary) -> String {
        match self {
            Self::Io { path, source } => format!("{}: {source}", path.display()),
            Self::At {
                path,
                line,
                column,
                message,
            } => {
                let column = column.map(|c| format!(":{c}")).unwrap_or_default();
                format!("{path}:{line}{column}: {}", vocabulary.words(message))
            }
            Self::Whole { path, message } => format!("{path}: {}", vocabulary.words(message)),
        }
    }
}

/// A saved model that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// Not readable or not a psonn model.
    #[error("{path}: not a psonn model: {reason}")]
    Invalid {
        /// The model file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The model's layout does not fit the data it is asked to predict.
    #[error("model {path} does not match the data: {reason}")]
    Mismatch {
        /// The model file.
        path: PathBuf,
        /// What differs.
        reason: String,
    },
}

/// A checkpoint that cannot be used; never half-loaded.
#[derive(Debug, thiserror::Error)]
#[error("checkpoint {path}: {reason}")]
pub struct CheckpointError {
    /// The file.
    pub path: PathBuf,
    /// Why it is refused.
    pub reason: String,
}

/// A backend failure: no adapter, a shader or device error, a job too large for the device.
/// Displayed in the command line's words; a message names the settings it suggests marked.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// The requested backend is not available here.
    #[error("backend unavailable: {}", Vocabulary::Flags.words(.0))]
    Unavailable(String),
    /// The job does not fit the backend's memory.
    #[error("the job needs {needed} bytes of {what} but {available} are available")]
    TooLarge {
        /// Which memory.
        what: String,
        /// Bytes needed.
        needed: u64,
        /// Bytes available.
        available: u64,
    },
    /// A failure inside the backend (thread pool, a batch it was handed).
    #[error("backend failure: {0}")]
    Internal(String),
    /// The GPU or its driver failed (validation, memory, a read-back); `source` is wgpu's own
    /// error.
    #[error("GPU error on {adapter}: {what}: {source}")]
    Device {
        /// The adapter's name.
        adapter: String,
        /// What psonn was doing.
        what: String,
        /// wgpu's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// Any error of a psonn job.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A configuration value was refused.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The input data were refused.
    #[error(transparent)]
    Data(#[from] DataError),
    /// A model was refused.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The backend failed.
    #[error(transparent)]
    Backend(#[from] BackendError),
    /// A checkpoint was refused.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// Writing results failed.
    #[error("writing {path}: {source}")]
    Output {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// A result could not be written as JSON.
    #[error("cannot write {what} as JSON: {source}")]
    Serialise {
        /// The type of the value.
        what: String,
        /// serde_json's reason.
        source: serde_json::Error,
    },
    /// A stop was requested (cancel, shutdown) before the job finished.
    #[error("the job was stopped before it finished")]
    Stopped,
}

impl Error {
    /// The one-line message in `vocabulary`'s words: a configuration error names its setting
    /// first (`--c2: …` on the command line, `c2: …` in Python, `"c2": …` to the service).
    pub fn message(&self, vocabulary: Vocabulary) -> String {
        match self {
            Error::Config(c) => format!(
                "{}: {}",
                vocabulary.name(&c.field, None),
                vocabulary.words(&c.reason)
            ),
            Error::Data(d) => d.render(vocabulary),
            Error::Backend(BackendError::Unavailable(why)) => {
                format!("backend unavailable: {}", vocabulary.words(why))
            }
            other => other.to_string(),
        }
    }

    /// True when the error is the user's input (exit code 2), false for internal failures (1).
    pub fn is_bad_input(&self) -> bool {
        match self {
            Error::Config(_) | Error::Data(_) | Error::Model(_) | Error::Checkpoint(_) => true,
            Error::Backend(BackendError::TooLarge { .. } | BackendError::Unavailable(_)) => true,
            Error::Backend(BackendError::Internal(_) | BackendError::Device { .. })
            | Error::Output { .. }
            | Error::Serialise { .. }
            | Error::Stopped => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vocabulary::setting;

    #[test]
    fn a_data_error_names_the_setting_it_suggests_in_each_edges_words() {
        let e = Error::Data(DataError::Whole {
            path: "rec.csv".into(),
            message: format!(
                "give its range with {}",
                setting("range", Some("a=MIN:MAX"))
            ),
        });
        assert_eq!(
            e.to_string(),
            "rec.csv: give its range with --range a=MIN:MAX"
        );
        assert_eq!(
            e.message(Vocabulary::Python),
            "rec.csv: give its range with range=[\"a=MIN:MAX\"]"
        );
    }

    #[test]
    fn an_unavailable_backend_names_the_setting_it_suggests_in_each_edges_words() {
        let e = Error::Backend(BackendError::Unavailable(format!(
            "too wide; use {}",
            setting("backend", Some("cpu"))
        )));
        assert_eq!(
            e.to_string(),
            "backend unavailable: too wide; use --backend cpu"
        );
        assert_eq!(
            e.message(Vocabulary::Json),
            "backend unavailable: too wide; use \"backend\": \"cpu\""
        );
    }
}
