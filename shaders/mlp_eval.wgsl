// mlp_eval.wgsl: E_T of every particle's network over the whole dataset (eqs. 3-6).
// CPU twin: fallback/src/mlp_eval.rs (reduction: fallback/src/reduce.rs). Prepended: det_math.wgsl,
// swarm.wgsl (Control).
//
// Bindings (group 0):
//   0 uniform  EvalParams
//   1 storage  positions: this chunk's particles x dims, row-major (read)
//   2 storage  xs: samples x inputs, normalised (read)
//   3 storage  ys: samples x outputs, normalised (read)
//   4 storage  fitness: one per particle of the batch (read_write; mlp_eval_split: unused)
//   5 storage  control: one Control per swarm of the batch; a done swarm is skipped (read)
//   6 storage  swarm_of: the swarm of each particle of the batch (read)
//   7 storage  segment_sums: chunk particles x segments (mlp_eval_split writes, mlp_eval_combine
//              reads)
//   8 storage  positions_t: the chunk's positions particle-interleaved, dims x particles
//              (transpose_positions writes; mlp_eval_threads reads them through binding 1)
//   9 storage  sample_sets: where each swarm's samples sit in xs and ys (one SampleSet per
//              swarm of the batch: a record's folds each train on their own rows; a table of
//              one serves every swarm)
// A chunk is particles first_particle .. first_particle + particles of the batch: positions are
// indexed within the chunk, fitness and swarm_of by the batch-wide index. A particle's samples
// are its swarm's set, counted from the set's first: the sums below are those of the set alone.
// Shapes (the host picks one by size; all give the same bits):
//   mlp_eval          one workgroup of LANES invocations per particle, looping over the segments
//   mlp_eval_threads  one invocation per particle, the lanes in a private array, after
//                     transpose_positions has interleaved the particles' parameters
//   mlp_eval_split    one workgroup per (particle, segment), then mlp_eval_combine, one
//                     invocation per particle, adds the segment sums
//   mlp_eval_wide     one workgroup per particle, the samples one after another, each layer's
//                     neurons spread over the lanes, activations in workgroup memory (layers
//                     wider than MAX_WIDTH; the host sizes WIDE_EVEN and WIDE_ODD, the widest
//                     layer at an even and at an odd position, and WIDE_SAMPLES, the samples
//                     taken at once, by rewriting their lines)
// Grids are 2-D (x + y * num_workgroups.x).
// Invariants (the canonical order of reduce.rs): samples are cut into segments of SEGMENT; in a
// segment lane t sums samples t, t + LANES, ... in order; the lanes are tree-summed (t, t + s),
// s = LANES/2 .. 1; segment sums are added in order from 0. No float atomics. Layers at most
// MAX_WIDTH wide (checked by the host).

const LANES: u32 = 64u;
const MAX_WIDTH: u32 = 64u;
const SEGMENT: u32 = 1024u;
const WIDE_EVEN: u32 = 64u;
const WIDE_ODD: u32 = 64u;
const WIDE_SAMPLES: u32 = 1u;

struct EvalParams {
    particles: u32,
    first_particle: u32,
    dims: u32,
    // The most samples of any set (mlp_eval_split's segments a particle).
    samples: u32,
    weight_layers: u32,
    out_sigmoid: u32,
    gain: f32,
    zero: u32,
    layers: array<vec4<u32>, 4>,
}

@group(0) @binding(0) var<uniform> params: EvalParams;
@group(0) @binding(1) var<storage, read> positions: array<f32>;
@group(0) @binding(2) var<storage, read> xs: array<f32>;
@group(0) @binding(3) var<storage, read> ys: array<f32>;
@group(0) @binding(4) var<storage, read_write> fitness: array<f32>;
@group(0) @binding(5) var<storage, read> control: array<Control>;
@group(0) @binding(6) var<storage, read> swarm_of: array<u32>;
@group(0) @binding(7) var<storage, read_write> segment_sums: array<f32>;
@group(0) @binding(8) var<storage, read_write> positions_t: array<f32>;
@group(0) @binding(9) var<storage, read> sample_sets: array<SampleSet>;

// A swarm's samples: xs and ys rows first .. first + count.
struct SampleSet {
    first: u32,
    count: u32,
}

