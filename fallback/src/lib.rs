//! # psonn-fallback: the CPU backend of psonn
//!
//! The CPU twin of every WGSL shader in `shaders/`, written to mirror the shader's arithmetic
//! order line for line so the two backends agree bit for bit on a driver that neither fuses nor
//! reassociates (lavapipe), and the resident swarm engine that drives them on all cores.
//! No wgpu here: this crate is what runs when there is no GPU.
//!
//! The table of every shader and its twin is `psonn::backend::gpu::twins::TWINS` (in the main
//! crate, beside the shaders' Rust side); its tests check each shader's constants and uniform
//! layouts against this crate's.
//!
//! [`vector_unit`] detects the processor's vector unit once (or takes a lower one from
//! `PSONN_CPU_LEVEL`) and hands out the proofs the vector paths need. On a processor with
//! AVX2 or AVX-512, hot paths run as intrinsics that spell the same operations in the same order
//! (with exact substitutions each module lists): `one_hidden_avx2` and `one_hidden_avx512` for
//! [`mlp_eval`]'s one-hidden-layer nets and `philox_avx2` and `philox_avx512` for the update's
//! random numbers, and `lane_layers_avx2` (on `det_math_avx2`'s exp) for the simulation twins'
//! layers.
//! [`claims`] shares an iteration's moves among the swarm's workers.

pub mod claims;
pub mod det_math;
#[cfg(target_arch = "x86_64")]
mod det_math_avx2;
pub mod inertia;
#[cfg(target_arch = "x86_64")]
mod lane_layers_avx2;
pub mod layout;
pub mod mlp_eval;
pub mod narx_sim;
#[cfg(target_arch = "x86_64")]
mod one_hidden_avx2;
#[cfg(target_arch = "x86_64")]
mod one_hidden_avx512;
pub mod permutation;
pub mod philox;
#[cfg(target_arch = "x86_64")]
mod philox_avx2;
#[cfg(target_arch = "x86_64")]
mod philox_avx512;
pub mod pso_update;
pub mod reduce;
pub mod scara_pid;
pub mod ss_sim;
pub mod swarm;
pub mod vector_unit;

pub use inertia::Inertia;
pub use layout::{MlpLayout, Numerics, OutputActivation};
pub use mlp_eval::SampleBlocks;
pub use pso_update::Walls;
pub use swarm::{
    CpuSwarm, MlpObjective, Norm, Objective, PidObjective, Replacement, SwarmParams, SwarmState,
    Topology, UpdateRule, MAX_NEAREST,
};
