//! `psonn identify`.

pub use psonn::flags::IdentifyArgs;
use psonn::jobs::identify::{IdentifyResult, LeftOut, LeftOutWhy};
use psonn::Error;

use super::common::ChosenBackend;
use super::progress::Bar;
use super::session::{Session, Workload};
use crate::terminal::say;

/// Checks the flags, every candidate and the data without fitting: the job's size (the
/// largest fit's, and the work of every candidate on every block and its refit).
pub fn check(args: &IdentifyArgs) -> Result<Workload, Error> {
    let job = args.job()?;
    let sizes = job.fit_sizes()?;
    let fits = job.folds as u64 + 1;
    let max =
        |f: fn(&psonn::jobs::identify::FitSize) -> u64| sizes.iter().map(f).max().unwrap_or(0);
    let work = sizes.iter().fold(0u64, |acc, s| {
        [
            s.params as u64,
            s.samples as u64,
            u64::from(s.iterations),
            fits,
        ]
        .iter()
        .fold(s.particles as u64, |w, &n| w.saturating_mul(n))
        .saturating_add(acc)
    });
    Ok(Workload {
        particles: max(|s| s.particles as u64),
        params: max(|s| s.params as u64),
        samples: max(|s| s.samples as u64),
        iterations: max(|s| u64::from(s.iterations)),
        columns: max(|s| s.columns as u64),
        runs: (sizes.len() as u64).saturating_mul(fits),
        work,
        // Its progress counts the candidates' block fits (the refit ends it).
        steps: (sizes.len() as u64).saturating_mul(job.folds as u64),
    })
}

/// Identifies in `session`: its backend, its folder (results and the blocks' scores, so a job
/// resumed after a restart keeps them), its stop; the summary.
pub fn execute(args: &IdentifyArgs, session: &Session) -> Result<String, Error> {
    let mut job = args.job()?;
    job.cache = Some(session.out.join("cv"));
    job.stop = session.stop.clone();
    let reporter = session.reporter;
    let result = job.run(
        session.backend,
        &mut |done: usize, total: usize, what: &str| {
            reporter.progress(done as u32, total as u32, f64::NAN);
            if done > 0 {
                reporter.note(&format!("[{done}/{total}] {what}"));
            }
        },
    )?;
    result.write(&session.out)?;
    psonn::report::output::json(&result.summary())
}

/// Runs `psonn identify`.
pub fn run(args: IdentifyArgs) -> Result<(), Error> {
    // Every setting and candidate is refused before a backend is made or a fit starts.
    let job = args.job()?;
    job.validate()?;
    let backend = args.common.backend()?;
    let bar = Bar::new((job.candidates.len() * job.folds) as u32, args.common.quiet);
    if job.shard.is_some() {
        let done = job.run_share(
            backend.as_ref(),
            &mut |done: usize, total: usize, what: &str| bar.step(done as u32, total as u32, what),
        );
        bar.finish();
        let done = done?;
        if args.common.json {
            say!("{}", psonn::report::output::json(&done)?);
        } else if !args.common.quiet {
            say!(
                "shard {}: {} of the {} block fits ({} from cv/) in {:.1} s, scored into {}; once every shard has ended, the same command without --shard chooses, refits and tests",
                done.shard,
                done.block_fits,
                done.total_block_fits,
                done.from_cache,
                done.seconds,
                args.out_dir().join("cv").display()
            );
        }
        return Ok(());
    }
    let result = job.run(
        backend.as_ref(),
        &mut |done: usize, total: usize, what: &str| bar.step(done as u32, total as u32, what),
    );
    bar.finish();
    let result = result?;
    let out = args.out_dir();
    result.write(&out)?;
    if args.common.json {
        say!("{}", psonn::report::output::json(&result.summary())?);
    } else if !args.common.quiet {
        report(&result, &out);
    }
    Ok(())
}

fn report(r: &IdentifyResult, out: &std::path::Path) {
    say!("{}", r.verdict());
    if let Some(hint) = r.ensemble_hint() {
        say!("  {hint}");
    }
    for t in r.test_fits() {
        say!(
            "  test free-run {:18} RMS {}  fit {}{}",
            t.name,
            t.rms_text(),
            t.fit_text(),
            if t.diverged { " (diverged)" } else { "" }
        );
    }
    if let Some(outside) = r.outside_text() {
        say!("  the test part leaves the estimation part's range (the models extrapolate there): {outside}");
    }
    let disqualified = r.candidates.iter().filter(|c| c.cv.is_none()).count();
    let notes: Vec<&str> = r
        .candidates
        .iter()
        .filter_map(|c| c.ineligible.as_deref())
        .collect();
    let refits = notes
        .iter()
        .filter(|w| w.starts_with(psonn::jobs::identify::REFIT_REFUSED))
        .count();
    let ineligible = match (notes.len() - refits, refits) {
        (0, 0) => String::new(),
        (n, 0) => format!(", {n} not eligible: too many of their seeds disqualified"),
        (0, m) => format!(", {m} not eligible: their refits failed the checks on the estimation part"),
        (n, m) => format!(", {} not eligible: {n} with too many of their seeds disqualified, {m} whose refits failed the checks on the estimation part", n + m),
    };
    let cached = match r.from_cache {
        0 => String::new(),
        n => format!(", {n} block fits from cv/"),
    };
    say!(
        "{} candidates × {} blocks in {:.1} s ({disqualified} disqualified{ineligible}{cached}); model.json, report.md, candidates.csv in {}",
        r.candidates.len(),
        r.parts.blocks.len(),
        r.seconds,
        out.display()
    );
    if let Some(limits) = r.limits_text() {
        say!("the outputs saturate in the estimation part: every simulated run held at {limits}");
    }
    // One line for the swarm fits over the budget's bound, one for the orders too long for the
    // blocks (report.md gives each its own row).
    let (work, lags): (Vec<&LeftOut>, Vec<&LeftOut>) = r
        .left_out
        .iter()
        .partition(|l| matches!(l.why, LeftOutWhy::Work { .. }));
    let names = |of: &[&LeftOut]| {
        of.iter()
            .map(|l| l.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let Some(LeftOutWhy::Work { cap, .. }) = work.first().map(|l| &l.why) {
        let budget = work
            .iter()
            .filter_map(|l| match l.why {
                LeftOutWhy::Work { budget, .. } => Some(budget),
                LeftOutWhy::Lags { .. } => None,
            })
            .min()
            .unwrap_or(1);
        say!(
            "left out of this record: {} (one fit over {:.1e} particle·steps; --budget {budget} includes the first of them)",
            names(&work),
            *cap as f64
        );
    }
    if let Some(LeftOutWhy::Lags { blocks, .. }) = lags.first().map(|l| &l.why) {
        say!(
            "left out of this record: {} (their lags leave too few rows to score in blocks of {blocks} rows)",
            names(&lags)
        );
    }
}
