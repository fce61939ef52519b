//! `psonn sweep` and `psonn merge`.

use std::path::PathBuf;

use clap::Args;

pub use psonn::flags::SweepArgs;

use psonn::jobs::sweep::{self, GroupSummary, Shard};
use psonn::optim::stop::StopSignal;
use psonn::report::output::json;
use psonn::{net, ConfigError, Error};

use super::common::{ChosenBackend, CommonArgs};
use super::progress::Bar;
use super::session::{Session, Workload};
use crate::terminal::{note, say};

/// Checks the grid and every data set without training: the largest cell, the number of cells
/// and the whole sweep's work, by arithmetic on the grid's lists (a grid is not built to be
/// measured: one of 10^9 cells is refused by its numbers, not by exhausting memory).
pub fn check(args: &SweepArgs) -> Result<Workload, Error> {
    let plan = args.plan()?;
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    let cell = |dataset: &str, hidden: usize| psonn::jobs::sweep::Cell {
        dataset: dataset.to_string(),
        particles: plan.particles[0],
        hidden,
        seed: 1,
    };
    let mut workload = Workload::default();
    let mut samples_sum = 0u64;
    for dataset in &plan.datasets {
        let (data, _) = plan.job(&cell(dataset, plan.hidden[0]))?.prepare()?;
        workload.samples = workload.samples.max(data.train.len as u64);
        samples_sum = samples_sum.saturating_add(data.train.len as u64);
    }
    let mut params_sum = 0u64;
    for &hidden in &plan.hidden {
        let job = plan.job(&cell(&plan.datasets[0], hidden))?;
        let layout = net::layout(&job.layers, job.gain, job.output)?;
        workload.params = workload.params.max(layout.params() as u64);
        params_sum = params_sum.saturating_add(layout.params() as u64);
        workload.columns = workload
            .columns
            .max((layout.inputs() + layout.outputs()) as u64);
    }
    let particles_sum = plan
        .particles
        .iter()
        .fold(0u64, |acc, &p| acc.saturating_add(p as u64));
    workload.particles = plan.particles.iter().max().copied().unwrap_or(0) as u64;
    workload.iterations = plan.iterations as u64;
    let seeds = plan.seeds as u64;
    workload.runs = [plan.particles.len(), plan.hidden.len()]
        .iter()
        .fold(plan.datasets.len() as u64 * seeds, |acc, &n| {
            acc.saturating_mul(n as u64)
        });
    workload.work = [particles_sum, params_sum, seeds, workload.iterations]
        .iter()
        .fold(samples_sum, |acc, &n| acc.saturating_mul(n));
    // Its progress counts this shard's cells (cell i runs on shard i mod N), counted, not
    // listed: a grid refused for its size never builds its cells.
    let cells = workload.runs;
    workload.steps = match shard {
        Some(s) => cells
            .saturating_sub(s.index as u64)
            .div_ceil(s.count as u64),
        None => cells,
    };
    Ok(workload)
}

/// Runs the sweep's cells not yet finished in the session's folder; the cell groups.
pub fn execute(args: &SweepArgs, session: &Session) -> Result<Vec<GroupSummary>, Error> {
    let plan = args.plan()?;
    plan.check_data()?;
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    let out = &session.out;
    let reporter = session.reporter;
    let mut best = f64::INFINITY;
    sweep::run(
        &plan,
        shard,
        session.backend,
        out,
        !args.no_batch,
        &session.stop,
        &mut |done, total, result| {
            // The best cell so far (the cells are different networks: their E_T is compared,
            // not followed as a curve).
            if let Some(r) = result {
                best = best.min(r.train_e_t);
            }
            reporter.progress(done as u32, total as u32, best);
            match result {
                None if done > 0 => reporter.note(&format!(
                    "{done} of {total} cells already finished in {}: skipped",
                    out.display()
                )),
                Some(r) => reporter.note(&format!(
                    "[{done}/{total}] {} particles {} hidden {} seed {}: E_T {:.6}, test CR {:?}, {:.2} s",
                    r.cell.dataset,
                    r.cell.particles,
                    r.cell.hidden,
                    r.cell.seed,
                    r.train_e_t,
                    r.test_correction_rate
                        .iter()
                        .map(|c| format!("{c:.2}"))
                        .collect::<Vec<_>>(),
                    r.wall_time_s
                )),
                None => {}
            }
        },
    )?;
    sweep::aggregate(out)
}

/// Runs `psonn sweep`.
pub fn run(args: SweepArgs) -> Result<(), Error> {
    args.plan()?;
    let backend = args.common.backend()?;
    let out = args.common.out_dir("runs/sweep");
    let bar = Bar::new(0, args.common.quiet || args.common.json);
    let session = Session {
        backend: backend.as_ref(),
        out: out.clone(),
        reporter: &bar,
        stop: StopSignal::new(),
    };
    let summary = execute(&args, &session);
    bar.finish();
    let summary = summary?;
    if args.common.json {
        say!("{}", json(&summary)?);
    } else if !args.common.quiet {
        say!(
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
    let merged = sweep::merge(&args.dirs, &out)?;
    if !merged.missing.is_empty() && !args.common.quiet {
        let shown: Vec<&str> = merged.missing.iter().take(10).map(String::as_str).collect();
        let more = merged.missing.len() - shown.len();
        note!(
            "warning: {} cell(s) of the sweep are in none of the folders (a shard that did not finish?): {}{}",
            merged.missing.len(),
            shown.join(", "),
            if more > 0 { format!(" and {more} more") } else { String::new() }
        );
    }
    if args.common.json {
        say!("{}", json(&merged.groups)?);
    } else if !args.common.quiet {
        say!(
            "merged {} folders: {} cell groups in {}",
            args.dirs.len(),
            merged.groups.len(),
            out.display()
        );
    }
    Ok(())
}
