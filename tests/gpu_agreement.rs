//! CPU and GPU agree. On Vulkan lavapipe (the CI adapter, [`Agreement::BitIdentical`]) every
//! particle's fitness and whole PSO runs are bit-identical; on other adapters (hardware GPUs,
//! Mesa's GL driver) fitness must agree within [`HARDWARE_ULP`] ULP or [`HARDWARE_REL`]
//! relative, and the whole-run checks do not apply.
//!
//! Without an adapter these tests skip, counted in one notice on stderr when the binary exits,
//! unless `PSONN_REQUIRE_GPU=1`, under which a missing adapter fails them. The widest layers
//! (slow to compile on Mesa's GL driver) run under `PSONN_HEAVY_TESTS=1`. One device per test
//! process; tests take it in turn.

mod common;

use std::sync::{Mutex, MutexGuard, OnceLock};

use rand::{rngs::StdRng, Rng, SeedableRng};

use psonn::backend::cpu::CpuBackend;
use psonn::backend::gpu::{EvalShape, GpuBackend};
use psonn::backend::{Agreement, Backend, Objective, SeriesBatch, SwarmJob, SwarmState};
use psonn::data::Samples;
use psonn::net::{self, MlpLayout, Numerics, OutputActivation};
use psonn::optim::{Driver, PsoConfig, Schedule, TopologyConfig, VelocityRule, WallsConfig};
use psonn::BackendError;

use common::skips;

/// Real-GPU bound: ULP distance allowed per particle fitness…
const HARDWARE_ULP: u32 = 4;
/// …or relative difference, whichever is looser (fused multiply-adds and other rounding).
const HARDWARE_REL: f32 = 1e-6;
/// Fast numerics (FMA), on any adapter and on the CPU against the exact numerics: relative
/// difference of a particle's fitness (measured on lavapipe and this CPU over [`CASES`]:
/// ≤ 2.3e-7 for linear outputs, ≤ 3.0e-7 for sigmoid outputs; an earlier table reached 6.7e-7)…
const FAST_REL: f32 = 2e-6;
/// …or, for a near-perfect fit whose small E_T comes from cancellation (errors of ±1e-3 on the
/// normalised scale), the absolute difference per sample and output (measured ≤ 4.2e-11, except
/// 6.7e-10 on 2-64-64-64-2, whose wide sums round more; the relative difference there reached
/// 3.8e-3). The margin on the deep net is thin: a real GPU may need this bound revisited.
const FAST_ABS_PER_TERM: f32 = 1e-9;

fn gpu() -> Option<MutexGuard<'static, GpuBackend>> {
    static GPU: OnceLock<Option<Mutex<GpuBackend>>> = OnceLock::new();
    let slot = GPU.get_or_init(|| match GpuBackend::new(None, false) {
        Ok(g) => {
            // CI names the API it means to test; the adapter must be on it.
            if let (true, Ok(wanted)) = (skips::gpu_required(), std::env::var("WGPU_BACKEND")) {
                let backend = g.info().graphics_backend.unwrap_or_default();
                assert!(
                    backend.eq_ignore_ascii_case(&wanted),
                    "WGPU_BACKEND={wanted} but the adapter is on {backend}"
                );
            }
            Some(Mutex::new(g))
        }
        Err(e) => {
            assert!(
                !skips::gpu_required(),
                "PSONN_REQUIRE_GPU=1 but no adapter: {e}"
            );
            None
        }
    });
    let guard = slot
        .as_ref()
        .map(|m| m.lock().unwrap_or_else(|p| p.into_inner()));
    if guard.is_none() {
        skips::no_adapter("the CPU-GPU agreement checks", "GpuBackend::new found none");
    }
    guard
}

/// The shared device when it promises bit identity with the CPU (Vulkan lavapipe); otherwise the
/// check is counted as not applying here.
fn bit_identical_gpu() -> Option<MutexGuard<'static, GpuBackend>> {
    let g = gpu()?;
    if is_bit_identical(&g) {
        return Some(g);
    }
    skips::not_here(&format!(
        "whole-run bit identity is promised on Vulkan lavapipe only, not on {} ({})",
        g.adapter_name(),
        g.info().graphics_backend.unwrap_or_default()
    ));
    None
}

fn is_cpu_driver(g: &GpuBackend) -> bool {
    g.info().kind == "software-gpu"
}

fn is_bit_identical(g: &GpuBackend) -> bool {
    g.agreement() == Agreement::BitIdentical
}

