//! One evaluation of a range of particles in the chosen kernel shape: its pipelines, bind groups
//! and grids, built once and encoded as often as needed (every iteration of a resident run).

use psonn_fallback::reduce::SEGMENT;

use super::buffers::{bind, grid, storage, storage_empty, uniform};
use super::kernels::MAX_PRIVATE_WIDTH;
use super::kernels::{EvalEntry, NARROW_MODULE};
use super::shape::EvalShape;
use super::uniforms::{PidParams, SimParams};
use super::{padded, GpuBackend};
use crate::error::BackendError;
use crate::net::MlpLayout;
use psonn_fallback::narx_sim::NarxSimulation;
use psonn_fallback::scara_pid::PidProblem;

/// A simulation problem's series, windows and origin on the device (bindings 2–5 of
/// `narx_sim.wgsl`), uploaded once for every chunk and iteration.
pub struct SimSeries {
    u: wgpu::Buffer,
    y: wgpu::Buffer,
    windows: wgpu::Buffer,
    origin: wgpu::Buffer,
}

impl SimSeries {
    /// Checks that `problem` fits the kernel and the device, then uploads it.
    pub fn upload(backend: &GpuBackend, problem: &NarxSimulation) -> Result<Self, BackendError> {
        GpuBackend::check_layout(&problem.layout)?;
        let widest = problem.layout.max_width();
        let history = problem.ny * problem.y.len();
        if widest > MAX_PRIVATE_WIDTH || history > SIM_MAX_HISTORY {
            return Err(BackendError::Unavailable(format!(
                "the simulation kernel takes layers of up to {MAX_PRIVATE_WIDTH} and up to {SIM_MAX_HISTORY} fed-back outputs (n_y × outputs), got {:?} and {history}; use --backend cpu",
                problem.layout.layers
            )));
        }
        backend.loop_budget(
            "this simulation (every window, every step)",
            sim_loops(problem),
        )?;
        let flat = |series: &[Vec<f32>]| -> Vec<f32> { series.concat() };
        let (u, y) = (flat(&problem.u), flat(&problem.y));
        backend.fits("the input series", (u.len() * 4) as u64)?;
        backend.fits("the output series", (y.len() * 4) as u64)?;
        backend.fits("the windows", (problem.windows.len() * 8) as u64)?;
        let ctx = &backend.ctx;
        Ok(Self {
            u: storage(ctx, "sim-u", &padded(&u)),
            y: storage(ctx, "sim-y", &padded(&y)),
            windows: storage(ctx, "sim-windows", &padded(&problem.windows)),
            origin: storage(ctx, "sim-origin", &padded(&problem.origin)),
        })
    }
}

/// `MAX_HISTORY` of `narx_sim.wgsl` (its `MAX_WIDTH` is the other per-invocation kernels'
/// [`MAX_PRIVATE_WIDTH`]).
pub(super) const SIM_MAX_HISTORY: usize = 64;

/// What one invocation of `narx_sim.wgsl` counts against a CPU driver's loop cap: per step its
/// regressor loops, each layer's neurons and products and the outputs, a loop entry counted as
/// an iteration (as [`GpuBackend::loops_per_sample`] is fitted), with a quarter more as margin;
/// an estimate, not fitted to llvmpipe's limit.
fn sim_loops(p: &NarxSimulation) -> u64 {
    let (inputs, outputs) = (p.u.len(), p.y.len());
    let layers: usize = p
        .layout
        .layers
        .windows(2)
        .map(|w| w[1] * (w[0] + 2) + 1)
        .sum();
    let per_step = inputs * (p.nu + 1) + outputs * (p.ny + 1) + layers + 2 * outputs + 4;
    let loops = p.steps() as u64 * per_step as u64 + 2 * p.windows.len() as u64 + 4;
    loops + loops / 4
}

