//! Network fitness of a swarm over a dataset: the CPU twin of `shaders/mlp_eval.wgsl`.
//!
//! The shader runs one workgroup of [`LANES`] invocations per particle; invocation t evaluates
//! samples t, t + LANES, … and the lanes are tree-summed. Here one call handles a block of LANES
//! consecutive samples at once (`[f32; LANES]` rows that LLVM vectorises), so sample `b·LANES + t`
//! lands in lane t exactly as on the GPU, and every arithmetic step below has its line in the
//! shader in the same order.
//!
//! Every function is generic over `FUSED` ([`Numerics`]): each a·b + c is a [`madd`], rounded
//! twice for the exact numerics, once (FMA) for the fast ones; the text is the same.

use crate::det_math::{madd, opaque, sigmoid, sigmoid_lanes};
use crate::layout::{MlpLayout, Numerics, OutputActivation};
use crate::reduce::{Row, SegmentedSum, LANES};
use crate::vector_unit::{self, Spelling, Unit};

/// A dataset laid out for block evaluation: blocks of LANES samples, each block holding one row
/// per input and one per target. Samples past the end are zero and masked out of every sum.
#[derive(Clone, Debug)]
pub struct SampleBlocks {
    samples: usize,
    inputs: usize,
    outputs: usize,
    /// blocks × inputs rows.
    x: Vec<Row>,
    /// blocks × outputs rows.
    y: Vec<Row>,
}

impl SampleBlocks {
    /// From sample-major rows: `x` is samples × inputs, `y` samples × outputs (row-major).
    pub fn new(inputs: usize, outputs: usize, x: &[f32], y: &[f32]) -> Self {
        let samples = x.len().checked_div(inputs).unwrap_or(0);
        assert_eq!(x.len(), samples * inputs, "x is not samples × inputs");
        assert_eq!(y.len(), samples * outputs, "y is not samples × outputs");
        let blocks = samples.div_ceil(LANES);
        let mut bx = vec![[0.0; LANES]; blocks * inputs];
        let mut by = vec![[0.0; LANES]; blocks * outputs];
        for s in 0..samples {
            let (b, t) = (s / LANES, s % LANES);
            for i in 0..inputs {
                bx[b * inputs + i][t] = x[s * inputs + i];
            }
            for k in 0..outputs {
                by[b * outputs + k][t] = y[s * outputs + k];
            }
        }
        Self {
            samples,
            inputs,
            outputs,
            x: bx,
            y: by,
        }
    }

    /// Number of real samples.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Number of blocks of LANES samples.
    pub fn blocks(&self) -> usize {
        self.samples.div_ceil(LANES)
    }

    /// Number of inputs per sample.
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// Number of targets per sample.
    pub fn outputs(&self) -> usize {
        self.outputs
    }

    fn block_inputs(&self, b: usize) -> &[Row] {
        &self.x[b * self.inputs..(b + 1) * self.inputs]
    }

    fn block_targets(&self, b: usize) -> &[Row] {
        &self.y[b * self.outputs..(b + 1) * self.outputs]
    }

    fn valid_lanes(&self, b: usize) -> usize {
        (self.samples - b * LANES).min(LANES)
    }
}

/// Per-thread scratch: two rows per neuron of the widest layer.
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    a: Vec<Row>,
    b: Vec<Row>,
}

impl Scratch {
    /// Scratch for `layout`.
    pub fn new(layout: &MlpLayout) -> Self {
        let mut s = Self::default();
        s.fit(layout);
        s
    }

    /// Grows the rows to `layout`'s widest layer (never shrinks them).
    fn fit(&mut self, layout: &MlpLayout) {
        let w = layout.max_width();
        if self.a.len() < w {
            self.a.resize(w, [0.0; LANES]);
            self.b.resize(w, [0.0; LANES]);
        }
    }
}

