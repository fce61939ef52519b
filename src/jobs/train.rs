//! The train job: data → network → PSO-NN, BP-NN or LM-NN → model, convergence and summary.
//! The CLI and the service both run jobs through here, so they share one validation.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::backend::{Backend, BackendInfo, Objective, SwarmJob, SwarmState};
use crate::data::{Column, Dataset, DatasetSpec, Samples, Table};
use crate::error::{ConfigError, DataError, Error};
use crate::identification::metrics::Metrics;
use crate::identification::model::{Model, NarxSpec, MODEL_FORMAT};
use crate::identification::narx::{self, Arx, Lags, NarxReport, NetPredictor, RecordPredictions};
use crate::identification::simulation::{self, Fit, SimulationObjective};
use crate::net::{self, MlpLayout, Numerics, OutputActivation};
use crate::optim::bp::Bp;
use crate::optim::checkpoint::Checkpoint;
use crate::optim::driver::{Checkpointer, Driver, Observer, Schedule};
use crate::optim::lm::Lm;
use crate::optim::outcome::Outcome;
use crate::optim::stop::StopSignal;
use crate::optim::{BpConfig, Descent, Halt, LmConfig, PsoConfig};
use crate::plants::hydraulic::datasets::{self, Builtin};
use crate::report::output::{json, write_atomic};

/// Where the samples come from.
#[derive(Clone, Debug, PartialEq)]
pub enum DataSource {
    /// A built-in data set ([`Builtin`]).
    Builtin(Builtin),
    /// A CSV file with a header.
    Csv {
        /// Where it is.
        path: PathBuf,
        /// What summaries and messages call it (by default the path).
        name: String,
    },
}

impl DataSource {
    /// The CSV file at `path`, named by its path.
    pub fn csv(path: PathBuf) -> Self {
        let name = path.display().to_string();
        Self::Csv { path, name }
    }

    /// As [`DataSource::load`] with the numeric record column `column`, and the records.
    pub fn load_records(
        &self,
        spec: &DatasetSpec,
        column: &str,
    ) -> Result<(Table, Vec<std::ops::Range<usize>>), Error> {
        if matches!(self, DataSource::Builtin(_)) {
            return Err(ConfigError::new(
                "record",
                "the built-in data sets are one record each; --record is for CSV files",
            )
            .into());
        }
        let table = self.read(spec, Some(column))?;
        let records = table.records(column)?;
        Ok((table, records))
    }

    /// Reads the columns `spec` needs.
    pub fn load(&self, spec: &DatasetSpec) -> Result<Table, Error> {
        self.read(spec, None)
    }

    /// The columns `spec` needs, and the numeric column `extra` of a CSV file.
    fn read(&self, spec: &DatasetSpec, extra: Option<&str>) -> Result<Table, Error> {
        Ok(match self {
            DataSource::Builtin(b) => b.table(),
            DataSource::Csv { path, name } => {
                let file = std::fs::File::open(path).map_err(|source| DataError::Io {
                    path: PathBuf::from(name),
                    source,
                })?;
                let mut numeric = spec.numeric_columns();
                numeric.extend(extra.map(str::to_string));
                Table::from_reader(name, file, &numeric, spec.label_column())?
            }
        })
    }
}

/// The training method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Particle swarm optimisation of the weights (PSO-NN).
    Pso,
    /// Back-propagation (BP-NN) from the initial swarm's best particle.
    Bp,
    /// Levenberg–Marquardt (LM-NN) from the initial swarm's best particle.
    Lm,
}

impl Method {
    /// Parses `pso`, `bp` or `lm`.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        match text {
            "pso" => Ok(Self::Pso),
            "bp" => Ok(Self::Bp),
            "lm" => Ok(Self::Lm),
            other => Err(ConfigError::new(
                "method",
                format!("expected pso, bp or lm, got '{other}'"),
            )),
        }
    }

    /// `pso`, `bp` or `lm`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Pso => "pso",
            Self::Bp => "bp",
            Self::Lm => "lm",
        }
    }

    /// The paper's label: PSO-NN, BP-NN, LM-NN.
    pub fn label(self) -> &'static str {
        match self {
            Self::Pso => "PSO-NN",
            Self::Bp => "BP-NN",
            Self::Lm => "LM-NN",
        }
    }

    /// True for the gradient baselines, which start from the initial swarm's best particle.
    pub fn is_gradient(self) -> bool {
        self != Self::Pso
    }
}

/// Everything that defines a training run.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainJob {
    /// The data.
    pub source: DataSource,
    /// A separate test record (same columns): every row of `source` then trains, every row
    /// of this tests, and NARX fits simulate it from its own first measured outputs.
    pub test_source: Option<DataSource>,
    /// Columns, ranges, split.
    pub spec: DatasetSpec,
    /// Layer sizes, inputs first.
    pub layers: Vec<usize>,
    /// Sigmoid gain λ.
    pub gain: f32,
    /// Output activation.
    pub output: OutputActivation,
    /// Arithmetic of the network evaluation.
    pub numerics: Numerics,
    /// PSO-NN, BP-NN or LM-NN.
    pub method: Method,
    /// The swarm (for BP-NN and LM-NN: the initial swarm whose best particle is their starting
    /// point).
    pub pso: PsoConfig,
    /// BP-NN settings.
    pub bp: BpConfig,
    /// LM-NN settings.
    pub lm: LmConfig,
    /// Seed of every random number.
    pub seed: u64,
    /// NARX regressors from past inputs and outputs (time series in file order).
    pub lags: Option<Lags>,
    /// A numeric column that numbers the records (experiments) of a file holding several: lags,
    /// windows and simulations stay inside a record, each simulated from its own start.
    pub record: Option<String>,
    /// One-step or simulation error (NARX PSO runs).
    pub fit: Fit,
    /// With a simulation fit: start the swarm around this model's weights (`model.json` of a
    /// run on the same columns and ranges), `pso.init_range` being the spread.
    pub init_from: Option<PathBuf>,
    /// With a simulation fit: start the swarm around a network that reproduces the job's ARX
    /// model (see [`narx::Arx::as_network`]), `pso.init_range` being the spread.
    pub init_from_arx: bool,
    /// Run control: checkpoints, resume, time slices (not part of the job's identity).
    pub control: RunControl,
}