/// The buffers an evaluation reads and writes (bindings 0–6 of `mlp_eval.wgsl`).
pub struct EvalBuffers<'b> {
    /// `EvalParams`.
    pub params: &'b wgpu::Buffer,
    /// Particles × dims.
    pub positions: &'b wgpu::Buffer,
    /// Samples × inputs.
    pub xs: &'b wgpu::Buffer,
    /// Samples × outputs.
    pub ys: &'b wgpu::Buffer,
    /// One E_T per particle.
    pub fitness: &'b wgpu::Buffer,
    /// One control word per swarm.
    pub control: &'b wgpu::Buffer,
    /// The swarm of each particle.
    pub swarm_of: &'b wgpu::Buffer,
}

struct Step {
    pipeline: wgpu::ComputePipeline,
    group: wgpu::BindGroup,
    grid: (u32, u32),
}

/// An encodable evaluation.
pub struct EvalPass {
    steps: Vec<Step>,
}

impl EvalPass {
    /// The evaluation of `particles` particles of `layout` on `samples` samples in `shape`.
    ///
    /// One function, one match arm per kernel shape (its scratch buffers and its one or two
    /// dispatches), so the four shapes' dispatches read side by side.
    pub fn new(
        backend: &GpuBackend,
        shape: EvalShape,
        layout: &MlpLayout,
        particles: u32,
        samples: usize,
        b: &EvalBuffers<'_>,
    ) -> Result<Self, BackendError> {
        let ctx = &backend.ctx;
        let max = backend.max_workgroups;
        // Only the wide kernel's module depends on the widths.
        let sizes = match shape {
            EvalShape::Wide => backend.wide_sizes(layout)?,
            _ => NARROW_MODULE,
        };
        let pipeline = |entry| {
            backend
                .kernels
                .mlp_eval(&ctx.device, entry, layout.numerics, sizes)
        };
        // The bindings the network entries read (the combining and transposing ones fewer).
        let network = [
            (0, b.params),
            (1, b.positions),
            (2, b.xs),
            (3, b.ys),
            (5, b.control),
            (6, b.swarm_of),
        ];
        let step =
            |entry, extra: &[(u32, &wgpu::Buffer)], groups: u32| -> Result<Step, BackendError> {
                let pipeline = pipeline(entry)?;
                let mut entries = match entry {
                    EvalEntry::Combine => vec![(0, b.params), (5, b.control), (6, b.swarm_of)],
                    EvalEntry::Transpose => vec![(0, b.params), (1, b.positions)],
                    // Its positions binding is the interleaved copy, given in `extra`.
                    EvalEntry::Threads => network
                        .iter()
                        .copied()
                        .filter(|&(binding, _)| binding != 1)
                        .collect(),
                    _ => network.to_vec(),
                };
                entries.extend_from_slice(extra);
                let group = bind(ctx, "mlp-eval", &pipeline, &entries);
                Ok(Step {
                    pipeline,
                    group,
                    grid: grid(groups, max),
                })
            };
        let steps = match shape {
            EvalShape::WorkgroupPerParticle => {
                vec![step(EvalEntry::Workgroups, &[(4, b.fitness)], particles)?]
            }
            EvalShape::Wide => vec![step(EvalEntry::Wide, &[(4, b.fitness)], particles)?],
            EvalShape::ThreadPerParticle => {
                // The kernel reads the interleaved copy through its positions binding.
                let dims = layout.params() as u64;
                let bytes = particles as u64 * dims * 4;
                let interleaved = storage_empty(ctx, "positions-interleaved", bytes);
                let tiles = (particles as u64).div_ceil(32) * dims.div_ceil(32);
                let tiles = u32::try_from(tiles).map_err(|_| {
                    BackendError::Internal(format!("{tiles} transpose tiles are too many"))
                })?;
                vec![
                    step(EvalEntry::Transpose, &[(8, &interleaved)], tiles)?,
                    step(
                        EvalEntry::Threads,
                        &[(1, &interleaved), (4, b.fitness)],
                        particles.div_ceil(64),
                    )?,
                ]
            }
            EvalShape::SplitSamples => {
                let segments = samples.div_ceil(SEGMENT).max(1) as u64;
                let bytes = particles as u64 * segments * 4;
                backend.fits("the segment sums of a split evaluation", bytes)?;
                let sums = storage_empty(ctx, "segment-sums", bytes);
                let workgroups = u32::try_from(particles as u64 * segments).map_err(|_| {
                    BackendError::Internal(format!(
                        "{particles} particles × {segments} segments are too many workgroups"
                    ))
                })?;
                vec![
                    step(EvalEntry::Split, &[(7, &sums)], workgroups)?,
                    step(
                        EvalEntry::Combine,
                        &[(4, b.fitness), (7, &sums)],
                        particles.div_ceil(64),
                    )?,
                ]
            }
        };
        Ok(Self { steps })
    }

