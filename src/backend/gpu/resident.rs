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

use psonn_fallback::pso_update::{initial_position, initial_velocity};
use psonn_fallback::swarm::{global_best, initial_learners};
use psonn_fallback::{philox, Replacement, SwarmParams, SwarmState, Topology, UpdateRule};

use super::buffers::{bind, read_back, storage, uniform};
use super::eval_pass::{ChunkBindings, DeviceScorer, EvalPass};
use super::plan::{BatchPlan, HISTORY_SLOTS};
use super::uniforms::{Control, CONTROL_BYTES};
use super::GpuContext;
use super::{bytes_of, GpuBackend};
use crate::backend::{check_replacements, KernelObjective, ResidentBatch, ResidentSwarm};
use crate::error::BackendError;

/// `len` consecutive particles of the batch, with their own buffers and bind groups.
struct Chunk {
    len: usize,
    positions: wgpu::Buffer,
    velocities: wgpu::Buffer,
    pbest: wgpu::Buffer,
    eval: EvalPass,
    /// The update's uniform (its coefficients can change between calls).
    update_params: wgpu::Buffer,
    update: wgpu::BindGroup,
    bests: wgpu::BindGroup,
    /// Copies the global-best rows out of this chunk (only when the batch has several chunks).
    gather: Option<wgpu::BindGroup>,
    /// The swarms' sums of positions (only under the competitive rule, with one chunk).
    sum: Option<wgpu::BindGroup>,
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
    /// The local social bests.
    local: wgpu::BindGroup,
    /// Comprehensive learners' exemplar refresh (only under that rule).
    refresh: Option<wgpu::BindGroup>,
}

/// Swarms on the device, run together.
pub struct GpuBatch<'a> {
    backend: &'a GpuBackend,
    /// The swarms' layout, chunks and settings.
    plan: BatchPlan,
    chunks: Vec<Chunk>,
    pbest_fitness: wgpu::Buffer,
    control: wgpu::Buffer,
    history: wgpu::Buffer,
    inertia: wgpu::Buffer,
    /// Comprehensive learning's exemplar table and stall counts (only under that rule).
    learners: Option<(wgpu::Buffer, wgpu::Buffer)>,
    groups: Groups,
    /// One invocation per particle of the batch.
    particles_grid: (u32, u32),
    /// One invocation per (swarm, dimension).
    gather_grid: (u32, u32),
    /// One workgroup per block of the global-best reduction.
    blocks_grid: (u32, u32),
    host: Vec<Control>,
}

fn initial_state(p: &SwarmParams, dims: usize) -> SwarmState {
    let key = philox::key(p.seed);
    let n = p.particles;
    let mut positions = vec![0.0; n * dims];
    let mut velocities = vec![0.0; n * dims];
    for (i, (x, v)) in positions
        .chunks_exact_mut(dims)
        .zip(velocities.chunks_exact_mut(dims))
        .enumerate()
    {
        initial_position(key, i as u32, p.init_min, p.init_max, x);
        initial_velocity(key, i as u32, p.init_velocity, v);
    }
    let (exemplars, stalls) = initial_learners(p, dims);
    SwarmState {
        iteration: 0,
        velocities,
        pbest_positions: positions.clone(),
        positions,
        pbest_fitness: vec![f64::INFINITY; n],
        gbest_index: 0,
        gbest_fitness: f64::INFINITY,
        links: 0,
        exemplars,
        stalls,
    }
}

/// Device buffers the whole batch shares.
struct Shared {
    pbest_fitness: wgpu::Buffer,
    fitness: wgpu::Buffer,
    social: wgpu::Buffer,
    /// Comprehensive learners' stall counts (a placeholder word under every other rule).
    stalls: wgpu::Buffer,
    control: wgpu::Buffer,
    swarm_of: wgpu::Buffer,
    swarms: wgpu::Buffer,
    history: wgpu::Buffer,
    inertia: wgpu::Buffer,
    gbest_rows: wgpu::Buffer,
    block_table: wgpu::Buffer,
    block_best: wgpu::Buffer,
    swarm_blocks: wgpu::Buffer,
    /// The bests kernels' uniform over the whole batch, ending an iteration…
    batch_bests: wgpu::Buffer,
    /// …and scoring the initial swarm.
    initial_bests: wgpu::Buffer,
}

