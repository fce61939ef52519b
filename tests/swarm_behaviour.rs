//! The CPU swarm as a specification: determinism, monotone gbest, convergence on test functions.

use psonn::backend::cpu::CpuBackend;
use psonn::backend::{Backend, Objective, SwarmJob};
use psonn::jobs::train::{Method, TrainJob};
use psonn::net::Numerics;
use psonn::optim::{PsoConfig, TopologyConfig, VelocityRule};
use psonn::plants::hydraulic::datasets::Builtin;
use psonn_fallback::{CpuSwarm, Objective as HostObjective};

struct Sphere(usize);

impl HostObjective for Sphere {
    fn dims(&self) -> usize {
        self.0
    }
    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        for (x, f) in positions.chunks_exact(self.0).zip(fitness) {
            *f = x.iter().map(|v| v * v).sum();
        }
    }
}

/// Rastrigin's function, 10 + Σ (x² − 10 cos 2πx) a dimension: a grid of local minima
/// around the global one at 0.
struct Rastrigin(usize);

impl HostObjective for Rastrigin {
    fn dims(&self) -> usize {
        self.0
    }
    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        narrowed(self, positions, fitness)
    }
    fn evaluate_f64(&self, positions: &[f32], fitness: &mut [f64]) {
        for (x, f) in positions.chunks_exact(self.0).zip(fitness) {
            *f = x
                .iter()
                .map(|&v| {
                    let v = f64::from(v);
                    10.0 + v * v - 10.0 * (2.0 * std::f64::consts::PI * v).cos()
                })
                .sum();
        }
    }
}

struct Rosenbrock(usize);

impl HostObjective for Rosenbrock {
    fn dims(&self) -> usize {
        self.0
    }
    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        for (x, f) in positions.chunks_exact(self.0).zip(fitness) {
            *f = x
                .windows(2)
                .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
                .sum();
        }
    }
}

/// An objective's f32 values from its f64 ones, rounded once.
fn narrowed(objective: &dyn HostObjective, positions: &[f32], fitness: &mut [f32]) {
    let mut exact = vec![0.0; fitness.len()];
    objective.evaluate_f64(positions, &mut exact);
    for (f, e) in fitness.iter_mut().zip(exact) {
        *f = e as f32;
    }
}

/// The sphere around 0.3 lifted by 10⁹: in f32 every value near the minimum is 10⁹ itself.
struct LiftedSphere(usize);

impl HostObjective for LiftedSphere {
    fn dims(&self) -> usize {
        self.0
    }
    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        narrowed(self, positions, fitness)
    }
    fn evaluate_f64(&self, positions: &[f32], fitness: &mut [f64]) {
        for (x, f) in positions.chunks_exact(self.0).zip(fitness) {
            *f = 1e9 + x.iter().map(|&v| (f64::from(v) - 0.3).powi(2)).sum::<f64>();
        }
    }
}

fn pso(particles: usize, iterations: u32) -> PsoConfig {
    PsoConfig {
        particles,
        iterations,
        v_max: 1.0,
        ..Default::default()
    }
}

#[test]
fn pso_converges_on_the_sphere() {
    let cfg = PsoConfig {
        init_range: (-5.0, 5.0),
        ..pso(30, 500)
    };
    let mut swarm = CpuSwarm::new(Sphere(10), cfg.swarm_params(3), 2);
    let start = swarm.state().gbest_fitness;
    let history = swarm.run(500);
    assert!(start > 1.0);
    assert!(
        *history.last().unwrap() < 1e-4,
        "sphere best {}",
        history.last().unwrap()
    );
}

#[test]
fn pso_converges_on_rosenbrock() {
    let cfg = PsoConfig {
        init_range: (-2.0, 2.0),
        ..pso(40, 3000)
    };
    let mut swarm = CpuSwarm::new(Rosenbrock(4), cfg.swarm_params(5), 2);
    let history = swarm.run(3000);
    assert!(
        *history.last().unwrap() < 0.1,
        "rosenbrock best {}",
        history.last().unwrap()
    );
}

