// swarm.wgsl: what every per-particle kernel of a resident swarm reads of the swarms it serves:
// one control word per swarm and the batch's table of swarms. Host side: Control and
// SwarmsUniform in src/backend/gpu/uniforms.rs (their layouts checked against these by
// src/backend/gpu/twins.rs). Prepended to mlp_eval.wgsl, pso_update.wgsl and pso_bests.wgsl,
// which bind `control` and (the update and bests) `swarms` themselves.

const MAX_SWARMS: u32 = 256u;

// A swarm's iterations done, whether it is done (its kernels then skip it), its global best
// (index in the swarm, fitness) and the random topology's link epoch (the last iteration that
// did not improve the global best).
struct Control {
    iteration: u32,
    done: u32,
    gbest_index: u32,
    gbest_fitness: f32,
    links: u32,
}

// Per swarm of a batch: (first particle, particles, seed low word, seed high word).
struct Swarms {
    info: array<vec4<u32>, MAX_SWARMS>,
}