/// One layer for a block: `out[j] = act(Σ_i w[j,i]·inp[i] − θ_j)`, eqs. (3)–(4).
#[inline(always)]
fn layer_block<const FUSED: bool>(w: &[f32], inp: &[Row], out: &mut [Row], gain: Option<f32>) {
    let n_in = inp.len();
    for j in 0..out.len() {
        let row = &w[j * (n_in + 1)..(j + 1) * (n_in + 1)];
        let mut v = [0.0f32; LANES];
        for t in 0..LANES {
            v[t] = opaque(row[0] * inp[0][t]);
        }
        for i in 1..n_in {
            for t in 0..LANES {
                v[t] = madd::<FUSED>(row[i], inp[i][t], v[t]);
            }
        }
        let theta = row[n_in];
        let o = &mut out[j];
        match gain {
            Some(g) => {
                for t in 0..LANES {
                    o[t] = v[t] - theta;
                }
                sigmoid_lanes::<FUSED, LANES>(g, o);
            }
            None => {
                for t in 0..LANES {
                    o[t] = v[t] - theta;
                }
            }
        }
    }
}

/// Forward pass of one block; returns the output rows (inside `scratch`).
#[inline(always)]
fn forward_block<'s, const FUSED: bool>(
    layout: &MlpLayout,
    params: &[f32],
    inputs: &[Row],
    scratch: &'s mut Scratch,
) -> &'s [Row] {
    let n_layers = layout.layers.len() - 1;
    let mut offset = 0;
    let (mut cur, mut next) = (&mut scratch.a, &mut scratch.b);
    for l in 0..n_layers {
        let (n_in, n_out) = (layout.layers[l], layout.layers[l + 1]);
        let w = &params[offset..offset + (n_in + 1) * n_out];
        offset += (n_in + 1) * n_out;
        let gain = if l + 1 == n_layers && layout.output == OutputActivation::Linear {
            None
        } else {
            Some(layout.gain)
        };
        if l == 0 {
            layer_block::<FUSED>(w, inputs, &mut next[..n_out], gain);
        } else {
            layer_block::<FUSED>(w, &cur[..n_in], &mut next[..n_out], gain);
        }
        std::mem::swap(&mut cur, &mut next);
    }
    &cur[..layout.outputs()]
}

/// E_T = ½ ΣΣ (d_actual − d_desired)² over all samples and outputs, eqs. (5)–(6), in the
/// canonical order of [`crate::reduce`] (lanes, segment trees, segments in order).
#[inline(always)]
fn particle_fitness<const FUSED: bool>(
    layout: &MlpLayout,
    params: &[f32],
    data: &SampleBlocks,
    scratch: &mut Scratch,
) -> f32 {
    let mut sum = SegmentedSum::new();
    for b in 0..data.blocks() {
        let out = forward_block::<FUSED>(layout, params, data.block_inputs(b), scratch);
        accumulate_errors::<FUSED>(out, data.block_targets(b), data.valid_lanes(b), sum.lanes());
        sum.end_block();
    }
    opaque(0.5 * sum.finish())
}

/// Adds each lane's squared errors, summed over the outputs in order, to its partial
/// (eqs. 5–6).
#[inline(always)]
fn accumulate_errors<const FUSED: bool>(
    out: &[Row],
    target: &[Row],
    valid: usize,
    partial: &mut Row,
) {
    for t in 0..LANES {
        let e = out[0][t] - target[0][t];
        let mut e2 = opaque(e * e);
        for k in 1..out.len() {
            let e = out[k][t] - target[k][t];
            e2 = madd::<FUSED>(e, e, e2);
        }
        // A lane past the end adds +0.0, which leaves a non-negative partial unchanged, as
        // the shader's idle invocation adds nothing.
        partial[t] += if t < valid { e2 } else { 0.0 };
    }
}

/// Most outputs the one-hidden-layer path keeps in registers.
const FUSED_MAX_OUTPUTS: usize = 4;

