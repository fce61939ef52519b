//! The flags of `psonn train` and the job they describe. The CLI, the service (a request's
//! fields are these flags) and the Python package (keywords) all parse a training through
//! [`TrainArgs`], so a bad value is refused with one message everywhere.

// The fields' doc comments are the CLI's help text: their `[...]` are optional parts of a
// value (`NU,NY[,NK]`), not links.
#![allow(rustdoc::broken_intra_doc_links)]

use std::path::PathBuf;

use clap::Args;

use crate::data::normalise::parse_named_range;
use crate::data::{DatasetSpec, Split};
use crate::identification::model_kind::{ModelKind, ModelName};
use crate::identification::narx::Lags;
use crate::identification::simulation::Fit;
use crate::jobs::train::{DataSource, Method, RunControl, TrainJob};
use crate::optim::pso::{parse_interval, velocity_rule, WallsConfig};
use crate::optim::stop::StopSignal;
use crate::optim::{
    BpConfig, BpMode, BpStep, EarlyStopping, LmConfig, PolishConfig, PsoConfig, TopologyConfig,
};
use crate::plants::hydraulic::datasets::{self, Builtin};
use crate::{net, ConfigError, Error};

use super::CommonArgs;

/// Flags of `psonn train`. Defaults are the paper's (2-20-2, 45 particles, 5000 iterations,
/// c1 = c2 = 2, initial weights in [−1, 1]).
#[derive(Args, Debug)]
pub struct TrainArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// CSV file with a header; without it a built-in data set is used.
    #[arg(long, value_name = "FILE")]
    pub data: Option<PathBuf>,
    /// A separate test record with the same columns: every row of --data then trains and
    /// every row of this file tests (--split is not used); with --lags it is simulated from its
    /// own first measured outputs.
    #[arg(long, value_name = "FILE", requires = "data")]
    pub test_data: Option<PathBuf>,
    /// What summary.json and messages call the --data file (default: its path).
    #[arg(long, value_name = "NAME", requires = "data")]
    pub data_name: Option<String>,
    /// The built-in data set used without --data: arbitrary (120 samples) or circle (240).
    #[arg(long, default_value = "arbitrary")]
    pub dataset: String,
    /// Input columns by name (default with the built-in data: theta2_ref,l2_ref).
    #[arg(long, value_delimiter = ',', value_name = "A,B")]
    pub inputs: Vec<String>,
    /// Output columns by name (default with the built-in data: theta2,l2).
    #[arg(long, value_delimiter = ',', value_name = "C,D")]
    pub outputs: Vec<String>,
    /// Fixed normalisation range of a column, eq. (8); repeatable. Unset columns use the
    /// training data's min and max.
    #[arg(long = "range", value_name = "NAME=MIN:MAX")]
    pub ranges: Vec<String>,
    /// interleaved (even rows train), halves (first half trains) or column (a `split` column
    /// says train/test). Default interleaved, and halves for a simulation fit (its training
    /// rows must be contiguous: the record's first half trains).
    #[arg(long)]
    pub split: Option<String>,
    /// Layer sizes, inputs first (default: the columns' inputs, 20, the outputs; with --lags the
    /// regressors first; the built-in data's 2,20,2).
    #[arg(long)]
    pub layers: Option<String>,
    /// Sigmoid gain λ of eq. (3).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub gain: f32,
    /// Output layer: linear (eq. 4) or sigmoid.
    #[arg(long, default_value = "linear")]
    pub output_activation: String,
    /// Arithmetic of the evaluation: exact (bit-identical CPU and lavapipe; the reference) or
    /// fast (fused multiply-adds: faster, within a stated bound of exact, still deterministic).
    #[arg(long, default_value = "exact")]
    pub numerics: String,
    /// pso (PSO-NN), bp (BP-NN), lm (Levenberg–Marquardt, LM-NN), pso-lm (PSO whose best
    /// particles LM polishes every --polish-every iterations) or clpso (comprehensive learning
    /// PSO, Liang et al. 2006: --velocity comprehensive[:GAP]); bp and lm start from the
    /// initial swarm's best particle.
    #[arg(long, default_value = "pso")]
    pub method: String,
    /// pso-lm: iterations between polishes, the run ending with one more (default 250; with
    /// --fit simulation 1000).
    #[arg(long, value_name = "K")]
    pub polish_every: Option<u32>,
    /// pso-lm: personal bests polished each time, the global best first (default 5; with --fit
    /// simulation 2).
    #[arg(long, value_name = "M")]
    pub polish_particles: Option<usize>,
    /// pso-lm: LM epochs per polished particle, each polish from --mu (default 250; with
    /// --fit simulation 500).
    #[arg(long, value_name = "STEPS")]
    pub polish_steps: Option<u32>,
    /// bp and lm: hold out this fraction of the training samples (the latest) and keep the
    /// weights of the epoch where their error was lowest (a time series: the held-out segment's
    /// simulation error); --model ss with pso: keep the global best (checked every 50
    /// iterations) that simulates them best; 0 turns it off (default: 0.15 for lm with --lags,
    /// off otherwise).
    #[arg(long, value_name = "FRACTION")]
    pub validation_split: Option<f64>,
    /// bp and lm with early stopping: epochs without a lower held-out error before the run stops
    /// (default 6).
    #[arg(long, value_name = "EPOCHS")]
    pub patience: Option<u32>,
    /// Swarm size (for bp and lm: the initial swarm they start from); default 45, the paper's,
    /// and 200 for --model ss fitted by the swarm (docs/simulation.md's settings).
    #[arg(long)]
    pub particles: Option<usize>,
    /// PSO iterations, BP or LM epochs; default 5000, and 20000 for --model ss fitted by the
    /// swarm.
    #[arg(long)]
    pub iterations: Option<u32>,
    /// Inertia weight: W (constant) or START:END (linearly decreasing); default 0.9:0.4.
    #[arg(long)]
    pub inertia: Option<String>,
    /// Velocity rule: inertia (eq. 1 with --inertia), constriction (Clerc & Kennedy's χ from
    /// c1 + c2 > 4, in place of the inertia weight) or competitive[:PHI] (Cheng & Jin's
    /// competitive swarm: random pairs, losers learn from winners and, with PHI (default 0.1),
    /// from the mean position) or comprehensive[:GAP] (Liang et al.'s CLPSO: each dimension
    /// learns from its own exemplar's personal best, exemplars drawn again after GAP, default 7,
    /// iterations without a better personal best; --inertia and --c1 (default 1.49445) apply,
    /// --c2 does not). Default inertia; constriction for --model ss fitted by the swarm;
    /// comprehensive for --method clpso.
    #[arg(long)]
    pub velocity: Option<String>,
    /// Cognitive acceleration c1 (default 2; 2.05 with --velocity constriction; 1.49445, the
    /// exemplar's pull, with --velocity comprehensive).
    #[arg(long, allow_negative_numbers = true)]
    pub c1: Option<f32>,
    /// Social acceleration c2 (default 2; 2.05 with --velocity constriction).
    #[arg(long, allow_negative_numbers = true)]
    pub c2: Option<f32>,
    /// Velocity clamp per dimension.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pub v_max: f32,
    /// Position bounds LO:HI (none by default).
    #[arg(long, value_name = "LO:HI")]
    pub bounds: Option<String>,
    /// With --bounds, what a bound does to a particle that would pass it: absorb (it stops
    /// there and loses that velocity component), clamp (it stops there and keeps its velocity:
    /// pyswarms' bh_strategy nearest) or periodic (it comes back in from the other side).
    #[arg(long, default_value = "absorb")]
    pub walls: String,
    /// Initial positions uniform in LO:HI (default -1:1; with --model ss or narx-linear, offsets
    /// from the ARX start, -0.01:0.01).
    #[arg(long, value_name = "LO:HI", allow_hyphen_values = true)]
    pub init_range: Option<String>,
    /// Initial velocities uniform in LO:HI per dimension (default 0:0, the paper's: at rest).
    #[arg(long, value_name = "LO:HI", allow_hyphen_values = true)]
    pub init_velocity: Option<String>,
    /// global (gbest), ring or von-neumann (lbest), random (3 informants, re-drawn when the
    /// global best stalls: SPSO 2011), dms[:GROUP:REGROUP] (dynamic multi-swarm, default 3:5) or
    /// nearest[:K[:P]] (the K nearest particles by the P-norm distance, itself included,
    /// default 3:2: pyswarms' LocalBestPSO).
    #[arg(long, default_value = "global")]
    pub topology: String,
    /// Neighbours on each side for --topology ring.
    #[arg(long, default_value_t = 1)]
    pub ring_radius: u32,
    /// Stop once the training E_T is at or below this.
    #[arg(long, allow_negative_numbers = true)]
    pub target_error: Option<f32>,
    /// With --lags: fit the one-step-ahead error (measured past outputs in the regressors) or
    /// the simulation error (the model fed its own past outputs), PSO and LM (default:
    /// one-step for --model net, simulation for --model ss).
    #[arg(long)]
    pub fit: Option<String>,
    /// With --fit simulation: steps per window, each started from the measured outputs before
    /// it (multiple shooting); without it, whole training segments.
    #[arg(long, value_name = "H")]
    pub horizon: Option<usize>,
    /// With --fit simulation: start the swarm around this model.json's weights (a run on the
    /// same columns and ranges, e.g. the one-step fit); --init-range is then the spread.
    #[arg(long, value_name = "MODEL")]
    pub init_from: Option<PathBuf>,
    /// With --fit simulation: start the swarm around a network that reproduces the ARX model of
    /// the same regressors (one hidden layer, linear outputs); --init-range is the spread.
    #[arg(long)]
    pub init_from_arx: bool,
    /// The model: net (a feed-forward network of --layers; NARX with --lags), narx-linear (a
    /// NARX network of --layers beside a linear path, ŷ = ARX part + network, started at the
    /// least-squares ARX model with the network's output at zero, fitted by PSO) or ss (a neural
    /// state-space model of a time series: x(t+1) = A x + B u + f(x, u), y = C x + g(x), its
    /// initial state encoded from the past N inputs and outputs of --lags N,N, started from the
    /// realisation of the ARX model of those lags and fitted by PSO, LM or PSO–LM on the
    /// simulation error).
    #[arg(long, default_value = "net")]
    pub model: String,
    /// --model ss: states (default: outputs × N, the ARX realisation's; more start at zero).
    #[arg(long, value_name = "NX")]
    pub states: Option<usize>,
    /// --model ss: sigmoid neurons of f and of g (default 10).
    #[arg(long, value_name = "H")]
    pub hidden: Option<usize>,
    /// NARX regressors for a recorded time series (rows in time order): NU,NY[,NK] uses
    /// u(t−NK … t−NK−NU+1) and y(t−1 … t−NY), NK = 1 by default; --layers' first size must be
    /// NU·inputs + NY·outputs.
    #[arg(long, value_name = "NU,NY[,NK]")]
    pub lags: Option<String>,
    /// With --lags, for a file holding several experiments: the numeric column that numbers
    /// them. Lags, simulation windows and free runs stay inside a record, each record simulated
    /// from its own first measured outputs. With --test-data it numbers the records of --data
    /// (the test file is one record).
    #[arg(long, value_name = "COLUMN")]
    pub record: Option<String>,
    /// Write the swarm state to DIR/checkpoint.bin every N iterations (PSO).
    #[arg(long, value_name = "N")]
    pub checkpoint_every: Option<u32>,
    /// Continue the run whose checkpoint is in DIR (same flags; --out defaults to DIR); ends
    /// bit-identical to an uninterrupted run.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Stop after N more iterations, leaving a checkpoint (a time slice on a cluster).
    #[arg(long, value_name = "N")]
    pub stop_after: Option<u32>,
    /// BP learning rate η on the gradient of the mean error E_T / N (with --bp-step adaptive:
    /// the starting rate).
    #[arg(long, default_value_t = crate::optim::bp::DEFAULT_LEARNING_RATE, allow_negative_numbers = true)]
    pub learning_rate: f64,
    /// BP momentum α.
    #[arg(long, default_value_t = 0.9, allow_negative_numbers = true)]
    pub momentum: f64,
    /// BP updates: batch or online (per sample).
    #[arg(long, default_value = "batch")]
    pub bp_mode: String,
    /// BP rate: adaptive (bold driver: grows after a better epoch, halves and undoes a worse
    /// one) or fixed (under the divergence guard).
    #[arg(long, default_value = "adaptive")]
    pub bp_step: String,
    /// LM's initial damping μ.
    #[arg(long, default_value_t = 1e-3, allow_negative_numbers = true)]
    pub mu: f64,
    /// LM ends when μ passes this without a lower E_T.
    #[arg(long, default_value_t = 1e10, allow_negative_numbers = true)]
    pub mu_max: f64,
    /// LM ends when the gradient's norm ‖∇E_T‖ / N falls below this (default 1e-7; pso-lm's
    /// polishes of a static error 0: they end at μ's ceiling or after --polish-steps).
    #[arg(long, value_name = "G", allow_negative_numbers = true)]
    pub min_gradient: Option<f64>,
    /// LM on a simulation error: weight decay α of the model's nonlinear part toward its start
    /// (a state-space model's f and g, a NARX network's weights), ½ α N ‖w − w₀‖² added to the
    /// error of N simulated steps.
    #[arg(
        long,
        value_name = "ALPHA",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    pub weight_decay: f64,
}

