// det_math.wgsl: deterministic f32 arithmetic. CPU twin: fallback/src/det_math.rs.
//
// Needs, from the including shader: a uniform `zero: u32` reachable as `opaque_zero()`.
// Invariants: only + - *, floor, clamp, comparisons and bitcasts in the numeric path, and every
// product routed through opaque(), so no driver can fuse a*b+c or reassociate across it
// (docs/numerics.md, "The arithmetic"); the one exception is the sigmoid's division, which
// lavapipe rounds correctly (bit-exact in CI) and hardware within 2.5 ULP (the twin's comment
// says why).
// exp: <= 3 ULP on [-87, 87]; rcp: d in [1, 2^126); sigmoid in [0, 1].

const LOG2_E: f32 = 1.44269504;
const LN2_HI: f32 = 0.693145751953125;
const LN2_LO: f32 = 1.4286068e-6;
const EXP_LIMIT: f32 = 87.0;
const EXPONENT_MAGIC: f32 = 8388735.0;
const MAGIC_BITS: u32 = 0x4B000000u;
const RCP_MAGIC: u32 = 0x7EF311C3u;
const P6: f32 = 1.0 / 720.0;
const P5: f32 = 1.0 / 120.0;
const P4: f32 = 1.0 / 24.0;
const P3: f32 = 1.0 / 6.0;
const P2: f32 = 0.5;

// Identity the driver cannot see through: OR with a zero read from a buffer.
fn opaque(x: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(x) | opaque_zero());
}

// a*b + c: unfused through opaque() (the exact recipe), or fma() when the pipeline is built with
// FUSED = true (the fast numerics; a driver may still split it, hence only a bound there).
override FUSED: bool = false;

fn madd(a: f32, b: f32, c: f32) -> f32 {
    if FUSED {
        return fma(a, b, c);
    }
    return opaque(a * b) + c;
}

fn det_exp(x_in: f32) -> f32 {
    let x = clamp(x_in, -EXP_LIMIT, EXP_LIMIT);
    let k = floor(madd(x, LOG2_E, 0.5));
    let r = madd(k, -LN2_LO, madd(k, -LN2_HI, x));
    var p = P6;
    p = madd(p, r, P5);
    p = madd(p, r, P4);
    p = madd(p, r, P3);
    p = madd(p, r, P2);
    p = madd(p, r, 1.0);
    p = madd(p, r, 1.0);
    let biased = bitcast<u32>(k + EXPONENT_MAGIC) - MAGIC_BITS;
    let scale = bitcast<f32>(biased << 23u);
    return opaque(p * scale);
}

fn det_rcp(d: f32) -> f32 {
    var y = bitcast<f32>(RCP_MAGIC - bitcast<u32>(d));
    y = opaque(y * (2.0 - opaque(d * y)));
    y = opaque(y * (2.0 - opaque(d * y)));
    y = opaque(y * (2.0 - opaque(d * y)));
    return y;
}

// eq. (3): 1/(1 + e^(-gain*v)).
fn det_sigmoid(gain: f32, v: f32) -> f32 {
    return 1.0 / (1.0 + det_exp(-opaque(gain * v)));
}