/// `out[k] = Σ_j w_kj·f_j` of one block (eq. 4 before its threshold), f_j = σ(λ(Σ_i w_ji·x_i −
/// θ_j)) (eq. 3): each hidden activation goes straight into the output sums, in the order
/// `layer_block` adds them (w₀·f₀ first, then + w_j·f_j for j = 1, 2, …), so the hidden layer is
/// never stored and reloaded.
#[inline(always)]
fn output_sums<const OUTPUTS: usize, const FUSED: bool>(
    (hidden, output): (&[f32], &[f32]),
    gain: f32,
    inputs: &[Row],
    out: &mut [Row; OUTPUTS],
) {
    let n_in = inputs.len();
    let n_hidden = hidden.len() / (n_in + 1);
    for (j, row) in hidden.chunks_exact(n_in + 1).enumerate() {
        // eq. (3): f_j = σ(λ(Σ_i w_ji·x_i − θ_j))
        let mut v = [0.0f32; LANES];
        for t in 0..LANES {
            v[t] = opaque(row[0] * inputs[0][t]);
        }
        for i in 1..n_in {
            for t in 0..LANES {
                v[t] = madd::<FUSED>(row[i], inputs[i][t], v[t]);
            }
        }
        let theta = row[n_in];
        let mut f = [0.0f32; LANES];
        for t in 0..LANES {
            f[t] = v[t] - theta;
        }
        sigmoid_lanes::<FUSED, LANES>(gain, &mut f);
        // eq. (4)'s sum, one term more.
        for (k, o) in out.iter_mut().enumerate() {
            let w = output[k * (n_hidden + 1) + j];
            if j == 0 {
                for t in 0..LANES {
                    o[t] = opaque(w * f[t]);
                }
            } else {
                for t in 0..LANES {
                    o[t] = madd::<FUSED>(w, f[t], o[t]);
                }
            }
        }
    }
}

/// E_T of a net with one hidden layer (the paper's 2-20-2) and at most [`FUSED_MAX_OUTPUTS`]
/// outputs, block by block through [`output_sums`] or, under an AVX-512 or AVX2 spelling, its
/// intrinsics ([`crate::one_hidden_avx512`], [`crate::one_hidden_avx2`]). Same operations in the
/// same order as the layer-by-layer path and the shader, hence the same bits; only the loop nest
/// differs. The portable text measured 1.4× the layer-by-layer path on 2-20-2 (one thread,
/// AVX-512); the intrinsics, which keep a block's steps in registers, are faster again
/// (docs/performance.md).
#[inline(always)]
fn particle_fitness_one_hidden<const OUTPUTS: usize, const FUSED: bool, S: Spelling>(
    spelling: S,
    layout: &MlpLayout,
    params: &[f32],
    data: &SampleBlocks,
) -> f32 {
    let (n_in, n_hidden) = (layout.layers[0], layout.layers[1]);
    let weights = params.split_at((n_in + 1) * n_hidden);
    let mut sum = SegmentedSum::new();
    for b in 0..data.blocks() {
        let inputs = data.block_inputs(b);
        let mut out = [[0.0f32; LANES]; OUTPUTS];
        match (spelling.avx512(), spelling.avx2()) {
            #[cfg(target_arch = "x86_64")]
            (Some(proof), _) => crate::one_hidden_avx512::output_sums::<OUTPUTS, FUSED>(
                proof,
                weights,
                layout.gain,
                inputs,
                &mut out,
            ),
            #[cfg(target_arch = "x86_64")]
            (None, Some(proof)) => crate::one_hidden_avx2::output_sums::<OUTPUTS, FUSED>(
                proof,
                weights,
                layout.gain,
                inputs,
                &mut out,
            ),
            _ => output_sums::<OUTPUTS, FUSED>(weights, layout.gain, inputs, &mut out),
        }
        let output = weights.1;
        for (k, o) in out.iter_mut().enumerate() {
            let theta = output[k * (n_hidden + 1) + n_hidden];
            match layout.output {
                OutputActivation::Sigmoid => {
                    for d in o.iter_mut() {
                        *d = sigmoid::<FUSED>(layout.gain, *d - theta);
                    }
                }
                OutputActivation::Linear => {
                    for d in o.iter_mut() {
                        *d -= theta;
                    }
                }
            }
        }
        accumulate_errors::<FUSED>(
            &out,
            data.block_targets(b),
            data.valid_lanes(b),
            sum.lanes(),
        );
        sum.end_block();
    }
    opaque(0.5 * sum.finish())
}

/// The fitness of one particle by the fastest path that gives the same bits.
#[inline(always)]
fn fitness_of<const FUSED: bool, S: Spelling>(
    spelling: S,
    layout: &MlpLayout,
    params: &[f32],
    data: &SampleBlocks,
    scratch: &mut Scratch,
) -> f32 {
    if layout.layers.len() == 3 {
        match layout.outputs() {
            1 => return particle_fitness_one_hidden::<1, FUSED, S>(spelling, layout, params, data),
            2 => return particle_fitness_one_hidden::<2, FUSED, S>(spelling, layout, params, data),
            3 => return particle_fitness_one_hidden::<3, FUSED, S>(spelling, layout, params, data),
            FUSED_MAX_OUTPUTS => {
                return particle_fitness_one_hidden::<FUSED_MAX_OUTPUTS, FUSED, S>(
                    spelling, layout, params, data,
                )
            }
            _ => {}
        }
    }
    particle_fitness::<FUSED>(layout, params, data, scratch)
}