/// How a PSO run is checkpointed, resumed or sliced.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunControl {
    /// Write `checkpoint.bin` into this folder every `checkpoint_every` iterations.
    pub checkpoint_dir: Option<PathBuf>,
    /// Iterations between checkpoints.
    pub checkpoint_every: Option<u32>,
    /// Continue from `checkpoint.bin` in this folder.
    pub resume: Option<PathBuf>,
    /// Stop after this many more iterations (leaving a checkpoint) instead of finishing.
    pub stop_after: Option<u32>,
    /// Stop when raised (checked every chunk of iterations): with a checkpoint folder the run
    /// saves and ends as [`Outcome::Paused`], without one with [`Error::Stopped`].
    pub stop: StopSignal,
}

/// Particles and iterations of the output-error baseline's swarm.
const OE_SWARM: (usize, u32) = (50, 500);
/// Its initial spread around ARX's coefficients (normalised scale).
const OE_SPREAD: f32 = 0.05;

/// The ARX baseline: least squares on the training regressors.
fn arx_of(data: &Dataset) -> Result<Arx, Error> {
    Arx::fit(
        &data.train.x,
        &data.train.y,
        data.inputs.len(),
        data.outputs.len(),
    )
}

/// A table that is one record: all its rows.
fn one_record(rows: usize) -> Vec<std::ops::Range<usize>> {
    std::iter::once(0..rows).collect()
}

/// What `prepare` produces: the data set and network, the original series and the lagged one
/// (with a separate test record: the training record's, the test record's, and both lagged and
/// stacked).
struct Prepared {
    data: Dataset,
    layout: MlpLayout,
    table: Table,
    /// The records of `table` (row ranges; one, the whole table, without `--record`).
    records: Vec<std::ops::Range<usize>>,
    series: Table,
    test_table: Option<Table>,
}

/// A finished optimisation: the weights to keep, the E_T history, the evaluations and, for a
/// gradient method, why it stopped early.
struct Optimised {
    weights: Vec<f32>,
    convergence: Vec<f64>,
    evaluations: u64,
    halt: Option<Halt>,
    /// Where the swarm ran, when not where asked (a host objective on a GPU backend).
    notice: Option<String>,
}

pub use crate::optim::driver::Progress;

/// Metrics of one output column.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OutputMetrics {
    /// The column.
    pub output: String,
    /// Mean squared error, normalised scale.
    pub mse: f64,
    /// Correction rate CR = 100·(1 − mean |error|), percent (psonn's definition).
    pub correction_rate: f64,
}

/// Fit on one part of the data.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PartMetrics {
    /// Samples.
    pub samples: usize,
    /// E_T = ½ ΣΣ e² on this part.
    pub e_t: f64,
    /// Per output.
    pub outputs: Vec<OutputMetrics>,
}

/// `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// psonn's version.
    pub psonn_version: String,
    /// `pso`, `bp` or `lm`.
    pub method: Method,
    /// Why a gradient method stopped before its epoch limit (absent: it ran them all).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub halt: Option<Halt>,
    /// Where the swarm ran when not on the backend asked for (the simulation error has no GPU
    /// kernel: on a GPU backend it runs on the CPU).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub notice: Option<String>,
    /// The run's seed.
    pub seed: u64,
    /// What ran it.
    pub backend: BackendInfo,
    /// The GPU evaluation's kernel shape (`workgroup`, `thread`, `split`, `wide`) for this job's
    /// swarm alone (a batched sweep's cells share dispatches sized by the whole batch; every
    /// shape gives the same bits); absent on the CPU and for BP-NN.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gpu_kernel: Option<String>,
    /// Where the data came from.
    pub data_source: String,
    /// Input columns and ranges.
    pub inputs: Vec<Column>,
    /// Output columns and ranges.
    pub outputs: Vec<Column>,
    /// Layer sizes.
    pub layers: Vec<usize>,
    /// Parameters per network.
    pub params: usize,
    /// Final training E_T (the global best for PSO-NN; after a divergence, the best epoch's).
    pub final_e_t: f64,
    /// Iterations (epochs) run.
    pub iterations: u32,
    /// Network evaluations over the training set (particles × (iterations + 1) for PSO-NN).
    pub evaluations: u64,
    /// Forward passes: evaluations × training samples.
    pub forward_passes: u64,
    /// Wall time of the optimisation, seconds.
    pub wall_time_s: f64,
    /// Forward passes per second of wall time.
    pub forward_passes_per_s: f64,
    /// Fit on the training samples.
    pub train: PartMetrics,
    /// Fit on the test samples (absent if there are none).
    pub test: Option<PartMetrics>,
    /// The full configuration.
    pub config: ConfigRecord,
    /// One-step and free-run fits of the network and of the ARX baseline on the test rows
    /// (NARX runs only).
    pub narx: Option<NarxReport>,
}