impl Shared {
    fn allocate(
        ctx: &GpuContext,
        plan: &BatchPlan,
        params: &[SwarmParams],
        states: &[SwarmState],
        host: &[Control],
    ) -> Self {
        // The device keeps f32 bests: a kernel objective's fitness is f32, so its widened
        // values narrow back exactly.
        let pbest: Vec<f32> = states
            .iter()
            .flat_map(|s| s.pbest_fitness.iter().map(|&f| f as f32))
            .collect();
        let (total, swarms) = (plan.total, params.len());
        // Under comprehensive learning `social` holds the exemplar table, particles × dims.
        let learning = plan.params.update.refresh_gap().is_some();
        let (social, stalls) = if learning {
            let cat = |f: &dyn Fn(&SwarmState) -> &Vec<u32>| -> Vec<u32> {
                states.iter().flat_map(|s| f(s).iter().copied()).collect()
            };
            (cat(&|s| &s.exemplars), cat(&|s| &s.stalls))
        } else {
            (vec![0u32; total], vec![0u32])
        };
        Self {
            pbest_fitness: storage(ctx, "pbest-fitness", bytes_of(&pbest)),
            fitness: storage(ctx, "fitness", &vec![0u8; total * 4]),
            social: storage(ctx, "social", bytemuck::cast_slice(&social)),
            stalls: storage(ctx, "stalls", bytemuck::cast_slice(&stalls)),
            control: storage(ctx, "control", bytemuck::cast_slice(host)),
            swarm_of: storage(ctx, "swarm-of", bytemuck::cast_slice(&plan.swarm_of)),
            swarms: uniform(
                ctx,
                "swarms",
                bytemuck::bytes_of(&plan.swarms_uniform(params)),
            ),
            history: storage(
                ctx,
                "history",
                &vec![0u8; swarms * HISTORY_SLOTS as usize * 4],
            ),
            inertia: storage(ctx, "inertia", &vec![0u8; HISTORY_SLOTS as usize * 4]),
            gbest_rows: storage(ctx, "gbest-rows", &vec![0u8; swarms * plan.dims * 4]),
            block_table: storage(
                ctx,
                "gbest-block-table",
                bytemuck::cast_slice(&plan.block_table),
            ),
            block_best: storage(
                ctx,
                "gbest-block-best",
                &vec![0u8; plan.block_table.len() * 8],
            ),
            swarm_blocks: storage(
                ctx,
                "gbest-swarm-blocks",
                bytemuck::cast_slice(&plan.swarm_blocks),
            ),
            batch_bests: uniform(
                ctx,
                "bests-params",
                bytemuck::bytes_of(&plan.bests_params(0, total, 1)),
            ),
            initial_bests: uniform(
                ctx,
                "bests-params-initial",
                bytemuck::bytes_of(&plan.bests_params(0, total, 0)),
            ),
        }
    }
}

/// Each swarm's starting state (its resumed one, or a fresh one) and whether it was resumed.
fn starting_states(
    params: &[SwarmParams],
    resume: Vec<Option<SwarmState>>,
    dims: usize,
) -> (Vec<SwarmState>, Vec<bool>) {
    params
        .iter()
        .zip(resume)
        .map(|(p, r)| match r {
            Some(s) => (s, true),
            None => (initial_state(p, dims), false),
        })
        .unzip()
}

/// The control word of each swarm: a resumed swarm already at its end is done.
fn control_words(states: &[SwarmState], params: &[SwarmParams], resumed: &[bool]) -> Vec<Control> {
    states
        .iter()
        .zip(params)
        .zip(resumed)
        .map(|((s, p), &r)| {
            let done = s.iteration >= p.iterations
                || p.target_fitness
                    .is_some_and(|t| s.gbest_fitness <= f64::from(t));
            Control {
                iteration: s.iteration,
                done: (r && done) as u32,
                gbest_index: s.gbest_index,
                gbest_fitness: s.gbest_fitness as f32,
                links: s.links,
            }
        })
        .collect()
}

