//! The GPU backend: WGSL compute shaders through wgpu, the whole swarm resident on the device.
//!
//! Kernel shapes: the network evaluation in one of four shapes chosen by size and width
//! ([`EvalShape`]: a workgroup per particle, a thread per particle, samples split over
//! workgroups, or neurons over the lanes for wide layers), one invocation per (particle,
//! dimension pair) for the update; personal bests one invocation per (particle, dimension); the
//! global best one workgroup of 256 per swarm (after one per block of 4,096 particles for larger
//! swarms). Nothing outside the backend sees a wgpu type: the kernel objectives'
//! device halves (`backend::objective`) build their passes through [`DeviceScorer`].

mod buffers;
mod context;
mod eval_pass;
mod kernels;
mod plan;
mod resident;
mod shape;
pub mod twins;
mod uniforms;

pub use context::{adapters, AdapterSummary, GpuContext};
pub use eval_pass::{ChunkBindings, DeviceScorer, EvalBuffers, EvalPass};
pub use kernels::{
    mlp_eval_contract, mlp_eval_wgsl, wide_regions, WideSizes, MAX_PRIVATE_WIDTH, MLP_EVAL_WGSL,
    PSO_BESTS_WGSL, PSO_UPDATE_WGSL, SWARM_MODULES,
};
pub use shape::{EvalShape, SPLIT_SHAPE_MAX_PARTICLES, THREAD_SHAPE_MIN_PARTICLES};
pub(crate) use twins::layout_of;
pub use twins::{Constant, Contract, ShaderModule, Twin};
pub use uniforms::SampleSet;

use super::cpu::CpuBackend;
use super::{
    swarms_in_turn, Agreement, Backend, BackendInfo, KernelObjective, Objective, ResidentBatch,
    ResidentSwarm, SeriesBatch, SwarmJob, SwarmParams, SwarmState,
};
use crate::error::BackendError;
use crate::net::{MlpLayout, OutputActivation};
use buffers::read_back;
use kernels::Kernels;
use uniforms::{Control, EvalParams};

/// Loop iterations after which Mesa's llvmpipe ends a shader loop (its gallivm safety limit).
pub const CPU_DRIVER_LOOP_CAP: u64 = 65_535;
/// Most layers (input and output included) the GPU kernels take: every depth a layout may have
/// (the uniforms' layer arrays are this long).
pub const MAX_GPU_LAYERS: usize = crate::net::MAX_LAYERS;

/// A device with its compiled pipelines.
pub struct GpuBackend {
    ctx: GpuContext,
    kernels: Kernels,
    /// Largest storage binding used, in bytes (the device's limit unless lowered for tests).
    max_binding: u64,
    /// The evaluation's kernel shape; `None`: by size.
    shape: Option<EvalShape>,
    /// Most workgroups per grid dimension (the device's limit unless lowered for tests).
    max_workgroups: u32,
    /// Where the objectives without a kernel run, made on first use (a thread pool that most
    /// GPU runs never need)…
    host: std::sync::OnceLock<CpuBackend>,
    /// …on this many threads (0: every core; a service worker's share, `--threads`).
    host_threads: usize,
    /// The loop iterations one invocation may run: a CPU driver's cap (lowered for tests), none
    /// on hardware.
    loop_cap: Option<u64>,
}

impl GpuBackend {
    /// Opens an adapter (see [`GpuContext::open`]) and compiles the shaders.
    pub fn new(filter: Option<&str>, hardware_only: bool) -> Result<Self, BackendError> {
        let ctx = GpuContext::open(filter, hardware_only)?;
        let kernels = Kernels::build(&ctx.device)?;
        let limits = ctx.device.limits();
        let loop_cap =
            (!context::is_hardware(ctx.adapter.device_type)).then_some(CPU_DRIVER_LOOP_CAP);
        let max_binding = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        Ok(Self {
            ctx,
            kernels,
            max_binding,
            shape: None,
            max_workgroups: limits.max_compute_workgroups_per_dimension,
            host: std::sync::OnceLock::new(),
            host_threads: 0,
            loop_cap,
        })
    }

    /// Lowers the workgroups per grid dimension psonn plans with, so tests can force every
    /// dispatch onto a 2-D grid. Part of every build (not a feature of the tests').
    #[doc(hidden)]
    pub fn with_max_workgroups(mut self, per_dimension: u32) -> Self {
        self.max_workgroups = per_dimension.clamp(1, self.max_workgroups);
        self
    }

    /// The CPU threads of the host work beside this device's (0: every core).
    pub fn set_host_threads(&mut self, threads: usize) {
        self.host_threads = threads;
    }

