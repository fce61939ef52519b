//! The CPU-resident swarm: the state a backend keeps between iterations and the loop that drives
//! the update and fitness kernels over it, in parallel and deterministically.
//!
//! Fitness is kept in f64: personal and global bests, the history and every comparison. A
//! kernel objective's twin computes f32 (the shaders' arithmetic) and is widened exactly, so its
//! comparisons, ties and bests are those of the GPU's f32 bests bit for bit; a host objective
//! whose values need more (a Python objective's `1e9 + …`) gives f64 itself
//! ([`Objective::evaluate_f64`]).
//!
//! One file a part: what is minimised (`objective`), a run's settings and state (`state`), who
//! a particle learns from (`topology`), the workers' barrier (`barrier`); the engine here.

mod barrier;
mod exemplars;
mod objective;
mod state;
mod topology;

use barrier::SpinBarrier;
use exemplars::Learners;
pub use exemplars::{learning_probability, refresh, CLPSO_ACCELERATION, DEFAULT_REFRESH_GAP};
pub use objective::{MlpObjective, Objective, PidObjective};
use state::{argmin, before};
pub use state::{global_best, initial_learners, Replacement, SwarmParams, SwarmState};

pub use topology::{
    nearest_neighbours, nearness, opponent, random_informants, regrouping, sub_swarm,
    von_neumann_neighbours, von_neumann_width, Norm, Topology, UpdateRule, INFORMANTS, MAX_NEAREST,
};

use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{RwLock, RwLockReadGuard};

use crate::claims::{ClaimRange, SwarmRows};
use crate::inertia::Inertia;
use crate::permutation::{Permutation, Purpose};
use crate::philox;
use crate::pso_update::{
    initial_position, initial_velocity, mean_position, update_particle, Competition, ParticleRows,
    UpdateCoefficients,
};