var<workgroup> partial: array<f32, LANES>;
var<workgroup> wg_done: u32;
// mlp_eval_wide's activations: layer l's outputs in act_odd when l is odd (inputs: l = 0).
var<workgroup> act_even: array<f32, WIDE_EVEN * WIDE_SAMPLES>;
var<workgroup> act_odd: array<f32, WIDE_ODD * WIDE_SAMPLES>;
// transpose_positions' tile, one column of padding against bank conflicts.
var<workgroup> tile: array<f32, 1056>;

fn opaque_zero() -> u32 {
    return params.zero;
}

fn layer_size(i: u32) -> u32 {
    return params.layers[i / 4u][i % 4u];
}

// Squared error of the sample in row s of xs and ys, summed over the outputs in order
// (eqs. 3-6), for the particle
// whose parameter k is positions[base + k * stride] (row-major: its row's start and 1;
// particle-interleaved: its index and the particle count).
fn sample_error(base: u32, stride: u32, s: u32) -> f32 {
    let n_in0 = layer_size(0u);
    let n_out_last = layer_size(params.weight_layers);
    var a: array<f32, MAX_WIDTH>;
    var b: array<f32, MAX_WIDTH>;
    for (var i = 0u; i < n_in0; i++) {
        a[i] = xs[s * n_in0 + i];
    }
    var offset = 0u;
    for (var l = 0u; l < params.weight_layers; l++) {
        let n_in = layer_size(l);
        let n_out = layer_size(l + 1u);
        let sigmoid = l + 1u < params.weight_layers || params.out_sigmoid != 0u;
        for (var j = 0u; j < n_out; j++) {
            let row = offset + j * (n_in + 1u);
            var v = opaque(positions[base + row * stride] * a[0]);
            for (var i = 1u; i < n_in; i++) {
                v = madd(positions[base + (row + i) * stride], a[i], v);
            }
            let net = v - positions[base + (row + n_in) * stride];
            // eq. (3) hidden, eq. (4) linear output.
            if sigmoid {
                b[j] = det_sigmoid(params.gain, net);
            } else {
                b[j] = net;
            }
        }
        for (var j = 0u; j < n_out; j++) {
            a[j] = b[j];
        }
        offset += (n_in + 1u) * n_out;
    }
    let e0 = a[0] - ys[s * n_out_last];
    var e2 = opaque(e0 * e0);
    for (var k = 1u; k < n_out_last; k++) {
        let e = a[k] - ys[s * n_out_last + k];
        e2 = madd(e, e, e2);
    }
    return e2;
}

// The segments of `samples` samples.
fn segments(samples: u32) -> u32 {
    return (samples + SEGMENT - 1u) / SEGMENT;
}

// The samples of the chunk's particle `local` (its swarm's set).
fn sample_set(local: u32) -> SampleSet {
    let swarm = swarm_of[params.first_particle + local];
    return sample_sets[min(swarm, arrayLength(&sample_sets) - 1u)];
}

// True when the particle's swarm is done, or the index is past the last particle.
fn skipped(local: u32) -> bool {
    if local >= params.particles {
        return true;
    }
    return control[swarm_of[params.first_particle + local]].done != 0u;
}

// Lane `lane`'s sum over segment `seg` of the set `own`: its samples seg*SEGMENT + lane,
// + LANES, ... in order.
fn lane_sum(base: u32, own: SampleSet, seg: u32, lane: u32) -> f32 {
    let end = min(own.count, (seg + 1u) * SEGMENT);
    var acc = 0.0;
    for (var s = seg * SEGMENT + lane; s < end; s += LANES) {
        acc = acc + sample_error(base, 1u, own.first + s);
    }
    return acc;
}

// The workgroup's tree over `partial`: pairs (t, t + s), s = LANES/2 .. 1; the sum ends in
// partial[0], visible to lane 0.
fn workgroup_tree(lane: u32) {
    workgroupBarrier();
    for (var stride = LANES / 2u; stride > 0u; stride = stride / 2u) {
        if lane < stride {
            partial[lane] = partial[lane] + partial[lane + stride];
        }
        workgroupBarrier();
    }
}

// One segment's lane sums, tree-combined and added to lane 0's running total (the other lanes'
// totals are not used). Lane 0 alone reads the sum: the next segment's writes race no other
// lane's read.
fn add_segment(lane: u32, acc: f32, total: f32) -> f32 {
    partial[lane] = acc;
    workgroup_tree(lane);
    if lane == 0u {
        return total + partial[0];
    }
    return total;
}

