//! Swarms resident on the device: positions, velocities, personal bests, the data and one
//! control word per swarm stay in device memory; the host submits up to [`HISTORY_SLOTS`]
//! iterations per command buffer and reads back only the control words and the global-best
//! histories.
//!
//! A batch holds several swarms that share a network, data and settings but not necessarily
//! seeds or sizes: their particles are laid end to end and every kernel looks up its particle's
//! swarm, so one dispatch serves them all and each swarm moves exactly as it would alone.
//!
//! Positions, velocities and personal bests larger than one storage binding are cut into chunks
//! of whole particles, a buffer each; the per-particle kernels run once per chunk, and each
//! swarm's global-best row is gathered into a small buffer after every reduction, since the
//! update of one chunk may need a row that lies in another.

use psonn_fallback::pso_update::initial_position;
use psonn_fallback::reduce::SEGMENT;
use psonn_fallback::scara_pid::PidProblem;
use psonn_fallback::{philox, SwarmParams, SwarmState, Topology};

use super::buffers::{bind, grid, read_back, storage, uniform};
use super::eval_pass::{EvalBuffers, EvalPass};
use super::shape::EvalShape;
use super::uniforms::{BestsParams, Control, SwarmsUniform, UpdateParams, MAX_SWARMS};
use super::{bytes_of, padded, GpuBackend};
use crate::backend::{ResidentBatch, ResidentSwarm};
use crate::data::Samples;
use crate::error::BackendError;
use crate::net::MlpLayout;

/// Iterations per submission; also the size of the history and inertia rings.
pub const HISTORY_SLOTS: u32 = 256;

/// Particles one workgroup of the global-best reduction takes (256 lanes × 16); a larger swarm
/// reduces in two levels, so no single workgroup walks a million particles.
const GBEST_BLOCK: usize = 4096;

/// `len` consecutive particles of the batch, with their own buffers and bind groups.
struct Chunk {
    len: usize,
    positions: wgpu::Buffer,
    velocities: wgpu::Buffer,
    pbest: wgpu::Buffer,
    eval: EvalPass,
    update: wgpu::BindGroup,
    bests: wgpu::BindGroup,
    /// Copies the global-best rows out of this chunk (only when the batch has several chunks).
    gather: Option<wgpu::BindGroup>,
    /// One invocation per (particle, dimension pair).
    update_grid: (u32, u32),
    /// One invocation per (particle, dimension).
    elements_grid: (u32, u32),
}

/// Bind groups of the batch-wide kernels.
struct Groups {
    /// The first level of the two reductions below, when a swarm has more than one block.
    blocks: Option<(wgpu::BindGroup, wgpu::BindGroup)>,
    /// The reduction over the initial swarm (iteration 0: the counter stays).
    gbest_initial: wgpu::BindGroup,
    /// The reduction that ends an iteration and advances the counter.
    gbest: wgpu::BindGroup,
    ring: wgpu::BindGroup,
}

/// Swarms on the device, run together.
pub struct GpuBatch<'a> {
    backend: &'a GpuBackend,
    /// The shared settings (of the first swarm; seeds and sizes are per swarm).
    params: SwarmParams,
    /// Particles of each swarm.
    sizes: Vec<usize>,
    /// First particle of each swarm.
    firsts: Vec<usize>,
    dims: usize,
    chunks: Vec<Chunk>,
    pbest_fitness: wgpu::Buffer,
    control: wgpu::Buffer,
    history: wgpu::Buffer,
    inertia: wgpu::Buffer,
    groups: Groups,
    /// One invocation per particle of the batch.
    particles_grid: (u32, u32),
    /// One invocation per (swarm, dimension).
    gather_grid: (u32, u32),
    /// One workgroup per block of the global-best reduction.
    blocks_grid: (u32, u32),
    host: Vec<Control>,
}

/// True when two swarms can share a batch: all settings equal but seed and size.
fn compatible(a: &SwarmParams, b: &SwarmParams) -> bool {
    SwarmParams {
        seed: 0,
        particles: 0,
        ..a.clone()
    } == SwarmParams {
        seed: 0,
        particles: 0,
        ..b.clone()
    }
}

