//! A network's E_T on normalised samples (eqs. 5–6): `mlp_eval.wgsl` in one of its kernel
//! shapes, and its twin `fallback/src/mlp_eval.rs`.

use std::borrow::Cow;
use std::sync::OnceLock;

use psonn_fallback::reduce::SEGMENT;
use psonn_fallback::MlpObjective;

use super::registry::{sample_rng, uniform};
use super::{HostObjective, KernelEntry, KernelObjective, KernelSample, Objective, SampleProblem};
use crate::backend::cpu::blocks;
use crate::backend::gpu::{
    mlp_eval_contract, ChunkBindings, DeviceScorer, EvalBuffers, EvalPass, EvalShape, GpuBackend,
    SampleSet, ShaderModule, Twin, MLP_EVAL_WGSL,
};
use crate::data::Samples;
use crate::error::BackendError;
use crate::net::MlpLayout;

/// The kernel's registry entry: shader, twin, module and sample problems.
pub const KERNEL: KernelEntry = KernelEntry {
    twin: Twin {
        shader: "mlp_eval.wgsl",
        twin: "fallback/src/mlp_eval.rs (with fallback/src/reduce.rs)",
        role: "each particle's E_T over the data, every kernel shape",
    },
    module: ShaderModule {
        name: "mlp_eval",
        source: MLP_EVAL_WGSL,
        contract: mlp_eval_contract,
    },
    samples,
};

/// Networks whose sizes reach every kernel shape (the paper's 2-20-2; a layer past the private
/// arrays, which takes the wide kernel; many samples, which split), with sigmoid and linear
/// outputs and weights from small to saturating.
fn samples(seed: u64) -> Vec<KernelSample> {
    use crate::net::OutputActivation::{Linear, Sigmoid};
    let mut rng = sample_rng(seed);
    let cases: [(&[usize], crate::net::OutputActivation, usize, usize, f32); 5] = [
        (&[2, 20, 2], Linear, 60, 45, 1.0),
        (&[2, 20, 2], Sigmoid, 60, 45, 30.0),
        (&[3, 7, 5, 2], Linear, 33, 17, 2.0),
        (&[2, 80, 1], Linear, 25, 9, 1.0),
        (&[1, 4, 1], Linear, 3000, 5, 1.0),
    ];
    cases
        .into_iter()
        .map(|(layers, output, len, particles, scale)| {
            let layout = crate::net::layout(layers, 1.0, output).expect("a valid sample layout");
            let (n_in, n_out) = (layout.inputs(), layout.outputs());
            let x = uniform(&mut rng, len * n_in, 1.0);
            let y = uniform(&mut rng, len * n_out, 1.0);
            let positions = uniform(&mut rng, particles * layout.params(), scale);
            KernelSample {
                what: format!("{layers:?} {output:?}, {len} samples, weights ±{scale}"),
                problem: Box::new(NetworkSample {
                    layout,
                    samples: Samples { x, y, len },
                }),
                positions,
            }
        })
        .collect()
}

/// A network and its samples, owned.
struct NetworkSample {
    layout: MlpLayout,
    samples: Samples,
}

impl SampleProblem for NetworkSample {
    fn objective(&self) -> Objective<'_> {
        Objective::network(&self.layout, &self.samples)
    }
}

/// E_T of a network on a data set, or on one data set per swarm of a batch (swarm i on set i: a
/// record's folds, each training on its own rows).
pub struct NetworkError<'a> {
    layout: &'a MlpLayout,
    train: Vec<&'a Samples>,
    /// The first set in the CPU evaluator's block layout, made when the CPU first needs it.
    twin: OnceLock<MlpObjective>,
}

impl<'a> NetworkError<'a> {
    /// The E_T of `layout` on `train` for every swarm, or on `train[i]` for swarm i (a batch).
    pub fn new(layout: &'a MlpLayout, train: Vec<&'a Samples>) -> Self {
        Self {
            layout,
            train,
            twin: OnceLock::new(),
        }
    }

    /// The most samples of any set.
    fn most_samples(&self) -> usize {
        self.train.iter().map(|t| t.len).max().unwrap_or(0)
    }
}

impl KernelObjective for NetworkError<'_> {
    fn name(&self) -> &str {
        "a network's E_T"
    }

    /// The first set's: a swarm of its own runs on it (a batch's swarms each on theirs).
    fn twin(&self) -> &dyn HostObjective {
        self.twin.get_or_init(|| MlpObjective {
            layout: self.layout.clone(),
            data: blocks(self.layout, self.train[0]),
        })
    }

    /// A split evaluation's segment sums (the largest set's).
    fn scratch_per_particle(&self) -> u64 {
        self.most_samples().div_ceil(SEGMENT) as u64 * 4
    }

    /// Checks the network against the kernel, then uploads the sets one after another and the
    /// table of where each sits (binding 9), once for every chunk and iteration.
    fn upload<'o>(
        &'o self,
        gpu: &GpuBackend,
        particles_per_chunk: usize,
    ) -> Result<Box<dyn DeviceScorer + 'o>, BackendError> {
        let layout = self.layout;
        gpu.check_layout(layout)?;
        let mut rows = 0;
        let sets: Vec<SampleSet> = self
            .train
            .iter()
            .map(|data| {
                let set = SampleSet {
                    first: rows as u32,
                    count: data.len as u32,
                };
                rows += data.len;
                set
            })
            .collect();
        // One set (every swarm's) is uploaded as it is; a batch's sets one after another.
        let joined = |part: fn(&Samples) -> &[f32]| -> Cow<'_, [f32]> {
            match &self.train[..] {
                [one] => Cow::Borrowed(part(one)),
                many => Cow::Owned(many.iter().flat_map(|d| part(d).iter().copied()).collect()),
            }
        };
        let (x, y) = (joined(|d| &d.x), joined(|d| &d.y));
        gpu.fits("the training inputs", (x.len() * 4) as u64)?;
        gpu.fits("the training targets", (y.len() * 4) as u64)?;
        let samples = self.most_samples();
        Ok(Box::new(OnDevice {
            layout,
            samples,
            shape: gpu.eval_shape(layout, particles_per_chunk, samples)?,
            xs: gpu.storage("xs", &x),
            ys: gpu.storage("ys", &y),
            sets: gpu.storage("sample-sets", &sets),
        }))
    }
}

/// The network, its data on the device and the evaluation's kernel shape.
struct OnDevice<'o> {
    layout: &'o MlpLayout,
    /// The most samples of any set.
    samples: usize,
    shape: EvalShape,
    xs: wgpu::Buffer,
    ys: wgpu::Buffer,
    /// Where each set sits in `xs` and `ys`.
    sets: wgpu::Buffer,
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
                sample_sets: &self.sets,
            },
        )
    }
}
