//! `psonn sweep` and `psonn merge`.

use std::path::PathBuf;

use clap::Args;

use psonn::output::json;
use psonn::sweep::{self, Shard, SweepPlan};
use psonn::{ConfigError, Error};

use super::common::CommonArgs;
use super::progress::Bar;

/// Flags of `psonn sweep`.
#[derive(Args, Debug)]
pub struct SweepArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Swarm sizes.
    #[arg(long, value_delimiter = ',', value_name = "N,N,...")]
    particles: Vec<usize>,
    /// Hidden-layer sizes (for H in --layers-template).
    #[arg(long, value_delimiter = ',', value_name = "H,H,...")]
    hidden: Vec<usize>,
    /// Seeds 1..=N per (particles, hidden).
    #[arg(long, default_value_t = 5)]
    seeds: u32,
    /// Data sets: arbitrary, circle or CSV files (with --inputs/--outputs).
    #[arg(long, value_delimiter = ',', default_value = "arbitrary")]
    dataset: Vec<String>,
    /// Input columns of CSV data sets.
    #[arg(long, value_delimiter = ',')]
    inputs: Vec<String>,
    /// Output columns of CSV data sets.
    #[arg(long, value_delimiter = ',')]
    outputs: Vec<String>,
    /// Layer list with H for the hidden size.
    #[arg(long, default_value = "2,H,2")]
    layers_template: String,
    /// PSO iterations per run.
    #[arg(long, default_value_t = 1000)]
    iterations: u32,
    /// The grid from a TOML file instead of the flags above.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["particles", "hidden"])]
    config: Option<PathBuf>,
    /// Run every cell alone even on a GPU (by default a GPU runs the cells of one network and
    /// data set together in the same dispatches).
    #[arg(long)]
    no_batch: bool,
    /// Run only cells i, i+N, … of the sorted grid (0-based I/N), e.g. a Slurm array task.
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
}

/// Runs `psonn sweep`.
pub fn run(args: SweepArgs) -> Result<(), Error> {
    let plan = match &args.config {
        Some(path) => SweepPlan::from_toml(path)?,
        None => SweepPlan {
            particles: args.particles.clone(),
            hidden: args.hidden.clone(),
            seeds: args.seeds,
            datasets: args.dataset.clone(),
            inputs: args.inputs.clone(),
            outputs: args.outputs.clone(),
            layers_template: args.layers_template.clone(),
            iterations: args.iterations,
        },
    };
    plan.validate()?;
    for cell in plan.cells().iter().take(1) {
        plan.job(cell)?.prepare()?;
    }
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    let backend = args.common.backend()?;
    let out = args.common.out_dir("runs/sweep");
    let quiet = args.common.quiet || args.common.json;
    let bar = Bar::new(0, quiet);
    sweep::run(
        &plan,
        shard,
        backend.as_ref(),
        &out,
        !args.no_batch,
        &mut |done, total, result| {
            bar.cells(done, total);
            match result {
            None if done > 0 && !quiet => eprintln!("{done} of {total} cells already finished in {}: skipped", out.display()),
            Some(r) if !quiet => bar.println(&format!(
                "[{done}/{total}] {} particles {} hidden {} seed {}: E_T {:.6}, test CR {:?}, {:.2} s",
                r.cell.dataset,
                r.cell.particles,
                r.cell.hidden,
                r.cell.seed,
                r.train_e_t,
                r.test_correction_rate.iter().map(|c| format!("{c:.2}")).collect::<Vec<_>>(),
                r.wall_time_s
            )),
            _ => {}
        }
        },
    )?;
    bar.finish();
    let summary = sweep::aggregate(&out)?;
    if args.common.json {
        println!("{}", json(&summary));
    } else if !args.common.quiet {
        println!(
            "{} cell groups in {} (results.csv, results.json, pictures)",
            summary.len(),
            out.display()
        );
    }
    Ok(())
}

/// Flags of `psonn merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Shard folders of one sweep.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
}

/// Runs `psonn merge`.
pub fn merge(args: MergeArgs) -> Result<(), Error> {
    let out =
        args.common.out.clone().ok_or_else(|| {
            ConfigError::new("out", "merge needs --out DIR for the combined results")
        })?;
    let summary = sweep::merge(&args.dirs, &out)?;
    if args.common.json {
        println!("{}", json(&summary));
    } else if !args.common.quiet {
        println!(
            "merged {} folders: {} cell groups in {}",
            args.dirs.len(),
            summary.len(),
            out.display()
        );
    }
    Ok(())
}
