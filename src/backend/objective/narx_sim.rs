//! A NARX network's simulation (free-run) error over windows of a record: `narx_sim.wgsl`, one
//! invocation per particle running its network's recurrence over every window, and its twin
//! `fallback/src/narx_sim.rs`.

use bytemuck::{Pod, Zeroable};

use super::registry::{sample_rng, series, uniform, windows};
use super::series::{self, Series, SeriesKernel, SeriesProblem};
use super::{
    HostObjective, KernelEntry, KernelObjective, KernelSample, NarxSimulation, Objective,
    SampleProblem,
};
use crate::backend::gpu::{
    layout_of, Constant, Contract, DeviceScorer, GpuBackend, ShaderModule, Twin, MAX_PRIVATE_WIDTH,
};
use crate::error::BackendError;

/// The kernel's registry entry: shader, twin, module and sample problems.
pub const KERNEL: KernelEntry = KernelEntry {
    twin: Twin {
        shader: "narx_sim.wgsl",
        twin: "fallback/src/narx_sim.rs",
        role: "each particle's NARX simulation error over its windows",
    },
    module: ShaderModule {
        name: "narx_sim",
        source: NARX_SIM_WGSL,
        contract,
    },
    samples,
};

/// What `narx_sim.wgsl` shares with its twin: the private arrays' sizes, the output band, and
/// its uniform.
fn contract() -> Contract {
    let (lo, hi) = psonn_fallback::narx_sim::BAND;
    Contract::det_math()
        .constants([
            ("MAX_WIDTH", Constant::count(MAX_PRIVATE_WIDTH)),
            ("MAX_HISTORY", Constant::count(SIM_MAX_HISTORY)),
            ("BAND_LO", Constant::f32(lo)),
            ("BAND_HI", Constant::f32(hi)),
        ])
        .layout(
            "SimParams",
            layout_of!(SimParams; particles, first_particle, dims, weight_layers,
                out_sigmoid, gain, zero, nu, ny, delay, inputs, outputs, linear,
                step_from, step_to, pad0, pad1, pad2, pad3, pad4, layers),
        )
        .layout(
            "Problem",
            layout_of!(SeriesProblem; u_at, y_at, len, window, windows, origin, steps, pad0),
        )
}

/// NARX networks of one and two series each way, short and long windows, with and without a
/// linear path, weights from tame to diverging (outputs held in the band, NaN included).
fn samples(seed: u64) -> Vec<KernelSample> {
    use crate::net::OutputActivation::Linear;
    let mut rng = sample_rng(seed);
    let cases: [SampleCase; 4] = [
        (&[6, 10, 1], (1, 1, 3, 3), 10, false, 0.5),
        (&[6, 10, 1], (1, 1, 3, 3), 40, true, 3.0),
        (&[8, 5, 2], (2, 2, 2, 2), 15, false, 1e20),
        (&[2, 3, 1], (1, 1, 1, 1), 7, true, 1.0),
    ];
    cases
        .into_iter()
        .map(|(layers, (inputs, outputs, nu, ny), horizon, linear, scale)| {
            let layout = crate::net::layout(layers, 1.0, Linear).expect("a valid sample layout");
            let len = 80;
            let dims = layout.params() + if linear { layout.inputs() * layout.outputs() } else { 0 };
            let problem = NarxSimulation {
                origin: uniform(&mut rng, dims, 0.1),
                u: series(&mut rng, inputs, len),
                y: series(&mut rng, outputs, len),
                layout,
                nu,
                ny,
                delay: 1,
                windows: windows(nu.max(ny), len, horizon),
                linear,
            };
            let positions = uniform(&mut rng, 23 * problem.params(), scale);
            KernelSample {
                what: format!("{layers:?}, lags {nu},{ny}, windows of {horizon}, linear {linear}, weights ±{scale}"),
                problem: Box::new(NarxSample(problem)),
                positions,
            }
        })
        .collect()
}

/// (layers, (input series, output series, n_u, n_y), window steps, linear path, weight scale).
type SampleCase = (
    &'static [usize],
    (usize, usize, usize, usize),
    usize,
    bool,
    f32,
);

/// A NARX simulation problem, owned.
struct NarxSample(NarxSimulation);

impl SampleProblem for NarxSample {
    fn objective(&self) -> Objective<'_> {
        Objective::simulation(&self.0)
    }
}

/// `shaders/narx_sim.wgsl` with its math and the series bindings it shares prepended.
pub const NARX_SIM_WGSL: &str = concat!(
    include_str!("../../../shaders/det_math.wgsl"),
    include_str!("../../../shaders/series.wgsl"),
    include_str!("../../../shaders/narx_sim.wgsl")
);

/// `MAX_HISTORY` of `narx_sim.wgsl` (its `MAX_WIDTH` is the other per-invocation kernels'
/// [`MAX_PRIVATE_WIDTH`]).
pub const SIM_MAX_HISTORY: usize = 64;

/// The simulation error of NARX problems of one shape: one for every swarm, or one per swarm of
/// a batch (swarm i on problem i).
pub struct SimulationError<'a>(pub Vec<&'a NarxSimulation>);

