//! [`crate::philox::philox4x32_10_lanes`] for 16 counters in AVX-512 intrinsics: the same
//! words. A 32 × 32 → 64-bit product per lane is two `vpmuludq` (even lanes, then the odd ones
//! shifted down) and two blends, where the compiler widens each half to 64-bit lanes and narrows
//! it back.

use std::arch::x86_64::{
    __m512i, _mm512_add_epi32, _mm512_mask_blend_epi32, _mm512_mul_epu32, _mm512_set1_epi32,
    _mm512_setr_epi32, _mm512_slli_epi64, _mm512_srli_epi64, _mm512_ternarylogic_epi32,
};

use crate::philox::{M0, M1, W0, W1};
use crate::vector_unit::Avx512;

/// Odd 32-bit lanes: the high halves of the 64-bit lanes.
const ODD: u16 = 0xAAAA;

/// (hi, lo) of m · a per 32-bit lane.
#[target_feature(enable = "avx512f")]
#[inline]
fn mul_hi_lo(m: __m512i, a: __m512i) -> (__m512i, __m512i) {
    let even = _mm512_mul_epu32(a, m);
    let odd = _mm512_mul_epu32(_mm512_srli_epi64::<32>(a), m);
    let hi = _mm512_mask_blend_epi32(ODD, _mm512_srli_epi64::<32>(even), odd);
    let lo = _mm512_mask_blend_epi32(ODD, even, _mm512_slli_epi64::<32>(odd));
    (hi, lo)
}

/// a ^ b ^ c in one instruction (truth table 0x96).
#[target_feature(enable = "avx512f")]
#[inline]
fn xor3(a: __m512i, b: __m512i, c: __m512i) -> __m512i {
    _mm512_ternarylogic_epi32::<0x96>(a, b, c)
}

/// Philox4x32-10 of the counters (first + t, c1, c2, c3), t = 0 … 15, under `key`: the four
/// output words of each lane (`words[i][t]`). `proof` shows the processor has the instructions.
#[inline(always)]
pub fn philox4x32_10_x16(
    proof: Avx512,
    first: u32,
    c1: u32,
    c2: u32,
    c3: u32,
    key: [u32; 2],
) -> [[u32; 16]; 4] {
    let _ = proof;
    // SAFETY: an `Avx512` exists only where the processor has AVX-512 F.
    let words = unsafe {
        let c0 = _mm512_add_epi32(
            _mm512_set1_epi32(first as i32),
            _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
        );
        rounds(c0, c1, c2, c3, key)
    };
    // SAFETY: both are 64 plain bytes; every bit pattern is a valid [u32; 16].
    words.map(|w| unsafe { std::mem::transmute::<__m512i, [u32; 16]>(w) })
}

/// The ten rounds on 16 lanes.
#[target_feature(enable = "avx512f")]
#[inline]
fn rounds(c0: __m512i, c1: u32, c2: u32, c3: u32, key: [u32; 2]) -> [__m512i; 4] {
    let (m0, m1) = (_mm512_set1_epi32(M0 as i32), _mm512_set1_epi32(M1 as i32));
    let splat = |x: u32| _mm512_set1_epi32(x as i32);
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
    fn sixteen_counters_give_the_portable_words() {
        let Some(proof) = available().into_iter().find_map(|u| match u {
            Unit::Avx512(p) => Some(p),
            _ => None,
        }) else {
            eprintln!("NOT TESTED here: the AVX-512 Philox (this processor has no AVX-512)");
            return;
        };
        for (base, c1, c2, c3, key) in [
            (0u32, 0u32, 0u32, 0u32, [0u32, 0u32]),
            (48, 44, 5000, 1, [1, 0]),
            (
                u32::MAX - 7,
                u32::MAX,
                123_456_789,
                4,
                [0xDEAD_BEEF, 0x0123_4567],
            ),
        ] {
            let c0: [u32; 16] = std::array::from_fn(|t| base.wrapping_add(t as u32));
            let want = philox4x32_10_lanes(&c0, c1, c2, c3, key);
            let got = philox4x32_10_x16(proof, base, c1, c2, c3, key);
            assert_eq!(want, got, "counters from {base}");
        }
    }
}