    /// Fixes the evaluation's kernel shape (`None`: chosen by size), for benches and tests.
    pub fn set_eval_shape(&mut self, shape: Option<EvalShape>) {
        self.shape = shape;
    }

    /// Lowers the loop iterations one invocation may run (on any adapter), so tests can force
    /// the kernels that split their work under a CPU driver's cap to split it.
    #[doc(hidden)]
    pub fn with_loop_cap(mut self, loops: u64) -> Self {
        self.loop_cap = Some(self.loop_cap.map_or(loops, |cap| cap.min(loops)));
        self
    }

    /// Lowers the largest storage binding psonn plans with, so tests can force the chunked path.
    #[doc(hidden)]
    pub fn with_max_binding(mut self, bytes: u64) -> Self {
        self.max_binding = bytes.min(self.max_binding);
        self
    }

    /// Destroys the device now: every later call on it, and every swarm on it, ends with an error
    /// that names the loss (the test of that path).
    #[doc(hidden)]
    pub fn destroy(&self) {
        self.ctx.device.destroy();
    }

    /// The adapter's name.
    pub fn adapter_name(&self) -> &str {
        &self.ctx.adapter.name
    }

    /// Bit-identical to the CPU backend on Vulkan lavapipe; within the stated bounds elsewhere.
    pub fn agreement(&self) -> Agreement {
        if context::is_lavapipe(&self.ctx.adapter) {
            Agreement::BitIdentical
        } else {
            Agreement::Bounded
        }
    }

    /// Every layout the CPU backend takes has a kernel (depths up to `net::MAX_LAYERS`, the
    /// uniform's 16 layer slots; any width, wide ones in workgroup memory, see
    /// `wide_sizes`).
    pub fn check_layout(&self, layout: &MlpLayout) -> Result<(), BackendError> {
        if layout.layers.len() > MAX_GPU_LAYERS {
            return Err(BackendError::Unavailable(format!(
                "the GPU kernels take up to {MAX_GPU_LAYERS} layers, got {:?}; use ⟨backend=cpu⟩",
                layout.layers
            )));
        }
        Ok(())
    }

    /// The wide kernel's sizes for `layout`: it keeps two layers' activations of up to 8 samples
    /// at once (as many as fit) and the 64 lane sums in workgroup memory; refused when even one
    /// sample's do not fit.
    fn wide_sizes(&self, layout: &MlpLayout) -> Result<WideSizes, BackendError> {
        let (even, odd) = wide_regions(&layout.layers);
        let bytes = |samples: usize| (((even + odd) * samples + 65) * 4) as u64;
        let available = self.ctx.device.limits().max_compute_workgroup_storage_size as u64;
        match [8, 4, 2, 1].into_iter().find(|&n| bytes(n) <= available) {
            Some(samples) => Ok((even, odd, samples)),
            None => Err(BackendError::TooLarge {
                what: format!(
                    "the activations of {:?} (workgroup memory on {})",
                    layout.layers, self.ctx.adapter.name
                ),
                needed: bytes(1),
                available,
            }),
        }
    }

    /// CPU Vulkan drivers (Mesa's llvmpipe) end any shader loop after [`CPU_DRIVER_LOOP_CAP`]
    /// iterations in one invocation and carry on with wrong numbers, reporting nothing (measured:
    /// a SCARA step response of 72,000 loop iterations came back as garbage, one of 36,000 was
    /// bit-identical to the CPU). On such an adapter a job whose invocation would loop more is
    /// refused (or split by the kernel, where it can: [`Self::loop_cap`]); hardware GPUs have
    /// no such cap.
    pub fn loop_budget(&self, what: &str, iterations: u64) -> Result<(), BackendError> {
        match self.loop_cap {
            Some(cap) if iterations > cap => Err(self.past_loop_cap(what, iterations, cap)),
            _ => Ok(()),
        }
    }

    /// The refusal of `what`, which needs about `iterations` loop iterations an invocation, on
    /// this adapter, whose cap is `cap`.
    pub fn past_loop_cap(&self, what: &str, iterations: u64, cap: u64) -> BackendError {
        BackendError::Unavailable(format!(
            "{what} needs about {iterations} loop iterations per shader invocation, but {} ends shader loops after {cap}; use ⟨backend=cpu⟩",
            self.ctx.adapter.name
        ))
    }

    /// The loop iterations one shader invocation may run on this adapter: a CPU driver's cap
    /// ([`CPU_DRIVER_LOOP_CAP`]), none on a hardware GPU.
    pub fn loop_cap(&self) -> Option<u64> {
        self.loop_cap
    }

