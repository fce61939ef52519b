// philox.wgsl: Philox4x32-10 counter-based random numbers. CPU twin: fallback/src/philox.rs.
//
// Counters (dimension pair, particle, iteration, stream); key = the seed's two halves.
// Known answer: ctr 0, key 0 -> 6627e8d5 e169c58d bc57ac4c 9b00dbd8.

const PHILOX_M0: u32 = 0xD2511F53u;
const PHILOX_M1: u32 = 0xCD9E8D57u;
const PHILOX_W0: u32 = 0x9E3779B9u;
const PHILOX_W1: u32 = 0xBB67AE85u;
const STREAM_INIT: u32 = 0u;
const STREAM_UPDATE: u32 = 1u;
const STREAM_PERMUTE: u32 = 2u;
const STREAM_INFORMANTS: u32 = 3u;
const STREAM_COMPETE: u32 = 4u;
const STREAM_EXEMPLAR: u32 = 5u;

// 32x32 -> 64-bit product as (hi, lo), built from 16-bit halves (WGSL has no u64).
fn mul_hi_lo(a: u32, b: u32) -> vec2<u32> {
    let a_lo = a & 0xFFFFu;
    let a_hi = a >> 16u;
    let b_lo = b & 0xFFFFu;
    let b_hi = b >> 16u;
    let lo_lo = a_lo * b_lo;
    let hi_lo = a_hi * b_lo;
    let lo_hi = a_lo * b_hi;
    let hi_hi = a_hi * b_hi;
    let cross = (lo_lo >> 16u) + (hi_lo & 0xFFFFu) + lo_hi;
    let hi = hi_hi + (hi_lo >> 16u) + (cross >> 16u);
    return vec2<u32>(hi, a * b);
}

fn philox4x32_10(ctr: vec4<u32>, key_in: vec2<u32>) -> vec4<u32> {
    var c = ctr;
    var k = key_in;
    for (var round = 0u; round < 10u; round++) {
        if round > 0u {
            k = vec2<u32>(k.x + PHILOX_W0, k.y + PHILOX_W1);
        }
        let p0 = mul_hi_lo(PHILOX_M0, c.x);
        let p1 = mul_hi_lo(PHILOX_M1, c.z);
        c = vec4<u32>(p1.x ^ c.y ^ k.x, p1.y, p0.x ^ c.w ^ k.y, p0.y);
    }
    return c;
}

// u32 -> [0, 1) exactly: top 24 bits times 2^-24.
fn unit_f32(x: u32) -> f32 {
    return f32(x >> 8u) * (1.0 / 16777216.0);
}
