//! `psonn bench`.

use clap::Args;

use psonn::backend::cpu::CpuBackend;
use psonn::backend::{self, Backend, BackendChoice};
use psonn::identification::narx::Lags;
use psonn::jobs::bench::{self, BenchPlan, BenchRow, Budget};
use psonn::report::output::{create_dir, json, write_atomic};
use psonn::{net, ConfigError, Error};

use super::common::CommonArgs;
use crate::terminal::{note, say};

/// Flags of `psonn bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Layer sizes (default 2,20,2; with --fit simulation NU+NY,10,1).
    #[arg(long)]
    layers: Option<String>,
    /// Swarm sizes.
    #[arg(long, value_delimiter = ',', default_value = "45,1000,10000")]
    particles: Vec<usize>,
    /// Training-set sizes (default 60,120), or with --fit simulation steps per window
    /// (default 1000).
    #[arg(long, value_delimiter = ',')]
    samples: Vec<usize>,
    /// one-step (E_T of a static network) or simulation (a NARX network's free-run error over
    /// one window: particle·steps per second).
    #[arg(long, default_value = "one-step")]
    fit: String,
    /// NARX lags NU,NY of --fit simulation (one input, one output).
    #[arg(long, default_value = "3,3")]
    lags: String,
    /// Timed PSO iterations per case.
    #[arg(long, default_value_t = 20)]
    iterations: u32,
    /// Instead of --iterations: as many iterations as fit in this many seconds per case.
    #[arg(
        long,
        value_name = "S",
        conflicts_with = "budget_evaluations",
        allow_negative_numbers = true
    )]
    budget_seconds: Option<f64>,
    /// Instead of --iterations: about this many network evaluations per case.
    #[arg(long, value_name = "E")]
    budget_evaluations: Option<u64>,
    /// Hidden sizes for the template --layers-template (instead of --layers).
    #[arg(long, value_delimiter = ',', value_name = "H,H,...")]
    hidden: Vec<usize>,
    /// Layer list with H, used with --hidden.
    #[arg(long, default_value = "2,H,2")]
    layers_template: String,
    /// exact or fast arithmetic (see `psonn train --help`).
    #[arg(long, default_value = "exact")]
    numerics: String,
}

fn print_row(r: &BenchRow) {
    let layers = r
        .layers
        .iter()
        .map(|n| n.to_string())
        .collect::<Vec<_>>()
        .join("-");
    say!(
        "{:<12} {:<34} {:<8} {:<9} {:<9} {:>9} {:>8} {:>14.4e} {:>14.3e} {:>9}",
        r.backend,
        r.adapter,
        r.numerics,
        r.kernel.as_deref().unwrap_or("-"),
        layers,
        r.particles,
        r.samples,
        r.forward_passes_per_s,
        r.seconds_per_iteration,
        r.speedup_over_cpu
            .map_or("-".to_string(), |s| format!("{s:.2}x"))
    );
}

/// Runs `psonn bench`: `--backend auto` measures the CPU and, where an adapter exists, the GPU;
/// The backends `--backend` asks to measure: `auto` is the CPU and, when there is one, a GPU.
fn measured_backends(args: &BenchArgs) -> Result<Vec<Box<dyn Backend>>, Error> {
    let choice = BackendChoice::parse(&args.common.backend)?;
    let options = args.common.backend_options(args.common.threads)?;
    let mut owned: Vec<Box<dyn Backend>> = Vec::new();
    if choice != BackendChoice::Gpu {
        owned.push(Box::new(CpuBackend::new(options.threads)?));
    }
    if choice != BackendChoice::Cpu {
        match backend::open_gpu(&options, false) {
            Ok(g) => owned.push(Box::new(g)),
            Err(e) if choice == BackendChoice::Auto => {
                if !args.common.quiet {
                    note!("notice: GPU not measured ({e})");
                }
            }
            Err(e) => return Err(e.into()),
        }
    }
    if owned.is_empty() {
        return Err(ConfigError::new("backend", "nothing to measure").into());
    }
    Ok(owned)
}

