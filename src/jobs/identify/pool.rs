//! The pool the choice is made from: every candidate's report from its block scores, then the
//! means (of each nonlinear fit's seeds, and the ensemble selected across every candidate)
//! appended after them as candidates of their own.

use std::collections::BTreeSet;

use super::block_fits::FoldResult;
use super::choice::mark_fragile_fits;
use super::ensemble_selection::{self, Library};
use super::{score, seed_mean, Candidate, CandidateReport};

/// The reports, each with its members.
pub(super) struct Pool {
    /// The candidates' reports in their order, then the means'.
    pub(super) reports: Vec<CandidateReport>,
    /// Each report's members (candidate indices, once per draw): itself, or a mean's.
    pub(super) members_of: Vec<Vec<usize>>,
    /// The reports that are seed means (of one fit's seeds).
    pub(super) seed_means: BTreeSet<usize>,
}

impl Pool {
    /// The candidates' reports from their block scores and seconds (a fit whose fellow seeds
    /// were disqualified too often marked ineligible), with the means after them when
    /// `ensembles`.
    pub(super) fn new(
        candidates: &[Candidate],
        (scores, seconds): (Vec<Vec<FoldResult>>, Vec<f64>),
        library: &Library<'_>,
        ensembles: bool,
    ) -> Self {
        let mut reports: Vec<CandidateReport> = candidates
            .iter()
            .zip(scores)
            .zip(seconds)
            .map(|((c, folds), seconds)| {
                let cv = folds
                    .iter()
                    .map(|s| s.as_ref().ok().map(|f| f.score))
                    .collect::<Option<Vec<f64>>>()
                    .and_then(|s| score::cv_score(&s));
                CandidateReport {
                    name: c.name(),
                    linear: c.is_linear(),
                    flags: c.flags(),
                    folds,
                    cv,
                    seconds,
                    ineligible: None,
                }
            })
            .collect();
        mark_fragile_fits(candidates, &mut reports);
        let mut pool = Pool {
            members_of: (0..reports.len()).map(|i| vec![i]).collect(),
            reports,
            seed_means: BTreeSet::new(),
        };
        if ensembles {
            for mean in seed_mean::seed_means(candidates, &pool.reports, library) {
                pool.seed_means.insert(pool.reports.len());
                pool.push(mean.report, mean.members);
            }
            if let Some(selected) =
                ensemble_selection::select_ensemble(&pool.reports, candidates.len(), library)
            {
                pool.push(selected.report, selected.members);
            }
        }
        pool
    }

    /// Appends a mean's report and members.
    pub(super) fn push(&mut self, report: CandidateReport, members: Vec<usize>) {
        self.reports.push(report);
        self.members_of.push(members);
    }
}
