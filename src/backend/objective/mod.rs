//! What a swarm minimises. Every objective a backend runs goes through [`Objective`]: the ones
//! with a kernel ([`KernelObjective`]: a network's E_T, a SCARA joint's W(K), a NARX network's
//! and a neural state-space model's simulation error) run where the backend runs; the ones the host computes (the servo press,
//! the controller on the identified model) run on the CPU behind the same trait, with a notice
//! on a GPU backend.
//!
//! A new kernel objective is its CPU twin (in `fallback/`), its shader (in `shaders/`), one
//! module here implementing [`KernelObjective`] (the twin, the device upload and each chunk's
//! pass) and declaring its [`KernelEntry`] (shader, twin, sample problems), its line in
//! [`KERNELS`] and a constructor below; the twins' table and the agreement suite then cover it.

mod narx_sim;
mod network;
mod registry;
mod scara_pid;
mod series;
mod ss_sim;

use std::sync::Arc;

use crate::backend::gpu::{DeviceScorer, GpuBackend};
use crate::data::Samples;
use crate::error::BackendError;
use crate::net::MlpLayout;
pub use narx_sim::NARX_SIM_WGSL;
/// A NARX network's simulation error over windows of a record (the CPU twin of `narx_sim.wgsl`).
pub use psonn_fallback::narx_sim::NarxSimulation;
/// A SCARA joint's PID problem (the CPU twin of `scara_pid.wgsl` computes its W(K)).
pub use psonn_fallback::scara_pid::PidProblem;
/// A neural state-space model's simulation error over windows of a record (the CPU twin of
/// `ss_sim.wgsl`).
pub use psonn_fallback::ss_sim::StateSpaceSimulation;
/// A fitness the host computes, particle by particle (psonn-fallback's swarm objective).
pub use psonn_fallback::Objective as HostObjective;
pub use scara_pid::SCARA_PID_WGSL;
pub use ss_sim::SS_SIM_WGSL;

pub use registry::{KernelEntry, KernelSample, SampleProblem, KERNELS};

/// An objective with a GPU kernel: its CPU twin, which the CPU backend runs and the shader
/// mirrors, and its device half. Implemented once per objective module.
pub trait KernelObjective: Send + Sync {
    /// What it is, for notices (`the simulation error`).
    fn name(&self) -> &str;
    /// The CPU twin: evaluation, lane grain and dimensions.
    fn twin(&self) -> &dyn HostObjective;
    /// Device memory one particle's evaluation needs beside its position row (a split
    /// evaluation's segment sums, a step response's samples), for the batch's plan.
    fn scratch_per_particle(&self) -> u64;
    /// Checks the objective against the device (its kernel's limits, a CPU driver's loop cap)
    /// and uploads its data, once for chunks of up to `particles_per_chunk` particles.
    fn upload<'o>(
        &'o self,
        gpu: &GpuBackend,
        particles_per_chunk: usize,
    ) -> Result<Box<dyn DeviceScorer + 'o>, BackendError>;
}

/// A swarm's objective.
#[derive(Clone)]
pub enum Objective<'a> {
    /// An objective with a GPU kernel and its CPU twin.
    Kernel(Arc<dyn KernelObjective + 'a>),
    /// A fitness computed on the host, with no kernel.
    Host {
        /// What it is, for notices (`the servo-press cascade`).
        name: &'a str,
        /// The fitness.
        objective: &'a dyn HostObjective,
    },
}

impl<'a> Objective<'a> {
    /// A network's E_T on `train` (eqs. 5–6).
    pub fn network(layout: &'a MlpLayout, train: &'a Samples) -> Self {
        Self::Kernel(Arc::new(network::NetworkError::new(layout, vec![train])))
    }

    /// Gaing's W(K) of a SCARA joint's closed-loop step response: 3 gains a particle, each in
    /// [0, 1] and scaled into the problem's box.
    pub fn scara_pid(problem: &PidProblem) -> Self {
        Self::Kernel(Arc::new(scara_pid::StepResponse::new(problem)))
    }

