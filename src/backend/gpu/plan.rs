//! The plan of a batch of resident swarms, before any device memory: the swarms' layout end to
//! end, the chunks of whole particles that fit one storage binding, the blocks of the two-level
//! global-best reduction, the uniforms' contents and the dispatch grids. Pure arithmetic on the
//! swarms' settings and the device's limits, so it is tested without a device.

use psonn_fallback::{Norm, SwarmParams, Topology, UpdateRule, Walls};

use super::buffers::grid;
use super::uniforms::{BestsParams, SwarmsUniform, UpdateParams, MAX_SWARMS};
use crate::error::BackendError;

/// Iterations per submission; also the size of the history and inertia rings.
pub const HISTORY_SLOTS: u32 = 256;

/// Lanes of the global-best reduction's workgroup (`REDUCE_LANES` of `pso_bests.wgsl`).
pub const GBEST_LANES: usize = 256;

/// Particles one workgroup of the global-best reduction takes (256 lanes × 16); a larger swarm
/// reduces in two levels, so no single workgroup walks a million particles.
pub const GBEST_BLOCK: usize = GBEST_LANES * 16;

/// The topology codes of `pso_bests.wgsl` (`TOPOLOGY_*`; global is 0).
pub const TOPOLOGY_GLOBAL: u32 = 0;
/// A ring of `radius` neighbours a side.
pub const TOPOLOGY_RING: u32 = 1;
/// The von Neumann grid.
pub const TOPOLOGY_VON_NEUMANN: u32 = 2;
/// Random informants.
pub const TOPOLOGY_RANDOM: u32 = 3;
/// A dynamic multi-swarm.
pub const TOPOLOGY_DMS: u32 = 4;
/// The k nearest particles.
pub const TOPOLOGY_NEAREST: u32 = 5;

/// The walls' codes of `pso_update.wgsl` (`WALLS_*`): absorbing.
pub const WALLS_ABSORB: u32 = 0;
/// Clamping (the velocity kept).
pub const WALLS_CLAMP: u32 = 1;
/// Periodic.
pub const WALLS_PERIODIC: u32 = 2;

/// What the plan needs to know of the device.
#[derive(Clone, Debug, PartialEq)]
pub struct DeviceLimits {
    /// The adapter's name, for refusals.
    pub adapter: String,
    /// Largest storage binding, in bytes.
    pub max_binding: u64,
    /// Most workgroups per grid dimension.
    pub max_workgroups: u32,
}

impl DeviceLimits {
    /// Refuses `bytes` of `what` past one storage binding.
    pub fn fits(&self, what: &str, bytes: u64) -> Result<(), BackendError> {
        if bytes > self.max_binding {
            return Err(BackendError::TooLarge {
                what: format!("{what} (one GPU storage binding on {})", self.adapter),
                needed: bytes,
                available: self.max_binding,
            });
        }
        Ok(())
    }
}

/// A batch laid out for the device.
#[derive(Clone, Debug, PartialEq)]
pub struct BatchPlan {
    /// The shared settings (of the first swarm; seeds and sizes are per swarm).
    pub params: SwarmParams,
    /// Parameters of one particle.
    pub dims: usize,
    /// Particles of each swarm.
    pub sizes: Vec<usize>,
    /// First particle of each swarm.
    pub firsts: Vec<usize>,
    /// Particles of the whole batch.
    pub total: usize,
    /// Most particles of one chunk.
    pub per_chunk: usize,
    /// Each swarm's global-best rows are gathered apart (the batch has several chunks).
    pub gathered: bool,
    /// Blocks of the two-level reduction: (swarm, first index, particles, 0).
    pub block_table: Vec<[u32; 4]>,
    /// Each swarm's (first block, blocks).
    pub swarm_blocks: Vec<[u32; 2]>,
    /// Some swarm reduces in two levels.
    pub blocked: bool,
    /// Swarm of each particle of the batch.
    pub swarm_of: Vec<u32>,
    /// Most workgroups per grid dimension.
    pub max_workgroups: u32,
}

/// True when two swarms can share a batch: all settings equal but seed and size.
fn compatible(a: &SwarmParams, b: &SwarmParams) -> bool {
    SwarmParams {
        seed: 0,
        particles: 0,
        ..a.clone()
    } == SwarmParams {
        seed: 0,
        particles: 0,
        ..b.clone()
    }
}