#[test]
fn a_host_objective_s_f64_values_decide_the_bests_where_f32_would_tie() {
    let cfg = pso(20, 300);
    cfg.validate(2).unwrap();
    let mut swarm = CpuSwarm::new(LiftedSphere(2), cfg.swarm_params(1), 2);
    let history = swarm.run(cfg.iterations);
    let s = swarm.state();
    assert!(s.gbest_fitness - 1e9 < 1e-6, "{}", s.gbest_fitness - 1e9);
    for &x in s.gbest_position(2) {
        assert!((x - 0.3).abs() < 1e-3, "{x}");
    }
    // Every value above 10⁹ is distinct in f64 and the history falls through them.
    assert!(history.windows(2).all(|w| w[1] <= w[0]));
    assert!(history[0] > history[history.len() - 1]);
}

#[test]
fn gbest_history_never_increases() {
    let mut swarm = CpuSwarm::new(Rosenbrock(6), pso(25, 400).swarm_params(11), 2);
    let history = swarm.run(400);
    assert_eq!(history.len(), 400);
    assert!(history.windows(2).all(|w| w[1] <= w[0]), "history went up");
}

#[test]
fn ring_topology_also_never_increases_and_converges() {
    let cfg = PsoConfig {
        topology: TopologyConfig::Ring { radius: 2 },
        init_range: (-5.0, 5.0),
        ..pso(30, 800)
    };
    let mut swarm = CpuSwarm::new(Sphere(5), cfg.swarm_params(2), 2);
    let history = swarm.run(800);
    assert!(history.windows(2).all(|w| w[1] <= w[0]));
    assert!(*history.last().unwrap() < 1e-3);
}

#[test]
fn target_error_stops_the_run_early() {
    let cfg = PsoConfig {
        target_error: Some(1e-2),
        init_range: (-5.0, 5.0),
        ..pso(30, 5000)
    };
    let mut swarm = CpuSwarm::new(Sphere(3), cfg.swarm_params(4), 1);
    let history = swarm.run(5000);
    assert!(history.len() < 5000);
    assert!(*history.last().unwrap() <= 1e-2);
    assert!(history[..history.len() - 1].iter().all(|&f| f > 1e-2));
    assert!(swarm.finished());
}

fn network_run(
    threads: usize,
    topology: TopologyConfig,
    numerics: Numerics,
) -> (Vec<f64>, psonn::backend::SwarmState) {
    variant_run(threads, (topology, PsoConfig::default().inertia), numerics)
}

fn variant_run(
    threads: usize,
    (topology, inertia): (TopologyConfig, VelocityRule),
    numerics: Numerics,
) -> (Vec<f64>, psonn::backend::SwarmState) {
    let job = TrainJob {
        numerics,
        ..TrainJob::paper(Builtin::Arbitrary, Method::PSO, 42)
    };
    let (data, layout) = job.prepare().unwrap();
    let backend = CpuBackend::new(threads).unwrap();
    let cfg = PsoConfig {
        particles: 37,
        topology,
        inertia,
        ..pso(37, 60)
    };
    let mut swarm = backend
        .start_swarm(SwarmJob {
            objective: Objective::network(&layout, &data.train),
            params: cfg.swarm_params(42),
            resume: None,
        })
        .unwrap();
    let mut history = swarm.run(25).unwrap();
    history.extend(swarm.run(100).unwrap());
    (history, swarm.state().unwrap())
}

#[test]
fn same_seed_gives_a_bit_identical_run_whatever_the_thread_count() {
    for numerics in [Numerics::Exact, Numerics::Fast] {
        for topology in [TopologyConfig::Global, TopologyConfig::Ring { radius: 1 }] {
            let (h1, s1) = network_run(1, topology, numerics);
            let (h2, s2) = network_run(2, topology, numerics);
            let (h5, s5) = network_run(5, topology, numerics);
            assert_eq!(h1.len(), 60);
            let bits = |h: &[f64]| h.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            let what = format!("{numerics:?} {topology:?}");
            assert_eq!(bits(&h1), bits(&h2), "{what}: 1 vs 2 threads");
            assert_eq!(bits(&h1), bits(&h5), "{what}: 1 vs 5 threads");
            assert_eq!(s1, s2);
            assert_eq!(s1, s5);
        }
    }
}

