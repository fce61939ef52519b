//! `psonn reproduce`.

use clap::Args;

use psonn::optim::{BpConfig, PsoConfig};
use psonn::output::json;
use psonn::reproduce::{self, ReproduceConfig};
use psonn::Error;

use super::common::CommonArgs;

/// Flags of `psonn reproduce`.
#[derive(Args, Debug)]
pub struct ReproduceArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Seeds 1..=N per experiment and method.
    #[arg(long, default_value_t = 10)]
    seeds: u32,
    /// PSO iterations and BP epochs (paper: 5000).
    #[arg(long, default_value_t = 5000)]
    iterations: u32,
    /// Swarm size (paper: 45).
    #[arg(long, default_value_t = 45)]
    particles: usize,
}

/// Runs `psonn reproduce`: both experiments, both methods, `--seeds` seeds; writes `report.md`,
/// `summary.json`, Figures 7–9 (SVG and PNG) into `--out`.
pub fn run(args: ReproduceArgs) -> Result<(), Error> {
    let pso = PsoConfig {
        particles: args.particles,
        iterations: args.iterations,
        ..Default::default()
    };
    let bp = BpConfig {
        epochs: args.iterations,
        ..Default::default()
    };
    let cfg = ReproduceConfig {
        seeds: args.seeds,
        pso,
        bp,
    };
    cfg.validate()?;
    cfg.pso.validate(102)?;
    cfg.bp.validate()?;
    let backend = args.common.backend()?;
    let out = args.common.out_dir("runs/reproduce");
    let quiet = args.common.quiet || args.common.json;
    let summaries = reproduce::reproduce(&cfg, backend.as_ref(), &out, &mut |experiment, seed| {
        if !quiet {
            eprintln!("{experiment}: seed {seed}/{} done", cfg.seeds);
        }
    })?;
    if args.common.json {
        println!("{}", json(&summaries));
    } else if !args.common.quiet {
        for s in &summaries {
            println!(
                "{:9}  E_T PSO-NN {:.6} ± {:.6}  BP-NN {:.6} ± {:.6}  (PSO-NN lower in {}/{} seeds)  test CR PSO-NN θ2 {:.2} % L2 {:.2} %, BP-NN θ2 {:.2} % L2 {:.2} %",
                s.experiment,
                s.pso.e_t.mean,
                s.pso.e_t.std,
                s.bp.e_t.mean,
                s.bp.e_t.std,
                s.pso_wins,
                s.crossing.len(),
                s.pso.test_correction_rate[0].mean,
                s.pso.test_correction_rate[1].mean,
                s.bp.test_correction_rate[0].mean,
                s.bp.test_correction_rate[1].mean
            );
        }
        println!(
            "paper: E_T PSO-NN {} BP-NN {}, crossing at iteration {}",
            reproduce::PAPER_PSO_E_T,
            reproduce::PAPER_BP_E_T,
            reproduce::PAPER_CROSSING
        );
        println!("report: {}", out.join("report.md").display());
    }
    Ok(())
}
