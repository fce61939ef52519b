//! The CPU backend: psonn-fallback's resident swarm behind the [`Backend`] trait.

use psonn_fallback::mlp_eval::fitness_chunk;
use psonn_fallback::{CpuSwarm, MlpObjective, Objective, PidObjective, SampleBlocks};

use super::{
    Agreement, Backend, BackendInfo, PidProblem, ResidentSwarm, SwarmJob, SwarmParams, SwarmState,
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

fn vector_unit() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512";
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            return "avx2";
        }
    }
    "scalar"
}

/// The data in the CPU evaluator's block layout.
pub fn blocks(layout: &MlpLayout, data: &Samples) -> SampleBlocks {
    SampleBlocks::new(layout.inputs(), layout.outputs(), &data.x, &data.y)
}

struct CpuResident<O: Objective> {
    swarm: CpuSwarm<O>,
}

impl<O: Objective> ResidentSwarm for CpuResident<O> {
    fn run(&mut self, max_iterations: u32) -> Result<Vec<f32>, BackendError> {
        Ok(self.swarm.run(max_iterations))
    }

    fn iteration(&self) -> u32 {
        self.swarm.state().iteration
    }

    fn finished(&self) -> bool {
        self.swarm.finished()
    }

    fn gbest_fitness(&self) -> f32 {
        self.swarm.state().gbest_fitness
    }

    fn state(&mut self) -> Result<SwarmState, BackendError> {
        Ok(self.swarm.state().clone())
    }
}

impl Backend for CpuBackend {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            kind: "cpu".into(),
            name: format!("cpu ({} threads, {})", self.threads, vector_unit()),
            driver: None,
            graphics_backend: None,
            agreement: Agreement::BitIdentical,
        }
    }

    fn evaluate(
        &self,
        layout: &MlpLayout,
        data: &Samples,
        positions: &[f32],
    ) -> Result<Vec<f32>, BackendError> {
        let dims = layout.params();
        if positions.len() % dims != 0 {
            return Err(BackendError::Internal(format!(
                "{} position values are not a whole number of {dims}-parameter particles",
                positions.len()
            )));
        }
        let blocks = blocks(layout, data);
        let mut fitness = vec![0.0; positions.len() / dims];
        self.pool.install(|| {
            use rayon::prelude::*;
            let chunk = fitness.len().div_ceil(4 * self.threads).max(1);
            positions
                .par_chunks(chunk * dims)
                .zip(fitness.par_chunks_mut(chunk))
                .for_each(|(x, f)| fitness_chunk(layout, x, &blocks, f));
        });
        Ok(fitness)
    }

    fn evaluate_pid(
        &self,
        problem: &PidProblem,
        positions: &[f32],
    ) -> Result<Vec<f32>, BackendError> {
        use rayon::prelude::*;
        let mut w = vec![0.0; positions.len() / 3];
        // Chunks of 16 particles: the twin's lane width.
        self.pool.install(|| {
            positions
                .par_chunks(3 * 16)
                .zip(w.par_chunks_mut(16))
                .for_each(|(x, out)| psonn_fallback::scara_pid::w_chunk(problem, x, out));
        });
        Ok(w)
    }

    fn start_swarm<'a>(
        &'a self,
        job: SwarmJob<'a>,
    ) -> Result<Box<dyn ResidentSwarm + 'a>, BackendError> {
        let objective = MlpObjective {
            layout: job.layout.clone(),
            data: blocks(job.layout, job.train),
        };
        let swarm = match job.resume {
            None => CpuSwarm::new(objective, job.params, self.threads),
            Some(state) => CpuSwarm::from_state(objective, job.params, state, self.threads),
        };
        Ok(Box::new(CpuResident { swarm }))
    }

    fn start_pid_swarm<'a>(
        &'a self,
        problem: &PidProblem,
        params: SwarmParams,
    ) -> Result<Box<dyn ResidentSwarm + 'a>, BackendError> {
        let objective = PidObjective { problem: *problem };
        Ok(Box::new(CpuResident {
            swarm: CpuSwarm::new(objective, params, self.threads),
        }))
    }
}