#[inline(always)]
fn fitness_chunk_impl<S: Spelling>(
    spelling: S,
    layout: &MlpLayout,
    positions: &[f32],
    data: &SampleBlocks,
    fitness: &mut [f32],
) {
    let dims = layout.params();
    // The swarm calls this for single particles: the scratch rows are the thread's, grown once.
    // Taken and put back: borrowing it in a `with_borrow_mut` closure measured 4× slower on a
    // 2-10-10-2 net (`psonn bench --layers 2,10,10,2`).
    let mut scratch = SCRATCH.take();
    scratch.fit(layout);
    let particles = positions.chunks_exact(dims).zip(fitness.iter_mut());
    match layout.numerics {
        Numerics::Exact => {
            for (p, f) in particles {
                *f = fitness_of::<false, S>(spelling, layout, p, data, &mut scratch);
            }
        }
        Numerics::Fast => {
            for (p, f) in particles {
                *f = fitness_of::<true, S>(spelling, layout, p, data, &mut scratch);
            }
        }
    }
    SCRATCH.set(scratch);
}

thread_local! {
    /// Each thread's scratch rows for [`fitness_chunk`].
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::default();
}

/// Fitness of each particle in `positions` (particles × dims, row-major) into `fitness`, on
/// the process's vector unit ([`vector_unit::active`]).
pub fn fitness_chunk(
    layout: &MlpLayout,
    positions: &[f32],
    data: &SampleBlocks,
    fitness: &mut [f32],
) {
    fitness_chunk_on(vector_unit::active(), layout, positions, data, fitness)
}

/// [`fitness_chunk`] on `unit`. The wider units change speed, not results: Rust never
/// contracts `a*b + c` and `mul_add` is always one correctly rounded FMA (an instruction here,
/// a library routine on a processor without one), so every unit rounds identically.
pub fn fitness_chunk_on(
    unit: Unit,
    layout: &MlpLayout,
    positions: &[f32],
    data: &SampleBlocks,
    fitness: &mut [f32],
) {
    assert_eq!(positions.len(), fitness.len() * layout.params());
    vector_unit::on_unit!(unit, spelling => (
        layout: &MlpLayout = layout,
        positions: &[f32] = positions,
        data: &SampleBlocks = data,
        fitness: &mut [f32] = fitness,
    ) -> () {
        fitness_chunk_impl(spelling, layout, positions, data, fitness)
    })
}

