//! The CPU-resident swarm: the state a backend keeps between iterations and the loop that drives
//! the update and fitness kernels over it, in parallel and deterministically.
//!
//! Fitness is kept in f64: personal and global bests, the history and every comparison. A
//! kernel objective's twin computes f32 (the shaders' arithmetic) and is widened exactly, so its
//! comparisons, ties and bests are those of the GPU's f32 bests bit for bit; a host objective
//! whose values need more (a Python objective's `1e9 + …`) gives f64 itself
//! ([`Objective::evaluate_f64`]).

use std::ops::Range;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{RwLock, RwLockReadGuard};

use crate::claims::{ClaimRange, SwarmRows};
use crate::inertia::Inertia;
use crate::mlp_eval::{fitness_chunk, SampleBlocks};
use crate::permutation::{Permutation, Purpose};
use crate::philox::{self, Stream};
use crate::pso_update::{
    initial_position, mean_position, update_particle, Competition, ParticleRows, UpdateCoefficients,
};
use crate::MlpLayout;

/// A fitness to minimise over a whole swarm. The swarm engine calls it on disjoint chunks of
/// particles from several threads; the result for a particle must depend on its position only.
pub trait Objective: Sync {
    /// Dimension of a particle.
    fn dims(&self) -> usize;
    /// `fitness[i]` for the particle at `positions[i·dims .. (i+1)·dims]`, in f32 (a kernel
    /// twin's arithmetic; a host objective's values rounded).
    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]);
    /// The fitness the swarm keeps: by default [`Objective::evaluate`]'s, widened (exact). A
    /// host objective whose values need more than f32 overrides it, and a wrapper forwards it.
    fn evaluate_f64(&self, positions: &[f32], fitness: &mut [f64]) {
        widened(self, positions, fitness);
    }
    /// Particles per call that cost about as little each as in a larger call (the swarm hands
    /// out work in such grains).
    fn grain(&self) -> usize {
        1
    }
}

/// Particles whose f32 fitness [`widened`] holds on the stack (more take one allocation).
const WIDEN_ON_STACK: usize = 64;

/// `objective`'s f32 fitness of `positions`, in one call as the swarm made it, widened into
/// `fitness`.
fn widened<O: Objective + ?Sized>(objective: &O, positions: &[f32], fitness: &mut [f64]) {
    let mut stack = [0.0f32; WIDEN_ON_STACK];
    let mut heap = Vec::new();
    let narrow: &mut [f32] = if fitness.len() <= WIDEN_ON_STACK {
        &mut stack[..fitness.len()]
    } else {
        heap.resize(fitness.len(), 0.0);
        &mut heap
    };
    objective.evaluate(positions, narrow);
    for (wide, &n) in fitness.iter_mut().zip(narrow.iter()) {
        *wide = f64::from(n);
    }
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

/// Gaing's W(K) of a closed-loop SCARA joint step response (the CPU twin of `scara_pid.wgsl`):
/// each particle is 3 gains in [0, 1], scaled into the problem's box.
#[derive(Clone, Copy, Debug)]
pub struct PidObjective {
    /// The joint, its controller and the weights of W(K).
    pub problem: crate::scara_pid::PidProblem,
}

impl Objective for PidObjective {
    fn dims(&self) -> usize {
        3
    }

    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        crate::scara_pid::w_chunk(&self.problem, positions, fitness);
    }

    /// A call simulates [`crate::scara_pid::LANES`] closed loops at once.
    fn grain(&self) -> usize {
        crate::scara_pid::LANES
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
    /// Particle i follows the best of i, i ± 1 and i ± ⌊√n⌋ (indices mod n): the von Neumann
    /// neighbourhood of a ⌊√n⌋-wide grid laid along the indices.
    VonNeumann,
    /// Particle i follows the best of itself and [`INFORMANTS`] particles drawn at random, the
    /// draw renewed after every iteration that did not improve the global best (the adaptive
    /// random topology of SPSO 2011, Clerc 2012).
    Random,
    /// Sub-swarms of `group` particles, regrouped at random every `regroup` iterations; the
    /// last tenth of the run is global-best (DMS-PSO, Liang & Suganthan 2005).
    DynamicMultiSwarm {
        /// Particles per sub-swarm.
        group: u32,
        /// Iterations between regroupings.
        regroup: u32,
    },
}

/// Informants a particle draws under [`Topology::Random`] (SPSO 2011's K).
pub const INFORMANTS: usize = 3;

/// How the particles move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum UpdateRule {
    /// eqs. (1)–(2): inertia (or constriction), cognitive and social pulls.
    Pso,
    /// The competitive swarm optimiser (Cheng & Jin 2015): each iteration pairs the particles at
    /// random; the loser of each pair (higher E_T) learns from the winner and, with weight
    /// `phi`, from the swarm's mean position; winners pass unchanged. The particles keep no
    /// memory, so a particle's personal best is its position.
    Competitive {
        /// φ, the pull towards the mean position.
        phi: f32,
    },
}

