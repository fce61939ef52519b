// pso_bests.wgsl: personal bests, the global best by a deterministic reduction (which also
// lowers the personal bests' E_T, advances the iteration counter and renews a random topology's
// links), local social bests (ring, von Neumann, random informants, dynamic sub-swarms, the k
// nearest particles), a competitive swarm's position sums and comprehensive learners'
// exemplars. CPU twin: the phases (B) and (C) of fallback/src/swarm/mod.rs (Worker::run,
// Worker::social_best, Worker::compete's sum) and its argmin; the nearest particles' twin is
// fallback/src/swarm/topology.rs (nearness, nearest_neighbours), the exemplars'
// fallback/src/swarm/exemplars.rs (learning_probability, refresh).
// Prepended: det_math.wgsl, philox.wgsl, permutation.wgsl, order.wgsl, swarm.wgsl (Control,
// Swarms).
//
// Bindings (group 0):
//   0 uniform  BestsParams
//   1 storage  positions: this chunk's particles x dims (read)
//   2 storage  fitness: this iteration's E_T per particle (read)
//   3 storage  pbest: this chunk's personal best positions (read_write)
//   4 storage  pbest_fitness (read_write)
//   5 storage  control: one Control per swarm of the batch (read_write)
//   6 storage  history: swarm s's global best after iteration i at [s * slots + i % slots]
//   7 storage  social: local social best per particle, a global index (read_write)
//   8 storage  swarm_of: the swarm of each particle (read)
//   9 uniform  Swarms: per swarm (first particle, particles, seed low, seed high)
//  10 storage  gbest_rows: each swarm's global best position, swarms x dims; under the
//              competitive rule each swarm's sum of positions instead (read_write)
//  11 storage  block_table: per block (swarm, first index in the swarm, particles, 0) (read)
//  12 storage  block_best: per block its best (E_T bits, index in the swarm) (read_write)
//  13 storage  swarm_blocks: per swarm (first block, blocks) (read)
//  14 storage  stalls: comprehensive learning's iterations without a better personal best per
//              particle (read_write); its exemplars are `social`, particles x dims indices in
//              the swarm
// Shapes: gbest_reduce one workgroup per swarm, after gbest_blocks, one workgroup per block of
// BLOCK particles, when a swarm has more than BLOCK;
// pbest_update one invocation per (particle of a chunk, dimension), local_social one per particle;
// gbest_gather one per (swarm, dimension) for each chunk; swarm_sum one per (swarm, dimension)
// (one chunk only); exemplar_refresh one per particle, before each iteration's update (one
// chunk only). Indices in Control are local to the
// swarm; positions and pbest are indexed within the chunk (particles first_particle ..
// first_particle + particles), the other arrays batch-wide.
// Invariants: the global best is the minimum of (fitness, index) in a total order (NaN last,
// ties to the lowest index), so any reduction tree gives the CPU's answer; no float atomics.

const REDUCE_LANES: u32 = 256u;
const NO_PARTICLE: u32 = 0xFFFFFFFFu;
struct BestsParams {
    particles: u32,
    dims: u32,
    total_iterations: u32,
    history_slots: u32,
    radius: u32,
    has_target: u32,
    target_fitness: f32,
    swarms: u32,
    first_particle: u32,
    // 1: the reduction ends an iteration: it lowers the personal bests' E_T to the iteration's
    // where lower and advances the counter; 0: the initial swarm's, over the personal bests as
    // they are (resumed swarms have no fresh E_T).
    advance: u32,
    // 1: swarms larger than one block reduce in two levels (gbest_blocks, then gbest_reduce).
    blocked: u32,
    // Entries of block_table.
    blocks: u32,
    // 0 global, 1 ring (radius), 2 von Neumann, 3 random informants, 4 dynamic multi-swarm,
    // 5 the nearest particles (neighbours, manhattan).
    topology: u32,
    // Dynamic multi-swarm: particles per sub-swarm, iterations between regroupings.
    group: u32,
    regroup: u32,
    // 1: the competitive rule, whose personal bests are the positions.
    competitive: u32,
    // The nearest neighbourhood's particles, itself included, and its distance (1: Manhattan,
    // 0: Euclidean).
    neighbours: u32,
    manhattan: u32,
    // Always 0: opaque()'s operand.
    zero: u32,
    // Comprehensive learning's refreshing gap m; 0 under every other rule.
    refresh_gap: u32,
}

