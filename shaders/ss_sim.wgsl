// ss_sim.wgsl: the simulation (free-run) error of a neural state-space model over windows of a
// record, for every particle. CPU twin: fallback/src/ss_sim.rs (run_lanes; each of its lanes is
// one invocation here). Prepended: det_math.wgsl, series.wgsl (bindings 1-6, 8-9).
//
// The model: x(t0) = E [z; 1] from the window's past inputs and measured outputs, then per step
// y(t) = C x + g(x) and x(t+1) = A x + B u(t) + f(x, u(t)), f and g one sigmoid layer each with
// a linear output neuron (the parameter order: A, B, C, E, f, g).
//
// Bindings (group 0):
//   0 uniform  SsParams
//   1 storage  positions: this chunk's particles x dims, offsets from origin (read)
//   2 storage  u: the normalised input series, problem after problem, each problem's series
//              after series, len steps each (read)
//   3 storage  y: the normalised measured output series, likewise (read)
//   4 storage  windows: (first simulated step, steps), problem after problem (read)
//   5 storage  origin: the parameters a position is an offset from, problem after problem (read)
//   6 storage  fitness: per particle of the batch, this chunk's from first_particle (read_write)
//   7 storage  resume: per particle of the chunk, the running sum and the state where a segment
//              ended (read_write)
//   8 storage  problems: each swarm's problem (read)
//   9 storage  swarm_of: the swarm of each particle of the batch (read)
// Shape: one invocation per particle, 64 per workgroup, 2-D grid; one dispatch per segment.
// Segments: the windows' steps, counted across windows in order, in the host's ranges
// [step_from, step_to) (one range, all steps, but on a CPU driver whose loop cap a whole run
// would pass). A segment starting inside a window takes the state and the running sum from
// resume; one ending before the problem's last step leaves them there; the one holding its last
// step writes the fitness, and later ones (a longer problem's) leave the particle alone. Every
// step's arithmetic is the same wherever the cuts fall, so the bits are a whole run's.
// Invariants: the twin's operations in the twin's order: every product through opaque() added
// to a sum from 0; a layer's threshold subtracted after its products; C x's sum, then g's
// output neuron added; A x's sum plus f's output neuron, then B u's products; a state held in
// +-STATE_BOUND (NaN at the top), an output in [BAND_LO, BAND_HI]; one f32 running sum of
// squared errors. States + inputs, hidden and outputs up to MAX_WIDTH (checked by the host).

const MAX_WIDTH: u32 = 64u;
const STATE_BOUND: f32 = 100.0;

struct SsParams {
    particles: u32,
    first_particle: u32,
    dims: u32,
    states: u32,
    inputs: u32,
    outputs: u32,
    hidden: u32,
    lags: u32,
    gain: f32,
    zero: u32,
    step_from: u32,
    step_to: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
    pad3: u32,
}

@group(0) @binding(0) var<uniform> params: SsParams;
@group(0) @binding(7) var<storage, read_write> resume: array<f32>;

var<private> x: array<f32, MAX_WIDTH>;
var<private> next: array<f32, MAX_WIDTH>;
// f's inputs: the states, then the inputs u(t).
var<private> v: array<f32, MAX_WIDTH>;
var<private> h: array<f32, MAX_WIDTH>;

fn opaque_zero() -> u32 {
    return params.zero;
}

fn hold_state(s: f32) -> f32 {
    return select(clamp(s, -STATE_BOUND, STATE_BOUND), STATE_BOUND, s != s);
}

// g's hidden layer over the states (from_states) or f's over v, at parameter offset off.
fn hidden_layer(base: u32, off: u32, n_in: u32, from_states: bool) {
    for (var j = 0u; j < params.hidden; j++) {
        let row = off + j * (n_in + 1u);
        var net = 0.0;
        for (var i = 0u; i < n_in; i++) {
            var a: f32;
            if from_states {
                a = x[i];
            } else {
                a = v[i];
            }
            net = net + opaque(weight(base, row + i) * a);
        }
        net = net - weight(base, row + n_in);
        h[j] = det_sigmoid(params.gain, net);
    }
}

// Σ m[i] x[i] over the row of a linear part at m_row, plus the output neuron at w_row.
fn linear_plus_net(base: u32, m_row: u32, w_row: u32) -> f32 {
    var acc = 0.0;
    for (var i = 0u; i < params.states; i++) {
        acc = acc + opaque(weight(base, m_row + i) * x[i]);
    }
    var net = 0.0;
    for (var j = 0u; j < params.hidden; j++) {
        net = net + opaque(weight(base, w_row + j) * h[j]);
    }
    net = net - weight(base, w_row + params.hidden);
    return acc + net;
}