impl BatchPlan {
    /// Plans swarms of `params`, `dims` parameters a particle, each particle needing at most
    /// `scratch_bytes` of evaluation scratch besides its position row; refuses what the device
    /// cannot hold before any allocation.
    pub fn new(
        params: &[SwarmParams],
        dims: usize,
        scratch_bytes: u64,
        limits: &DeviceLimits,
    ) -> Result<Self, BackendError> {
        let first = params
            .first()
            .ok_or_else(|| BackendError::Internal("an empty batch".into()))?;
        if params.len() > MAX_SWARMS {
            return Err(BackendError::Internal(format!(
                "{} swarms in one batch; at most {MAX_SWARMS}",
                params.len()
            )));
        }
        if let Some(p) = params.iter().find(|p| !compatible(first, p)) {
            return Err(BackendError::Internal(format!("swarms of one batch must share every setting but seed and size: {p:?} vs {first:?}")));
        }
        let sizes: Vec<usize> = params.iter().map(|p| p.particles).collect();
        let firsts: Vec<usize> = sizes
            .iter()
            .scan(0, |acc, &n| {
                let f = *acc;
                *acc += n;
                Some(f)
            })
            .collect();
        let total: usize = sizes.iter().sum();
        let row_bytes = (dims * 4) as u64;
        limits.fits("one particle's position", row_bytes)?;
        // A chunk's largest array per particle: its position row, or the evaluation's scratch.
        let per_chunk = ((limits.max_binding / row_bytes.max(scratch_bytes)) as usize).max(1);
        let local =
            !matches!(first.topology, Topology::Global) || !matches!(first.update, UpdateRule::Pso);
        if total > per_chunk && local {
            return Err(BackendError::TooLarge {
                what: format!(
                    "the swarms' positions with a local topology, the competitive rule or comprehensive learning, whose neighbours, opponents or exemplars are read across the whole swarm (one GPU storage binding on {}; global-best PSO is cut into chunks)",
                    limits.adapter
                ),
                needed: total as u64 * row_bytes,
                available: limits.max_binding,
            });
        }
        limits.fits("the swarms' fitness values", (total * 4) as u64)?;
        let mut block_table: Vec<[u32; 4]> = Vec::new();
        let mut swarm_blocks: Vec<[u32; 2]> = Vec::new();
        for (k, &n) in sizes.iter().enumerate() {
            let first_block = block_table.len() as u32;
            for start in (0..n).step_by(GBEST_BLOCK) {
                let count = GBEST_BLOCK.min(n - start);
                block_table.push([k as u32, start as u32, count as u32, 0]);
            }
            swarm_blocks.push([first_block, block_table.len() as u32 - first_block]);
        }
        let swarm_of = sizes
            .iter()
            .enumerate()
            .flat_map(|(k, &n)| std::iter::repeat_n(k as u32, n))
            .collect();
        Ok(Self {
            params: first.clone(),
            dims,
            blocked: sizes.iter().any(|&n| n > GBEST_BLOCK),
            gathered: total > per_chunk,
            sizes,
            firsts,
            total,
            per_chunk,
            block_table,
            swarm_blocks,
            swarm_of,
            max_workgroups: limits.max_workgroups,
        })
    }

    /// The chunks as (first particle, particles).
    pub fn chunks(&self) -> Vec<(usize, usize)> {
        (0..self.total)
            .step_by(self.per_chunk)
            .map(|start| (start, self.per_chunk.min(self.total - start)))
            .collect()
    }

    /// The `Swarms` uniform: per swarm (first particle, particles, seed low, seed high).
    pub fn swarms_uniform(&self, params: &[SwarmParams]) -> SwarmsUniform {
        let mut info = SwarmsUniform {
            info: [[0; 4]; MAX_SWARMS],
        };
        for (k, p) in params.iter().enumerate() {
            info.info[k] = [
                self.firsts[k] as u32,
                self.sizes[k] as u32,
                p.seed as u32,
                (p.seed >> 32) as u32,
            ];
        }
        info
    }

    /// The bests kernels' uniform for `particles` particles from `first_particle`; `advance`:
    /// whether the reduction ends an iteration (1) or scores the initial swarm (0).
    pub fn bests_params(
        &self,
        first_particle: usize,
        particles: usize,
        advance: u32,
    ) -> BestsParams {
        let p = &self.params;
        // The shader's topology code (pso_bests.wgsl's TOPOLOGY_*) with its parameters.
        let (topology, radius, (group, regroup), (neighbours, manhattan)) = match p.topology {
            Topology::Global => (TOPOLOGY_GLOBAL, 0, (0, 0), (0, 0)),
            Topology::Ring { radius } => (TOPOLOGY_RING, radius, (0, 0), (0, 0)),
            Topology::VonNeumann => (TOPOLOGY_VON_NEUMANN, 0, (0, 0), (0, 0)),
            Topology::Random => (TOPOLOGY_RANDOM, 0, (0, 0), (0, 0)),
            Topology::DynamicMultiSwarm { group, regroup } => {
                (TOPOLOGY_DMS, 0, (group, regroup), (0, 0))
            }
            Topology::Nearest { k, norm } => (
                TOPOLOGY_NEAREST,
                0,
                (0, 0),
                (k, matches!(norm, Norm::Manhattan) as u32),
            ),
        };
        BestsParams {
            particles: particles as u32,
            dims: self.dims as u32,
            total_iterations: p.iterations,
            history_slots: HISTORY_SLOTS,
            radius,
            has_target: p.target_fitness.is_some() as u32,
            target_fitness: p.target_fitness.unwrap_or(0.0),
            swarms: self.sizes.len() as u32,
            first_particle: first_particle as u32,
            advance,
            blocked: self.blocked as u32,
            blocks: self.block_table.len() as u32,
            topology,
            group,
            regroup,
            competitive: matches!(p.update, UpdateRule::Competitive { .. }) as u32,
            neighbours,
            manhattan,
            zero: 0,
            refresh_gap: p.update.refresh_gap().unwrap_or(0),
        }
    }

