//! `psonn.identify`: `psonn identify`'s flags as keywords, the identification run into a
//! results folder (the folds already scored there are kept, so a call again continues), its
//! summary back.

use clap::{CommandFactory, Parser};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use psonn::flags::IdentifyArgs;
use psonn::optim::Progress;

use crate::errors::{flag_error, to_py, IntoPy};
use crate::running::{interruptible, warn};

/// `psonn identify`'s flags, as the library parses them.
#[derive(Parser, Debug)]
#[command(
    name = "psonn.identify",
    no_binary_name = true,
    args_override_self = true
)]
struct IdentifyCommand {
    #[command(flatten)]
    args: IdentifyArgs,
}

/// The parser of these flags.
pub fn command() -> clap::Command {
    IdentifyCommand::command()
}

/// Runs the identification of the flags `argv` into `--out`; returns its summary as JSON text.
#[pyfunction]
#[pyo3(signature = (argv, progress=None))]
pub fn identify(
    py: Python<'_>,
    argv: Vec<String>,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let args = IdentifyCommand::try_parse_from(argv)
        .map_err(flag_error)?
        .args;
    let out = args.common.out.clone().ok_or_else(|| {
        PyValueError::new_err("out: the identification's results folder is needed")
    })?;
    let mut job = args.job().py()?;
    job.validate().py()?;
    let (backend, notice) = args.common.select_backend().py()?;
    if let (Some(n), false) = (notice, args.common.quiet) {
        warn(py, &n)?;
    }
    job.stop = psonn::optim::stop::StopSignal::new();
    let stop = job.stop.clone();
    let (ran, interrupted) = interruptible(py, &stop, progress.as_ref(), |observer| {
        let mut watch = |done: usize, total: usize, _: &str| {
            observer.progress(Progress {
                iteration: done as u32,
                total: total as u32,
                best: f64::NAN,
            })
        };
        // A shard scores its share into the folder and chooses nothing.
        if job.shard.is_some() {
            return psonn::report::output::json(&job.run_share(backend.as_ref(), &mut watch)?);
        }
        let result = job.run(backend.as_ref(), &mut watch)?;
        result.write(&out)?;
        psonn::report::output::json(&result.summary())
    })?;
    if let Some(interrupt) = interrupted {
        return Err(interrupt);
    }
    ran.map_err(to_py)
}
