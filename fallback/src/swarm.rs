//! The CPU-resident swarm: the state a backend keeps between iterations and the loop that drives
//! the update and fitness kernels over it, in parallel and deterministically.

use rayon::prelude::*;

use crate::inertia::Inertia;
use crate::mlp_eval::{fitness_chunk, SampleBlocks};
use crate::philox;
use crate::pso_update::{initial_position, update_particle, UpdateCoefficients};
use crate::MlpLayout;

/// A fitness to minimise over a whole swarm. The swarm engine calls it on disjoint chunks of
/// particles from several threads; the result for a particle must depend on its position only.
pub trait Objective: Sync {
    /// Dimension of a particle.
    fn dims(&self) -> usize;
    /// `fitness[i]` for the particle at `positions[i·dims .. (i+1)·dims]`.
    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]);
}

/// E_T of a network (eqs. 5–6) on a dataset held by the swarm for the whole run.
#[derive(Clone, Debug)]
pub struct MlpObjective {
    /// The network whose parameters the particles are.
    pub layout: MlpLayout,
    /// The (normalised) training samples.
    pub data: SampleBlocks,
}

impl Objective for MlpObjective {
    fn dims(&self) -> usize {
        self.layout.params()
    }

    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        fitness_chunk(&self.layout, positions, &self.data, fitness);
    }
}

/// Who a particle learns from socially.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Topology {
    /// Every particle follows the swarm's best (gbest PSO).
    Global,
    /// Particle i follows the best of particles i−radius … i+radius (indices mod n): lbest PSO.
    Ring {
        /// Neighbours on each side.
        radius: u32,
    },
}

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
    /// Initial positions are uniform in [init_min, init_max).
    pub init_min: f32,
    /// Upper end of the initial range.
    pub init_max: f32,
    /// gbest or ring lbest.
    pub topology: Topology,
    /// Stop as soon as the global best fitness is ≤ this.
    pub target_fitness: Option<f32>,
}