/// The swarm's size, iterations and velocity rule where the flags leave them: the paper's (45,
/// 5,000, inertia), and for a neural state-space model fitted by the swarm alone what
/// docs/simulation.md found (200, 20,000, constriction): the paper's settings are for a static
/// 2-20-2 net and leave a state-space fit short of the ARX model it starts from.
struct SwarmDefaults {
    particles: usize,
    iterations: u32,
    velocity: &'static str,
}

impl TrainArgs {
    fn swarm_defaults(&self) -> SwarmDefaults {
        let state_space = ModelName::parse(&self.model).is_ok_and(|m| m == ModelName::StateSpace);
        // A method with a velocity rule of its own flies it (clpso: comprehensive learning).
        let own = Method::parse(&self.method).ok().and_then(|m| m.velocity());
        if let Some(velocity) = own {
            SwarmDefaults {
                particles: 45,
                iterations: 5000,
                velocity,
            }
        } else if state_space && self.method == Method::PSO.name() {
            SwarmDefaults {
                particles: 200,
                iterations: 20_000,
                velocity: "constriction",
            }
        } else {
            SwarmDefaults {
                particles: 45,
                iterations: 5000,
                velocity: "inertia",
            }
        }
    }

    /// `--iterations`, or the default (the swarm's iterations, BP's and LM's epochs).
    fn iterations(&self) -> u32 {
        self.iterations.unwrap_or(self.swarm_defaults().iterations)
    }