fn initial_state(p: &SwarmParams, dims: usize) -> SwarmState {
    let key = philox::key(p.seed);
    let n = p.particles;
    let mut positions = vec![0.0; n * dims];
    for (i, x) in positions.chunks_exact_mut(dims).enumerate() {
        initial_position(key, i as u32, p.init_min, p.init_max, x);
    }
    SwarmState {
        iteration: 0,
        velocities: vec![0.0; n * dims],
        pbest_positions: positions.clone(),
        positions,
        pbest_fitness: vec![f32::INFINITY; n],
        gbest_index: 0,
        gbest_fitness: f32::INFINITY,
    }
}

/// What a batch's particles are scored on: the objectives with a kernel.
#[derive(Clone, Copy)]
pub enum KernelObjective<'o> {
    /// E_T of a network on a data set.
    Network {
        /// The network whose parameters the particles are.
        layout: &'o MlpLayout,
        /// Normalised training samples.
        data: &'o Samples,
    },
    /// Gaing's W(K) of a SCARA joint's step response: 3 gains a particle.
    Pid(&'o PidProblem),
}

/// A batch's objective as the device scores it, prepared once for every chunk.
enum Scorer<'o> {
    /// The network, its data on the device and the evaluation's kernel shape.
    Network {
        layout: &'o MlpLayout,
        samples: usize,
        shape: EvalShape,
        xs: wgpu::Buffer,
        ys: wgpu::Buffer,
    },
    /// The SCARA step-response kernel.
    Pid(&'o PidProblem),
}

impl KernelObjective<'_> {
    fn dims(&self) -> usize {
        match self {
            Self::Network { layout, .. } => layout.params(),
            Self::Pid(_) => 3,
        }
    }
}