fn ulp_gap(a: f32, b: f32) -> u32 {
    (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs() as u32
}

fn assert_fitness_agrees(g: &GpuBackend, cpu: &[f32], gpu: &[f32], what: &str) {
    assert_eq!(cpu.len(), gpu.len());
    for (i, (&c, &d)) in cpu.iter().zip(gpu).enumerate() {
        if is_bit_identical(g) {
            assert_eq!(
                c.to_bits(),
                d.to_bits(),
                "{what}: particle {i}: cpu {c:e} gpu {d:e} ({} ULP)",
                ulp_gap(c, d)
            );
        } else {
            let rel = (c - d).abs() / c.abs().max(f32::MIN_POSITIVE);
            assert!(
                ulp_gap(c, d) <= HARDWARE_ULP || rel <= HARDWARE_REL,
                "{what}: particle {i}: cpu {c:e} gpu {d:e} ({} ULP, {rel:e} relative)",
                ulp_gap(c, d)
            );
        }
    }
}

fn random_case(
    rng: &mut StdRng,
    layers: &[usize],
    samples: usize,
    particles: usize,
    scale: f32,
) -> (Samples, Vec<f32>) {
    let (n_in, n_out) = (layers[0], layers[layers.len() - 1]);
    let data = Samples {
        x: (0..samples * n_in).map(|_| rng.random::<f32>()).collect(),
        y: (0..samples * n_out).map(|_| rng.random::<f32>()).collect(),
        len: samples,
    };
    let dims: usize = layers.windows(2).map(|w| (w[0] + 1) * w[1]).sum();
    let positions = (0..particles * dims)
        .map(|_| rng.random_range(-scale..scale))
        .collect();
    (data, positions)
}

/// The fitness of `positions` of `net` on `data` on the CPU and on the GPU.
fn on_both(
    cpu: &CpuBackend,
    g: &GpuBackend,
    net: &MlpLayout,
    data: &Samples,
    positions: &[f32],
) -> (Vec<f32>, Vec<f32>) {
    let objective = Objective::network(net, data);
    (
        cpu.evaluate(&objective, positions).unwrap(),
        g.evaluate(&objective, positions).unwrap(),
    )
}

fn layout(layers: &[usize], gain: f32, output: OutputActivation) -> MlpLayout {
    net::layout(layers, gain, output).unwrap()
}

/// (layers, gain λ, output activation, samples, particles, weight scale).
type Case = (&'static [usize], f32, OutputActivation, usize, usize, f32);

/// Random swarms for the agreement tests: saturating weights, several λ, deeper nets, sizes
/// that are not multiples of the workgroup.
const CASES: &[Case] = &[
    (&[2, 20, 2], 1.0, OutputActivation::Linear, 60, 45, 1.0),
    (&[2, 20, 2], 1.0, OutputActivation::Linear, 130, 333, 50.0),
    (&[2, 20, 2], 0.3, OutputActivation::Sigmoid, 1, 7, 5.0),
    (&[2, 20, 2], 4.0, OutputActivation::Linear, 37, 100, 2.0),
    (&[2, 20, 20, 2], 1.5, OutputActivation::Linear, 100, 65, 3.0),
    (
        &[3, 7, 5, 1],
        2.0,
        OutputActivation::Sigmoid,
        200,
        129,
        50.0,
    ),
    (&[1, 64, 1], 1.0, OutputActivation::Linear, 64, 1, 1.0),
    (&[2, 64, 64, 1], 1.0, OutputActivation::Linear, 64, 3, 2.0),
    (&[2, 40, 40, 2], 0.7, OutputActivation::Sigmoid, 100, 5, 3.0),
    (
        &[2, 64, 64, 64, 2],
        1.0,
        OutputActivation::Linear,
        130,
        2,
        1.0,
    ),
];

#[test]
fn fitness_agrees_for_random_networks_gains_and_sizes() {
    let Some(g) = gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let mut rng = StdRng::seed_from_u64(7);
    for &(layers, gain, output, samples, particles, scale) in CASES {
        let net = layout(layers, gain, output);
        let (data, positions) = random_case(&mut rng, layers, samples, particles, scale);
        let (c, d) = on_both(&cpu, &g, &net, &data, &positions);
        assert_fitness_agrees(
            &g,
            &c,
            &d,
            &format!("{layers:?} λ={gain} {output:?} {samples} samples ±{scale}"),
        );
    }
}

/// Data sets of several 1024-sample segments (the unit the split shape divides by), on nets small
/// enough that one invocation per particle stays under lavapipe's loop cap.
const SEGMENTED_CASES: &[Case] = &[
    (&[2, 5, 1], 1.0, OutputActivation::Linear, 2300, 9, 3.0),
    (&[1, 3, 2], 2.0, OutputActivation::Sigmoid, 1025, 70, 50.0),
    (&[1, 1, 1], 0.5, OutputActivation::Linear, 2500, 3, 1.0),
];

/// Runs `check` with the shared device fixed to each kernel shape in turn, then back to auto.
fn in_every_shape(g: &mut GpuBackend, mut check: impl FnMut(&GpuBackend, EvalShape)) {
    for shape in EvalShape::ALL {
        g.set_eval_shape(Some(shape));
        check(g, shape);
    }
    g.set_eval_shape(None);
}

#[test]
fn every_kernel_shape_gives_the_same_fitness() {
    let Some(mut g) = gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let mut rng = StdRng::seed_from_u64(8);
    let cases: Vec<_> = CASES
        .iter()
        .chain(SEGMENTED_CASES)
        .map(|&(layers, gain, output, samples, particles, scale)| {
            let net = layout(layers, gain, output);
            let (data, positions) = random_case(&mut rng, layers, samples, particles, scale);
            let c = cpu
                .evaluate(&Objective::network(&net, &data), &positions)
                .unwrap();
            (net, data, positions, c)
        })
        .collect();
    in_every_shape(&mut g, |g, shape| {
        let mut ran = 0;
        for (net, data, positions, c) in &cases {
            let what = format!("{shape:?}: {:?} on {} samples", net.layers, data.len);
            match g.evaluate(&Objective::network(net, data), positions) {
                Ok(d) => {
                    assert_fitness_agrees(g, c, &d, &what);
                    ran += 1;
                }
                // A CPU driver refuses a shape whose invocation would loop past its cap.
                Err(e) if is_cpu_driver(g) && e.to_string().contains("ends shader loops") => {}
                Err(e) => panic!("{what}: {e}"),
            }
        }
        // On lavapipe one invocation per particle loops too long for the widest nets.
        assert!(ran >= 9, "{shape:?}: only {ran} cases ran");
    });
}

#[test]
fn pso_runs_are_bit_identical_in_every_kernel_shape() {
    let Some(mut g) = bit_identical_gpu() else {
        return;
    };
    let cpu = CpuBackend::new(2).unwrap();
    // The paper's net on one segment, and a small net on three.
    let jobs = [
        (&[2, 20, 2][..], 60, 45, 30),
        (&[1, 2, 1][..], 2100, 20, 12),
    ];
    for (layers, samples, particles, iterations) in jobs {
        let net = layout(layers, 1.0, OutputActivation::Linear);
        let (data, _) = random_case(&mut StdRng::seed_from_u64(12), layers, samples, 0, 1.0);
        let cfg = PsoConfig {
            particles,
            iterations,
            ..Default::default()
        };
        let (hc, sc) = run(&cpu, &net, &data, &cfg, None, &[iterations]);
        in_every_shape(&mut g, |g, shape| {
            let (hg, sg) = run(g, &net, &data, &cfg, None, &[iterations]);
            assert_eq!(
                bits(&hc),
                bits(&hg),
                "{shape:?} {layers:?}: histories differ"
            );
            assert_eq!(sc, sg, "{shape:?} {layers:?}: final states differ");
        });
    }
}

#[test]
fn chunked_evaluation_equals_one_dispatch() {
    let Some(g) = gpu() else { return };
    let net = layout(&[2, 20, 2], 1.0, OutputActivation::Linear);
    let (data, positions) = random_case(&mut StdRng::seed_from_u64(3), &[2, 20, 2], 90, 50, 2.0);
    let whole = g
        .evaluate(&Objective::network(&net, &data), &positions)
        .unwrap();
    // A binding of 7 particles forces 8 chunks.
    let small = tiny_bindings(7);
    let chunked = small
        .evaluate(&Objective::network(&net, &data), &positions)
        .unwrap();
    assert_eq!(whole, chunked);
    drop(g);
}

/// A backend of its own whose storage bindings hold `particles` particles of 2-20-2 at most.
fn tiny_bindings(particles: u64) -> GpuBackend {
    GpuBackend::new(None, false)
        .unwrap()
        .with_max_binding(particles * 102 * 4 + 4)
}

/// Runs `params` as one batch to the end through the run driver: each swarm's history (as the
/// backend's f32 values) and final state.
fn run_batch(
    backend: &dyn Backend,
    net: &MlpLayout,
    data: &Samples,
    params: &[psonn::backend::SwarmParams],
) -> Vec<(Vec<f64>, SwarmState)> {
    let mut batch = backend
        .start_batch(Objective::network(net, data), params)
        .unwrap();
    let stop = psonn::optim::stop::StopSignal::new();
    Driver::new(Schedule::every(u32::MAX, 256), &stop)
        .run_batch(&mut *batch, &mut |_| {})
        .unwrap()
}

/// Runs swarms of (particles, seed) as one batch on `g` and one by one on the CPU: each must
/// move exactly as it would alone.
fn assert_batch_moves_as_alone(
    g: &GpuBackend,
    net: &MlpLayout,
    data: &Samples,
    swarms: &[(usize, u64)],
    iterations: u32,
    (topology, inertia): (TopologyConfig, VelocityRule),
) {
    let params: Vec<_> = swarms
        .iter()
        .map(|&(particles, seed)| {
            PsoConfig {
                particles,
                iterations,
                topology,
                inertia,
                ..Default::default()
            }
            .swarm_params(seed)
        })
        .collect();
    let batched = run_batch(g, net, data, &params);
    let alone = run_batch(&CpuBackend::new(2).unwrap(), net, data, &params);
    for (k, ((hb, sb), (ha, sa))) in batched.iter().zip(&alone).enumerate() {
        assert_eq!(hb.len(), iterations as usize + 1, "swarm {k}");
        assert_eq!(bits(hb), bits(ha), "{topology:?} swarm {k}: history");
        assert_eq!(sb, sa, "{topology:?} swarm {k}: state");
    }
}

#[test]
fn a_swarm_larger_than_one_binding_runs_in_chunks_with_the_same_bits() {
    let Some(g) = bit_identical_gpu() else { return };
    drop(g);
    // 45 particles in chunks of 7, and a batch of four swarms whose chunks cut across swarms.
    let small = tiny_bindings(7);
    let cpu = CpuBackend::new(2).unwrap();
    let net = layout(&[2, 20, 2], 1.0, OutputActivation::Linear);
    let (data, _) = random_case(&mut StdRng::seed_from_u64(14), &[2, 20, 2], 60, 0, 1.0);
    let cfg = PsoConfig {
        particles: 45,
        iterations: 30,
        bounds: Some((-3.0, 3.0)),
        ..Default::default()
    };
    let (hc, sc) = run(&cpu, &net, &data, &cfg, None, &[30]);
    let (hg, sg) = run(&small, &net, &data, &cfg, None, &[11, 19]);
    assert_eq!(bits(&hc), bits(&hg), "histories differ");
    assert_eq!(sc, sg, "final states differ");
    let swarms = [(5, 1), (12, 2), (9, 3), (20, 4)];
    assert_batch_moves_as_alone(
        &small,
        &net,
        &data,
        &swarms,
        20,
        (TopologyConfig::Global, PsoConfig::default().inertia),
    );
}

#[test]
fn dispatches_on_two_dimensional_grids_give_the_same_bits() {
    let Some(g) = bit_identical_gpu() else { return };
    drop(g);
    // Three workgroups per dimension: every grid of more than three is 2-D, with idle
    // workgroups past the end.
    let mut narrow = GpuBackend::new(None, false).unwrap().with_max_workgroups(3);
    let cpu = CpuBackend::new(2).unwrap();
    let mut rng = StdRng::seed_from_u64(15);
    let net = layout(&[2, 20, 2], 1.0, OutputActivation::Linear);
    let (data, positions) = random_case(&mut rng, &[2, 20, 2], 1100, 333, 2.0);
    let expected = cpu
        .evaluate(&Objective::network(&net, &data), &positions)
        .unwrap();
    let cfg = PsoConfig {
        particles: 45,
        iterations: 10,
        ..Default::default()
    };
    let (short, _) = random_case(&mut rng, &[2, 20, 2], 60, 0, 1.0);
    let (hc, sc) = run(&cpu, &net, &short, &cfg, None, &[10]);
    in_every_shape(&mut narrow, |g, shape| {
        match g.evaluate(&Objective::network(&net, &data), &positions) {
            Ok(d) => assert_eq!(bits(&expected), bits(&d), "{shape:?}: fitness"),
            Err(e) => assert!(
                e.to_string().contains("ends shader loops"),
                "{shape:?}: {e}"
            ),
        }
        let (hg, sg) = run(g, &net, &short, &cfg, None, &[10]);
        assert_eq!(bits(&hc), bits(&hg), "{shape:?}: history");
        assert_eq!(sc, sg, "{shape:?}: state");
    });
}

#[test]
fn swarms_past_one_reduction_block_find_the_cpus_global_best() {
    let Some(g) = bit_identical_gpu() else { return };
    // 4,096 particles to a reduction block: 9,000 is three blocks, the last partial; a batch
    // mixes one-block and several-block swarms.
    let net = layout(&[2, 3, 1], 1.0, OutputActivation::Linear);
    let (data, _) = random_case(&mut StdRng::seed_from_u64(16), &[2, 3, 1], 20, 0, 1.0);
    let swarms = [(9000, 1), (300, 2), (5000, 3)];
    assert_batch_moves_as_alone(
        &g,
        &net,
        &data,
        &swarms,
        6,
        (TopologyConfig::Global, PsoConfig::default().inertia),
    );
}

fn expect_too_large(backend: &GpuBackend, cfg: &PsoConfig) -> (String, u64, u64) {
    let net = layout(&[2, 20, 2], 1.0, OutputActivation::Linear);
    let (data, _) = random_case(&mut StdRng::seed_from_u64(1), &[2, 20, 2], 10, 0, 1.0);
    let job = SwarmJob {
        objective: Objective::network(&net, &data),
        params: cfg.swarm_params(1),
        resume: None,
    };
    match backend.start_swarm(job).map(|_| ()) {
        Err(BackendError::TooLarge {
            what,
            needed,
            available,
        }) => (what, needed, available),
        Err(e) => panic!("expected TooLarge, got {e}"),
        Ok(()) => panic!("expected TooLarge, got a swarm"),
    }
}

#[test]
fn a_particle_too_large_for_a_binding_is_refused_before_any_work() {
    let Some(g) = gpu() else { return };
    drop(g);
    let small = GpuBackend::new(None, false).unwrap().with_max_binding(256);
    let (what, needed, available) = expect_too_large(&small, &PsoConfig::default());
    assert!(what.contains("one particle"), "{what}");
    assert_eq!((needed, available), (102 * 4, 256));
}

#[test]
fn a_local_competitive_or_comprehensive_swarm_past_one_binding_is_refused_before_any_work() {
    let Some(g) = gpu() else { return };
    drop(g);
    let cfg = PsoConfig {
        topology: TopologyConfig::Ring { radius: 1 },
        ..Default::default()
    };
    let (what, needed, available) = expect_too_large(&tiny_bindings(7), &cfg);
    assert!(what.contains("local topology"), "{what}");
    assert_eq!((needed, available), (45 * 102 * 4, 7 * 102 * 4 + 4));
    let competitive = PsoConfig {
        inertia: VelocityRule::Competitive { phi: 0.1 },
        ..Default::default()
    };
    let (what, _, _) = expect_too_large(&tiny_bindings(7), &competitive);
    assert!(what.contains("competitive rule"), "{what}");
    let comprehensive = PsoConfig {
        inertia: VelocityRule::Comprehensive {
            start: 0.9,
            end: 0.4,
            gap: 7,
        },
        c2: 0.0,
        ..Default::default()
    };
    let (what, _, _) = expect_too_large(&tiny_bindings(7), &comprehensive);
    assert!(what.contains("comprehensive learning"), "{what}");
}

#[test]
fn layers_of_every_width_the_cpu_takes_agree() {
    let Some(g) = gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let mut rng = StdRng::seed_from_u64(9);
    // One case per compiled width (64, 256, 1024, 4096), each just past the narrower one; few
    // samples, so one invocation stays under lavapipe's loop cap.
    let cases: [(&[usize], usize); 4] = [
        (&[2, 65, 2], 70),
        (&[1, 300, 1], 5),
        (&[2, 1025, 1], 3),
        (&[3, 4096, 2], 2),
    ];
    for (layers, samples) in cases {
        // Mesa's GL driver takes minutes to compile the two widest kernels.
        if layers[1] > 1024 && !skips::heavy() {
            skips::not_here(&format!(
                "{layers:?} runs under PSONN_HEAVY_TESTS=1 (slow to compile on some drivers)"
            ));
            continue;
        }
        let net = layout(layers, 1.0, OutputActivation::Sigmoid);
        let (data, positions) = random_case(&mut rng, layers, samples, 3, 2.0);
        let (c, d) = on_both(&cpu, &g, &net, &data, &positions);
        assert_fitness_agrees(&g, &c, &d, &format!("{layers:?}"));
    }
}

fn run(
    backend: &dyn Backend,
    net: &MlpLayout,
    data: &Samples,
    cfg: &PsoConfig,
    resume: Option<SwarmState>,
    chunks: &[u32],
) -> (Vec<f64>, SwarmState) {
    let mut swarm = backend
        .start_swarm(SwarmJob {
            objective: Objective::network(net, data),
            params: cfg.swarm_params(2024),
            resume,
        })
        .unwrap();
    let mut history = Vec::new();
    for &k in chunks {
        history.extend(swarm.run(k).unwrap());
    }
    (history, swarm.state().unwrap())
}

/// A float's bits: f32 positions and fitness as the kernels compute them, f64 bests and
/// histories as the swarm keeps them.
trait Bits: Copy {
    type Of: PartialEq + std::fmt::Debug;
    fn of(self) -> Self::Of;
}

impl Bits for f32 {
    type Of = u32;
    fn of(self) -> u32 {
        self.to_bits()
    }
}

impl Bits for f64 {
    type Of = u64;
    fn of(self) -> u64 {
        self.to_bits()
    }
}

fn bits<T: Bits>(h: &[T]) -> Vec<T::Of> {
    h.iter().map(|&f| f.of()).collect()
}

/// A swarm of `particles` for `iterations` under every topology and velocity rule, positions
/// clamped to [-3, 3].
fn every_rule(particles: usize, iterations: u32) -> Vec<PsoConfig> {
    let chi = psonn::optim::pso::constriction_factor(2.05, 2.05);
    let base = PsoConfig {
        particles,
        iterations,
        bounds: Some((-3.0, 3.0)),
        ..Default::default()
    };
    let topologies = [
        TopologyConfig::Global,
        TopologyConfig::Ring { radius: 2 },
        TopologyConfig::VonNeumann,
        TopologyConfig::Random,
        // Regrouped every 5 iterations, global-best from iteration 45 on.
        TopologyConfig::Dms {
            group: 3,
            regroup: 5,
        },
        TopologyConfig::Nearest { k: 3, p: 2 },
        TopologyConfig::Nearest { k: 5, p: 1 },
    ];
    let mut all: Vec<PsoConfig> = topologies
        .into_iter()
        .map(|topology| PsoConfig {
            topology,
            ..base.clone()
        })
        .collect();
    all.push(PsoConfig {
        inertia: VelocityRule::Constriction { chi },
        c1: 2.05,
        c2: 2.05,
        ..base.clone()
    });
    all.push(PsoConfig {
        init_velocity: (-0.2, 0.3),
        ..base.clone()
    });
    // Fast particles started anywhere in the box: many moves meet a wall.
    let walled = |walls| PsoConfig {
        walls,
        v_max: 4.0,
        init_range: (-3.0, 3.0),
        ..base.clone()
    };
    all.push(walled(WallsConfig::Clamp));
    all.push(walled(WallsConfig::Periodic));
    all.push(PsoConfig {
        inertia: VelocityRule::Competitive { phi: 0.1 },
        ..walled(WallsConfig::Periodic)
    });
    all.push(PsoConfig {
        inertia: VelocityRule::Competitive { phi: 0.1 },
        ..base.clone()
    });
    let comprehensive = |gap| VelocityRule::Comprehensive {
        start: 0.9,
        end: 0.4,
        gap,
    };
    all.push(PsoConfig {
        inertia: comprehensive(7),
        c1: 1.494_45,
        c2: 0.0,
        ..base.clone()
    });
    // Exemplars drawn again every other iteration, particles meeting periodic walls.
    all.push(PsoConfig {
        inertia: comprehensive(2),
        c1: 1.494_45,
        c2: 0.0,
        ..walled(WallsConfig::Periodic)
    });
    all
}

/// The first particle whose `rows` (`dims` values each) differ, and the first dimension.
fn first_difference(a: &[f32], b: &[f32], dims: usize) -> Option<(usize, usize)> {
    let i = a
        .iter()
        .zip(b)
        .position(|(x, y)| x.to_bits() != y.to_bits())?;
    Some((i / dims, i % dims))
}

#[test]
fn one_iteration_agrees_kernel_by_kernel_under_every_rule() {
    let Some(g) = bit_identical_gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let net = layout(&[2, 20, 2], 1.0, OutputActivation::Linear);
    let dims = net.params();
    let (data, _) = random_case(&mut StdRng::seed_from_u64(21), &[2, 20, 2], 60, 0, 1.0);
    for cfg in every_rule(45, 50) {
        cfg.validate(dims).unwrap();
        let rule = format!("{:?} / {:?}", cfg.topology, cfg.inertia);
        // Both start from the same mid-run state, so one step tests one step.
        let (_, mid) = run(&cpu, &net, &data, &cfg, None, &[10]);
        let (_, c) = run(&cpu, &net, &data, &cfg, Some(mid.clone()), &[1]);
        let (_, d) = run(&*g, &net, &data, &cfg, Some(mid), &[1]);
        // pso_update.wgsl against fallback/src/pso_update.rs (eqs. 1–2).
        let update = first_difference(&c.velocities, &d.velocities, dims).or(first_difference(
            &c.positions,
            &d.positions,
            dims,
        ));
        assert_eq!(
            update, None,
            "{rule}: the update kernel moved (particle, dim) apart"
        );
        // pbest_update of pso_bests.wgsl against the CPU swarm's phase (B).
        assert_eq!(
            bits(&c.pbest_fitness),
            bits(&d.pbest_fitness),
            "{rule}: the personal-best fitness differs"
        );
        let bests = first_difference(&c.pbest_positions, &d.pbest_positions, dims);
        assert_eq!(
            bests, None,
            "{rule}: the personal-best kernel kept other rows"
        );
        // gbest_reduce against phase (C).
        assert_eq!(
            (c.gbest_index, c.gbest_fitness.to_bits(), c.links),
            (d.gbest_index, d.gbest_fitness.to_bits(), d.links),
            "{rule}: the global-best reduction differs"
        );
        // exemplar_refresh and the stall counts against exemplars.rs and phase (B).
        assert_eq!(
            (&c.exemplars, &c.stalls),
            (&d.exemplars, &d.stalls),
            "{rule}: the exemplars or stall counts differ"
        );
        assert_eq!((c.iteration, d.iteration), (11, 11), "{rule}");
    }
}

/// Runs `cfg` on `backend` for 5 iterations, replaces particle 3 (by a point next to the global
/// best) and particle 40 (by its personal best moved away), and runs 10 more: the state after
/// the replacement and at the end.
fn replaced_run(
    backend: &dyn Backend,
    cpu: &CpuBackend,
    (net, data): (&MlpLayout, &Samples),
    cfg: &PsoConfig,
) -> (SwarmState, SwarmState) {
    let objective = Objective::network(net, data);
    let mut swarm = backend
        .start_swarm(SwarmJob {
            objective: objective.clone(),
            params: cfg.swarm_params(77),
            resume: None,
        })
        .unwrap();
    swarm.run(5).unwrap();
    let before = swarm.state().unwrap();
    let dims = net.params();
    let best = before.gbest_position(dims).to_vec();
    // A small step from the global best, and particle 40's personal best moved further.
    let near: Vec<f32> = best.iter().map(|w| w * 0.999).collect();
    let far: Vec<f32> = before.pbest_positions[40 * dims..41 * dims]
        .iter()
        .map(|w| w + 0.5)
        .collect();
    let fitness = cpu
        .evaluate(&objective, &[near.clone(), far.clone()].concat())
        .unwrap();
    let replacements = [
        psonn::backend::Replacement {
            index: 3,
            position: near,
            fitness: f64::from(fitness[0]),
        },
        psonn::backend::Replacement {
            index: 40,
            position: far,
            fitness: f64::from(fitness[1]),
        },
    ];
    swarm.replace(&replacements).unwrap();
    let replaced = swarm.state().unwrap();
    swarm.run(10).unwrap();
    (replaced, swarm.state().unwrap())
}

#[test]
fn a_replaced_particle_moves_on_as_on_the_cpu_under_every_rule() {
    let Some(g) = bit_identical_gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let net = layout(&[2, 20, 2], 1.0, OutputActivation::Linear);
    let (data, _) = random_case(&mut StdRng::seed_from_u64(22), &[2, 20, 2], 60, 0, 1.0);
    for cfg in every_rule(45, 50) {
        let rule = format!("{:?} / {:?}", cfg.topology, cfg.inertia);
        let (cpu_replaced, cpu_end) = replaced_run(&cpu, &cpu, (&net, &data), &cfg);
        let (gpu_replaced, gpu_end) = replaced_run(&*g, &cpu, (&net, &data), &cfg);
        assert_eq!(cpu_replaced, gpu_replaced, "{rule}: after the replacement");
        assert_eq!(cpu_end, gpu_end, "{rule}: 10 iterations later");
        let dims = net.params();
        assert_eq!(
            &cpu_replaced.positions[3 * dims..4 * dims],
            &cpu_replaced.pbest_positions[3 * dims..4 * dims],
            "{rule}: the new position is the personal best"
        );
    }
    // Across chunks: particle 40 lies in the sixth of eight, and the global best is gathered.
    drop(g);
    let cfg = PsoConfig {
        particles: 45,
        iterations: 50,
        ..Default::default()
    };
    let chunked = replaced_run(&tiny_bindings(7), &cpu, (&net, &data), &cfg);
    assert_eq!(chunked, replaced_run(&cpu, &cpu, (&net, &data), &cfg));
}

#[test]
fn a_replacement_a_swarm_does_not_have_is_refused() {
    let net = layout(&[2, 3, 1], 1.0, OutputActivation::Linear);
    let (data, _) = random_case(&mut StdRng::seed_from_u64(23), &[2, 3, 1], 10, 0, 1.0);
    let mut backends: Vec<Box<dyn Backend>> = vec![Box::new(CpuBackend::new(1).unwrap())];
    if let Some(g) = gpu() {
        drop(g);
        backends.push(Box::new(GpuBackend::new(None, false).unwrap()));
    }
    for backend in &backends {
        let mut swarm = backend
            .start_swarm(SwarmJob {
                objective: Objective::network(&net, &data),
                params: PsoConfig::default().swarm_params(1),
                resume: None,
            })
            .unwrap();
        let before = swarm.state().unwrap();
        for (index, len) in [(45, net.params()), (0, net.params() - 1)] {
            let r = psonn::backend::Replacement {
                index,
                position: vec![0.0; len],
                fitness: 0.0,
            };
            let err = swarm.replace(&[r]).unwrap_err().to_string();
            assert!(
                err.contains(&format!("particle {index} with {len} values")),
                "{err}"
            );
        }
        assert_eq!(swarm.state().unwrap(), before, "{}", backend.info().name);
    }
}

#[test]
fn pso_runs_are_bit_identical_on_lavapipe() {
    let Some(g) = bit_identical_gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let net = layout(&[2, 20, 2], 1.0, OutputActivation::Linear);
    let (data, _) = random_case(&mut StdRng::seed_from_u64(11), &[2, 20, 2], 60, 0, 1.0);
    for cfg in every_rule(45, 50) {
        let topology = cfg.topology;
        cfg.validate(net.params()).unwrap();
        let (hc, sc) = run(&cpu, &net, &data, &cfg, None, &[50]);
        let (hg, sg) = run(&*g, &net, &data, &cfg, None, &[17, 33]);
        assert_eq!(hc.len(), 50);
        assert_eq!(bits(&hc), bits(&hg), "{topology:?}: gbest histories differ");
        assert_eq!(sc, sg, "{topology:?}: final states differ");
    }
}

#[test]
fn target_error_stops_both_backends_at_the_same_iteration() {
    let Some(g) = bit_identical_gpu() else { return };
    let cpu = CpuBackend::new(1).unwrap();
    let net = layout(&[2, 6, 1], 1.0, OutputActivation::Linear);
    let (data, _) = random_case(&mut StdRng::seed_from_u64(5), &[2, 6, 1], 40, 0, 1.0);
    let (start, _) = run(
        &cpu,
        &net,
        &data,
        &PsoConfig {
            iterations: 1,
            ..Default::default()
        },
        None,
        &[1],
    );
    let cfg = PsoConfig {
        iterations: 300,
        target_error: Some((start[0] * 0.9) as f32),
        ..Default::default()
    };
    let (hc, sc) = run(&cpu, &net, &data, &cfg, None, &[300]);
    let (hg, sg) = run(&*g, &net, &data, &cfg, None, &[300]);
    assert!(hc.len() < 300, "the target was not reached");
    assert_eq!(bits(&hc), bits(&hg));
    assert_eq!(sc.iteration, sg.iteration);
}

#[test]
fn a_cpu_state_resumes_on_the_gpu_bit_identically() {
    let Some(g) = bit_identical_gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let net = layout(&[2, 20, 2], 1.0, OutputActivation::Linear);
    let (data, _) = random_case(&mut StdRng::seed_from_u64(13), &[2, 20, 2], 60, 0, 1.0);
    for (topology, inertia) in [
        (TopologyConfig::Global, PsoConfig::default().inertia),
        // The link epoch is part of the state.
        (TopologyConfig::Random, PsoConfig::default().inertia),
        (
            TopologyConfig::Global,
            VelocityRule::Competitive { phi: 0.1 },
        ),
        // Exemplars and stall counts are part of the state.
        (
            TopologyConfig::Global,
            VelocityRule::Comprehensive {
                start: 0.9,
                end: 0.4,
                gap: 3,
            },
        ),
    ] {
        let cfg = PsoConfig {
            particles: 30,
            iterations: 40,
            topology,
            inertia,
            c2: if matches!(inertia, VelocityRule::Comprehensive { .. }) {
                0.0
            } else {
                2.0
            },
            ..Default::default()
        };
        let (whole, end) = run(&cpu, &net, &data, &cfg, None, &[40]);
        let (first, mid) = run(&cpu, &net, &data, &cfg, None, &[15]);
        let (second, resumed_end) = run(&*g, &net, &data, &cfg, Some(mid), &[40]);
        assert_eq!(bits(&whole), bits(&[first, second].concat()), "{cfg:?}");
        assert_eq!(end, resumed_end, "{cfg:?}");
    }
}

/// The SCARA case study's PID problem for `joint` (0 or 1) on a 1 rad step over `seconds`
/// (RK4 at 0.1 ms, control at 1 ms, β = 0.7).
fn scara_step(joint: usize, seconds: f64) -> psonn_fallback::scara_pid::PidProblem {
    scara_step_with(joint, seconds, Default::default())
}

fn scara_step_with(
    joint: usize,
    seconds: f64,
    options: psonn::plants::scara::PidOptions,
) -> psonn_fallback::scara_pid::PidProblem {
    psonn::plants::scara::ScaraParams::default()
        .pid_problem(joint, 1.0, seconds, 1e-4, 1e-3, 0.7, options)
}

/// Real-GPU bound on W(K): a response is thousands of RK4 steps, so rounding differences grow;
/// relative 1e-3, or 2·dtc·e^(−β) absolute (a threshold crossing moving by a sample).
const HARDWARE_W_REL: f32 = 1e-3;

#[test]
fn scara_pid_w_agrees_for_random_and_extreme_gains() {
    let Some(g) = gpu() else { return };
    let plain = psonn::plants::scara::PidOptions::default();
    let filtered = psonn::plants::scara::PidOptions {
        derivative_filter: Some(100.0),
        anti_windup: true,
    };
    for options in [plain, filtered] {
        check_pid(&g, &scara_step_with(0, 0.6, options));
    }
}

fn check_pid(g: &GpuBackend, problem: &psonn_fallback::scara_pid::PidProblem) {
    let mut rng = StdRng::seed_from_u64(17);
    let mut positions: Vec<f32> = (0..37 * 3).map(|_| rng.random::<f32>()).collect();
    // Zero gains (never moves: degenerate), the box's corner, a gain exactly on a bound.
    positions.extend_from_slice(&[0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.3, 0.0, 1.0]);
    let cpu = CpuBackend::new(2).unwrap();
    let c = cpu
        .evaluate(&Objective::scara_pid(problem), &positions)
        .unwrap();
    let d = g
        .evaluate(&Objective::scara_pid(problem), &positions)
        .unwrap();
    assert_eq!(c[37], psonn_fallback::scara_pid::W_DEGENERATE);
    for (i, (&a, &b)) in c.iter().zip(&d).enumerate() {
        if is_bit_identical(g) {
            assert_eq!(
                a.to_bits(),
                b.to_bits(),
                "particle {i}: cpu W {a} gpu W {b}"
            );
        } else {
            let bound = (HARDWARE_W_REL * a.abs()).max(2.0 * problem.dtc * problem.w_time);
            assert!((a - b).abs() <= bound, "particle {i}: cpu W {a} gpu W {b}");
        }
    }
}

#[test]
fn a_resident_pid_swarm_moves_on_the_gpu_as_on_the_cpu() {
    let Some(g) = bit_identical_gpu() else { return };
    let problem = scara_step(1, 0.6);
    let params = PsoConfig {
        particles: 21,
        iterations: 15,
        ..Default::default()
    }
    .swarm_params(5);
    // Also in chunks of 7 particles: bindings just holding 7 step responses (601 samples each).
    let chunked = GpuBackend::new(None, false)
        .unwrap()
        .with_max_binding(7 * 601 * 4 + 4);
    let cpu = CpuBackend::new(2).unwrap();
    let mut runs = Vec::new();
    for backend in [&cpu as &dyn Backend, &*g, &chunked] {
        let mut swarm = backend
            .start_swarm(SwarmJob {
                objective: Objective::scara_pid(&problem),
                params: params.clone(),
                resume: None,
            })
            .unwrap();
        let mut history = vec![swarm.gbest_fitness()];
        history.extend(swarm.run(6).unwrap());
        history.extend(swarm.run(20).unwrap());
        assert!(swarm.finished());
        runs.push((bits(&history), swarm.state().unwrap()));
    }
    assert_eq!(runs[0].0.len(), 16);
    assert_eq!(runs[0], runs[1], "resident on the GPU");
    assert_eq!(runs[0], runs[2], "in chunks");
}

#[test]
fn losing_the_device_mid_run_ends_the_run_with_an_error_naming_it() {
    let Some(g) = gpu() else { return };
    drop(g);
    let own = GpuBackend::new(None, false).unwrap();
    let net = layout(&[2, 20, 2], 1.0, OutputActivation::Linear);
    let (data, _) = random_case(&mut StdRng::seed_from_u64(21), &[2, 20, 2], 60, 0, 1.0);
    let cfg = PsoConfig {
        particles: 20,
        iterations: 100,
        ..Default::default()
    };
    let mut swarm = own
        .start_swarm(SwarmJob {
            objective: Objective::network(&net, &data),
            params: cfg.swarm_params(1),
            resume: None,
        })
        .unwrap();
    swarm.run(5).unwrap();
    own.destroy();
    let e = swarm.run(5).unwrap_err().to_string();
    assert!(
        e.to_lowercase().contains("lost") || e.to_lowercase().contains("destroy"),
        "{e}"
    );
}

#[test]
fn a_batch_of_swarms_moves_as_each_would_alone() {
    let Some(g) = bit_identical_gpu() else { return };
    let net = layout(&[2, 8, 2], 1.0, OutputActivation::Linear);
    let (data, _) = random_case(&mut StdRng::seed_from_u64(31), &[2, 8, 2], 50, 0, 1.0);
    let paper = PsoConfig::default().inertia;
    for variant in [
        (TopologyConfig::Global, paper),
        (TopologyConfig::Ring { radius: 1 }, paper),
        (TopologyConfig::VonNeumann, paper),
        (TopologyConfig::Random, paper),
        (
            TopologyConfig::Dms {
                group: 3,
                regroup: 4,
            },
            paper,
        ),
        (TopologyConfig::Nearest { k: 3, p: 2 }, paper),
        (TopologyConfig::Nearest { k: 4, p: 1 }, paper),
        (
            TopologyConfig::Global,
            VelocityRule::Competitive { phi: 0.2 },
        ),
        (
            TopologyConfig::Global,
            VelocityRule::Comprehensive {
                start: 0.9,
                end: 0.4,
                gap: 3,
            },
        ),
    ] {
        let swarms = [(7, 1), (30, 2), (13, 3), (30, 4)];
        assert_batch_moves_as_alone(&g, &net, &data, &swarms, 40, variant);
    }
}

#[test]
fn jobs_past_a_cpu_drivers_loop_cap_are_refused_not_miscomputed() {
    let Some(g) = bit_identical_gpu() else { return };
    // A 6 s SCARA step is ~72,000 loop iterations per invocation: llvmpipe would cut it short.
    let long = scara_step(0, 6.0);
    let e = g
        .evaluate(&Objective::scara_pid(&long), &[0.3, 0.0, 0.6])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("ends shader loops after 65535") && e.contains("--backend cpu"),
        "{e}"
    );
    let net = layout(&[2, 64, 64, 1], 1.0, OutputActivation::Linear);
    let (data, positions) =
        random_case(&mut StdRng::seed_from_u64(2), &[2, 64, 64, 1], 5000, 2, 1.0);
    let e = g
        .evaluate(&Objective::network(&net, &data), &positions)
        .unwrap_err()
        .to_string();
    assert!(e.contains("ends shader loops"), "{e}");
    // Just under the cap the answers are still the CPU's.
    let short = scara_step(0, 3.0);
    let cpu = CpuBackend::new(1).unwrap();
    assert_eq!(
        g.evaluate(&Objective::scara_pid(&short), &[0.3, 0.0, 0.6])
            .unwrap(),
        cpu.evaluate(&Objective::scara_pid(&short), &[0.3, 0.0, 0.6])
            .unwrap()
    );
}

#[test]
fn a_data_set_too_long_for_one_workgroup_on_lavapipe_is_split_and_agrees() {
    let Some(mut g) = bit_identical_gpu() else {
        return;
    };
    // 2-20-2 on 40,000 samples: 625 per lane, past llvmpipe's loop cap in one workgroup (the
    // old, uncalibrated loop count let up to ~39,000 through and got wrong sums past ~29,000).
    let net = layout(&[2, 20, 2], 1.0, OutputActivation::Linear);
    let (data, positions) = random_case(&mut StdRng::seed_from_u64(4), &[2, 20, 2], 40_000, 3, 1.0);
    g.set_eval_shape(Some(EvalShape::WorkgroupPerParticle));
    let refused = g.evaluate(&Objective::network(&net, &data), &positions);
    g.set_eval_shape(None);
    let e = refused.unwrap_err().to_string();
    assert!(
        e.contains("workgroup kernel") && e.contains("ends shader loops"),
        "{e}"
    );
    let cpu = CpuBackend::new(2).unwrap();
    let (c, d) = on_both(&cpu, &g, &net, &data, &positions);
    assert_eq!(bits(&c), bits(&d));
}

/// Targets that `positions`' first particle nearly fits (errors of ±1e-3): E_T is then small and
/// dominated by cancellation, the hardest case for a relative bound.
fn nearly_fitted(net: &MlpLayout, data: &mut Samples, positions: &[f32], rng: &mut StdRng) {
    let blocks = psonn_fallback::SampleBlocks::new(net.inputs(), net.outputs(), &data.x, &data.y);
    let out = psonn_fallback::mlp_eval::predict(net, &positions[..net.params()], &blocks);
    data.y = out
        .iter()
        .map(|d| d + rng.random_range(-1e-3..1e-3))
        .collect();
}

fn assert_within_fast_bound(exact: &[f32], fast: &[f32], terms: usize, what: &str) {
    for (i, (&e, &f)) in exact.iter().zip(fast).enumerate() {
        let diff = (e - f).abs();
        assert!(
            diff <= FAST_REL * e.abs() || diff <= FAST_ABS_PER_TERM * terms as f32,
            "{what}: particle {i}: {e:e} vs {f:e} ({diff:e} apart, {} ULP)",
            ulp_gap(e, f)
        );
    }
}

#[test]
fn fast_numerics_stay_within_their_bound_on_cpu_and_gpu() {
    let Some(g) = gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let mut rng = StdRng::seed_from_u64(11);
    for &(layers, gain, output, samples, particles, scale) in CASES {
        let exact = layout(layers, gain, output);
        let fast = exact.clone().with_numerics(Numerics::Fast);
        let (mut data, positions) = random_case(&mut rng, layers, samples, particles, scale);
        for fitted in [false, true] {
            if fitted {
                nearly_fitted(&exact, &mut data, &positions, &mut rng);
            }
            let what = format!("{layers:?} λ={gain} {output:?} fitted={fitted}");
            let terms = samples * exact.outputs();
            let e = cpu
                .evaluate(&Objective::network(&exact, &data), &positions)
                .unwrap();
            let (c, d) = on_both(&cpu, &g, &fast, &data, &positions);
            assert_within_fast_bound(&e, &c, terms, &format!("cpu fast vs exact, {what}"));
            assert_within_fast_bound(&c, &d, terms, &format!("gpu fast vs cpu fast, {what}"));
        }
    }
}

/// A NARX simulation problem on random normalised series: `inputs` input and `outputs` output
/// series of `len` steps, lags (nu, ny, delay 1), windows of `horizon` steps from the first
/// step every lag reaches, positions uniform in ±scale.
fn narx_case(
    rng: &mut StdRng,
    (layers, output): (&[usize], OutputActivation),
    (inputs, outputs, nu, ny): (usize, usize, usize, usize),
    (len, horizon): (usize, usize),
    (particles, scale): (usize, f32),
) -> (psonn::backend::NarxSimulation, Vec<f32>) {
    let net = layout(layers, 1.0, output);
    let first = ny.max(nu);
    let windows = (first..len)
        .step_by(horizon)
        .map(|s| [s as u32, horizon.min(len - s) as u32])
        .collect();
    let series = |n: usize, rng: &mut StdRng| -> Vec<Vec<f32>> {
        (0..n)
            .map(|_| (0..len).map(|_| rng.random::<f32>()).collect())
            .collect()
    };
    let problem = psonn::backend::NarxSimulation {
        origin: (0..net.params())
            .map(|_| rng.random_range(-0.1..0.1))
            .collect(),
        u: series(inputs, rng),
        y: series(outputs, rng),
        layout: net,
        nu,
        ny,
        delay: 1,
        windows,
        linear: false,
    };
    let dims = problem.layout.params();
    let positions = (0..particles * dims)
        .map(|_| rng.random_range(-scale..scale))
        .collect();
    (problem, positions)
}

/// (layers, output activation, (input series, output series, n_u, n_y), window steps).
type NarxCase = (
    &'static [usize],
    OutputActivation,
    (usize, usize, usize, usize),
    usize,
);

#[test]
fn the_simulation_error_agrees_for_random_networks_lags_and_windows() {
    let Some(g) = gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let mut rng = StdRng::seed_from_u64(21);
    let linear = OutputActivation::Linear;
    let cases: [NarxCase; 5] = [
        (&[4, 6, 1], linear, (1, 1, 2, 2), 10),
        (&[6, 10, 1], OutputActivation::Sigmoid, (1, 1, 3, 3), 40),
        // Two inputs and two outputs, a deeper net, and an FIR model (no fed-back output).
        (&[6, 5, 4, 2], linear, (2, 2, 1, 2), 25),
        (&[3, 4, 1], linear, (1, 1, 3, 0), 30),
        (&[2, 3, 1], linear, (1, 1, 1, 1), 7),
    ];
    for (layers, output, lags, horizon) in cases {
        // Weights from tame to diverging (outputs held in the band, NaN included).
        for scale in [0.5, 5.0, 1e20] {
            let (problem, positions) =
                narx_case(&mut rng, (layers, output), lags, (90, horizon), (37, scale));
            let objective = Objective::simulation(&problem);
            let c = cpu.evaluate(&objective, &positions).unwrap();
            let d = g.evaluate(&objective, &positions).unwrap();
            assert!(
                c.iter().all(|f| f.is_finite()),
                "{layers:?} ±{scale}: {c:?}"
            );
            assert_fitness_agrees(&g, &c, &d, &format!("simulation {layers:?} ±{scale}"));
        }
    }
}

#[test]
fn the_simulation_error_with_a_linear_path_agrees() {
    let Some(g) = gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let mut rng = StdRng::seed_from_u64(24);
    let linear = OutputActivation::Linear;
    let cases: [NarxCase; 3] = [
        (&[4, 6, 1], linear, (1, 1, 2, 2), 10),
        (&[6, 5, 4, 2], linear, (2, 2, 1, 2), 25),
        (&[6, 10, 1], linear, (1, 1, 3, 3), 40),
    ];
    for (layers, output, lags, horizon) in cases {
        for scale in [0.5, 5.0, 1e20] {
            let (mut problem, _) =
                narx_case(&mut rng, (layers, output), lags, (90, horizon), (1, scale));
            problem.linear = true;
            problem.origin = (0..problem.params())
                .map(|_| rng.random_range(-0.1..0.1))
                .collect();
            let positions: Vec<f32> = (0..37 * problem.params())
                .map(|_| rng.random_range(-scale..scale))
                .collect();
            let objective = Objective::simulation(&problem);
            let c = cpu.evaluate(&objective, &positions).unwrap();
            let d = g.evaluate(&objective, &positions).unwrap();
            assert!(c.iter().all(|f| f.is_finite()), "{layers:?} ±{scale}");
            assert_fitness_agrees(&g, &c, &d, &format!("linear path {layers:?} ±{scale}"));
        }
    }
}

/// A 30-particle swarm on `objective` runs to the same bits on the CPU and on `g`, alone for
/// 40 iterations and in a batch with a 12-particle swarm of another seed.
fn assert_alone_and_batched_agree(g: &GpuBackend, objective: &Objective<'_>) {
    let cpu = CpuBackend::new(2).unwrap();
    let cfg = PsoConfig {
        particles: 30,
        iterations: 40,
        ..Default::default()
    };
    let alone = |backend: &dyn Backend| {
        let mut swarm = backend
            .start_swarm(SwarmJob {
                objective: objective.clone(),
                params: cfg.swarm_params(5),
                resume: None,
            })
            .unwrap();
        let history = swarm.run(40).unwrap();
        assert!(
            swarm.notice().is_none(),
            "the objective runs where it was asked"
        );
        (bits(&history), swarm.state().unwrap())
    };
    assert_eq!(alone(&cpu), alone(g));
    let params: Vec<_> = [(30, 5), (12, 6)]
        .iter()
        .map(|&(particles, seed)| {
            PsoConfig {
                particles,
                ..cfg.clone()
            }
            .swarm_params(seed)
        })
        .collect();
    let batch = |backend: &dyn Backend| {
        let mut batch = backend.start_batch(objective.clone(), &params).unwrap();
        let stop = psonn::optim::stop::StopSignal::new();
        Driver::new(Schedule::every(u32::MAX, 256), &stop)
            .run_batch(&mut *batch, &mut |_| {})
            .unwrap()
    };
    assert_eq!(batch(&cpu), batch(g));
}

#[test]
fn a_simulation_fit_runs_bit_identically_alone_and_in_a_batch_on_lavapipe() {
    let Some(g) = bit_identical_gpu() else { return };
    let mut rng = StdRng::seed_from_u64(22);
    let (problem, _) = narx_case(
        &mut rng,
        (&[4, 6, 1], OutputActivation::Linear),
        (1, 1, 2, 2),
        (80, 20),
        (1, 1.0),
    );
    assert_alone_and_batched_agree(&g, &Objective::simulation(&problem));
}

/// A neural state-space problem on random series of `len` steps, windows of `horizon` steps
/// from the first step the encoder reaches, an origin and positions uniform in ±scale.
fn ss_case(
    rng: &mut StdRng,
    layout: psonn_fallback::ss_sim::StateSpaceLayout,
    (len, horizon): (usize, usize),
    (particles, scale): (usize, f32),
) -> (psonn::backend::StateSpaceSimulation, Vec<f32>) {
    let windows = (layout.lags..len)
        .step_by(horizon)
        .map(|s| [s as u32, horizon.min(len - s) as u32])
        .collect();
    let series = |n: usize, rng: &mut StdRng| -> Vec<Vec<f32>> {
        (0..n)
            .map(|_| (0..len).map(|_| rng.random::<f32>()).collect())
            .collect()
    };
    let problem = psonn::backend::StateSpaceSimulation {
        origin: (0..layout.params())
            .map(|_| rng.random_range(-0.3..0.3))
            .collect(),
        u: series(layout.inputs, rng),
        y: series(layout.outputs, rng),
        layout,
        windows,
    };
    let positions = (0..particles * layout.params())
        .map(|_| rng.random_range(-scale..scale))
        .collect();
    (problem, positions)
}

fn ss_layout(
    (states, inputs, outputs): (usize, usize, usize),
    hidden: usize,
    lags: usize,
) -> psonn_fallback::ss_sim::StateSpaceLayout {
    psonn_fallback::ss_sim::StateSpaceLayout {
        states,
        inputs,
        outputs,
        hidden,
        lags,
        gain: 1.0,
    }
}

#[test]
fn the_state_space_error_agrees_for_random_models_and_windows() {
    let Some(g) = gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let mut rng = StdRng::seed_from_u64(31);
    let cases = [
        (ss_layout((2, 1, 1), 10, 2), 10),
        (ss_layout((3, 1, 1), 6, 3), 40),
        // Two inputs and two outputs, an encoder of one lag.
        (ss_layout((4, 2, 2), 5, 1), 25),
        (ss_layout((1, 1, 1), 1, 1), 7),
    ];
    for (layout, horizon) in cases {
        // Parameters from tame to diverging (states and outputs held, NaN included).
        for scale in [0.3, 5.0, 1e20] {
            let (problem, positions) = ss_case(&mut rng, layout, (90, horizon), (37, scale));
            let objective = Objective::state_space(&problem);
            let c = cpu.evaluate(&objective, &positions).unwrap();
            let d = g.evaluate(&objective, &positions).unwrap();
            assert!(
                c.iter().all(|f| f.is_finite()),
                "{layout:?} ±{scale}: {c:?}"
            );
            assert_fitness_agrees(&g, &c, &d, &format!("state space {layout:?} ±{scale}"));
        }
    }
}

#[test]
fn a_state_space_fit_runs_bit_identically_alone_and_in_a_batch_on_lavapipe() {
    let Some(g) = bit_identical_gpu() else { return };
    let mut rng = StdRng::seed_from_u64(32);
    let (problem, _) = ss_case(&mut rng, ss_layout((2, 1, 1), 10, 3), (80, 20), (1, 1.0));
    assert_alone_and_batched_agree(&g, &Objective::state_space(&problem));
}

#[test]
fn a_simulation_past_a_cpu_drivers_loop_cap_runs_in_segments_and_agrees() {
    let Some(g) = gpu() else { return };
    if !is_cpu_driver(&g) {
        skips::not_here("the loop cap is a CPU driver's (llvmpipe/lavapipe)");
        return;
    }
    let cpu = CpuBackend::new(2).unwrap();
    let mut rng = StdRng::seed_from_u64(23);
    // The cascaded tanks' shape: 6-10-1 over one 1,021-step window (about 480 steps fit one
    // invocation), and in windows of 200.
    for horizon in [1021, 200] {
        let (problem, positions) = narx_case(
            &mut rng,
            (&[6, 10, 1], OutputActivation::Linear),
            (1, 1, 3, 3),
            (1024, horizon),
            (3, 1.0),
        );
        let objective = Objective::simulation(&problem);
        let c = cpu.evaluate(&objective, &positions).unwrap();
        let d = g.evaluate(&objective, &positions).unwrap();
        assert_fitness_agrees(&g, &c, &d, &format!("windows of {horizon}"));
    }
}

#[test]
fn a_simulation_cut_into_segments_anywhere_agrees_with_the_twin() {
    let Some(g) = gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let mut rng = StdRng::seed_from_u64(36);
    // Two outputs fed back (n_y = 3), windows of 40 (the last 18), with and without the linear
    // path, tame and diverging weights (outputs held at the band's edge).
    for (linear, scale) in [(false, 0.5), (true, 0.5), (false, 4.0)] {
        let (mut problem, positions) = narx_case(
            &mut rng,
            (&[8, 6, 2], OutputActivation::Linear),
            (2, 2, 1, 3),
            (301, 40),
            (9, scale),
        );
        problem.linear = linear;
        let dims = problem.layout.params() + if linear { 2 * 8 } else { 0 };
        let positions: Vec<f32> = positions
            .iter()
            .copied()
            .chain((0..9 * dims - positions.len()).map(|i| (i as f32 * 0.37).sin() * 0.2))
            .collect();
        problem.origin.resize(dims, 0.05);
        let objective = Objective::simulation(&problem);
        let c = cpu.evaluate(&objective, &positions).unwrap();
        for cap in [1_000, 3_000, 20_000] {
            let segmented = GpuBackend::new(None, false).unwrap().with_loop_cap(cap);
            let d = segmented.evaluate(&objective, &positions).unwrap();
            let what = format!("loop cap {cap}, linear {linear}, scale {scale}");
            assert_fitness_agrees(&g, &c, &d, &what);
        }
    }
    let (problem, positions) = narx_case(
        &mut rng,
        (&[8, 6, 2], OutputActivation::Linear),
        (2, 2, 1, 3),
        (301, 40),
        (2, 0.5),
    );
    let tiny = GpuBackend::new(None, false).unwrap().with_loop_cap(150);
    let e = tiny
        .evaluate(&Objective::simulation(&problem), &positions)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("ends shader loops after 150") && e.contains("--backend cpu"),
        "{e}"
    );
}

