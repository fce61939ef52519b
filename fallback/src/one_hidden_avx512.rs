//! The hidden layer of a one-hidden-layer net over one block, in AVX-512 intrinsics: the
//! operations of `mlp_eval`'s portable text (and so of `mlp_eval.wgsl`) in the same order, with
//! four exact substitutions the portable text cannot spell:
//!
//! * `exp`'s 2^k is applied by `vscalefps` (p · 2^k, rounded once) instead of building 2^k from
//!   its exponent bits and multiplying (4 operations). k ∈ [−126, 126] after the clamp, so 2^k
//!   is a normal number and both are the correctly rounded p · 2^k: the same bits, subnormal
//!   results included (the CPU runs with denormals on).
//! * −(λ·(v − θ)) is computed as λ·(θ − v), and as θ − v when λ = 1: round-to-nearest is
//!   symmetric in sign, so a − b = −(b − a) and λ·(−a) = −(λ·a) exactly.
//! * The clamp to ±87 is one `vrangeps` (the smaller magnitude of x and 87, with x's sign).
//! * x − k·ln2_hi is one FMA in both numerics: k·ln2_hi is exact (`det_math::LN2_HI`), so
//!   rounding it first changes nothing.
//!
//! The sigmoid's division stays a division, so the shader's twin is still line for line
//! comparable. Each vector holds 16 consecutive samples of a block (lanes t … t + 15).

use std::arch::x86_64::{
    __m512, _mm512_add_ps, _mm512_div_ps, _mm512_fmadd_ps, _mm512_loadu_ps, _mm512_mul_ps,
    _mm512_range_ps, _mm512_roundscale_ps, _mm512_scalef_ps, _mm512_set1_ps, _mm512_setzero_ps,
    _mm512_storeu_ps, _mm512_sub_ps, _MM_FROUND_NO_EXC, _MM_FROUND_TO_NEG_INF,
};

use crate::det_math::{EXP_LIMIT, EXP_TAYLOR, LN2_HI, LN2_LO, LOG2_E};
use crate::reduce::{Row, LANES};
use crate::vector_unit::Avx512;

/// Vectors of 16 samples in a block.
const VECTORS: usize = LANES / 16;

/// a·b + c: rounded twice (the exact numerics) or once (FMA, the fast ones), as
/// `det_math::madd`.
#[target_feature(enable = "avx512f")]
#[inline]
fn madd<const FUSED: bool>(a: __m512, b: __m512, c: __m512) -> __m512 {
    if FUSED {
        _mm512_fmadd_ps(a, b, c)
    } else {
        _mm512_add_ps(_mm512_mul_ps(a, b), c)
    }
}

/// `det_math::exp`, 16 lanes at a time (see the module text for the 2^k step).
#[target_feature(enable = "avx512f,avx512dq")]
#[inline]
fn exp<const FUSED: bool>(x: __m512) -> __m512 {
    // f32::clamp(x, −87, 87): min(|x|, 87) with the sign of x (imm: sign of a 0b00, absolute
    // minimum 0b10).
    let x = _mm512_range_ps::<0b0010>(x, _mm512_set1_ps(EXP_LIMIT));
    let k = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(madd::<FUSED>(
        x,
        _mm512_set1_ps(LOG2_E),
        _mm512_set1_ps(0.5),
    ));
    let r = madd::<FUSED>(
        k,
        _mm512_set1_ps(-LN2_LO),
        _mm512_fmadd_ps(k, _mm512_set1_ps(-LN2_HI), x),
    );
    let [p6, p5, p4, p3, p2] = EXP_TAYLOR;
    let mut p = _mm512_set1_ps(p6);
    for c in [p5, p4, p3, p2, 1.0, 1.0] {
        p = madd::<FUSED>(p, r, _mm512_set1_ps(c));
    }
    _mm512_scalef_ps(p, k)
}

/// 16 samples of row `r` from lane `16·q`.
#[target_feature(enable = "avx512f")]
#[inline]
fn load(r: &Row, q: usize) -> __m512 {
    let lanes = &r[16 * q..16 * q + 16];
    // SAFETY: `lanes` holds exactly 16 f32; the load is unaligned.
    unsafe { _mm512_loadu_ps(lanes.as_ptr()) }
}

/// `out[k] = Σ_j w_kj·f_j` in the order w_k0·f_0, then + w_kj·f_j for j = 1, 2, … (eq. 4
/// before its threshold), where f_j = σ(λ(Σ_i w_ji·x_i − θ_j)) (eq. 3) on the block's `inputs`.
/// `hidden` holds the hidden rows (n_in weights, then θ_j), `output` the output rows.
/// `proof` shows the processor has the instructions.
#[inline(always)]
pub fn output_sums<const OUTPUTS: usize, const FUSED: bool>(
    proof: Avx512,
    weights: (&[f32], &[f32]),
    gain: f32,
    inputs: &[Row],
    out: &mut [Row; OUTPUTS],
) {
    let _ = proof;
    // SAFETY: an `Avx512` exists only where the processor has AVX-512 F, VL and DQ.
    unsafe { output_sums_detected::<OUTPUTS, FUSED>(weights, gain, inputs, out) }
}

#[target_feature(enable = "avx512f,avx512dq")]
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
#[target_feature(enable = "avx512f,avx512dq")]
#[inline]
fn output_sums_with<const OUTPUTS: usize, const FUSED: bool, const UNIT_GAIN: bool>(
    (hidden, output): (&[f32], &[f32]),
    gain: f32,
    inputs: &[Row],
    out: &mut [Row; OUTPUTS],
) {
    let n_in = inputs.len();
    let n_hidden = hidden.len() / (n_in + 1);
    let one = _mm512_set1_ps(1.0);
    let gain = _mm512_set1_ps(gain);
    let mut sums = [[_mm512_setzero_ps(); VECTORS]; OUTPUTS];
    for (j, row) in hidden.chunks_exact(n_in + 1).enumerate() {
        let theta = _mm512_set1_ps(row[n_in]);
        let mut f = [_mm512_setzero_ps(); VECTORS];
        for (q, fq) in f.iter_mut().enumerate() {
            let mut v = _mm512_mul_ps(_mm512_set1_ps(row[0]), load(&inputs[0], q));
            for i in 1..n_in {
                v = madd::<FUSED>(_mm512_set1_ps(row[i]), load(&inputs[i], q), v);
            }
            // eq. (3): σ(λ(v − θ)) = 1 / (1 + e^(−λ(v − θ))), −λ(v − θ) = λ(θ − v).
            let z = _mm512_sub_ps(theta, v);
            let z = if UNIT_GAIN { z } else { _mm512_mul_ps(gain, z) };
            *fq = _mm512_div_ps(one, _mm512_add_ps(one, exp::<FUSED>(z)));
        }
        for (k, sum) in sums.iter_mut().enumerate() {
            let w = _mm512_set1_ps(output[k * (n_hidden + 1) + j]);
            for (s, &fq) in sum.iter_mut().zip(&f) {
                *s = if j == 0 {
                    _mm512_mul_ps(w, fq)
                } else {
                    madd::<FUSED>(w, fq, *s)
                };
            }
        }
    }
    for (o, sum) in out.iter_mut().zip(&sums) {
        for (q, &s) in sum.iter().enumerate() {
            let lanes = &mut o[16 * q..16 * q + 16];
            // SAFETY: `lanes` holds exactly 16 f32; the store is unaligned.
            unsafe { _mm512_storeu_ps(lanes.as_mut_ptr(), s) };
        }
    }
}