/// The swarms' positions, velocities and personal bests, laid end to end.
struct Rows {
    positions: Vec<f32>,
    velocities: Vec<f32>,
    pbest: Vec<f32>,
}

impl Rows {
    fn of(states: &[SwarmState]) -> Self {
        let cat = |f: &dyn Fn(&SwarmState) -> &Vec<f32>| -> Vec<f32> {
            states.iter().flat_map(|s| f(s).iter().copied()).collect()
        };
        Self {
            positions: cat(&|s| &s.positions),
            velocities: cat(&|s| &s.velocities),
            pbest: cat(&|s| &s.pbest_positions),
        }
    }
}

impl Chunk {
    /// Uploads the chunk of `len` particles from `start` and binds its kernels.
    fn bind(
        backend: &GpuBackend,
        plan: &BatchPlan,
        scorer: &dyn DeviceScorer,
        shared: &Shared,
        rows: &Rows,
        (start, len): (usize, usize),
    ) -> Result<Self, BackendError> {
        let (ctx, k, dims) = (&backend.ctx, &backend.kernels, plan.dims);
        let range = start * dims..(start + len) * dims;
        let positions = storage(ctx, "positions", bytes_of(&rows.positions[range.clone()]));
        let velocities = storage(ctx, "velocities", bytes_of(&rows.velocities[range.clone()]));
        let pbest = storage(ctx, "pbest", bytes_of(&rows.pbest[range]));
        let eval = scorer.pass(
            backend,
            &ChunkBindings {
                first: start,
                particles: len,
                positions: &positions,
                fitness: &shared.fitness,
                control: &shared.control,
                swarm_of: &shared.swarm_of,
            },
        )?;
        let update_params = plan.update_params(start, len);
        let update_params = uniform(ctx, "update-params", bytemuck::bytes_of(&update_params));
        let chunk_bests = uniform(
            ctx,
            "bests-params",
            bytemuck::bytes_of(&plan.bests_params(start, len, 1)),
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
                (4, &shared.social),
                (5, &shared.control),
                (6, &shared.inertia),
                (7, &shared.swarm_of),
                (8, &shared.swarms),
                (9, &shared.gbest_rows),
                (10, &shared.pbest_fitness),
            ],
        );
        let bests = bind(
            ctx,
            "pbest-update",
            &k.pbest_update,
            &[
                (0, &chunk_bests),
                (1, &positions),
                (2, &shared.fitness),
                (3, &pbest),
                (4, &shared.pbest_fitness),
                (5, &shared.control),
                (8, &shared.swarm_of),
                (14, &shared.stalls),
            ],
        );
        let gather = plan.gathered.then(|| {
            bind(
                ctx,
                "gbest-gather",
                &k.gbest_gather,
                &[
                    (0, &chunk_bests),
                    (3, &pbest),
                    (5, &shared.control),
                    (9, &shared.swarms),
                    (10, &shared.gbest_rows),
                ],
            )
        });
        let sum = matches!(plan.params.update, UpdateRule::Competitive { .. }).then(|| {
            bind(
                ctx,
                "swarm-sum",
                &k.swarm_sum,
                &[
                    (0, &chunk_bests),
                    (3, &pbest),
                    (9, &shared.swarms),
                    (10, &shared.gbest_rows),
                ],
            )
        });
        Ok(Chunk {
            len,
            update_params,
            sum,
            positions,
            velocities,
            pbest,
            eval,
            update,
            bests,
            gather,
            update_grid: plan.grid_of(len * dims.div_ceil(2)),
            elements_grid: plan.grid_of(len * dims),
        })
    }
}