/// The configuration as recorded in the summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ConfigRecord {
    /// Gain λ.
    pub gain: f32,
    /// Output activation.
    pub output_activation: String,
    /// `exact` or `fast`.
    pub numerics: String,
    /// Split and ranges.
    pub dataset: DatasetSpec,
    /// The swarm settings (for BP-NN: the initial swarm).
    pub pso: PsoConfig,
    /// BP-NN settings (BP-NN runs only).
    pub bp: Option<BpConfig>,
    /// LM-NN settings (LM-NN runs only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lm: Option<LmConfig>,
    /// What the network was fitted on (`one-step` or `simulation` with its horizon).
    pub fit: Fit,
}

/// What a run produces.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainResult {
    /// The trained network.
    pub model: Model,
    /// Best E_T per iteration (epoch), index 0 = before the first.
    pub convergence: Vec<f64>,
    /// The summary.
    pub summary: Summary,
    /// A NARX run's test rows in simulation, for its picture.
    pub free_run: Option<FreeRunTrace>,
}

/// A NARX run's scored test rows: measured outputs and the free runs of the network and of ARX
/// (physical units), one row per time step.
#[derive(Clone, Debug, PartialEq)]
pub struct FreeRunTrace {
    /// Output columns.
    pub outputs: Vec<String>,
    /// Time steps (rows of the record).
    pub steps: Vec<usize>,
    /// Measured, per step and output.
    pub measured: Vec<Vec<f64>>,
    /// The network's free run.
    pub network: Vec<Vec<f64>>,
    /// ARX's free run.
    pub arx: Vec<Vec<f64>>,
    /// The output-error model's free run.
    pub oe: Vec<Vec<f64>>,
}

impl FreeRunTrace {
    /// `free-run-<output>.svg` and `.png`: measured against both simulations.
    fn write(&self, dir: &Path) -> Result<(), Error> {
        use crate::report::plot::{self, Chart, Series};
        for (k, name) in self.outputs.iter().enumerate() {
            let line = |label: &str, rows: &[Vec<f64>]| Series {
                name: label.into(),
                points: self
                    .steps
                    .iter()
                    .zip(rows)
                    .map(|(&t, r)| (t as f64, r[k]))
                    .collect(),
            };
            let series = [
                line("measured", &self.measured),
                line("network, free run", &self.network),
                line("ARX, free run", &self.arx),
                line("OE, free run", &self.oe),
            ];
            plot::write(
                &dir.join(format!(
                    "free-run-{}",
                    crate::report::output::file_safe(name)
                )),
                &Chart {
                    title: &format!("test record in simulation: {name}"),
                    x_label: "time step",
                    y_label: name,
                    series: &series,
                    log_y: false,
                },
            )?;
        }
        Ok(())
    }
}

impl TrainResult {
    /// Writes `model.json`, `convergence.csv` and, last, `summary.json` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), Error> {
        crate::report::output::create_dir(dir)?;
        write_atomic(&dir.join("model.json"), json(&self.model)?.as_bytes())?;
        crate::report::output::write_curves_csv(
            &dir.join("convergence.csv"),
            &[("e_t", &self.convergence)],
        )?;
        if let Some(trace) = &self.free_run {
            trace.write(dir)?;
        }
        write_atomic(&dir.join("summary.json"), json(&self.summary)?.as_bytes())
    }
}

impl TrainJob {
    /// The paper's job on a built-in data set: 2-20-2, λ = 1, linear outputs, default PSO and BP.
    pub fn paper(dataset: Builtin, method: Method, seed: u64) -> Self {
        Self {
            source: DataSource::Builtin(dataset),
            test_source: None,
            spec: datasets::spec(),
            layers: vec![2, 20, 2],
            gain: 1.0,
            output: OutputActivation::Linear,
            numerics: Numerics::Exact,
            method,
            pso: PsoConfig::default(),
            bp: BpConfig::default(),
            lm: LmConfig::default(),
            seed,
            lags: None,
            record: None,
            fit: Fit::OneStep,
            init_from: None,
            init_from_arx: false,
            control: RunControl::default(),
        }
    }

    /// The iteration (epoch) limit of the job's method.
    pub fn iterations(&self) -> u32 {
        match self.method {
            Method::Pso => self.pso.iterations,
            Method::Bp => self.bp.epochs,
            Method::Lm => self.lm.epochs,
        }
    }

    /// Loads the data and checks every setting; returns the data set and the network.
    pub fn prepare(&self) -> Result<(Dataset, MlpLayout), Error> {
        let p = self.prepare_series()?;
        Ok((p.data, p.layout))
    }