    /// The simulation (free-run) error of a NARX network over windows of a record.
    pub fn simulation(problem: &'a NarxSimulation) -> Self {
        Self::Kernel(Arc::new(narx_sim::SimulationError(vec![problem])))
    }

    /// The simulation (free-run) error of a neural state-space model over windows of a record.
    pub fn state_space(problem: &'a StateSpaceSimulation) -> Self {
        Self::Kernel(Arc::new(ss_sim::StateSpaceError(vec![problem])))
    }

    /// What it is, for notices.
    pub fn name(&self) -> &str {
        match self {
            Self::Kernel(kernel) => kernel.name(),
            Self::Host { name, .. } => name,
        }
    }

    /// The CPU's evaluation of it: the kernel's twin, or the host objective itself.
    pub fn on_host(&self) -> &dyn HostObjective {
        match self {
            Self::Kernel(kernel) => kernel.twin(),
            Self::Host { objective, .. } => *objective,
        }
    }

    /// The parameters of one particle.
    pub fn dims(&self) -> usize {
        self.on_host().dims()
    }
}

/// Swarms that each fit their own problem of one kernel and model shape: a record's folds (each
/// trains on other rows) and seeds (each from its own warm start). Swarm i minimises the error
/// of problem i; each runs as it would alone.
#[derive(Clone)]
pub enum SeriesBatch<'a> {
    /// Neural state-space problems (the simulation error).
    StateSpace(Vec<&'a StateSpaceSimulation>),
    /// NARX network problems (the simulation error).
    Narx(Vec<&'a NarxSimulation>),
    /// One network's E_T on each swarm's own samples (a NARX network's one-step error on a
    /// fold's regressors).
    Network(&'a MlpLayout, Vec<&'a Samples>),
}

impl<'a> SeriesBatch<'a> {
    /// Its swarms (one per problem).
    pub fn len(&self) -> usize {
        match self {
            Self::StateSpace(p) => p.len(),
            Self::Narx(p) => p.len(),
            Self::Network(_, sets) => sets.len(),
        }
    }

    /// True without a problem.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The problems of swarms `range`, as a batch of their own (a backend's batch is at most
    /// [`crate::backend::Backend::max_batch`] swarms).
    pub fn part(&self, range: std::ops::Range<usize>) -> Self {
        match self {
            Self::StateSpace(p) => Self::StateSpace(p[range].to_vec()),
            Self::Narx(p) => Self::Narx(p[range].to_vec()),
            Self::Network(layout, sets) => Self::Network(layout, sets[range].to_vec()),
        }
    }

    /// Swarm `i`'s own objective.
    pub fn objective(&self, i: usize) -> Objective<'a> {
        match self {
            Self::StateSpace(p) => Objective::state_space(p[i]),
            Self::Narx(p) => Objective::simulation(p[i]),
            Self::Network(layout, sets) => Objective::network(layout, sets[i]),
        }
    }

    /// One kernel objective over every problem, swarm i on problem i: what a GPU batch
    /// dispatches (its uniform is the first problem's; a simulation's upload refuses another
    /// shape).
    pub fn joined(&self) -> Arc<dyn KernelObjective + 'a> {
        match self {
            Self::StateSpace(p) => Arc::new(ss_sim::StateSpaceError(p.clone())),
            Self::Narx(p) => Arc::new(narx_sim::SimulationError(p.clone())),
            Self::Network(layout, sets) => {
                Arc::new(network::NetworkError::new(layout, sets.clone()))
            }
        }
    }
}

/// A kernel objective's twin, owned: what a CPU swarm holds for the whole run.
pub struct TwinOf<'a>(pub Arc<dyn KernelObjective + 'a>);

impl HostObjective for TwinOf<'_> {
    fn dims(&self) -> usize {
        self.0.twin().dims()
    }

    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        self.0.twin().evaluate(positions, fitness)
    }

    fn evaluate_f64(&self, positions: &[f32], fitness: &mut [f64]) {
        self.0.twin().evaluate_f64(positions, fitness)
    }

    fn grain(&self) -> usize {
        self.0.twin().grain()
    }
}
