//! The kernel objectives as a registry: one [`KernelEntry`] per kernel (its shader and twin, and
//! composed module and its contract with the Rust side, and sample problems of it), declared in the kernel's own module and listed once in [`KERNELS`].
//! The twins' table (`backend::gpu::twins`) reads the shaders from here, and the agreement
//! suite (`tests/gpu_agreement.rs`) evaluates every entry's samples on both backends, so a new
//! kernel is checked against its twin by being registered.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::{narx_sim, network, scara_pid, ss_sim, Objective};
use crate::backend::gpu::{ShaderModule, Twin};

/// Every kernel objective.
pub const KERNELS: [KernelEntry; 4] = [
    network::KERNEL,
    narx_sim::KERNEL,
    scara_pid::KERNEL,
    ss_sim::KERNEL,
];

/// One kernel objective.
#[derive(Clone, Copy, Debug)]
pub struct KernelEntry {
    /// Its shader and CPU twin.
    pub twin: Twin,
    /// Its composed module and what that shares with the Rust side (constants, uniforms).
    pub module: ShaderModule,
    /// Problems of this objective with positions to score, drawn from a seed: tame ones and
    /// the kernel's edges (its module knows them: widths, diverging weights, extreme gains).
    pub samples: fn(seed: u64) -> Vec<KernelSample>,
}

/// A sample problem and the positions to score on it.
pub struct KernelSample {
    /// What it is, for a failure's message.
    pub what: String,
    /// The problem, owned.
    pub problem: Box<dyn SampleProblem>,
    /// Particles × the objective's dimensions.
    pub positions: Vec<f32>,
}

/// A sample problem, owned: the objective borrows it.
pub trait SampleProblem: Send + Sync {
    /// The objective on this problem.
    fn objective(&self) -> Objective<'_>;
}

/// The generator every kernel's samples draw from.
pub(super) fn sample_rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

/// `n` values uniform in ±`scale`.
pub(super) fn uniform(rng: &mut StdRng, n: usize, scale: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

/// `n` series of `len` values uniform in [0, 1): normalised records.
pub(super) fn series(rng: &mut StdRng, n: usize, len: usize) -> Vec<Vec<f32>> {
    (0..n)
        .map(|_| (0..len).map(|_| rng.random::<f32>()).collect())
        .collect()
}

/// Windows of `horizon` steps from `first` to `len`.
pub(super) fn windows(first: usize, len: usize, horizon: usize) -> Vec<[u32; 2]> {
    (first..len)
        .step_by(horizon)
        .map(|s| [s as u32, horizon.min(len - s) as u32])
        .collect()
}
