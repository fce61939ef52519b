//! `det_math`'s exp and sigmoid in AVX2 intrinsics, a group of vectors at a time: each lane's
//! operations in the portable text's order, with one exact substitution: x − k·ln2_hi is one
//! FMA in both numerics (k·ln2_hi is exact, `det_math::LN2_HI`, so rounding it first changes
//! nothing). The clamp to ±87 is a max and a min (each returns its second operand when one is
//! NaN, so a NaN stays NaN as `f32::clamp` keeps it), `floor` is `vroundps` toward −∞, 2^k is
//! built from its exponent bits and the sigmoid's division stays a division.
//!
//! The portable text takes each step across a row of lanes through memory; here a group's
//! steps stay in registers, which is what the evaluation and simulation twins gain.

use std::arch::x86_64::{
    __m256, _mm256_add_ps, _mm256_castps_si256, _mm256_castsi256_ps, _mm256_div_ps,
    _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_max_ps, _mm256_min_ps, _mm256_mul_ps, _mm256_round_ps,
    _mm256_set1_ps, _mm256_slli_epi32, _mm256_storeu_ps, _MM_FROUND_NO_EXC, _MM_FROUND_TO_NEG_INF,
};

use crate::det_math::{EXPONENT_MAGIC, EXP_LIMIT, EXP_TAYLOR, LN2_HI, LN2_LO, LOG2_E};
use crate::vector_unit::Avx2;

/// Vectors of the group [`sigmoid_lanes`] takes at once: four chains in flight, their k, r and
/// p in 12 of the 16 registers.
const SIGMOID_GROUP: usize = 4;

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

/// `det_math::sigmoid_lanes` (unfused, as the simulation twins use it) of every lane in
/// place, [`SIGMOID_GROUP`] vectors at a time: the same bits. `N` is a multiple of 32.
#[inline(always)]
pub fn sigmoid_lanes<const N: usize>(proof: Avx2, gain: f32, v: &mut [f32; N]) {
    let _ = proof;
    // SAFETY: an `Avx2` exists only where the processor has AVX2 and FMA.
    unsafe { sigmoid_lanes_detected(gain, v) }
}

#[target_feature(enable = "avx2,fma")]
#[inline]
fn sigmoid_lanes_detected<const N: usize>(gain: f32, v: &mut [f32; N]) {
    const WIDTH: usize = 8;
    assert!(N.is_multiple_of(SIGMOID_GROUP * WIDTH));
    // −(λ·x) as (−λ)·x: round-to-nearest is symmetric in sign.
    let minus_gain = _mm256_set1_ps(-gain);
    let one = _mm256_set1_ps(1.0);
    for chunk in v.chunks_exact_mut(SIGMOID_GROUP * WIDTH) {
        let mut z = [one; SIGMOID_GROUP];
        for (q, z) in z.iter_mut().enumerate() {
            // SAFETY: the chunk holds SIGMOID_GROUP × 8 f32; the load is unaligned.
            let x = unsafe { _mm256_loadu_ps(chunk[q * WIDTH..].as_ptr()) };
            *z = _mm256_mul_ps(minus_gain, x);
        }
        // SAFETY: this function is compiled for AVX2 and FMA.
        let e = unsafe { exp::<false, SIGMOID_GROUP>(z) };
        for (q, e) in e.into_iter().enumerate() {
            let s = _mm256_div_ps(one, _mm256_add_ps(one, e));
            // SAFETY: as the load.
            unsafe { _mm256_storeu_ps(chunk[q * WIDTH..].as_mut_ptr(), s) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vector_unit::{available, Unit};

    #[test]
    fn the_sigmoid_has_the_portable_bits_on_every_kind_of_input() {
        let Some(proof) = available().into_iter().find_map(|u| match u {
            Unit::Avx2(p) => Some(p),
            Unit::Avx512(p) => Some(p.avx2()),
            Unit::Scalar => None,
        }) else {
            eprintln!("NOT TESTED here: the AVX2 sigmoid (this processor has no AVX2)");
            return;
        };
        // Around the clamp, zero of both signs, subnormals, infinities, NaN and a sweep.
        let mut inputs = vec![
            0.0,
            -0.0,
            86.99,
            87.0,
            87.01,
            -87.0,
            -87.01,
            1e-40,
            -1e-40,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::MAX,
            f32::MIN,
        ];
        inputs.extend((0..626).map(|i| (i as f32 - 313.0) * 0.37));
        inputs.resize(inputs.len().next_multiple_of(64), 0.5);
        for gain in [1.0, 1.7, -0.3] {
            for chunk in inputs.chunks_exact(64) {
                let mut want: [f32; 64] = chunk.try_into().unwrap();
                let mut got = want;
                crate::det_math::sigmoid_lanes::<false, 64>(gain, &mut want);
                sigmoid_lanes(proof, gain, &mut got);
                for (x, (w, g)) in chunk.iter().zip(want.iter().zip(&got)) {
                    assert!(
                        w.to_bits() == g.to_bits() || (w.is_nan() && g.is_nan()),
                        "σ({x}) with λ = {gain}: {w} against {g}"
                    );
                }
            }
        }
    }
}