/// Network outputs for every sample (samples × outputs, row-major), computed with the same
/// arithmetic as the fitness.
pub fn predict(layout: &MlpLayout, params: &[f32], data: &SampleBlocks) -> Vec<f32> {
    let n_out = layout.outputs();
    let mut out = vec![0.0; data.samples() * n_out];
    let mut scratch = Scratch::new(layout);
    for b in 0..data.blocks() {
        let inputs = data.block_inputs(b);
        let rows = match layout.numerics {
            Numerics::Exact => forward_block::<false>(layout, params, inputs, &mut scratch),
            Numerics::Fast => forward_block::<true>(layout, params, inputs, &mut scratch),
        };
        for t in 0..data.valid_lanes(b) {
            for (k, row) in rows.iter().enumerate() {
                out[(b * LANES + t) * n_out + k] = row[t];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vector_unit::Portable;

    fn net(layers: &[usize], output: OutputActivation) -> MlpLayout {
        MlpLayout {
            layers: layers.to_vec(),
            gain: 1.0,
            output,
            numerics: Numerics::Exact,
        }
    }

    #[test]
    fn forward_pass_matches_hand_computed_values() {
        // 1-1-1: hidden f = σ(0.5·2 − 0) = σ(1), output d = 2·f − 0.5.
        let layout = net(&[1, 1, 1], OutputActivation::Linear);
        let data = SampleBlocks::new(1, 1, &[2.0], &[0.0]);
        let d = predict(&layout, &[0.5, 0.0, 2.0, 0.5], &data)[0] as f64;
        let want = 2.0 / (1.0 + (-1.0f64).exp()) - 0.5;
        assert!((d - want).abs() < 1e-6, "{d} vs {want}");
    }

    /// A small deterministic generator for test data (no dependency in this crate).
    fn lcg(state: &mut u64) -> f32 {
        *state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((*state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    #[test]
    fn the_one_hidden_layer_paths_give_the_layer_by_layer_bits_in_both_numerics_on_every_unit() {
        let units = vector_unit::available();
        if units.len() < 3 {
            eprintln!(
                "NOT TESTED here: the vector units this processor lacks (it has {:?})",
                units.iter().map(|u| u.level().name()).collect::<Vec<_>>()
            );
        }
        let mut state = 7;
        // Scales up to 1e3 saturate the sigmoids: clamped exponents and subnormal products.
        for (layers, output, samples, scale) in [
            (vec![2, 20, 2], OutputActivation::Linear, 60, 1.0),
            (vec![2, 20, 2], OutputActivation::Sigmoid, 121, 50.0),
            (vec![2, 20, 2], OutputActivation::Linear, 130, 1e3),
            (vec![3, 7, 1], OutputActivation::Linear, 5, 3.0),
            (vec![1, 33, 3], OutputActivation::Sigmoid, 200, 1.0),
            (vec![4, 64, 4], OutputActivation::Linear, 64, 10.0),
        ] {
            // λ = 1 takes a path of its own in the intrinsics.
            let gain = if samples % 2 == 0 { 1.0 } else { 1.7 };
            let exact = MlpLayout {
                layers: layers.clone(),
                gain,
                output,
                numerics: Numerics::Exact,
            };
            let (n_in, n_out) = (exact.inputs(), exact.outputs());
            let x: Vec<f32> = (0..samples * n_in).map(|_| lcg(&mut state)).collect();
            let y: Vec<f32> = (0..samples * n_out).map(|_| lcg(&mut state)).collect();
            let data = SampleBlocks::new(n_in, n_out, &x, &y);
            let mut scratch = Scratch::new(&exact);
            for _ in 0..20 {
                let p: Vec<f32> = (0..exact.params())
                    .map(|_| scale * lcg(&mut state))
                    .collect();
                for numerics in [Numerics::Exact, Numerics::Fast] {
                    let layout = MlpLayout {
                        numerics,
                        ..exact.clone()
                    };
                    let (layered, portable) = match numerics {
                        Numerics::Exact => (
                            particle_fitness::<false>(&layout, &p, &data, &mut scratch),
                            fitness_of::<false, _>(Portable, &layout, &p, &data, &mut scratch),
                        ),
                        Numerics::Fast => (
                            particle_fitness::<true>(&layout, &p, &data, &mut scratch),
                            fitness_of::<true, _>(Portable, &layout, &p, &data, &mut scratch),
                        ),
                    };
                    assert_eq!(
                        portable.to_bits(),
                        layered.to_bits(),
                        "{layers:?} {numerics:?}"
                    );
                    // On every unit this processor has (the intrinsics with AVX-512).
                    for &unit in &units {
                        let mut on_unit = [0.0];
                        fitness_chunk_on(unit, &layout, &p, &data, &mut on_unit);
                        assert_eq!(
                            on_unit[0].to_bits(),
                            layered.to_bits(),
                            "{layers:?} {numerics:?} {:?}: {} vs {layered}",
                            unit.level(),
                            on_unit[0]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn fitness_is_half_the_sum_of_squared_errors() {
        let layout = net(&[1, 1, 1], OutputActivation::Linear);
        // Output weight 0, threshold −c: the net outputs c everywhere.
        let params = [0.3, 0.1, 0.0, -1.5];
        let x: Vec<f32> = (0..130).map(|i| i as f32 * 0.01).collect();
        let y: Vec<f32> = (0..130).map(|i| (i % 3) as f32).collect();
        let data = SampleBlocks::new(1, 1, &x, &y);
        let mut f = [0.0];
        fitness_chunk(&layout, &params, &data, &mut f);
        let want: f64 = y.iter().map(|&t| 0.5 * (1.5 - t as f64).powi(2)).sum();
        assert!(
            (f[0] as f64 - want).abs() < 1e-4 * want,
            "{} vs {want}",
            f[0]
        );
    }
}
