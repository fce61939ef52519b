//! Host mirrors of the shaders' uniform blocks and of the resident swarm's control word.
//! Field order and padding match the WGSL structs (16-byte aligned sizes).

use bytemuck::{Pod, Zeroable};

/// `EvalParams` of `mlp_eval.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct EvalParams {
    pub particles: u32,
    pub first_particle: u32,
    pub dims: u32,
    pub samples: u32,
    pub weight_layers: u32,
    pub out_sigmoid: u32,
    pub gain: f32,
    pub zero: u32,
    pub layers: [u32; 16],
}

/// `UpdateParams` of `pso_update.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct UpdateParams {
    pub particles: u32,
    pub dims: u32,
    pub pairs: u32,
    pub global_topology: u32,
    pub first_particle: u32,
    pub gathered: u32,
    pub zero: u32,
    pub inertia_slots: u32,
    pub c1: f32,
    pub c2: f32,
    pub v_max: f32,
    pub x_min: f32,
    pub x_max: f32,
    pub competitive: u32,
    pub phi: f32,
    pub pad: u32,
}

/// `BestsParams` of `pso_bests.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct BestsParams {
    pub particles: u32,
    pub dims: u32,
    pub total_iterations: u32,
    pub history_slots: u32,
    pub radius: u32,
    pub has_target: u32,
    pub target_fitness: f32,
    pub swarms: u32,
    pub first_particle: u32,
    pub advance: u32,
    pub blocked: u32,
    pub blocks: u32,
    pub topology: u32,
    pub group: u32,
    pub regroup: u32,
    pub competitive: u32,
}

/// Most swarms in one batch (the `Swarms` uniform's array length in the shaders).
pub const MAX_SWARMS: usize = 256;

/// `Swarms` of `pso_update.wgsl` and `pso_bests.wgsl`: per swarm (first particle, particles,
/// seed low word, seed high word).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct SwarmsUniform {
    pub info: [[u32; 4]; MAX_SWARMS],
}

/// `Control` of the shaders: the resident swarm's iteration, stop flag, global best and random
/// topology's link epoch.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct Control {
    pub iteration: u32,
    pub done: u32,
    pub gbest_index: u32,
    pub gbest_fitness: f32,
    pub links: u32,
}

/// Bytes of one [`Control`] on the device.
pub const CONTROL_BYTES: usize = std::mem::size_of::<Control>();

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
    pub windows: u32,
    pub len: u32,
    pub pad0: u32,
    pub pad1: u32,
    pub layers: [u32; 16],
}

impl SimParams {
    /// The uniform of `problem` for the `particles` particles of a chunk starting at batch
    /// index `first`.
    pub fn of(
        p: &psonn_fallback::narx_sim::NarxSimulation,
        particles: usize,
        first: usize,
    ) -> Self {
        let mut layers = [0u32; 16];
        for (slot, &n) in layers.iter_mut().zip(&p.layout.layers) {
            *slot = n as u32;
        }
        Self {
            particles: particles as u32,
            first_particle: first as u32,
            dims: p.layout.params() as u32,
            weight_layers: (p.layout.layers.len() - 1) as u32,
            out_sigmoid: (p.layout.output == psonn_fallback::OutputActivation::Sigmoid) as u32,
            gain: p.layout.gain,
            zero: 0,
            nu: p.nu as u32,
            ny: p.ny as u32,
            delay: p.delay as u32,
            inputs: p.u.len() as u32,
            outputs: p.y.len() as u32,
            windows: p.windows.len() as u32,
            len: p.y.first().map_or(0, |s| s.len()) as u32,
            pad0: 0,
            pad1: 0,
            layers,
        }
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