impl Groups {
    /// Binds the batch-wide kernels: the reductions and the local social bests (whose swarms
    /// are one chunk, `first_chunk`, whose positions the nearest neighbourhoods measure).
    fn bind(backend: &GpuBackend, plan: &BatchPlan, shared: &Shared, first_chunk: &Chunk) -> Self {
        let (ctx, k) = (&backend.ctx, &backend.kernels);
        let blocks_group = |params: &wgpu::Buffer| {
            bind(
                ctx,
                "gbest-blocks",
                &k.gbest_blocks,
                &[
                    (0, params),
                    (2, &shared.fitness),
                    (4, &shared.pbest_fitness),
                    (5, &shared.control),
                    (9, &shared.swarms),
                    (11, &shared.block_table),
                    (12, &shared.block_best),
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
                    (2, &shared.fitness),
                    (4, &shared.pbest_fitness),
                    (5, &shared.control),
                    (6, &shared.history),
                    (9, &shared.swarms),
                    (12, &shared.block_best),
                    (13, &shared.swarm_blocks),
                ],
            )
        };
        Groups {
            blocks: plan.blocked.then(|| {
                (
                    blocks_group(&shared.initial_bests),
                    blocks_group(&shared.batch_bests),
                )
            }),
            gbest_initial: reduce_group(&shared.initial_bests),
            gbest: reduce_group(&shared.batch_bests),
            local: bind(
                ctx,
                "local-social",
                &k.local_social,
                &[
                    (0, &shared.batch_bests),
                    (1, &first_chunk.positions),
                    (4, &shared.pbest_fitness),
                    (5, &shared.control),
                    (7, &shared.social),
                    (8, &shared.swarm_of),
                    (9, &shared.swarms),
                ],
            ),
            refresh: plan.params.update.refresh_gap().map(|_| {
                bind(
                    ctx,
                    "exemplar-refresh",
                    &k.exemplar_refresh,
                    &[
                        (0, &shared.batch_bests),
                        (4, &shared.pbest_fitness),
                        (5, &shared.control),
                        (7, &shared.social),
                        (8, &shared.swarm_of),
                        (9, &shared.swarms),
                        (14, &shared.stalls),
                    ],
                )
            }),
        }
    }
}

impl<'a> GpuBatch<'a> {
    /// Uploads (or initialises) the swarms of `params` (with `resume` states where given) on
    /// one objective, and evaluates the new ones: the plan first (every refusal before any
    /// allocation), then the buffers, the bind groups and the initial dispatch.
    pub fn new(
        backend: &'a GpuBackend,
        objective: &dyn KernelObjective,
        params: &[SwarmParams],
        resume: Vec<Option<SwarmState>>,
    ) -> Result<Self, BackendError> {
        let limits = backend.limits();
        let plan = BatchPlan::new(
            params,
            objective.twin().dims(),
            objective.scratch_per_particle(),
            &limits,
        )?;
        if matches!(plan.params.update, UpdateRule::Competitive { .. }) {
            // swarm_sum adds a swarm's particles in one loop per (swarm, dimension).
            let largest = plan.sizes.iter().copied().max().unwrap_or(0);
            backend.loop_budget(
                "the competitive swarm's sum of positions",
                largest as u64 + 2,
            )?;
        }
        if plan.params.update.refresh_gap().is_some() {
            // exemplar_refresh draws one Philox block (ten rounds) per dimension in one loop.
            backend.loop_budget(
                "comprehensive learning's exemplar refresh",
                plan.dims as u64 * 12 + 12,
            )?;
        }
        let scorer = objective.upload(backend, plan.total.min(plan.per_chunk))?;
        let (states, resumed) = starting_states(params, resume, plan.dims);
        let host = control_words(&states, params, &resumed);
        let shared = Shared::allocate(&backend.ctx, &plan, params, &states, &host);
        let rows = Rows::of(&states);
        let chunks = plan
            .chunks()
            .into_iter()
            .map(|chunk| Chunk::bind(backend, &plan, scorer.as_ref(), &shared, &rows, chunk))
            .collect::<Result<Vec<_>, _>>()?;
        let groups = Groups::bind(backend, &plan, &shared, &chunks[0]);
        let plan_learning = plan.params.update.refresh_gap().is_some();
        let mut batch = Self {
            backend,
            particles_grid: plan.grid_of(plan.total),
            gather_grid: plan.grid_of(params.len() * plan.dims),
            blocks_grid: plan.grid_of_groups(plan.block_table.len()),
            plan,
            chunks,
            pbest_fitness: shared.pbest_fitness,
            control: shared.control,
            history: shared.history,
            inertia: shared.inertia,
            learners: plan_learning.then(|| (shared.social.clone(), shared.stalls.clone())),
            groups,
            host,
        };
        batch.initialise(&resumed, &shared.fitness)?;
        Ok(batch)
    }

