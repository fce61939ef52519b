//! `psonn.train`: the keywords arrive as `psonn train`'s flags, parsed by the library's
//! [`TrainArgs`]; arrays replace `--data`/`--test-data`; the job runs as the CLI runs it.

use clap::{CommandFactory, Parser};
use numpy::{PyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;

use psonn::flags::TrainArgs;
use psonn::jobs::train::{DataSource, TrainResult};
use psonn::optim::{Outcome, Pause};
use psonn::Error;

use crate::errors::{flag_error, to_py, IntoPy};
use crate::model::Model;
use crate::running::{interruptible, warn};
use crate::table::{source, table, Columns};

/// `psonn train`'s flags, as the library parses them.
#[derive(Parser, Debug)]
#[command(name = "psonn.train", no_binary_name = true, args_override_self = true)]
struct TrainCommand {
    #[command(flatten)]
    args: TrainArgs,
}

/// Every flag of `psonn train`, `sweep`, `bench`, `identify` or of the swarm (`command`): its long name,
/// whether it is a switch (takes no value), and its help line.
#[pyfunction]
pub fn flags(command: &str) -> PyResult<Vec<(String, bool, String)>> {
    let parser = match command {
        "train" | "swarm" => TrainCommand::command(),
        "sweep" => crate::sweep::command(),
        "bench" => crate::bench::command(),
        "identify" => crate::identify::command(),
        other => {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "no command '{other}'"
            )))
        }
    };
    Ok(parser
        .get_arguments()
        .filter_map(|a| {
            let switch = !a.get_action().takes_values();
            let help = a.get_help().map(|h| h.to_string()).unwrap_or_default();
            a.get_long().map(|l| (l.to_string(), switch, help))
        })
        .collect())
}

/// Where a job's `--data`/`--test-data` placeholder goes: the arrays, named as the flag (or
/// `--data-name`) names them.
fn replace(slot: &mut DataSource, parts: &[Columns<'_>]) -> PyResult<()> {
    let name = match slot {
        DataSource::Csv { name, .. } => name.clone(),
        _ => "arrays".to_string(),
    };
    *slot = source(table(&name, parts)?);
    Ok(())
}

/// Trains with the flags `argv`; `data` and `test` (inputs, outputs and a record column) stand
/// for the files of `--data` and `--test-data`. Returns None when `--stop-after` paused the run.
#[pyfunction]
#[pyo3(signature = (argv, data=None, test=None, progress=None))]
pub fn train(
    py: Python<'_>,
    argv: Vec<String>,
    data: Option<Vec<Columns<'_>>>,
    test: Option<Vec<Columns<'_>>>,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<Option<Run>> {
    let args = TrainCommand::try_parse_from(argv).map_err(flag_error)?.args;
    let mut job = args.job().py()?;
    if let Some(parts) = &data {
        replace(&mut job.source, parts)?;
    }
    if let (Some(parts), Some(slot)) = (&test, job.test_source.as_mut()) {
        replace(slot, parts)?;
    }
    job.validate().py()?;
    let (backend, notice) = args.common.select_backend().py()?;
    if let (Some(n), false) = (notice, args.common.quiet) {
        warn(py, &n)?;
    }
    let out = args.out_dir();
    if job.control.checkpoint_dir.is_some() {
        job.control.checkpoint_dir = Some(out.clone());
    }
    let stop = job.control.stop.clone();
    let (outcome, interrupted) = interruptible(py, &stop, progress.as_ref(), |observer| {
        job.run_controlled(backend.as_ref(), observer)
    })?;
    match (outcome, interrupted) {
        // The callback's exception (or Ctrl-C) at the very end: the run is whole, but the
        // caller asked to stop, so it hears of it.
        (Ok(Outcome::Finished(_)), Some(interrupt)) => Err(interrupt),
        (Ok(Outcome::Finished(result)), None) => {
            if args.common.out.is_some() {
                result.write(&out).py()?;
            }
            Ok(Some(Run::new(result)?))
        }
        (Ok(Outcome::Paused(Pause { iteration, .. })), Some(interrupt)) => {
            if !interrupt.is_instance_of::<PyKeyboardInterrupt>(py) {
                return Err(interrupt);
            }
            Err(PyKeyboardInterrupt::new_err(format!(
                "training stopped at iteration {iteration}; the checkpoint is in {0}: continue with the same keywords and resume='{0}'",
                out.display()
            )))
        }
        (Ok(Outcome::Paused(Pause { iteration, .. })), _) => {
            if !args.common.quiet {
                warn(
                    py,
                    &format!(
                        "stopped at iteration {iteration}; checkpoint in {0}; continue with the same keywords and resume='{0}'",
                        out.display()
                    ),
                )?;
            }
            Ok(None)
        }
        (Err(Error::Stopped), Some(interrupt)) => Err(interrupt),
        (Err(e), _) => Err(to_py(e)),
    }
}

/// A finished training: the model, its convergence and summary.
#[pyclass(module = "psonn._psonn", frozen)]
pub struct Run {
    result: Box<TrainResult>,
    model: Model,
}

impl Run {
    fn new(result: Box<TrainResult>) -> PyResult<Self> {
        let model = Model::new(result.model.clone(), "the trained network")?;
        Ok(Self { result, model })
    }
}

#[pymethods]
impl Run {
    /// The trained network's parameters, in psonn's particle order (float32).
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.result.model.weights)
    }

    /// The best error after each iteration (epoch); index 0 is before the first.
    #[getter]
    fn convergence<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.result.convergence)
    }

    /// summary.json's text.
    #[getter]
    fn summary_json(&self) -> PyResult<String> {
        psonn::report::output::json(&self.result.summary).py()
    }

    /// The trained model.
    #[getter]
    fn model(&self) -> Model {
        self.model.clone()
    }

    /// Outputs in physical units for the rows of `x` (rows × inputs).
    fn predict<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        self.model.predict(py, x)
    }

    /// Writes the run folder `psonn train --out DIR` writes (model.json, summary.json,
    /// convergence.csv, plots).
    fn save(&self, py: Python<'_>, dir: std::path::PathBuf) -> PyResult<()> {
        py.detach(|| self.result.write(&dir)).py()
    }
}