    /// As [`TrainJob::prepare`], keeping the original series and the lagged spec for NARX.
    fn prepare_series(&self) -> Result<Prepared, Error> {
        let layout = self.validate()?;
        let Some(test_source) = &self.test_source else {
            let (table, records) = match &self.record {
                Some(column) => self.source.load_records(&self.spec, column)?,
                None => {
                    let table = self.source.load(&self.spec)?;
                    let rows = table.rows();
                    (table, one_record(rows))
                }
            };
            let (series, spec) = match (&self.lags, &self.record) {
                (Some(l), None) => narx::lagged(&table, &self.spec, l)?,
                // Each record lagged on its own (no regressor reaches into another), end to end.
                (Some(l), Some(_)) => {
                    let mut parts = Vec::with_capacity(records.len());
                    let mut spec = self.spec.clone();
                    for r in &records {
                        let (part, lagged_spec) =
                            narx::lagged(&table.slice(r.clone()), &self.spec, l)?;
                        parts.push(part);
                        spec = lagged_spec;
                    }
                    (Table::concat(&parts), spec)
                }
                (None, _) => (table.clone(), self.spec.clone()),
            };
            let data = Dataset::build(&series, &spec)?;
            return Ok(Prepared {
                data,
                layout,
                table,
                records,
                series,
                test_table: None,
            });
        };
        // Two records: each lagged on its own (no regressor reaches across), then stacked.
        let plain = DatasetSpec {
            split: crate::data::Split::Interleaved,
            ..self.spec.clone()
        };
        let (table, test_table) = (self.source.load(&plain)?, test_source.load(&plain)?);
        let (train, test, spec) = match &self.lags {
            Some(l) => {
                let (train, spec) = narx::lagged(&table, &plain, l)?;
                (train, narx::lagged(&test_table, &plain, l)?.0, spec)
            }
            None => (table.clone(), test_table.clone(), plain),
        };
        let spec = DatasetSpec {
            split: crate::data::Split::Column,
            ..spec
        };
        let series = Table::stacked(&train, &test);
        let data = Dataset::build(&series, &spec)?;
        let rows = table.rows();
        Ok(Prepared {
            data,
            layout,
            table,
            records: one_record(rows),
            series,
            test_table: Some(test_table),
        })
    }

    /// Checks every setting that needs no data (network, swarm, BP, run control) and returns the
    /// network; cheap, so a caller can refuse a job before it creates a backend.
    pub fn validate(&self) -> Result<MlpLayout, Error> {
        let layout =
            net::layout(&self.layers, self.gain, self.output)?.with_numerics(self.numerics);
        if let Some(l) = &self.lags {
            l.validate()?;
        }
        let lagged_inputs = match &self.lags {
            Some(l) => l.regressors(&self.spec.inputs, &self.spec.outputs).len(),
            None => self.spec.inputs.len(),
        };
        let (n_in, n_out) = (lagged_inputs, self.spec.outputs.len());
        if layout.inputs() != n_in || layout.outputs() != n_out {
            let what = if self.lags.is_some() {
                "NARX regressors"
            } else {
                "input columns"
            };
            return Err(ConfigError::new(
                "layers",
                format!(
                    "{} has {} inputs and {} outputs but the data give {n_in} {what} and {n_out} output columns",
                    self.layers.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(","),
                    layout.inputs(),
                    layout.outputs()
                ),
            )
            .into());
        }
        self.pso.validate(layout.params())?;
        match self.method {
            Method::Pso => {}
            Method::Bp => self.bp.validate()?,
            Method::Lm => self.lm.validate(layout.params())?,
        }
        let c = &self.control;
        if self.method.is_gradient()
            && (c.checkpoint_every.is_some() || c.resume.is_some() || c.stop_after.is_some())
        {
            return Err(ConfigError::new(
                "checkpoint-every",
                "checkpoints, --resume and --stop-after are for PSO runs",
            )
            .into());
        }
        if self.fit != Fit::OneStep {
            let why = if self.lags.is_none() {
                Some("--fit simulation needs --lags (a time series)")
            } else if self.method != Method::Pso {
                Some("--fit simulation is for PSO: the gradient methods fit the one-step error")
            } else if self.numerics == Numerics::Fast {
                Some("--numerics fast is not implemented for --fit simulation (its kernels compute exact arithmetic on both backends); use --numerics exact")
            } else if self.test_source.is_none()
                && self.spec.split == crate::data::Split::Interleaved
            {
                Some("--fit simulation needs contiguous training rows: --split halves or column")
            } else {
                None
            };
            if let Some(why) = why {
                return Err(ConfigError::new("fit", why).into());
            }
        }
        if let Some(column) = &self.record {
            let why = if self.lags.is_none() {
                Some("--record separates the experiments of a time series: it needs --lags")
            } else if self.test_source.is_some() {
                Some("--record is for one file holding every record; with --test-data give the test rows in that file (--split column) instead")
            } else if self.spec.numeric_columns().contains(column) {
                Some("the record column cannot also be an input or output")
            } else {
                None
            };
            if let Some(why) = why {
                return Err(ConfigError::new("record", why).into());
            }
        }
        if self.init_from.is_some() && self.fit == Fit::OneStep {
            return Err(
                ConfigError::new("init-from", "a warm start is for --fit simulation").into(),
            );
        }
        if self.init_from_arx {
            let why = if self.fit == Fit::OneStep {
                Some("a warm start is for --fit simulation".to_string())
            } else if self.init_from.is_some() {
                Some("give --init-from or --init-from-arx, not both".to_string())
            } else if self.layers.len() != 3
                || self.layers[1] < self.layers[2]
                || self.output != OutputActivation::Linear
            {
                Some(format!(
                    "the ARX start needs one hidden layer at least as wide as the outputs and linear outputs, got {:?}",
                    self.layers
                ))
            } else {
                None
            };
            if let Some(why) = why {
                return Err(ConfigError::new("init-from-arx", why).into());
            }
        }
        if c.checkpoint_every == Some(0) || c.stop_after == Some(0) {
            return Err(ConfigError::new(
                "checkpoint-every",
                "--checkpoint-every and --stop-after need a positive number of iterations",
            )
            .into());
        }
        if c.stop_after.is_some() && c.checkpoint_dir.is_none() {
            return Err(ConfigError::new("stop-after", "needs a folder for its checkpoint").into());
        }
        Ok(layout)
    }