#[test]
fn a_simulation_fit_in_segments_runs_bit_identically_alone_and_in_a_batch_on_lavapipe() {
    let Some(g) = bit_identical_gpu() else { return };
    drop(g);
    let segmented = GpuBackend::new(None, false).unwrap().with_loop_cap(1_500);
    let mut rng = StdRng::seed_from_u64(37);
    let (problem, _) = narx_case(
        &mut rng,
        (&[4, 6, 1], OutputActivation::Linear),
        (1, 1, 2, 2),
        (120, 50),
        (1, 1.0),
    );
    assert_alone_and_batched_agree(&segmented, &Objective::simulation(&problem));
}

#[test]
fn a_state_space_run_past_a_cpu_drivers_loop_cap_runs_in_segments_and_agrees() {
    let Some(g) = gpu() else { return };
    if !is_cpu_driver(&g) {
        skips::not_here("the loop cap is a CPU driver's (llvmpipe/lavapipe)");
        return;
    }
    let cpu = CpuBackend::new(2).unwrap();
    let mut rng = StdRng::seed_from_u64(33);
    // The cascaded tanks' model (3 states, f and g of 10): about 237 steps fit one invocation,
    // so the 250-step window runs in one dispatch and the 1,021-step one in five.
    let layout = ss_layout((3, 1, 1), 10, 3);
    for (shape, what) in [
        ((253, 250), "a 250-step window"),
        ((1024, 1021), "a 1,021-step window"),
        ((1024, 200), "1,021 steps in windows of 200"),
    ] {
        let (problem, positions) = ss_case(&mut rng, layout, shape, (5, 0.3));
        let objective = Objective::state_space(&problem);
        let c = cpu.evaluate(&objective, &positions).unwrap();
        let d = g.evaluate(&objective, &positions).unwrap();
        assert_fitness_agrees(&g, &c, &d, what);
    }
}

