//! The mean of one fit's seeds (`--ensemble`): the free runs of a nonlinear fit's seeds on each
//! held-out block, averaged step by step and judged like any candidate's run. Every seed of a
//! fold was fitted on the same blocks, so the mean's score on the held-out block is as honest
//! as a single seed's; where the seeds err differently (the data do not pin the model down),
//! the mean cancels part of it.

use super::ensemble_selection::Library;
use super::score::{self, FoldScore};
use super::{Candidate, CandidateReport, FoldResult};

/// One block's free run: a row per step, a column per output (physical units).
pub type FreeRun = Vec<Vec<f64>>;

/// A seed mean: the candidates it averages and its report row.
pub struct SeedMean {
    /// The seeds (indices into the candidates).
    pub members: Vec<usize>,
    /// Its row: `<fit>/mean`, its folds' scores and CV score.
    pub report: CandidateReport,
}

/// The step-by-step mean of `runs` that end on the same row, over the rows every one covers (a
/// run of longer lags starts later); a run given twice weighs twice.
pub fn mean_run(runs: &[&FreeRun]) -> FreeRun {
    let steps = runs.iter().map(|r| r.len()).min().unwrap_or(0);
    let tails: Vec<&[Vec<f64>]> = runs.iter().map(|r| &r[r.len() - steps..]).collect();
    let n = runs.len() as f64;
    (0..steps)
        .map(|t| {
            (0..tails[0][t].len())
                .map(|k| tails.iter().map(|r| r[t][k]).sum::<f64>() / n)
                .collect()
        })
        .collect()
}

/// The seed mean of every nonlinear fit (the same name and flags) with at least two seeds that
/// were scored on every block and left a free run for each in `library` (its runs judged as the
/// ensemble selection judges a mean). A fit none of whose seeds may be chosen
/// ([`CandidateReport::ineligible`]) gives a mean that may not be either.
pub fn seed_means(
    candidates: &[Candidate],
    reports: &[CandidateReport],
    library: &Library<'_>,
) -> Vec<SeedMean> {
    let runs = library.runs;
    let mut groups: Vec<((String, String), Vec<usize>)> = Vec::new();
    for (i, c) in candidates.iter().enumerate() {
        let Candidate::Train { name, .. } = c else {
            continue;
        };
        let complete = reports[i].cv.is_some() && runs[i].iter().all(Option::is_some);
        if !complete {
            continue;
        }
        let key = (name.clone(), c.flags());
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, members)) => members.push(i),
            None => groups.push((key, vec![i])),
        }
    }
    groups
        .into_iter()
        .filter(|(_, members)| members.len() >= 2)
        .map(|((name, flags), members)| {
            let report = mean_report(format!("{name}/mean"), &flags, &members, reports, library);
            SeedMean { report, members }
        })
        .collect()
}

/// The mean of a seed mean's `members` (seeds of one fit) but those in `failed` (whose refits
/// failed the checks on the whole estimation part), named `<fit>/mean-of-<n>`: scored on the
/// blocks as the first mean was, and None when fewer than two seeds are left.
pub fn without(
    candidates: &[Candidate],
    reports: &[CandidateReport],
    library: &Library<'_>,
    members: &[usize],
    failed: &[usize],
) -> Option<SeedMean> {
    let kept: Vec<usize> = members
        .iter()
        .copied()
        .filter(|i| !failed.contains(i))
        .collect();
    let c @ Candidate::Train { name, .. } = &candidates[*kept.first()?] else {
        return None;
    };
    (kept.len() >= 2).then(|| SeedMean {
        report: mean_report(
            format!("{name}/mean-of-{}", kept.len()),
            &c.flags(),
            &kept,
            reports,
            library,
        ),
        members: kept,
    })
}

