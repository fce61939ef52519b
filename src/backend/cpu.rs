//! The CPU backend: psonn-fallback's resident swarm behind the [`Backend`] trait.

use psonn_fallback::{vector_unit, CpuSwarm, SampleBlocks};

use super::{
    check_replacements, Agreement, Backend, BackendInfo, HostObjective, Objective, Replacement,
    ResidentSwarm, SwarmJob, SwarmParams, SwarmState, TwinOf,
};
use crate::data::Samples;
use crate::error::BackendError;
use crate::net::MlpLayout;

/// Evaluates and runs swarms on the host's cores.
pub struct CpuBackend {
    threads: usize,
    pool: rayon::ThreadPool,
}

impl CpuBackend {
    /// A backend on `threads` threads (0 = every core).
    pub fn new(threads: usize) -> Result<Self, BackendError> {
        // An override the CPU paths cannot follow is refused here, not ignored.
        vector_unit::requested().map_err(BackendError::Unavailable)?;
        let threads = if threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            threads
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("psonn-cpu-{i}"))
            .build()
            .map_err(|e| BackendError::Internal(format!("CPU thread pool: {e}")))?;
        Ok(Self { threads, pool })
    }
}

/// The vector unit the CPU paths run on, as the backend's description says it: `avx2`, or
/// `scalar, forced by PSONN_CPU_LEVEL` when the override chose a lower one than the widest.
fn unit_description() -> String {
    let active = vector_unit::active().level();
    let widest = vector_unit::available()
        .last()
        .map_or(active, |u| u.level());
    if active < widest {
        format!("{}, forced by {}", active.name(), vector_unit::OVERRIDE)
    } else {
        active.name().to_string()
    }
}

/// The data in the CPU evaluator's block layout.
pub fn blocks(layout: &MlpLayout, data: &Samples) -> SampleBlocks {
    SampleBlocks::new(layout.inputs(), layout.outputs(), &data.x, &data.y)
}

struct CpuResident<O: HostObjective> {
    swarm: CpuSwarm<O>,
}

impl<O: HostObjective> ResidentSwarm for CpuResident<O> {
    fn run(&mut self, max_iterations: u32) -> Result<Vec<f64>, BackendError> {
        Ok(self.swarm.run(max_iterations))
    }

    fn iteration(&self) -> u32 {
        self.swarm.state().iteration
    }

    fn finished(&self) -> bool {
        self.swarm.finished()
    }

    fn gbest_fitness(&self) -> f64 {
        self.swarm.state().gbest_fitness
    }

    fn state(&mut self) -> Result<SwarmState, BackendError> {
        Ok(self.swarm.state().clone())
    }

    fn replace(&mut self, replacements: &[Replacement]) -> Result<(), BackendError> {
        let s = self.swarm.state();
        let dims = self.swarm.objective().dims();
        check_replacements(s.pbest_fitness.len(), dims, replacements)?;
        self.swarm.replace(replacements);
        Ok(())
    }

    fn set_coefficients(&mut self, inertia: f32, c1: f32, c2: f32) -> Result<(), BackendError> {
        self.swarm.set_coefficients(inertia, c1, c2);
        Ok(())
    }
}

impl CpuBackend {
    /// A resident swarm of this backend on `objective` (any objective: the CPU is the twin of
    /// every kernel, and the host objectives have nothing else).
    pub fn swarm<'a>(
        &self,
        job: SwarmJob<'a>,
    ) -> Result<Box<dyn ResidentSwarm + 'a>, BackendError> {
        let threads = self.threads;
        fn boxed<'a, O: HostObjective + 'a>(
            objective: O,
            params: SwarmParams,
            resume: Option<SwarmState>,
            threads: usize,
        ) -> Box<dyn ResidentSwarm + 'a> {
            let swarm = match resume {
                None => CpuSwarm::new(objective, params, threads),
                Some(state) => CpuSwarm::from_state(objective, params, state, threads),
            };
            Box::new(CpuResident { swarm })
        }
        Ok(match job.objective {
            Objective::Kernel(kernel) => boxed(TwinOf(kernel), job.params, job.resume, threads),
            Objective::Host { objective, .. } => boxed(objective, job.params, job.resume, threads),
        })
    }
}

impl Backend for CpuBackend {
    fn host(&self) -> Result<&CpuBackend, BackendError> {
        Ok(self)
    }

    fn info(&self) -> BackendInfo {
        BackendInfo {
            kind: "cpu".into(),
            name: format!("cpu ({} threads, {})", self.threads, unit_description()),
            driver: None,
            graphics_backend: None,
            agreement: Agreement::BitIdentical,
        }
    }

    fn evaluate(
        &self,
        objective: &Objective<'_>,
        positions: &[f32],
    ) -> Result<Vec<f32>, BackendError> {
        use rayon::prelude::*;
        super::check_positions(objective, positions)?;
        let host = objective.on_host();
        let (dims, grain) = (host.dims(), host.grain().max(1));
        let mut fitness = vec![0.0; positions.len() / dims];
        // About four chunks a thread, each a whole number of the objective's grain (the
        // particles its twin evaluates side by side); each particle's fitness is its own, so the
        // chunking never changes a bit.
        let chunk = fitness
            .len()
            .div_ceil(4 * self.threads)
            .div_ceil(grain)
            .max(1)
            * grain;
        self.pool.install(|| {
            positions
                .par_chunks(chunk * dims)
                .zip(fitness.par_chunks_mut(chunk))
                .for_each(|(x, f)| host.evaluate(x, f));
        });
        Ok(fitness)
    }

    fn start_swarm<'a>(
        &'a self,
        job: SwarmJob<'a>,
    ) -> Result<Box<dyn ResidentSwarm + 'a>, BackendError> {
        self.swarm(job)
    }
}