    /// PSO–LM's polish settings: the flags over the defaults for a fit of a static
    /// (`simulation = false`) or a simulation error; refused for other methods.
    pub fn polish(&self, simulation: bool) -> Result<PolishConfig, Error> {
        let d = PolishConfig::defaults(simulation);
        let given = [
            ("polish-every", self.polish_every.is_some()),
            ("polish-particles", self.polish_particles.is_some()),
            ("polish-steps", self.polish_steps.is_some()),
        ];
        if let Some((flag, _)) = given.iter().find(|(_, set)| *set) {
            if !Method::parse(&self.method).is_ok_and(|m| m.polishes()) {
                return Err(ConfigError::new(*flag, "is a setting of ⟨method=pso-lm⟩").into());
            }
        }
        Ok(PolishConfig {
            every: self.polish_every.unwrap_or(d.every),
            particles: self.polish_particles.unwrap_or(d.particles),
            steps: self.polish_steps.unwrap_or(d.steps),
        })
    }

    /// Early stopping: the flags, else the default for the method and data.
    pub fn early_stopping(&self) -> Result<Option<EarlyStopping>, Error> {
        let method = Method::parse(&self.method)?;
        let default = TrainJob::default_early_stopping(method, self.lags.is_some());
        let chosen = match self.validation_split {
            None => default,
            // 0 turns it off.
            Some(fraction) => (fraction != 0.0).then_some(EarlyStopping {
                fraction,
                patience: EarlyStopping::NARX.patience,
            }),
        };
        match (chosen, self.patience) {
            (Some(es), Some(patience)) => Ok(Some(EarlyStopping { patience, ..es })),
            (None, Some(_)) => Err(ConfigError::new(
                "patience",
                "needs early stopping (⟨validation-split⟩, on by default for lm with ⟨lags⟩)",
            )
            .into()),
            (chosen, None) => Ok(chosen),
        }
    }

