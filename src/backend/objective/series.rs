//! What both simulation kernels read besides the positions: a record's normalised input and
//! output series, the windows and the origin positions are offsets from (bindings 2–5 of
//! `series.wgsl`, which `narx_sim.wgsl` and `ss_sim.wgsl` share), uploaded once for every chunk
//! and iteration.

use crate::backend::gpu::{ChunkBindings, DeviceScorer, EvalPass, GpuBackend};
use crate::error::BackendError;

/// A simulation kernel over the series bindings (`series.wgsl`): its shader and its uniform,
/// all the device scorer below needs of it.
pub(super) trait SeriesKernel {
    /// The uniform (binding 0).
    type Params: bytemuck::Pod;
    /// Buffer, pipeline and pass labels.
    const LABEL: &'static str;
    /// The composed shader.
    const SOURCE: &'static str;
    /// Its entry point.
    const ENTRY: &'static str;
    /// The uniform for the `particles` particles of a chunk from batch index `first`.
    fn params(&self, particles: usize, first: usize) -> Self::Params;
    /// The record's normalised input and output series, the windows simulated and the origin
    /// positions are offsets from (bindings 2–5).
    fn series(&self) -> Series<'_>;
    /// Floats a particle carries from one segment of the steps to the next (binding 7; 0: the
    /// kernel runs every step in one dispatch and has no such binding).
    fn resume_floats(&self) -> usize {
        0
    }
    /// `params` for the steps `range` (counted across the windows in order) of a run cut into
    /// segments.
    fn segment(&self, params: Self::Params, _range: [u32; 2]) -> Self::Params {
        params
    }
}

/// What a simulation kernel reads besides the positions: (u, y), windows, origin.
pub(super) type Series<'a> = ((&'a [Vec<f32>], &'a [Vec<f32>]), &'a [[u32; 2]], &'a [f32]);

/// The device scorer of every simulation kernel: its problem and its series on the device; each
/// chunk's pass binds the uniform, the chunk's positions, the series and the fitness, one
/// dispatch per segment of the steps.
pub(super) struct SeriesScorer<'o, K> {
    problem: &'o K,
    series: SeriesOnDevice,
    /// The step ranges a chunk is run in, in order (one: every step).
    segments: Vec<[u32; 2]>,
    /// What each particle of a chunk carries between segments (binding 7), for a kernel that
    /// has it.
    resume: Option<wgpu::Buffer>,
}

impl<'o, K: SeriesKernel> SeriesScorer<'o, K> {
    /// Uploads the series, windows and origin of `problem` (bindings 2–5), once for every chunk
    /// and iteration; every step in one dispatch.
    pub(super) fn upload(gpu: &GpuBackend, problem: &'o K) -> Result<Self, BackendError> {
        Self::upload_in_segments(gpu, problem, vec![[0, u32::MAX]], 0)
    }

    /// As [`Self::upload`], each chunk of up to `particles_per_chunk` particles run in the step
    /// ranges `segments`, one dispatch each, what a particle carries between them kept on the
    /// device.
    pub(super) fn upload_in_segments(
        gpu: &GpuBackend,
        problem: &'o K,
        segments: Vec<[u32; 2]>,
        particles_per_chunk: usize,
    ) -> Result<Self, BackendError> {
        let (series, windows, origin) = problem.series();
        let resume = match problem.resume_floats() {
            0 => None,
            floats => {
                let bytes = (particles_per_chunk.max(1) * floats * 4) as u64;
                gpu.fits("what a simulation carries between its segments", bytes)?;
                Some(gpu.scratch(&format!("{}-resume", K::LABEL), bytes))
            }
        };
        Ok(Self {
            problem,
            series: SeriesOnDevice::upload(gpu, K::LABEL, series, windows, origin)?,
            segments,
            resume,
        })
    }
}

impl<K: SeriesKernel> DeviceScorer for SeriesScorer<'_, K> {
    fn pass(&self, gpu: &GpuBackend, c: &ChunkBindings<'_>) -> Result<EvalPass, BackendError> {
        let pipeline = gpu.pipeline(K::LABEL, K::SOURCE, K::ENTRY)?;
        let mut passes = Vec::with_capacity(self.segments.len());
        for &range in &self.segments {
            let params = self
                .problem
                .segment(self.problem.params(c.particles, c.first), range);
            let params = gpu.uniform(&format!("{}-params", K::LABEL), bytemuck::bytes_of(&params));
            let mut buffers = [
                &[(0, &params), (1, c.positions)][..],
                &self.series.bindings(),
                &[(6, c.fitness)],
            ]
            .concat();
            if let Some(resume) = &self.resume {
                buffers.push((7, resume));
            }
            passes.push(EvalPass::per_particle(
                gpu,
                K::LABEL,
                pipeline.clone(),
                &buffers,
                c.particles,
            ));
        }
        Ok(EvalPass::in_turn(passes))
    }
}

/// The series, windows and origin on the device.
struct SeriesOnDevice {
    u: wgpu::Buffer,
    y: wgpu::Buffer,
    windows: wgpu::Buffer,
    origin: wgpu::Buffer,
}

impl SeriesOnDevice {
    /// Checks each part against the device's binding limit and uploads it (`label` names the
    /// buffers).
    fn upload(
        gpu: &GpuBackend,
        label: &str,
        (u, y): (&[Vec<f32>], &[Vec<f32>]),
        windows: &[[u32; 2]],
        origin: &[f32],
    ) -> Result<Self, BackendError> {
        let (u, y) = (u.concat(), y.concat());
        gpu.fits("the input series", (u.len() * 4) as u64)?;
        gpu.fits("the output series", (y.len() * 4) as u64)?;
        gpu.fits("the windows", (windows.len() * 8) as u64)?;
        Ok(Self {
            u: gpu.storage(&format!("{label}-u"), &u),
            y: gpu.storage(&format!("{label}-y"), &y),
            windows: gpu.storage(&format!("{label}-windows"), windows),
            origin: gpu.storage(&format!("{label}-origin"), origin),
        })
    }

    /// Bindings 2–5.
    fn bindings(&self) -> [(u32, &wgpu::Buffer); 4] {
        [
            (2, &self.u),
            (3, &self.y),
            (4, &self.windows),
            (5, &self.origin),
        ]
    }
}