impl<'a> GpuBatch<'a> {
    /// Uploads (or initialises) the swarms of `params` (with `resume` states where given) on
    /// one objective, and evaluates the new ones.
    pub fn new(
        backend: &'a GpuBackend,
        objective: KernelObjective<'_>,
        params: &[SwarmParams],
        resume: Vec<Option<SwarmState>>,
    ) -> Result<Self, BackendError> {
        let first = params
            .first()
            .ok_or_else(|| BackendError::Internal("an empty batch".into()))?;
        if params.len() > MAX_SWARMS {
            return Err(BackendError::Internal(format!(
                "{} swarms in one batch; at most {MAX_SWARMS}",
                params.len()
            )));
        }
        if let Some(p) = params.iter().find(|p| !compatible(first, p)) {
            return Err(BackendError::Internal(format!("swarms of one batch must share every setting but seed and size: {p:?} vs {first:?}")));
        }
        let dims = objective.dims();
        let sizes: Vec<usize> = params.iter().map(|p| p.particles).collect();
        let firsts: Vec<usize> = sizes
            .iter()
            .scan(0, |acc, &n| {
                let f = *acc;
                *acc += n;
                Some(f)
            })
            .collect();
        let total: usize = sizes.iter().sum();
        let (global, radius) = match first.topology {
            Topology::Global => (1, 0),
            Topology::Ring { radius } => (0, radius),
        };
        let row_bytes = (dims * 4) as u64;
        backend.fits("one particle's position", row_bytes)?;
        // A chunk's largest array per particle: its position row, or the evaluation's scratch
        // (a split evaluation's segment sums, a step response's samples).
        let scratch_bytes = match objective {
            KernelObjective::Network { data, .. } => data.len.div_ceil(SEGMENT) as u64 * 4,
            KernelObjective::Pid(problem) => (problem.periods as u64 + 1) * 4,
        };
        let per_chunk = ((backend.max_binding / row_bytes.max(scratch_bytes)) as usize).max(1);
        if total > per_chunk && global == 0 {
            return Err(BackendError::TooLarge {
                what: format!(
                    "the swarms' positions with the ring topology, whose neighbours are read across the whole swarm (one GPU storage binding on {}; the global topology is cut into chunks)",
                    backend.ctx.adapter.name
                ),
                needed: total as u64 * row_bytes,
                available: backend.max_binding,
            });
        }
        backend.fits("the swarms' fitness values", (total * 4) as u64)?;
        let ctx = &backend.ctx;
        let scorer = match objective {
            KernelObjective::Network { layout, data } => {
                backend.fits("the training inputs", (data.x.len() * 4) as u64)?;
                backend.fits("the training targets", (data.y.len() * 4) as u64)?;
                Scorer::Network {
                    layout,
                    samples: data.len,
                    shape: backend.eval_shape(layout, total.min(per_chunk), data.len)?,
                    xs: storage(ctx, "xs", &padded(&data.x)),
                    ys: storage(ctx, "ys", &padded(&data.y)),
                }
            }
            KernelObjective::Pid(problem) => Scorer::Pid(problem),
        };
        let mut resumed = vec![false; params.len()];
        let states: Vec<SwarmState> = params
            .iter()
            .zip(resume)
            .enumerate()
            .map(|(k, (p, r))| match r {
                Some(s) => {
                    resumed[k] = true;
                    s
                }
                None => initial_state(p, dims),
            })
            .collect();
        let cat = |f: &dyn Fn(&SwarmState) -> &Vec<f32>| -> Vec<f32> {
            states.iter().flat_map(|s| f(s).iter().copied()).collect()
        };
        let host: Vec<Control> = states
            .iter()
            .zip(params)
            .zip(&resumed)
            .map(|((s, p), &r)| {
                let done = s.iteration >= p.iterations
                    || p.target_fitness.is_some_and(|t| s.gbest_fitness <= t);
                Control {
                    iteration: s.iteration,
                    done: (r && done) as u32,
                    gbest_index: s.gbest_index,
                    gbest_fitness: s.gbest_fitness,
                }
            })
            .collect();
        let swarm_of: Vec<u32> = sizes
            .iter()
            .enumerate()
            .flat_map(|(k, &n)| std::iter::repeat_n(k as u32, n))
            .collect();
        let mut info = SwarmsUniform {
            info: [[0; 4]; MAX_SWARMS],
        };
        for (k, p) in params.iter().enumerate() {
            info.info[k] = [
                firsts[k] as u32,
                sizes[k] as u32,
                p.seed as u32,
                (p.seed >> 32) as u32,
            ];
        }
        let all_positions = cat(&|s| &s.positions);
        let all_velocities = cat(&|s| &s.velocities);
        let all_pbest = cat(&|s| &s.pbest_positions);
        let pbest_fitness = storage(ctx, "pbest-fitness", bytes_of(&cat(&|s| &s.pbest_fitness)));
        let fitness = storage(ctx, "fitness", &vec![0u8; total * 4]);
        let social = storage(ctx, "social", &vec![0u8; total * 4]);
        let control = storage(ctx, "control", bytemuck::cast_slice(&host));
        let swarm_of = storage(ctx, "swarm-of", bytemuck::cast_slice(&swarm_of));
        let swarms = uniform(ctx, "swarms", bytemuck::bytes_of(&info));
        let history = storage(
            ctx,
            "history",
            &vec![0u8; params.len() * HISTORY_SLOTS as usize * 4],
        );
        let inertia = storage(ctx, "inertia", &vec![0u8; HISTORY_SLOTS as usize * 4]);
        let gbest_rows = storage(ctx, "gbest-rows", &vec![0u8; params.len() * dims * 4]);
        let gathered = total > per_chunk;
        // Blocks of the two-level global-best reduction: (swarm, first index, particles, 0).
        let mut block_table: Vec<[u32; 4]> = Vec::new();
        let mut swarm_blocks: Vec<[u32; 2]> = Vec::new();
        for (k, &n) in sizes.iter().enumerate() {
            let first_block = block_table.len() as u32;
            for start in (0..n).step_by(GBEST_BLOCK) {
                let count = GBEST_BLOCK.min(n - start);
                block_table.push([k as u32, start as u32, count as u32, 0]);
            }
            swarm_blocks.push([first_block, block_table.len() as u32 - first_block]);
        }
        let blocked = sizes.iter().any(|&n| n > GBEST_BLOCK);
        let blocks = block_table.len();
        let block_table = storage(ctx, "gbest-block-table", bytemuck::cast_slice(&block_table));
        let block_best = storage(ctx, "gbest-block-best", &vec![0u8; blocks * 8]);
        let swarm_blocks = storage(
            ctx,
            "gbest-swarm-blocks",
            bytemuck::cast_slice(&swarm_blocks),
        );
        let bests_params = |first_particle: usize, particles: usize, advance: u32| BestsParams {
            particles: particles as u32,
            dims: dims as u32,
            total_iterations: first.iterations,
            history_slots: HISTORY_SLOTS,
            radius,
            has_target: first.target_fitness.is_some() as u32,
            target: first.target_fitness.unwrap_or(0.0),
            swarms: params.len() as u32,
            first_particle: first_particle as u32,
            advance,
            blocked: blocked as u32,
            blocks: blocks as u32,
        };
        let batch_bests = uniform(
            ctx,
            "bests-params",
            bytemuck::bytes_of(&bests_params(0, total, 1)),
        );
        let initial_bests = uniform(
            ctx,
            "bests-params-initial",
            bytemuck::bytes_of(&bests_params(0, total, 0)),
        );
        let k = &backend.kernels;
        let max = backend.max_workgroups;
        let mut chunks = Vec::new();
        for start in (0..total).step_by(per_chunk) {
            let len = per_chunk.min(total - start);
            let rows = start * dims..(start + len) * dims;
            let positions = storage(ctx, "positions", bytes_of(&all_positions[rows.clone()]));
            let velocities = storage(ctx, "velocities", bytes_of(&all_velocities[rows.clone()]));
            let pbest = storage(ctx, "pbest", bytes_of(&all_pbest[rows]));
            let eval = match &scorer {
                Scorer::Network {
                    layout,
                    samples,
                    shape,
                    xs,
                    ys,
                } => {
                    let eval_params =
                        GpuBackend::eval_params(layout, len as u32, start as u32, *samples);
                    let eval_params = uniform(ctx, "eval-params", bytemuck::bytes_of(&eval_params));
                    EvalPass::new(
                        backend,
                        *shape,
                        layout,
                        len as u32,
                        *samples,
                        &EvalBuffers {
                            params: &eval_params,
                            positions: &positions,
                            xs,
                            ys,
                            fitness: &fitness,
                            control: &control,
                            swarm_of: &swarm_of,
                        },
                    )?
                }
                Scorer::Pid(problem) => {
                    EvalPass::pid(backend, problem, start, len, &positions, &fitness)?
                }
            };
            let update_params = UpdateParams {
                particles: len as u32,
                dims: dims as u32,
                pairs: dims.div_ceil(2) as u32,
                global_topology: global,
                first_particle: start as u32,
                gathered: gathered as u32,
                zero: 0,
                inertia_slots: HISTORY_SLOTS,
                c1: first.c1,
                c2: first.c2,
                v_max: first.v_max,
                x_min: first.x_min,
                x_max: first.x_max,
                pad: [0; 3],
            };
            let update_params = uniform(ctx, "update-params", bytemuck::bytes_of(&update_params));
            let chunk_bests = uniform(
                ctx,
                "bests-params",
                bytemuck::bytes_of(&bests_params(start, len, 1)),
            );
            let update = bind(
                ctx,
                "pso-update",
                &k.pso_update,
                &[
                    (0, &update_params),
                    (1, &positions),
                    (2, &velocities),
                    (3, &pbest),
                    (4, &social),
                    (5, &control),
                    (6, &inertia),
                    (7, &swarm_of),
                    (8, &swarms),
                    (9, &gbest_rows),
                ],
            );
            let bests = bind(
                ctx,
                "pbest-update",
                &k.pbest_update,
                &[
                    (0, &chunk_bests),
                    (1, &positions),
                    (2, &fitness),
                    (3, &pbest),
                    (4, &pbest_fitness),
                    (5, &control),
                    (8, &swarm_of),
                ],
            );
            let gather = gathered.then(|| {
                bind(
                    ctx,
                    "gbest-gather",
                    &k.gbest_gather,
                    &[
                        (0, &chunk_bests),
                        (3, &pbest),
                        (5, &control),
                        (9, &swarms),
                        (10, &gbest_rows),
                    ],
                )
            });
            let n = len as u32;
            chunks.push(Chunk {
                len,
                positions,
                velocities,
                pbest,
                eval,
                update,
                bests,
                gather,
                update_grid: grid((n * dims.div_ceil(2) as u32).div_ceil(64), max),
                elements_grid: grid((n * dims as u32).div_ceil(64), max),
            });
        }
        let blocks_group = |params: &wgpu::Buffer| {
            bind(
                ctx,
                "gbest-blocks",
                &k.gbest_blocks,
                &[
                    (0, params),
                    (2, &fitness),
                    (4, &pbest_fitness),
                    (5, &control),
                    (9, &swarms),
                    (11, &block_table),
                    (12, &block_best),
                ],
            )
        };
        let reduce_group = |params: &wgpu::Buffer| {
            bind(
                ctx,
                "gbest-reduce",
                &k.gbest_reduce,
                &[
                    (0, params),
                    (2, &fitness),
                    (4, &pbest_fitness),
                    (5, &control),
                    (6, &history),
                    (9, &swarms),
                    (12, &block_best),
                    (13, &swarm_blocks),
                ],
            )
        };
        let groups = Groups {
            blocks: blocked.then(|| (blocks_group(&initial_bests), blocks_group(&batch_bests))),
            gbest_initial: reduce_group(&initial_bests),
            gbest: reduce_group(&batch_bests),
            ring: bind(
                ctx,
                "ring-social",
                &k.ring_social,
                &[
                    (0, &batch_bests),
                    (4, &pbest_fitness),
                    (7, &social),
                    (8, &swarm_of),
                    (9, &swarms),
                ],
            ),
        };
        let mut batch = Self {
            backend,
            params: first.clone(),
            sizes,
            firsts,
            dims,
            chunks,
            pbest_fitness,
            control,
            history,
            inertia,
            groups,
            particles_grid: grid((total as u32).div_ceil(64), max),
            gather_grid: grid(((params.len() * dims) as u32).div_ceil(64), max),
            blocks_grid: grid(blocks as u32, max),
            host,
        };
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        if resumed.iter().any(|r| !r) {
            // Iteration 0 of the new swarms: evaluate; their personal bests are their positions.
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                batch.dispatch_eval(&mut pass);
            }
            for (k, _) in resumed.iter().enumerate().filter(|(_, r)| !**r) {
                let (off, n) = ((batch.firsts[k] * 4) as u64, (batch.sizes[k] * 4) as u64);
                encoder.copy_buffer_to_buffer(&fitness, off, &batch.pbest_fitness, off, n);
            }
            let mut pass = encoder.begin_compute_pass(&Default::default());
            batch.dispatch_gbest(&mut pass, true);
        }
        {
            // Resumed swarms too: their rows and ring neighbours are not on the device yet.
            let mut pass = encoder.begin_compute_pass(&Default::default());
            batch.dispatch_social(&mut pass);
        }
        batch.host = batch.read_control(encoder)?;
        Ok(batch)
    }

    fn total(&self) -> u32 {
        self.sizes.iter().sum::<usize>() as u32
    }

    fn dispatch_eval(&self, pass: &mut wgpu::ComputePass<'_>) {
        for c in &self.chunks {
            c.eval.encode(pass);
        }
    }

    /// The global-best reduction: of the initial swarm, or ending an iteration.
    fn dispatch_gbest(&self, pass: &mut wgpu::ComputePass<'_>, initial: bool) {
        let k = &self.backend.kernels;
        if let Some((first, ending)) = &self.groups.blocks {
            pass.set_pipeline(&k.gbest_blocks);
            pass.set_bind_group(0, if initial { first } else { ending }, &[]);
            pass.dispatch_workgroups(self.blocks_grid.0, self.blocks_grid.1, 1);
        }
        pass.set_pipeline(&k.gbest_reduce);
        let group = if initial {
            &self.groups.gbest_initial
        } else {
            &self.groups.gbest
        };
        pass.set_bind_group(0, group, &[]);
        pass.dispatch_workgroups(self.sizes.len() as u32, 1, 1);
    }

    /// What the next update reads of the other particles: the ring social bests, or (with
    /// several chunks) each swarm's global-best row.
    fn dispatch_social(&self, pass: &mut wgpu::ComputePass<'_>) {
        let k = &self.backend.kernels;
        if matches!(self.params.topology, Topology::Ring { .. }) {
            pass.set_pipeline(&k.ring_social);
            pass.set_bind_group(0, &self.groups.ring, &[]);
            let (x, y) = self.particles_grid;
            pass.dispatch_workgroups(x, y, 1);
        }
        for c in &self.chunks {
            if let Some(gather) = &c.gather {
                pass.set_pipeline(&k.gbest_gather);
                pass.set_bind_group(0, gather, &[]);
                let (x, y) = self.gather_grid;
                pass.dispatch_workgroups(x, y, 1);
            }
        }
    }

    /// One synchronous iteration of every swarm: move, evaluate, personal bests, global bests
    /// (whose reduction advances the counters), social bests. A swarm whose control word says
    /// done is skipped.
    fn encode_iteration(&self, pass: &mut wgpu::ComputePass<'_>) {
        let k = &self.backend.kernels;
        pass.set_pipeline(&k.pso_update);
        for c in &self.chunks {
            pass.set_bind_group(0, &c.update, &[]);
            pass.dispatch_workgroups(c.update_grid.0, c.update_grid.1, 1);
        }
        self.dispatch_eval(pass);
        pass.set_pipeline(&k.pbest_update);
        for c in &self.chunks {
            pass.set_bind_group(0, &c.bests, &[]);
            pass.dispatch_workgroups(c.elements_grid.0, c.elements_grid.1, 1);
        }
        self.dispatch_gbest(pass, false);
        self.dispatch_social(pass);
    }

    fn read_control(&self, encoder: wgpu::CommandEncoder) -> Result<Vec<Control>, BackendError> {
        let out = read_back(
            &self.backend.ctx,
            encoder,
            &[(&self.control, (self.sizes.len() * 16) as u64)],
        )?;
        Ok(bytemuck::pod_collect_to_vec(&out[0]))
    }

    fn swarm_finished(&self, k: usize) -> bool {
        let c = &self.host[k];
        c.done != 0
            || c.iteration >= self.params.iterations
            || self
                .params
                .target_fitness
                .is_some_and(|t| c.gbest_fitness <= t)
    }
}

