//! The hidden layer of a one-hidden-layer net over one block, in AVX2 intrinsics: the operations
//! of `mlp_eval`'s portable text (and so of `mlp_eval.wgsl`) in the same order, each lane's
//! arithmetic unchanged, with two exact substitutions:
//!
//! * −(λ·(v − θ)) is computed as λ·(θ − v), and as θ − v when λ = 1: round-to-nearest is
//!   symmetric in sign, so a − b = −(b − a) and λ·(−a) = −(λ·a) exactly.
//! * x − k·ln2_hi is one FMA in both numerics (in [`crate::det_math_avx2`]'s exp).
//!
//! Everything else is the portable text spelled in vectors ([`crate::det_math_avx2`]'s exp, the
//! division a division). What the intrinsics buy is the loop nest: the portable text takes each
//! step across a block's 64 lanes through memory, where here the block's [`GROUP`] vectors of 8
//! samples go through a neuron's steps in registers (the output sums spill, a load and a store
//! a neuron, where each step of the portable text is one).

use std::arch::x86_64::{
    __m256, _mm256_add_ps, _mm256_div_ps, _mm256_loadu_ps, _mm256_mul_ps, _mm256_set1_ps,
    _mm256_setzero_ps, _mm256_storeu_ps, _mm256_sub_ps,
};

use crate::det_math_avx2::{exp, madd};
use crate::reduce::{Row, LANES};
use crate::vector_unit::Avx2;

/// Samples in a vector.
const WIDTH: usize = 8;
/// Vectors per pass over the hidden layer: a whole block, eight chains of the exponential in
/// flight (measured against two and four on an AVX2 machine: docs/performance.md).
const GROUP: usize = 8;
/// Passes over the hidden layer per block.
const PASSES: usize = LANES / (WIDTH * GROUP);

/// 8 samples of row `r` from lane `at`.
#[target_feature(enable = "avx2")]
#[inline]
fn load(r: &Row, at: usize) -> __m256 {
    let lanes = &r[at..at + WIDTH];
    // SAFETY: `lanes` holds exactly 8 f32; the load is unaligned.
    unsafe { _mm256_loadu_ps(lanes.as_ptr()) }
}

/// `out[k] = Σ_j w_kj·f_j` in the order w_k0·f_0, then + w_kj·f_j for j = 1, 2, … (eq. 4
/// before its threshold), where f_j = σ(λ(Σ_i w_ji·x_i − θ_j)) (eq. 3) on the block's `inputs`.
/// `hidden` holds the hidden rows (n_in weights, then θ_j), `output` the output rows.
/// `proof` shows the processor has the instructions.
#[inline(always)]
pub fn output_sums<const OUTPUTS: usize, const FUSED: bool>(
    proof: Avx2,
    weights: (&[f32], &[f32]),
    gain: f32,
    inputs: &[Row],
    out: &mut [Row; OUTPUTS],
) {
    let _ = proof;
    // SAFETY: an `Avx2` exists only where the processor has AVX2 and FMA.
    unsafe { output_sums_detected::<OUTPUTS, FUSED>(weights, gain, inputs, out) }
}

#[target_feature(enable = "avx2,fma")]
#[inline]
fn output_sums_detected<const OUTPUTS: usize, const FUSED: bool>(
    weights: (&[f32], &[f32]),
    gain: f32,
    inputs: &[Row],
    out: &mut [Row; OUTPUTS],
) {
    if gain == 1.0 {
        output_sums_with::<OUTPUTS, FUSED, true>(weights, gain, inputs, out)
    } else {
        output_sums_with::<OUTPUTS, FUSED, false>(weights, gain, inputs, out)
    }
}

/// [`output_sums`], with λ = 1 known at compile time when `UNIT_GAIN`.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn output_sums_with<const OUTPUTS: usize, const FUSED: bool, const UNIT_GAIN: bool>(
    (hidden, output): (&[f32], &[f32]),
    gain: f32,
    inputs: &[Row],
    out: &mut [Row; OUTPUTS],
) {
    let n_in = inputs.len();
    let n_hidden = hidden.len() / (n_in + 1);
    let one = _mm256_set1_ps(1.0);
    let gain = _mm256_set1_ps(gain);
    for pass in 0..PASSES {
        let first = pass * GROUP * WIDTH;
        let mut sums = [[_mm256_setzero_ps(); GROUP]; OUTPUTS];
        for (j, row) in hidden.chunks_exact(n_in + 1).enumerate() {
            let theta = _mm256_set1_ps(row[n_in]);
            let mut z = [_mm256_setzero_ps(); GROUP];
            for (q, z) in z.iter_mut().enumerate() {
                let at = first + q * WIDTH;
                let mut v = _mm256_mul_ps(_mm256_set1_ps(row[0]), load(&inputs[0], at));
                for i in 1..n_in {
                    v = madd::<FUSED>(_mm256_set1_ps(row[i]), load(&inputs[i], at), v);
                }
                // eq. (3): σ(λ(v − θ)) = 1 / (1 + e^(−λ(v − θ))), −λ(v − θ) = λ(θ − v).
                *z = _mm256_sub_ps(theta, v);
                if !UNIT_GAIN {
                    *z = _mm256_mul_ps(gain, *z);
                }
            }
            // SAFETY: this function is compiled for AVX2 and FMA.
            let f = unsafe { exp::<FUSED, GROUP>(z) }
                .map(|e| _mm256_div_ps(one, _mm256_add_ps(one, e)));
            for (k, sum) in sums.iter_mut().enumerate() {
                let w = _mm256_set1_ps(output[k * (n_hidden + 1) + j]);
                for (s, &fq) in sum.iter_mut().zip(&f) {
                    *s = if j == 0 {
                        _mm256_mul_ps(w, fq)
                    } else {
                        madd::<FUSED>(w, fq, *s)
                    };
                }
            }
        }
        for (o, sum) in out.iter_mut().zip(&sums) {
            for (q, &s) in sum.iter().enumerate() {
                let at = first + q * WIDTH;
                let lanes = &mut o[at..at + WIDTH];
                // SAFETY: `lanes` holds exactly 8 f32; the store is unaligned.
                unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), s) };
            }
        }
    }
}
