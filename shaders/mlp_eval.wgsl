// mlp_eval.wgsl: E_T of every particle's network over the whole dataset (eqs. 3-6).
// CPU twin: fallback/src/mlp_eval.rs (reduction: fallback/src/reduce.rs). Prepended: det_math.wgsl.
//
// Bindings (group 0):
//   0 uniform  EvalParams
//   1 storage  positions: particles x dims, row-major (read)
//   2 storage  xs: samples x inputs, normalised (read)
//   3 storage  ys: samples x outputs, normalised (read)
//   4 storage  fitness: one per particle (read_write)
//   5 storage  control: one Control per swarm of the batch; a done swarm is skipped (read)
//   6 storage  swarm_of: the swarm of each particle (read)
// Shape: one workgroup of LANES invocations per particle, 2-D grid (x + y * num_workgroups.x).
// Invariants: lane t sums samples t, t + LANES, ... in order; lanes are tree-summed (t, t + s),
// s = LANES/2 .. 1; no float atomics. Layers at most MAX_WIDTH wide (checked by the host).

const LANES: u32 = 64u;
const MAX_WIDTH: u32 = 64u;

struct EvalParams {
    particles: u32,
    first_particle: u32,
    dims: u32,
    samples: u32,
    weight_layers: u32,
    out_sigmoid: u32,
    gain: f32,
    zero: u32,
    layers: array<vec4<u32>, 4>,
}

struct Control {
    iteration: u32,
    done: u32,
    gbest_index: u32,
    gbest_fitness: f32,
}

@group(0) @binding(0) var<uniform> params: EvalParams;
@group(0) @binding(1) var<storage, read> positions: array<f32>;
@group(0) @binding(2) var<storage, read> xs: array<f32>;
@group(0) @binding(3) var<storage, read> ys: array<f32>;
@group(0) @binding(4) var<storage, read_write> fitness: array<f32>;
@group(0) @binding(5) var<storage, read> control: array<Control>;
@group(0) @binding(6) var<storage, read> swarm_of: array<u32>;

var<workgroup> partial: array<f32, LANES>;
var<workgroup> wg_done: u32;

fn opaque_zero() -> u32 {
    return params.zero;
}

fn layer_size(i: u32) -> u32 {
    return params.layers[i / 4u][i % 4u];
}

// Squared error of sample s, summed over the outputs in order (eqs. 3-6), for the particle
// whose parameters start at `base`.
fn sample_error(base: u32, s: u32) -> f32 {
    let n_in0 = layer_size(0u);
    let n_out_last = layer_size(params.weight_layers);
    var a: array<f32, MAX_WIDTH>;
    var b: array<f32, MAX_WIDTH>;
    for (var i = 0u; i < n_in0; i++) {
        a[i] = xs[s * n_in0 + i];
    }
    var offset = base;
    for (var l = 0u; l < params.weight_layers; l++) {
        let n_in = layer_size(l);
        let n_out = layer_size(l + 1u);
        let sigmoid = l + 1u < params.weight_layers || params.out_sigmoid != 0u;
        for (var j = 0u; j < n_out; j++) {
            let row = offset + j * (n_in + 1u);
            var v = opaque(positions[row] * a[0]);
            for (var i = 1u; i < n_in; i++) {
                v = madd(positions[row + i], a[i], v);
            }
            let net = v - positions[row + n_in];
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

// Workgroup per particle: lane t sums samples t, t + LANES, ...; a shared-memory tree of pairs
// (t, t + s), s = LANES/2 .. 1, combines the lanes.
@compute @workgroup_size(64)
fn mlp_eval(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let local = wid.x + wid.y * nwg.x;
    if lane == 0u {
        var done = 1u;
        if local < params.particles {
            done = control[swarm_of[params.first_particle + local]].done;
        }
        wg_done = done;
    }
    if workgroupUniformLoad(&wg_done) != 0u {
        return;
    }
    let particle = params.first_particle + local;
    let base = particle * params.dims;
    var acc = 0.0;
    for (var s = lane; s < params.samples; s += LANES) {
        acc = acc + sample_error(base, s);
    }
    partial[lane] = acc;
    workgroupBarrier();
    for (var stride = LANES / 2u; stride > 0u; stride = stride / 2u) {
        if lane < stride {
            partial[lane] = partial[lane] + partial[lane + stride];
        }
        workgroupBarrier();
    }
    if lane == 0u {
        fitness[particle] = opaque(0.5 * partial[0]);
    }
}
