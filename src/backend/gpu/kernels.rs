//! The compute pipelines, compiled once per device inside an error scope.

use crate::error::BackendError;
use crate::net::Numerics;

/// `shaders/mlp_eval.wgsl` with its math prepended.
pub const MLP_EVAL_WGSL: &str = concat!(
    include_str!("../../../shaders/det_math.wgsl"),
    include_str!("../../../shaders/mlp_eval.wgsl")
);
/// `shaders/pso_update.wgsl` with its math and random numbers prepended.
pub const PSO_UPDATE_WGSL: &str = concat!(
    include_str!("../../../shaders/det_math.wgsl"),
    include_str!("../../../shaders/philox.wgsl"),
    include_str!("../../../shaders/pso_update.wgsl")
);
/// `shaders/scara_pid.wgsl` with its math prepended.
pub const SCARA_PID_WGSL: &str = concat!(
    include_str!("../../../shaders/det_math.wgsl"),
    include_str!("../../../shaders/scara_pid.wgsl")
);
/// `shaders/pso_bests.wgsl`.
pub const PSO_BESTS_WGSL: &str = include_str!("../../../shaders/pso_bests.wgsl");

/// Every pipeline of a PSO-NN run.
pub struct Kernels {
    /// E_T of every particle: one workgroup per particle; exact numerics.
    mlp_eval_exact: wgpu::ComputePipeline,
    /// The same with FUSED = true: the fast numerics.
    mlp_eval_fast: wgpu::ComputePipeline,
    /// eqs. (1)–(2): one invocation per (particle, dimension pair).
    pub pso_update: wgpu::ComputePipeline,
    /// Advances the iteration counter unless the run is done.
    pub begin_iteration: wgpu::ComputePipeline,
    /// Personal bests.
    pub pbest_update: wgpu::ComputePipeline,
    /// Global best by a fixed-order reduction, history, stop flag.
    pub gbest_reduce: wgpu::ComputePipeline,
    /// Ring social bests.
    pub ring_social: wgpu::ComputePipeline,
    /// SCARA joint step response and W(K): one invocation per particle.
    pub scara_pid: wgpu::ComputePipeline,
}

impl Kernels {
    /// Compiles every shader; a validation error comes back typed, not as a panic.
    pub fn build(device: &wgpu::Device) -> Result<Self, BackendError> {
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = |label: &str, source: &str| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            })
        };
        let eval = module("mlp-eval", MLP_EVAL_WGSL);
        let update = module("pso-update", PSO_UPDATE_WGSL);
        let bests = module("pso-bests", PSO_BESTS_WGSL);
        let pid = module("scara-pid", SCARA_PID_WGSL);
        let with = |label: &str, module: &wgpu::ShaderModule, entry: &str, constants| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants,
                    ..Default::default()
                },
                cache: None,
            })
        };
        let pipeline =
            |label: &str, module: &wgpu::ShaderModule, entry: &str| with(label, module, entry, &[]);
        let kernels = Self {
            mlp_eval_exact: pipeline("mlp-eval", &eval, "mlp_eval"),
            mlp_eval_fast: with("mlp-eval-fast", &eval, "mlp_eval", &[("FUSED", 1.0)]),
            pso_update: pipeline("pso-update", &update, "pso_update"),
            begin_iteration: pipeline("begin-iteration", &bests, "begin_iteration"),
            pbest_update: pipeline("pbest-update", &bests, "pbest_update"),
            gbest_reduce: pipeline("gbest-reduce", &bests, "gbest_reduce"),
            ring_social: pipeline("ring-social", &bests, "ring_social"),
            scara_pid: pipeline("scara-pid", &pid, "scara_pid"),
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(BackendError::Internal(format!(
                "shader or pipeline error: {e}"
            )));
        }
        Ok(kernels)
    }

    /// The evaluation pipeline for `numerics` (bind groups must come from the same one: their
    /// layouts are derived per pipeline).
    pub fn mlp_eval(&self, numerics: Numerics) -> &wgpu::ComputePipeline {
        match numerics {
            Numerics::Exact => &self.mlp_eval_exact,
            Numerics::Fast => &self.mlp_eval_fast,
        }
    }
}