const TOPOLOGY_RING: u32 = 1u;
const TOPOLOGY_VON_NEUMANN: u32 = 2u;
const TOPOLOGY_RANDOM: u32 = 3u;
const TOPOLOGY_DMS: u32 = 4u;
const TOPOLOGY_NEAREST: u32 = 5u;
const MAX_NEAREST: u32 = 32u;

@group(0) @binding(0) var<uniform> params: BestsParams;
@group(0) @binding(1) var<storage, read> positions: array<f32>;
@group(0) @binding(2) var<storage, read> fitness: array<f32>;
@group(0) @binding(3) var<storage, read_write> pbest: array<f32>;
@group(0) @binding(4) var<storage, read_write> pbest_fitness: array<f32>;
@group(0) @binding(5) var<storage, read_write> control: array<Control>;
@group(0) @binding(6) var<storage, read_write> history: array<f32>;
@group(0) @binding(7) var<storage, read_write> social: array<u32>;
@group(0) @binding(8) var<storage, read> swarm_of: array<u32>;
@group(0) @binding(9) var<uniform> swarms: Swarms;
@group(0) @binding(10) var<storage, read_write> gbest_rows: array<f32>;
@group(0) @binding(11) var<storage, read> block_table: array<vec4<u32>>;
@group(0) @binding(12) var<storage, read_write> block_best: array<vec2<u32>>;
@group(0) @binding(13) var<storage, read> swarm_blocks: array<vec2<u32>>;
@group(0) @binding(14) var<storage, read_write> stalls: array<u32>;

fn opaque_zero() -> u32 {
    return params.zero;
}

var<workgroup> best_f: array<f32, REDUCE_LANES>;
var<workgroup> best_i: array<u32, REDUCE_LANES>;
var<workgroup> wg_done: u32;

// Personal best positions, one invocation per (particle of the chunk, dimension): a particle
// whose new E_T is below its personal best's copies its position. The personal best's E_T is
// lowered afterwards by gbest_reduce, so every invocation of a particle compares against the
// same, old value.
@compute @workgroup_size(64)
fn pbest_update(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let index = gid.x + gid.y * nwg.x * 64u;
    let local = index / params.dims;
    if local >= params.particles {
        return;
    }
    let i = params.first_particle + local;
    if control[swarm_of[i]].done != 0u {
        return;
    }
    let improved = fitness[i] < pbest_fitness[i];
    if params.competitive != 0u || improved {
        pbest[index] = positions[index];
    }
    if params.refresh_gap != 0u && index % params.dims == 0u {
        stalls[i] = select(stalls[i] + 1u, 0u, improved);
    }
}

// Copies each swarm's global best position into gbest_rows when it lies in this chunk.
@compute @workgroup_size(64)
fn gbest_gather(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let index = gid.x + gid.y * nwg.x * 64u;
    let s = index / params.dims;
    let d = index % params.dims;
    if s >= params.swarms {
        return;
    }
    let g = swarms.info[s].x + control[s].gbest_index;
    if g >= params.first_particle && g < params.first_particle + params.particles {
        gbest_rows[s * params.dims + d] = pbest[(g - params.first_particle) * params.dims + d];
    }
}

