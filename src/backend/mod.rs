//! The backend seam: where a swarm lives and is evaluated.
//!
//! A [`Backend`] holds a whole swarm resident ([`ResidentSwarm`]): positions, velocities,
//! personal bests and the training data stay in its memory for the run, and the caller only asks
//! for k more iterations and the global best. Scoring given positions is offered too (tests,
//! prediction). The optimiser, the experiments and the CLI use nothing but these traits.

pub mod cpu;
pub mod gpu;
mod objective;

use serde::Serialize;

use crate::error::{BackendError, ConfigError};
use crate::net::MlpLayout;
pub use objective::{
    HostObjective, KernelEntry, KernelObjective, KernelSample, NarxSimulation, Objective,
    PidProblem, SampleProblem, SeriesBatch, StateSpaceSimulation, TwinOf, KERNELS, NARX_SIM_WGSL,
    SCARA_PID_WGSL, SS_SIM_WGSL,
};
pub use psonn_fallback::{Replacement, SwarmParams, SwarmState};

/// What ran a job, for `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BackendInfo {
    /// `cpu` (the CPU backend), `gpu` (a hardware adapter) or `software-gpu` (the shaders on a
    /// CPU driver such as lavapipe).
    pub kind: String,
    /// Human-readable description: the adapter's name, or the CPU's threads and vector unit.
    pub name: String,
    /// The adapter's driver, if a GPU.
    pub driver: Option<String>,
    /// The graphics API under wgpu (Vulkan, Metal, …), if a GPU.
    pub graphics_backend: Option<String>,
    /// How its results compare with the CPU backend's.
    pub agreement: Agreement,
}

impl BackendInfo {
    /// The description for a console line: a GPU's adapter with the graphics API it ran
    /// through (`llvmpipe (LLVM 15.0.6, 256 bits) (Gl)`), the CPU's threads and vector unit.
    pub fn label(&self) -> String {
        match &self.graphics_backend {
            Some(api) => format!("{} ({api})", self.name),
            None => self.name.clone(),
        }
    }

    /// What this backend promises for a run in `numerics`: fused arithmetic (`fast`) on a GPU
    /// adapter is within the stated bounds, never bit for bit, lavapipe included (the shader
    /// compiler fuses where the CPU twin's FMAs do not line up).
    pub fn for_numerics(mut self, numerics: psonn_fallback::layout::Numerics) -> Self {
        if numerics == psonn_fallback::layout::Numerics::Fast && self.kind != "cpu" {
            self.agreement = Agreement::Bounded;
        }
        self
    }
}

/// What a backend promises about its results against the CPU backend's (`docs/numerics.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Agreement {
    /// The same bits for every fitness and every whole run: the CPU backend itself, and the
    /// shaders on Vulkan lavapipe.
    BitIdentical,
    /// Each fitness within 4 ULP or 1e-6 relative, each W(K) within 1e-3 relative (or a sample's
    /// worth of time weight); whole runs may part once a comparison of two bests flips.
    Bounded,
}

/// A swarm to start, or to resume, on an objective.
pub struct SwarmJob<'a> {
    /// What the particles are scored on.
    pub objective: Objective<'a>,
    /// The run.
    pub params: SwarmParams,
    /// Continue from this state instead of initialising.
    pub resume: Option<SwarmState>,
}

/// A swarm held by a backend between calls.
pub trait ResidentSwarm {
    /// Runs up to `max_iterations` more iterations, fewer when the iteration limit or the target
    /// error is reached; returns the global best fitness after each iteration run.
    fn run(&mut self, max_iterations: u32) -> Result<Vec<f64>, BackendError>;
    /// Iterations done so far.
    fn iteration(&self) -> u32;
    /// True once the iteration limit or the target error is reached.
    fn finished(&self) -> bool;
    /// The initial global best (before any iteration) is `history[0]` of a run; this is now.
    fn gbest_fitness(&self) -> f64;
    /// The whole state, copied out of the backend.
    fn state(&mut self) -> Result<SwarmState, BackendError>;
    /// Puts particles somewhere new between calls, as [`SwarmState::replace`] does (position
    /// and personal best replaced, velocity kept, the global best chosen again), without
    /// restarting the swarm; what crosses to a device is the replaced rows, the swarm's personal
    /// best fitness and its control word.
    fn replace(&mut self, replacements: &[Replacement]) -> Result<(), BackendError>;
    /// From the next move on, a constant inertia weight `inertia` and accelerations `c1`, `c2`
    /// (a caller's schedule, set between calls), without restarting the swarm: the moves are
    /// those of a swarm resumed from this state with these coefficients.
    fn set_coefficients(&mut self, inertia: f32, c1: f32, c2: f32) -> Result<(), BackendError>;
    /// A line for the user about where this swarm runs, when it is not where they asked
    /// (an objective without a GPU kernel on a GPU backend).
    fn notice(&self) -> Option<String> {
        None
    }
}