    /// Iteration 0 of the new swarms (evaluate; their personal bests are their positions; the
    /// global bests), and every swarm's social inputs, since resumed swarms' rows and ring
    /// neighbours are not on the device yet.
    fn initialise(&mut self, resumed: &[bool], fitness: &wgpu::Buffer) -> Result<(), BackendError> {
        let ctx = &self.backend.ctx;
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        if resumed.iter().any(|r| !r) {
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                self.dispatch_eval(&mut pass);
            }
            for (k, _) in resumed.iter().enumerate().filter(|(_, r)| !**r) {
                let (off, n) = (
                    (self.plan.firsts[k] * 4) as u64,
                    (self.plan.sizes[k] * 4) as u64,
                );
                encoder.copy_buffer_to_buffer(fitness, off, &self.pbest_fitness, off, n);
            }
            let mut pass = encoder.begin_compute_pass(&Default::default());
            self.dispatch_gbest(&mut pass, true);
        }
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            self.dispatch_social(&mut pass);
        }
        self.host = self.read_control(encoder)?;
        Ok(())
    }

    fn total(&self) -> u32 {
        self.plan.sizes.iter().sum::<usize>() as u32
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
        pass.dispatch_workgroups(self.plan.sizes.len() as u32, 1, 1);
    }

    /// What the next update reads of the other particles: the local social bests, (with several
    /// chunks) each swarm's global-best row, or (competitive) each swarm's sum of positions.
    fn dispatch_social(&self, pass: &mut wgpu::ComputePass<'_>) {
        let k = &self.backend.kernels;
        if !matches!(self.plan.params.topology, Topology::Global) {
            pass.set_pipeline(&k.local_social);
            pass.set_bind_group(0, &self.groups.local, &[]);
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
            if let Some(sum) = &c.sum {
                pass.set_pipeline(&k.swarm_sum);
                pass.set_bind_group(0, sum, &[]);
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
        if let Some(refresh) = &self.groups.refresh {
            pass.set_pipeline(&k.exemplar_refresh);
            pass.set_bind_group(0, refresh, &[]);
            let (x, y) = self.particles_grid;
            pass.dispatch_workgroups(x, y, 1);
        }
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
            &[(
                &self.control,
                (self.plan.sizes.len() * CONTROL_BYTES) as u64,
            )],
        )?;
        Ok(bytemuck::pod_collect_to_vec(&out[0]))
    }

    /// Puts particles of swarm `k` somewhere new between calls ([`SwarmState::replace`]):
    /// writes their position and personal-best rows and fitness, reads back the swarm's
    /// personal-best fitness to choose its global best again as the reduction would, writes its
    /// control word, and recomputes what the next update reads of the others.
    fn replace(&mut self, k: usize, replacements: &[Replacement]) -> Result<(), BackendError> {
        let (first, n, dims) = (self.plan.firsts[k], self.plan.sizes[k], self.plan.dims);
        check_replacements(n, dims, replacements)?;
        let ctx = &self.backend.ctx;
        for r in replacements {
            let at = first + r.index;
            let chunk = &self.chunks[at / self.plan.per_chunk];
            let row = ((at % self.plan.per_chunk) * dims * 4) as u64;
            ctx.queue
                .write_buffer(&chunk.positions, row, bytes_of(&r.position));
            ctx.queue
                .write_buffer(&chunk.pbest, row, bytes_of(&r.position));
            ctx.queue.write_buffer(
                &self.pbest_fitness,
                (at * 4) as u64,
                bytes_of(&[r.fitness as f32]),
            );
        }
        let encoder = ctx.device.create_command_encoder(&Default::default());
        let pbest = read_back(
            ctx,
            encoder,
            &[(&self.pbest_fitness, ((first + n) * 4) as u64)],
        )?;
        let pbest: Vec<f32> = bytemuck::pod_collect_to_vec(&pbest[0]);
        let pbest: Vec<f64> = pbest[first..first + n]
            .iter()
            .map(|&f| f64::from(f))
            .collect();
        let (g, gf) = global_best(&pbest);
        let c = &mut self.host[k];
        (c.gbest_index, c.gbest_fitness) = (g as u32, gf as f32);
        let target = self.plan.params.target_fitness;
        c.done = (c.done != 0 || target.is_some_and(|t| gf <= f64::from(t))) as u32;
        ctx.queue.write_buffer(
            &self.control,
            (k * CONTROL_BYTES) as u64,
            bytemuck::bytes_of(&self.host[k]),
        );
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            self.dispatch_social(&mut pass);
        }
        self.host = self.read_control(encoder)?;
        Ok(())
    }

    /// From the next move on, a constant inertia weight and accelerations c1, c2 for every
    /// swarm: the plan's settings, whose inertia the next call writes, and each chunk's update
    /// uniform rewritten.
    fn set_coefficients(&mut self, inertia: f32, c1: f32, c2: f32) {
        let p = &mut self.plan.params;
        p.inertia = psonn_fallback::Inertia::Constant(inertia);
        (p.c1, p.c2) = (c1, c2);
        for (c, (start, len)) in self.chunks.iter().zip(self.plan.chunks()) {
            let params = self.plan.update_params(start, len);
            self.backend
                .ctx
                .queue
                .write_buffer(&c.update_params, 0, bytemuck::bytes_of(&params));
        }
    }

    fn swarm_finished(&self, k: usize) -> bool {
        let c = &self.host[k];
        c.done != 0
            || c.iteration >= self.plan.params.iterations
            || self
                .plan
                .params
                .target_fitness
                .is_some_and(|t| c.gbest_fitness <= t)
    }
}