#[test]
fn a_state_space_run_cut_into_segments_anywhere_agrees_with_the_twin() {
    let Some(g) = gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let mut rng = StdRng::seed_from_u64(34);
    // 297 steps in windows of 40 (the last 17), diverging weights included (scale 3: states
    // held at the bound, outputs at the band's edge).
    let layout = ss_layout((2, 1, 1), 10, 3);
    for scale in [0.3, 3.0] {
        let (problem, positions) = ss_case(&mut rng, layout, (300, 40), (9, scale));
        let objective = Objective::state_space(&problem);
        let c = cpu.evaluate(&objective, &positions).unwrap();
        // Segments of 9 steps, of 40 (cut at every window's start) and of 161: (s · 169 + 18)
        // loops a segment of s steps (`ss_loops`), with a quarter more as margin.
        for cap in [2_000, 8_480, 34_040] {
            let segmented = GpuBackend::new(None, false).unwrap().with_loop_cap(cap);
            let d = segmented.evaluate(&objective, &positions).unwrap();
            assert_fitness_agrees(&g, &c, &d, &format!("loop cap {cap}, scale {scale}"));
        }
    }
    // Not one step inside the cap: refused, not miscomputed.
    let (problem, positions) = ss_case(&mut rng, layout, (300, 40), (2, 0.3));
    let tiny = GpuBackend::new(None, false).unwrap().with_loop_cap(200);
    let e = tiny
        .evaluate(&Objective::state_space(&problem), &positions)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("ends shader loops after 200") && e.contains("--backend cpu"),
        "{e}"
    );
}