/// Swarms on one objective run together (the GPU shares every dispatch among them); each moves
/// exactly as it would alone.
pub trait ResidentBatch {
    /// Runs up to `max_iterations` more iterations of every unfinished swarm; returns each
    /// swarm's global best after each iteration it ran.
    fn run(&mut self, max_iterations: u32) -> Result<Vec<Vec<f64>>, BackendError>;
    /// The swarms' global bests now (before any iteration: the initial ones).
    fn gbest_fitness(&self) -> Vec<f64>;
    /// Iterations done by the swarm furthest along.
    fn iteration(&self) -> u32;
    /// True once every swarm has reached its iteration limit or target.
    fn finished(&self) -> bool;
    /// Every swarm's state, copied out of the backend.
    fn states(&mut self) -> Result<Vec<SwarmState>, BackendError>;
    /// See [`ResidentSwarm::notice`].
    fn notice(&self) -> Option<String> {
        None
    }
}

/// Swarms held one by one, run in turn: a batch for a backend without shared dispatches, and a
/// single swarm seen as a batch of one.
pub struct SwarmsInTurn<'a> {
    swarms: Vec<Box<dyn ResidentSwarm + 'a>>,
}

impl<'a> SwarmsInTurn<'a> {
    /// The batch of `swarms`.
    pub fn new(swarms: Vec<Box<dyn ResidentSwarm + 'a>>) -> Self {
        Self { swarms }
    }
}

impl ResidentBatch for SwarmsInTurn<'_> {
    fn run(&mut self, max_iterations: u32) -> Result<Vec<Vec<f64>>, BackendError> {
        self.swarms
            .iter_mut()
            .map(|s| s.run(max_iterations))
            .collect()
    }

    fn gbest_fitness(&self) -> Vec<f64> {
        self.swarms.iter().map(|s| s.gbest_fitness()).collect()
    }

    fn iteration(&self) -> u32 {
        self.swarms.iter().map(|s| s.iteration()).max().unwrap_or(0)
    }

    fn finished(&self) -> bool {
        self.swarms.iter().all(|s| s.finished())
    }

    fn states(&mut self) -> Result<Vec<SwarmState>, BackendError> {
        self.swarms.iter_mut().map(|s| s.state()).collect()
    }

    fn notice(&self) -> Option<String> {
        self.swarms.iter().find_map(|s| s.notice())
    }
}

/// The swarms of `params` on `backend`, each made by its `start_swarm`, run in turn.
pub fn swarms_in_turn<'a, B: Backend + ?Sized>(
    backend: &'a B,
    objective: Objective<'a>,
    params: &[SwarmParams],
) -> Result<Box<dyn ResidentBatch + 'a>, BackendError> {
    let swarms = params
        .iter()
        .map(|p| {
            backend.start_swarm(SwarmJob {
                objective: objective.clone(),
                params: p.clone(),
                resume: None,
            })
        })
        .collect::<Result<_, _>>()?;
    Ok(Box::new(SwarmsInTurn::new(swarms)))
}

/// Refuses a series batch whose problems are not one per swarm.
pub fn check_batch(batch: &SeriesBatch<'_>, params: &[SwarmParams]) -> Result<(), BackendError> {
    if batch.len() != params.len() || batch.is_empty() {
        return Err(BackendError::Internal(format!(
            "a series batch of {} problems for {} swarms",
            batch.len(),
            params.len()
        )));
    }
    Ok(())
}

/// Refuses `positions` that are not a whole number of `objective`'s particles.
fn check_positions(objective: &Objective<'_>, positions: &[f32]) -> Result<(), BackendError> {
    let dims = objective.dims();
    if dims == 0 || !positions.len().is_multiple_of(dims) {
        return Err(BackendError::Internal(format!(
            "{} position values are not a whole number of {dims}-parameter particles",
            positions.len()
        )));
    }
    Ok(())
}

/// Refuses replacements of particles a swarm of `particles` × `dims` does not have, or of
/// positions of another length.
pub fn check_replacements(
    particles: usize,
    dims: usize,
    replacements: &[Replacement],
) -> Result<(), BackendError> {
    for r in replacements {
        if r.index >= particles || r.position.len() != dims {
            return Err(BackendError::Internal(format!(
                "a replacement of particle {} with {} values, in a swarm of {particles} particles of {dims}",
                r.index,
                r.position.len()
            )));
        }
    }
    Ok(())
}

