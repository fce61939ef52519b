//! A run's settings, the swarm's state between calls, and the order of bests (lowest fitness,
//! then lowest index) every comparison uses.

use crate::inertia::Inertia;
use crate::pso_update::{UpdateCoefficients, Walls};

use super::{Topology, UpdateRule};

/// Everything that fixes a PSO run. Validated by the caller (`psonn::optim::PsoConfig`).
#[derive(Clone, Debug, PartialEq)]
pub struct SwarmParams {
    /// Swarm size.
    pub particles: usize,
    /// Iteration limit; also the length of the inertia schedule.
    pub iterations: u32,
    /// Seed of every random number of the run.
    pub seed: u64,
    /// Inertia weight schedule.
    pub inertia: Inertia,
    /// Cognitive acceleration c1.
    pub c1: f32,
    /// Social acceleration c2.
    pub c2: f32,
    /// Velocity clamp per dimension.
    pub v_max: f32,
    /// Position bounds (±∞ for none).
    pub x_min: f32,
    /// Upper position bound.
    pub x_max: f32,
    /// What the bounds do to a particle that would pass them.
    pub walls: Walls,
    /// Initial positions are uniform in [init_min, init_max).
    pub init_min: f32,
    /// Upper end of the initial range.
    pub init_max: f32,
    /// Initial velocities are uniform in [lo, hi) per dimension; (0, 0): the swarm starts at
    /// rest.
    pub init_velocity: (f32, f32),
    /// Who a particle follows socially.
    pub topology: Topology,
    /// How the particles move.
    pub update: UpdateRule,
    /// Stop as soon as the global best fitness is ≤ this.
    pub target_fitness: Option<f32>,
}

impl SwarmParams {
    /// c2 as the update applies it: 0 under comprehensive learning, whose one pull is the
    /// exemplar's (c1).
    pub fn social_acceleration(&self) -> f32 {
        if self.update.refresh_gap().is_some() {
            0.0
        } else {
            self.c2
        }
    }

    /// The update's constants at `iteration` (1-based).
    pub fn coefficients(&self, iteration: u32) -> UpdateCoefficients {
        UpdateCoefficients {
            inertia: self.inertia.at(iteration, self.iterations),
            c1: self.c1,
            c2: self.social_acceleration(),
            v_max: self.v_max,
            x_min: self.x_min,
            x_max: self.x_max,
            walls: self.walls,
            inv_width: Walls::inverse_width(self.x_min, self.x_max),
        }
    }
}

/// The swarm as plain data: enough, with the parameters, to continue a run exactly
/// (the random numbers are counter-based, so no generator state is needed).
#[derive(Clone, Debug, PartialEq)]
pub struct SwarmState {
    /// Iterations done (0 after initialisation).
    pub iteration: u32,
    /// particles × dims, row-major.
    pub positions: Vec<f32>,
    /// particles × dims, row-major.
    pub velocities: Vec<f32>,
    /// Personal best positions, particles × dims.
    pub pbest_positions: Vec<f32>,
    /// Personal best fitness per particle.
    pub pbest_fitness: Vec<f64>,
    /// Index of the particle holding the global best.
    pub gbest_index: u32,
    /// Global best fitness.
    pub gbest_fitness: f64,
    /// The iteration whose informants [`Topology::Random`] uses: the last that did not improve
    /// the global best (0 at the start).
    pub links: u32,
    /// Comprehensive learning: each particle's exemplar per dimension, particles × dims indices
    /// in the swarm (empty under every other rule).
    pub exemplars: Vec<u32>,
    /// Comprehensive learning: iterations since each particle's personal best last improved
    /// (empty under every other rule).
    pub stalls: Vec<u32>,
}

/// A particle put somewhere new between iterations (a hybrid's polish): `position` becomes its
/// position and its personal best, `fitness` the objective's value there.
#[derive(Clone, Debug, PartialEq)]
pub struct Replacement {
    /// The particle, in the swarm.
    pub index: usize,
    /// Its new position, `dims` values.
    pub position: Vec<f32>,
    /// The objective at `position`, as the caller evaluated it.
    pub fitness: f64,
}

/// The global best over personal bests, as every iteration ends: the lowest fitness, ties to the
/// lowest index, NaN never winning over a number.
pub fn global_best(pbest_fitness: &[f64]) -> (usize, f64) {
    argmin(pbest_fitness.iter().copied().enumerate())
}

/// The learners' part of a new swarm's state: under comprehensive learning an exemplar table of
/// `particles × dims` and every particle stalled for the whole gap, so that each draws its
/// exemplars before its first move; empty under every other rule.
pub fn initial_learners(params: &SwarmParams, dims: usize) -> (Vec<u32>, Vec<u32>) {
    match params.update.refresh_gap() {
        Some(gap) => (
            vec![0; params.particles * dims],
            vec![gap; params.particles],
        ),
        None => (Vec::new(), Vec::new()),
    }
}

impl SwarmState {
    /// Applies `replacements` (checked by the caller: indices in the swarm, `dims` values each):
    /// each particle's position and personal best become the new position, its velocity stays
    /// (the swarm's momentum is kept; the next move starts from the new place), and the global
    /// best is chosen again over every personal best. The link epoch, a comprehensive learner's
    /// exemplars and stall count stay: a replacement is not an iteration.
    pub fn replace(&mut self, dims: usize, replacements: &[Replacement]) {
        for r in replacements {
            let row = r.index * dims..(r.index + 1) * dims;
            self.positions[row.clone()].copy_from_slice(&r.position);
            self.pbest_positions[row].copy_from_slice(&r.position);
            self.pbest_fitness[r.index] = r.fitness;
        }
        let (g, gf) = global_best(&self.pbest_fitness);
        (self.gbest_index, self.gbest_fitness) = (g as u32, gf);
    }

    /// The global best position.
    pub fn gbest_position(&self, dims: usize) -> &[f32] {
        let g = self.gbest_index as usize;
        &self.pbest_positions[g * dims..(g + 1) * dims]
    }
}

/// (fitness, index) order of the argmin: NaN never wins over a number, then lower fitness, then
/// lower index. A total order, so every reduction order finds the same minimum (the shader's
/// `before` in `pso_bests.wgsl`).
pub(super) fn before(a: (f64, usize), b: (f64, usize)) -> bool {
    if a.0.is_nan() != b.0.is_nan() {
        return b.0.is_nan();
    }
    if !a.0.is_nan() && a.0 != b.0 {
        return a.0 < b.0;
    }
    a.1 < b.1
}

/// Lowest fitness, ties to the lowest index; NaN never wins over a number.
pub(super) fn argmin(values: impl Iterator<Item = (usize, f64)>) -> (usize, f64) {
    let mut best = (usize::MAX, f64::NAN);
    for (i, f) in values {
        if best.0 == usize::MAX || before((f, i), (best.1, best.0)) {
            best = (i, f);
        }
    }
    best
}