    /// What `--model` (with `--states` and `--hidden`) fits, on `outputs` output columns
    /// ([`ModelName::kind`]).
    pub fn model_kind(&self, lags: Option<&Lags>, outputs: usize) -> Result<ModelKind, Error> {
        Ok(ModelName::parse(&self.model)?.kind((self.states, self.hidden), lags, outputs)?)
    }

    /// The results folder: `--out`, else the resumed run's folder, else `runs/train`.
    pub fn out_dir(&self) -> PathBuf {
        self.common
            .out
            .clone()
            .or_else(|| self.resume.clone())
            .unwrap_or_else(|| PathBuf::from("runs/train"))
    }

    /// Where the data come from and how they are read: columns, ranges, split.
    pub fn data_spec(&self) -> Result<(DataSource, DatasetSpec), Error> {
        let (source, mut spec) = match &self.data {
            None => {
                let mut spec = datasets::spec();
                if !self.inputs.is_empty() {
                    spec.inputs = self.inputs.clone();
                }
                if !self.outputs.is_empty() {
                    spec.outputs = self.outputs.clone();
                }
                (DataSource::Builtin(Builtin::parse(&self.dataset)?), spec)
            }
            Some(path) => {
                if self.inputs.is_empty() || self.outputs.is_empty() {
                    return Err(ConfigError::new(
                        "data",
                        "a CSV file needs ⟨inputs⟩ and ⟨outputs⟩ naming its columns",
                    )
                    .into());
                }
                let spec = DatasetSpec {
                    inputs: self.inputs.clone(),
                    outputs: self.outputs.clone(),
                    ranges: Default::default(),
                    split: Split::Interleaved,
                };
                let source = DataSource::csv_named(path.clone(), self.data_name.as_deref());
                (source, spec)
            }
        };
        let model = ModelName::parse(&self.model)?;
        let simulation = self.fit.as_deref().unwrap_or(model.default_fit()) == "simulation";
        spec.split = match &self.split {
            Some(split) => Split::parse(split)?,
            None if simulation => Split::Halves,
            None => Split::Interleaved,
        };
        for r in &self.ranges {
            let (name, range) = parse_named_range(r)?;
            spec.ranges.insert(name, range);
        }
        // Built-in defaults for columns the user replaced are dropped rather than refused.
        let used = spec.numeric_columns();
        spec.ranges.retain(|name, _| {
            used.contains(name)
                || self
                    .ranges
                    .iter()
                    .any(|r| r.starts_with(&format!("{name}=")))
        });
        Ok((source, spec))
    }