#[test]
fn a_state_space_fit_in_segments_runs_bit_identically_alone_and_in_a_batch_on_lavapipe() {
    let Some(g) = bit_identical_gpu() else { return };
    drop(g);
    let segmented = GpuBackend::new(None, false).unwrap().with_loop_cap(4_000);
    let mut rng = StdRng::seed_from_u64(35);
    let (problem, _) = ss_case(&mut rng, ss_layout((2, 1, 1), 10, 3), (120, 50), (1, 1.0));
    assert_alone_and_batched_agree(&segmented, &Objective::state_space(&problem));
}

#[test]
fn a_competitive_swarm_past_a_cpu_drivers_loop_cap_is_refused_not_miscomputed() {
    let Some(g) = gpu() else { return };
    if !is_cpu_driver(&g) {
        skips::not_here("the loop cap is a CPU driver's (llvmpipe/lavapipe)");
        return;
    }
    // The swarm's sum of positions is one loop over its particles: 70,000 pass the cap.
    let net = layout(&[2, 1, 1], 1.0, OutputActivation::Linear);
    let (data, _) = random_case(&mut StdRng::seed_from_u64(24), &[2, 1, 1], 10, 0, 1.0);
    let cfg = PsoConfig {
        particles: 70_000,
        iterations: 2,
        inertia: VelocityRule::Competitive { phi: 0.1 },
        ..Default::default()
    };
    let e = g
        .start_swarm(SwarmJob {
            objective: Objective::network(&net, &data),
            params: cfg.swarm_params(1),
            resume: None,
        })
        .err()
        .expect("refused")
        .to_string();
    assert!(
        e.contains("ends shader loops") && e.contains("sum of positions"),
        "{e}"
    );
}