    /// Runs the job on `backend` to the end, reporting progress now and then (and where its
    /// swarm runs, when not where asked) to `observer`.
    pub fn run(
        &self,
        backend: &dyn Backend,
        observer: &mut dyn Observer,
    ) -> Result<TrainResult, Error> {
        match self.run_controlled(backend, observer)? {
            Outcome::Finished(r) => Ok(*r),
            // A pause at `stop_after` ends this call as a stop request does: nothing was wrong
            // with the input, and the checkpoint holds the rest.
            Outcome::Paused(_) => Err(Error::Stopped),
        }
    }

    /// Identifies the job's configuration and training data (checkpoints must match it).
    pub fn fingerprint(&self, train: &Samples) -> u32 {
        // Every setting that shapes the run, by name (JSON of the settings themselves, not their
        // debug text), then the training data's bits. The checkpoint's format version
        // (`optim::checkpoint`) covers what this hashes: a change here is a new format.
        let config = serde_json::json!({
            "dataset": &self.spec,
            "layers": &self.layers,
            "gain": self.gain,
            "output": net::output_activation_name(self.output),
            "method": self.method,
            "pso": &self.pso,
            "seed": self.seed,
            "lags": &self.lags,
            "numerics": self.numerics.name(),
            "fit": self.fit,
            "init_from": self.init_from.as_ref().map(|p| p.display().to_string()),
            "init_from_arx": self.init_from_arx,
        });
        let mut h = crc32fast::Hasher::new();
        h.update(config.to_string().as_bytes());
        h.update(bytemuck::cast_slice(&train.x));
        h.update(bytemuck::cast_slice(&train.y));
        h.finalize()
    }

    /// Runs the job under its [`RunControl`]: checkpoints, resume, time slices.
    pub fn run_controlled(
        &self,
        backend: &dyn Backend,
        observer: &mut dyn Observer,
    ) -> Result<Outcome<Box<TrainResult>>, Error> {
        let prepared = self.prepare_series()?;
        let simulation = self.simulation_objective(&prepared)?;
        let (data, layout) = (&prepared.data, &prepared.layout);
        let start = Instant::now();
        let trained = match self.method {
            Method::Pso => {
                match self.run_pso(backend, layout, &data.train, simulation.as_ref(), observer)? {
                    // A warm-started swarm's positions are offsets from the model it started from.
                    Outcome::Finished(done) => match &simulation {
                        Some(sim) => Optimised {
                            weights: sim.weights_of(&done.weights),
                            ..done
                        },
                        None => done,
                    },
                    Outcome::Paused(pause) => return Ok(Outcome::Paused(pause)),
                }
            }
            Method::Bp | Method::Lm => self.run_descent(backend, layout, &data.train, observer)?,
        };
        let wall = start.elapsed().as_secs_f64();
        Ok(Outcome::Finished(Box::new(
            self.result(backend, &prepared, trained, wall)?,
        )))
    }

    /// Runs PSO jobs that differ only in seed and swarm size (a sweep's cells of one network
    /// and data set) as batches ([`Backend::start_batch`]): on the GPU in shared dispatches. Each
    /// result equals the job's own run; the wall time is the batch's.
    pub fn run_batch(jobs: &[TrainJob], backend: &dyn Backend) -> Result<Vec<TrainResult>, Error> {
        let Some(first) = jobs.first() else {
            return Ok(Vec::new());
        };
        let same = |j: &TrainJob| {
            let mut a = j.clone();
            a.seed = first.seed;
            a.pso.particles = first.pso.particles;
            a == *first
        };
        if first.method != Method::Pso || !jobs.iter().all(same) {
            return Err(ConfigError::new(
                "sweep",
                "a batch needs PSO jobs that differ only in seed and swarm size",
            )
            .into());
        }
        // The jobs share data and network: load and check them once, each swarm size apart.
        let p0 = first.prepare_series()?;
        for j in jobs {
            j.pso.validate(p0.layout.params())?;
        }
        let params: Vec<_> = jobs.iter().map(|j| j.pso.swarm_params(j.seed)).collect();
        let start = Instant::now();
        let objective = Objective::network(&p0.layout, &p0.data.train);
        let total = jobs.iter().map(|j| j.pso.iterations).max().unwrap_or(0);
        let driver = Driver::new(
            Schedule::every(total, Self::REPORT_EVERY),
            &first.control.stop,
        );
        let mut runs = Vec::with_capacity(params.len());
        for group in params.chunks(backend.max_batch().max(1)) {
            let mut batch = backend.start_batch(objective.clone(), group)?;
            runs.extend(driver.run_batch(&mut *batch, &mut |_| {})?);
        }
        let wall = start.elapsed().as_secs_f64();
        jobs.iter()
            .zip(runs)
            .map(|(job, (history, state))| {
                let p = &p0;
                let trained = Optimised {
                    weights: state.gbest_position(p.layout.params()).to_vec(),
                    evaluations: job.pso.particles as u64 * (state.iteration as u64 + 1),
                    convergence: history,
                    halt: None,
                    notice: None,
                };
                job.result(backend, p, trained, wall)
            })
            .collect()
    }