/// What one invocation of `narx_sim.wgsl` counts against a CPU driver's loop cap, as (per step,
/// per segment): per step its regressor loops, each layer's neurons and products, the outputs
/// and the move to the next window; per segment the walk past the windows before the segment
/// and the resumed history. A loop entry counts as an
/// iteration (as the network kernel's count is fitted); an estimate, not fitted to llvmpipe's
/// limit ([`series::segments`] adds a quarter as margin).
fn sim_loops(p: &NarxSimulation) -> (u64, u64) {
    let (inputs, outputs) = (p.u.len(), p.y.len());
    let layers: usize = p
        .layout
        .layers
        .windows(2)
        .map(|w| w[1] * (w[0] + 2) + 1)
        .sum();
    // The linear path: the regressors' copy and per output its sum.
    let n_reg = p.layout.inputs();
    let linear = if p.linear {
        n_reg + 1 + outputs * (n_reg + 1)
    } else {
        0
    };
    let per_step = inputs * (p.nu + 1) + outputs * (p.ny + 1) + layers + 2 * outputs + 6 + linear;
    let per_segment = p.windows.len() + 2 * p.ny * outputs + 8;
    (per_step as u64, per_segment as u64)
}

impl KernelObjective for SimulationError<'_> {
    fn name(&self) -> &str {
        "the simulation error"
    }

    /// The first problem's: a swarm of its own runs on it (a batch's swarms each on theirs).
    fn twin(&self) -> &dyn HostObjective {
        self.0[0]
    }

    /// The recurrence lives in each invocation's registers.
    fn scratch_per_particle(&self) -> u64 {
        0
    }

    /// Checks that the problems fit the kernel and the device, then uploads their series,
    /// windows and origins (bindings 2–5, 8), once for every chunk and iteration.
    fn upload<'o>(
        &'o self,
        gpu: &GpuBackend,
        particles_per_chunk: usize,
    ) -> Result<Box<dyn DeviceScorer + 'o>, BackendError> {
        let problem = self.0[0];
        gpu.check_layout(&problem.layout)?;
        let widest = problem.layout.max_width();
        let history = problem.ny * problem.y.len();
        if widest > MAX_PRIVATE_WIDTH || history > SIM_MAX_HISTORY {
            return Err(BackendError::Unavailable(format!(
                "the simulation kernel takes layers of up to {MAX_PRIVATE_WIDTH} and up to {SIM_MAX_HISTORY} fed-back outputs (n_y × outputs), got {:?} and {history}; use ⟨backend=cpu⟩",
                problem.layout.layers
            )));
        }
        Ok(Box::new(series::scorer(
            gpu,
            &self.0,
            ("one step of this simulation", sim_loops),
            particles_per_chunk,
        )?))
    }
}

impl SeriesKernel for NarxSimulation {
    type Params = SimParams;
    const LABEL: &'static str = "narx-sim";
    const SOURCE: &'static str = NARX_SIM_WGSL;
    const ENTRY: &'static str = "narx_sim";
    fn params(&self, particles: usize, first: usize) -> SimParams {
        SimParams::of(self, particles, first)
    }
    fn series(&self) -> Series<'_> {
        ((&self.u, &self.y), &self.windows, &self.origin)
    }
    fn steps(&self) -> usize {
        NarxSimulation::steps(self)
    }
    /// The running sum of squared errors and the fed-back outputs.
    fn resume_floats(&self) -> usize {
        self.ny * self.y.len() + 1
    }
    fn segment(&self, params: SimParams, [from, to]: [u32; 2]) -> SimParams {
        SimParams {
            step_from: from,
            step_to: to,
            ..params
        }
    }
}

/// `SimParams` of `narx_sim.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct SimParams {
    pub particles: u32,
    pub first_particle: u32,
    pub dims: u32,
    pub weight_layers: u32,
    pub out_sigmoid: u32,
    pub gain: f32,
    pub zero: u32,
    pub nu: u32,
    pub ny: u32,
    pub delay: u32,
    pub inputs: u32,
    pub outputs: u32,
    pub linear: u32,
    /// The first step of the segment run (counted across the windows in order)…
    pub step_from: u32,
    /// …and the step after its last.
    pub step_to: u32,
    pub pad0: u32,
    pub pad1: u32,
    pub pad2: u32,
    pub pad3: u32,
    pub pad4: u32,
    pub layers: [u32; crate::net::MAX_LAYERS],
}

impl SimParams {
    /// The uniform of `problem`'s shape for the `particles` particles of a chunk starting at
    /// batch index `first` (no step range: [`SeriesKernel::segment`] sets it).
    pub fn of(
        p: &psonn_fallback::narx_sim::NarxSimulation,
        particles: usize,
        first: usize,
    ) -> Self {
        let mut layers = [0u32; crate::net::MAX_LAYERS];
        for (slot, &n) in layers.iter_mut().zip(&p.layout.layers) {
            *slot = n as u32;
        }
        Self {
            particles: particles as u32,
            first_particle: first as u32,
            dims: p.params() as u32,
            weight_layers: (p.layout.layers.len() - 1) as u32,
            out_sigmoid: (p.layout.output == psonn_fallback::OutputActivation::Sigmoid) as u32,
            gain: p.layout.gain,
            zero: 0,
            nu: p.nu as u32,
            ny: p.ny as u32,
            delay: p.delay as u32,
            inputs: p.u.len() as u32,
            outputs: p.y.len() as u32,
            linear: p.linear as u32,
            step_from: 0,
            step_to: 0,
            pad0: 0,
            pad1: 0,
            pad2: 0,
            pad3: 0,
            pad4: 0,
            layers,
        }
    }
}
