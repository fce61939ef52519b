// narx_sim.wgsl: the simulation (free-run) error of a NARX network over windows of a record, for
// every particle. CPU twin: fallback/src/narx_sim.rs (NarxSimulation::error_lanes; each of its
// lanes is one invocation here). Prepended: det_math.wgsl, series.wgsl (bindings 1-6, 8-9).
//
// Bindings (group 0):
//   0 uniform  SimParams
//   1 storage  positions: this chunk's particles x dims, offsets from origin (read)
//   2 storage  u: the normalised input series, problem after problem, each problem's series
//              after series, len steps each (read)
//   3 storage  y: the normalised measured output series, likewise (read)
//   4 storage  windows: (first simulated step, steps), problem after problem (read)
//   5 storage  origin: the weights a position is an offset from, problem after problem (read)
//   6 storage  fitness: per particle of the batch, this chunk's from first_particle (read_write)
//   7 storage  resume: per particle of the chunk, the running sum and the fed-back outputs where
//              a segment ended (read_write)
//   8 storage  problems: each swarm's problem (read)
//   9 storage  swarm_of: the swarm of each particle of the batch (read)
// Shape: one invocation per particle, 64 per workgroup, 2-D grid; one dispatch per segment.
// Segments: the windows' steps, counted across windows in order, in the host's ranges
// [step_from, step_to) (one range, all steps, but on a CPU driver whose loop cap a whole run
// would pass); a segment starting inside a window takes the running sum and the history from
// resume, one ending before the problem's last step leaves them there, the one holding its last
// step writes the fitness (later ones, a longer problem's, leave the particle alone): a whole
// run's bits wherever the cuts fall.
// Invariants: the twin's operations in the twin's order: regressors (inputs, then outputs: the
// window's own simulated ones, the measured ones before its start), each layer's products
// through opaque() from 0 then minus the threshold, the output held in [-1, 2] (NaN at the top)
// and fed back, one f32 running sum of squared errors; with `linear`, per output Σ s·φ over the
// regressors (kept in `regressors`) added to the network's output before the hold. Widths up to
// MAX_WIDTH, n_y x outputs up
// to MAX_HISTORY (checked by the host).

const MAX_WIDTH: u32 = 64u;
const MAX_HISTORY: u32 = 64u;

struct SimParams {
    particles: u32,
    first_particle: u32,
    dims: u32,
    weight_layers: u32,
    out_sigmoid: u32,
    gain: f32,
    zero: u32,
    nu: u32,
    ny: u32,
    delay: u32,
    inputs: u32,
    outputs: u32,
    linear: u32,
    step_from: u32,
    step_to: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
    pad3: u32,
    pad4: u32,
    layers: array<vec4<u32>, 4>,
}

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(7) var<storage, read_write> resume: array<f32>;

var<private> act_a: array<f32, MAX_WIDTH>;
var<private> act_b: array<f32, MAX_WIDTH>;
// The window's simulated outputs of the last n_y steps: output k's step s at k * n_y + s % n_y.
var<private> history: array<f32, MAX_HISTORY>;
// The step's regressors, kept for the linear path (the layers overwrite act_a).
var<private> regressors: array<f32, MAX_WIDTH>;

fn opaque_zero() -> u32 {
    return params.zero;
}

fn layer_size(i: u32) -> u32 {
    return params.layers[i / 4u][i % 4u];
}

// Step s of the window starting at start: the regressors, the layers, the outputs held, their
// squared errors added to total and fed back.
fn narx_step(base: u32, start: u32, s: u32, total: ptr<function, f32>) {
    let last = params.weight_layers;
    let t = start + s;
    var r = 0u;
    for (var i = 0u; i < params.inputs; i++) {
        for (var j = 0u; j < params.nu; j++) {
            act_a[r] = u[problem.u_at + i * problem.len + t - params.delay - j];
            r++;
        }
    }
    for (var k = 0u; k < params.outputs; k++) {
        for (var lag = 1u; lag <= params.ny; lag++) {
            let back = t - lag;
            if back >= start {
                act_a[r] = history[k * params.ny + (back - start) % params.ny];
            } else {
                act_a[r] = y[problem.y_at + k * problem.len + back];
            }
            r++;
        }
    }
    if params.linear != 0u {
        for (var i = 0u; i < r; i++) {
            regressors[i] = act_a[i];
        }
    }
    // Layer l reads act_a when l is even and writes act_b, and the other way round.
    var off = 0u;
    for (var l = 0u; l < last; l++) {
        let n_in = layer_size(l);
        let n_next = layer_size(l + 1u);
        let sigmoid_layer = l + 1u < last || params.out_sigmoid != 0u;
        for (var j = 0u; j < n_next; j++) {
            let row = off + j * (n_in + 1u);
            var net = 0.0;
            for (var i = 0u; i < n_in; i++) {
                var a: f32;
                if l % 2u == 0u {
                    a = act_a[i];
                } else {
                    a = act_b[i];
                }
                net = net + opaque(weight(base, row + i) * a);
            }
            net = net - weight(base, row + n_in);
            var o = net;
            if sigmoid_layer {
                o = det_sigmoid(params.gain, net);
            }
            if l % 2u == 0u {
                act_b[j] = o;
            } else {
                act_a[j] = o;
            }
        }
        off += n_next * (n_in + 1u);
    }
    let n_reg = layer_size(0u);
    for (var k = 0u; k < params.outputs; k++) {
        var d: f32;
        if last % 2u == 0u {
            d = act_a[k];
        } else {
            d = act_b[k];
        }
        if params.linear != 0u {
            // The linear path after the network's weights (off = their count here):
            // Σ s_ki φ_i from 0, then added to the network's output.
            var lin = 0.0;
            for (var i = 0u; i < n_reg; i++) {
                lin = lin + opaque(weight(base, off + k * n_reg + i) * regressors[i]);
            }
            d = d + lin;
        }
        let held = select(clamp(d, BAND_LO, BAND_HI), BAND_HI, d != d);
        let e = held - y[problem.y_at + k * problem.len + t];
        *total = *total + opaque(e * e);
        if params.ny > 0u {
            history[k * params.ny + s % params.ny] = held;
        }
    }
}

@compute @workgroup_size(64)
fn narx_sim(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let local = gid.x + gid.y * nwg.x * 64u;
    if local >= params.particles {
        return;
    }
    problem = problem_of(params.first_particle + local);
    // A problem shorter than the batch's longest ended in an earlier segment.
    if params.step_from > 0u && params.step_from >= problem.steps {
        return;
    }
    let base = local * params.dims;
    let fed = params.ny * params.outputs;
    let kept = local * (fed + 1u);
    var total = 0.0;
    if params.step_from > 0u {
        total = resume[kept];
        for (var i = 0u; i < fed; i++) {
            history[i] = resume[kept + 1u + i];
        }
    }
    // The segment's steps of the problem in one loop (see series.wgsl); a window begun in an
    // earlier segment goes on with the history that segment left.
    var w = problem.window;
    var before = 0u;
    for (var s = params.step_from; s < min(params.step_to, problem.steps); s++) {
        let k = window_step(&w, &before, s);
        narx_step(base, windows[w].x, k, &total);
    }
    if params.step_to < problem.steps {
        resume[kept] = total;
        for (var i = 0u; i < fed; i++) {
            resume[kept + 1u + i] = history[i];
        }
        return;
    }
    fitness[params.first_particle + local] = opaque(0.5 * total);
}
