//! The canonical fixed-order sum shared by every backend (`numerics.md` §3.5).
//!
//! Sample s contributes to lane s mod [`LANES`]; each lane sums its samples in increasing order;
//! the lanes are then combined by a tree of pairs (t, t + s) with s halving from LANES/2 to 1.
//! A GPU workgroup of LANES invocations does exactly this in shared memory, so both sides add the
//! same numbers in the same order and agree bit for bit.

/// Lanes of the canonical reduction; also the workgroup size of `shaders/mlp_eval.wgsl`.
pub const LANES: usize = 64;

/// Tree-sum of the lane partials, pairs (t, t + s), s = LANES/2, …, 1.
#[inline(always)]
pub fn tree_sum(partial: &mut [f32; LANES]) -> f32 {
    let mut stride = LANES / 2;
    while stride > 0 {
        for t in 0..stride {
            partial[t] += partial[t + stride];
        }
        stride /= 2;
    }
    partial[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tree_sum_of_integers_is_exact() {
        let mut p = [0.0; LANES];
        for (i, v) in p.iter_mut().enumerate() {
            *v = i as f32;
        }
        assert_eq!(tree_sum(&mut p), (LANES * (LANES - 1) / 2) as f32);
    }
}