#[test]
fn every_swarm_variant_gives_the_same_run_whatever_the_thread_count() {
    let paper = PsoConfig::default().inertia;
    for variant in [
        (TopologyConfig::VonNeumann, paper),
        (TopologyConfig::Random, paper),
        (
            TopologyConfig::Dms {
                group: 3,
                regroup: 5,
            },
            paper,
        ),
        (TopologyConfig::Nearest { k: 4, p: 2 }, paper),
        (
            TopologyConfig::Global,
            VelocityRule::Competitive { phi: 0.1 },
        ),
        (
            TopologyConfig::Global,
            VelocityRule::Comprehensive {
                start: 0.9,
                end: 0.4,
                gap: 2,
            },
        ),
    ] {
        let (h1, s1) = variant_run(1, variant, Numerics::Exact);
        let (h3, s3) = variant_run(3, variant, Numerics::Exact);
        let bits = |h: &[f64]| h.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&h1), bits(&h3), "{variant:?}: 1 vs 3 threads");
        assert_eq!(s1, s3, "{variant:?}");
    }
}

#[test]
fn fast_numerics_train_the_paper_network_as_well_as_exact_ones() {
    let (exact, _) = network_run(2, TopologyConfig::Global, Numerics::Exact);
    let (fast, _) = network_run(2, TopologyConfig::Global, Numerics::Fast);
    // The first evaluation differs only by rounding; the runs then part ways (PSO amplifies
    // differences) but must end at errors of the same size.
    let rel0 = (exact[0] - fast[0]).abs() / exact[0];
    assert!(rel0 < 2e-6, "initial gbest {} vs {}", exact[0], fast[0]);
    let (e, f) = (exact[exact.len() - 1], fast[fast.len() - 1]);
    assert!(
        f < 0.5 * fast[0],
        "fast run did not descend: {} → {f}",
        fast[0]
    );
    assert!(
        f < 2.0 * e && e < 2.0 * f,
        "final gbest {e} (exact) vs {f} (fast)"
    );
}

#[test]
fn a_resumed_swarm_ends_where_an_uninterrupted_one_does() {
    let job = TrainJob::paper(Builtin::Arbitrary, Method::PSO, 9);
    let (data, layout) = job.prepare().unwrap();
    let backend = CpuBackend::new(2).unwrap();
    let params = pso(20, 80).swarm_params(9);
    let start = |resume| {
        backend
            .start_swarm(SwarmJob {
                objective: Objective::network(&layout, &data.train),
                params: params.clone(),
                resume,
            })
            .unwrap()
    };
    let mut whole = start(None);
    whole.run(80).unwrap();
    let mut first = start(None);
    first.run(33).unwrap();
    let mut second = start(Some(first.state().unwrap()));
    second.run(80).unwrap();
    assert_eq!(whole.state().unwrap(), second.state().unwrap());
}

#[test]
fn backend_evaluation_agrees_with_the_swarm_fitness() {
    let job = TrainJob::paper(Builtin::Arbitrary, Method::PSO, 3);
    let (data, layout) = job.prepare().unwrap();
    let backend = CpuBackend::new(2).unwrap();
    let mut swarm = backend
        .start_swarm(SwarmJob {
            objective: Objective::network(&layout, &data.train),
            params: pso(10, 5).swarm_params(3),
            resume: None,
        })
        .unwrap();
    let state = swarm.state().unwrap();
    let fitness = backend
        .evaluate(&Objective::network(&layout, &data.train), &state.positions)
        .unwrap();
    let widened: Vec<f64> = fitness.iter().map(|&f| f64::from(f)).collect();
    assert_eq!(widened, state.pbest_fitness);
}

#[test]
fn von_neumann_topology_never_increases_and_converges_on_the_sphere() {
    let cfg = PsoConfig {
        topology: TopologyConfig::VonNeumann,
        init_range: (-5.0, 5.0),
        ..pso(49, 800)
    };
    let history = CpuSwarm::new(Sphere(10), cfg.swarm_params(5), 2).run(800);
    assert!(history.windows(2).all(|w| w[1] <= w[0]));
    assert!(*history.last().unwrap() < 1e-4, "{:?}", history.last());
}

