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
    pub layers: [u32; crate::net::MAX_LAYERS],
}

/// `SampleSet` of `mlp_eval.wgsl` (binding 9): where one swarm's samples sit in the inputs and
/// targets.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct SampleSet {
    /// Its first sample's row.
    pub first: u32,
    /// Its samples.
    pub count: u32,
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
    pub walls: u32,
    pub inv_width: f32,
    pub learning: u32,
    pub pad1: u32,
    pub pad2: u32,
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
    pub neighbours: u32,
    pub manhattan: u32,
    pub zero: u32,
    pub refresh_gap: u32,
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
