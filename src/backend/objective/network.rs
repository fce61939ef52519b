//! A network's E_T on normalised samples (eqs. 5–6): `mlp_eval.wgsl` in one of its kernel
//! shapes, and its twin `fallback/src/mlp_eval.rs`.

use std::sync::OnceLock;

use psonn_fallback::reduce::SEGMENT;
use psonn_fallback::MlpObjective;

use super::{HostObjective, KernelObjective};
use crate::backend::cpu::blocks;
use crate::backend::gpu::{
    ChunkBindings, DeviceScorer, EvalBuffers, EvalPass, EvalShape, GpuBackend, Twin,
};
use crate::data::Samples;
use crate::error::BackendError;
use crate::net::MlpLayout;

/// The shader and its twin.
pub const TWIN: Twin = Twin {
    shader: "mlp_eval.wgsl",
    twin: "fallback/src/mlp_eval.rs (with fallback/src/reduce.rs)",
    role: "each particle's E_T over the data, every kernel shape",
};

/// E_T of a network on a data set.
pub struct NetworkError<'a> {
    layout: &'a MlpLayout,
    train: &'a Samples,
    /// The data in the CPU evaluator's block layout, made when the CPU first needs it.
    twin: OnceLock<MlpObjective>,
}

impl<'a> NetworkError<'a> {
    /// The E_T of `layout` on `train`.
    pub fn new(layout: &'a MlpLayout, train: &'a Samples) -> Self {
        Self {
            layout,
            train,
            twin: OnceLock::new(),
        }
    }
}

impl KernelObjective for NetworkError<'_> {
    fn name(&self) -> &str {
        "a network's E_T"
    }

    fn twin(&self) -> &dyn HostObjective {
        self.twin.get_or_init(|| MlpObjective {
            layout: self.layout.clone(),
            data: blocks(self.layout, self.train),
        })
    }

    /// A split evaluation's segment sums.
    fn scratch_per_particle(&self) -> u64 {
        self.train.len.div_ceil(SEGMENT) as u64 * 4
    }

    fn upload<'o>(
        &'o self,
        gpu: &GpuBackend,
        particles_per_chunk: usize,
    ) -> Result<Box<dyn DeviceScorer + 'o>, BackendError> {
        let (layout, data) = (self.layout, self.train);
        gpu.check_layout(layout)?;
        gpu.fits("the training inputs", (data.x.len() * 4) as u64)?;
        gpu.fits("the training targets", (data.y.len() * 4) as u64)?;
        Ok(Box::new(OnDevice {
            layout,
            samples: data.len,
            shape: gpu.eval_shape(layout, particles_per_chunk, data.len)?,
            xs: gpu.storage("xs", &data.x),
            ys: gpu.storage("ys", &data.y),
        }))
    }
}

/// The network, its data on the device and the evaluation's kernel shape.
struct OnDevice<'o> {
    layout: &'o MlpLayout,
    samples: usize,
    shape: EvalShape,
    xs: wgpu::Buffer,
    ys: wgpu::Buffer,
}

impl DeviceScorer for OnDevice<'_> {
    fn pass(&self, gpu: &GpuBackend, c: &ChunkBindings<'_>) -> Result<EvalPass, BackendError> {
        let params = GpuBackend::eval_params(
            self.layout,
            c.particles as u32,
            c.first as u32,
            self.samples,
        );
        let params = gpu.uniform("eval-params", bytemuck::bytes_of(&params));
        EvalPass::network(
            gpu,
            self.shape,
            self.layout,
            c.particles as u32,
            self.samples,
            &EvalBuffers {
                params: &params,
                positions: c.positions,
                xs: &self.xs,
                ys: &self.ys,
                fitness: c.fitness,
                control: c.control,
                swarm_of: c.swarm_of,
            },
        )
    }
}