// A lane's candidate for its swarm's best over the particles first + i, i = i0 + lane,
// i0 + lane + REDUCE_LANES, ... < end (indices local to the swarm). At the end of an iteration
// the personal bests' E_T first take the new ones where lower (pbest_update has copied those
// positions); each particle is this lane's alone. A lane starts empty (NO_PARTICLE).
fn lane_best_of_particles(first: u32, i0: u32, end: u32, lane: u32) -> vec2<u32> {
    var f = 0.0;
    var idx = NO_PARTICLE;
    for (var i = i0 + lane; i < end; i += REDUCE_LANES) {
        var fi = pbest_fitness[first + i];
        if params.advance != 0u {
            let fresh = fitness[first + i];
            if params.competitive != 0u || fresh < fi {
                fi = fresh;
                pbest_fitness[first + i] = fi;
            }
        }
        if idx == NO_PARTICLE || before(fi, i, f, idx) {
            f = fi;
            idx = i;
        }
    }
    return vec2<u32>(bitcast<u32>(f), idx);
}

// The workgroup's minimum of the lanes' candidates (f bits, index), left in best_f[0], best_i[0].
fn workgroup_min(lane: u32, candidate: vec2<u32>) {
    best_f[lane] = bitcast<f32>(candidate.x);
    best_i[lane] = candidate.y;
    workgroupBarrier();
    for (var stride = REDUCE_LANES / 2u; stride > 0u; stride = stride / 2u) {
        if lane < stride {
            let right = best_i[lane + stride];
            let left = best_i[lane];
            if right != NO_PARTICLE
                && (left == NO_PARTICLE || before(best_f[lane + stride], right, best_f[lane], left)) {
                best_f[lane] = best_f[lane + stride];
                best_i[lane] = right;
            }
        }
        workgroupBarrier();
    }
}

// Lane 0 decides for the workgroup whether swarm s is done (or past the last).
fn swarm_skipped(s: u32, lane: u32) -> bool {
    if lane == 0u {
        var done = 1u;
        if s < params.swarms {
            done = control[s].done;
        }
        wg_done = done;
    }
    return workgroupUniformLoad(&wg_done) != 0u;
}

// First level for large swarms (params.blocked): one workgroup per block of at most BLOCK
// particles of one swarm (block_table: swarm, first index in the swarm, count), its best into
// block_best.
@compute @workgroup_size(256)
fn gbest_blocks(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let b = wid.x + wid.y * nwg.x;
    var s = params.swarms;
    if b < params.blocks {
        s = block_table[b].x;
    }
    if swarm_skipped(s, lane) {
        return;
    }
    let entry = block_table[b];
    let first = swarms.info[s].x;
    workgroup_min(lane, lane_best_of_particles(first, entry.y, entry.y + entry.z, lane));
    if lane == 0u {
        block_best[b] = vec2<u32>(bitcast<u32>(best_f[0]), best_i[0]);
    }
}

// The global best of swarm s: over its particles, or (params.blocked) over its blocks' bests;
// then the history, the stop flag and the iteration counter.
@compute @workgroup_size(256)
fn gbest_reduce(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let s = wid.x;
    if swarm_skipped(s, lane) {
        return;
    }
    var candidate: vec2<u32>;
    if params.blocked != 0u {
        let range = swarm_blocks[s];
        candidate = vec2<u32>(0u, NO_PARTICLE);
        for (var k = lane; k < range.y; k += REDUCE_LANES) {
            let c = block_best[range.x + k];
            if candidate.y == NO_PARTICLE
                || before(bitcast<f32>(c.x), c.y, bitcast<f32>(candidate.x), candidate.y) {
                candidate = c;
            }
        }
    } else {
        candidate = lane_best_of_particles(swarms.info[s].x, 0u, swarms.info[s].y, lane);
    }
    workgroup_min(lane, candidate);
    if lane == 0u {
        // The iteration this reduction ends: the update, evaluation and personal bests before it
        // ran as iteration control.iteration + 1, so one dispatch fewer per iteration.
        let it = control[s].iteration + params.advance;
        control[s].iteration = it;
        if params.advance != 0u && !(best_f[0] < control[s].gbest_fitness) {
            control[s].links = it;
        }
        control[s].gbest_index = best_i[0];
        control[s].gbest_fitness = best_f[0];
        history[s * params.history_slots + it % params.history_slots] = best_f[0];
        if it >= params.total_iterations || (params.has_target != 0u && best_f[0] <= params.target_fitness) {
            control[s].done = 1u;
        }
    }
}