    /// What one sample's forward pass and squared error in `mlp_eval.wgsl` counts against a CPU
    /// driver's loop cap: 6 + n₀ + Σ_layers (n_out·(n_in − 1) + 3·n_out + 4) + n_last. Fitted to
    /// where llvmpipe's answers went wrong (one invocation per particle, 1-1-1, 2-1-1, 1-2-1, 1-1-2,
    /// 1-1-1-1, 2-5-1 and 2-20-2 nets: exact for all seven; a loop entry costs about as much as
    /// an iteration).
    fn loops_per_sample(layout: &MlpLayout) -> usize {
        6 + layout.inputs()
            + layout
                .layers
                .windows(2)
                .map(|w| w[1] * w[0].saturating_sub(1) + 3 * w[1] + 4)
                .sum::<usize>()
            + layout.outputs()
    }

    /// What one sample costs the wide kernel's busiest lane, counting a loop entry as an
    /// iteration (as measured for the others): a group of `at_once` samples per pass, per layer
    /// its share of the neurons, each a loop over the inputs with a loop over the group inside.
    /// The count alone came out 3–10 % under where llvmpipe's sums went wrong (six nets from
    /// 1-1-1 to 3-2000-2, 2 or 8 samples at once), hence 1/8 and 6 a sample more: the limit
    /// then lies 12–45 % inside the measured one for those nets.
    fn wide_loops_per_sample(layout: &MlpLayout, at_once: usize) -> usize {
        let lanes = psonn_fallback::reduce::LANES;
        let s = at_once.max(1);
        let per_group = 8
            + (s * layout.inputs()).div_ceil(lanes)
            + layout
                .layers
                .windows(2)
                .map(|w| w[1].div_ceil(lanes) * (2 * (s + 1) + 1 + (w[0] - 1) * (s + 2)) + 2)
                .sum::<usize>()
            + (s + 1)
            + layout.outputs();
        (per_group + per_group / 8).div_ceil(s) + 6
    }

    /// The evaluation's kernel shape for `particles` particles on `samples` samples: `wide` for a
    /// net with a layer wider than [`MAX_PRIVATE_WIDTH`], else the fixed one if set, else by
    /// size ([`EvalShape::by_size`]). On a CPU driver a shape whose busiest invocation would pass
    /// the driver's loop cap gives way to the one that loops least, and a job that no shape can
    /// run is refused.
    pub fn eval_shape(
        &self,
        layout: &MlpLayout,
        particles: usize,
        samples: usize,
    ) -> Result<EvalShape, BackendError> {
        let per_sample = Self::loops_per_sample(layout);
        let wide = layout.layers.iter().any(|&w| w > MAX_PRIVATE_WIDTH);
        let fixed = if wide {
            Some(EvalShape::Wide)
        } else {
            self.shape
        };
        let preferred = fixed.unwrap_or_else(|| EvalShape::by_size(particles, samples));
        let at_once = match preferred {
            EvalShape::Wide => self.wide_sizes(layout)?.2,
            _ => 1,
        };
        let wide_per_sample = Self::wide_loops_per_sample(layout, at_once);
        if context::is_hardware(self.ctx.adapter.device_type) {
            return Ok(preferred);
        }
        let loops = |s: EvalShape| s.loop_iterations(samples, per_sample, wide_per_sample);
        let shape = match fixed {
            Some(fixed) => fixed,
            None if loops(preferred) <= CPU_DRIVER_LOOP_CAP => preferred,
            None => EvalShape::ALL
                .into_iter()
                .filter(|&s| s != EvalShape::Wide)
                .min_by_key(|&s| loops(s))
                .unwrap_or(preferred),
        };
        self.loop_budget(
            &format!("this network and data set ({} kernel)", shape.name()),
            loops(shape),
        )?;
        Ok(shape)
    }