#[test]
fn nearest_topology_never_increases_and_converges_on_the_sphere() {
    for p in [1, 2] {
        let cfg = PsoConfig {
            topology: TopologyConfig::Nearest { k: 3, p },
            init_range: (-5.0, 5.0),
            ..pso(40, 800)
        };
        let history = CpuSwarm::new(Sphere(10), cfg.swarm_params(5), 2).run(800);
        assert!(history.windows(2).all(|w| w[1] <= w[0]));
        assert!(
            *history.last().unwrap() < 1e-4,
            "p = {p}: {:?}",
            history.last()
        );
    }
}

#[test]
fn nearest_neighbours_are_the_closest_particles_by_the_chosen_norm() {
    use psonn_fallback::swarm::{nearest_neighbours, Norm};
    // Particle 0 at the origin; 1 is nearer than 2 by Manhattan distance (3 vs 4), farther by
    // Euclidean (3 vs √8); 3 ties with 1 on both and loses to the lower index.
    let x = [0.0, 0.0, 3.0, 0.0, 2.0, 2.0, 0.0, 3.0, 9.0, 9.0];
    let mut out = [0u32; 3];
    nearest_neighbours(&x, 2, 0, Norm::Manhattan, &mut out);
    assert_eq!(out, [1, 3, 2]);
    nearest_neighbours(&x, 2, 0, Norm::Euclidean, &mut out);
    assert_eq!(out, [2, 1, 3]);
    let mut two = [0u32; 2];
    nearest_neighbours(&x, 2, 4, Norm::Euclidean, &mut two);
    assert_eq!(
        two,
        [2, 1],
        "from the far particle: the nearest of the others, itself left out"
    );
}

#[test]
fn a_nearest_neighbourhood_larger_than_the_swarm_or_an_unknown_norm_is_refused() {
    let refused = |topology: &str| {
        let cfg = PsoConfig {
            topology: TopologyConfig::parse(topology, 1).unwrap(),
            ..pso(10, 10)
        };
        cfg.validate(2).unwrap_err().to_string()
    };
    assert!(
        refused("nearest:11").contains("1 to 10 particles"),
        "{}",
        refused("nearest:11")
    );
    assert!(refused("nearest:3:3").contains("p = 1 (Manhattan) or 2 (Euclidean), got 3"));
    assert!(refused("nearest:0").contains("got 0"));
    assert!(TopologyConfig::parse("nearest:x", 1).is_err());
    assert!(TopologyConfig::parse("nearest:3:2:1", 1).is_err());
    assert!(TopologyConfig::parse("nearestx", 1).is_err());
    assert_eq!(
        TopologyConfig::parse("nearest", 1).unwrap(),
        TopologyConfig::Nearest { k: 3, p: 2 }
    );
}

#[test]
fn von_neumann_neighbours_are_the_grid_around_each_particle() {
    // 49 particles: a 7-wide grid; particle 10's neighbours are 9, 11, 3 and 17.
    assert_eq!(psonn_fallback::swarm::von_neumann_width(49), 7);
    assert_eq!(psonn_fallback::swarm::von_neumann_width(48), 6);
    assert_eq!(
        psonn_fallback::swarm::von_neumann_neighbours(10, 49),
        [10, 9, 11, 3, 17]
    );
    assert_eq!(
        psonn_fallback::swarm::von_neumann_neighbours(0, 49),
        [0, 48, 1, 42, 7],
        "indices wrap around"
    );
}

#[test]
fn constriction_converges_on_the_sphere_without_a_velocity_clamp() {
    // Clerc & Kennedy's point: χ keeps the swarm stable with no v_max to lean on.
    let chi = psonn::optim::pso::constriction_factor(2.05, 2.05);
    let cfg = PsoConfig {
        inertia: psonn::optim::VelocityRule::Constriction { chi },
        c1: 2.05,
        c2: 2.05,
        v_max: 1e6,
        init_range: (-5.0, 5.0),
        ..pso(30, 600)
    };
    cfg.validate(10).unwrap();
    let history = CpuSwarm::new(Sphere(10), cfg.swarm_params(7), 2).run(600);
    assert!(*history.last().unwrap() < 1e-6, "{:?}", history.last());
}

fn variant(
    topology: TopologyConfig,
    inertia: Option<VelocityRule>,
    n: usize,
    it: u32,
) -> PsoConfig {
    PsoConfig {
        topology,
        inertia: inertia.unwrap_or(PsoConfig::default().inertia),
        init_range: (-5.0, 5.0),
        ..pso(n, it)
    }
}

