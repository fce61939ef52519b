// pso_update.wgsl: eqs. (1)-(2), velocity and position of every particle.
// CPU twin: fallback/src/pso_update.rs. Prepended: det_math.wgsl, philox.wgsl, permutation.wgsl,
// order.wgsl, swarm.wgsl (Control, Swarms).
//
// Bindings (group 0):
//   0 uniform  UpdateParams
//   1 storage  positions: this chunk's particles x dims (read_write)
//   2 storage  velocities: this chunk's particles x dims (read_write)
//   3 storage  pbest: this chunk's personal best positions, particles x dims (read)
//   4 storage  social: index of each particle's social best (a local topology) (read); under
//              comprehensive learning each particle's exemplar per dimension, particles x dims
//              indices in the swarm
//   5 storage  control: one Control per swarm (iterations done so far: this update belongs to
//              the next; done: skipped) (read)
//   6 storage  inertia: w of iteration i at [i % INERTIA_SLOTS] (read)
//   7 storage  swarm_of: the swarm of each particle (read)
//   8 uniform  Swarms: per swarm (first particle, particles, seed low, seed high)
//   9 storage  gbest_rows: each swarm's global best position, swarms x dims (read; used when
//              `gathered`, i.e. when the batch is cut into chunks and the global best's row may
//              lie in another chunk's buffer; otherwise it is read from pbest directly); under
//              the competitive rule each swarm's sum of positions
//  10 storage  pbest_fitness: batch-wide (read; the competitive rule's E_T of each particle)
// Shape: one invocation per (particle, dimension pair) of the chunk, 64 per workgroup, 2-D grid.
// Indices: positions, velocities and pbest within the chunk (particles first_particle ..
// first_particle + particles of the batch); swarm_of and social batch-wide.
// Invariants: (r1, r2) of dimension d are words 2(d mod 2), 2(d mod 2)+1 of the Philox draw
// (pair d/2, particle index within its swarm, iteration, STREAM_UPDATE) under the swarm's seed,
// so a swarm in a batch moves exactly as it would alone. Under the competitive rule (Cheng & Jin
// 2015) only the loser of each pair of the iteration's permutation moves, with r3 from word
// d mod 2 of the draw (pair d/2, particle, iteration, STREAM_COMPETE).

struct UpdateParams {
    particles: u32,
    dims: u32,
    pairs: u32,
    global_topology: u32,
    first_particle: u32,
    gathered: u32,
    zero: u32,
    inertia_slots: u32,
    c1: f32,
    c2: f32,
    v_max: f32,
    x_min: f32,
    x_max: f32,
    // 1: the competitive rule with pull phi towards the mean.
    competitive: u32,
    phi: f32,
    // What the bounds do to a particle that would pass them: 0 absorb (it stops, its velocity
    // component lost), 1 clamp (it stops, the velocity kept), 2 periodic (it comes back in from
    // the other side); inv_width = 1 / (x_max - x_min), rounded once on the host.
    walls: u32,
    inv_width: f32,
    // 1: comprehensive learning, each dimension pulled towards its exemplar's personal best
    // (c2 is 0: the one pull is c1's).
    learning: u32,
    pad1: u32,
    pad2: u32,
}

const WALLS_CLAMP: u32 = 1u;
const WALLS_PERIODIC: u32 = 2u;

@group(0) @binding(0) var<uniform> params: UpdateParams;
@group(0) @binding(1) var<storage, read_write> positions: array<f32>;
@group(0) @binding(2) var<storage, read_write> velocities: array<f32>;
@group(0) @binding(3) var<storage, read> pbest: array<f32>;
@group(0) @binding(4) var<storage, read> social: array<u32>;
@group(0) @binding(5) var<storage, read> control: array<Control>;
@group(0) @binding(6) var<storage, read> inertia: array<f32>;
@group(0) @binding(7) var<storage, read> swarm_of: array<u32>;
@group(0) @binding(8) var<uniform> swarms: Swarms;
@group(0) @binding(9) var<storage, read> gbest_rows: array<f32>;
@group(0) @binding(10) var<storage, read> pbest_fitness: array<f32>;

fn opaque_zero() -> u32 {
    return params.zero;
}

// eq. (2)'s bounds: where a particle whose free move ends at x_free with velocity v ends up,
// and its velocity then (the twin's hold).
fn hold(x_free: f32, v: f32) -> vec2<f32> {
    let x_held = clamp(x_free, params.x_min, params.x_max);
    if params.walls == WALLS_CLAMP {
        return vec2<f32>(x_held, v);
    }
    if params.walls == WALLS_PERIODIC {
        if x_held == x_free {
            return vec2<f32>(x_free, v);
        }
        let width = params.x_max - params.x_min;
        let turns = floor(opaque((x_free - params.x_min) * params.inv_width));
        // Rounding can leave the result a step outside: held in the box.
        return vec2<f32>(clamp(x_free - opaque(turns * width), params.x_min, params.x_max), v);
    }
    return vec2<f32>(x_held, select(0.0, v, x_held == x_free));
}