    /// The model, metrics and summary of trained `weights`.
    fn result(
        &self,
        backend: &dyn Backend,
        prepared: &Prepared,
        trained: Optimised,
        wall: f64,
    ) -> Result<TrainResult, Error> {
        let Optimised {
            weights,
            convergence,
            evaluations,
            halt,
            notice,
        } = trained;
        let Prepared { data, layout, .. } = prepared;
        // After a divergence the kept weights are the best epoch's, not the last one's.
        let final_e_t = if halt.as_ref().is_some_and(Halt::is_divergence) {
            convergence.iter().copied().fold(f64::INFINITY, f64::min)
        } else {
            *convergence.last().unwrap_or(&f64::NAN)
        };
        let iterations = (convergence.len() - 1) as u32;
        let forward_passes = evaluations * data.train.len as u64;
        let part = |s: &Samples| part_metrics(layout, &weights, s, &data.outputs);
        let output_activation = net::output_activation_name(self.output).to_string();
        let summary = Summary {
            psonn_version: env!("CARGO_PKG_VERSION").to_string(),
            method: self.method,
            halt,
            notice,
            seed: self.seed,
            backend: backend.info().for_numerics(self.numerics),
            gpu_kernel: match self.method {
                Method::Pso => backend.eval_kernel(layout, self.pso.particles, data.train.len),
                Method::Bp | Method::Lm => None,
            },
            data_source: data.source.clone(),
            inputs: data.inputs.clone(),
            outputs: data.outputs.clone(),
            layers: self.layers.clone(),
            params: layout.params(),
            final_e_t,
            iterations,
            evaluations,
            forward_passes,
            wall_time_s: wall,
            forward_passes_per_s: forward_passes as f64 / wall.max(1e-9),
            train: part(&data.train),
            test: (data.test.len > 0).then(|| part(&data.test)),
            narx: None,
            config: ConfigRecord {
                gain: self.gain,
                output_activation: output_activation.clone(),
                numerics: self.numerics.name().to_string(),
                dataset: self.spec.clone(),
                pso: self.pso.clone(),
                bp: (self.method == Method::Bp).then(|| self.bp.clone()),
                lm: (self.method == Method::Lm).then(|| self.lm.clone()),
                fit: self.fit,
            },
        };
        let (narx, free_run) = match &self.lags {
            Some(lags) => {
                let (report, trace) = self.narx_report(backend, prepared, lags, &weights)?;
                (Some(report), Some(trace))
            }
            None => (None, None),
        };
        let summary = Summary { narx, ..summary };
        let model = self.model(data, weights);
        Ok(TrainResult {
            model,
            convergence,
            summary,
            free_run,
        })
    }

    /// The NARX fits (one step and free run) of the network and of ARX on the test rows.
    fn narx_report(
        &self,
        backend: &dyn Backend,
        prepared: &Prepared,
        lags: &Lags,
        weights: &[f32],
    ) -> Result<(NarxReport, FreeRunTrace), Error> {
        let Prepared {
            data,
            layout,
            table,
            series,
            test_table,
            ..
        } = prepared;
        // A separate test record is simulated on its own, from its own first measured outputs,
        // and scored whole; otherwise the record runs from its start and its test rows score.
        let (table, records, score) = match test_table {
            Some(test) => (
                test,
                one_record(test.rows()),
                vec![true; test.rows() - lags.start()],
            ),
            None => {
                let is_train = crate::data::dataset::split_rows(series, self.spec.split)?;
                let score = is_train.iter().map(|t| !t).collect();
                (table, prepared.records.clone(), score)
            }
        };
        let arx = arx_of(data)?;
        let (oe_layout, oe_weights) = self.output_error(backend, prepared, &arx)?;
        let oe = NetPredictor {
            layout: &oe_layout,
            weights: &oe_weights,
        };
        let net = NetPredictor { layout, weights };
        let series = narx::Series {
            table,
            spec: &self.spec,
            lags,
            inputs: &data.inputs,
            outputs: &data.outputs,
        };
        let net_runs = RecordPredictions::of(&net, &series, &records);
        let arx_runs = RecordPredictions::of(&arx, &series, &records);
        let oe_runs = RecordPredictions::of(&oe, &series, &records);
        let scored: Vec<usize> = (0..score.len()).filter(|&k| score[k]).collect();
        let trace = FreeRunTrace {
            outputs: self.spec.outputs.clone(),
            steps: scored.iter().map(|&k| net_runs.rows[k]).collect(),
            measured: scored.iter().map(|&k| net_runs.truth[k].clone()).collect(),
            network: scored.iter().map(|&k| net_runs.free[k].clone()).collect(),
            arx: scored.iter().map(|&k| arx_runs.free[k].clone()).collect(),
            oe: scored.iter().map(|&k| oe_runs.free[k].clone()).collect(),
        };
        Ok((
            NarxReport {
                lags: *lags,
                network: net_runs.score(&data.outputs, &score),
                arx: arx_runs.score(&data.outputs, &score),
                oe: oe_runs.score(&data.outputs, &score),
            },
            trace,
        ))
    }

    /// `model.json` of trained `weights`.
    fn model(&self, data: &Dataset, weights: Vec<f32>) -> Model {
        Model {
            format: MODEL_FORMAT.to_string(),
            method: self.method.name().to_string(),
            layers: self.layers.clone(),
            gain: self.gain,
            output_activation: net::output_activation_name(self.output).to_string(),
            numerics: self.numerics.name().to_string(),
            inputs: data.inputs.clone(),
            outputs: data.outputs.clone(),
            weights,
            narx: self.lags.map(|lags| NarxSpec {
                lags,
                inputs: self.spec.inputs.clone(),
            }),
        }
    }