    /// The swarm's settings.
    pub fn pso(&self) -> Result<PsoConfig, Error> {
        let topology = TopologyConfig::parse(&self.topology, self.ring_radius)?;
        let defaults = self.swarm_defaults();
        let velocity = self.velocity.as_deref().unwrap_or(defaults.velocity);
        let (inertia, c1, c2) = velocity_rule(velocity, self.inertia.as_deref(), self.c1, self.c2)?;
        Ok(PsoConfig {
            particles: self.particles.unwrap_or(defaults.particles),
            iterations: self.iterations(),
            inertia,
            c1,
            c2,
            v_max: self.v_max,
            bounds: self
                .bounds
                .as_deref()
                .map(|b| parse_interval("bounds", b))
                .transpose()?,
            walls: WallsConfig::parse(&self.walls)?,
            init_range: match &self.init_range {
                Some(range) => parse_interval("init-range", range)?,
                None => ModelName::parse(&self.model)?.default_init_range(),
            },
            init_velocity: match &self.init_velocity {
                Some(range) => parse_interval("init-velocity", range)?,
                None => (0.0, 0.0),
            },
            topology,
            target_error: self.target_error,
        })
    }

    /// The flags in `words` (as typed after `psonn train`), refused as the command line
    /// refuses them: a `psonn identify` candidate is a training described this way.
    pub fn from_words(words: &[String]) -> Result<Self, ConfigError> {
        #[derive(clap::Parser)]
        #[command(no_binary_name = true, args_override_self = true)]
        struct Words {
            #[command(flatten)]
            train: TrainArgs,
        }
        use clap::Parser;
        Words::try_parse_from(words).map(|w| w.train).map_err(|e| {
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("invalid flags").trim();
            ConfigError::new(
                "candidate",
                first.strip_prefix("error: ").unwrap_or(first).to_string(),
            )
        })
    }