/// A place to run swarms.
pub trait Backend: Sync {
    /// What this backend is.
    fn info(&self) -> BackendInfo;
    /// The fitness of each particle of `positions` (particles × dims, row-major) on `objective`.
    fn evaluate(
        &self,
        objective: &Objective<'_>,
        positions: &[f32],
    ) -> Result<Vec<f32>, BackendError>;
    /// Creates (or resumes) a resident swarm.
    fn start_swarm<'a>(
        &'a self,
        job: SwarmJob<'a>,
    ) -> Result<Box<dyn ResidentSwarm + 'a>, BackendError>;
    /// Starts swarms that share an objective and every setting but seed and size, to run
    /// together, each bit-identical to running it alone. The default holds them one by one; the
    /// GPU backend runs them in the same dispatches.
    fn start_batch<'a>(
        &'a self,
        objective: Objective<'a>,
        params: &[SwarmParams],
    ) -> Result<Box<dyn ResidentBatch + 'a>, BackendError> {
        swarms_in_turn(self, objective, params)
    }
    /// Starts swarms that each fit their own problem of `batch` (swarm i on problem i, with
    /// `params[i]`), to run together, each bit-identical to running it alone. The default holds
    /// them one by one; the GPU backend runs them in the same dispatches.
    fn start_series_batch<'a>(
        &'a self,
        batch: &SeriesBatch<'a>,
        params: &[SwarmParams],
    ) -> Result<Box<dyn ResidentBatch + 'a>, BackendError> {
        check_batch(batch, params)?;
        let swarms = params
            .iter()
            .enumerate()
            .map(|(i, p)| {
                self.start_swarm(SwarmJob {
                    objective: batch.objective(i),
                    params: p.clone(),
                    resume: None,
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(Box::new(SwarmsInTurn::new(swarms)))
    }
    /// Whether [`Backend::start_batch`] and [`Backend::start_series_batch`] run swarms in the
    /// same dispatches (a GPU), so that a caller gains by batching what it would otherwise run
    /// side by side on threads.
    fn batches_in_dispatches(&self) -> bool {
        false
    }
    /// Most swarms one batch takes (the rest go in further batches).
    fn max_batch(&self) -> usize {
        usize::MAX
    }
    /// The kernel that would evaluate `particles` particles of `layout` on `samples` samples
    /// (`None`: a backend with one way to evaluate, the CPU's).
    fn eval_kernel(&self, layout: &MlpLayout, particles: usize, samples: usize) -> Option<String> {
        let _ = (layout, particles, samples);
        None
    }
    /// The CPU backend for work done on the host beside this backend's (a baseline's swarm, an
    /// objective without a kernel): the CPU backend itself, on its own threads; a GPU backend's
    /// host threads.
    fn host(&self) -> Result<&cpu::CpuBackend, BackendError>;
}

/// The `--backend` choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// A GPU when one exists, else the CPU with a notice.
    Auto,
    /// The CPU backend.
    Cpu,
    /// The GPU backend; an error when there is no adapter.
    Gpu,
}

impl BackendChoice {
    /// Parses `auto`, `cpu` or `gpu`.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        match text {
            "auto" => Ok(Self::Auto),
            "cpu" => Ok(Self::Cpu),
            "gpu" => Ok(Self::Gpu),
            other => Err(ConfigError::new(
                "backend",
                format!("expected auto, cpu or gpu, got '{other}'"),
            )),
        }
    }
}

/// Options for creating a backend.
#[derive(Clone, Debug, Default)]
pub struct BackendOptions {
    /// CPU threads; 0 = all cores.
    pub threads: usize,
    /// Only adapters whose name contains this (case-insensitive).
    pub adapter: Option<String>,
    /// The GPU evaluation's kernel shape; `None`: chosen by size.
    pub gpu_kernel: Option<gpu::EvalShape>,
}

/// The GPU backend of `options` (adapter filter, kernel shape); with `hardware_only`, CPU
/// drivers such as lavapipe are skipped.
pub fn open_gpu(
    options: &BackendOptions,
    hardware_only: bool,
) -> Result<gpu::GpuBackend, BackendError> {
    let mut g = gpu::GpuBackend::new(options.adapter.as_deref(), hardware_only)?;
    g.set_eval_shape(options.gpu_kernel);
    g.set_host_threads(options.threads);
    Ok(g)
}

/// A backend for `choice`, and a one-line notice when `auto` had to fall back. `auto` takes
/// hardware GPUs only (a CPU Vulkan driver such as lavapipe is slower than the CPU backend);
/// `gpu` takes any adapter, lavapipe included.
pub fn select(
    choice: BackendChoice,
    options: &BackendOptions,
) -> Result<(Box<dyn Backend>, Option<String>), BackendError> {
    let cpu = || -> Result<Box<dyn Backend>, BackendError> {
        Ok(Box::new(cpu::CpuBackend::new(options.threads)?))
    };
    let filter = options.adapter.as_deref();
    let gpu = |hardware_only| open_gpu(options, hardware_only);
    match choice {
        BackendChoice::Cpu => Ok((cpu()?, None)),
        BackendChoice::Gpu => Ok((Box::new(gpu(false)?), None)),
        BackendChoice::Auto => match gpu(filter.is_none()) {
            Ok(g) => Ok((Box::new(g), None)),
            Err(BackendError::Unavailable(why)) => Ok((
                cpu()?,
                Some(format!("notice: using the CPU backend: {why}")),
            )),
            Err(e) => Err(e),
        },
    }
}
