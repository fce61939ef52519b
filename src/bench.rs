//! `psonn bench`: forward passes per second and time per PSO iteration inside the resident loop,
//! per backend and size, with the GPU/CPU speedup measured in the same run.

use std::time::Instant;

use rand::{rngs::StdRng, Rng, SeedableRng};
use serde::Serialize;

use crate::backend::{Backend, SwarmJob};
use crate::data::Samples;
use crate::error::{ConfigError, Error};
use crate::net::{self, OutputActivation};
use crate::optim::PsoConfig;

/// What to measure.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchPlan {
    /// Layer sizes.
    pub layers: Vec<usize>,
    /// Swarm sizes.
    pub particles: Vec<usize>,
    /// Training-set sizes.
    pub samples: Vec<usize>,
    /// Timed PSO iterations per case (after one untimed warm-up iteration).
    pub iterations: u32,
    /// Seed of the synthetic data and swarm.
    pub seed: u64,
}

impl BenchPlan {
    /// Checks sizes and counts.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.particles.is_empty() || self.samples.is_empty() {
            return Err(ConfigError::new(
                "particles",
                "give at least one swarm size and one sample count",
            ));
        }
        if let Some(&s) = self.samples.iter().find(|&&s| s == 0 || s > 10_000_000) {
            return Err(ConfigError::new(
                "samples",
                format!("sample counts must be 1 to 10000000, got {s}"),
            ));
        }
        if self.iterations == 0 || self.iterations > 100_000 {
            return Err(ConfigError::new(
                "iterations",
                format!("must be 1 to 100000, got {}", self.iterations),
            ));
        }
        Ok(())
    }
}

/// One measured case.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchRow {
    /// `cpu`, `gpu` or `software-gpu` (see [`crate::backend::BackendInfo`]).
    pub backend: String,
    /// The adapter (or CPU description); a lavapipe figure is a CPU driver's, not a GPU's.
    pub adapter: String,
    /// Swarm size.
    pub particles: usize,
    /// Training samples.
    pub samples: usize,
    /// Forward passes (particles × samples × iterations) per second.
    pub forward_passes_per_s: f64,
    /// Wall time per PSO iteration, seconds.
    pub seconds_per_iteration: f64,
    /// This row's forward passes per second over the CPU backend's at the same size, if measured.
    pub speedup_over_cpu: Option<f64>,
}

/// Measures every backend on every (particles, samples) case of `plan`.
pub fn run(
    plan: &BenchPlan,
    backends: &[&dyn Backend],
    progress: &mut dyn FnMut(&BenchRow),
) -> Result<Vec<BenchRow>, Error> {
    plan.validate()?;
    let layout = net::layout(&plan.layers, 1.0, OutputActivation::Linear)?;
    let mut rng = StdRng::seed_from_u64(plan.seed);
    let mut rows: Vec<BenchRow> = Vec::new();
    for &n in &plan.samples {
        let (n_in, n_out) = (layout.inputs(), layout.outputs());
        let data = Samples {
            x: (0..n * n_in).map(|_| rng.random::<f32>()).collect(),
            y: (0..n * n_out).map(|_| rng.random::<f32>()).collect(),
            len: n,
        };
        for &particles in &plan.particles {
            let cfg = PsoConfig {
                particles,
                iterations: plan.iterations + 1,
                ..Default::default()
            };
            cfg.validate(layout.params())?;
            let mut cpu_rate = None;
            for backend in backends {
                let mut swarm = backend.start_swarm(SwarmJob {
                    layout: &layout,
                    train: &data,
                    params: cfg.swarm_params(plan.seed),
                    resume: None,
                })?;
                swarm.run(1)?;
                let start = Instant::now();
                let mut done = 0u32;
                while done < plan.iterations {
                    let ran = swarm.run(plan.iterations - done)?.len() as u32;
                    if ran == 0 {
                        break;
                    }
                    done += ran;
                }
                let secs = start.elapsed().as_secs_f64().max(1e-9);
                let info = backend.info();
                let rate = (particles * n) as f64 * done as f64 / secs;
                if info.kind == "cpu" {
                    cpu_rate = Some(rate);
                }
                let row = BenchRow {
                    backend: info.kind.clone(),
                    adapter: info.name,
                    particles,
                    samples: n,
                    forward_passes_per_s: rate,
                    seconds_per_iteration: secs / done.max(1) as f64,
                    speedup_over_cpu: cpu_rate.filter(|_| info.kind != "cpu").map(|c| rate / c),
                };
                progress(&row);
                rows.push(row);
            }
        }
    }
    Ok(rows)
}
