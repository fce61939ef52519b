//! The compute pipelines, compiled once per device inside an error scope. The evaluation's
//! pipelines (one per kernel shape and numerics) are compiled when a job first needs them.

use std::collections::HashMap;
use std::sync::Mutex;

use psonn_fallback::reduce;

use super::plan;
use super::twins::{layout_of, Constant, Contract, ShaderModule};
use super::uniforms::{BestsParams, EvalParams, SampleSet, UpdateParams};
use crate::error::BackendError;
use crate::net::Numerics;

/// `shaders/mlp_eval.wgsl` with its math and the swarms' control words prepended, its wide kernel's workgroup arrays at their
/// smallest.
pub const MLP_EVAL_WGSL: &str = concat!(
    include_str!("../../../shaders/det_math.wgsl"),
    include_str!("../../../shaders/swarm.wgsl"),
    include_str!("../../../shaders/mlp_eval.wgsl")
);

/// What `mlp_eval.wgsl` shares with its twin: the lanes and segments of the reduction, the
/// private arrays' width, and its uniforms.
pub fn mlp_eval_contract() -> Contract {
    Contract::det_math()
        .constants([
            ("LANES", Constant::count(reduce::LANES)),
            ("SEGMENT", Constant::count(reduce::SEGMENT)),
            ("MAX_WIDTH", Constant::count(MAX_PRIVATE_WIDTH)),
        ])
        .layout(
            "EvalParams",
            layout_of!(EvalParams; particles, first_particle, dims, samples, weight_layers,
                out_sigmoid, gain, zero, layers),
        )
        .layout("SampleSet", layout_of!(SampleSet; first, count))
        .control()
}

/// The swarm's own modules: the update (eqs. (1)–(2)) and the bests.
pub const SWARM_MODULES: [ShaderModule; 2] = [
    ShaderModule {
        name: "pso_update",
        source: PSO_UPDATE_WGSL,
        contract: pso_update_contract,
    },
    ShaderModule {
        name: "pso_bests",
        source: PSO_BESTS_WGSL,
        contract: pso_bests_contract,
    },
];

/// What `pso_update.wgsl` shares with `fallback/src/pso_update.rs` and the plan.
fn pso_update_contract() -> Contract {
    Contract::swarm()
        .constants([
            ("WALLS_CLAMP", Constant::U32(plan::WALLS_CLAMP)),
            ("WALLS_PERIODIC", Constant::U32(plan::WALLS_PERIODIC)),
        ])
        .layout(
            "UpdateParams",
            layout_of!(UpdateParams; particles, dims, pairs, global_topology,
                first_particle, gathered, zero, inertia_slots, c1, c2, v_max, x_min, x_max,
                competitive, phi, walls, inv_width, learning, pad1, pad2),
        )
}

/// What `pso_bests.wgsl` shares with the CPU swarm's bests and the plan.
fn pso_bests_contract() -> Contract {
    Contract::swarm()
        .constants([
            ("REDUCE_LANES", Constant::count(plan::GBEST_LANES)),
            ("NO_PARTICLE", Constant::U32(u32::MAX)),
            ("TOPOLOGY_RING", Constant::U32(plan::TOPOLOGY_RING)),
            (
                "TOPOLOGY_VON_NEUMANN",
                Constant::U32(plan::TOPOLOGY_VON_NEUMANN),
            ),
            ("TOPOLOGY_RANDOM", Constant::U32(plan::TOPOLOGY_RANDOM)),
            ("TOPOLOGY_DMS", Constant::U32(plan::TOPOLOGY_DMS)),
            ("TOPOLOGY_NEAREST", Constant::U32(plan::TOPOLOGY_NEAREST)),
            ("MAX_NEAREST", Constant::U32(psonn_fallback::MAX_NEAREST)),
        ])
        .layout(
            "BestsParams",
            layout_of!(BestsParams; particles, dims, total_iterations, history_slots,
                radius, has_target, target_fitness, swarms, first_particle, advance, blocked,
                blocks, topology, group, regroup, competitive, neighbours, manhattan, zero,
                refresh_gap),
        )
}

/// The widest layer the per-invocation kernels (`workgroup`, `thread`, `split`) take: their
/// activations are private arrays of this size (`MAX_WIDTH` in the shader). Wider nets take the
/// `wide` kernel, whose activations live in workgroup memory. (Private arrays of 1,024 took
/// lavapipe 8 s to compile, of 4,096 minutes.)
pub const MAX_PRIVATE_WIDTH: usize = 64;

/// The sizes of the wide kernel's two activation arrays for `layers`: the widest layer at an even
/// position (inputs included) and at an odd one, rounded up to a multiple of 64 so that nearby
/// sizes share a compiled module.
pub fn wide_regions(layers: &[usize]) -> (usize, usize) {
    let widest = |parity: usize| {
        let w = layers
            .iter()
            .skip(parity)
            .step_by(2)
            .copied()
            .max()
            .unwrap_or(1);
        w.div_ceil(64).max(1) * 64
    };
    (widest(0), widest(1))
}