/// The report row `name` of the mean of `members`, seeds of one fit of `flags`: each block's
/// mean run judged as any candidate's run, and not eligible when a member is not.
fn mean_report(
    name: String,
    flags: &str,
    members: &[usize],
    reports: &[CandidateReport],
    library: &Library<'_>,
) -> CandidateReport {
    let folds: Vec<FoldResult> = (0..library.blocks.len())
        .map(|k| library.judge(members, k))
        .collect();
    let cv = folds
        .iter()
        .map(|f| f.as_ref().ok().map(|f: &FoldScore| f.score))
        .collect::<Option<Vec<f64>>>()
        .and_then(|s| score::cv_score(&s));
    let seeds: Vec<String> = members.iter().map(|&i| reports[i].name.clone()).collect();
    CandidateReport {
        name,
        linear: false,
        flags: format!("{flags} (the mean of {})", seeds.join(", ")),
        folds,
        cv,
        seconds: members.iter().map(|&i| reports[i].seconds).sum(),
        ineligible: members.iter().find_map(|&i| reports[i].ineligible.clone()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{Column, Range};

    fn seed(seed: u64) -> Candidate {
        Candidate::Train {
            name: "fit".into(),
            flags: vec!["--lags".into(), "1,1".into()],
            seed,
            bounded: false,
        }
    }

    fn report(name: &str, cv: Option<f64>) -> CandidateReport {
        CandidateReport {
            name: name.into(),
            linear: false,
            flags: "--lags 1,1".into(),
            folds: Vec::new(),
            cv,
            seconds: 1.0,
            ineligible: None,
        }
    }

    /// Scores `runs` (a candidate's runs on each of two blocks measured at 1.0) on a library of
    /// one output in 0..2.
    fn on_two_blocks<T>(runs: &[Vec<Option<FreeRun>>], score: impl FnOnce(&Library<'_>) -> T) -> T {
        let measured = vec![vec![1.0]; 4];
        let blocks = vec![measured.clone(), measured];
        let y = [Column {
            name: "y".into(),
            range: Range { min: 0.0, max: 2.0 },
        }];
        score(&Library {
            runs,
            blocks: &blocks,
            outputs: &y,
            scale: &[1.0],
        })
    }

    #[test]
    fn two_seeds_that_err_on_opposite_sides_average_to_a_lower_score_than_either() {
        let candidates = [seed(1), seed(2), seed(3)];
        let reports = [
            report("fit/s1", Some(0.2)),
            report("fit/s2", Some(0.2)),
            report("fit/s3", None),
        ];
        let above: FreeRun = vec![vec![1.2]; 4];
        let below: FreeRun = vec![vec![0.8]; 4];
        let runs = vec![
            vec![Some(above.clone()), Some(above)],
            vec![Some(below.clone()), Some(below)],
            vec![None, None],
        ];
        let means = on_two_blocks(&runs, |l| seed_means(&candidates, &reports, l));
        assert_eq!(means.len(), 1);
        // The disqualified third seed is not a member.
        assert_eq!(means[0].members, vec![0, 1]);
        assert_eq!(means[0].report.name, "fit/mean");
        let cv = means[0].report.cv.unwrap();
        assert!(cv < 1e-9, "the errors cancel: {cv}");
        assert_eq!(
            mean_run(&[&vec![vec![1.0, 3.0]], &vec![vec![2.0, 5.0]]]),
            vec![vec![1.5, 4.0]]
        );
    }

    #[test]
    fn a_mean_made_again_without_a_failed_refit_is_scored_on_the_other_seeds_runs() {
        let candidates = [seed(1), seed(2), seed(3)];
        let reports = [
            report("fit/s1", Some(0.2)),
            report("fit/s2", Some(0.2)),
            report("fit/s3", Some(0.1)),
        ];
        let run = |v: f64| -> Vec<Option<FreeRun>> { vec![Some(vec![vec![v]; 4]); 2] };
        let runs = vec![run(1.2), run(0.8), run(1.1)];
        let mean_without = |failed: &[usize]| {
            on_two_blocks(&runs, |l| {
                without(&candidates, &reports, l, &[0, 1, 2], failed)
            })
        };
        let mean = mean_without(&[2]).unwrap();
        assert_eq!(mean.members, vec![0, 1]);
        assert_eq!(mean.report.name, "fit/mean-of-2");
        assert!(mean.report.flags.ends_with("(the mean of fit/s1, fit/s2)"));
        // Seeds 1 and 2 cancel; with the third their mean would be 1.0333.
        let cv = mean.report.cv.unwrap();
        assert!(cv < 1e-9, "{cv}");
        assert!(mean_without(&[0, 2]).is_none());
    }
}