fn sphere_run(cfg: &PsoConfig, seed: u64) -> (Vec<f64>, psonn_fallback::SwarmState) {
    cfg.validate(10).unwrap();
    let mut swarm = CpuSwarm::new(Sphere(10), cfg.swarm_params(seed), 2);
    let history = swarm.run(cfg.iterations);
    (history, swarm.state().clone())
}

#[test]
fn random_topology_never_increases_and_converges_on_the_sphere() {
    let (history, _) = sphere_run(&variant(TopologyConfig::Random, None, 40, 800), 5);
    assert!(history.windows(2).all(|w| w[1] <= w[0]));
    assert!(*history.last().unwrap() < 1e-4, "{:?}", history.last());
}

#[test]
fn random_topology_redraws_its_links_after_the_last_iteration_without_improvement() {
    let cfg = variant(TopologyConfig::Random, None, 20, 300);
    cfg.validate(10).unwrap();
    let mut swarm = CpuSwarm::new(Sphere(10), cfg.swarm_params(8), 2);
    let mut gbest = vec![swarm.state().gbest_fitness];
    gbest.extend(swarm.run(300));
    let stalled = (1..gbest.len()).rev().find(|&i| gbest[i] >= gbest[i - 1]);
    assert!(
        stalled.is_some(),
        "no iteration stalled in 300: test too easy"
    );
    assert_eq!(swarm.state().links as usize, stalled.unwrap());
}

#[test]
fn dynamic_multi_swarm_converges_on_the_sphere() {
    let dms = TopologyConfig::Dms {
        group: 3,
        regroup: 5,
    };
    let (history, _) = sphere_run(&variant(dms, None, 45, 800), 5);
    assert!(history.windows(2).all(|w| w[1] <= w[0]));
    assert!(*history.last().unwrap() < 1e-4, "{:?}", history.last());
}

#[test]
fn dynamic_sub_swarms_partition_the_swarm_in_every_epoch() {
    let dms = TopologyConfig::Dms {
        group: 3,
        regroup: 5,
    };
    let params = variant(dms, None, 47, 1000).swarm_params(2);
    let key = psonn_fallback::philox::key(2);
    let members = |p: &psonn_fallback::permutation::Permutation, i: usize| -> Vec<usize> {
        psonn_fallback::swarm::sub_swarm(p, i, 47, 3).collect()
    };
    for iteration in [0, 5, 12, 895] {
        let p = psonn_fallback::swarm::regrouping(key, &params, iteration)
            .expect("before the last tenth");
        // Each particle is in its own group, and every member names the same group: a partition.
        let mut sizes = Vec::new();
        for i in 0..47 {
            let group = members(&p, i);
            assert!(group.contains(&i) && group.len() <= 3);
            for &m in &group {
                assert_eq!(members(&p, m), group, "groups are shared");
            }
            sizes.push(group.len());
        }
        assert_eq!(
            sizes.iter().filter(|&&n| n == 2).count(),
            2,
            "47 = 15 × 3 + 2"
        );
    }
    let late = psonn_fallback::swarm::regrouping(key, &params, 900);
    assert!(late.is_none(), "the last tenth is global-best");
}

#[test]
fn competitive_swarm_converges_on_the_sphere() {
    let cso = Some(VelocityRule::Competitive { phi: 0.1 });
    let (history, _) = sphere_run(&variant(TopologyConfig::Global, cso, 60, 1500), 5);
    assert!(history.windows(2).all(|w| w[1] <= w[0]));
    assert!(*history.last().unwrap() < 1e-4, "{:?}", history.last());
}