/// ⌊√n⌋, at least 1: the von Neumann grid's width (exact in integers, so the shader's twin
/// gets the same).
pub fn von_neumann_width(n: usize) -> usize {
    let mut c = (n as f64).sqrt() as usize;
    while c * c > n {
        c -= 1;
    }
    while (c + 1) * (c + 1) <= n {
        c += 1;
    }
    c.max(1)
}

/// The von Neumann neighbours of particle `i` of `n` (itself first).
pub fn von_neumann_neighbours(i: usize, n: usize) -> [usize; 5] {
    let c = von_neumann_width(n) % n.max(1);
    [
        i,
        (i + n - 1) % n,
        (i + 1) % n,
        (i + n - c) % n,
        (i + c) % n,
    ]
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
    /// Who a particle follows socially.
    pub topology: Topology,
    /// How the particles move.
    pub update: UpdateRule,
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
    pub pbest_fitness: Vec<f64>,
    /// Index of the particle holding the global best.
    pub gbest_index: u32,
    /// Global best fitness.
    pub gbest_fitness: f64,
    /// The iteration whose informants [`Topology::Random`] uses: the last that did not improve
    /// the global best (0 at the start).
    pub links: u32,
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

impl SwarmState {
    /// Applies `replacements` (checked by the caller: indices in the swarm, `dims` values each):
    /// each particle's position and personal best become the new position, its velocity stays
    /// (the swarm's momentum is kept; the next move starts from the new place), and the global
    /// best is chosen again over every personal best. The link epoch stays: a replacement is
    /// not an iteration.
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
fn before(a: (f64, usize), b: (f64, usize)) -> bool {
    if a.0.is_nan() != b.0.is_nan() {
        return b.0.is_nan();
    }
    if !a.0.is_nan() && a.0 != b.0 {
        return a.0 < b.0;
    }
    a.1 < b.1
}

/// Lowest fitness, ties to the lowest index; NaN never wins over a number.
fn argmin(values: impl Iterator<Item = (usize, f64)>) -> (usize, f64) {
    let mut best = (usize::MAX, f64::NAN);
    for (i, f) in values {
        if best.0 == usize::MAX || before((f, i), (best.1, best.0)) {
            best = (i, f);
        }
    }
    best
}

/// A barrier that spins briefly before yielding: an iteration of a small swarm takes
/// microseconds, less than a sleeping barrier's wake-up. The spin is kept short because a party
/// that waits longer is usually waiting for a thread that is not running (its core taken, or
/// both threads on one core), and spinning then only delays it. Measured on this project's 2-core
/// VM, 20 runs each of a 20,000-iteration paper-size job, and the paper-run bench
/// (`pso_paper/cpu`): 2^14 rounds: 0.8–1.1 s except six runs of 3–9 s, bench 0.160 s; 2^12:
/// 0.74–0.93 s in all 20, bench 0.175 s; 2^10: 0.71–1.23 s in 32 runs, bench 0.197 s.
struct SpinBarrier {
    parties: usize,
    arrived: AtomicUsize,
    generation: AtomicUsize,
}

/// Spins before each yield of a waiting party.
const SPIN_ROUNDS: u32 = 1 << 12;

impl SpinBarrier {
    fn new(parties: usize) -> Self {
        Self {
            parties,
            arrived: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
        }
    }

    fn wait(&self) {
        let generation = self.generation.load(Ordering::Acquire);
        if self.arrived.fetch_add(1, Ordering::AcqRel) + 1 == self.parties {
            self.arrived.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
            return;
        }
        let mut spins = 0u32;
        while self.generation.load(Ordering::Acquire) == generation {
            if spins < SPIN_ROUNDS {
                std::hint::spin_loop();
                spins += 1;
            } else {
                std::thread::yield_now();
            }
        }
    }
}

/// One worker's personal bests: a contiguous run of particles.
struct BestChunk<'a> {
    positions: &'a mut [f32],
    fitness: &'a mut [f64],
}

/// A swarm resident in host memory, run by `threads` workers that each own the personal bests of
/// a contiguous range of particles for the whole call. Every particle's numbers depend on its index only, so the
/// result is the same for any thread count.
pub struct CpuSwarm<O: Objective> {
    params: SwarmParams,
    objective: O,
    state: SwarmState,
    threads: usize,
}

impl<O: Objective> CpuSwarm<O> {
    /// Initialises the swarm (positions uniform in the initial range, zero velocities), evaluates
    /// it and finds the first global best. `threads` = 0 takes every core.
    pub fn new(objective: O, params: SwarmParams, threads: usize) -> Self {
        let dims = objective.dims();
        let n = params.particles;
        let key = philox::key(params.seed);
        let mut positions = vec![0.0; n * dims];
        for (i, x) in positions.chunks_exact_mut(dims).enumerate() {
            initial_position(key, i as u32, params.init_min, params.init_max, x);
        }
        let mut fitness = vec![0.0; n];
        let threads = worker_count(threads, n);
        let per = n.div_ceil(threads);
        std::thread::scope(|scope| {
            for (x, f) in positions.chunks(per * dims).zip(fitness.chunks_mut(per)) {
                let objective = &objective;
                scope.spawn(move || objective.evaluate_f64(x, f));
            }
        });
        let (g, gf) = argmin(fitness.iter().copied().enumerate());
        let state = SwarmState {
            iteration: 0,
            velocities: vec![0.0; n * dims],
            pbest_positions: positions.clone(),
            positions,
            pbest_fitness: fitness,
            gbest_index: g as u32,
            gbest_fitness: gf,
            links: 0,
        };
        Self {
            params,
            objective,
            state,
            threads,
        }
    }

    /// Continues from a saved state (checked by the caller to belong to these parameters).
    pub fn from_state(
        objective: O,
        params: SwarmParams,
        state: SwarmState,
        threads: usize,
    ) -> Self {
        let threads = worker_count(threads, params.particles);
        Self {
            params,
            objective,
            state,
            threads,
        }
    }

    /// The objective.
    pub fn objective(&self) -> &O {
        &self.objective
    }

    /// The current state.
    pub fn state(&self) -> &SwarmState {
        &self.state
    }

    /// Puts particles somewhere new between calls ([`SwarmState::replace`]).
    pub fn replace(&mut self, replacements: &[Replacement]) {
        self.state.replace(self.objective.dims(), replacements);
    }

    /// True when the iteration limit or the target fitness is reached.
    pub fn finished(&self) -> bool {
        finished(&self.params, self.state.iteration, self.state.gbest_fitness)
    }

    /// Runs up to `max_iterations` more iterations (fewer if the run finishes) and returns the
    /// global best fitness after each.
    ///
    /// Each iteration is synchronous PSO: (A) every particle finds its social best, moves
    /// (eqs. 1–2) and is evaluated, by its owner or by a worker whose own particles are done
    /// ([`crate::claims`]); (B) each owner updates its personal bests; (C) every worker finds
    /// the same global best. Barriers separate the phases, so no particle sees another's move of
    /// the same iteration, as on the GPU.
    pub fn run(&mut self, max_iterations: u32) -> Vec<f64> {
        if self.finished() || max_iterations == 0 {
            return Vec::new();
        }
        let dims = self.objective.dims();
        let n = self.params.particles;
        let per = n.div_ceil(self.threads);
        let workers = n.div_ceil(per);
        let (params, objective) = (&self.params, &self.objective);
        let s = &mut self.state;
        let start = s.iteration;
        let gbest0 = (s.gbest_index as usize, s.gbest_fitness);
        let links0 = s.links;
        let chunks: Vec<RwLock<BestChunk>> = s
            .pbest_positions
            .chunks_mut(per * dims)
            .zip(s.pbest_fitness.chunks_mut(per))
            .map(|(positions, fitness)| RwLock::new(BestChunk { positions, fitness }))
            .collect();
        let own = |w: usize| w * per..((w + 1) * per).min(n);
        let ranges: Vec<ClaimRange> = (0..workers).map(|w| ClaimRange::new(own(w))).collect();
        let fitness: Vec<AtomicU64> = (0..n).map(|_| AtomicU64::new(0)).collect();
        let rows = SwarmRows::new(&mut s.positions, &mut s.velocities, dims);
        let barrier = SpinBarrier::new(workers);
        let cores = pinned_cores(workers);
        let mut results: Vec<RunResult> = Vec::new();
        std::thread::scope(|scope| {
            let works = (0..workers).map(|w| {
                let shared = Shared {
                    chunks: &chunks,
                    ranges: &ranges,
                    fitness: &fitness,
                    rows: &rows,
                    barrier: &barrier,
                };
                let core = cores.as_ref().map(|c| c[w]);
                move || {
                    if let Some(core) = core {
                        // Best effort: an unpinned worker computes the same numbers.
                        core_affinity::set_for_current(core);
                    }
                    let worker = Worker {
                        params,
                        key: philox::key(params.seed),
                        objective,
                        shared,
                        index: w,
                        own: own(w),
                        per,
                        dims,
                    };
                    worker.run(start, max_iterations, (gbest0, links0))
                }
            });
            if workers == 1 {
                results.extend(works.map(|work| work()));
            } else {
                let spawned: Vec<_> = works.map(|work| scope.spawn(work)).collect();
                for handle in spawned {
                    results.push(
                        handle
                            .join()
                            .unwrap_or_else(|p| std::panic::resume_unwind(p)),
                    );
                }
            }
        });

        let (history, ((g, gf), links)) = results.swap_remove(0);
        s.iteration = start + history.len() as u32;
        s.gbest_index = g as u32;
        s.gbest_fitness = gf;
        s.links = links;
        history
    }
}

fn finished(params: &SwarmParams, iteration: u32, gbest: f64) -> bool {
    iteration >= params.iterations || params.target_fitness.is_some_and(|t| gbest <= f64::from(t))
}

/// One core per worker when the workers are several and exactly as many as the cores: a worker
/// that shares a core with another slows the whole iteration, which the scheduler, placing a
/// new thread beside its parent, does for the first milliseconds. Fewer workers than cores stay
/// unpinned, so that swarms running side by side (the service's jobs) spread over the cores.
fn pinned_cores(workers: usize) -> Option<Vec<core_affinity::CoreId>> {
    if workers < 2 {
        return None;
    }
    core_affinity::get_core_ids().filter(|cores| cores.len() == workers)
}

fn worker_count(threads: usize, particles: usize) -> usize {
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    threads.clamp(1, particles.max(1))
}

/// What the workers of [`CpuSwarm::run`] share.
#[derive(Clone, Copy)]
struct Shared<'a> {
    /// Personal bests, one chunk per worker.
    chunks: &'a [RwLock<BestChunk<'a>>],
    /// Per worker, its particles not yet moved in this iteration.
    ranges: &'a [ClaimRange],
    /// This iteration's fitness per particle (f64 bits).
    fitness: &'a [AtomicU64],
    /// Positions and velocities.
    rows: &'a SwarmRows<'a>,
    barrier: &'a SpinBarrier,
}