    /// The fitness of `positions` on a kernel objective, in chunks of particles small enough
    /// for one storage binding each (their positions and their evaluation's scratch).
    fn evaluate_kernel(
        &self,
        kernel: &dyn KernelObjective,
        positions: &[f32],
    ) -> Result<Vec<f32>, BackendError> {
        let dims = kernel.twin().dims();
        let per_chunk = self.particles_per_binding(dims, kernel.scratch_per_particle())?;
        let particles = positions.len() / dims;
        let scorer = kernel.upload(self, particles.min(per_chunk).max(1))?;
        // One pseudo-swarm that is never done.
        let control = self.storage("control", std::slice::from_ref(&Control::default()));
        let ctx = &self.ctx;
        let mut fitness = Vec::with_capacity(particles);
        for first in (0..particles).step_by(per_chunk) {
            let n = per_chunk.min(particles - first);
            let pos = self.storage("positions", &positions[first * dims..(first + n) * dims]);
            let fit = self.scratch("fitness", (n * 4) as u64);
            let swarm_of = self.scratch("swarm-of", (n * 4) as u64);
            let eval = scorer.pass(
                self,
                &ChunkBindings {
                    first: 0,
                    particles: n,
                    positions: &pos,
                    fitness: &fit,
                    control: &control,
                    swarm_of: &swarm_of,
                },
            )?;
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                eval.encode(&mut pass);
            }
            let out = read_back(ctx, encoder, &[(&fit, (n * 4) as u64)])?;
            fitness.extend_from_slice(bytemuck::cast_slice::<u8, f32>(&out[0]));
        }
        Ok(fitness)
    }

    /// A storage buffer of `values` (never empty: wgpu refuses zero-sized bindings).
    pub fn storage<T: bytemuck::Pod>(&self, label: &str, values: &[T]) -> wgpu::Buffer {
        buffers::storage(&self.ctx, label, &padded(values))
    }

    /// A storage buffer of `bytes` that only shaders write.
    pub fn scratch(&self, label: &str, bytes: u64) -> wgpu::Buffer {
        buffers::storage_empty(&self.ctx, label, bytes)
    }

    /// A uniform buffer holding `bytes`.
    pub fn uniform(&self, label: &str, bytes: &[u8]) -> wgpu::Buffer {
        buffers::uniform(&self.ctx, label, bytes)
    }

    /// The pipeline of `entry` in the WGSL `source`, compiled on first use and kept under
    /// `label` for every later job on this device.
    pub fn pipeline(
        &self,
        label: &'static str,
        source: &str,
        entry: &str,
    ) -> Result<wgpu::ComputePipeline, BackendError> {
        self.kernels
            .objective(&self.ctx.device, label, source, entry)
    }

    /// Particles of `dims` parameters (and `scratch` bytes of evaluation scratch each) that one
    /// storage binding holds.
    fn particles_per_binding(&self, dims: usize, scratch: u64) -> Result<usize, BackendError> {
        let row = (dims as u64 * 4).max(scratch);
        self.fits("one particle", row)?;
        Ok(((self.max_binding / row) as usize).max(1))
    }

    /// The CPU backend that runs the objectives without a kernel.
    fn host_backend(&self) -> Result<&CpuBackend, BackendError> {
        if let Some(host) = self.host.get() {
            return Ok(host);
        }
        let made = CpuBackend::new(self.host_threads)?;
        Ok(self.host.get_or_init(|| made))
    }

    /// What a batch's plan needs of the device.
    fn limits(&self) -> plan::DeviceLimits {
        plan::DeviceLimits {
            adapter: self.ctx.adapter.name.clone(),
            max_binding: self.max_binding,
            max_workgroups: self.max_workgroups,
        }
    }

    /// Refuses `bytes` of `what` past one storage binding.
    pub fn fits(&self, what: &str, bytes: u64) -> Result<(), BackendError> {
        self.limits().fits(what, bytes)
    }

    /// The network kernel's uniform for `particles` particles from batch index `first`.
    pub fn eval_params(
        layout: &MlpLayout,
        particles: u32,
        first: u32,
        samples: usize,
    ) -> EvalParams {
        let mut layers = [0u32; crate::net::MAX_LAYERS];
        for (slot, &n) in layers.iter_mut().zip(&layout.layers) {
            *slot = n as u32;
        }
        EvalParams {
            particles,
            first_particle: first,
            dims: layout.params() as u32,
            samples: samples as u32,
            weight_layers: (layout.layers.len() - 1) as u32,
            out_sigmoid: (layout.output == OutputActivation::Sigmoid) as u32,
            gain: layout.gain,
            zero: 0,
            layers,
        }
    }
}

fn bytes_of(values: &[f32]) -> &[u8] {
    bytemuck::cast_slice(values)
}

/// A non-empty byte vector of `values` (wgpu refuses zero-sized bindings).
fn padded<T: bytemuck::Pod>(values: &[T]) -> Vec<u8> {
    if values.is_empty() {
        vec![0; 4]
    } else {
        bytemuck::cast_slice(values).to_vec()
    }
}

impl Backend for GpuBackend {
    fn host(&self) -> Result<&CpuBackend, BackendError> {
        self.host_backend()
    }

