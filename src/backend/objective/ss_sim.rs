//! A neural state-space model's simulation (free-run) error over windows of a record:
//! `ss_sim.wgsl`, one invocation per particle running the model's recurrence over every window,
//! and its twin `fallback/src/ss_sim.rs`.

use bytemuck::{Pod, Zeroable};

use super::registry::{sample_rng, series, uniform, windows};
use super::series::{self, Series, SeriesKernel, SeriesProblem};
use super::{HostObjective, KernelEntry, KernelObjective, KernelSample, Objective, SampleProblem};
use crate::backend::gpu::{
    layout_of, Constant, Contract, DeviceScorer, GpuBackend, ShaderModule, Twin, MAX_PRIVATE_WIDTH,
};
use crate::error::BackendError;
use psonn_fallback::ss_sim::StateSpaceSimulation;

/// The kernel's registry entry: shader, twin, module and sample problems.
pub const KERNEL: KernelEntry = KernelEntry {
    twin: Twin {
        shader: "ss_sim.wgsl",
        twin: "fallback/src/ss_sim.rs",
        role: "each particle's neural state-space simulation error over its windows",
    },
    module: ShaderModule {
        name: "ss_sim",
        source: SS_SIM_WGSL,
        contract,
    },
    samples,
};

/// What `ss_sim.wgsl` shares with its twin: the private arrays' width, the output band, the
/// state's bound, and its uniform.
fn contract() -> Contract {
    let (lo, hi) = psonn_fallback::narx_sim::BAND;
    Contract::det_math()
        .constants([
            ("MAX_WIDTH", Constant::count(MAX_PRIVATE_WIDTH)),
            ("BAND_LO", Constant::f32(lo)),
            ("BAND_HI", Constant::f32(hi)),
            (
                "STATE_BOUND",
                Constant::f32(psonn_fallback::ss_sim::STATE_BOUND),
            ),
        ])
        .layout(
            "SsParams",
            layout_of!(SsParams; particles, first_particle, dims, states, inputs, outputs,
                hidden, lags, gain, zero, step_from, step_to, pad0, pad1, pad2, pad3),
        )
        .layout(
            "Problem",
            layout_of!(SeriesProblem; u_at, y_at, len, window, windows, origin, steps, pad0),
        )
}

/// Models of one to four states, one and two series each way, encoders of one to three lags,
/// parameters from tame to diverging (states and outputs held, NaN included).
fn samples(seed: u64) -> Vec<KernelSample> {
    use psonn_fallback::ss_sim::StateSpaceLayout;
    let mut rng = sample_rng(seed);
    let cases = [
        ((2, 1, 1), 10, 2, 10, 0.3),
        ((3, 1, 1), 6, 3, 40, 5.0),
        ((4, 2, 2), 5, 1, 25, 1e20),
        ((1, 1, 1), 1, 1, 7, 0.3),
    ];
    cases
        .into_iter()
        .map(|((states, inputs, outputs), hidden, lags, horizon, scale)| {
            let layout = StateSpaceLayout {
                states,
                inputs,
                outputs,
                hidden,
                lags,
                gain: 1.0,
            };
            let len = 90;
            let problem = StateSpaceSimulation {
                origin: uniform(&mut rng, layout.params(), 0.3),
                u: series(&mut rng, inputs, len),
                y: series(&mut rng, outputs, len),
                layout,
                windows: windows(lags, len, horizon),
            };
            let positions = uniform(&mut rng, 23 * layout.params(), scale);
            KernelSample {
                what: format!("{states} states, {inputs} in, {outputs} out, {hidden} hidden, lags {lags}, windows of {horizon}, parameters ±{scale}"),
                problem: Box::new(StateSpaceSample(problem)),
                positions,
            }
        })
        .collect()
}

/// A state-space simulation problem, owned.
struct StateSpaceSample(StateSpaceSimulation);

impl SampleProblem for StateSpaceSample {
    fn objective(&self) -> Objective<'_> {
        Objective::state_space(&self.0)
    }
}

/// `shaders/ss_sim.wgsl` with its math and the series bindings it shares prepended.
pub const SS_SIM_WGSL: &str = concat!(
    include_str!("../../../shaders/det_math.wgsl"),
    include_str!("../../../shaders/series.wgsl"),
    include_str!("../../../shaders/ss_sim.wgsl")
);