/// One worker of [`CpuSwarm::run`]: it owns the personal bests of particles `own` and moves
/// them, and any other particles left when its own are done ([`crate::claims`]).
struct Worker<'a, O> {
    params: &'a SwarmParams,
    key: [u32; 2],
    objective: &'a O,
    shared: Shared<'a>,
    index: usize,
    own: Range<usize>,
    per: usize,
    dims: usize,
}

impl<O: Objective> Worker<'_, O> {
    fn read(&self) -> Vec<RwLockReadGuard<'_, BestChunk<'_>>> {
        self.shared
            .chunks
            .iter()
            .map(|c| c.read().unwrap_or_else(|p| p.into_inner()))
            .collect()
    }

    /// The social best of particle `i` in the iteration after the one that left `guards`: `links` is the
    /// random topology's link epoch, `groups` a dynamic multi-swarm's regrouping (`None` in the
    /// run's last tenth, which is global-best).
    fn social_best(
        &self,
        guards: &[RwLockReadGuard<'_, BestChunk<'_>>],
        i: usize,
        (gbest, links, groups): ((usize, f64), u32, Option<&Permutation>),
    ) -> usize {
        let n = self.params.particles;
        let fit = |j: usize| guards[j / self.per].fitness[j % self.per];
        let best_of = |js: &mut dyn Iterator<Item = usize>| argmin(js.map(|j| (j, fit(j)))).0;
        match self.params.topology {
            Topology::Global => gbest.0,
            Topology::Ring { radius } => {
                let r = (radius as usize).min(n / 2);
                best_of(&mut (0..=2 * r).map(|o| (i + n - r + o) % n))
            }
            Topology::VonNeumann => best_of(&mut von_neumann_neighbours(i, n).into_iter()),
            Topology::Random => best_of(&mut random_informants(self.key, i, n, links).into_iter()),
            Topology::DynamicMultiSwarm { group, .. } => match groups {
                Some(p) => best_of(&mut sub_swarm(p, i, n, group)),
                None => gbest.0,
            },
        }
    }

    fn run(
        &self,
        start: u32,
        max_iterations: u32,
        (mut gbest, mut links): ((usize, f64), u32),
    ) -> RunResult {
        let (dims, per) = (self.dims, self.per);
        let Shared {
            fitness,
            ranges,
            rows,
            barrier,
            ..
        } = self.shared;
        let key = self.key;
        let grain = self.objective.grain().max(1);
        let mut scores = Vec::with_capacity(grain);
        let mut history = Vec::new();
        let mut iteration = start;
        while (history.len() as u32) < max_iterations && !finished(self.params, iteration, gbest.1)
        {
            iteration += 1;
            let k = self.params.coefficients(iteration);
            if let UpdateRule::Competitive { phi } = self.params.update {
                self.compete(iteration, (phi, &k));
            } else {
                // (A) move and evaluate: my particles, then what the others have left.
                let guards = self.read();
                let groups = regrouping(key, self.params, iteration - 1);
                let social = (gbest, links, groups.as_ref());
                let row = |j: usize| &guards[j / per].positions[(j % per) * dims..][..dims];
                let mut step = |claimed: Range<usize>| {
                    // SAFETY: `claimed` came from a claim of this iteration, so no other worker
                    // touches these rows before the barrier.
                    let (x, v) = unsafe { rows.rows_mut(claimed.clone()) };
                    for (i, (xi, vi)) in claimed
                        .clone()
                        .zip(x.chunks_exact_mut(dims).zip(v.chunks_exact_mut(dims)))
                    {
                        let g = self.social_best(&guards, i, social);
                        update_particle(ParticleRows {
                            k: &k,
                            key,
                            iteration,
                            particle: i as u32,
                            x: xi,
                            v: vi,
                            pbest: row(i),
                            social: row(g),
                        });
                    }
                    scores.resize(claimed.len(), 0.0);
                    self.objective.evaluate_f64(x, &mut scores);
                    for (i, f) in claimed.zip(&scores) {
                        fitness[i].store(f.to_bits(), Ordering::Relaxed);
                    }
                };
                while let Some(claimed) = ranges[self.index].claim_front(grain) {
                    step(claimed);
                }
                for other in 1..ranges.len() {
                    let r = &ranges[(self.index + other) % ranges.len()];
                    while let Some(claimed) = r.claim_back(grain) {
                        step(claimed);
                    }
                }
            }
            barrier.wait();
            {
                // (B) personal bests of my particles; my range opens again for the next moves.
                let mut chunk = self.shared.chunks[self.index]
                    .write()
                    .unwrap_or_else(|p| p.into_inner());
                let BestChunk {
                    positions,
                    fitness: best,
                } = &mut *chunk;
                let always = matches!(self.params.update, UpdateRule::Competitive { .. });
                for (j, i) in self.own.clone().enumerate() {
                    let f = f64::from_bits(fitness[i].load(Ordering::Relaxed));
                    if always || f < best[j] {
                        best[j] = f;
                        // SAFETY: the moves ended at the barrier; nobody writes rows now.
                        let x = unsafe { rows.positions(i..i + 1) };
                        positions[j * dims..(j + 1) * dims].copy_from_slice(x);
                    }
                }
                ranges[self.index].reset(self.own.clone());
            }
            barrier.wait();
            {
                // (C) the global best (every worker computes the same).
                let guards = self.read();
                let previous = gbest;
                gbest = argmin(guards.iter().enumerate().flat_map(|(c, g)| {
                    g.fitness
                        .iter()
                        .enumerate()
                        .map(move |(j, &f)| (c * per + j, f))
                }));
                // NaN compares false: a NaN global best counts as no improvement.
                let improved = gbest.1 < previous.1;
                if !improved {
                    links = iteration;
                }
            }
            history.push(gbest.1);
        }
        (history, (gbest, links))
    }

    /// (A) of a competitive swarm at `iteration`: every worker finds the swarm's mean position
    /// (personal bests are positions here) and the pairs; the losers among my particles learn
    /// and only they are evaluated, the winners keeping their E_T.
    fn compete(&self, iteration: u32, (phi, k): (f32, &UpdateCoefficients)) {
        let (dims, per, first, n) = (self.dims, self.per, self.own.start, self.params.particles);
        let fitness = self.shared.fitness;
        // SAFETY: a competitive swarm makes no claims; a worker moves its own particles only.
        let (x, v) = unsafe { self.shared.rows.rows_mut(self.own.clone()) };
        let guards = self.read();
        let row = |j: usize| &guards[j / per].positions[(j % per) * dims..(j % per + 1) * dims];
        let fit = |j: usize| guards[j / per].fitness[j % per];
        let mut sum = vec![0.0f32; dims];
        for j in 0..n {
            for (s, &xj) in sum.iter_mut().zip(row(j)) {
                *s += xj;
            }
        }
        let mean = mean_position(&sum, n);
        let pairs = Permutation::new(n as u32, iteration, Purpose::Compete, self.key);
        let rule = Competition { k, phi };
        let mut losers = Vec::new();
        for (j, (xi, vi)) in x
            .chunks_exact_mut(dims)
            .zip(v.chunks_exact_mut(dims))
            .enumerate()
        {
            let i = first + j;
            match opponent(&pairs, i, n) {
                Some(o) if before((fit(o), o), (fit(i), i)) => {
                    rule.learn(self.key, iteration, i as u32, xi, vi, row(o), &mean);
                    losers.push(j);
                }
                _ => fitness[i].store(fit(i).to_bits(), Ordering::Relaxed),
            }
        }
        let mut moved = Vec::with_capacity(losers.len() * dims);
        for &j in &losers {
            moved.extend_from_slice(&x[j * dims..(j + 1) * dims]);
        }
        let mut scores = vec![0.0f64; losers.len()];
        self.objective.evaluate_f64(&moved, &mut scores);
        for (&j, f) in losers.iter().zip(scores) {
            fitness[first + j].store(f.to_bits(), Ordering::Relaxed);
        }
    }
}