impl ResidentBatch for GpuBatch<'_> {
    fn gbest_fitness(&self) -> Vec<f32> {
        self.host.iter().map(|c| c.gbest_fitness).collect()
    }

    fn iteration(&self) -> u32 {
        self.host.iter().map(|c| c.iteration).max().unwrap_or(0)
    }

    fn finished(&self) -> bool {
        (0..self.sizes.len()).all(|k| self.swarm_finished(k))
    }

    fn run(&mut self, max_iterations: u32) -> Result<Vec<Vec<f32>>, BackendError> {
        let starts: Vec<u32> = self.host.iter().map(|c| c.iteration).collect();
        let lowest = (0..self.sizes.len())
            .filter(|&k| !self.swarm_finished(k))
            .map(|k| starts[k])
            .min();
        let Some(lowest) = lowest.filter(|_| max_iterations > 0) else {
            return Ok(vec![Vec::new(); self.sizes.len()]);
        };
        let highest = (0..self.sizes.len())
            .filter(|&k| !self.swarm_finished(k))
            .map(|k| starts[k])
            .max()
            .unwrap_or(lowest);
        // Every swarm's next k iterations must fit the inertia and history rings.
        let k = max_iterations
            .min(HISTORY_SLOTS - (highest - lowest))
            .min(self.params.iterations - lowest);
        let mut slots = vec![0.0f32; HISTORY_SLOTS as usize];
        for i in lowest + 1..=highest + k {
            slots[(i % HISTORY_SLOTS) as usize] = self.params.inertia.at(i, self.params.iterations);
        }
        let ctx = &self.backend.ctx;
        ctx.queue.write_buffer(&self.inertia, 0, bytes_of(&slots));
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("pso-iterations"),
            });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("pso-iterations"),
                ..Default::default()
            });
            for _ in 0..k {
                self.encode_iteration(&mut pass);
            }
        }
        let n = self.sizes.len();
        let out = read_back(
            ctx,
            encoder,
            &[
                (&self.control, (n * 16) as u64),
                (&self.history, (n as u64) * HISTORY_SLOTS as u64 * 4),
            ],
        )?;
        let control: Vec<Control> = bytemuck::pod_collect_to_vec(&out[0]);
        let history: Vec<f32> = bytemuck::pod_collect_to_vec(&out[1]);
        let mut histories = Vec::with_capacity(n);
        for (s, c) in control.iter().enumerate() {
            if c.iteration < starts[s] || c.iteration - starts[s] > k {
                return Err(BackendError::Internal(format!(
                    "swarm {s}: the device reports iteration {} after {k} iterations from {}",
                    c.iteration, starts[s]
                )));
            }
            let base = s * HISTORY_SLOTS as usize;
            histories.push(
                (starts[s] + 1..=c.iteration)
                    .map(|i| history[base + (i % HISTORY_SLOTS) as usize])
                    .collect(),
            );
        }
        self.host = control;
        Ok(histories)
    }

    fn states(&mut self) -> Result<Vec<SwarmState>, BackendError> {
        let ctx = &self.backend.ctx;
        let total = self.total() as usize;
        let mut copies: Vec<(&wgpu::Buffer, u64)> = vec![
            (&self.pbest_fitness, (total * 4) as u64),
            (&self.control, (self.sizes.len() * 16) as u64),
        ];
        for c in &self.chunks {
            let bytes = (c.len * self.dims * 4) as u64;
            copies.extend([
                (&c.positions, bytes),
                (&c.velocities, bytes),
                (&c.pbest, bytes),
            ]);
        }
        let encoder = ctx.device.create_command_encoder(&Default::default());
        let out = read_back(ctx, encoder, &copies)?;
        let floats = |b: &[u8]| -> Vec<f32> { bytemuck::pod_collect_to_vec(b) };
        let pf = floats(&out[0]);
        let control: Vec<Control> = bytemuck::pod_collect_to_vec(&out[1]);
        // The chunks laid end to end again: whole-batch positions, velocities, personal bests.
        let (mut pos, mut vel, mut pb) = (Vec::new(), Vec::new(), Vec::new());
        for arrays in out[2..].chunks_exact(3) {
            pos.extend(floats(&arrays[0]));
            vel.extend(floats(&arrays[1]));
            pb.extend(floats(&arrays[2]));
        }
        let d = self.dims;
        Ok((0..self.sizes.len())
            .map(|k| {
                let (f, n) = (self.firsts[k], self.sizes[k]);
                SwarmState {
                    iteration: control[k].iteration,
                    positions: pos[f * d..(f + n) * d].to_vec(),
                    velocities: vel[f * d..(f + n) * d].to_vec(),
                    pbest_positions: pb[f * d..(f + n) * d].to_vec(),
                    pbest_fitness: pf[f..f + n].to_vec(),
                    gbest_index: control[k].gbest_index,
                    gbest_fitness: control[k].gbest_fitness,
                }
            })
            .collect())
    }
}

/// One swarm: a batch of one behind the [`ResidentSwarm`] trait.
pub struct GpuSwarm<'a> {
    batch: GpuBatch<'a>,
}

impl<'a> GpuSwarm<'a> {
    /// Uploads (or initialises) the swarm and evaluates it.
    pub fn new(
        backend: &'a GpuBackend,
        objective: KernelObjective<'_>,
        params: SwarmParams,
        resume: Option<SwarmState>,
    ) -> Result<Self, BackendError> {
        Ok(Self {
            batch: GpuBatch::new(backend, objective, &[params], vec![resume])?,
        })
    }
}

impl ResidentSwarm for GpuSwarm<'_> {
    fn run(&mut self, max_iterations: u32) -> Result<Vec<f32>, BackendError> {
        Ok(self.batch.run(max_iterations)?.swap_remove(0))
    }

    fn iteration(&self) -> u32 {
        self.batch.host[0].iteration
    }

    fn finished(&self) -> bool {
        self.batch.swarm_finished(0)
    }

    fn gbest_fitness(&self) -> f32 {
        self.batch.host[0].gbest_fitness
    }

    fn state(&mut self) -> Result<SwarmState, BackendError> {
        Ok(self.batch.states()?.swap_remove(0))
    }
}
