//! A swarm resident on the device: positions, velocities, personal bests, the data and the
//! control word stay in device memory; the host submits up to [`HISTORY_SLOTS`] iterations per
//! command buffer and reads back only the control word and the global-best history.

use psonn_fallback::pso_update::initial_position;
use psonn_fallback::{philox, SwarmParams, SwarmState, Topology};

use super::buffers::{bind, grid, read_back, storage, uniform};
use super::uniforms::{BestsParams, Control, UpdateParams};
use super::{bytes_of, padded, GpuBackend};
use crate::backend::{ResidentSwarm, SwarmJob};
use crate::error::BackendError;

/// Iterations per submission; also the size of the history and inertia rings.
pub const HISTORY_SLOTS: u32 = 256;

struct Groups {
    begin: wgpu::BindGroup,
    update: wgpu::BindGroup,
    eval: wgpu::BindGroup,
    bests: wgpu::BindGroup,
    gbest: wgpu::BindGroup,
    ring: wgpu::BindGroup,
}

/// The device-resident swarm.
pub struct GpuSwarm<'a> {
    backend: &'a GpuBackend,
    params: SwarmParams,
    dims: usize,
    positions: wgpu::Buffer,
    velocities: wgpu::Buffer,
    pbest: wgpu::Buffer,
    pbest_fitness: wgpu::Buffer,
    control: wgpu::Buffer,
    history: wgpu::Buffer,
    inertia: wgpu::Buffer,
    groups: Groups,
    host: Control,
}