// eq. (1) clamped to +-v_max, eq. (2) held in the bounds by the walls.
fn update_dimension(w: f32, x: f32, v: f32, p: f32, g: f32, r1: f32, r2: f32) -> vec2<f32> {
    let cognitive = opaque(opaque(params.c1 * r1) * (p - x));
    let social_pull = opaque(opaque(params.c2 * r2) * (g - x));
    let v_new = clamp((opaque(w * v) + cognitive) + social_pull, -params.v_max, params.v_max);
    return hold(x + v_new, v_new);
}

// Cheng & Jin's eqs. (6)-(7) for one dimension of a loser: v <- r1 v + r2 (x_w - x) +
// phi r3 (mean - x), clamped; x <- x + v held by the walls of update_dimension.
fn compete_dimension(x: f32, v: f32, winner: f32, mean: f32, r1: f32, r2: f32, r3: f32) -> vec2<f32> {
    let inertia_part = opaque(r1 * v);
    let learned = opaque(r2 * (winner - x));
    let social_pull = opaque(opaque(params.phi * r3) * (mean - x));
    let v_new = clamp((inertia_part + learned) + social_pull, -params.v_max, params.v_max);
    return hold(x + v_new, v_new);
}

// A competitive iteration's update of (particle, pair): the loser of the particle's pair learns
// from the winner; a winner or the odd one out keeps its place (one chunk: rows batch-wide).
fn compete(particle: u32, pair: u32, swarm: u32, info: vec4<u32>, iteration: u32) {
    let n = info.y;
    let i = particle - info.x;
    let pairs = permutation_of(n, iteration, PURPOSE_COMPETE, info.zw);
    let mate = position_of(pairs, i) ^ 1u;
    if mate >= n {
        return;
    }
    let o = permuted(pairs, mate);
    if !before(pbest_fitness[info.x + o], o, pbest_fitness[particle], i) {
        return;
    }
    let r = philox4x32_10(vec4<u32>(pair, i, iteration, STREAM_UPDATE), info.zw);
    let r3 = philox4x32_10(vec4<u32>(pair, i, iteration, STREAM_COMPETE), info.zw);
    let words = array<u32, 4>(r.x, r.y, r.z, r.w);
    let thirds = array<u32, 2>(r3.x, r3.y);
    // The mean position: each sum times the deterministic reciprocal of n (the twin's
    // mean_position).
    let inv_n = det_rcp(f32(n));
    for (var half = 0u; half < 2u; half++) {
        let d = 2u * pair + half;
        if d < params.dims {
            let at = particle * params.dims + d;
            let xv = compete_dimension(
                positions[at],
                velocities[at],
                pbest[(info.x + o) * params.dims + d],
                opaque(gbest_rows[swarm * params.dims + d] * inv_n),
                unit_f32(words[2u * half]),
                unit_f32(words[2u * half + 1u]),
                unit_f32(thirds[half]),
            );
            positions[at] = xv.x;
            velocities[at] = xv.y;
        }
    }
}

@compute @workgroup_size(64)
fn pso_update(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let index = gid.x + gid.y * nwg.x * 64u;
    let local = index / params.pairs;
    let pair = index % params.pairs;
    if local >= params.particles {
        return;
    }
    let particle = params.first_particle + local;
    let swarm = swarm_of[particle];
    let c = control[swarm];
    if c.done != 0u {
        return;
    }
    let info = swarms.info[swarm];
    let iteration = c.iteration + 1u;
    if params.competitive != 0u {
        compete(particle, pair, swarm, info, iteration);
        return;
    }
    let w = inertia[iteration % params.inertia_slots];
    let r = philox4x32_10(vec4<u32>(pair, particle - info.x, iteration, STREAM_UPDATE), vec2<u32>(info.z, info.w));
    let words = array<u32, 4>(r.x, r.y, r.z, r.w);
    let g = select(social[particle], info.x + c.gbest_index, params.global_topology != 0u);
    for (var half = 0u; half < 2u; half++) {
        let d = 2u * pair + half;
        if d < params.dims {
            let at = local * params.dims + d;
            var social_best: f32;
            var own_best = pbest[at];
            if params.learning != 0u {
                // The exemplar's personal best is both pulls' target (c2 = 0: one pull).
                let e = info.x + social[particle * params.dims + d];
                own_best = pbest[(e - params.first_particle) * params.dims + d];
                social_best = own_best;
            } else if params.gathered != 0u {
                social_best = gbest_rows[swarm * params.dims + d];
            } else {
                social_best = pbest[(g - params.first_particle) * params.dims + d];
            }
            let xv = update_dimension(
                w,
                positions[at],
                velocities[at],
                own_best,
                social_best,
                unit_f32(words[2u * half]),
                unit_f32(words[2u * half + 1u]),
            );
            positions[at] = xv.x;
            velocities[at] = xv.y;
        }
    }
}
