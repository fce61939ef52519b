//! Deterministic f32 arithmetic: the CPU twin of `shaders/det_math.wgsl`.
//!
//! Only `+ - * /`, `floor`, `clamp`, comparisons and bit casts are used, so the result is fixed by
//! IEEE-754 round-to-nearest alone (docs/numerics.md, "The arithmetic"). Library `exp` is avoided
//! on purpose: its precision differs between platforms and between CPU and GPU. `mul_add` appears
//! only in the fused numerics (`madd::<true>`), where one rounding per a·b + c is the point and
//! agreement with a GPU is bounded, not bit for bit.
//!
//! Division: WGSL allows `/` 2.5 ULP, but lavapipe divides correctly rounded (docs/numerics.md,
//! "What the WGSL and Vulkan specs allow"), so the sigmoid's one division stays bit-exact in CI
//! and is within the stated hardware bound elsewhere; it replaces a 10-operation Newton
//! reciprocal and made the CPU evaluation 1.3–1.6× faster single-threaded (docs/performance.md).
//! [`rcp`] remains for the SCARA criteria, whose denominators are not in [1, 2^126).

/// Identity on a product. The shader ORs the product's bits with a zero it reads from a buffer so
/// the driver can neither fuse `a*b+c` into an FMA nor reassociate across it (docs/numerics.md, "The arithmetic");
/// Rust never contracts, so here it is a no-op that keeps the two texts line-for-line comparable.
#[inline(always)]
pub fn opaque(x: f32) -> f32 {
    x
}

/// log2(e), rounded to f32.
pub const LOG2_E: f32 = std::f32::consts::LOG2_E;
/// High part of ln 2 with 9 trailing zero bits, so `k * LN2_HI` is exact for |k| ≤ 2^9.
pub const LN2_HI: f32 = f32::from_bits(0x3F31_7200); // 0.693145751953125
/// ln 2 − LN2_HI.
pub const LN2_LO: f32 = 1.428_606_8e-6;
/// Arguments are clamped to ±EXP_LIMIT so the result stays a normal f32 and 1 + e^x < 2^126.
pub const EXP_LIMIT: f32 = 87.0;

/// 2^23 + 127: adding it to an integer-valued k ∈ [-126, 126] leaves k + 127 in the mantissa.
pub const EXPONENT_MAGIC: f32 = 8_388_735.0;
/// Bits of 2^23.
pub const MAGIC_BITS: u32 = 0x4B00_0000;

/// Taylor coefficients 1/n! for n = 6, 5, …, 2, in Horner order (the constant and linear terms
/// are 1).
pub const EXP_TAYLOR: [f32; 5] = [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5];

/// a·b + c. Unfused (`FUSED = false`): the product is rounded, then the sum, through [`opaque`]
/// as the exact recipe needs. Fused: one rounding (FMA), the fast numerics' step; IEEE-754 fixes
/// its result too, so the fast path is deterministic on every CPU, only not the shader's bits.
#[inline(always)]
pub fn madd<const FUSED: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FUSED {
        a.mul_add(b, c)
    } else {
        opaque(a * b) + c
    }
}

/// e^x by Cody–Waite range reduction and a degree-6 polynomial (docs/numerics.md, "The arithmetic"):
/// ≤ 3 ULP from the true value for |x| ≤ 87; x is clamped to ±87 first. Every a·b + c goes
/// through [`madd`], so the exact and the fused variant are one text.
#[inline(always)]
pub fn exp<const FUSED: bool>(x: f32) -> f32 {
    let mut v = [x];
    exp_lanes::<FUSED, 1>(&mut v);
    v[0]
}