impl<'a> GpuSwarm<'a> {
    /// Uploads (or initialises) the swarm and evaluates it.
    pub fn new(backend: &'a GpuBackend, job: SwarmJob<'a>) -> Result<Self, BackendError> {
        let (layout, data, params) = (job.layout, job.train, job.params);
        let dims = layout.params();
        let n = params.particles;
        let swarm_bytes = (n * dims * 4) as u64;
        backend.fits("the swarm's positions", swarm_bytes)?;
        backend.fits("the training inputs", (data.x.len() * 4) as u64)?;
        backend.fits("the training targets", (data.y.len() * 4) as u64)?;
        let ctx = &backend.ctx;
        let resumed = job.resume.is_some();
        let state = match job.resume {
            Some(s) => s,
            None => {
                let key = philox::key(params.seed);
                let mut positions = vec![0.0; n * dims];
                for (i, x) in positions.chunks_exact_mut(dims).enumerate() {
                    initial_position(key, i as u32, params.init_min, params.init_max, x);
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
        };
        let done = state.iteration >= params.iterations
            || params
                .target_fitness
                .is_some_and(|t| state.gbest_fitness <= t);
        let control_init = Control {
            iteration: state.iteration,
            done: (resumed && done) as u32,
            gbest_index: state.gbest_index,
            gbest_fitness: state.gbest_fitness,
        };
        let positions = storage(ctx, "positions", bytes_of(&state.positions));
        let velocities = storage(ctx, "velocities", bytes_of(&state.velocities));
        let pbest = storage(ctx, "pbest", bytes_of(&state.pbest_positions));
        let pbest_fitness = storage(ctx, "pbest-fitness", bytes_of(&state.pbest_fitness));
        let fitness = storage(ctx, "fitness", &vec![0u8; n * 4]);
        let social = storage(ctx, "social", &vec![0u8; n * 4]);
        let control = storage(ctx, "control", bytemuck::bytes_of(&control_init));
        let history = storage(ctx, "history", &vec![0u8; HISTORY_SLOTS as usize * 4]);
        let inertia = storage(ctx, "inertia", &vec![0u8; HISTORY_SLOTS as usize * 4]);
        let xs = storage(ctx, "xs", &padded(&data.x));
        let ys = storage(ctx, "ys", &padded(&data.y));
        let eval_params = uniform(
            ctx,
            "eval-params",
            bytemuck::bytes_of(&GpuBackend::eval_params(layout, n as u32, 0, data.len)),
        );
        let (global, radius) = match params.topology {
            Topology::Global => (1, 0),
            Topology::Ring { radius } => (0, radius),
        };
        let update_params = UpdateParams {
            particles: n as u32,
            dims: dims as u32,
            pairs: dims.div_ceil(2) as u32,
            global_topology: global,
            seed_lo: params.seed as u32,
            seed_hi: (params.seed >> 32) as u32,
            zero: 0,
            inertia_slots: HISTORY_SLOTS,
            c1: params.c1,
            c2: params.c2,
            v_max: params.v_max,
            x_min: params.x_min,
            x_max: params.x_max,
            pad: [0; 3],
        };
        let update_params = uniform(ctx, "update-params", bytemuck::bytes_of(&update_params));
        let bests_params = BestsParams {
            particles: n as u32,
            dims: dims as u32,
            total_iterations: params.iterations,
            history_slots: HISTORY_SLOTS,
            radius,
            has_target: params.target_fitness.is_some() as u32,
            target: params.target_fitness.unwrap_or(0.0),
            pad: 0,
        };
        let bests_params = uniform(ctx, "bests-params", bytemuck::bytes_of(&bests_params));
        let k = &backend.kernels;
        let groups = Groups {
            begin: bind(ctx, "begin-iteration", &k.begin_iteration, &[(5, &control)]),
            update: bind(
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
                ],
            ),
            eval: bind(
                ctx,
                "mlp-eval",
                backend.eval_kernel(n).1,
                &[
                    (0, &eval_params),
                    (1, &positions),
                    (2, &xs),
                    (3, &ys),
                    (4, &fitness),
                    (5, &control),
                ],
            ),
            bests: bind(
                ctx,
                "pbest-gbest",
                &k.pbest_update,
                &[
                    (0, &bests_params),
                    (1, &positions),
                    (2, &fitness),
                    (3, &pbest),
                    (4, &pbest_fitness),
                    (5, &control),
                ],
            ),
            gbest: bind(
                ctx,
                "gbest-reduce",
                &k.gbest_reduce,
                &[
                    (0, &bests_params),
                    (4, &pbest_fitness),
                    (5, &control),
                    (6, &history),
                ],
            ),
            ring: bind(
                ctx,
                "ring-social",
                &k.ring_social,
                &[(0, &bests_params), (4, &pbest_fitness), (7, &social)],
            ),
        };
        let mut swarm = Self {
            backend,
            params,
            dims,
            positions,
            velocities,
            pbest,
            pbest_fitness,
            control,
            history,
            inertia,
            groups,
            host: control_init,
        };
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        if !resumed {
            // Iteration 0: evaluate the initial swarm; the personal bests are the positions.
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                swarm.dispatch_eval(&mut pass);
            }
            encoder.copy_buffer_to_buffer(&fitness, 0, &swarm.pbest_fitness, 0, (n * 4) as u64);
            let mut pass = encoder.begin_compute_pass(&Default::default());
            swarm.dispatch_gbest(&mut pass);
        }
        if global == 0 {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            swarm.dispatch_ring(&mut pass);
        }
        swarm.host = swarm.read_control(encoder)?;
        Ok(swarm)
    }
}

