//! Gaing's W(K) of a SCARA joint's closed-loop step response: `scara_pid.wgsl`, one invocation
//! per particle simulating its step response, and its twin `fallback/src/scara_pid.rs`.

use bytemuck::{Pod, Zeroable};
use psonn_fallback::PidObjective;

use super::{
    HostObjective, KernelEntry, KernelObjective, KernelSample, Objective, PidProblem, SampleProblem,
};
use crate::backend::gpu::{
    layout_of, ChunkBindings, Constant, Contract, DeviceScorer, EvalPass, GpuBackend, ShaderModule,
    Twin,
};
use crate::error::BackendError;

/// The kernel's registry entry: shader, twin, module and sample problems.
pub const KERNEL: KernelEntry = KernelEntry {
    twin: Twin {
        shader: "scara_pid.wgsl",
        twin: "fallback/src/scara_pid.rs",
        role: "each particle's SCARA PID criterion W(K)",
    },
    module: ShaderModule {
        name: "scara_pid",
        source: SCARA_PID_WGSL,
        contract,
    },
    samples,
};

/// What `scara_pid.wgsl` shares with its twin: the degenerate criterion's value and its
/// uniform.
fn contract() -> Contract {
    Contract::det_math()
        .constants([(
            "W_DEGENERATE",
            Constant::f32(psonn_fallback::scara_pid::W_DEGENERATE),
        )])
        .layout(
            "PidParams",
            layout_of!(PidParams; particles, control_every, periods, zero, inv_inertia,
                torque_constant, damping, back_emf, resistance, inv_inductance, v_max, step,
                dt, dtc, inv_dtc, w_overshoot, w_time, filter_alpha, anti_windup,
                first_particle, gain_min, gain_span),
        )
}

/// Both joints' step responses, plain and with a derivative filter and anti-windup, with gains
/// anywhere in the box and at its corners (zero gains never move: the degenerate W).
fn samples(seed: u64) -> Vec<KernelSample> {
    use crate::plants::scara::{PidOptions, ScaraParams};
    use rand::Rng;
    let mut rng = super::registry::sample_rng(seed);
    let filtered = PidOptions {
        derivative_filter: Some(100.0),
        anti_windup: true,
    };
    [(0, PidOptions::default()), (1, filtered)]
        .into_iter()
        .map(|(joint, options)| {
            let problem =
                ScaraParams::default().pid_problem(joint, 1.0, 0.3, 1e-4, 1e-3, 0.7, options);
            let mut positions: Vec<f32> = (0..21 * 3).map(|_| rng.random::<f32>()).collect();
            positions.extend_from_slice(&[0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.3, 0.0, 1.0]);
            KernelSample {
                what: format!("joint {joint}, {options:?}"),
                problem: Box::new(PidSample(problem)),
                positions,
            }
        })
        .collect()
}

/// A PID problem, owned.
struct PidSample(PidProblem);

impl SampleProblem for PidSample {
    fn objective(&self) -> Objective<'_> {
        Objective::scara_pid(&self.0)
    }
}

/// `shaders/scara_pid.wgsl` with its math prepended.
pub const SCARA_PID_WGSL: &str = concat!(
    include_str!("../../../shaders/det_math.wgsl"),
    include_str!("../../../shaders/scara_pid.wgsl")
);

/// W(K) of a joint's step response, 3 gains a particle.
pub struct StepResponse {
    twin: PidObjective,
}

impl StepResponse {
    /// The criterion of `problem`.
    pub fn new(problem: &PidProblem) -> Self {
        Self {
            twin: PidObjective { problem: *problem },
        }
    }

    /// Samples of one step response.
    fn samples(&self) -> u64 {
        self.twin.problem.periods as u64 + 1
    }
}

impl KernelObjective for StepResponse {
    fn name(&self) -> &str {
        "a SCARA joint's W(K)"
    }

    fn twin(&self) -> &dyn HostObjective {
        &self.twin
    }

    /// The step response's samples.
    fn scratch_per_particle(&self) -> u64 {
        self.samples() * 4
    }

    fn upload<'o>(
        &'o self,
        gpu: &GpuBackend,
        _particles_per_chunk: usize,
    ) -> Result<Box<dyn DeviceScorer + 'o>, BackendError> {
        let p = &self.twin.problem;
        let loops = p.periods as u64 * (p.control_every as u64 + 1) + 2 * self.samples();
        gpu.loop_budget("this step response", loops)?;
        Ok(Box::new(self))
    }
}

/// No skipping of finished swarms: a finished swarm's W is written but never read, since its
/// personal and global bests no longer move.
impl DeviceScorer for &StepResponse {
    fn pass(&self, gpu: &GpuBackend, c: &ChunkBindings<'_>) -> Result<EvalPass, BackendError> {
        let bytes = c.particles as u64 * self.scratch_per_particle();
        gpu.fits("the PID step responses", bytes)?;
        let params = PidParams::of(&self.twin.problem, c.particles, c.first);
        let params = gpu.uniform("pid-params", bytemuck::bytes_of(&params));
        let samples = gpu.scratch("pid-samples", bytes);
        let pipeline = gpu.pipeline("scara-pid", SCARA_PID_WGSL, "scara_pid")?;
        Ok(EvalPass::per_particle(
            gpu,
            "scara-pid",
            pipeline,
            &[
                (0, &params),
                (1, c.positions),
                (2, &samples),
                (3, c.fitness),
            ],
            c.particles,
        ))
    }
}

/// `PidParams` of `scara_pid.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct PidParams {
    pub particles: u32,
    pub control_every: u32,
    pub periods: u32,
    pub zero: u32,
    pub inv_inertia: f32,
    pub torque_constant: f32,
    pub damping: f32,
    pub back_emf: f32,
    pub resistance: f32,
    pub inv_inductance: f32,
    pub v_max: f32,
    pub step: f32,
    pub dt: f32,
    pub dtc: f32,
    pub inv_dtc: f32,
    pub w_overshoot: f32,
    pub w_time: f32,
    pub filter_alpha: f32,
    pub anti_windup: u32,
    pub first_particle: u32,
    pub gain_min: [f32; 4],
    pub gain_span: [f32; 4],
}

impl PidParams {
    /// The uniform of `problem` for the `particles` particles of a chunk starting at batch
    /// index `first`.
    pub fn of(p: &psonn_fallback::scara_pid::PidProblem, particles: usize, first: usize) -> Self {
        Self {
            particles: particles as u32,
            control_every: p.control_every,
            periods: p.periods,
            zero: 0,
            inv_inertia: p.inv_inertia,
            torque_constant: p.torque_constant,
            damping: p.damping,
            back_emf: p.back_emf,
            resistance: p.resistance,
            inv_inductance: p.inv_inductance,
            v_max: p.v_max,
            step: p.step,
            dt: p.dt,
            dtc: p.dtc,
            inv_dtc: p.inv_dtc,
            w_overshoot: p.w_overshoot,
            w_time: p.w_time,
            filter_alpha: p.filter_alpha,
            anti_windup: p.anti_windup,
            first_particle: first as u32,
            gain_min: [p.gain_min[0], p.gain_min[1], p.gain_min[2], 0.0],
            gain_span: [p.gain_span[0], p.gain_span[1], p.gain_span[2], 0.0],
        }
    }
}