// Lane 0 of a workgroup decides for all whether the workgroup's particle is skipped.
fn workgroup_skipped(local: u32, lane: u32) -> bool {
    if lane == 0u {
        wg_done = u32(skipped(local));
    }
    return workgroupUniformLoad(&wg_done) != 0u;
}

// Workgroup per particle: each segment's lanes are summed and tree-combined in shared memory;
// lane 0 adds the segment sums in order.
@compute @workgroup_size(64)
fn mlp_eval(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let local = wid.x + wid.y * nwg.x;
    if workgroup_skipped(local, lane) {
        return;
    }
    let base = local * params.dims;
    let own = sample_set(local);
    var total = 0.0;
    for (var seg = 0u; seg < segments(own.count); seg++) {
        total = add_segment(lane, lane_sum(base, own, seg, lane), total);
    }
    if lane == 0u {
        fitness[params.first_particle + local] = opaque(0.5 * total);
    }
}

// Invocation per particle: the samples in order, each into its lane of a private copy of the
// partials, whose tree is the workgroup's, written out. Binding 1 holds the positions
// particle-interleaved (transpose_positions), so the invocations of a subgroup read one
// parameter of consecutive particles from consecutive addresses.
@compute @workgroup_size(64)
fn mlp_eval_threads(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let local = gid.x + gid.y * nwg.x * 64u;
    if skipped(local) {
        return;
    }
    let own = sample_set(local);
    var total = 0.0;
    var lanes: array<f32, LANES>;
    for (var seg = 0u; seg < segments(own.count); seg++) {
        lanes = array<f32, LANES>();
        let end = min(own.count, (seg + 1u) * SEGMENT);
        for (var s = seg * SEGMENT; s < end; s++) {
            let row = own.first + s;
            lanes[s % LANES] = lanes[s % LANES] + sample_error(local, params.particles, row);
        }
        for (var stride = LANES / 2u; stride > 0u; stride = stride / 2u) {
            for (var t = 0u; t < stride; t++) {
                lanes[t] = lanes[t] + lanes[t + stride];
            }
        }
        total = total + lanes[0];
    }
    fitness[params.first_particle + local] = opaque(0.5 * total);
}

// Workgroup per (particle, segment): one segment's lanes and tree, as mlp_eval does it. Every
// particle has the segments of the largest set; those past its own set's sum nothing and are
// not combined.
@compute @workgroup_size(64)
fn mlp_eval_split(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let index = wid.x + wid.y * nwg.x;
    let local = index / segments(params.samples);
    let seg = index % segments(params.samples);
    if workgroup_skipped(local, lane) {
        return;
    }
    let base = local * params.dims;
    partial[lane] = lane_sum(base, sample_set(local), seg, lane);
    workgroup_tree(lane);
    if lane == 0u {
        segment_sums[index] = partial[0];
    }
}

// Invocation per particle: the segment sums of mlp_eval_split, added in order.
@compute @workgroup_size(64)
fn mlp_eval_combine(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let local = gid.x + gid.y * nwg.x * 64u;
    if skipped(local) {
        return;
    }
    let n = segments(params.samples);
    var total = 0.0;
    for (var seg = 0u; seg < segments(sample_set(local).count); seg++) {
        total = total + segment_sums[local * n + seg];
    }
    fitness[params.first_particle + local] = opaque(0.5 * total);
}

// Activation i of sample q of the group in the even or odd array.
fn wide_load(odd: bool, q: u32, i: u32) -> f32 {
    if odd {
        return act_odd[q * WIDE_ODD + i];
    }
    return act_even[q * WIDE_EVEN + i];
}

fn wide_store(odd: bool, q: u32, i: u32, v: f32) {
    if odd {
        act_odd[q * WIDE_ODD + i] = v;
    } else {
        act_even[q * WIDE_EVEN + i] = v;
    }
}