    /// The simulation error over the training rows' windows, for `--fit simulation`.
    fn simulation_objective(
        &self,
        prepared: &Prepared,
    ) -> Result<Option<SimulationObjective>, Error> {
        let Fit::Simulation { horizon } = self.fit else {
            return Ok(None);
        };
        let (data, layout) = (&prepared.data, &prepared.layout);
        let objective = self.simulation_of(prepared, layout, horizon)?;
        if self.init_from_arx {
            return Ok(Some(objective.around(arx_of(data)?.as_network(layout))));
        }
        let Some(path) = &self.init_from else {
            return Ok(Some(objective));
        };
        let (model, _) = Model::load(path)?;
        // Ranges read back from JSON may differ in the last digit: the same to 1e-12.
        let same = |a: &[Column], b: &[Column]| {
            let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1.0);
            a.len() == b.len()
                && a.iter().zip(b).all(|(a, b)| {
                    a.name == b.name
                        && close(a.range.min, b.range.min)
                        && close(a.range.max, b.range.max)
                })
        };
        if model.layers != self.layers
            || !same(&model.inputs, &data.inputs)
            || !same(&model.outputs, &data.outputs)
        {
            return Err(ConfigError::new(
                "init-from",
                format!(
                    "{} is a model of other layers, columns or ranges than this job's (layers {:?} against {:?}); train the start model on the same data and ranges",
                    path.display(),
                    model.layers,
                    self.layers
                ),
            )
            .into());
        }
        Ok(Some(objective.around(model.weights)))
    }

    /// The output-error baseline: ARX's coefficients refined by PSO on the simulation error over
    /// the training windows (the job's horizon under `--fit simulation`, else whole segments):
    /// Clerc–Kennedy constriction, [`OE_SWARM`] particles and iterations, starting within
    /// ±[`OE_SPREAD`] of ARX, the job's seed, on the CPU backend (deterministic, and a small
    /// problem). Returns the linear network and its weights.
    fn output_error(
        &self,
        backend: &dyn Backend,
        prepared: &Prepared,
        arx: &Arx,
    ) -> Result<(MlpLayout, Vec<f32>), Error> {
        let data = &prepared.data;
        let layout = net::layout(
            &[data.inputs.len(), data.outputs.len()],
            1.0,
            OutputActivation::Linear,
        )?;
        let horizon = match self.fit {
            Fit::Simulation { horizon } => horizon,
            Fit::OneStep => None,
        };
        let simulation = self
            .simulation_of(prepared, &layout, horizon)?
            .around(arx.as_weights());
        let chi = crate::optim::pso::constriction_factor(2.05, 2.05);
        let cfg = PsoConfig {
            particles: OE_SWARM.0,
            iterations: OE_SWARM.1,
            inertia: crate::optim::InertiaConfig::Constriction { chi },
            c1: 2.05,
            c2: 2.05,
            init_range: (-OE_SPREAD, OE_SPREAD),
            ..PsoConfig::default()
        };
        // On the host, with the run's own threads (a service worker's share, `--threads`).
        let swarm = backend.host()?.start_swarm(SwarmJob {
            objective: Objective::simulation(simulation.problem()),
            params: cfg.swarm_params(self.seed),
            resume: None,
        })?;
        // Through the driver, so a stopped job stops here too.
        let driver = Driver::new(
            Schedule::every(cfg.iterations, Self::REPORT_EVERY),
            &self.control.stop,
        );
        let (ended, _, state) = driver.run_swarm(swarm, Vec::new(), &mut |_: Progress| {}, None)?;
        if !ended.is_finished() {
            return Err(Error::Stopped);
        }
        let weights = simulation.weights_of(state.gbest_position(layout.params()));
        Ok((layout, weights))
    }

    /// A NARX simulation objective of `layout` over the training windows of `horizon` steps.
    fn simulation_of(
        &self,
        prepared: &Prepared,
        layout: &MlpLayout,
        horizon: Option<usize>,
    ) -> Result<SimulationObjective, Error> {
        let Prepared {
            data,
            table,
            records,
            series,
            test_table,
            ..
        } = prepared;
        let separate_test = test_table.is_some();
        let Some(lags) = self.lags else {
            return Err(ConfigError::new("fit", "a simulation needs --lags").into());
        };
        // Rows of the lagged series are each record's time steps from `lags.start()` on; with a
        // separate test record, the whole training record trains. A record's first steps never
        // train, so no window reaches across a record boundary.
        let start = lags.start();
        let mut train = vec![false; table.rows()];
        if separate_test {
            train[start..].fill(true);
        } else {
            let lagged_train = crate::data::dataset::split_rows(series, self.spec.split)?;
            let mut lagged = lagged_train.iter();
            for r in records {
                for (t, &is_train) in train[r.start + start..r.end].iter_mut().zip(&mut lagged) {
                    *t = is_train;
                }
            }
        }
        let column = |name: &str| table.column(name).unwrap_or(&[]);
        let u: Vec<&[f64]> = self.spec.inputs.iter().map(|n| column(n)).collect();
        let y: Vec<&[f64]> = self.spec.outputs.iter().map(|n| column(n)).collect();
        // Each base input's range is its first regressor's (lagged columns keep their base's).
        let inputs: Vec<Column> = (0..u.len())
            .map(|i| data.inputs[i * lags.inputs].clone())
            .collect();
        Ok(SimulationObjective::new(
            layout,
            lags,
            (&u, &inputs),
            (&y, &data.outputs),
            simulation::windows(&train, start, horizon),
        ))
    }

    /// Iterations per backend call: often enough for a live progress bar and the target check.
    const REPORT_EVERY: u32 = 50;

    /// The PSO-NN run, or the iteration where it stopped early (`stop_after`) leaving a
    /// checkpoint.
    fn run_pso(
        &self,
        backend: &dyn Backend,
        layout: &MlpLayout,
        train: &Samples,
        simulation: Option<&SimulationObjective>,
        observer: &mut dyn Observer,
    ) -> Result<Outcome<Optimised>, Error> {
        let params = self.pso.swarm_params(self.seed);
        let fingerprint = self.fingerprint(train);
        let (resume, history) = match &self.control.resume {
            Some(dir) => {
                let c = Checkpoint::read(&dir.join(crate::optim::checkpoint::FILE), fingerprint)?;
                (Some(c.state), c.history)
            }
            None => (None, Vec::new()),
        };
        let objective = match simulation {
            Some(sim) => Objective::simulation(sim.problem()),
            None => Objective::network(layout, train),
        };
        let swarm = backend.start_swarm(SwarmJob {
            objective,
            params,
            resume,
        })?;
        let notice = swarm.notice();
        let schedule = Schedule {
            checkpoint_every: self.control.checkpoint_every,
            stop_after: self.control.stop_after,
            ..Schedule::every(self.pso.iterations, Self::REPORT_EVERY)
        };
        let mut saver = self
            .control
            .checkpoint_dir
            .clone()
            .map(|dir| CheckpointFile { dir, fingerprint });
        let driver = Driver::new(schedule, &self.control.stop);
        let checkpointer = saver.as_mut().map(|s| s as &mut dyn Checkpointer);
        let (ended, history, state) = driver.run_swarm(swarm, history, observer, checkpointer)?;
        Ok(ended.map(|()| Optimised {
            weights: state.gbest_position(layout.params()).to_vec(),
            convergence: history,
            evaluations: self.pso.particles as u64 * (state.iteration as u64 + 1),
            halt: None,
            notice,
        }))
    }

    /// BP-NN or LM-NN from the initial swarm's best particle, through the run driver.
    fn run_descent(
        &self,
        backend: &dyn Backend,
        layout: &MlpLayout,
        train: &Samples,
        observer: &mut dyn Observer,
    ) -> Result<Optimised, Error> {
        let init = initial_best(backend, layout, train, &self.pso, self.seed)?;
        let (mut descent, epochs): (Box<dyn Descent>, u32) = match self.method {
            Method::Lm => (
                Box::new(Lm::new(layout, train, &init, &self.lm)),
                self.lm.epochs,
            ),
            _ => (
                Box::new(Bp::new(layout, train, &init, &self.bp)),
                self.bp.epochs,
            ),
        };
        let driver = Driver::new(
            Schedule::every(epochs, Self::REPORT_EVERY),
            &self.control.stop,
        );
        let (convergence, halt) = driver.run_descent(&mut *descent, observer)?;
        Ok(Optimised {
            weights: descent.weights(),
            convergence,
            evaluations: descent.evaluations(),
            halt,
            notice: None,
        })
    }
}

