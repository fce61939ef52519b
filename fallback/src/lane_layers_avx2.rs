//! The simulation twins' layers in AVX2 intrinsics. In a twin each lane is one particle, so a
//! weight is a row of lanes (`weights[p][l]`: parameter p of lane l) like the activations, and a
//! layer is a loop over its neurons of lane-wise products. The portable text takes each of those
//! steps across all lanes through memory. Here a group of [`GROUP`] vectors of 8 lanes (one
//! neuron's at 64 lanes, two neurons' at 32) goes through the neurons' sums, thresholds and
//! sigmoids in registers, the group's exponentials [`GROUP`] chains in flight; a linear neuron
//! takes its row's vectors together likewise.
//!
//! Each lane's operations are the portable text's in its order: a neuron's sum starts at 0 and
//! adds w_i·a_i for i = 0, 1, … (a multiply, then an add: the twins' numerics are unfused), the
//! threshold is subtracted, and σ is `det_math::sigmoid_lanes` unfused, with the one exact
//! substitution listed in [`crate::det_math_avx2`] and −(λ·v) computed as (−λ)·v (round-to-nearest
//! is symmetric in sign). Neurons are independent, so the order in which they are taken changes
//! no bit. Rows are of 32 or 64 lanes (the twins' lane groups).

use std::arch::x86_64::{
    __m256, _mm256_add_ps, _mm256_div_ps, _mm256_loadu_ps, _mm256_mul_ps, _mm256_set1_ps,
    _mm256_setzero_ps, _mm256_storeu_ps, _mm256_sub_ps,
};

use crate::det_math_avx2::exp;
use crate::vector_unit::Avx2;

/// Lanes in a vector.
const WIDTH: usize = 8;
/// Vectors a group takes through a neuron's steps at once: eight chains of the exponential in
/// flight, as the evaluation's one-hidden-layer block (`one_hidden_avx2`).
const GROUP: usize = 8;

/// `Σ_i w_i·a_i` from 0 for each of `G` chains, chain g's weights from `rows[g]` and its
/// inputs from `inputs[g]` (8 lanes each; the next weight or input `N` lanes further on);
/// `n_in` inputs. Returns the sums, and each row pointer moved past its `n_in` weights (to the
/// neuron's θ, in a layer's rows).
///
/// # Safety
/// Those `n_in` rows exist for every pointer, and the caller is compiled for AVX2.
#[inline(always)]
unsafe fn sums<const N: usize, const G: usize>(
    rows: [*const f32; G],
    inputs: [*const f32; G],
    n_in: usize,
) -> ([__m256; G], [*const f32; G]) {
    // SAFETY: the caller is compiled for AVX2, and the rows read exist (this function's
    // contract); the pointers past them are not read here.
    unsafe {
        let mut net = [_mm256_setzero_ps(); G];
        for i in 0..n_in {
            for g in 0..G {
                let a = _mm256_loadu_ps(inputs[g].add(i * N));
                let w = _mm256_loadu_ps(rows[g].add(i * N));
                net[g] = _mm256_add_ps(net[g], _mm256_mul_ps(w, a));
            }
        }
        (net, rows.map(|row| row.wrapping_add(n_in * N)))
    }
}

/// `G` sigmoid chains `σ(λ(Σ_i w_i·a_i − θ))`, chain g of the neuron whose row starts at
/// `rows[g]` on the inputs at `inputs[g]`, stored at `out[g]` (8 lanes each).
///
/// # Safety
/// A neuron's row (`n_in` weights, then θ, `N` lanes apart) at each `rows[g]`, `n_in` rows of
/// inputs at each `inputs[g]`, 8 lanes at each `out[g]`, and a caller compiled for AVX2 and FMA.
#[inline(always)]
unsafe fn sigmoid_chains<const N: usize, const G: usize>(
    gain: f32,
    (rows, inputs, n_in): ([*const f32; G], [*const f32; G], usize),
    out: [*mut f32; G],
) {
    // SAFETY: the caller is compiled for AVX2 and FMA, and the rows read and written exist
    // (this function's contract).
    unsafe {
        let (mut z, thetas) = sums::<N, G>(rows, inputs, n_in);
        let minus_gain = _mm256_set1_ps(-gain);
        for (z, theta) in z.iter_mut().zip(thetas) {
            *z = _mm256_mul_ps(minus_gain, _mm256_sub_ps(*z, _mm256_loadu_ps(theta)));
        }
        let e = exp::<false, G>(z);
        let one = _mm256_set1_ps(1.0);
        for (e, out) in e.into_iter().zip(out) {
            _mm256_storeu_ps(out, _mm256_div_ps(one, _mm256_add_ps(one, e)));
        }
    }
}

