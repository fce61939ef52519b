//! Kernel shapes of the network evaluation, chosen by the size of the job. Every shape adds the
//! same numbers in the same order (the canonical sum of `fallback/src/reduce.rs`), so the choice
//! changes speed, never bits: a swarm evaluated alone or inside a large batch gets the same E_T.

use serde::Serialize;

use crate::error::ConfigError;
use psonn_fallback::reduce::{LANES, SEGMENT};

/// How `mlp_eval.wgsl` spreads a swarm's evaluation over the device.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EvalShape {
    /// One workgroup of 64 invocations per particle, samples strided over the lanes, a shared
    /// memory tree: the general shape, tens to tens of thousands of particles.
    WorkgroupPerParticle,
    /// One invocation per particle looping over the samples (broadcast sample reads, no
    /// barriers): very large swarms, where one invocation each already fills the device.
    ThreadPerParticle,
    /// One workgroup per (particle, segment of 1024 samples), then one invocation per particle
    /// adding the segment sums: few particles on a large data set.
    SplitSamples,
    /// One workgroup per particle, the samples in turn, each layer's neurons spread over the 64
    /// lanes, activations in workgroup memory: nets with a layer wider than 64, whatever their
    /// size (the other shapes keep a sample's activations in private arrays of 64).
    Wide,
}

/// From this many particles (all swarms of a batch together) the evaluation is one invocation per
/// particle: 65,536 invocations are a few per core of a large GPU, while a workgroup each would
/// leave most lanes idle on short data sets (120 samples: 2 per lane). Not yet tuned on hardware:
/// `psonn bench --gpu-kernel` measures each shape so this can be set from data.
pub const THREAD_SHAPE_MIN_PARTICLES: usize = 65_536;

/// Below this many particles a data set of more than one segment is split over workgroups, so a
/// small swarm still gives the device thousands of workgroups. Not yet tuned on hardware either.
pub const SPLIT_SHAPE_MAX_PARTICLES: usize = 2_048;

impl EvalShape {
    /// Every shape, for tests and benches.
    pub const ALL: [EvalShape; 4] = [
        EvalShape::WorkgroupPerParticle,
        EvalShape::ThreadPerParticle,
        EvalShape::SplitSamples,
        EvalShape::Wide,
    ];

    /// Parses a `--gpu-kernel` value: `auto` (by size) or a shape's name.
    pub fn parse(text: &str) -> Result<Option<Self>, ConfigError> {
        match text {
            "auto" => Ok(None),
            "workgroup" => Ok(Some(Self::WorkgroupPerParticle)),
            "thread" => Ok(Some(Self::ThreadPerParticle)),
            "split" => Ok(Some(Self::SplitSamples)),
            "wide" => Ok(Some(Self::Wide)),
            other => Err(ConfigError::new(
                "gpu-kernel",
                format!("expected auto, workgroup, thread, split or wide, got '{other}'"),
            )),
        }
    }

    /// The short name `--gpu-kernel` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::WorkgroupPerParticle => "workgroup",
            Self::ThreadPerParticle => "thread",
            Self::SplitSamples => "split",
            Self::Wide => "wide",
        }
    }

    /// The shape for `particles` particles on `samples` samples.
    pub fn by_size(particles: usize, samples: usize) -> Self {
        if particles >= THREAD_SHAPE_MIN_PARTICLES {
            Self::ThreadPerParticle
        } else if samples > SEGMENT && particles < SPLIT_SHAPE_MAX_PARTICLES {
            Self::SplitSamples
        } else {
            Self::WorkgroupPerParticle
        }
    }

    /// Loop iterations (entries counted as iterations) of the busiest invocation, for a forward
    /// pass of `per_sample` in one invocation, or `wide_per_sample` with the neurons over the
    /// lanes (the CPU drivers' loop cap, see `GpuBackend::loop_budget`), with a margin of 1/64
    /// for what the per-sample fit leaves out.
    pub fn loop_iterations(self, samples: usize, per_sample: usize, wide_per_sample: usize) -> u64 {
        let segments = samples.div_ceil(SEGMENT).max(1);
        // A tree: its stride loop, entered once; the private one also loops over each stride.
        let tree = 2 * LANES.trailing_zeros() as usize + 1;
        let iterations = match self {
            Self::WorkgroupPerParticle => {
                samples.div_ceil(LANES) * per_sample + segments * (tree + 4)
            }
            Self::ThreadPerParticle => samples * per_sample + segments * (LANES + 2 * tree + 4),
            Self::SplitSamples => samples.min(SEGMENT).div_ceil(LANES) * per_sample + tree + 4,
            Self::Wide => samples * wide_per_sample + segments * (tree + 4),
        };
        (iterations + iterations / 64) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_swarm_takes_a_workgroup_per_particle() {
        assert_eq!(EvalShape::by_size(45, 60), EvalShape::WorkgroupPerParticle);
    }

    #[test]
    fn a_million_particles_take_a_thread_each() {
        assert_eq!(
            EvalShape::by_size(1_000_000, 120),
            EvalShape::ThreadPerParticle
        );
    }

    #[test]
    fn a_small_swarm_on_a_large_data_set_splits_the_samples() {
        assert_eq!(EvalShape::by_size(45, 100_000), EvalShape::SplitSamples);
        assert_eq!(
            EvalShape::by_size(45, SEGMENT),
            EvalShape::WorkgroupPerParticle
        );
    }

    #[test]
    fn a_split_invocation_loops_over_one_segment_whatever_the_data_size() {
        let split = |samples| EvalShape::SplitSamples.loop_iterations(samples, 100, 30);
        assert_eq!(split(100_000), split(SEGMENT));
        let workgroup = |samples| EvalShape::WorkgroupPerParticle.loop_iterations(samples, 100, 30);
        assert!(workgroup(100_000) > 90 * workgroup(SEGMENT));
    }

    #[test]
    fn one_invocation_per_particle_loops_over_every_sample() {
        let thread = EvalShape::ThreadPerParticle.loop_iterations(640, 100, 30);
        let workgroup = EvalShape::WorkgroupPerParticle.loop_iterations(640, 100, 30);
        assert!(
            thread >= 640 * 100 && thread > 60 * workgroup,
            "{thread} vs {workgroup}"
        );
    }

    #[test]
    fn names_parse_back() {
        for shape in EvalShape::ALL {
            assert_eq!(EvalShape::parse(shape.name()).unwrap(), Some(shape));
        }
        assert_eq!(EvalShape::parse("auto").unwrap(), None);
        assert!(EvalShape::parse("warp")
            .unwrap_err()
            .to_string()
            .contains("warp"));
    }
}