// Workgroup per particle for wide layers: the samples in groups of up to WIDE_SAMPLES, in order;
// layer by layer, lane t computes neurons t, t + LANES, ... of every sample of the group with
// sample_error's arithmetic (one weight read serves the group), reading the previous layer from
// workgroup memory; the lane that owns a sample's slot (s mod LANES) adds its squared error, so
// each lane still adds its samples in order and the lanes and the tree are the canonical sum's.
@compute @workgroup_size(64)
fn mlp_eval_wide(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let local = wid.x + wid.y * nwg.x;
    if workgroup_skipped(local, lane) {
        return;
    }
    let base = local * params.dims;
    let n_in0 = layer_size(0u);
    let last = params.weight_layers;
    let n_out_last = layer_size(last);
    let own = sample_set(local);
    var total = 0.0;
    for (var seg = 0u; seg < segments(own.count); seg++) {
        var acc = 0.0;
        let end = min(own.count, (seg + 1u) * SEGMENT);
        for (var s0 = seg * SEGMENT; s0 < end; s0 += WIDE_SAMPLES) {
            let count = min(WIDE_SAMPLES, end - s0);
            for (var k = lane; k < count * n_in0; k += LANES) {
                let q = k / n_in0;
                let i = k % n_in0;
                act_even[q * WIDE_EVEN + i] = xs[(own.first + s0 + q) * n_in0 + i];
            }
            workgroupBarrier();
            var offset = base;
            for (var l = 0u; l < last; l++) {
                let n_in = layer_size(l);
                let n_out = layer_size(l + 1u);
                let sigmoid = l + 1u < last || params.out_sigmoid != 0u;
                let odd_in = l % 2u == 1u;
                for (var j = lane; j < n_out; j += LANES) {
                    let row = offset + j * (n_in + 1u);
                    var v: array<f32, WIDE_SAMPLES>;
                    for (var q = 0u; q < count; q++) {
                        v[q] = opaque(positions[row] * wide_load(odd_in, q, 0u));
                    }
                    for (var i = 1u; i < n_in; i++) {
                        let w = positions[row + i];
                        for (var q = 0u; q < count; q++) {
                            v[q] = madd(w, wide_load(odd_in, q, i), v[q]);
                        }
                    }
                    let theta = positions[row + n_in];
                    for (var q = 0u; q < count; q++) {
                        let net = v[q] - theta;
                        // eq. (3) hidden, eq. (4) linear output.
                        if sigmoid {
                            wide_store(!odd_in, q, j, det_sigmoid(params.gain, net));
                        } else {
                            wide_store(!odd_in, q, j, net);
                        }
                    }
                }
                workgroupBarrier();
                offset += (n_in + 1u) * n_out;
            }
            let odd_out = last % 2u == 1u;
            for (var q = 0u; q < count; q++) {
                let s = s0 + q;
                let row = own.first + s;
                if lane == s % LANES {
                    let e0 = wide_load(odd_out, q, 0u) - ys[row * n_out_last];
                    var e2 = opaque(e0 * e0);
                    for (var k = 1u; k < n_out_last; k++) {
                        let e = wide_load(odd_out, q, k) - ys[row * n_out_last + k];
                        e2 = madd(e, e, e2);
                    }
                    acc = acc + e2;
                }
            }
            // The next group's inputs overwrite what this one's errors read.
            workgroupBarrier();
        }
        total = add_segment(lane, acc, total);
    }
    if lane == 0u {
        fitness[params.first_particle + local] = opaque(0.5 * total);
    }
}

// positions (particles x dims) into positions_t (dims x particles), one 32 x 32 tile a workgroup
// through workgroup memory, so both the reads and the writes are of consecutive addresses.
@compute @workgroup_size(32, 8)
fn transpose_positions(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
) {
    let tiles_across = (params.dims + 31u) / 32u;
    let t = wid.x + wid.y * nwg.x;
    let p0 = (t / tiles_across) * 32u;
    let d0 = (t % tiles_across) * 32u;
    for (var r = lid.y; r < 32u; r += 8u) {
        let p = p0 + r;
        let d = d0 + lid.x;
        if p < params.particles && d < params.dims {
            tile[r * 33u + lid.x] = positions[p * params.dims + d];
        }
    }
    workgroupBarrier();
    for (var r = lid.y; r < 32u; r += 8u) {
        let d = d0 + r;
        let p = p0 + lid.x;
        if p < params.particles && d < params.dims {
            positions_t[d * params.particles + p] = tile[lid.x * 33u + r];
        }
    }
}