    /// The update kernel's uniform for the chunk of `particles` particles from `first_particle`.
    pub fn update_params(&self, first_particle: usize, particles: usize) -> UpdateParams {
        let p = &self.params;
        UpdateParams {
            particles: particles as u32,
            dims: self.dims as u32,
            pairs: self.dims.div_ceil(2) as u32,
            global_topology: matches!(p.topology, Topology::Global) as u32,
            first_particle: first_particle as u32,
            gathered: self.gathered as u32,
            zero: 0,
            inertia_slots: HISTORY_SLOTS,
            c1: p.c1,
            c2: p.social_acceleration(),
            v_max: p.v_max,
            x_min: p.x_min,
            x_max: p.x_max,
            competitive: matches!(p.update, UpdateRule::Competitive { .. }) as u32,
            phi: match p.update {
                UpdateRule::Competitive { phi } => phi,
                UpdateRule::Pso | UpdateRule::ComprehensiveLearning { .. } => 0.0,
            },
            walls: match p.walls {
                Walls::Absorb => WALLS_ABSORB,
                Walls::Clamp => WALLS_CLAMP,
                Walls::Periodic => WALLS_PERIODIC,
            },
            inv_width: Walls::inverse_width(p.x_min, p.x_max),
            learning: p.update.refresh_gap().is_some() as u32,
            pad1: 0,
            pad2: 0,
        }
    }

    /// A grid of `invocations` invocations in workgroups of 64.
    pub fn grid_of(&self, invocations: usize) -> (u32, u32) {
        grid((invocations as u32).div_ceil(64), self.max_workgroups)
    }

    /// A grid of `groups` workgroups.
    pub fn grid_of_groups(&self, groups: usize) -> (u32, u32) {
        grid(groups as u32, self.max_workgroups)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(max_binding: u64) -> DeviceLimits {
        DeviceLimits {
            adapter: "test".into(),
            max_binding,
            max_workgroups: 65_535,
        }
    }

    fn swarm(particles: usize, seed: u64, topology: Topology) -> SwarmParams {
        SwarmParams {
            particles,
            iterations: 100,
            seed,
            inertia: psonn_fallback::Inertia::Linear {
                start: 0.9,
                end: 0.4,
            },
            c1: 2.0,
            c2: 2.0,
            v_max: 0.5,
            x_min: f32::NEG_INFINITY,
            x_max: f32::INFINITY,
            walls: Walls::Absorb,
            init_min: -1.0,
            init_velocity: (0.0, 0.0),
            init_max: 1.0,
            topology,
            update: UpdateRule::Pso,
            target_fitness: None,
        }
    }

    #[test]
    fn swarms_lie_end_to_end_and_chunks_hold_whole_particles() {
        let params = [
            swarm(5, 1, Topology::Global),
            swarm(12, 2, Topology::Global),
        ];
        // 102 parameters a particle, bindings of 7 particles.
        let plan = BatchPlan::new(&params, 102, 0, &limits(7 * 102 * 4 + 4)).unwrap();
        assert_eq!(plan.firsts, [0, 5]);
        assert_eq!(plan.chunks(), [(0, 7), (7, 7), (14, 3)]);
        assert!(plan.gathered);
        assert_eq!(plan.swarm_of[4..6], [0, 1]);
    }

    #[test]
    fn a_ring_swarm_past_one_binding_is_refused_in_the_plan() {
        let params = [swarm(45, 1, Topology::Ring { radius: 1 })];
        let e = BatchPlan::new(&params, 102, 0, &limits(7 * 102 * 4)).unwrap_err();
        assert!(matches!(e, BackendError::TooLarge { needed, .. } if needed == 45 * 102 * 4));
    }

    #[test]
    fn swarms_past_one_block_reduce_in_two_levels() {
        let params = [
            swarm(9000, 1, Topology::Global),
            swarm(300, 2, Topology::Global),
        ];
        let plan = BatchPlan::new(&params, 3, 0, &limits(1 << 30)).unwrap();
        assert!(plan.blocked);
        assert_eq!(plan.swarm_blocks, [[0, 3], [3, 1]]);
        assert_eq!(plan.block_table[2], [0, 8192, 808, 0]);
    }

    #[test]
    fn evaluation_scratch_larger_than_a_row_sets_the_chunk() {
        let params = [swarm(20, 1, Topology::Global)];
        let plan = BatchPlan::new(&params, 3, 601 * 4, &limits(7 * 601 * 4 + 4)).unwrap();
        assert_eq!(plan.per_chunk, 7);
    }

    #[test]
    fn swarms_of_other_settings_do_not_share_a_batch() {
        let mut other = swarm(5, 2, Topology::Global);
        other.c1 = 1.0;
        let params = [swarm(5, 1, Topology::Global), other];
        assert!(BatchPlan::new(&params, 3, 0, &limits(1 << 20)).is_err());
    }
}