#[test]
fn a_competitive_iteration_moves_only_the_loser_of_each_pair() {
    let cso = Some(VelocityRule::Competitive { phi: 0.1 });
    let cfg = variant(TopologyConfig::Global, cso, 45, 10);
    cfg.validate(10).unwrap();
    let mut swarm = CpuSwarm::new(Sphere(10), cfg.swarm_params(4), 1);
    let before = swarm.state().clone();
    swarm.run(1);
    let after = swarm.state();
    let moved: Vec<usize> = (0..45)
        .filter(|&i| {
            before.positions[i * 10..(i + 1) * 10] != after.positions[i * 10..(i + 1) * 10]
        })
        .collect();
    assert_eq!(moved.len(), 22, "45 particles: 22 pairs, one passes");
    let pairs = psonn_fallback::permutation::Permutation::new(
        45,
        1,
        psonn_fallback::permutation::Purpose::Compete,
        psonn_fallback::philox::key(4),
    );
    for &i in &moved {
        let o = psonn_fallback::swarm::opponent(&pairs, i, 45).unwrap();
        assert!(
            before.pbest_fitness[o] <= before.pbest_fitness[i],
            "{i} lost to {o}"
        );
        assert!(!moved.contains(&o), "{i} and its opponent {o} both moved");
    }
    assert_eq!(
        after.positions, after.pbest_positions,
        "no memory: bests are positions"
    );
}

/// The sphere, made slow on the first thread that evaluates on it: a worker on a busy core.
#[derive(Default)]
struct SlowOnOneThread {
    slow: std::sync::Mutex<Option<std::thread::ThreadId>>,
    calls: std::sync::Mutex<std::collections::HashMap<std::thread::ThreadId, usize>>,
}

impl HostObjective for SlowOnOneThread {
    fn dims(&self) -> usize {
        4
    }
    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        let me = std::thread::current().id();
        let slow = *self.slow.lock().unwrap().get_or_insert(me) == me;
        if slow {
            std::thread::sleep(std::time::Duration::from_micros(300));
        }
        *self.calls.lock().unwrap().entry(me).or_default() += fitness.len();
        Sphere(4).evaluate(positions, fitness);
    }
}

#[test]
fn a_slow_worker_leaves_its_particles_to_the_others_and_the_run_keeps_its_bits() {
    let cfg = pso(20, 30);
    let mut alone = CpuSwarm::new(Sphere(4), cfg.swarm_params(6), 1);
    let expected = alone.run(30);
    let mut shared = CpuSwarm::new(SlowOnOneThread::default(), cfg.swarm_params(6), 2);
    // Only the run's moves count: the first evaluating thread from here on is the slow one.
    *shared.objective().slow.lock().unwrap() = None;
    shared.objective().calls.lock().unwrap().clear();
    let history = shared.run(30);
    let bits = |h: &[f64]| h.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&history), bits(&expected));
    assert_eq!(shared.state(), alone.state());
    let calls = shared.objective().calls.lock().unwrap();
    let most = calls.values().copied().max().unwrap();
    // Without sharing each worker would move its own 10 particles every iteration.
    assert!(most > 10 * 30 + 100, "the fast worker moved {most} of 600");
}

#[test]
fn a_run_paused_at_stop_after_ends_as_a_stop_not_as_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let mut job = TrainJob::paper(Builtin::Arbitrary, Method::PSO, 5);
    job.pso = pso(10, 50);
    job.control.checkpoint_dir = Some(dir.path().to_path_buf());
    job.control.stop_after = Some(20);
    let backend = CpuBackend::new(1).unwrap();
    let ended = job.run(&backend, &mut |_| {}).unwrap_err();
    assert!(matches!(ended, psonn::Error::Stopped), "{ended}");
    assert!(!ended.is_bad_input());
    assert!(dir.path().join(psonn::optim::checkpoint::FILE).exists());
}

#[test]
fn a_replaced_particle_becomes_the_global_best_when_it_is_better() {
    let cfg = PsoConfig {
        init_range: (-5.0, 5.0),
        ..pso(20, 100)
    };
    let mut swarm = CpuSwarm::new(Sphere(4), cfg.swarm_params(9), 2);
    swarm.run(3);
    let velocities = swarm.state().velocities.clone();
    swarm.replace(&[psonn_fallback::Replacement {
        index: 7,
        position: vec![0.0; 4],
        fitness: 0.0,
    }]);
    let s = swarm.state();
    assert_eq!((s.gbest_index, s.gbest_fitness), (7, 0.0));
    assert_eq!(&s.positions[28..32], &[0.0; 4]);
    assert_eq!(&s.pbest_positions[28..32], &[0.0; 4]);
    assert_eq!(s.velocities, velocities, "velocities are kept");
    assert_eq!(s.iteration, 3, "a replacement is not an iteration");
}

