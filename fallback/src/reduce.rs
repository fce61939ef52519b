//! The canonical fixed-order sum shared by every backend (docs/numerics.md, "Sums in one order").
//!
//! The samples are cut into segments of [`SEGMENT`] consecutive samples. Within a segment,
//! sample s contributes to lane s mod [`LANES`]; each lane sums its samples in increasing order;
//! the lanes are then combined by a tree of pairs (t, t + s) with s halving from LANES/2 to 1.
//! The segment sums are added in increasing order, starting from 0. A GPU workgroup of LANES
//! invocations does one segment exactly this way in shared memory, so every kernel shape (one
//! workgroup per particle looping over the segments, one workgroup per particle and segment, one
//! invocation per particle with a private copy of the lanes) adds the same numbers in the same
//! order and all agree with the CPU bit for bit. A data set of at most SEGMENT samples (every
//! recording of the papers) is one segment: the plain lanes-and-tree sum.

/// Lanes of the canonical reduction; also the workgroup size of `shaders/mlp_eval.wgsl`.
pub const LANES: usize = 64;

/// One row of a block of samples: a quantity for [`LANES`] consecutive samples (the evaluation
/// twins' unit, shared by the portable text and the vector-unit spellings).
pub type Row = [f32; LANES];

/// Blocks of LANES samples in one segment.
pub const SEGMENT_BLOCKS: usize = 16;

/// Samples in one segment: the most one workgroup sums before its partial is final, hence the
/// unit by which the GPU splits a large data set over several workgroups.
pub const SEGMENT: usize = LANES * SEGMENT_BLOCKS;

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

/// The canonical sum, fed one block of LANES samples at a time.
#[derive(Clone, Debug)]
pub struct SegmentedSum {
    lanes: [f32; LANES],
    blocks: usize,
    total: f32,
}

impl Default for SegmentedSum {
    fn default() -> Self {
        Self::new()
    }
}

impl SegmentedSum {
    /// An empty sum.
    #[inline(always)]
    pub fn new() -> Self {
        Self {
            lanes: [0.0; LANES],
            blocks: 0,
            total: 0.0,
        }
    }

    /// The lane partials of the current segment, to add a block's terms to.
    #[inline(always)]
    pub fn lanes(&mut self) -> &mut [f32; LANES] {
        &mut self.lanes
    }

    /// Ends a block; after [`SEGMENT_BLOCKS`] of them the segment's tree sum joins the total.
    #[inline(always)]
    pub fn end_block(&mut self) {
        self.blocks += 1;
        if self.blocks == SEGMENT_BLOCKS {
            self.close_segment();
        }
    }

    #[inline(always)]
    fn close_segment(&mut self) {
        self.total += tree_sum(&mut self.lanes);
        self.lanes = [0.0; LANES];
        self.blocks = 0;
    }

    /// The sum of everything added.
    #[inline(always)]
    pub fn finish(mut self) -> f32 {
        if self.blocks > 0 {
            self.close_segment();
        }
        self.total
    }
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

    /// The order, spelled out for 2.5 segments of terms whose sum depends on the order.
    #[test]
    fn segmented_sum_adds_segment_trees_in_order() {
        let blocks = 2 * SEGMENT_BLOCKS + SEGMENT_BLOCKS / 2;
        let term = |s: usize| 1.0 + (s as f32) * 1e-3 + if s.is_multiple_of(7) { 3e4 } else { 0.0 };
        let mut sum = SegmentedSum::new();
        for b in 0..blocks {
            for (t, lane) in sum.lanes().iter_mut().enumerate() {
                *lane += term(b * LANES + t);
            }
            sum.end_block();
        }
        let mut expected = 0.0f32;
        for seg in 0..3 {
            let mut lanes = [0.0f32; LANES];
            let first = seg * SEGMENT;
            let last = (first + SEGMENT).min(blocks * LANES);
            for s in first..last {
                lanes[s % LANES] += term(s);
            }
            expected += tree_sum(&mut lanes);
        }
        assert_eq!(sum.finish().to_bits(), expected.to_bits());
    }

    #[test]
    fn one_segment_is_the_plain_tree_sum() {
        let mut sum = SegmentedSum::new();
        let mut lanes = [0.0f32; LANES];
        for (t, lane) in sum.lanes().iter_mut().enumerate() {
            *lane = 0.1 * t as f32;
            lanes[t] = *lane;
        }
        sum.end_block();
        assert_eq!(sum.finish().to_bits(), tree_sum(&mut lanes).to_bits());
    }
}