// The social best of particle g (a batch index) for the next iteration.
@compute @workgroup_size(64)
fn local_social(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let g = gid.x + gid.y * nwg.x * 64u;
    if g >= params.particles {
        return;
    }
    let s = swarm_of[g];
    let info = swarms.info[s];
    let first = info.x;
    let n = info.y;
    let i = g - first;
    var best = i;
    if params.topology == TOPOLOGY_VON_NEUMANN {
        // i, i -+ 1 and i -+ floor(sqrt(n)) (mod n).
        let c = von_neumann_width(n) % n;
        let candidates = array<u32, 4>((i + n - 1u) % n, (i + 1u) % n, (i + n - c) % n, (i + c) % n);
        for (var k = 0u; k < 4u; k++) {
            best = better(candidates[k], best, first);
        }
    } else if params.topology == TOPOLOGY_RANDOM {
        // Itself and three informants of the link epoch: words 0..2 of one draw, mod n.
        let r = philox4x32_10(vec4<u32>(i, control[s].links, 0u, STREAM_INFORMANTS), info.zw);
        let candidates = array<u32, 3>(r.x % n, r.y % n, r.z % n);
        for (var k = 0u; k < 3u; k++) {
            best = better(candidates[k], best, first);
        }
    } else if params.topology == TOPOLOGY_NEAREST {
        best = nearest_best(i, first, n);
    } else if params.topology == TOPOLOGY_DMS {
        let it = control[s].iteration;
        if it * 10u >= params.total_iterations * 9u {
            // The run's last tenth is global-best.
            best = control[s].gbest_index;
        } else {
            // The group consecutive positions of the epoch's permutation that hold i.
            let p = permutation_of(n, it / params.regroup, PURPOSE_REGROUP, info.zw);
            let start = position_of(p, i) / params.group * params.group;
            let end = min(start + params.group, n);
            for (var q = start; q < end; q++) {
                best = better(permuted(p, q), best, first);
            }
        }
    } else {
        let r = min(params.radius, n / 2u);
        best = (i + n - r) % n;
        for (var o = 1u; o <= 2u * r; o++) {
            best = better((i + n - r + o) % n, best, first);
        }
    }
    social[g] = first + best;
}

// The distance's ranking value between rows a and b of the chunk: the sum over dimensions, in
// order, of |a_d - b_d| (Manhattan) or (a_d - b_d)^2 (Euclidean; the square ranks as the
// distance), each product kept apart from the sum by opaque() (the twin's nearness).
fn nearness(a: u32, b: u32) -> f32 {
    var sum = 0.0;
    for (var d = 0u; d < params.dims; d++) {
        let t = positions[a * params.dims + d] - positions[b * params.dims + d];
        if params.manhattan != 0u {
            sum = sum + abs(t);
        } else {
            sum = sum + opaque(t * t);
        }
    }
    return sum;
}

// The best personal best among particle i and the neighbours - 1 particles nearest to it (their
// current positions; one chunk, so rows are the batch's from first). The sorted list of the
// nearest, in the order of bests on nearness (before), is kept by the twin's insertions
// (nearest_neighbours).
fn nearest_best(i: u32, first: u32, n: u32) -> u32 {
    var near_d: array<f32, MAX_NEAREST>;
    var near_j: array<u32, MAX_NEAREST>;
    let listed = params.neighbours - 1u;
    if listed == 0u {
        return i;
    }
    let row = first - params.first_particle;
    var kept = 0u;
    for (var j = 0u; j < n; j++) {
        if j == i {
            continue;
        }
        let d = nearness(row + i, row + j);
        if kept < listed {
            kept++;
        } else if !before(d, j, near_d[kept - 1u], near_j[kept - 1u]) {
            continue;
        }
        var at = kept - 1u;
        while at > 0u && before(d, j, near_d[at - 1u], near_j[at - 1u]) {
            near_d[at] = near_d[at - 1u];
            near_j[at] = near_j[at - 1u];
            at--;
        }
        near_d[at] = d;
        near_j[at] = j;
    }
    var best = i;
    for (var q = 0u; q < kept; q++) {
        best = better(near_j[q], best, first);
    }
    return best;
}

