//! Backend speed: swarm evaluation (`evaluate/<backend>/<particles>x<samples>`, throughput in
//! forward passes) and the paper's full PSO-NN run (`pso_paper/<backend>/45x5000x60`), each in
//! the exact numerics (`<backend>` = cpu, gpu, lavapipe) and the fast ones (`cpu-fast`, …); and
//! the NARX simulation error (`simulation/cpu/10000x1000`: a 6-10-1 net, one window of 1,000
//! steps, throughput in particle·steps; the CPU backend: `psonn bench --fit simulation` measures
//! the GPU kernel).
//!
//! `cargo bench --bench evaluate`; fixed-seed data, 2-20-2 network.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rand::{rngs::StdRng, Rng, SeedableRng};

use psonn::backend::cpu::CpuBackend;
use psonn::backend::gpu::GpuBackend;
use psonn::backend::{Backend, Objective, SwarmJob};
use psonn::data::Samples;
use psonn::net::{self, MlpLayout, Numerics, OutputActivation};
use psonn::optim::PsoConfig;

fn layout(numerics: Numerics) -> MlpLayout {
    net::layout(&[2, 20, 2], 1.0, OutputActivation::Linear)
        .expect("2-20-2 is valid")
        .with_numerics(numerics)
}

/// Both numerics, with the id suffix of each.
const NUMERICS: [(Numerics, &str); 2] = [(Numerics::Exact, ""), (Numerics::Fast, "-fast")];

fn samples(n: usize, rng: &mut StdRng) -> Samples {
    Samples {
        x: (0..2 * n).map(|_| rng.random::<f32>()).collect(),
        y: (0..2 * n).map(|_| rng.random::<f32>()).collect(),
        len: n,
    }
}

/// The CPU backend, and the GPU backend when a hardware adapter exists (id `gpu`). Lavapipe is
/// measured only with `PSONN_BENCH_LAVAPIPE=1`, under the id `lavapipe`: a CPU driver's figure.
fn backends() -> Vec<(&'static str, Box<dyn Backend>)> {
    let mut list: Vec<(&'static str, Box<dyn Backend>)> =
        vec![("cpu", Box::new(CpuBackend::new(0).expect("CPU backend")))];
    match GpuBackend::new(None, true) {
        Ok(g) => list.push(("gpu", Box::new(g))),
        Err(e) if std::env::var("PSONN_BENCH_LAVAPIPE").as_deref() == Ok("1") => {
            eprintln!("no hardware GPU ({e}); measuring lavapipe");
            if let Ok(g) = GpuBackend::new(Some("llvmpipe"), false) {
                list.push(("lavapipe", Box::new(g)));
            }
        }
        Err(e) => eprintln!("GPU group skipped: {e}"),
    }
    list
}

fn evaluate(c: &mut Criterion) {
    let mut rng = StdRng::seed_from_u64(1);
    let mut group = c.benchmark_group("evaluate");
    group.sample_size(10);
    for (name, backend) in backends() {
        for (numerics, suffix) in NUMERICS {
            let layout = layout(numerics);
            for particles in [45usize, 1_000, 10_000, 100_000] {
                let positions: Vec<f32> = (0..particles * layout.params())
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect();
                for n in [60usize, 120] {
                    let data = samples(n, &mut rng);
                    group.throughput(Throughput::Elements((particles * n) as u64));
                    group.bench_with_input(
                        BenchmarkId::new(format!("{name}{suffix}"), format!("{particles}x{n}")),
                        &(),
                        |b, _| {
                            b.iter(|| {
                                backend
                                    .evaluate(&Objective::network(&layout, &data), &positions)
                                    .expect("evaluate")
                            })
                        },
                    );
                }
            }
        }
    }
    group.finish();
}

fn pso_paper(c: &mut Criterion) {
    let data = samples(60, &mut StdRng::seed_from_u64(2));
    let params = PsoConfig::default().swarm_params(1);
    let mut group = c.benchmark_group("pso_paper");
    group.sample_size(10);
    group.throughput(Throughput::Elements(45 * 5001 * 60));
    for (name, backend) in backends() {
        for (numerics, suffix) in NUMERICS {
            let layout = layout(numerics);
            group.bench_function(
                BenchmarkId::new(format!("{name}{suffix}"), "45x5000x60"),
                |b| {
                    b.iter(|| {
                        let job = SwarmJob {
                            objective: Objective::network(&layout, &data),
                            params: params.clone(),
                            resume: None,
                        };
                        let mut swarm = backend.start_swarm(job).expect("swarm");
                        swarm.run(5000).expect("run")
                    })
                },
            );
        }
    }
    group.finish();
}

fn simulation(c: &mut Criterion) {
    use psonn::identification::narx::Lags;
    let mut rng = StdRng::seed_from_u64(3);
    let layout = net::layout(&[6, 10, 1], 1.0, OutputActivation::Linear).expect("6-10-1");
    let lags = Lags::parse("3,3").expect("lags");
    let objective = psonn::jobs::bench::simulation_case(&layout, lags, 1000, &mut rng);
    let particles = 10_000;
    let positions: Vec<f32> = (0..particles * layout.params())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let backend = CpuBackend::new(0).expect("CPU backend");
    let mut group = c.benchmark_group("simulation");
    group.sample_size(10);
    group.throughput(Throughput::Elements((particles * objective.steps()) as u64));
    group.bench_function(BenchmarkId::new("cpu", "10000x1000"), |b| {
        b.iter(|| {
            let simulation = Objective::simulation(objective.problem());
            backend.evaluate(&simulation, &positions).expect("evaluate")
        })
    });
    group.finish();
}

/// A 2-state neural state-space model (f and g of 10 neurons, an encoder of 3 lags) simulated
/// for 10,000 particles over 1,000 steps: particle·steps per second.
fn state_space(c: &mut Criterion) {
    use psonn::identification::narx::Lags;
    let mut rng = StdRng::seed_from_u64(4);
    let layout = net::layout(&[6, 10, 1], 1.0, OutputActivation::Linear).expect("6-10-1");
    let lags = Lags::parse("3,3").expect("lags");
    let narx = psonn::jobs::bench::simulation_case(&layout, lags, 1000, &mut rng);
    let problem = psonn::jobs::bench::state_space_case(&narx, 2, 10, &mut rng);
    let particles = 10_000;
    let positions: Vec<f32> = (0..particles * problem.layout.params())
        .map(|_| rng.random_range(-0.05..0.05))
        .collect();
    let backend = CpuBackend::new(0).expect("CPU backend");
    let mut group = c.benchmark_group("state_space");
    group.sample_size(10);
    group.throughput(Throughput::Elements((particles * problem.steps()) as u64));
    group.bench_function(BenchmarkId::new("cpu", "2x10x10000x1000"), |b| {
        b.iter(|| {
            let objective = Objective::state_space(&problem);
            backend.evaluate(&objective, &positions).expect("evaluate")
        })
    });
    group.finish();
}

criterion_group!(benches, evaluate, pso_paper, simulation, state_space);
criterion_main!(benches);