impl GpuSwarm<'_> {
    fn particles(&self) -> u32 {
        self.params.particles as u32
    }

    fn max_groups(&self) -> u32 {
        self.backend
            .ctx
            .device
            .limits()
            .max_compute_workgroups_per_dimension
    }

    fn dispatch_eval(&self, pass: &mut wgpu::ComputePass<'_>) {
        let (shape, pipeline) = self.backend.eval_kernel(self.params.particles);
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &self.groups.eval, &[]);
        let (x, y) = self.backend.eval_grid(shape, self.particles());
        pass.dispatch_workgroups(x, y, 1);
    }

    fn dispatch_gbest(&self, pass: &mut wgpu::ComputePass<'_>) {
        pass.set_pipeline(&self.backend.kernels.gbest_reduce);
        pass.set_bind_group(0, &self.groups.gbest, &[]);
        pass.dispatch_workgroups(1, 1, 1);
    }

    fn dispatch_ring(&self, pass: &mut wgpu::ComputePass<'_>) {
        pass.set_pipeline(&self.backend.kernels.ring_social);
        pass.set_bind_group(0, &self.groups.ring, &[]);
        let (x, y) = grid(self.particles().div_ceil(64), self.max_groups());
        pass.dispatch_workgroups(x, y, 1);
    }

    /// One synchronous iteration: advance the counter, move, evaluate, personal bests, global
    /// best, ring social bests. Each kernel is a no-op once the control word says done.
    fn encode_iteration(&self, pass: &mut wgpu::ComputePass<'_>) {
        let k = &self.backend.kernels;
        pass.set_pipeline(&k.begin_iteration);
        pass.set_bind_group(0, &self.groups.begin, &[]);
        pass.dispatch_workgroups(1, 1, 1);
        pass.set_pipeline(&k.pso_update);
        pass.set_bind_group(0, &self.groups.update, &[]);
        let pairs = self.dims.div_ceil(2) as u32;
        let (x, y) = grid((self.particles() * pairs).div_ceil(64), self.max_groups());
        pass.dispatch_workgroups(x, y, 1);
        self.dispatch_eval(pass);
        pass.set_pipeline(&k.pbest_update);
        pass.set_bind_group(0, &self.groups.bests, &[]);
        let (x, y) = grid(self.particles().div_ceil(64), self.max_groups());
        pass.dispatch_workgroups(x, y, 1);
        self.dispatch_gbest(pass);
        if matches!(self.params.topology, Topology::Ring { .. }) {
            self.dispatch_ring(pass);
        }
    }

    fn read_control(&self, encoder: wgpu::CommandEncoder) -> Result<Control, BackendError> {
        let out = read_back(&self.backend.ctx, encoder, &[(&self.control, 16)])?;
        Ok(bytemuck::pod_read_unaligned(&out[0]))
    }
}

impl ResidentSwarm for GpuSwarm<'_> {
    fn run(&mut self, max_iterations: u32) -> Result<Vec<f32>, BackendError> {
        if self.finished() || max_iterations == 0 {
            return Ok(Vec::new());
        }
        let start = self.host.iteration;
        let k = max_iterations
            .min(HISTORY_SLOTS)
            .min(self.params.iterations - start);
        // The inertia of the next k iterations, computed on the host as on the CPU backend.
        let mut slots = vec![0.0f32; HISTORY_SLOTS as usize];
        for i in start + 1..=start + k {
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
        let out = read_back(
            ctx,
            encoder,
            &[
                (&self.control, 16),
                (&self.history, (HISTORY_SLOTS * 4) as u64),
            ],
        )?;
        let control: Control = bytemuck::pod_read_unaligned(&out[0]);
        let history: &[f32] = bytemuck::cast_slice(&out[1]);
        let done_now = control.iteration.saturating_sub(start);
        if done_now > k {
            return Err(BackendError::Internal(format!(
                "the device reports iteration {} after {k} iterations from {start}",
                control.iteration
            )));
        }
        self.host = control;
        Ok((start + 1..=control.iteration)
            .map(|i| history[(i % HISTORY_SLOTS) as usize])
            .collect())
    }

    fn iteration(&self) -> u32 {
        self.host.iteration
    }

    fn finished(&self) -> bool {
        self.host.done != 0
            || self.host.iteration >= self.params.iterations
            || self
                .params
                .target_fitness
                .is_some_and(|t| self.host.gbest_fitness <= t)
    }

    fn gbest_fitness(&self) -> f32 {
        self.host.gbest_fitness
    }

    fn state(&mut self) -> Result<SwarmState, BackendError> {
        let ctx = &self.backend.ctx;
        let bytes = (self.params.particles * self.dims * 4) as u64;
        let encoder = ctx.device.create_command_encoder(&Default::default());
        let out = read_back(
            ctx,
            encoder,
            &[
                (&self.positions, bytes),
                (&self.velocities, bytes),
                (&self.pbest, bytes),
                (&self.pbest_fitness, (self.params.particles * 4) as u64),
                (&self.control, 16),
            ],
        )?;
        let floats = |b: &[u8]| bytemuck::cast_slice::<u8, f32>(b).to_vec();
        let control: Control = bytemuck::pod_read_unaligned(&out[4]);
        Ok(SwarmState {
            iteration: control.iteration,
            positions: floats(&out[0]),
            velocities: floats(&out[1]),
            pbest_positions: floats(&out[2]),
            pbest_fitness: floats(&out[3]),
            gbest_index: control.gbest_index,
            gbest_fitness: control.gbest_fitness,
        })
    }
}
