//! The flags of `psonn bench` and the cases and backends they measure (the CLI and the Python
//! package's `psonn.bench`).

use clap::Args;

use crate::backend::cpu::CpuBackend;
use crate::backend::{self, Backend, BackendChoice};
use crate::identification::model_kind::ModelName;
use crate::identification::narx::Lags;
use crate::jobs::bench::{BenchPlan, Budget};
use crate::{net, ConfigError, Error};

use super::CommonArgs;

/// The backends a bench measures, and the notice of one left out.
pub type Measured = (Vec<Box<dyn Backend>>, Option<String>);

/// Flags of `psonn bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Layer sizes (default 2,20,2; with --fit simulation NU+NY,10,1).
    #[arg(long)]
    pub layers: Option<String>,
    /// Swarm sizes.
    #[arg(long, value_delimiter = ',', default_value = "45,1000,10000")]
    pub particles: Vec<usize>,
    /// Training-set sizes (default 60,120), or with --fit simulation steps per window
    /// (default 1000).
    #[arg(long, value_delimiter = ',')]
    pub samples: Vec<usize>,
    /// one-step (E_T of a static network) or simulation (a NARX network's free-run error over
    /// one window: particle·steps per second).
    #[arg(long, default_value = "one-step")]
    pub fit: String,
    /// NARX lags NU,NY of --fit simulation (one input, one output); with --model ss the
    /// encoder's N,N.
    #[arg(long, default_value = "3,3")]
    pub lags: String,
    /// With --fit simulation: net (a NARX network of --layers) or ss (a neural state-space
    /// model of --states states, f and g of --hidden neurons, default 10).
    #[arg(long, default_value = "net")]
    pub model: String,
    /// --model ss: states (default 2).
    #[arg(long, value_name = "NX")]
    pub states: Option<usize>,
    /// Timed PSO iterations per case.
    #[arg(long, default_value_t = 20)]
    pub iterations: u32,
    /// Instead of --iterations: as many iterations as fit in this many seconds per case.
    #[arg(
        long,
        value_name = "S",
        conflicts_with = "budget_evaluations",
        allow_negative_numbers = true
    )]
    pub budget_seconds: Option<f64>,
    /// Instead of --iterations: about this many network evaluations per case.
    #[arg(long, value_name = "E")]
    pub budget_evaluations: Option<u64>,
    /// Hidden sizes for the template --layers-template (instead of --layers); with --model ss,
    /// f's and g's (default 10).
    #[arg(long, value_delimiter = ',', value_name = "H,H,...")]
    pub hidden: Vec<usize>,
    /// Layer list with H, used with --hidden.
    #[arg(long, default_value = "2,H,2")]
    pub layers_template: String,
    /// exact or fast arithmetic (see `psonn train --help`).
    #[arg(long, default_value = "exact")]
    pub numerics: String,
}

impl BenchArgs {
    /// The cases these flags describe, checked.
    pub fn plan(&self) -> Result<BenchPlan, Error> {
        let simulation = match self.fit.as_str() {
            "one-step" => None,
            "simulation" => Some(Lags::parse(&self.lags)?),
            other => {
                return Err(ConfigError::new(
                    "fit",
                    format!("expected one-step or simulation, got '{other}'"),
                )
                .into())
            }
        };
        let state_space =
            match ModelName::parse(&self.model)? {
                ModelName::Net if self.states.is_some() => {
                    return Err(ConfigError::new("states", "is a setting of ⟨model=ss⟩").into())
                }
                ModelName::Net => None,
                ModelName::StateSpace => Some(self.states.unwrap_or(2)),
                ModelName::NarxLinear => return Err(ConfigError::new(
                    "model",
                    "the bench times networks (net) and state-space models (ss), got 'narx-linear'",
                )
                .into()),
            };
        if state_space.is_some() && self.layers.is_some() {
            return Err(ConfigError::new(
                "layers",
                "a state-space model's f and g are sized by ⟨hidden⟩",
            )
            .into());
        }
        let default_layers = match simulation {
            Some(l) => format!("{},10,1", l.inputs + l.outputs),
            None => "2,20,2".into(),
        };
        // A state-space model's f and g: --hidden's sizes on the encoder's inputs.
        let template = match (state_space, simulation) {
            (Some(_), Some(l)) => format!("{},H,1", l.inputs + l.outputs),
            _ => self.layers_template.clone(),
        };
        let hidden = match state_space {
            Some(_) if self.hidden.is_empty() => vec![10],
            _ => self.hidden.clone(),
        };
        let networks = if hidden.is_empty() {
            vec![net::parse_layers(
                self.layers.as_deref().unwrap_or(&default_layers),
            )?]
        } else {
            hidden
                .iter()
                .map(|h| net::parse_layers(&template.replace('H', &h.to_string())))
                .collect::<Result<_, _>>()?
        };
        let budget = match (self.budget_seconds, self.budget_evaluations) {
            (Some(s), _) => Budget::Seconds(s),
            (None, Some(e)) => Budget::Evaluations(e),
            (None, None) => Budget::Iterations(self.iterations),
        };
        let plan = BenchPlan {
            networks,
            particles: self.particles.clone(),
            samples: match (self.samples.is_empty(), simulation) {
                (false, _) => self.samples.clone(),
                (true, Some(_)) => vec![1000],
                (true, None) => vec![60, 120],
            },
            budget,
            seed: self.common.seed_or(1),
            numerics: net::parse_numerics(&self.numerics)?,
            simulation,
            state_space,
        };
        plan.validate()?;
        Ok(plan)
    }

    /// The backends measured: the CPU backend unless `--backend gpu`, a GPU unless `--backend
    /// cpu` (with `auto`, one that does not open is left out, with the notice why).
    pub fn backends(&self) -> Result<Measured, Error> {
        let mut notice = None;
        let choice = BackendChoice::parse(&self.common.backend)?;
        let options = self.common.backend_options(self.common.threads)?;
        let mut owned: Vec<Box<dyn Backend>> = Vec::new();
        if choice != BackendChoice::Gpu {
            owned.push(Box::new(CpuBackend::new(options.threads)?));
        }
        if choice != BackendChoice::Cpu {
            match backend::open_gpu(&options, false) {
                Ok(g) => owned.push(Box::new(g)),
                Err(e) if choice == BackendChoice::Auto => {
                    notice = Some(format!("notice: GPU not measured ({e})"));
                }
                Err(e) => return Err(e.into()),
            }
        }
        if owned.is_empty() {
            return Err(ConfigError::new("backend", "nothing to measure").into());
        }
        Ok((owned, notice))
    }
}