/// [`exp`] of every lane in place, each step taken across all lanes before the next: the
/// lanes' dependency chains (a Horner polynomial is one long chain) interleave, so a vector unit
/// works on several at once instead of waiting on one chain's latency. Each lane's arithmetic,
/// and so its bits, are the scalar recipe's (the shader's text is the one-lane case).
#[inline(always)]
pub fn exp_lanes<const FUSED: bool, const N: usize>(v: &mut [f32; N]) {
    let mut k = [0.0f32; N];
    let mut r = [0.0f32; N];
    for q in 0..N {
        let x = v[q].clamp(-EXP_LIMIT, EXP_LIMIT);
        k[q] = madd::<FUSED>(x, LOG2_E, 0.5).floor();
        // x − k·ln2_hi − k·ln2_lo, as (−k·ln2_hi + x) and so on: the same IEEE result unfused.
        r[q] = madd::<FUSED>(k[q], -LN2_LO, madd::<FUSED>(k[q], -LN2_HI, x));
    }
    let [p6, p5, p4, p3, p2] = EXP_TAYLOR;
    let mut p = [p6; N];
    for c in [p5, p4, p3, p2, 1.0, 1.0] {
        for q in 0..N {
            p[q] = madd::<FUSED>(p[q], r[q], c);
        }
    }
    for q in 0..N {
        // 2^k built from the exponent bits, exact: k ∈ [-126, 126] after the clamp, so
        // k + 127 + 2^23 is an integer in [2^23, 2^24) whose low mantissa bits are k + 127 (no
        // float → int conversion, which neither side can vectorise or round identically for
        // free).
        let biased = (k[q] + EXPONENT_MAGIC).to_bits() - MAGIC_BITS;
        v[q] = opaque(p[q] * f32::from_bits(biased << 23));
    }
}

/// Magic constant for the reciprocal's first guess, refined by three Newton steps.
pub const RCP_MAGIC: u32 = 0x7EF3_11C3;

/// 1/d by a bit-trick seed and three Newton steps y ← y(2 − dy); valid for d ∈ [1, 2^126).
#[inline(always)]
pub fn rcp(d: f32) -> f32 {
    let mut y = f32::from_bits(RCP_MAGIC.wrapping_sub(d.to_bits()));
    y = opaque(y * (2.0 - opaque(d * y)));
    y = opaque(y * (2.0 - opaque(d * y)));
    y = opaque(y * (2.0 - opaque(d * y)));
    y
}

/// Logistic sigmoid with gain λ: 1/(1 + e^(−λv)), the hidden activation of the paper's eq. (3).
/// Always in [0, 1]; ≤ 4 ULP from the exact value. 1 + e^(−λv) ∈ [1, 2^126) after exp's clamp,
/// so the division is always of a normal number by a normal number.
#[inline(always)]
pub fn sigmoid<const FUSED: bool>(gain: f32, v: f32) -> f32 {
    let mut v = [v];
    sigmoid_lanes::<FUSED, 1>(gain, &mut v);
    v[0]
}

