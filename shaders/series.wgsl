// series.wgsl: what both simulation kernels read besides their uniform: the positions (offsets
// from an origin), a record's normalised input and output series, the windows simulated, the
// origin, and where the fitness goes (bindings 1-6), with the output band and a particle's
// parameter. Host side: src/backend/objective/series.rs (the series, windows and origin on the
// device) and the objectives that bind them. Prepended to narx_sim.wgsl and ss_sim.wgsl.

const BAND_LO: f32 = -1.0;
const BAND_HI: f32 = 2.0;

@group(0) @binding(1) var<storage, read> positions: array<f32>;
@group(0) @binding(2) var<storage, read> u: array<f32>;
@group(0) @binding(3) var<storage, read> y: array<f32>;
@group(0) @binding(4) var<storage, read> windows: array<vec2<u32>>;
@group(0) @binding(5) var<storage, read> origin: array<f32>;
@group(0) @binding(6) var<storage, read_write> fitness: array<f32>;

// The steps [x, y) of a window of `steps` steps, with `before` steps of earlier windows ahead of
// it, that the segment [first, end) of a run cut into segments simulates (x >= y: none of them).
fn segment_steps(before: u32, steps: u32, first: u32, end: u32) -> vec2<u32> {
    return vec2<u32>(max(first, before) - before, min(max(end, before) - before, steps));
}

// One parameter of the particle at base (its row in positions): origin + offset, as the twin.
fn weight(base: u32, p: u32) -> f32 {
    return origin[p] + positions[base + p];
}
