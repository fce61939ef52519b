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
    for line in left_out_lines(&r.left_out) {
        say!("{line}");
    }
}

/// The CLI's lines on the default candidates left out of a record: one naming the swarm fits
/// over the budget's bound, one the orders too long for the blocks (report.md gives each its own
/// row).
fn left_out_lines(left_out: &[LeftOut]) -> Vec<String> {
    let (mut work, mut lags) = (Vec::new(), Vec::new());
    let (mut cap, mut budget, mut blocks) = (0, u64::MAX, 0);
    for l in left_out {
        match l.why {
            LeftOutWhy::Work {
                cap: c, budget: b, ..
            } => {
                work.push(l.name.as_str());
                (cap, budget) = (c, budget.min(b));
            }
            LeftOutWhy::Lags { blocks: b, .. } => {
                lags.push(l.name.as_str());
                blocks = b;
            }
        }
    }
    let mut lines = Vec::new();
    if !work.is_empty() {
        lines.push(format!(
            "left out of this record: {} (one fit over {:.1e} particle·steps; --budget {budget} includes the first of them)",
            work.join(", "),
            cap as f64
        ));
    }
    if !lags.is_empty() {
        lines.push(format!(
            "left out of this record: {} (their lags leave too few rows to score in blocks of {blocks} rows)",
            lags.join(", ")
        ));
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_left_out_candidates_are_named_on_one_line_a_kind_with_the_smallest_budget_that_takes_one(
    ) {
        let work = |name: &str, budget: u64| LeftOut {
            name: name.into(),
            why: LeftOutWhy::Work {
                work: budget * 2_000_000_000,
                cap: 2_000_000_000,
                budget,
            },
        };
        let lags = |name: &str| LeftOut {
            name: name.into(),
            why: LeftOutWhy::Lags {
                needs: 37,
                blocks: 36,
            },
        };
        assert!(left_out_lines(&[]).is_empty());
        let left = [
            work("ss3-pso/s1", 18),
            lags("arx-7"),
            work("narx3-sim/s1", 4),
            lags("oe-7"),
        ];
        assert_eq!(
            left_out_lines(&left),
            [
                "left out of this record: ss3-pso/s1, narx3-sim/s1 (one fit over 2.0e9 particle·steps; --budget 4 includes the first of them)",
                "left out of this record: arx-7, oe-7 (their lags leave too few rows to score in blocks of 36 rows)",
            ]
        );
    }
}