/// A sigmoid layer of lanes, the twins' `hidden_layer`: `out[j] = σ(λ(Σ_i w_ji·input_i − θ_j))`,
/// neuron j's row in `weights[j·(n_in + 1)..]` (its n_in weights, then θ_j), on 32 or 64 lanes.
#[inline(always)]
pub fn sigmoid_layer<const N: usize>(
    proof: Avx2,
    gain: f32,
    weights: &[[f32; N]],
    inputs: &[[f32; N]],
    out: &mut [[f32; N]],
) {
    let _ = proof;
    // SAFETY: an `Avx2` exists only where the processor has AVX2 and FMA.
    unsafe { sigmoid_layer_detected(gain, weights, inputs, out) }
}

#[target_feature(enable = "avx2,fma")]
#[inline]
fn sigmoid_layer_detected<const N: usize>(
    gain: f32,
    weights: &[[f32; N]],
    inputs: &[[f32; N]],
    out: &mut [[f32; N]],
) {
    let (n_in, n_out) = (inputs.len(), out.len());
    assert!((N == 32 || N == 64) && weights.len() >= n_out * (n_in + 1));
    let layer = (
        weights.as_ptr().cast::<f32>(),
        inputs.as_ptr().cast::<f32>(),
        out.as_mut_ptr().cast::<f32>(),
    );
    // A group is GROUP / V whole neurons (V = N / 8 vectors a neuron); an odd last neuron of
    // 32 lanes is a group of 4.
    let per_group = GROUP / (N / WIDTH);
    let mut j = 0;
    while j < n_out {
        // SAFETY: neurons j … j + per_group − 1 (or up to n_out − 1 in the smaller group) have
        // their rows in `weights` and `out` (asserted above), and this function has AVX2 and
        // FMA.
        unsafe {
            if n_out - j >= per_group {
                neuron_group::<N, GROUP>(gain, layer, n_in, j);
            } else {
                neuron_group::<N, 4>(gain, layer, n_in, j);
            }
        }
        j += per_group;
    }
}

/// The `G` chains from neuron `j` of a layer (its weights, inputs and outputs): chain c is
/// vector c mod V of neuron j + c / V (V = N / 8 vectors a neuron).
///
/// # Safety
/// Those neurons have their rows in the layer's weights (`n_in` + 1 each) and outputs, `n_in`
/// rows of inputs exist, and the caller is compiled for AVX2 and FMA.
#[inline(always)]
unsafe fn neuron_group<const N: usize, const G: usize>(
    gain: f32,
    (w, a, o): (*const f32, *const f32, *mut f32),
    n_in: usize,
    j: usize,
) {
    let (vectors, stride) = (N / WIDTH, (n_in + 1) * N);
    let chain = |c: usize| (j + c / vectors, (c % vectors) * WIDTH);
    // SAFETY: this function's contract; each chain's 8 lanes lie in its neuron's N.
    unsafe {
        let rows = std::array::from_fn(|c| {
            let (k, lane) = chain(c);
            w.add(k * stride + lane)
        });
        let inputs = std::array::from_fn(|c| a.add(chain(c).1));
        let outs = std::array::from_fn(|c| {
            let (k, lane) = chain(c);
            o.add(k * N + lane)
        });
        sigmoid_chains::<N, G>(gain, (rows, inputs, n_in), outs);
    }
}

/// A linear layer of lanes: `out[k] = Σ_j w_kj·input_j − θ_k`, rows as in [`sigmoid_layer`].
#[inline(always)]
pub fn linear_layer<const N: usize>(
    proof: Avx2,
    weights: &[[f32; N]],
    inputs: &[[f32; N]],
    out: &mut [[f32; N]],
) {
    let _ = proof;
    // SAFETY: an `Avx2` exists only where the processor has AVX2 and FMA.
    unsafe { linear_layer_detected(weights, inputs, out) }
}

#[target_feature(enable = "avx2")]
#[inline]
fn linear_layer_detected<const N: usize>(
    weights: &[[f32; N]],
    inputs: &[[f32; N]],
    out: &mut [[f32; N]],
) {
    let (n_in, n_out) = (inputs.len(), out.len());
    let stride = (n_in + 1) * N;
    assert!((N == 32 || N == 64) && weights.len() >= n_out * (n_in + 1));
    let (w, a) = (
        weights.as_ptr().cast::<f32>(),
        inputs.as_ptr().cast::<f32>(),
    );
    let o = out.as_mut_ptr().cast::<f32>();
    for k in 0..n_out {
        // SAFETY: neuron k < n_out has its row in `weights` (asserted above) and in `out`,
        // and this function has AVX2.
        unsafe {
            let row = w.add(k * stride);
            let o = o.add(k * N);
            if N == 64 {
                linear_neuron::<N, 8>((row, a, n_in), o)
            } else {
                linear_neuron::<N, 4>((row, a, n_in), o)
            }
        }
    }
}

