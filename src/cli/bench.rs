//! `psonn bench`.

use clap::Args;

use psonn::backend::cpu::CpuBackend;
use psonn::backend::gpu::GpuBackend;
use psonn::backend::{Backend, BackendChoice};
use psonn::bench::{self, BenchPlan, BenchRow};
use psonn::output::{create_dir, json, write_atomic};
use psonn::{net, ConfigError, Error};

use super::common::CommonArgs;

/// Flags of `psonn bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Layer sizes.
    #[arg(long, default_value = "2,20,2")]
    layers: String,
    /// Swarm sizes.
    #[arg(long, value_delimiter = ',', default_value = "45,1000,10000")]
    particles: Vec<usize>,
    /// Training-set sizes.
    #[arg(long, value_delimiter = ',', default_value = "60,120")]
    samples: Vec<usize>,
    /// Timed PSO iterations per case.
    #[arg(long, default_value_t = 20)]
    iterations: u32,
}

fn print_row(r: &BenchRow) {
    println!(
        "{:<12} {:<34} {:>9} {:>8} {:>14.4e} {:>14.3e} {:>9}",
        r.backend,
        r.adapter,
        r.particles,
        r.samples,
        r.forward_passes_per_s,
        r.seconds_per_iteration,
        r.speedup_over_cpu
            .map_or("-".to_string(), |s| format!("{s:.2}x"))
    );
}

/// Runs `psonn bench`: `--backend auto` measures the CPU and, where an adapter exists, the GPU;
/// `cpu` or `gpu` one of them. Writes `bench.json` into `--out`.
pub fn run(args: BenchArgs) -> Result<(), Error> {
    let plan = BenchPlan {
        layers: net::parse_layers(&args.layers)?,
        particles: args.particles.clone(),
        samples: args.samples.clone(),
        iterations: args.iterations,
        seed: args.common.seed_or(1),
    };
    plan.validate()?;
    let choice = BackendChoice::parse(&args.common.backend)?;
    let mut owned: Vec<Box<dyn Backend>> = Vec::new();
    if choice != BackendChoice::Gpu {
        owned.push(Box::new(CpuBackend::new(args.common.threads)?));
    }
    if choice != BackendChoice::Cpu {
        match GpuBackend::new(args.common.adapter.as_deref(), false) {
            Ok(g) => owned.push(Box::new(g)),
            Err(e) if choice == BackendChoice::Auto => {
                if !args.common.quiet {
                    eprintln!("notice: GPU not measured ({e})");
                }
            }
            Err(e) => return Err(e.into()),
        }
    }
    if owned.is_empty() {
        return Err(ConfigError::new("backend", "nothing to measure").into());
    }
    let backends: Vec<&dyn Backend> = owned.iter().map(|b| b.as_ref()).collect();
    let human = !args.common.json && !args.common.quiet;
    if human {
        println!(
            "{:<12} {:<34} {:>9} {:>8} {:>14} {:>14} {:>9}",
            "kind", "adapter", "particles", "samples", "fwd passes/s", "s/iteration", "vs cpu"
        );
    }
    let rows = bench::run(&plan, &backends, &mut |r| {
        if human {
            print_row(r)
        }
    })?;
    let out = create_dir(&args.common.out_dir("runs/bench"))?;
    write_atomic(&out.join("bench.json"), json(&rows).as_bytes())?;
    if args.common.json {
        println!("{}", json(&rows));
    }
    Ok(())
}