/// [`sigmoid`] of every lane in place, a step across all lanes at a time as in [`exp_lanes`]:
/// the bits of the scalar recipe, the throughput of independent chains.
#[inline(always)]
pub fn sigmoid_lanes<const FUSED: bool, const N: usize>(gain: f32, v: &mut [f32; N]) {
    for x in v.iter_mut() {
        *x = -opaque(gain * *x);
    }
    exp_lanes::<FUSED, N>(v);
    for x in v.iter_mut() {
        *x = 1.0 / (1.0 + *x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulp_gap(a: f32, b: f32) -> u32 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs() as u32
    }

    #[test]
    fn exp_is_within_three_ulp_of_f64_exp_in_both_numerics() {
        let (mut worst, mut worst_fused) = (0, 0);
        for i in 0..200_000 {
            let x = -87.0 + 174.0 * (i as f32) / 200_000.0;
            let exact = (x as f64).exp() as f32;
            worst = worst.max(ulp_gap(exp::<false>(x), exact));
            worst_fused = worst_fused.max(ulp_gap(exp::<true>(x), exact));
        }
        assert!(worst <= 3, "worst gap {worst} ULP");
        assert!(worst_fused <= 3, "worst gap {worst_fused} ULP fused");
    }

    #[test]
    fn unfused_madd_is_the_rounded_product_plus_c() {
        let (a, b, c) = (1.0 + f32::EPSILON, 1.0 - f32::EPSILON, -1.0);
        assert_eq!(madd::<false>(a, b, c), (a * b) + c);
        // The fused step keeps the product's low bits that the unfused one rounds away.
        assert_ne!(madd::<true>(a, b, c), madd::<false>(a, b, c));
    }

    #[test]
    fn lanes_have_the_scalar_recipes_bits_in_both_numerics() {
        let mut lanes = [0.0f32; 32];
        for i in 0..20_000 {
            for (q, x) in lanes.iter_mut().enumerate() {
                *x = -120.0 + 240.0 * ((i * 32 + q) as f32) / 640_000.0;
            }
            let xs = lanes;
            let (mut e, mut ef, mut s, mut sf) = (xs, xs, xs, xs);
            exp_lanes::<false, 32>(&mut e);
            exp_lanes::<true, 32>(&mut ef);
            sigmoid_lanes::<false, 32>(0.7, &mut s);
            sigmoid_lanes::<true, 32>(0.7, &mut sf);
            for q in 0..32 {
                let x = xs[q];
                assert_eq!(
                    e[q].to_bits(),
                    exp_reference::<false>(x).to_bits(),
                    "exp({x})"
                );
                assert_eq!(
                    ef[q].to_bits(),
                    exp_reference::<true>(x).to_bits(),
                    "fused exp({x})"
                );
                assert_eq!(s[q].to_bits(), sigmoid_reference::<false>(0.7, x).to_bits());
                assert_eq!(sf[q].to_bits(), sigmoid_reference::<true>(0.7, x).to_bits());
            }
        }
    }

    /// The recipe written one value at a time, as the shader has it.
    fn exp_reference<const FUSED: bool>(x: f32) -> f32 {
        let x = x.clamp(-EXP_LIMIT, EXP_LIMIT);
        let k = madd::<FUSED>(x, LOG2_E, 0.5).floor();
        let r = madd::<FUSED>(k, -LN2_LO, madd::<FUSED>(k, -LN2_HI, x));
        let mut p = EXP_TAYLOR[0];
        for c in [
            EXP_TAYLOR[1],
            EXP_TAYLOR[2],
            EXP_TAYLOR[3],
            EXP_TAYLOR[4],
            1.0,
            1.0,
        ] {
            p = madd::<FUSED>(p, r, c);
        }
        let biased = (k + EXPONENT_MAGIC).to_bits() - MAGIC_BITS;
        opaque(p * f32::from_bits(biased << 23))
    }

    fn sigmoid_reference<const FUSED: bool>(gain: f32, v: f32) -> f32 {
        1.0 / (1.0 + exp_reference::<FUSED>(-opaque(gain * v)))
    }

    #[test]
    fn exp_clamps_instead_of_overflowing() {
        assert!(exp::<false>(1e30).is_finite());
        assert!(exp::<false>(-1e30) > 0.0);
        assert_eq!(exp::<false>(1e30), exp::<false>(87.0));
    }

    #[test]
    fn rcp_is_within_two_ulp_of_division_on_its_domain() {
        let mut worst = 0;
        for i in 0..100_000 {
            let d = 1.0 + (i as f32) * 37.7;
            worst = worst.max(ulp_gap(rcp(d), 1.0 / d));
        }
        assert!(worst <= 2, "worst gap {worst} ULP");
    }

    #[test]
    fn sigmoid_stays_in_unit_interval_when_saturated() {
        for v in [-1e6, -500.0, -50.0, 0.0, 50.0, 500.0, 1e6] {
            for s in [sigmoid::<false>(1.0, v), sigmoid::<true>(1.0, v)] {
                assert!((0.0..=1.0).contains(&s), "sigmoid({v}) = {s}");
            }
        }
        assert!((sigmoid::<false>(1.0, 0.0) - 0.5).abs() < 1e-7);
    }
}
