//! One evaluation of a range of particles: its pipelines, bind groups and grids, built once and
//! encoded as often as needed (every iteration of a resident run), and the seam through which an
//! objective's device half builds it ([`DeviceScorer`]).

use psonn_fallback::reduce::SEGMENT;

use super::buffers::{bind, grid, storage_empty};
use super::kernels::{EvalEntry, NARROW_MODULE};
use super::shape::EvalShape;
use super::GpuBackend;
use crate::error::BackendError;
use crate::net::MlpLayout;

/// An objective on the device: its data uploaded once for a batch (or one evaluation), and the
/// evaluation pass of each chunk of particles built from it.
pub trait DeviceScorer {
    /// The evaluation of the chunk's particles into its fitness buffer.
    fn pass(&self, gpu: &GpuBackend, chunk: &ChunkBindings<'_>) -> Result<EvalPass, BackendError>;
}

/// What a chunk's evaluation reads and writes besides the objective's own data.
pub struct ChunkBindings<'b> {
    /// Batch index of the chunk's first particle (the fitness buffer's index of it).
    pub first: usize,
    /// Particles of the chunk.
    pub particles: usize,
    /// The chunk's positions, particles × dims.
    pub positions: &'b wgpu::Buffer,
    /// One fitness per particle of the batch, written from `first` on.
    pub fitness: &'b wgpu::Buffer,
    /// One control word per swarm (a kernel may skip the particles of a finished swarm).
    pub control: &'b wgpu::Buffer,
    /// The swarm of each particle of the batch.
    pub swarm_of: &'b wgpu::Buffer,
}

/// The buffers an evaluation reads and writes (bindings 0–6 and 9 of `mlp_eval.wgsl`).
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
    /// Where each swarm's samples sit in `xs` and `ys` (one `SampleSet` for every swarm, or
    /// one per swarm).
    pub sample_sets: &'b wgpu::Buffer,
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
    /// A network's E_T: the evaluation of `particles` particles of `layout` on up to `samples`
    /// samples a particle (its swarm's set; the largest set's count sizes a split) in `shape`.
    ///
    /// One function, one match arm per kernel shape (its scratch buffers and its one or two
    /// dispatches), so the four shapes' dispatches read side by side.
    pub fn network(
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
            (9, b.sample_sets),
        ];
        let step =
            |entry, extra: &[(u32, &wgpu::Buffer)], groups: u32| -> Result<Step, BackendError> {
                let pipeline = pipeline(entry)?;
                let mut entries = match entry {
                    EvalEntry::Combine => vec![
                        (0, b.params),
                        (5, b.control),
                        (6, b.swarm_of),
                        (9, b.sample_sets),
                    ],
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

    /// One dispatch of `pipeline` (the objective's kernel) with `buffers` bound at their
    /// bindings, one invocation per particle of the chunk in workgroups of 64.
    pub fn per_particle(
        gpu: &GpuBackend,
        label: &str,
        pipeline: wgpu::ComputePipeline,
        buffers: &[(u32, &wgpu::Buffer)],
        particles: usize,
    ) -> Self {
        let group = bind(&gpu.ctx, label, &pipeline, buffers);
        Self {
            steps: vec![Step {
                pipeline,
                group,
                grid: grid((particles as u32).div_ceil(64), gpu.max_workgroups),
            }],
        }
    }

    /// The passes' dispatches one after the other, as one evaluation (each dispatch sees what
    /// the one before it wrote).
    pub fn in_turn(passes: Vec<EvalPass>) -> Self {
        Self {
            steps: passes.into_iter().flat_map(|p| p.steps).collect(),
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
