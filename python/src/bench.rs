//! `psonn.bench`: `psonn bench`'s flags as keywords; the rows it measures back.

use clap::{CommandFactory, Parser};
use pyo3::prelude::*;

use psonn::backend::Backend;
use psonn::flags::BenchArgs;
use psonn::jobs::bench as measure;
use psonn::optim::stop::StopSignal;
use psonn::optim::Progress;

use crate::errors::{flag_error, to_py, IntoPy};
use crate::running::{interruptible, warn};

/// `psonn bench`'s flags, as the library parses them.
#[derive(Parser, Debug)]
#[command(name = "psonn.bench", no_binary_name = true, args_override_self = true)]
struct BenchCommand {
    #[command(flatten)]
    args: BenchArgs,
}

/// The parser of these flags.
pub fn command() -> clap::Command {
    BenchCommand::command()
}

/// Measures the cases of the flags `argv`; returns bench.json's text (rows and refusals).
#[pyfunction]
#[pyo3(signature = (argv, progress=None))]
pub fn bench(
    py: Python<'_>,
    argv: Vec<String>,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let args = BenchCommand::try_parse_from(argv).map_err(flag_error)?.args;
    let plan = args.plan().py()?;
    let (owned, notice) = args.backends().py()?;
    if let (Some(n), false) = (notice, args.common.quiet) {
        warn(py, &n)?;
    }
    let backends: Vec<&dyn Backend> = owned.iter().map(|b| b.as_ref()).collect();
    let cases =
        (plan.networks.len() * plan.particles.len() * plan.samples.len() * backends.len()) as u32;
    let stop = StopSignal::new();
    let (measured, interrupted) = interruptible(py, &stop, progress.as_ref(), |observer| {
        let mut done = 0;
        measure::run(&plan, &backends, &mut |row| {
            done += 1;
            observer.progress(Progress {
                iteration: done,
                total: cases,
                best: row.forward_passes_per_s,
            });
        })
    })?;
    if let Some(interrupt) = interrupted {
        return Err(interrupt);
    }
    psonn::report::output::json(&measured.map_err(to_py)?).py()
}