#[test]
fn replacing_the_global_best_by_a_worse_point_hands_the_lead_on() {
    let mut swarm = CpuSwarm::new(Sphere(4), pso(20, 100).swarm_params(9), 1);
    swarm.run(3);
    let s = swarm.state().clone();
    let leader = s.gbest_index as usize;
    swarm.replace(&[psonn_fallback::Replacement {
        index: leader,
        position: vec![9.0; 4],
        fitness: 324.0,
    }]);
    let mut rest = s.pbest_fitness.clone();
    rest[leader] = 324.0;
    let (next, f) =
        rest.iter().enumerate().fold(
            (0, f64::INFINITY),
            |b, (i, &f)| if f < b.1 { (i, f) } else { b },
        );
    let after = swarm.state();
    assert_eq!((after.gbest_index as usize, after.gbest_fitness), (next, f));
    assert_ne!(next, leader);
}

/// Liang et al.'s setting on 10-D Rastrigin: 10 particles in [−5.12, 5.12]¹⁰, v_max 20 % of the
/// range; gbest PSO with the same swarm, inertia and evaluations beside it.
fn rastrigin_run(inertia: VelocityRule, (c1, c2): (f32, f32), seed: u64) -> f64 {
    let cfg = PsoConfig {
        particles: 10,
        iterations: 3000,
        inertia,
        c1,
        c2,
        v_max: 0.2 * 10.24,
        bounds: Some((-5.12, 5.12)),
        init_range: (-5.12, 5.12),
        ..Default::default()
    };
    cfg.validate(10).unwrap();
    let mut swarm = CpuSwarm::new(Rastrigin(10), cfg.swarm_params(seed), 2);
    *swarm.run(cfg.iterations).last().unwrap()
}

#[test]
fn comprehensive_learning_escapes_rastrigin_s_local_minima_where_gbest_stalls() {
    let clpso = VelocityRule::Comprehensive {
        start: 0.9,
        end: 0.4,
        gap: 7,
    };
    let gbest = PsoConfig::default().inertia;
    let seeds = 1..=8u64;
    let cl: Vec<f64> = seeds
        .clone()
        .map(|s| rastrigin_run(clpso, (1.494_45, 0.0), s))
        .collect();
    let gb: Vec<f64> = seeds.map(|s| rastrigin_run(gbest, (2.0, 2.0), s)).collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    eprintln!("10-D Rastrigin after 3,000 iterations of 10 particles: CLPSO {cl:?}, gbest {gb:?}");
    assert!(mean(&cl) < 0.25 * mean(&gb), "CLPSO {cl:?} vs gbest {gb:?}");
    assert!(
        cl.iter().filter(|&&f| f < 1e-6).count() >= 6,
        "CLPSO finds the global minimum in most runs: {cl:?}"
    );
}

#[test]
fn a_swarm_with_new_coefficients_moves_as_one_resumed_with_them() {
    let cfg = PsoConfig {
        bounds: Some((-5.0, 5.0)),
        init_range: (-5.0, 5.0),
        ..pso(20, 60)
    };
    let backend = CpuBackend::new(2).unwrap();
    let start = |params, resume| {
        backend
            .start_swarm(SwarmJob {
                objective: Objective::Host {
                    name: "the sphere",
                    objective: &Sphere(6),
                },
                params,
                resume,
            })
            .unwrap()
    };
    let mut retuned = start(cfg.swarm_params(4), None);
    retuned.run(15).unwrap();
    let mid = retuned.state().unwrap();
    retuned.set_coefficients(0.5, 1.25, 1.75).unwrap();
    let after = retuned.run(20).unwrap();
    let mut params = cfg.swarm_params(4);
    (params.inertia, params.c1, params.c2) = (psonn_fallback::Inertia::Constant(0.5), 1.25, 1.75);
    let mut resumed = start(params, Some(mid.clone()));
    let bits = |h: &[f64]| h.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&after), bits(&resumed.run(20).unwrap()));
    assert_eq!(retuned.state().unwrap(), resumed.state().unwrap());
    // The old coefficients would have moved it elsewhere.
    let mut unchanged = start(cfg.swarm_params(4), Some(mid));
    unchanged.run(20).unwrap();
    assert_ne!(unchanged.state().unwrap(), retuned.state().unwrap());
}