/// `cpu` or `gpu` one of them. Writes `bench.json` into `--out`.
pub fn run(args: BenchArgs) -> Result<(), Error> {
    let simulation = match args.fit.as_str() {
        "one-step" => None,
        "simulation" => Some(Lags::parse(&args.lags)?),
        other => {
            return Err(ConfigError::new(
                "fit",
                format!("expected one-step or simulation, got '{other}'"),
            )
            .into())
        }
    };
    let default_layers = match simulation {
        Some(l) => format!("{},10,1", l.inputs + l.outputs),
        None => "2,20,2".into(),
    };
    let networks = if args.hidden.is_empty() {
        vec![net::parse_layers(
            args.layers.as_deref().unwrap_or(&default_layers),
        )?]
    } else {
        args.hidden
            .iter()
            .map(|h| net::parse_layers(&args.layers_template.replace('H', &h.to_string())))
            .collect::<Result<_, _>>()?
    };
    let budget = match (args.budget_seconds, args.budget_evaluations) {
        (Some(s), _) => Budget::Seconds(s),
        (None, Some(e)) => Budget::Evaluations(e),
        (None, None) => Budget::Iterations(args.iterations),
    };
    let plan = BenchPlan {
        networks,
        particles: args.particles.clone(),
        samples: match (args.samples.is_empty(), simulation) {
            (false, _) => args.samples.clone(),
            (true, Some(_)) => vec![1000],
            (true, None) => vec![60, 120],
        },
        budget,
        seed: args.common.seed_or(1),
        numerics: net::parse_numerics(&args.numerics)?,
        simulation,
    };
    plan.validate()?;
    let owned = measured_backends(&args)?;
    let backends: Vec<&dyn Backend> = owned.iter().map(|b| b.as_ref()).collect();
    let human = !args.common.json && !args.common.quiet;
    if human {
        say!(
            "{:<12} {:<34} {:<8} {:<9} {:<9} {:>9} {:>8} {:>14} {:>14} {:>9}",
            "kind",
            "adapter",
            "numerics",
            "kernel",
            "network",
            "particles",
            if simulation.is_some() {
                "steps"
            } else {
                "samples"
            },
            if simulation.is_some() {
                "particle·steps/s"
            } else {
                "fwd passes/s"
            },
            "s/iteration",
            "vs cpu"
        );
    }
    let measured = bench::run(&plan, &backends, &mut |r| {
        if human {
            print_row(r)
        }
    })?;
    let even = bench::break_even(&measured.rows);
    if !args.common.json {
        for r in &measured.refused {
            note!(
                "psonn bench: {} refused {:?} × {} particles × {}: {}",
                r.backend,
                r.layers,
                r.particles,
                r.samples,
                r.reason
            );
        }
    }
    if human {
        for b in &even {
            match (b.compared, b.particles) {
                (true, Some(p)) => say!(
                    "break-even {:?} × {} samples: the GPU is faster from {p} particles",
                    b.layers,
                    b.samples
                ),
                (true, None) => say!(
                    "break-even {:?} × {} samples: the GPU was faster at no measured size",
                    b.layers,
                    b.samples
                ),
                (false, _) => say!(
                    "break-even {:?} × {} samples: no CPU figure to compare with (measure both with --backend auto)",
                    b.layers,
                    b.samples
                ),
            }
        }
    }
    let report = serde_json::json!({
        "budget": plan.budget,
        "rows": measured.rows,
        "refused": measured.refused,
        "break_even": even,
    });
    let out = create_dir(&args.common.out_dir("runs/bench"))?;
    write_atomic(&out.join("bench.json"), json(&report)?.as_bytes())?;
    if args.common.json {
        say!("{}", json(&report)?);
    }
    Ok(())
}