    fn info(&self) -> BackendInfo {
        let a = &self.ctx.adapter;
        BackendInfo {
            // A CPU Vulkan driver (lavapipe) runs the shaders, but its figures are not a GPU's.
            kind: if context::is_hardware(a.device_type) {
                "gpu"
            } else {
                "software-gpu"
            }
            .into(),
            name: a.name.clone(),
            driver: Some(format!("{} {}", a.driver, a.driver_info).trim().to_string()),
            graphics_backend: Some(format!("{:?}", a.backend)),
            agreement: self.agreement(),
        }
    }

    fn evaluate(
        &self,
        objective: &Objective<'_>,
        positions: &[f32],
    ) -> Result<Vec<f32>, BackendError> {
        super::check_positions(objective, positions)?;
        match objective {
            Objective::Kernel(kernel) => self.evaluate_kernel(kernel.as_ref(), positions),
            Objective::Host { .. } => self.host()?.evaluate(objective, positions),
        }
    }

    fn start_swarm<'a>(
        &'a self,
        job: SwarmJob<'a>,
    ) -> Result<Box<dyn ResidentSwarm + 'a>, BackendError> {
        match &job.objective {
            Objective::Kernel(kernel) => Ok(Box::new(resident::GpuSwarm::new(
                self,
                kernel.as_ref(),
                job.params,
                job.resume,
            )?)),
            Objective::Host { .. } => {
                let notice = no_kernel_notice(&job.objective);
                Ok(Box::new(OnTheHost {
                    swarm: self.host()?.swarm(job)?,
                    notice,
                }))
            }
        }
    }

    /// Batches of up to 256 swarms share every dispatch.
    fn start_batch<'a>(
        &'a self,
        objective: Objective<'a>,
        params: &[SwarmParams],
    ) -> Result<Box<dyn ResidentBatch + 'a>, BackendError> {
        match &objective {
            Objective::Kernel(kernel) => Ok(Box::new(resident::GpuBatch::new(
                self,
                kernel.as_ref(),
                params,
                vec![None; params.len()],
            )?)),
            // Each swarm on the host, one by one, as `start_swarm` makes them.
            Objective::Host { .. } => swarms_in_turn(self, objective, params),
        }
    }

    /// Batches of up to 256 swarms, each on its own problem, share every dispatch.
    fn start_series_batch<'a>(
        &'a self,
        batch: &SeriesBatch<'a>,
        params: &[SwarmParams],
    ) -> Result<Box<dyn ResidentBatch + 'a>, BackendError> {
        super::check_batch(batch, params)?;
        Ok(Box::new(resident::GpuBatch::new(
            self,
            batch.joined().as_ref(),
            params,
            vec![None; params.len()],
        )?))
    }

    fn batches_in_dispatches(&self) -> bool {
        true
    }

    fn max_batch(&self) -> usize {
        uniforms::MAX_SWARMS
    }

    fn eval_kernel(&self, layout: &MlpLayout, particles: usize, samples: usize) -> Option<String> {
        self.eval_shape(layout, particles, samples)
            .ok()
            .map(|s| s.name().to_string())
    }
}

/// A swarm on an objective without a GPU kernel: the CPU backend runs it, and says so.
struct OnTheHost<'a> {
    swarm: Box<dyn ResidentSwarm + 'a>,
    notice: String,
}

/// What a swarm on the host says on a GPU backend.
fn no_kernel_notice(objective: &Objective<'_>) -> String {
    format!(
        "notice: {} has no GPU kernel; its swarm runs on the CPU backend",
        objective.name()
    )
}

impl ResidentSwarm for OnTheHost<'_> {
    fn run(&mut self, max_iterations: u32) -> Result<Vec<f64>, BackendError> {
        self.swarm.run(max_iterations)
    }

    fn iteration(&self) -> u32 {
        self.swarm.iteration()
    }

    fn finished(&self) -> bool {
        self.swarm.finished()
    }

    fn gbest_fitness(&self) -> f64 {
        self.swarm.gbest_fitness()
    }

    fn state(&mut self) -> Result<SwarmState, BackendError> {
        self.swarm.state()
    }

    fn replace(&mut self, replacements: &[super::Replacement]) -> Result<(), BackendError> {
        self.swarm.replace(replacements)
    }

    fn set_coefficients(&mut self, inertia: f32, c1: f32, c2: f32) -> Result<(), BackendError> {
        self.swarm.set_coefficients(inertia, c1, c2)
    }

    fn notice(&self) -> Option<String> {
        Some(self.notice.clone())
    }
}
