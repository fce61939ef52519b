//! The train job: data → model (a network, a NARX network with or without a linear path, a
//! neural state-space model) → PSO, BP, LM or PSO–LM → model, convergence and summary. The
//! CLI, Python and the service all run jobs through here, so they share one validation.
//!
//! One file a part: where the samples come from (`source`), loading and checking them
//! (`prepare`), the optimisers' runs (`methods`), the NARX baselines and simulation objective
//! (`narx_fit`), the state-space model's run (`state_space_fit`), the held-out selection of
//! an epoch or iteration (`selection`), and the model, metrics and summary written at the end
//! (`result`).

mod method;
mod methods;
mod narx_fit;
mod prepare;
mod result;
mod selection;
mod series_batch;
mod source;
mod state_space_fit;
mod swarm_run;

use std::path::PathBuf;
use std::time::Instant;

use crate::backend::{Backend, Objective};
use crate::data::{Dataset, DatasetSpec, Samples, Table};
use crate::error::{ConfigError, Error};
use crate::identification::model_kind::ModelKind;
use crate::identification::narx::Lags;
use crate::identification::simulation::Fit;
use crate::net::{self, MlpLayout, Numerics, OutputActivation};
use crate::optim::driver::{Driver, Observer, Schedule};
use crate::optim::outcome::Outcome;
use crate::optim::stop::StopSignal;
use crate::optim::{BpConfig, EarlyStopping, Halt, LmConfig, PolishConfig, PsoConfig};
use crate::plants::hydraulic::datasets::{self, Builtin};

pub use crate::optim::driver::Progress;
pub use method::{Gradient, Method, MethodSpec, Solver};
pub use methods::initial_best;
pub use narx_fit::LinearBaselines;
pub(crate) use narx_fit::OE_SWARM;
pub use result::{ConfigRecord, FreeRunTrace, OutputMetrics, PartMetrics, Summary, TrainResult};
pub use source::DataSource;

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
    /// PSO, BP, LM or PSO–LM.
    pub method: Method,
    /// The swarm (for BP-NN and LM-NN: the initial swarm whose best particle is their starting
    /// point).
    pub pso: PsoConfig,
    /// BP-NN settings.
    pub bp: BpConfig,
    /// LM-NN settings (PSO–LM's polish steps too).
    pub lm: LmConfig,
    /// PSO–LM: when and how much the swarm is polished.
    pub polish: PolishConfig,
    /// BP-NN and LM-NN: hold out the latest training samples and stop when their E_T stops
    /// falling (`None`: fit every training sample for every epoch).
    pub early_stopping: Option<EarlyStopping>,
    /// Seed of every random number.
    pub seed: u64,
    /// NARX regressors from past inputs and outputs (time series in file order).
    pub lags: Option<Lags>,
    /// A numeric column that numbers the records (experiments) of a file holding several: lags,
    /// windows and simulations stay inside a record, each simulated from its own start.
    pub record: Option<String>,
    /// One-step or simulation error (NARX PSO runs).
    pub fit: Fit,
    /// What is fitted (`--model`): the network of `layers`; that network beside a linear path
    /// (started at the least-squares ARX model with the network's output at zero, fitted by PSO
    /// through the simulation kernel, `--fit one-step` as windows of one step); or a neural
    /// state-space model, whose encoder's lags are `lags` (`layers` unused).
    pub model: ModelKind,
    /// With a simulation fit: start the swarm around this model's weights (`model.json` of a
    /// run on the same columns and ranges), `pso.init_range` being the spread.
    pub init_from: Option<PathBuf>,
    /// With a simulation fit: start the swarm around a network that reproduces the job's ARX
    /// model (see [`crate::identification::narx::Arx::as_network`]), `pso.init_range` being the spread.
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
    /// The records of `table` (row ranges; one, the whole table, without `--record`; a
    /// time series split in halves is cut into two there).
    records: Vec<std::ops::Range<usize>>,
    /// Which rows of `series` train: the job's split, or the labels the preparation gave them.
    split: crate::data::Split,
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
    /// With early stopping: the epoch whose weights are kept.
    kept_epoch: Option<u32>,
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
            polish: PolishConfig::defaults(false),
            early_stopping: None,
            seed,
            lags: None,
            record: None,
            fit: Fit::OneStep,
            model: ModelKind::Net,
            init_from: None,
            init_from_arx: false,
            control: RunControl::default(),
        }
    }

    /// Early stopping unless asked otherwise: on for LM-NN on a time series (NARX: LM fits the
    /// estimation data far past where it stops generalising), off elsewhere (the paper's
    /// protocol trains on every training sample; BP's small noisy epochs need a patience of
    /// their own, `--patience`, when asked for).
    pub fn default_early_stopping(method: Method, lags: bool) -> Option<EarlyStopping> {
        (method.gradient() == Some(Gradient::Lm) && lags).then_some(EarlyStopping::NARX)
    }

    /// LM's gradient threshold unless one is given: PSO–LM's polishes have their own
    /// ([`PolishConfig::default_min_gradient`], by the error fitted), every other LM trainlm's.
    pub fn default_min_gradient(method: Method, simulation: bool) -> f64 {
        if method.polishes() {
            PolishConfig::default_min_gradient(simulation)
        } else {
            LmConfig::default().min_gradient
        }
    }

    /// The iteration (epoch) limit of the job's method.
    pub fn iterations(&self) -> u32 {
        match self.method.gradient() {
            None => self.pso.iterations,
            Some(Gradient::Bp) => self.bp.epochs,
            Some(Gradient::Lm) => self.lm.epochs,
        }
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
        let mut config = serde_json::json!({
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
        // The model as model.json records it, so a checkpoint of one kind never resumes another.
        if let Some(ss) = self.model.state_space() {
            config["state_space"] = serde_json::json!(ss);
        }
        if self.model.has_linear_path() {
            config["linear_path"] = serde_json::json!(true);
        }
        if self.method.polishes() {
            config["polish"] = serde_json::json!(&self.polish);
            config["lm"] = serde_json::json!(&self.lm);
        }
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
        if let ModelKind::StateSpace(_) = self.model {
            return self.run_state_space(backend, &prepared, observer);
        }
        let simulation = self.simulation_objective(&prepared)?;
        let (data, layout) = (&prepared.data, &prepared.layout);
        let start = Instant::now();
        let trained = match self.method.gradient() {
            None => {
                match self.run_pso(
                    backend,
                    layout,
                    &data.train,
                    (simulation.as_ref(), None, None),
                    observer,
                )? {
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
            Some(_) => self.run_descent(backend, &prepared, observer)?,
        };
        let wall = start.elapsed().as_secs_f64();
        Ok(Outcome::Finished(Box::new(self.result(
            backend,
            &prepared,
            (trained, self.fitted()),
            wall,
        )?)))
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
        if !first.method.is_plain_swarm() || !jobs.iter().all(same) {
            return Err(ConfigError::new(
                "sweep",
                "a batch needs swarm jobs (pso or clpso) that differ only in seed and swarm size",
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
                    kept_epoch: None,
                };
                job.result(backend, p, (trained, result::Fitted::Network), wall)
            })
            .collect()
    }

    /// What a network job's result describes: the network, or with a linear path beside it.
    fn fitted(&self) -> result::Fitted<'static> {
        if self.model.has_linear_path() {
            result::Fitted::LinearPath
        } else {
            result::Fitted::Network
        }
    }

    /// Iterations per backend call: often enough for a live progress bar and the target check.
    const REPORT_EVERY: u32 = 50;
}