/// A linear neuron over a row of `N` = 8V lanes, its V vectors together:
/// `out = Σ_i w_i·a_i − θ`.
///
/// # Safety
/// The neuron's row at `row` (`n_in` weights, then θ, rows of `N` lanes), `n_in` rows at
/// `inputs`, a row at `out`, `N` = 8V, and a caller compiled for AVX2.
#[inline(always)]
unsafe fn linear_neuron<const N: usize, const V: usize>(
    (row, inputs, n_in): (*const f32, *const f32, usize),
    out: *mut f32,
) {
    // SAFETY: this function's contract.
    unsafe {
        let vectors = |p: *const f32| std::array::from_fn(|q| p.add(q * WIDTH));
        let (net, thetas) = sums::<N, V>(vectors(row), vectors(inputs), n_in);
        for (q, (net, theta)) in net.into_iter().zip(thetas).enumerate() {
            let v = _mm256_sub_ps(net, _mm256_loadu_ps(theta));
            _mm256_storeu_ps(out.add(q * WIDTH), v);
        }
    }
}

/// The state-space twin's output of a linear part plus a network's linear output neuron:
/// `Σ_i m_i·x_i + (Σ_j w_j·h_j − θ)`, each sum from 0 (`w` holds the neuron's weights, then θ).
#[inline(always)]
pub fn linear_plus_net<const N: usize>(
    proof: Avx2,
    (m, x): (&[[f32; N]], &[[f32; N]]),
    (w, h): (&[[f32; N]], &[[f32; N]]),
) -> [f32; N] {
    let _ = proof;
    // SAFETY: an `Avx2` exists only where the processor has AVX2 and FMA.
    unsafe { linear_plus_net_detected((m, x), (w, h)) }
}

#[target_feature(enable = "avx2")]
#[inline]
fn linear_plus_net_detected<const N: usize>(
    (m, x): (&[[f32; N]], &[[f32; N]]),
    (w, h): (&[[f32; N]], &[[f32; N]]),
) -> [f32; N] {
    assert!((N == 32 || N == 64) && m.len() >= x.len() && w.len() > h.len());
    let mut out = [0.0f32; N];
    let m = (m.as_ptr().cast::<f32>(), x.as_ptr().cast::<f32>(), x.len());
    let w = (w.as_ptr().cast::<f32>(), h.as_ptr().cast::<f32>(), h.len());
    let o = out.as_mut_ptr();
    // SAFETY: `m` has a row for each of x's, `w` one for each of h's and θ after them
    // (asserted above), and this function has AVX2.
    unsafe {
        if N == 64 {
            linear_plus_neuron::<N, 8>(m, w, o)
        } else {
            linear_plus_neuron::<N, 4>(m, w, o)
        }
    }
    out
}