    /// The library job these flags describe (every value checked by the library).
    pub fn job(&self) -> Result<TrainJob, Error> {
        let (source, spec) = self.data_spec()?;
        let pso = self.pso()?;
        let bp = BpConfig {
            epochs: self.iterations(),
            learning_rate: self.learning_rate,
            momentum: self.momentum,
            mode: BpMode::parse(&self.bp_mode)?,
            step: BpStep::parse(&self.bp_step)?,
            target_error: self.target_error.map(f64::from),
        };
        let lags = self.lags.as_deref().map(Lags::parse).transpose()?;
        let model = self.model_kind(lags.as_ref(), spec.outputs.len())?;
        let fit = Fit::parse(
            self.fit.as_deref().unwrap_or(model.default_fit()),
            self.horizon,
        )?;
        let simulation = fit.is_simulation();
        let method = Method::parse(&self.method)?;
        let lm = LmConfig {
            epochs: self.iterations(),
            mu: self.mu,
            mu_max: self.mu_max,
            min_gradient: self
                .min_gradient
                .unwrap_or(TrainJob::default_min_gradient(method, simulation)),
            target_error: self.target_error.map(f64::from),
            weight_decay: self.weight_decay,
        };
        let layers = match &self.layers {
            Some(text) => net::parse_layers(text)?,
            None => default_layers(&spec, lags.as_ref()),
        };
        Ok(TrainJob {
            source,
            test_source: self.test_data.clone().map(DataSource::csv),
            spec,
            layers,
            gain: self.gain,
            output: net::parse_output_activation(&self.output_activation)?,
            numerics: net::parse_numerics(&self.numerics)?,
            method,
            pso,
            bp,
            lm,
            polish: self.polish(simulation)?,
            early_stopping: self.early_stopping()?,
            seed: self.common.seed_or(1),
            lags,
            record: self.record.clone(),
            fit,
            model,
            init_from: self.init_from.clone(),
            init_from_arx: self.init_from_arx,
            control: RunControl {
                checkpoint_dir: (self.checkpoint_every.is_some() || self.stop_after.is_some())
                    .then(|| self.out_dir()),
                checkpoint_every: self.checkpoint_every,
                resume: self.resume.clone(),
                stop_after: self.stop_after,
                stop: StopSignal::new(),
            },
        })
    }
}

/// The layers a training gets without `--layers`: the inputs (with lags, the regressors), 20
/// hidden neurons as in the paper, the outputs.
fn default_layers(spec: &DatasetSpec, lags: Option<&Lags>) -> Vec<usize> {
    let (inputs, outputs) = (spec.inputs.len(), spec.outputs.len());
    let first = match lags {
        Some(l) => l.inputs * inputs + l.outputs * outputs,
        None => inputs,
    };
    vec![first, 20, outputs]
}