/// The wide kernel's compiled sizes: floats per sample of its even- and odd-position activation
/// arrays (see [`wide_regions`]), and the samples it takes at once.
pub type WideSizes = (usize, usize, usize);

/// The sizes the other kernels' module is compiled with (their entry points do not use them).
pub const NARROW_MODULE: WideSizes = (64, 64, 1);

/// `mlp_eval.wgsl` with the wide kernel's arrays of `sizes`.
pub fn mlp_eval_wgsl(sizes: WideSizes) -> String {
    let (even, odd, samples) = sizes;
    MLP_EVAL_WGSL
        .replace(
            "const WIDE_EVEN: u32 = 64u;",
            &format!("const WIDE_EVEN: u32 = {even}u;"),
        )
        .replace(
            "const WIDE_ODD: u32 = 64u;",
            &format!("const WIDE_ODD: u32 = {odd}u;"),
        )
        .replace(
            "const WIDE_SAMPLES: u32 = 1u;",
            &format!("const WIDE_SAMPLES: u32 = {samples}u;"),
        )
}

/// `shaders/pso_update.wgsl` with its math, random numbers, permutations, order and the swarms'
/// control words and table prepended.
pub const PSO_UPDATE_WGSL: &str = concat!(
    include_str!("../../../shaders/det_math.wgsl"),
    include_str!("../../../shaders/philox.wgsl"),
    include_str!("../../../shaders/permutation.wgsl"),
    include_str!("../../../shaders/order.wgsl"),
    include_str!("../../../shaders/swarm.wgsl"),
    include_str!("../../../shaders/pso_update.wgsl")
);
/// `shaders/pso_bests.wgsl` with its math, random numbers, permutations, order and the swarms'
/// control words and table prepended.
pub const PSO_BESTS_WGSL: &str = concat!(
    include_str!("../../../shaders/det_math.wgsl"),
    include_str!("../../../shaders/philox.wgsl"),
    include_str!("../../../shaders/permutation.wgsl"),
    include_str!("../../../shaders/order.wgsl"),
    include_str!("../../../shaders/swarm.wgsl"),
    include_str!("../../../shaders/pso_bests.wgsl")
);

/// An entry point of `mlp_eval.wgsl`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EvalEntry {
    /// One workgroup per particle.
    Workgroups,
    /// One invocation per particle.
    Threads,
    /// One workgroup per (particle, segment).
    Split,
    /// Adds the segment sums of `Split`.
    Combine,
    /// One workgroup per particle, neurons over the lanes.
    Wide,
    /// The positions particle-interleaved, for `Threads`.
    Transpose,
}

impl EvalEntry {
    fn name(self) -> &'static str {
        match self {
            Self::Workgroups => "mlp_eval",
            Self::Threads => "mlp_eval_threads",
            Self::Split => "mlp_eval_split",
            Self::Combine => "mlp_eval_combine",
            Self::Wide => "mlp_eval_wide",
            Self::Transpose => "transpose_positions",
        }
    }
}

#[derive(Default)]
struct EvalCache {
    modules: HashMap<WideSizes, wgpu::ShaderModule>,
    pipelines: HashMap<(EvalEntry, Numerics, WideSizes), wgpu::ComputePipeline>,
}

