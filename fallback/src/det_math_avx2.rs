//! `det_math`'s exp in AVX2 intrinsics, a group of vectors at a time: each lane's
//! operations in the portable text's order, with one exact substitution: x − k·ln2_hi is one
//! FMA in both numerics (k·ln2_hi is exact, `det_math::LN2_HI`, so rounding it first changes
//! nothing). The clamp to ±87 is a max and a min (each returns its second operand when one is
//! NaN, so a NaN stays NaN as `f32::clamp` keeps it), `floor` is `vroundps` toward −∞, 2^k is
//! built from its exponent bits. The sigmoids built on it (`one_hidden_avx2` for the
//! evaluation, `lane_layers_avx2` for the simulation twins) keep the division a division.
//!
//! The portable text takes each step across a row of lanes through memory; here a group's
//! steps stay in registers, which is what those paths gain.

use std::arch::x86_64::{
    __m256, _mm256_add_ps, _mm256_castps_si256, _mm256_castsi256_ps, _mm256_fmadd_ps,
    _mm256_max_ps, _mm256_min_ps, _mm256_mul_ps, _mm256_round_ps, _mm256_set1_ps,
    _mm256_slli_epi32, _MM_FROUND_NO_EXC, _MM_FROUND_TO_NEG_INF,
};

use crate::det_math::{EXPONENT_MAGIC, EXP_LIMIT, EXP_TAYLOR, LN2_HI, LN2_LO, LOG2_E};

/// a·b + c: rounded twice (the exact numerics) or once (FMA, the fast ones), as
/// `det_math::madd`.
#[target_feature(enable = "avx2,fma")]
#[inline]
pub fn madd<const FUSED: bool>(a: __m256, b: __m256, c: __m256) -> __m256 {
    if FUSED {
        _mm256_fmadd_ps(a, b, c)
    } else {
        _mm256_add_ps(_mm256_mul_ps(a, b), c)
    }
}

/// `det_math::exp` of `G` vectors, each step taken across the group before the next (as
/// `det_math::exp_lanes` does across lanes): the compiler keeps the order it is given, so the
/// group's chains are interleaved here rather than left to the processor's window, which does
/// not hold two of them.
///
/// # Safety
/// Only within a function compiled for AVX2 and FMA, into which it is inlined (a function with
/// those features cannot be forced inline, and this one is too large to be inlined by hint).
#[inline(always)]
pub unsafe fn exp<const FUSED: bool, const G: usize>(x: [__m256; G]) -> [__m256; G] {
    // SAFETY: the caller is compiled for AVX2 and FMA (this function's contract).
    unsafe {
        let mut r = x;
        let mut k = x;
        for (x, k) in r.iter_mut().zip(&mut k) {
            *x = _mm256_min_ps(
                _mm256_set1_ps(EXP_LIMIT),
                _mm256_max_ps(_mm256_set1_ps(-EXP_LIMIT), *x),
            );
            *k = _mm256_round_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(madd::<FUSED>(
                *x,
                _mm256_set1_ps(LOG2_E),
                _mm256_set1_ps(0.5),
            ));
        }
        for (r, &k) in r.iter_mut().zip(&k) {
            *r = madd::<FUSED>(
                k,
                _mm256_set1_ps(-LN2_LO),
                _mm256_fmadd_ps(k, _mm256_set1_ps(-LN2_HI), *r),
            );
        }
        let [p6, p5, p4, p3, p2] = EXP_TAYLOR;
        let mut p = [_mm256_set1_ps(p6); G];
        for c in [p5, p4, p3, p2, 1.0, 1.0] {
            for (p, &r) in p.iter_mut().zip(&r) {
                *p = madd::<FUSED>(*p, r, _mm256_set1_ps(c));
            }
        }
        for (p, &k) in p.iter_mut().zip(&k) {
            // 2^k from its exponent bits: k + 127 + 2^23 holds k + 127 in its low mantissa
            // bits, and the shift into the exponent field drops the rest (the portable text's
            // subtraction of 2^23's bits before the shift changes nothing the shift keeps).
            let biased = _mm256_castps_si256(_mm256_add_ps(k, _mm256_set1_ps(EXPONENT_MAGIC)));
            *p = _mm256_mul_ps(*p, _mm256_castsi256_ps(_mm256_slli_epi32::<23>(biased)));
        }
        p
    }
}