#[test]
fn a_pso_lm_run_is_bit_identical_on_lavapipe() {
    use psonn::jobs::train::{Method, TrainJob};
    use psonn::plants::hydraulic::datasets::Builtin;
    let Some(g) = bit_identical_gpu() else { return };
    let mut job = TrainJob::paper(Builtin::Circle, Method::PSO_LM, 3);
    job.pso.iterations = 200;
    job.polish.every = 100;
    job.polish.steps = 10;
    let cpu = CpuBackend::new(2).unwrap();
    let on_cpu = job.run(&cpu, &mut |_| {}).unwrap();
    let on_gpu = job.run(&*g, &mut |_| {}).unwrap();
    assert_eq!(on_cpu.convergence, on_gpu.convergence);
    assert_eq!(on_cpu.model.weights, on_gpu.model.weights);
}

#[test]
fn a_state_space_pso_lm_run_is_bit_identical_on_lavapipe() {
    use clap::Parser;
    #[derive(Parser)]
    struct Flags {
        #[command(flatten)]
        train: psonn::flags::TrainArgs,
    }
    let Some(g) = bit_identical_gpu() else { return };
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("series.csv");
    std::fs::write(&data, common::series_csv(120)).unwrap();
    // Windows of 30 steps, well inside lavapipe's loop cap; LM polishes the swarm twice.
    let flags = Flags::parse_from([
        "train",
        "--data",
        &data.display().to_string(),
        "--inputs",
        "u",
        "--outputs",
        "y",
        "--split",
        "halves",
        "--lags",
        "2,2",
        "--model",
        "ss",
        "--hidden",
        "4",
        "--horizon",
        "30",
        "--method",
        "pso-lm",
        "--particles",
        "20",
        "--iterations",
        "40",
        "--polish-every",
        "20",
        "--polish-steps",
        "5",
    ]);
    let job = flags.train.job().unwrap();
    let cpu = CpuBackend::new(2).unwrap();
    let on_cpu = job.run(&cpu, &mut |_| {}).unwrap();
    let on_gpu = job.run(&*g, &mut |_| {}).unwrap();
    assert_eq!(on_cpu.convergence, on_gpu.convergence);
    assert_eq!(on_cpu.model.weights, on_gpu.model.weights);
}