/// The simulation error of state-space problems of one shape: one for every swarm, or one per
/// swarm of a batch (swarm i on problem i).
pub struct StateSpaceError<'a>(pub Vec<&'a StateSpaceSimulation>);

/// What one invocation of `ss_sim.wgsl` counts against a CPU driver's loop cap, as (per step,
/// per segment): per step g's and f's layers, the outputs, the state update, the move to the
/// next window and its encoder (an upper bound: a window's first step runs it, and in a batch
/// the particles of other problems run side by side with it); per segment the walk past the
/// windows before the segment and the resumed state. A loop entry counts as an iteration (an
/// estimate, as the NARX kernel's; [`series::segments`] adds the margin).
fn ss_loops(p: &StateSpaceSimulation) -> (u64, u64) {
    let l = &p.layout;
    let (nx, nu, ny, nh) = (l.states, l.inputs, l.outputs, l.hidden);
    let encoder = nx * (l.encoder_inputs() + nu + ny + 2);
    let per_step = nh * (nx + 2)
        + ny * (nx + nh + 2)
        + 2 * nx
        + nu
        + nh * (nx + nu + 2)
        + nx * (nx + nh + nu + 3)
        + encoder
        + 8;
    let per_segment = p.windows.len() + 2 * nx + 6;
    (per_step as u64, per_segment as u64)
}

impl KernelObjective for StateSpaceError<'_> {
    fn name(&self) -> &str {
        "the state-space simulation error"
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
        let widest = problem.layout.max_width();
        if widest > MAX_PRIVATE_WIDTH {
            return Err(BackendError::Unavailable(format!(
                "the state-space kernel takes states + inputs, hidden neurons and outputs of up to {MAX_PRIVATE_WIDTH}, got {widest}; use ⟨backend=cpu⟩"
            )));
        }
        let what = "one step of this state-space simulation (beside every window's encoder)";
        Ok(Box::new(series::scorer(
            gpu,
            &self.0,
            (what, ss_loops),
            particles_per_chunk,
        )?))
    }
}

impl SeriesKernel for StateSpaceSimulation {
    type Params = SsParams;
    const LABEL: &'static str = "ss-sim";
    const SOURCE: &'static str = SS_SIM_WGSL;
    const ENTRY: &'static str = "ss_sim";
    fn params(&self, particles: usize, first: usize) -> SsParams {
        SsParams::of(self, particles, first)
    }
    fn series(&self) -> Series<'_> {
        ((&self.u, &self.y), &self.windows, &self.origin)
    }
    fn steps(&self) -> usize {
        StateSpaceSimulation::steps(self)
    }
    /// The running sum of squared errors and the state.
    fn resume_floats(&self) -> usize {
        self.layout.states + 1
    }
    fn segment(&self, params: SsParams, [from, to]: [u32; 2]) -> SsParams {
        SsParams {
            step_from: from,
            step_to: to,
            ..params
        }
    }
}

/// `SsParams` of `ss_sim.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct SsParams {
    pub particles: u32,
    pub first_particle: u32,
    pub dims: u32,
    pub states: u32,
    pub inputs: u32,
    pub outputs: u32,
    pub hidden: u32,
    pub lags: u32,
    pub gain: f32,
    pub zero: u32,
    /// The first step of the segment run (counted across the windows in order)…
    pub step_from: u32,
    /// …and the step after its last.
    pub step_to: u32,
    pub pad0: u32,
    pub pad1: u32,
    pub pad2: u32,
    pub pad3: u32,
}

impl SsParams {
    /// The uniform of `problem`'s shape for the `particles` particles of a chunk starting at
    /// batch index `first` (no step range: [`SeriesKernel::segment`] sets it).
    pub fn of(p: &StateSpaceSimulation, particles: usize, first: usize) -> Self {
        let l = &p.layout;
        Self {
            particles: particles as u32,
            first_particle: first as u32,
            dims: l.params() as u32,
            states: l.states as u32,
            inputs: l.inputs as u32,
            outputs: l.outputs as u32,
            hidden: l.hidden as u32,
            lags: l.lags as u32,
            gain: l.gain,
            zero: 0,
            step_from: 0,
            step_to: 0,
            pad0: 0,
            pad1: 0,
            pad2: 0,
            pad3: 0,
        }
    }
}