impl SwarmParams {
    /// The update's constants at `iteration` (1-based).
    pub fn coefficients(&self, iteration: u32) -> UpdateCoefficients {
        UpdateCoefficients {
            inertia: self.inertia.at(iteration, self.iterations),
            c1: self.c1,
            c2: self.c2,
            v_max: self.v_max,
            x_min: self.x_min,
            x_max: self.x_max,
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
    pub pbest_fitness: Vec<f32>,
    /// Index of the particle holding the global best.
    pub gbest_index: u32,
    /// Global best fitness.
    pub gbest_fitness: f32,
}

impl SwarmState {
    /// The global best position.
    pub fn gbest_position(&self, dims: usize) -> &[f32] {
        let g = self.gbest_index as usize;
        &self.pbest_positions[g * dims..(g + 1) * dims]
    }
}

/// Lowest fitness, ties to the lowest index; NaN never wins over a number.
fn argmin(values: &[f32]) -> (usize, f32) {
    let mut best = (0, values[0]);
    for (i, &f) in values.iter().enumerate().skip(1) {
        if f < best.1 || (best.1.is_nan() && !f.is_nan()) {
            best = (i, f);
        }
    }
    best
}

/// Below this many values the personal-best pass runs on one thread: spawning costs more.
const PARALLEL_PBEST_MIN: usize = 1 << 16;

/// A swarm resident in host memory.
pub struct CpuSwarm<O: Objective> {
    params: SwarmParams,
    objective: O,
    state: SwarmState,
    fitness: Vec<f32>,
    social: Vec<u32>,
    pool: rayon::ThreadPool,
}

impl<O: Objective> CpuSwarm<O> {
    /// Initialises the swarm (positions uniform in the initial range, zero velocities), evaluates
    /// it and finds the first bests. `threads` = 0 takes every core.
    pub fn new(
        objective: O,
        params: SwarmParams,
        threads: usize,
    ) -> Result<Self, rayon::ThreadPoolBuildError> {
        let dims = objective.dims();
        let n = params.particles;
        let key = philox::key(params.seed);
        let mut positions = vec![0.0; n * dims];
        for (i, x) in positions.chunks_exact_mut(dims).enumerate() {
            initial_position(key, i as u32, params.init_min, params.init_max, x);
        }
        let state = SwarmState {
            iteration: 0,
            velocities: vec![0.0; n * dims],
            pbest_positions: positions.clone(),
            positions,
            pbest_fitness: vec![0.0; n],
            gbest_index: 0,
            gbest_fitness: f32::INFINITY,
        };
        let mut swarm = Self::assemble(objective, params, state, threads)?;
        swarm.evaluate_positions();
        swarm.state.pbest_fitness.copy_from_slice(&swarm.fitness);
        swarm.update_social();
        Ok(swarm)
    }

    /// Continues from a saved state (checked by the caller to belong to these parameters).
    pub fn from_state(
        objective: O,
        params: SwarmParams,
        state: SwarmState,
        threads: usize,
    ) -> Result<Self, rayon::ThreadPoolBuildError> {
        let mut swarm = Self::assemble(objective, params, state, threads)?;
        swarm.update_social();
        Ok(swarm)
    }

    fn assemble(
        objective: O,
        params: SwarmParams,
        state: SwarmState,
        threads: usize,
    ) -> Result<Self, rayon::ThreadPoolBuildError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        let n = params.particles;
        Ok(Self {
            params,
            objective,
            state,
            fitness: vec![0.0; n],
            social: vec![0; n],
            pool,
        })
    }

    /// The run's parameters.
    pub fn params(&self) -> &SwarmParams {
        &self.params
    }

    /// The objective (for the dataset it holds, say).
    pub fn objective(&self) -> &O {
        &self.objective
    }

    /// The current state.
    pub fn state(&self) -> &SwarmState {
        &self.state
    }

    /// True when the iteration limit or the target fitness is reached.
    pub fn finished(&self) -> bool {
        self.state.iteration >= self.params.iterations
            || self
                .params
                .target_fitness
                .is_some_and(|t| self.state.gbest_fitness <= t)
    }

    /// Runs up to `max_iterations` more iterations (fewer if the run finishes) and returns the
    /// global best fitness after each.
    pub fn run(&mut self, max_iterations: u32) -> Vec<f32> {
        let mut history = Vec::new();
        while (history.len() as u32) < max_iterations && !self.finished() {
            self.step();
            history.push(self.state.gbest_fitness);
        }
        history
    }

    fn chunk_particles(&self) -> usize {
        self.params
            .particles
            .div_ceil(4 * self.pool.current_num_threads())
            .max(1)
    }

    fn evaluate_positions(&mut self) {
        let dims = self.objective.dims();
        let chunk = self.chunk_particles();
        let (objective, positions, fitness) =
            (&self.objective, &self.state.positions, &mut self.fitness);
        self.pool.install(|| {
            positions
                .par_chunks(chunk * dims)
                .zip(fitness.par_chunks_mut(chunk))
                .for_each(|(x, f)| objective.evaluate(x, f));
        });
    }

    /// One iteration: every particle moves (eqs. 1–2) and is evaluated, in parallel; then the
    /// personal and social bests are updated, so no particle sees another's move of this
    /// iteration (synchronous PSO, identical on every backend).
    fn step(&mut self) {
        let iteration = self.state.iteration + 1;
        let dims = self.objective.dims();
        let chunk = self.chunk_particles();
        let k = self.params.coefficients(iteration);
        let key = philox::key(self.params.seed);
        let objective = &self.objective;
        let social = &self.social;
        let s = &mut self.state;
        let pbest = &s.pbest_positions;
        self.pool.install(|| {
            s.positions
                .par_chunks_mut(chunk * dims)
                .zip(s.velocities.par_chunks_mut(chunk * dims))
                .zip(self.fitness.par_chunks_mut(chunk))
                .enumerate()
                .for_each(|(c, ((x, v), f))| {
                    for (j, (xi, vi)) in x
                        .chunks_exact_mut(dims)
                        .zip(v.chunks_exact_mut(dims))
                        .enumerate()
                    {
                        let i = c * chunk + j;
                        let p = &pbest[i * dims..(i + 1) * dims];
                        let g = social[i] as usize;
                        let sb = &pbest[g * dims..(g + 1) * dims];
                        update_particle(&k, key, iteration, i as u32, xi, vi, p, sb);
                    }
                    objective.evaluate(x, f);
                });
        });
        self.update_personal_bests();
        self.state.iteration = iteration;
        self.update_social();
    }

    fn update_personal_bests(&mut self) {
        let dims = self.objective.dims();
        let s = &mut self.state;
        let body = |((pp, pf), (x, f)): ((&mut [f32], &mut [f32]), (&[f32], &[f32]))| {
            for (j, (&fj, pfj)) in f.iter().zip(pf.iter_mut()).enumerate() {
                if fj < *pfj {
                    *pfj = fj;
                    pp[j * dims..(j + 1) * dims].copy_from_slice(&x[j * dims..(j + 1) * dims]);
                }
            }
        };
        if s.positions.len() < PARALLEL_PBEST_MIN {
            body((
                (&mut s.pbest_positions, &mut s.pbest_fitness),
                (&s.positions, &self.fitness),
            ));
        } else {
            let chunk = self
                .params
                .particles
                .div_ceil(4 * self.pool.current_num_threads())
                .max(1);
            let fitness = &self.fitness;
            self.pool.install(|| {
                s.pbest_positions
                    .par_chunks_mut(chunk * dims)
                    .zip(s.pbest_fitness.par_chunks_mut(chunk))
                    .zip(
                        s.positions
                            .par_chunks(chunk * dims)
                            .zip(fitness.par_chunks(chunk)),
                    )
                    .for_each(body);
            });
        }
    }

    fn update_social(&mut self) {
        let s = &mut self.state;
        let (g, gf) = argmin(&s.pbest_fitness);
        s.gbest_index = g as u32;
        s.gbest_fitness = gf;
        let n = self.params.particles;
        match self.params.topology {
            Topology::Global => self.social.fill(g as u32),
            Topology::Ring { radius } => {
                let r = (radius as usize).min(n / 2);
                for (i, social) in self.social.iter_mut().enumerate() {
                    // Ties go to the lowest index, whatever the neighbour's offset.
                    let mut best = (i, s.pbest_fitness[i]);
                    for j in (0..=2 * r).map(|o| (i + n - r + o) % n) {
                        let f = s.pbest_fitness[j];
                        if f < best.1 || (f == best.1 && j < best.0) {
                            best = (j, f);
                        }
                    }
                    *social = best.0 as u32;
                }
            }
        }
    }
}
