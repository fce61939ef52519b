//! `psonn.sweep`: `psonn sweep`'s flags as keywords, the grid run into a results folder (cells
//! already finished there are kept, so a call again continues), every cell's result back.

use clap::{CommandFactory, Parser};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use psonn::flags::SweepArgs;
use psonn::jobs::sweep::{self as grid, Shard};
use psonn::optim::stop::StopSignal;
use psonn::optim::Progress;

use crate::errors::{flag_error, to_py, IntoPy};
use crate::running::{interruptible, warn};

/// `psonn sweep`'s flags, as the library parses them.
#[derive(Parser, Debug)]
#[command(name = "psonn.sweep", no_binary_name = true, args_override_self = true)]
struct SweepCommand {
    #[command(flatten)]
    args: SweepArgs,
}

/// The parser of these flags.
pub fn command() -> clap::Command {
    SweepCommand::command()
}

/// Runs the sweep of the flags `argv` into `--out`; returns (every finished cell, the groups'
/// summary) as JSON text.
#[pyfunction]
#[pyo3(signature = (argv, progress=None))]
pub fn sweep(
    py: Python<'_>,
    argv: Vec<String>,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<(String, String)> {
    let args = SweepCommand::try_parse_from(argv).map_err(flag_error)?.args;
    let plan = args.plan().py()?;
    plan.check_data().py()?;
    let shard = args.shard.as_deref().map(Shard::parse).transpose().py()?;
    let out = args
        .common
        .out
        .clone()
        .ok_or_else(|| PyValueError::new_err("out: the sweep's results folder is needed"))?;
    let (backend, notice) = args.common.select_backend().py()?;
    if let (Some(n), false) = (notice, args.common.quiet) {
        warn(py, &n)?;
    }
    let stop = StopSignal::new();
    let (ran, interrupted) = interruptible(py, &stop, progress.as_ref(), |observer| {
        let mut best = f64::INFINITY;
        grid::run(
            &plan,
            shard,
            backend.as_ref(),
            &out,
            !args.no_batch,
            &stop,
            &mut |done, total, cell| {
                if let Some(r) = cell {
                    best = best.min(r.train_e_t);
                }
                observer.progress(Progress {
                    iteration: done as u32,
                    total: total as u32,
                    best,
                });
            },
        )?;
        let groups = grid::aggregate(&out)?;
        let cells: Vec<_> = grid::finished(&out)?.into_values().collect();
        Ok::<_, psonn::Error>((cells, groups))
    })?;
    if let Some(interrupt) = interrupted {
        return Err(interrupt);
    }
    let (cells, groups) = ran.map_err(to_py)?;
    let cells = psonn::report::output::json(&cells).py()?;
    Ok((cells, psonn::report::output::json(&groups).py()?))
}
