//! Philox4x32-10 counter-based random numbers: the CPU twin of `shaders/philox.wgsl`.
//!
//! Every random number psonn draws is a pure function of (seed, iteration, particle, dimension),
//! so a run is the same whatever the thread count or backend, and a resumed run draws what an
//! uninterrupted one would (docs/numerics.md, "Random numbers"). Salmon et al., "Parallel random
//! numbers: as easy as 1, 2, 3", SC 2011.

/// Philox4x32's first multiplier.
pub const M0: u32 = 0xD251_1F53;
/// Its second multiplier.
pub const M1: u32 = 0xCD9E_8D57;
/// The key's first Weyl increment.
pub const W0: u32 = 0x9E37_79B9;
/// The key's second Weyl increment.
pub const W1: u32 = 0xBB67_AE85;

/// 32×32 → 64-bit product as (hi, lo). The shader builds it from 16-bit halves; the result is the
/// same integer.
#[inline(always)]
fn mul_hi_lo(a: u32, b: u32) -> (u32, u32) {
    let p = (a as u64) * (b as u64);
    ((p >> 32) as u32, p as u32)
}

/// Ten Philox rounds on counter `ctr` under key `key`.
#[inline(always)]
pub fn philox4x32_10(ctr: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut c = ctr;
    let mut k = key;
    for round in 0..10 {
        if round > 0 {
            k = [k[0].wrapping_add(W0), k[1].wrapping_add(W1)];
        }
        let (hi0, lo0) = mul_hi_lo(M0, c[0]);
        let (hi1, lo1) = mul_hi_lo(M1, c[2]);
        c = [hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0];
    }
    c
}

/// [`philox4x32_10`] on `L` counters that differ only in their first word, lane by lane: the
/// same integers, laid out so the compiler vectorises the rounds.
#[inline(always)]
pub fn philox4x32_10_lanes<const L: usize>(
    c0: &[u32; L],
    c1: u32,
    c2: u32,
    c3: u32,
    key: [u32; 2],
) -> [[u32; L]; 4] {
    let mut c = [*c0, [c1; L], [c2; L], [c3; L]];
    let mut k = key;
    for round in 0..10 {
        if round > 0 {
            k = [k[0].wrapping_add(W0), k[1].wrapping_add(W1)];
        }
        let mut next = [[0u32; L]; 4];
        for t in 0..L {
            let (hi0, lo0) = mul_hi_lo(M0, c[0][t]);
            let (hi1, lo1) = mul_hi_lo(M1, c[2][t]);
            next[0][t] = hi1 ^ c[1][t] ^ k[0];
            next[1][t] = lo1;
            next[2][t] = hi0 ^ c[3][t] ^ k[1];
            next[3][t] = lo0;
        }
        c = next;
    }
    c
}

/// u32 → [0, 1) exactly: the top 24 bits times 2^-24 (never 1.0).
#[inline(always)]
pub fn unit_f32(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// The stream a draw belongs to: the counter's last word, so streams never overlap.
///
/// Counters: (dimension pair d/2, particle, iteration, stream). One draw gives four words; the
/// update takes (r1, r2) of dimension d from words 2·(d mod 2) and 2·(d mod 2) + 1, so one
/// Philox call serves two dimensions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum Stream {
    /// Initial positions: words 2·(d mod 2) at iteration 0.
    Init = 0,
    /// r1, r2 of the velocity update.
    Update = 1,
    /// The round keys of a [`crate::permutation::Permutation`]: counter (purpose, 0, epoch).
    Permute = 2,
    /// A random topology's informants: counter (particle, link epoch, 0).
    Informants = 3,
    /// r3 of a competitive swarm's loser (its pull towards the swarm's mean): words d mod 2.
    Compete = 4,
    /// A comprehensive-learning particle's exemplars: counter (dimension, particle, iteration),
    /// word 0 the learning draw, words 1 and 2 the tournament's two particles.
    Exemplar = 5,
}

/// The Philox key for a 64-bit seed.
#[inline(always)]
pub fn key(seed: u64) -> [u32; 2] {
    [seed as u32, (seed >> 32) as u32]
}

/// Four uniform u32 for (stream, iteration, particle, dimension pair).
#[inline(always)]
pub fn draw(key: [u32; 2], stream: Stream, iteration: u32, particle: u32, pair: u32) -> [u32; 4] {
    philox4x32_10([pair, particle, iteration, stream as u32], key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_random123_known_answers() {
        assert_eq!(
            philox4x32_10([0, 0, 0, 0], [0, 0]),
            [0x6627_e8d5, 0xe169_c58d, 0xbc57_ac4c, 0x9b00_dbd8]
        );
        assert_eq!(
            philox4x32_10([u32::MAX; 4], [u32::MAX; 2]),
            [0x408f_276d, 0x41c8_3b0e, 0xa20b_c7c6, 0x6d54_51fd]
        );
        assert_eq!(
            philox4x32_10(
                [0x243f_6a88, 0x85a3_08d3, 0x1319_8a2e, 0x0370_7344],
                [0xa409_3822, 0x299f_31d0]
            ),
            [0xd16c_fe09, 0x94fd_cceb, 0x5001_e420, 0x2412_6ea1]
        );
    }

    #[test]
    fn lanes_agree_with_the_scalar_generator() {
        let c0: [u32; 8] = std::array::from_fn(|t| 1000 + 3 * t as u32);
        let lanes = philox4x32_10_lanes(&c0, 7, 9, 1, [5, 6]);
        for t in 0..8 {
            let one = philox4x32_10([c0[t], 7, 9, 1], [5, 6]);
            assert_eq!([lanes[0][t], lanes[1][t], lanes[2][t], lanes[3][t]], one);
        }
    }

    #[test]
    fn unit_f32_never_reaches_one() {
        assert_eq!(unit_f32(0), 0.0);
        assert!(unit_f32(u32::MAX) < 1.0);
    }
}
