//! What both simulation kernels read besides the positions: the normalised input and output
//! series, the windows and the origins positions are offsets from (bindings 2–5 of
//! `series.wgsl`, which `narx_sim.wgsl` and `ss_sim.wgsl` share) of one problem or of one per
//! swarm (a record's folds, seeds with their own warm starts: the table of binding 8 says where
//! each swarm's sits), uploaded once for every chunk and iteration; and the segments a long run
//! is cut into under a CPU driver's loop cap, with the buffer (binding 7 of each kernel) a
//! particle's sum and state wait in between them.

use bytemuck::{Pod, Zeroable};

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
    /// The uniform for the `particles` particles of a chunk from batch index `first`: the
    /// model's shape, the same for every problem one dispatch holds ([`same_shape`]).
    fn params(&self, particles: usize, first: usize) -> Self::Params;
    /// The record's normalised input and output series, the windows simulated and the origin
    /// positions are offsets from (bindings 2–5).
    fn series(&self) -> Series<'_>;
    /// Every window's steps.
    fn steps(&self) -> usize;
    /// Floats a particle carries from one segment of the steps to the next (binding 7).
    fn resume_floats(&self) -> usize;
    /// `params` for the steps `range` (counted across the windows in order) of a run cut into
    /// segments.
    fn segment(&self, params: Self::Params, range: [u32; 2]) -> Self::Params;
}

/// The step ranges (counted across the windows in order) one invocation of a simulation kernel
/// runs in turn: every step at once, or, under a loop cap the whole run would pass (a CPU
/// driver's), as many steps a segment as keep one invocation's loops, with a quarter more as
/// margin, inside it. A segment loops `per_step` a step and `per_segment` besides (the windows'
/// loop, encoders, the resumed state). `None` when not even one step fits.
pub(super) fn segments(
    steps: usize,
    (per_step, per_segment): (u64, u64),
    cap: Option<u64>,
) -> Option<Vec<[u32; 2]>> {
    let total = steps as u64;
    let with_margin = |loops: u64| loops + loops / 4;
    let Some(cap) = cap.filter(|&cap| with_margin(total * per_step + per_segment) > cap) else {
        return Some(vec![[0, total as u32]]);
    };
    // The most steps s with (s · per_step + per_segment) · 5/4 ≤ cap.
    let per = (cap * 4 / 5).checked_sub(per_segment)? / per_step.max(1);
    if per == 0 {
        return None;
    }
    Some(
        (0..total)
            .step_by(per as usize)
            .map(|from| [from as u32, (from + per).min(total) as u32])
            .collect(),
    )
}

/// A problem's (per step, per segment) loop count against a CPU driver's cap.
pub(super) type Loops<K> = fn(&K) -> (u64, u64);

/// Whether one dispatch may hold both problems: their uniforms (the model's shape) are the same.
pub(super) fn same_shape<K: SeriesKernel>(a: &K, b: &K) -> bool {
    bytemuck::bytes_of(&a.params(0, 0)) == bytemuck::bytes_of(&b.params(0, 0))
}

/// The device scorer of a simulation kernel over `problems` (one for every swarm, or one per
/// swarm of the batch, all of one shape), its steps (the longest problem's) in [`segments`]
/// under `gpu`'s loop cap; refused, naming `what`, when not one step fits. `loops` gives a
/// problem's (per step, per segment) count.
pub(super) fn scorer<'o, K: SeriesKernel>(
    gpu: &GpuBackend,
    problems: &[&'o K],
    (what, loops): (&str, Loops<K>),
    particles_per_chunk: usize,
) -> Result<SeriesScorer<'o, K>, BackendError> {
    let Some(&first) = problems.first() else {
        return Err(BackendError::Internal(
            "a simulation kernel without a problem".into(),
        ));
    };
    if let Some(i) = problems.iter().position(|p| !same_shape(first, *p)) {
        return Err(BackendError::Internal(format!(
            "problem {i} of a batch has another model shape than the first"
        )));
    }
    let steps = problems.iter().map(|p| p.steps()).max().unwrap_or(0);
    let loops = problems.iter().fold((0, 0), |(s, g), p| {
        let (ps, pg) = loops(p);
        (s.max(ps), g.max(pg))
    });
    let cap = gpu.loop_cap();
    let Some(segments) = segments(steps, loops, cap) else {
        let one_step = loops.0 + loops.1;
        let needed = one_step + one_step / 4;
        return Err(gpu.past_loop_cap(what, needed, cap.unwrap_or_default()));
    };
    SeriesScorer::upload_in_segments(gpu, problems, segments, particles_per_chunk)
}