/// Every pipeline of a PSO-NN run.
pub struct Kernels {
    /// The kernel objectives' pipelines (but the network's), by label, built on first use.
    objectives: Mutex<HashMap<&'static str, wgpu::ComputePipeline>>,
    /// `mlp_eval.wgsl` compiled per size of the wide kernel's arrays, and its pipelines by entry
    /// point, numerics (FUSED = true for the fast ones) and those sizes, all built on first use.
    eval: Mutex<EvalCache>,
    /// eqs. (1)–(2): one invocation per (particle, dimension pair).
    pub pso_update: wgpu::ComputePipeline,
    /// Personal bests.
    pub pbest_update: wgpu::ComputePipeline,
    /// Global best by a fixed-order reduction, history, stop flag, iteration counter.
    pub gbest_reduce: wgpu::ComputePipeline,
    /// The first level of the global best for swarms of more than one block.
    pub gbest_blocks: wgpu::ComputePipeline,
    /// Local social bests (ring, von Neumann, random, dynamic multi-swarm).
    pub local_social: wgpu::ComputePipeline,
    /// A competitive swarm's sums of positions.
    pub swarm_sum: wgpu::ComputePipeline,
    /// Comprehensive learners' new exemplars, before each iteration's update.
    pub exemplar_refresh: wgpu::ComputePipeline,
    /// Each swarm's global-best row, out of the chunk that holds it.
    pub gbest_gather: wgpu::ComputePipeline,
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
        let update = module("pso-update", PSO_UPDATE_WGSL);
        let bests = module("pso-bests", PSO_BESTS_WGSL);
        let pipeline = |label: &str, module: &wgpu::ShaderModule, entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let kernels = Self {
            objectives: Mutex::new(HashMap::new()),
            eval: Mutex::new(EvalCache::default()),
            pso_update: pipeline("pso-update", &update, "pso_update"),
            pbest_update: pipeline("pbest-update", &bests, "pbest_update"),
            gbest_reduce: pipeline("gbest-reduce", &bests, "gbest_reduce"),
            gbest_blocks: pipeline("gbest-blocks", &bests, "gbest_blocks"),
            local_social: pipeline("local-social", &bests, "local_social"),
            swarm_sum: pipeline("swarm-sum", &bests, "swarm_sum"),
            exemplar_refresh: pipeline("exemplar-refresh", &bests, "exemplar_refresh"),
            gbest_gather: pipeline("gbest-gather", &bests, "gbest_gather"),
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(BackendError::Internal(format!(
                "shader or pipeline error: {e}"
            )));
        }
        Ok(kernels)
    }

    /// The pipeline of `entry` in `source` under `label`, compiled on first use.
    pub fn objective(
        &self,
        device: &wgpu::Device,
        label: &'static str,
        source: &str,
        entry: &str,
    ) -> Result<wgpu::ComputePipeline, BackendError> {
        let mut cache = self
            .objectives
            .lock()
            .map_err(|_| BackendError::Internal("the pipeline cache was poisoned".into()))?;
        if let Some(p) = cache.get(label) {
            return Ok(p.clone());
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(label),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(BackendError::Internal(format!(
                "shader or pipeline error ({label}): {e}"
            )));
        }
        cache.insert(label, pipeline.clone());
        Ok(pipeline)
    }

    /// The evaluation pipeline of `entry` for `numerics` with the wide kernel's `sizes`, compiled
    /// on first use (bind groups must come from the same pipeline: their layouts are derived per
    /// pipeline).
    pub fn mlp_eval(
        &self,
        device: &wgpu::Device,
        entry: EvalEntry,
        numerics: Numerics,
        sizes: WideSizes,
    ) -> Result<wgpu::ComputePipeline, BackendError> {
        let key = (entry, numerics, sizes);
        let mut cache = self
            .eval
            .lock()
            .map_err(|_| BackendError::Internal("the pipeline cache was poisoned".into()))?;
        if let Some(p) = cache.pipelines.get(&key) {
            return Ok(p.clone());
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = cache
            .modules
            .entry(sizes)
            .or_insert_with(|| {
                device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some("mlp-eval"),
                    source: wgpu::ShaderSource::Wgsl(mlp_eval_wgsl(sizes).into()),
                })
            })
            .clone();
        let fused = [("FUSED", 1.0)];
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry.name()),
            layout: None,
            module: &module,
            entry_point: Some(entry.name()),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants: match numerics {
                    Numerics::Exact => &[],
                    Numerics::Fast => &fused,
                },
                ..Default::default()
            },
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(BackendError::Internal(format!(
                "shader or pipeline error ({}, wide arrays {sizes:?}): {e}",
                entry.name()
            )));
        }
        cache.pipelines.insert(key, pipeline.clone());
        Ok(pipeline)
    }
}

#[cfg(test)]
mod tests {
    /// The `struct Control { … }` block of a shader.
    fn control_struct(source: &str) -> &str {
        let start = source.find("struct Control {").expect("a Control struct");
        let end = source[start..].find('}').expect("its end") + start;
        &source[start..=end]
    }

    #[test]
    fn the_control_word_is_declared_once_in_the_shared_file_and_composed_into_every_kernel() {
        let own = [
            include_str!("../../../shaders/pso_update.wgsl"),
            include_str!("../../../shaders/pso_bests.wgsl"),
            include_str!("../../../shaders/mlp_eval.wgsl"),
        ];
        assert!(own.iter().all(|s| !s.contains("struct Control {")));
        for composed in [
            super::PSO_UPDATE_WGSL,
            super::PSO_BESTS_WGSL,
            super::MLP_EVAL_WGSL,
        ] {
            assert_eq!(composed.matches("struct Control {").count(), 1);
        }
        let shared = control_struct(include_str!("../../../shaders/swarm.wgsl"));
        let fields = shared
            .lines()
            .filter(|l| l.trim_end().ends_with(','))
            .count();
        assert_eq!(
            fields * 4,
            super::super::uniforms::CONTROL_BYTES,
            "the host's Control has the shaders' fields"
        );
    }
}