impl ResidentBatch for GpuBatch<'_> {
    fn gbest_fitness(&self) -> Vec<f64> {
        self.host
            .iter()
            .map(|c| f64::from(c.gbest_fitness))
            .collect()
    }

    fn iteration(&self) -> u32 {
        self.host.iter().map(|c| c.iteration).max().unwrap_or(0)
    }

    fn finished(&self) -> bool {
        (0..self.plan.sizes.len()).all(|k| self.swarm_finished(k))
    }

    fn run(&mut self, max_iterations: u32) -> Result<Vec<Vec<f64>>, BackendError> {
        let starts: Vec<u32> = self.host.iter().map(|c| c.iteration).collect();
        let lowest = (0..self.plan.sizes.len())
            .filter(|&k| !self.swarm_finished(k))
            .map(|k| starts[k])
            .min();
        let Some(lowest) = lowest.filter(|_| max_iterations > 0) else {
            return Ok(vec![Vec::new(); self.plan.sizes.len()]);
        };
        let highest = (0..self.plan.sizes.len())
            .filter(|&k| !self.swarm_finished(k))
            .map(|k| starts[k])
            .max()
            .unwrap_or(lowest);
        // Every swarm's next k iterations must fit the inertia and history rings.
        let k = max_iterations
            .min(HISTORY_SLOTS - (highest - lowest))
            .min(self.plan.params.iterations - lowest);
        let mut slots = vec![0.0f32; HISTORY_SLOTS as usize];
        for i in lowest + 1..=highest + k {
            slots[(i % HISTORY_SLOTS) as usize] =
                self.plan.params.inertia.at(i, self.plan.params.iterations);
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
        let n = self.plan.sizes.len();
        let out = read_back(
            ctx,
            encoder,
            &[
                (&self.control, (n * CONTROL_BYTES) as u64),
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
                    .map(|i| f64::from(history[base + (i % HISTORY_SLOTS) as usize]))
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
            (
                &self.control,
                (self.plan.sizes.len() * CONTROL_BYTES) as u64,
            ),
        ];
        if let Some((exemplars, stalls)) = &self.learners {
            copies.extend([
                (exemplars, (total * self.plan.dims * 4) as u64),
                (stalls, (total * 4) as u64),
            ]);
        }
        let heads = copies.len();
        for c in &self.chunks {
            let bytes = (c.len * self.plan.dims * 4) as u64;
            copies.extend([
                (&c.positions, bytes),
                (&c.velocities, bytes),
                (&c.pbest, bytes),
            ]);
        }
        let encoder = ctx.device.create_command_encoder(&Default::default());
        let out = read_back(ctx, encoder, &copies)?;
        let floats = |b: &[u8]| -> Vec<f32> { bytemuck::pod_collect_to_vec(b) };
        let words = |b: &[u8]| -> Vec<u32> { bytemuck::pod_collect_to_vec(b) };
        let pf = floats(&out[0]);
        let control: Vec<Control> = bytemuck::pod_collect_to_vec(&out[1]);
        let (exemplars, stalls) = match self.learners {
            Some(_) => (words(&out[2]), words(&out[3])),
            None => (Vec::new(), Vec::new()),
        };
        // The chunks laid end to end again: whole-batch positions, velocities, personal bests.
        let (mut pos, mut vel, mut pb) = (Vec::new(), Vec::new(), Vec::new());
        for arrays in out[heads..].chunks_exact(3) {
            pos.extend(floats(&arrays[0]));
            vel.extend(floats(&arrays[1]));
            pb.extend(floats(&arrays[2]));
        }
        let d = self.plan.dims;
        Ok((0..self.plan.sizes.len())
            .map(|k| {
                let (f, n) = (self.plan.firsts[k], self.plan.sizes[k]);
                SwarmState {
                    iteration: control[k].iteration,
                    positions: pos[f * d..(f + n) * d].to_vec(),
                    velocities: vel[f * d..(f + n) * d].to_vec(),
                    pbest_positions: pb[f * d..(f + n) * d].to_vec(),
                    pbest_fitness: pf[f..f + n].iter().map(|&x| f64::from(x)).collect(),
                    gbest_index: control[k].gbest_index,
                    gbest_fitness: f64::from(control[k].gbest_fitness),
                    links: control[k].links,
                    exemplars: exemplars.get(f * d..(f + n) * d).unwrap_or(&[]).to_vec(),
                    stalls: stalls.get(f..f + n).unwrap_or(&[]).to_vec(),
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
        objective: &dyn KernelObjective,
        params: SwarmParams,
        resume: Option<SwarmState>,
    ) -> Result<Self, BackendError> {
        Ok(Self {
            batch: GpuBatch::new(backend, objective, &[params], vec![resume])?,
        })
    }
}

impl ResidentSwarm for GpuSwarm<'_> {
    fn run(&mut self, max_iterations: u32) -> Result<Vec<f64>, BackendError> {
        Ok(self.batch.run(max_iterations)?.swap_remove(0))
    }

    fn iteration(&self) -> u32 {
        self.batch.host[0].iteration
    }

    fn finished(&self) -> bool {
        self.batch.swarm_finished(0)
    }

    fn gbest_fitness(&self) -> f64 {
        f64::from(self.batch.host[0].gbest_fitness)
    }

    fn state(&mut self) -> Result<SwarmState, BackendError> {
        Ok(self.batch.states()?.swap_remove(0))
    }

    fn replace(&mut self, replacements: &[Replacement]) -> Result<(), BackendError> {
        self.batch.replace(0, replacements)
    }

    fn set_coefficients(&mut self, inertia: f32, c1: f32, c2: f32) -> Result<(), BackendError> {
        self.batch.set_coefficients(inertia, c1, c2);
        Ok(())
    }
}