/// What a simulation kernel reads besides the positions: (u, y), windows, origin.
pub(super) type Series<'a> = ((&'a [Vec<f32>], &'a [Vec<f32>]), &'a [[u32; 2]], &'a [f32]);

/// The device scorer of every simulation kernel: its problems and their series on the device;
/// each chunk's pass binds the uniform, the chunk's positions, the series, the fitness and the
/// problem table, one dispatch per segment of the steps.
pub(super) struct SeriesScorer<'o, K> {
    /// The problems (the first's shape is every one's).
    problems: Vec<&'o K>,
    series: SeriesOnDevice,
    /// The step ranges a chunk is run in, in order (one: every step).
    segments: Vec<[u32; 2]>,
    /// What each particle of a chunk carries between segments (binding 7).
    resume: wgpu::Buffer,
}

impl<'o, K: SeriesKernel> SeriesScorer<'o, K> {
    /// Uploads the series, windows and origins of `problems` (bindings 2–5) and their table
    /// (binding 8), once for every chunk and iteration, each chunk of up to
    /// `particles_per_chunk` particles run in the step ranges `segments`, one dispatch each,
    /// what a particle carries between them kept on the device.
    fn upload_in_segments(
        gpu: &GpuBackend,
        problems: &[&'o K],
        segments: Vec<[u32; 2]>,
        particles_per_chunk: usize,
    ) -> Result<Self, BackendError> {
        let bytes = (particles_per_chunk.max(1) * problems[0].resume_floats() * 4) as u64;
        gpu.fits("what a simulation carries between its segments", bytes)?;
        let resume = gpu.scratch(&format!("{}-resume", K::LABEL), bytes);
        let series: Vec<(Series<'_>, usize)> =
            problems.iter().map(|p| (p.series(), p.steps())).collect();
        Ok(Self {
            problems: problems.to_vec(),
            series: SeriesOnDevice::upload(gpu, K::LABEL, &series)?,
            segments,
            resume,
        })
    }
}

impl<K: SeriesKernel> DeviceScorer for SeriesScorer<'_, K> {
    fn pass(&self, gpu: &GpuBackend, c: &ChunkBindings<'_>) -> Result<EvalPass, BackendError> {
        let pipeline = gpu.pipeline(K::LABEL, K::SOURCE, K::ENTRY)?;
        let shape = self.problems[0];
        let mut passes = Vec::with_capacity(self.segments.len());
        for &range in &self.segments {
            let params = shape.segment(shape.params(c.particles, c.first), range);
            let params = gpu.uniform(&format!("{}-params", K::LABEL), bytemuck::bytes_of(&params));
            let buffers = [
                &[(0, &params), (1, c.positions)][..],
                &self.series.bindings(),
                &[(6, c.fitness), (7, &self.resume), (9, c.swarm_of)],
            ]
            .concat();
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

/// Where one problem's series, windows and origin sit in bindings 2–5 (`Problem` of
/// `series.wgsl`, binding 8).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct SeriesProblem {
    /// Its first input series' step 0 in u…
    pub u_at: u32,
    /// …and its first output series' in y.
    pub y_at: u32,
    /// Steps of each of its series.
    pub len: u32,
    /// Its first window…
    pub window: u32,
    /// …and its windows.
    pub windows: u32,
    /// Its origin's first parameter.
    pub origin: u32,
    /// Every one of its windows' steps.
    pub steps: u32,
    pub pad0: u32,
}

/// The problems' series, windows and origins on the device, one after another, and the table
/// of where each problem's sit.
struct SeriesOnDevice {
    u: wgpu::Buffer,
    y: wgpu::Buffer,
    windows: wgpu::Buffer,
    origin: wgpu::Buffer,
    problems: wgpu::Buffer,
}

impl SeriesOnDevice {
    /// Checks each part against the device's binding limit and uploads it (`label` names the
    /// buffers): every problem's ((u, y), windows, origin) with its steps, in order.
    fn upload(
        gpu: &GpuBackend,
        label: &str,
        problems: &[(Series<'_>, usize)],
    ) -> Result<Self, BackendError> {
        let (mut u, mut y): (Vec<f32>, Vec<f32>) = (Vec::new(), Vec::new());
        let (mut windows, mut origin): (Vec<[u32; 2]>, Vec<f32>) = (Vec::new(), Vec::new());
        let mut table = Vec::with_capacity(problems.len());
        for &(((us, ys), ws, o), steps) in problems {
            table.push(SeriesProblem {
                u_at: u.len() as u32,
                y_at: y.len() as u32,
                len: ys.first().or(us.first()).map_or(0, |s| s.len()) as u32,
                window: windows.len() as u32,
                windows: ws.len() as u32,
                origin: origin.len() as u32,
                steps: steps as u32,
                pad0: 0,
            });
            u.extend(us.iter().flatten().copied());
            y.extend(ys.iter().flatten().copied());
            windows.extend_from_slice(ws);
            origin.extend_from_slice(o);
        }
        gpu.fits("the input series", (u.len() * 4) as u64)?;
        gpu.fits("the output series", (y.len() * 4) as u64)?;
        gpu.fits("the windows", (windows.len() * 8) as u64)?;
        gpu.fits("the origins", (origin.len() * 4) as u64)?;
        Ok(Self {
            u: gpu.storage(&format!("{label}-u"), &u),
            y: gpu.storage(&format!("{label}-y"), &y),
            windows: gpu.storage(&format!("{label}-windows"), &windows),
            origin: gpu.storage(&format!("{label}-origin"), &origin),
            problems: gpu.storage(&format!("{label}-problems"), &table),
        })
    }

    /// Bindings 2–5 and 8.
    fn bindings(&self) -> [(u32, &wgpu::Buffer); 5] {
        [
            (2, &self.u),
            (3, &self.y),
            (4, &self.windows),
            (5, &self.origin),
            (8, &self.problems),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::segments;

    #[test]
    fn a_run_inside_the_cap_or_without_one_is_one_segment() {
        assert_eq!(segments(1000, (50, 100), None), Some(vec![[0, 1000]]));
        // (1000 · 50 + 100) · 5/4 = 62,625 ≤ 65,535.
        assert_eq!(
            segments(1000, (50, 100), Some(65_535)),
            Some(vec![[0, 1000]])
        );
    }

    #[test]
    fn a_run_past_the_cap_is_cut_into_contiguous_segments_that_each_fit() {
        let cap = 20_000;
        let cut = segments(1000, (50, 100), Some(cap)).unwrap();
        // (s · 50 + 100) · 5/4 ≤ 20,000: s ≤ 318.
        assert_eq!(cut, vec![[0, 318], [318, 636], [636, 954], [954, 1000]]);
        for [from, to] in cut {
            let loops = u64::from(to - from) * 50 + 100;
            assert!(loops + loops / 4 <= cap);
        }
    }

    #[test]
    fn a_cap_that_not_one_step_fits_under_is_no_plan() {
        assert_eq!(segments(1000, (50, 100), Some(180)), None);
        assert_eq!(segments(1000, (50, 100), Some(100)), None);
    }
}