/// A worker's iterations: the global best after each, the global best and the link epoch.
type RunResult = (Vec<f64>, ((usize, f64), u32));

/// Particle `i`'s opponent in a competitive iteration: the other index of its pair (positions
/// 2m, 2m + 1 of the iteration's permutation), none for the odd one out.
pub fn opponent(pairs: &Permutation, i: usize, n: usize) -> Option<usize> {
    let mate = pairs.position_of(i as u32) ^ 1;
    ((mate as usize) < n).then(|| pairs.at(mate) as usize)
}

/// Particle `i`'s informants under [`Topology::Random`] at link epoch `links`: itself and
/// [`INFORMANTS`] indices from one Philox draw (word mod n).
pub fn random_informants(key: [u32; 2], i: usize, n: usize, links: u32) -> [usize; 1 + INFORMANTS] {
    let r = philox::philox4x32_10([i as u32, links, 0, Stream::Informants as u32], key);
    [
        i,
        (r[0] % n as u32) as usize,
        (r[1] % n as u32) as usize,
        (r[2] % n as u32) as usize,
    ]
}

/// A dynamic multi-swarm's grouping after `iteration`: the permutation of epoch
/// iteration / regroup, or `None` in the run's last tenth (global-best) and for every other
/// topology.
pub fn regrouping(key: [u32; 2], params: &SwarmParams, iteration: u32) -> Option<Permutation> {
    let Topology::DynamicMultiSwarm { regroup, .. } = params.topology else {
        return None;
    };
    if iteration as u64 * 10 >= params.iterations as u64 * 9 {
        return None;
    }
    Some(Permutation::new(
        params.particles as u32,
        iteration / regroup,
        Purpose::Regroup,
        key,
    ))
}

/// The members of particle `i`'s sub-swarm under the grouping `p`: the `group` consecutive
/// positions of `p` that hold it (fewer in the last group).
pub fn sub_swarm(
    p: &Permutation,
    i: usize,
    n: usize,
    group: u32,
) -> impl Iterator<Item = usize> + '_ {
    let start = p.position_of(i as u32) / group * group;
    let end = (start + group).min(n as u32);
    (start..end).map(|q| p.at(q) as usize)
}

/// A borrowed objective is one too (a backend running a caller's host-side fitness).
impl<T: Objective + ?Sized> Objective for &T {
    fn dims(&self) -> usize {
        (**self).dims()
    }

    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        (**self).evaluate(positions, fitness)
    }

    fn evaluate_f64(&self, positions: &[f32], fitness: &mut [f64]) {
        (**self).evaluate_f64(positions, fitness)
    }

    fn grain(&self) -> usize {
        (**self).grain()
    }
}
