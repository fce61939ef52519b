//! psonn's errors as Python exceptions, raised once at the edge: bad settings and data are
//! `ValueError`, a file that cannot be read or written `OSError`, a stopped run `KeyboardInterrupt`, a
//! backend's failure `RuntimeError`.

use pyo3::exceptions::{PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError};
use pyo3::PyErr;

use psonn::error::Vocabulary;
use psonn::{BackendError, DataError, Error};

/// The exception for `e`, with psonn's message in Python's words (settings as keywords).
pub fn to_py(e: Error) -> PyErr {
    let message = e.message(Vocabulary::Python);
    match e {
        Error::Data(DataError::Io { .. }) | Error::Output { .. } => PyOSError::new_err(message),
        Error::Stopped => PyKeyboardInterrupt::new_err(message),
        Error::Backend(BackendError::Unavailable(_)) => PyRuntimeError::new_err(message),
        e if e.is_bad_input() => PyValueError::new_err(message),
        _ => PyRuntimeError::new_err(message),
    }
}

/// A library result as a Python one.
pub trait IntoPy<T> {
    /// `Err` as its exception.
    fn py(self) -> Result<T, PyErr>;
}

impl<T, E: Into<Error>> IntoPy<T> for Result<T, E> {
    fn py(self) -> Result<T, PyErr> {
        self.map_err(|e| to_py(e.into()))
    }
}

/// A flag refused by the library's parser (clap): its message without the usage lines.
pub fn flag_error(e: clap::Error) -> PyErr {
    let text = e.to_string();
    let first = text
        .lines()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("invalid arguments")
        .trim_start_matches("error: ");
    PyValueError::new_err(first.to_string())
}