// j if its personal best comes before best's (indices in the swarm from first), else best.
fn better(j: u32, best: u32, first: u32) -> u32 {
    if before(pbest_fitness[first + j], j, pbest_fitness[first + best], best) {
        return j;
    }
    return best;
}

// A competitive swarm's sum of positions (its personal bests), one invocation per (swarm,
// dimension), particles added in index order (the CPU twin's order).
@compute @workgroup_size(64)
fn swarm_sum(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let index = gid.x + gid.y * nwg.x * 64u;
    let s = index / params.dims;
    let d = index % params.dims;
    if s >= params.swarms {
        return;
    }
    let info = swarms.info[s];
    var sum = 0.0;
    for (var i = 0u; i < info.y; i++) {
        sum = sum + pbest[(info.x + i) * params.dims + d];
    }
    gbest_rows[s * params.dims + d] = sum;
}

// floor(sqrt(n)), at least 1, exact in integers (the float root only starts the search).
fn von_neumann_width(n: u32) -> u32 {
    var c = u32(sqrt(f32(n)));
    while c > 0u && c * c > n {
        c--;
    }
    while (c + 1u) * (c + 1u) <= n {
        c++;
    }
    return max(c, 1u);
}

// Liang's learning probability of particle i of n: 0.05 + 0.45 (e^(10 i / (n - 1)) - 1) /
// (e^10 - 1) (the twin's learning_probability).
fn learning_probability(i: u32, n: u32) -> f32 {
    if n < 2u {
        return 0.05;
    }
    let t = opaque(10.0 * opaque(f32(i) * det_rcp(f32(n - 1u))));
    let grown = det_exp(t) - 1.0;
    let scale = det_rcp(det_exp(10.0) - 1.0);
    return 0.05 + opaque(0.45 * opaque(grown * scale));
}

// The better personal best of two particles other than i drawn from the words a and b (indices
// in the swarm from first; the twin's tournament).
fn tournament(i: u32, n: u32, a: u32, b: u32, first: u32) -> u32 {
    var j1 = a % (n - 1u);
    j1 = j1 + select(0u, 1u, j1 >= i);
    var j2 = b % (n - 1u);
    j2 = j2 + select(0u, 1u, j2 >= i);
    if before(pbest_fitness[first + j1], j1, pbest_fitness[first + j2], j2) {
        return j1;
    }
    return j2;
}

// Comprehensive learning before an iteration's update, one invocation per particle (a batch
// index; one chunk): a particle whose personal best has not improved for the refreshing gap
// draws new exemplars for the iteration (the twin's refresh: per dimension d, draw (d, i,
// iteration), word 0 against the learning probability, words 1 and 2 the tournament; with no
// dimension learning, draw (dims, i, iteration) picks one).
@compute @workgroup_size(64)
fn exemplar_refresh(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let g = gid.x + gid.y * nwg.x * 64u;
    if g >= params.particles {
        return;
    }
    let s = swarm_of[g];
    let c = control[s];
    if c.done != 0u || stalls[g] < params.refresh_gap {
        return;
    }
    stalls[g] = 0u;
    let info = swarms.info[s];
    let first = info.x;
    let n = info.y;
    let i = g - first;
    let iteration = c.iteration + 1u;
    let pc = learning_probability(i, n);
    var learns = false;
    for (var d = 0u; d < params.dims; d++) {
        let r = philox4x32_10(vec4<u32>(d, i, iteration, STREAM_EXEMPLAR), info.zw);
        var e = i;
        if n > 1u && unit_f32(r.x) < pc {
            e = tournament(i, n, r.y, r.z, first);
            learns = true;
        }
        social[g * params.dims + d] = e;
    }
    if !learns && n > 1u && params.dims > 0u {
        let r = philox4x32_10(vec4<u32>(params.dims, i, iteration, STREAM_EXEMPLAR), info.zw);
        social[g * params.dims + r.x % params.dims] = tournament(i, n, r.y, r.z, first);
    }
}
