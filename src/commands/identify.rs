//! `psonn identify`.

pub use psonn::flags::IdentifyArgs;
use psonn::jobs::identify::IdentifyResult;
use psonn::Error;

use super::common::ChosenBackend;
use super::progress::Bar;
use crate::terminal::say;

/// Runs `psonn identify`.
pub fn run(args: IdentifyArgs) -> Result<(), Error> {
    // Every setting and candidate is refused before a backend is made or a fit starts.
    let job = args.job()?;
    job.validate()?;
    let backend = args.common.backend()?;
    let bar = Bar::new(job.candidates.len() as u32, args.common.quiet);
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
    for t in r.test_fits() {
        say!(
            "  test free-run {:18} RMS {}  fit {}{}",
            t.name,
            t.rms
                .iter()
                .map(|v| format!("{v:.5}"))
                .collect::<Vec<_>>()
                .join(", "),
            t.fit_percent
                .iter()
                .map(|v| format!("{v:.1} %"))
                .collect::<Vec<_>>()
                .join(", "),
            if t.diverged { " (diverged)" } else { "" }
        );
    }
    let disqualified = r.candidates.iter().filter(|c| c.cv.is_none()).count();
    say!(
        "{} candidates × {} blocks in {:.1} s ({disqualified} disqualified); model.json, report.md, candidates.csv in {}",
        r.candidates.len(),
        r.parts.blocks.len(),
        r.seconds,
        out.display()
    );
}
