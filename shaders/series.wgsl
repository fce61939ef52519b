// series.wgsl: what both simulation kernels read besides their uniform: the positions (offsets
// from an origin), the normalised input and output series, the windows simulated, the origins,
// where the fitness goes (bindings 1-6), and each swarm's problem (bindings 8-9), with the
// output band and a particle's parameter. Host side: src/backend/objective/series.rs (the
// problems' series, windows and origins on the device) and the objectives that bind them.
// Prepended to narx_sim.wgsl and ss_sim.wgsl.
//
// A batch's swarms may each fit their own problem (a record's folds, seeds with their own warm
// starts): problems[swarm] says where that problem's series, windows and origin sit in
// bindings 2-5, all problems of one model shape. A table of one problem serves every swarm.

const BAND_LO: f32 = -1.0;
const BAND_HI: f32 = 2.0;

@group(0) @binding(1) var<storage, read> positions: array<f32>;
@group(0) @binding(2) var<storage, read> u: array<f32>;
@group(0) @binding(3) var<storage, read> y: array<f32>;
@group(0) @binding(4) var<storage, read> windows: array<vec2<u32>>;
@group(0) @binding(5) var<storage, read> origin: array<f32>;
@group(0) @binding(6) var<storage, read_write> fitness: array<f32>;

// One problem: its first input's step 0 in u and first output's in y, each of its series'
// steps, its first window and window count in windows, its origin in origin, and every one of
// its windows' steps.
struct Problem {
    u_at: u32,
    y_at: u32,
    len: u32,
    window: u32,
    windows: u32,
    origin: u32,
    steps: u32,
    pad0: u32,
}

@group(0) @binding(8) var<storage, read> problems: array<Problem>;
// The swarm of each particle of the batch.
@group(0) @binding(9) var<storage, read> swarm_of: array<u32>;

// The problem of this invocation's particle, set first by the entry point.
var<private> problem: Problem;

// The problem of the particle at batch index i: its swarm's, or the only one.
fn problem_of(i: u32) -> Problem {
    return problems[min(swarm_of[i], arrayLength(&problems) - 1u)];
}

// Step s of a problem's run (its windows' steps counted in order) as a step of its window:
// moves w (from the problem's first window) and before (the steps of the windows ahead of w)
// on to the window holding s, and returns s's step in it. A kernel runs its segment's steps in
// one loop over s, so the particles of a batch's problems, run side by side in one SIMD group
// by a CPU driver, loop as many times as the segment's steps (a loop over windows, with one
// over each window's steps, would loop the sum of every lane's window lengths).
fn window_step(w: ptr<function, u32>, before: ptr<function, u32>, s: u32) -> u32 {
    for (; *before + windows[*w].y <= s; *w += 1u) {
        *before += windows[*w].y;
    }
    return s - *before;
}

// One parameter of the particle at base (its row in positions): its problem's origin + offset,
// as the twin.
fn weight(base: u32, p: u32) -> f32 {
    return origin[problem.origin + p] + positions[base + p];
}