/// [`linear_plus_net`] over a row of `N` = 8V lanes, its V vectors together.
///
/// # Safety
/// As [`linear_neuron`], for both sums.
#[inline(always)]
unsafe fn linear_plus_neuron<const N: usize, const V: usize>(
    (m, x, nx): (*const f32, *const f32, usize),
    (w, h, nh): (*const f32, *const f32, usize),
    out: *mut f32,
) {
    // SAFETY: this function's contract.
    unsafe {
        let vectors = |p: *const f32| std::array::from_fn(|q| p.add(q * WIDTH));
        let (acc, _) = sums::<N, V>(vectors(m), vectors(x), nx);
        let (net, thetas) = sums::<N, V>(vectors(w), vectors(h), nh);
        for (q, (acc, (net, theta))) in acc.into_iter().zip(net.into_iter().zip(thetas)).enumerate()
        {
            let net = _mm256_sub_ps(net, _mm256_loadu_ps(theta));
            _mm256_storeu_ps(out.add(q * WIDTH), _mm256_add_ps(acc, net));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::det_math::sigmoid_lanes;
    use crate::vector_unit::{available, Unit};

    fn proof() -> Option<Avx2> {
        let proof = available().into_iter().find_map(|u| match u {
            Unit::Avx2(p) => Some(p),
            Unit::Avx512(p) => Some(p.avx2()),
            Unit::Scalar => None,
        });
        if proof.is_none() {
            eprintln!("NOT TESTED here: the AVX2 lane layers (this processor has no AVX2)");
        }
        proof
    }

    /// Rows of lanes: a sweep through both signs, with the kinds of value a diverging particle
    /// reaches mixed in (around exp's ±87 clamp, zeros of both signs, subnormals, infinities,
    /// NaN), so saturated, held and non-number lanes are all compared.
    fn rows<const N: usize>(count: usize, seed: usize) -> Vec<[f32; N]> {
        const SPECIAL: [f32; 12] = [
            0.0,
            -0.0,
            86.99,
            87.01,
            -87.01,
            1e-40,
            -1e-40,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::MAX,
            -3.0e38,
        ];
        (0..count)
            .map(|p| {
                std::array::from_fn(|l| {
                    let k = (p * 131 + l * 17 + seed * 7) % 97;
                    if k < SPECIAL.len() && (p + l) % 5 == 0 {
                        SPECIAL[k]
                    } else {
                        ((p * N + l + seed) as f32 * 0.731).sin() * 9.0
                    }
                })
            })
            .collect()
    }

    fn same_bits<const N: usize>(got: &[[f32; N]], want: &[[f32; N]], what: &str) {
        for (k, (g, w)) in got.iter().zip(want).enumerate() {
            for l in 0..N {
                assert!(
                    g[l].to_bits() == w[l].to_bits() || (g[l].is_nan() && w[l].is_nan()),
                    "{what}: row {k}, lane {l}: {} against the portable {}",
                    g[l],
                    w[l]
                );
            }
        }
    }

    /// The portable text of a layer: each neuron's sum from 0, its threshold subtracted.
    fn portable_nets<const N: usize>(
        w: &[[f32; N]],
        x: &[[f32; N]],
        n_out: usize,
    ) -> Vec<[f32; N]> {
        let n_in = x.len();
        (0..n_out)
            .map(|j| {
                let row = &w[j * (n_in + 1)..(j + 1) * (n_in + 1)];
                let mut net = [0.0f32; N];
                for (wi, a) in row[..n_in].iter().zip(x) {
                    for q in 0..N {
                        net[q] += wi[q] * a[q];
                    }
                }
                std::array::from_fn(|q| net[q] - row[n_in][q])
            })
            .collect()
    }

    fn sigmoid_layer_matches<const N: usize>(proof: Avx2) {
        for (n_in, n_out) in [
            (1, 1),
            (3, 2),
            (4, 3),
            (6, 5),
            (2, 8),
            (3, 10),
            (7, 11),
            (4, 20),
        ] {
            for gain in [1.0, 1.7, -0.3] {
                let w = rows::<N>(n_out * (n_in + 1), n_in);
                let x = rows::<N>(n_in, n_out);
                let mut want = portable_nets(&w, &x, n_out);
                for o in &mut want {
                    sigmoid_lanes::<false, N>(gain, o);
                }
                let mut got = vec![[0.0f32; N]; n_out];
                sigmoid_layer(proof, gain, &w, &x, &mut got);
                same_bits(
                    &got,
                    &want,
                    &format!("{N} lanes, {n_in}-{n_out}, λ = {gain}"),
                );
            }
        }
    }

    #[test]
    fn a_sigmoid_layer_has_the_portable_bits_for_every_neuron_count() {
        let Some(proof) = proof() else { return };
        sigmoid_layer_matches::<32>(proof);
        sigmoid_layer_matches::<64>(proof);
    }

    fn linear_layers_match<const N: usize>(proof: Avx2) {
        for (n_in, n_out) in [(1, 1), (3, 1), (10, 2), (20, 3)] {
            let w = rows::<N>(n_out * (n_in + 1), n_in + 1);
            let x = rows::<N>(n_in, n_out + 2);
            let mut got = vec![[0.0f32; N]; n_out];
            linear_layer(proof, &w, &x, &mut got);
            same_bits(
                &got,
                &portable_nets(&w, &x, n_out),
                &format!("linear {n_in}-{n_out}"),
            );
            // A linear part beside the neuron: Σ m·x from 0, plus the neuron's output.
            let m = rows::<N>(3, n_in + 5);
            let s = rows::<N>(3, n_in + 6);
            let net = &portable_nets(&w[..n_in + 1], &x, 1)[0];
            let mut lin = [0.0f32; N];
            for (mi, si) in m.iter().zip(&s) {
                for q in 0..N {
                    lin[q] += mi[q] * si[q];
                }
            }
            let want: [f32; N] = std::array::from_fn(|q| lin[q] + net[q]);
            let got = linear_plus_net(proof, (&m, &s), (&w[..n_in + 1], &x));
            same_bits(
                &[got],
                &[want],
                &format!("linear part plus net, {n_in} inputs"),
            );
        }
    }

    #[test]
    fn the_linear_layers_have_the_portable_bits() {
        let Some(proof) = proof() else { return };
        linear_layers_match::<32>(proof);
        linear_layers_match::<64>(proof);
    }
}