// Where each part of a particle's parameters starts (A at 0, then B, C, E, f's hidden layer and
// output neurons, g's), and the encoder's inputs per state.
struct Offsets {
    nz: u32,
    b: u32,
    c: u32,
    e: u32,
    f: u32,
    f_out: u32,
    g: u32,
    g_out: u32,
}

fn offsets() -> Offsets {
    let nx = params.states;
    let nu = params.inputs;
    let ny = params.outputs;
    let nh = params.hidden;
    let nz = params.lags * (nu + ny);
    let b = nx * nx;
    let c = b + nx * nu;
    let e = c + ny * nx;
    let f = e + nx * (nz + 1u);
    let f_out = f + nh * (nx + nu + 1u);
    let g = f_out + nx * (nh + 1u);
    return Offsets(nz, b, c, e, f, f_out, g, g + nh * (nx + 1u));
}

// One step at record index t: y(t)'s squared errors added to total, then x(t+1).
fn ss_step(base: u32, t: u32, total: ptr<function, f32>) {
    let nx = params.states;
    let nu = params.inputs;
    let ny = params.outputs;
    let nh = params.hidden;
    let o = offsets();
    // y(t) = C x + g(x).
    hidden_layer(base, o.g, nx, true);
    for (var k = 0u; k < ny; k++) {
        let d = linear_plus_net(base, o.c + k * nx, o.g_out + k * (nh + 1u));
        let held = select(clamp(d, BAND_LO, BAND_HI), BAND_HI, d != d);
        let e = held - y[problem.y_at + k * problem.len + t];
        *total = *total + opaque(e * e);
    }
    // x(t+1) = A x + B u(t) + f(x, u(t)).
    for (var i = 0u; i < nx; i++) {
        v[i] = x[i];
    }
    for (var m = 0u; m < nu; m++) {
        v[nx + m] = u[problem.u_at + m * problem.len + t];
    }
    hidden_layer(base, o.f, nx + nu, false);
    for (var i = 0u; i < nx; i++) {
        var acc = linear_plus_net(base, i * nx, o.f_out + i * (nh + 1u));
        for (var m = 0u; m < nu; m++) {
            acc = acc + opaque(weight(base, o.b + i * nu + m) * v[nx + m]);
        }
        next[i] = hold_state(acc);
    }
    for (var i = 0u; i < nx; i++) {
        x[i] = next[i];
    }
}

// The encoder of the window starting at start: x(t0) = E [z; 1], z the past inputs, then the
// past measured outputs.
fn encode(base: u32, start: u32) {
    let nx = params.states;
    let nu = params.inputs;
    let ny = params.outputs;
    let o = offsets();
    for (var i = 0u; i < nx; i++) {
        let row = o.e + i * (o.nz + 1u);
        var acc = 0.0;
        var r = 0u;
        for (var m = 0u; m < nu; m++) {
            for (var j = 0u; j < params.lags; j++) {
                acc = acc + opaque(weight(base, row + r) * u[problem.u_at + m * problem.len + start - 1u - j]);
                r++;
            }
        }
        for (var k = 0u; k < ny; k++) {
            for (var lag = 1u; lag <= params.lags; lag++) {
                acc = acc + opaque(weight(base, row + r) * y[problem.y_at + k * problem.len + start - lag]);
                r++;
            }
        }
        acc = acc + weight(base, row + o.nz);
        x[i] = hold_state(acc);
    }
}

@compute @workgroup_size(64)
fn ss_sim(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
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
    let nx = params.states;
    let kept = local * (nx + 1u);
    var total = 0.0;
    if params.step_from > 0u {
        total = resume[kept];
        for (var i = 0u; i < nx; i++) {
            x[i] = resume[kept + 1u + i];
        }
    }
    // The segment's steps of the problem in one loop (see series.wgsl), each window's first
    // step encoded first; a window begun in an earlier segment goes on from the state that
    // segment left.
    var w = problem.window;
    var before = 0u;
    for (var s = params.step_from; s < min(params.step_to, problem.steps); s++) {
        let k = window_step(&w, &before, s);
        if k == 0u {
            encode(base, windows[w].x);
        }
        ss_step(base, windows[w].x + k, &total);
    }
    if params.step_to < problem.steps {
        resume[kept] = total;
        for (var i = 0u; i < nx; i++) {
            resume[kept + 1u + i] = x[i];
        }
        return;
    }
    fitness[params.first_particle + local] = opaque(0.5 * total);
}