/// One worker's personal bests: a contiguous run of particles, with each one's nearest
/// particles under [`Topology::Nearest`] (empty otherwise).
struct BestChunk<'a> {
    positions: &'a mut [f32],
    fitness: &'a mut [f64],
    nearest: &'a mut [u32],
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
        let mut velocities = vec![0.0; n * dims];
        for (i, (x, v)) in positions
            .chunks_exact_mut(dims)
            .zip(velocities.chunks_exact_mut(dims))
            .enumerate()
        {
            initial_position(key, i as u32, params.init_min, params.init_max, x);
            initial_velocity(key, i as u32, params.init_velocity, v);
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
        let (exemplars, stalls) = initial_learners(&params, dims);
        let state = SwarmState {
            iteration: 0,
            velocities,
            pbest_positions: positions.clone(),
            positions,
            pbest_fitness: fitness,
            gbest_index: g as u32,
            gbest_fitness: gf,
            links: 0,
            exemplars,
            stalls,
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

    /// From the next move on, the constant inertia weight `inertia` and accelerations `c1`,
    /// `c2` (the swarm's state stays).
    pub fn set_coefficients(&mut self, inertia: f32, c1: f32, c2: f32) {
        self.params.inertia = Inertia::Constant(inertia);
        (self.params.c1, self.params.c2) = (c1, c2);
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
        // Each particle's nearest particles, found from the positions each iteration evaluated.
        let listed = params.topology.nearest_listed();
        let mut nearest = vec![0u32; n * listed];
        let mut nearest_chunks: Vec<&mut [u32]> = if listed == 0 {
            (0..workers).map(|_| &mut [][..]).collect()
        } else {
            nearest.chunks_mut(per * listed).collect()
        };
        let chunks: Vec<RwLock<BestChunk>> = s
            .pbest_positions
            .chunks_mut(per * dims)
            .zip(s.pbest_fitness.chunks_mut(per))
            .zip(nearest_chunks.drain(..))
            .map(|((positions, fitness), nearest)| {
                RwLock::new(BestChunk {
                    positions,
                    fitness,
                    nearest,
                })
            })
            .collect();
        let own = |w: usize| w * per..((w + 1) * per).min(n);
        let ranges: Vec<ClaimRange> = (0..workers).map(|w| ClaimRange::new(own(w))).collect();
        let fitness: Vec<AtomicU64> = (0..n).map(|_| AtomicU64::new(0)).collect();
        let rows = SwarmRows::new(&mut s.positions, &mut s.velocities, dims);
        let learners = params
            .update
            .refresh_gap()
            .map(|_| Learners::new(&mut s.exemplars, &mut s.stalls, dims));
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
                    learners: learners.as_ref(),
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
                        listed,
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
    /// Comprehensive learning's exemplars and stall counts.
    learners: Option<&'a Learners<'a>>,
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
    /// Entries of a particle's list of nearest particles ([`Topology::nearest_listed`]).
    listed: usize,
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
            Topology::Nearest { .. } => {
                let m = self.listed;
                let list = &guards[i / self.per].nearest[(i % self.per) * m..][..m];
                best_of(&mut std::iter::once(i).chain(list.iter().map(|&j| j as usize)))
            }
        }
    }

    /// Comprehensive learning before particle `i`'s move at `iteration`: new exemplars when
    /// its personal best has not improved for the refreshing gap ([`exemplars::refresh`], on
    /// the personal bests' fitness as the last iteration left them).
    fn learn(
        &self,
        i: usize,
        iteration: u32,
        (exemplars, stall): (&mut [u32], &mut u32),
        fitness: &dyn Fn(usize) -> f64,
    ) {
        let Some(gap) = self.params.update.refresh_gap() else {
            return;
        };
        if *stall >= gap {
            *stall = 0;
            exemplars::refresh(
                self.key,
                (i, self.params.particles),
                iteration,
                fitness,
                exemplars,
            );
        }
    }

    /// Lists the nearest particles of each of mine ([`nearest_neighbours`]) in `chunk`, from
    /// the positions as they are: called where no worker moves a particle.
    fn list_nearest(&self, chunk: &mut BestChunk<'_>) {
        let Topology::Nearest { norm, .. } = self.params.topology else {
            return;
        };
        // SAFETY: called between a barrier and the next moves; nobody writes rows now.
        let x = unsafe { self.shared.rows.positions(0..self.params.particles) };
        let m = self.listed;
        for (j, i) in self.own.clone().enumerate() {
            nearest_neighbours(
                x,
                self.dims,
                i,
                norm,
                &mut chunk.nearest[j * m..(j + 1) * m],
            );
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
            learners,
            barrier,
            ..
        } = self.shared;
        let key = self.key;
        let grain = self.objective.grain().max(1);
        let mut scores = Vec::with_capacity(grain);
        let mut history = Vec::new();
        let mut iteration = start;
        if self.listed > 0 {
            // The first moves' neighbourhoods: from the positions the state holds (the ones
            // last evaluated), every list written before anyone moves.
            let mut chunk = self.shared.chunks[self.index]
                .write()
                .unwrap_or_else(|p| p.into_inner());
            self.list_nearest(&mut chunk);
            drop(chunk);
            barrier.wait();
        }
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
                let fit = |j: usize| guards[j / per].fitness[j % per];
                let mut exemplar_row = vec![0.0f32; if learners.is_some() { dims } else { 0 }];
                let mut step = |claimed: Range<usize>| {
                    // SAFETY: `claimed` came from a claim of this iteration, so no other worker
                    // touches these rows before the barrier.
                    let (x, v) = unsafe { rows.rows_mut(claimed.clone()) };
                    for (i, (xi, vi)) in claimed
                        .clone()
                        .zip(x.chunks_exact_mut(dims).zip(v.chunks_exact_mut(dims)))
                    {
                        let (pbest, social) = match learners {
                            Some(learners) => {
                                // SAFETY: particle i is claimed, as its rows are.
                                let (exemplars, stall) = unsafe { learners.of(i) };
                                self.learn(i, iteration, (exemplars, stall), &fit);
                                for (d, (e, &j)) in
                                    exemplar_row.iter_mut().zip(exemplars.iter()).enumerate()
                                {
                                    *e = row(j as usize)[d];
                                }
                                (&exemplar_row[..], &exemplar_row[..])
                            }
                            None => (row(i), row(self.social_best(&guards, i, social))),
                        };
                        update_particle(ParticleRows {
                            k: &k,
                            key,
                            iteration,
                            particle: i as u32,
                            x: xi,
                            v: vi,
                            pbest,
                            social,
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
                    ..
                } = &mut *chunk;
                let always = matches!(self.params.update, UpdateRule::Competitive { .. });
                for (j, i) in self.own.clone().enumerate() {
                    let f = f64::from_bits(fitness[i].load(Ordering::Relaxed));
                    if let Some(learners) = learners {
                        // SAFETY: between barriers a particle's entries are its owner's.
                        let (_, stall) = unsafe { learners.of(i) };
                        *stall = if f < best[j] { 0 } else { *stall + 1 };
                    }
                    if always || f < best[j] {
                        best[j] = f;
                        // SAFETY: the moves ended at the barrier; nobody writes rows now.
                        let x = unsafe { rows.positions(i..i + 1) };
                        positions[j * dims..(j + 1) * dims].copy_from_slice(x);
                    }
                }
                // The next moves' neighbourhoods, from the positions just evaluated.
                self.list_nearest(&mut chunk);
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
