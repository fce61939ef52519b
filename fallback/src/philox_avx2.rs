//! [`crate::philox::philox4x32_10_lanes`] for 8 counters in AVX2 intrinsics: the same words. A
//! 32 × 32 → 64-bit product per lane is two `vpmuludq` (even lanes, then the odd ones shifted
//! down) and two blends, where the compiler widens each half to 64-bit lanes and narrows it back
//! (as `philox_avx512` does for 16 counters).

use std::arch::x86_64::{
    __m256i, _mm256_add_epi32, _mm256_blend_epi32, _mm256_mul_epu32, _mm256_set1_epi32,
    _mm256_setr_epi32, _mm256_slli_epi64, _mm256_srli_epi64, _mm256_xor_si256,
};

use crate::philox::{M0, M1, W0, W1};
use crate::vector_unit::Avx2;

/// Odd 32-bit lanes: the high halves of the 64-bit lanes.
const ODD: i32 = 0b1010_1010;

/// (hi, lo) of m · a per 32-bit lane.
#[target_feature(enable = "avx2")]
#[inline]
fn mul_hi_lo(m: __m256i, a: __m256i) -> (__m256i, __m256i) {
    let even = _mm256_mul_epu32(a, m);
    let odd = _mm256_mul_epu32(_mm256_srli_epi64::<32>(a), m);
    let hi = _mm256_blend_epi32::<ODD>(_mm256_srli_epi64::<32>(even), odd);
    let lo = _mm256_blend_epi32::<ODD>(even, _mm256_slli_epi64::<32>(odd));
    (hi, lo)
}

/// a ^ b ^ c.
#[target_feature(enable = "avx2")]
#[inline]
fn xor3(a: __m256i, b: __m256i, c: __m256i) -> __m256i {
    _mm256_xor_si256(_mm256_xor_si256(a, b), c)
}

/// Philox4x32-10 of the counters (first + t, c1, c2, c3), t = 0 … 7, under `key`: the four
/// output words of each lane (`words[i][t]`). `proof` shows the processor has the instructions.
#[inline(always)]
pub fn philox4x32_10_x8(
    proof: Avx2,
    first: u32,
    c1: u32,
    c2: u32,
    c3: u32,
    key: [u32; 2],
) -> [[u32; 8]; 4] {
    let _ = proof;
    // SAFETY: an `Avx2` exists only where the processor has AVX2.
    let words = unsafe {
        let c0 = _mm256_add_epi32(
            _mm256_set1_epi32(first as i32),
            _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        );
        rounds(c0, c1, c2, c3, key)
    };
    // SAFETY: both are 32 plain bytes; every bit pattern is a valid [u32; 8].
    words.map(|w| unsafe { std::mem::transmute::<__m256i, [u32; 8]>(w) })
}

/// The ten rounds on 8 lanes.
#[target_feature(enable = "avx2")]
#[inline]
fn rounds(c0: __m256i, c1: u32, c2: u32, c3: u32, key: [u32; 2]) -> [__m256i; 4] {
    let (m0, m1) = (_mm256_set1_epi32(M0 as i32), _mm256_set1_epi32(M1 as i32));
    let splat = |x: u32| _mm256_set1_epi32(x as i32);
    let mut c = [c0, splat(c1), splat(c2), splat(c3)];
    let mut k = key;
    for round in 0..10 {
        if round > 0 {
            k = [k[0].wrapping_add(W0), k[1].wrapping_add(W1)];
        }
        let (hi0, lo0) = mul_hi_lo(m0, c[0]);
        let (hi1, lo1) = mul_hi_lo(m1, c[2]);
        c = [
            xor3(hi1, c[1], splat(k[0])),
            lo1,
            xor3(hi0, c[3], splat(k[1])),
            lo0,
        ];
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::philox::philox4x32_10_lanes;
    use crate::vector_unit::{available, Unit};

    #[test]
    fn eight_counters_give_the_portable_words() {
        let Some(proof) = available().into_iter().find_map(|u| match u {
            Unit::Avx2(p) => Some(p),
            Unit::Avx512(p) => Some(p.avx2()),
            Unit::Scalar => None,
        }) else {
            eprintln!("NOT TESTED here: the AVX2 Philox (this processor has no AVX2)");
            return;
        };
        for (base, c1, c2, c3, key) in [
            (0u32, 0u32, 0u32, 0u32, [0u32, 0u32]),
            (48, 44, 5000, 1, [1, 0]),
            (
                u32::MAX - 3,
                u32::MAX,
                123_456_789,
                4,
                [0xDEAD_BEEF, 0x0123_4567],
            ),
        ] {
            let c0: [u32; 8] = std::array::from_fn(|t| base.wrapping_add(t as u32));
            let want = philox4x32_10_lanes(&c0, c1, c2, c3, key);
            let got = philox4x32_10_x8(proof, base, c1, c2, c3, key);
            assert_eq!(want, got, "counters from {base}");
        }
    }
}
