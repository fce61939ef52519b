//! `psonn bench`.

use psonn::backend::Backend;
pub use psonn::flags::BenchArgs;
use psonn::jobs::bench::{self, BenchRow};
use psonn::report::output::{create_dir, json, write_atomic};
use psonn::Error;

use crate::terminal::{note, say};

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
/// `cpu` or `gpu` one of them. Writes `bench.json` into `--out`.
pub fn run(args: BenchArgs) -> Result<(), Error> {
    let plan = args.plan()?;
    let (owned, notice) = args.backends()?;
    if let (Some(n), false) = (notice, args.common.quiet) {
        note!("{n}");
    }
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
            if plan.simulation.is_some() {
                "steps"
            } else {
                "samples"
            },
            if plan.simulation.is_some() {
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