/// The best particle of the initial swarm of a PSO run from `seed`: the paper's protocol starts
/// BP-NN from the same initial weights as PSO-NN, so both curves start at the same E_T.
pub fn initial_best(
    backend: &dyn Backend,
    layout: &MlpLayout,
    train: &Samples,
    pso: &PsoConfig,
    seed: u64,
) -> Result<Vec<f32>, Error> {
    let mut swarm = backend.start_swarm(SwarmJob {
        objective: Objective::network(layout, train),
        params: pso.swarm_params(seed),
        resume: None,
    })?;
    Ok(swarm.state()?.gbest_position(layout.params()).to_vec())
}

/// E_T, MSE and CR per output of `weights` on `samples`.
fn part_metrics(
    layout: &MlpLayout,
    weights: &[f32],
    samples: &Samples,
    outputs: &[Column],
) -> PartMetrics {
    let blocks = crate::backend::cpu::blocks(layout, samples);
    let pred = psonn_fallback::mlp_eval::predict(layout, weights, &blocks);
    let m = Metrics::of(&pred, &samples.y, layout.outputs());
    PartMetrics {
        samples: samples.len,
        e_t: m.e_t,
        outputs: outputs
            .iter()
            .zip(m.mse.iter().zip(&m.correction_rate))
            .map(|(c, (&mse, &cr))| OutputMetrics {
                output: c.name.clone(),
                mse,
                correction_rate: cr,
            })
            .collect(),
    }
}

/// A training's checkpoint file in its folder.
struct CheckpointFile {
    dir: PathBuf,
    fingerprint: u32,
}

impl Checkpointer for CheckpointFile {
    fn save(
        &mut self,
        mut states: Vec<SwarmState>,
        histories: &[Vec<f64>],
    ) -> Result<PathBuf, Error> {
        crate::report::output::create_dir(&self.dir)?;
        let path = self.dir.join(crate::optim::checkpoint::FILE);
        Checkpoint {
            fingerprint: self.fingerprint,
            state: states.swap_remove(0),
            history: histories.first().cloned().unwrap_or_default(),
        }
        .write(&path)?;
        Ok(path)
    }
}