#[test]
fn every_registered_kernel_agrees_with_its_twin_on_its_samples() {
    let Some(g) = bit_identical_gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    for entry in psonn::backend::KERNELS {
        let samples = (entry.samples)(2026);
        assert!(!samples.is_empty(), "{}: no samples", entry.twin.shader);
        for sample in samples {
            let objective = sample.problem.objective();
            let what = format!("{} ({})", entry.twin.shader, sample.what);
            let c = cpu.evaluate(&objective, &sample.positions).unwrap();
            let d = g
                .evaluate(&objective, &sample.positions)
                .unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(c.len(), sample.positions.len() / objective.dims(), "{what}");
            assert_eq!(bits(&c), bits(&d), "{what}: the kernel and its twin differ");
        }
    }
}

#[test]
fn new_coefficients_between_calls_move_the_gpu_swarm_as_the_cpu_one() {
    let Some(g) = bit_identical_gpu() else { return };
    let cpu = CpuBackend::new(2).unwrap();
    let net = layout(&[2, 20, 2], 1.0, OutputActivation::Linear);
    let (data, _) = random_case(&mut StdRng::seed_from_u64(23), &[2, 20, 2], 60, 0, 1.0);
    let cfg = PsoConfig {
        particles: 30,
        iterations: 40,
        ..Default::default()
    };
    let retuned = |backend: &dyn Backend| {
        let mut swarm = backend
            .start_swarm(SwarmJob {
                objective: Objective::network(&net, &data),
                params: cfg.swarm_params(8),
                resume: None,
            })
            .unwrap();
        let mut history = swarm.run(10).unwrap();
        swarm.set_coefficients(0.6, 1.5, 2.5).unwrap();
        history.extend(swarm.run(10).unwrap());
        swarm.set_coefficients(0.3, 2.0, 1.0).unwrap();
        history.extend(swarm.run(20).unwrap());
        (history, swarm.state().unwrap())
    };
    let (hc, sc) = retuned(&cpu);
    let (hg, sg) = retuned(&*g);
    assert_eq!(bits(&hc), bits(&hg));
    assert_eq!(sc, sg);
}