    /// Gaing's W(K) of the `particles` particles of a chunk starting at batch index `first` (3
    /// gains each in `positions`) into `fitness` from `first` on: one invocation per particle
    /// simulating its step response (`scara_pid.wgsl`), the response in a device scratch buffer.
    /// No skipping of finished swarms: a finished swarm's W is written but never read, since its
    /// personal and global bests no longer move.
    pub fn pid(
        backend: &GpuBackend,
        problem: &PidProblem,
        first: usize,
        particles: usize,
        positions: &wgpu::Buffer,
        fitness: &wgpu::Buffer,
    ) -> Result<Self, BackendError> {
        let n = problem.periods as u64 + 1;
        let loops = problem.periods as u64 * (problem.control_every as u64 + 1) + 2 * n;
        backend.loop_budget("this step response", loops)?;
        let bytes = particles as u64 * n * 4;
        backend.fits("the PID step responses", bytes)?;
        let ctx = &backend.ctx;
        let params = uniform(
            ctx,
            "pid-params",
            bytemuck::bytes_of(&PidParams::of(problem, particles, first)),
        );
        let samples = storage_empty(ctx, "pid-samples", bytes);
        let pipeline = backend.kernels.scara_pid.clone();
        let group = bind(
            ctx,
            "scara-pid",
            &pipeline,
            &[(0, &params), (1, positions), (2, &samples), (3, fitness)],
        );
        let max = backend.max_workgroups;
        Ok(Self {
            steps: vec![Step {
                pipeline,
                group,
                grid: grid((particles as u32).div_ceil(64), max),
            }],
        })
    }

    /// The simulation error of the `particles` particles of a chunk starting at batch index
    /// `first` into `fitness` from `first` on: one invocation per particle running its network's
    /// recurrence over every window (`narx_sim.wgsl`), on the problem's `series` buffers.
    pub fn simulation(
        backend: &GpuBackend,
        problem: &NarxSimulation,
        series: &SimSeries,
        (first, particles): (usize, usize),
        positions: &wgpu::Buffer,
        fitness: &wgpu::Buffer,
    ) -> Self {
        let ctx = &backend.ctx;
        let params = uniform(
            ctx,
            "sim-params",
            bytemuck::bytes_of(&SimParams::of(problem, particles, first)),
        );
        let pipeline = backend.kernels.narx_sim.clone();
        let group = bind(
            ctx,
            "narx-sim",
            &pipeline,
            &[
                (0, &params),
                (1, positions),
                (2, &series.u),
                (3, &series.y),
                (4, &series.windows),
                (5, &series.origin),
                (6, fitness),
            ],
        );
        Self {
            steps: vec![Step {
                pipeline,
                group,
                grid: grid((particles as u32).div_ceil(64), backend.max_workgroups),
            }],
        }
    }

    /// Encodes the evaluation into `pass`.
    pub fn encode(&self, pass: &mut wgpu::ComputePass<'_>) {
        for s in &self.steps {
            pass.set_pipeline(&s.pipeline);
            pass.set_bind_group(0, &s.group, &[]);
            pass.dispatch_workgroups(s.grid.0, s.grid.1, 1);
        }
    }
}