/// Swarms of (particles, seed), each on its own problem of `batch`, run as one series batch on
/// `g` and on the CPU (each swarm alone on its own problem there): the same histories and
/// states, bit for bit.
fn assert_series_batch_moves_as_each_alone(
    g: &GpuBackend,
    batch: &SeriesBatch<'_>,
    swarms: &[(usize, u64)],
    what: &str,
) {
    let cpu = CpuBackend::new(2).unwrap();
    let params: Vec<_> = swarms
        .iter()
        .map(|&(particles, seed)| {
            PsoConfig {
                particles,
                iterations: 30,
                ..Default::default()
            }
            .swarm_params(seed)
        })
        .collect();
    let run = |backend: &dyn Backend| {
        let mut swarms = backend.start_series_batch(batch, &params).unwrap();
        let stop = psonn::optim::stop::StopSignal::new();
        Driver::new(Schedule::every(u32::MAX, 256), &stop)
            .run_batch(&mut *swarms, &mut |_| {})
            .unwrap()
    };
    let (on_gpu, on_cpu) = (run(g), run(&cpu));
    for (k, (d, c)) in on_gpu.iter().zip(&on_cpu).enumerate() {
        assert_eq!(bits(&d.0), bits(&c.0), "{what}: swarm {k}'s history");
        assert_eq!(d.1, c.1, "{what}: swarm {k}'s state");
    }
}

#[test]
fn state_space_swarms_each_on_its_own_problem_move_in_one_batch_as_each_would_alone() {
    let Some(g) = bit_identical_gpu() else { return };
    let mut rng = StdRng::seed_from_u64(41);
    let layout = ss_layout((3, 1, 1), 10, 3);
    // Problems of other lengths, windows and origins (a record's folds and seeds).
    let problems: Vec<_> = [(90, 20), (64, 64), (120, 7), (800, 800), (790, 400)]
        .into_iter()
        .map(|shape| ss_case(&mut rng, layout, shape, (0, 1.0)).0)
        .collect();
    let batch = SeriesBatch::StateSpace(problems.iter().collect());
    let swarms = [(20, 3), (7, 4), (33, 5), (20, 6), (20, 7)];
    assert_series_batch_moves_as_each_alone(&g, &batch, &swarms, "whole runs");
    // Under a loop cap the steps run in segments; the shorter problems end before the last.
    let segmented = GpuBackend::new(None, false).unwrap().with_loop_cap(20_000);
    assert_series_batch_moves_as_each_alone(&segmented, &batch, &swarms, "in segments");
}

#[test]
fn narx_swarms_each_on_its_own_problem_move_in_one_batch_as_each_would_alone() {
    let Some(g) = bit_identical_gpu() else { return };
    let mut rng = StdRng::seed_from_u64(42);
    let problems: Vec<_> = [(80, 20), (50, 50), (110, 9)]
        .into_iter()
        .map(|shape| {
            narx_case(
                &mut rng,
                (&[4, 6, 1], OutputActivation::Linear),
                (1, 1, 2, 2),
                shape,
                (0, 1.0),
            )
            .0
        })
        .collect();
    let batch = SeriesBatch::Narx(problems.iter().collect());
    let swarms = [(20, 3), (7, 4), (33, 5)];
    assert_series_batch_moves_as_each_alone(&g, &batch, &swarms, "whole runs");
    let segmented = GpuBackend::new(None, false).unwrap().with_loop_cap(3_000);
    assert_series_batch_moves_as_each_alone(&segmented, &batch, &swarms, "in segments");
}

#[test]
fn network_swarms_each_on_its_own_samples_move_in_one_batch_as_each_would_alone() {
    let Some(mut g) = bit_identical_gpu() else {
        return;
    };
    let mut rng = StdRng::seed_from_u64(43);
    // Sets of other sizes (a record's folds), past one segment of the split shape, and a layer
    // past the private arrays (the wide kernel).
    let cases: [(&[usize], [usize; 3]); 2] =
        [(&[2, 5, 1], [1100, 300, 1030]), (&[2, 80, 1], [25, 60, 40])];
    for (layers, sizes) in cases {
        let net = layout(layers, 1.0, OutputActivation::Linear);
        let sets: Vec<Samples> = sizes
            .iter()
            .map(|&n| random_case(&mut rng, layers, n, 1, 1.0).0)
            .collect();
        let batch = SeriesBatch::Network(&net, sets.iter().collect());
        in_every_shape(&mut g, |g, shape| {
            let what = format!("{shape:?}: {layers:?} on {sizes:?} samples");
            assert_series_batch_moves_as_each_alone(g, &batch, &[(20, 3), (7, 4), (33, 5)], &what);
        });
    }
}
