//! The choice among the scored candidates: the lowest CV score, a nonlinear candidate only where
//! it scores below every linear one, and none of a fit too many of whose seeds were
//! disqualified.

use super::{Candidate, CandidateReport};
use crate::error::{DataError, Error};

/// Most of a nonlinear fit's seeds that may be disqualified for its other seeds to stay
/// eligible, as a share: above it the fit is not chosen, however low a seed's score.
pub const MAX_DISQUALIFIED_SHARE: f64 = 0.25;

/// Marks every seed of a nonlinear fit ineligible when more than [`MAX_DISQUALIFIED_SHARE`] of
/// its seeds were disqualified. The refit on the whole estimation part is one more draw of the
/// same procedure: where its free runs leave the measured range on held-out blocks that often,
/// the refit may too, on data nobody checks it on. A share, not a count, so that a larger
/// budget (more seeds of every fit) does not exclude a fit for drawing more seeds: with three
/// seeds one disqualified seed excludes the fit; with twelve, four do.
pub(super) fn mark_fragile_fits(candidates: &[Candidate], reports: &mut [CandidateReport]) {
    let group = |c: &Candidate| match c {
        Candidate::Train { name, flags, .. } => Some((name.clone(), flags.clone())),
        _ => None,
    };
    for i in 0..reports.len() {
        let Some(mine) = group(&candidates[i]) else {
            continue;
        };
        if reports[i].cv.is_none() {
            continue;
        }
        let siblings: Vec<&CandidateReport> = candidates
            .iter()
            .zip(reports.iter())
            .filter(|(c, _)| group(c).as_ref() == Some(&mine))
            .map(|(_, r)| r)
            .collect();
        let failed: Vec<&str> = siblings
            .iter()
            .filter(|r| r.cv.is_none())
            .map(|r| r.name.as_str())
            .collect();
        if failed.len() as f64 > MAX_DISQUALIFIED_SHARE * siblings.len() as f64 {
            // Every seed of the fit carries this note: the first few names, each seed's own
            // reason being in its own row.
            let named = failed.len().min(NAMED_SEEDS);
            let more = match failed.len() - named {
                0 => String::new(),
                n => format!(" and {n} more"),
            };
            reports[i].ineligible = Some(format!(
                "not eligible: {} of {} seeds of the same fit were disqualified ({}{more})",
                failed.len(),
                siblings.len(),
                failed[..named].join(", ")
            ));
        }
    }
}

/// How many of a fit's disqualified seeds the note on its other seeds names.
const NAMED_SEEDS: usize = 4;

/// The chosen candidate and the best linear one of the first `base` (the candidates, without
/// the means after them): the lowest CV score; a nonlinear candidate only when it scores below
/// every linear one (a mean of linear models, which is one, included).
pub(super) fn choose(reports: &[CandidateReport], base: usize) -> Result<(usize, usize), Error> {
    let best = |linear: bool, among: &[CandidateReport]| {
        among
            .iter()
            .enumerate()
            .filter(|(_, r)| r.linear == linear && r.ineligible.is_none())
            .filter_map(|(i, r)| r.cv.map(|s| (i, s)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let Some((linear, _)) = best(true, &reports[..base.min(reports.len())]) else {
        return Err(DataError::Whole {
            path: "identify".into(),
            message: "every linear candidate was disqualified on some block or by its refit: the record does not fit even a linear model (see candidates.csv)".into(),
        }
        .into());
    };
    let (lowest_linear, linear_cv) = best(true, reports).unwrap_or((linear, f64::INFINITY));
    let chosen = match best(false, reports) {
        Some((i, s)) if s < linear_cv => i,
        _ => lowest_linear,
    };
    Ok((chosen, linear))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jobs::identify::ensemble_selection;

    fn report(c: &Candidate, cv: Option<f64>) -> CandidateReport {
        CandidateReport {
            name: c.name(),
            linear: c.is_linear(),
            flags: c.flags(),
            folds: Vec::new(),
            cv,
            seconds: 0.0,
            ineligible: None,
        }
    }

    fn seed(name: &str, seed: u64) -> Candidate {
        Candidate::Train {
            name: name.into(),
            flags: vec!["--lags".into(), "2,2".into()],
            seed,
            bounded: false,
        }
    }

    #[test]
    fn a_fit_whose_other_seed_was_disqualified_is_not_chosen_however_low_its_score() {
        let candidates = vec![
            Candidate::Oe { order: 2 },
            seed("ss", 1),
            seed("ss", 2),
            seed("narx", 1),
        ];
        let mut reports: Vec<CandidateReport> = candidates
            .iter()
            .zip([Some(0.9), Some(0.3), None, Some(0.6)])
            .map(|(c, cv)| report(c, cv))
            .collect();
        mark_fragile_fits(&candidates, &mut reports);
        let why = reports[1].ineligible.as_deref().unwrap();
        assert!(
            why.contains("1 of 2 seeds") && why.contains("ss/s2"),
            "{why}"
        );
        assert!(reports[3].ineligible.is_none());
        assert_eq!(choose(&reports, reports.len()).unwrap(), (3, 0));
    }

    /// Twelve seeds of one fit, those `scored` (by index) with a CV score and the others
    /// disqualified, marked by [`mark_fragile_fits`].
    fn twelve_seeds(scored: impl Fn(usize) -> bool) -> Vec<CandidateReport> {
        let candidates: Vec<Candidate> = (1..=12).map(|s| seed("ss", s)).collect();
        let mut reports: Vec<CandidateReport> = candidates
            .iter()
            .enumerate()
            .map(|(i, c)| report(c, scored(i).then_some(0.3)))
            .collect();
        mark_fragile_fits(&candidates, &mut reports);
        reports
    }

    #[test]
    fn one_disqualified_seed_in_twelve_leaves_the_others_eligible() {
        let reports = twelve_seeds(|i| i != 4);
        assert!(reports.iter().all(|r| r.ineligible.is_none()));
    }

    #[test]
    fn the_note_on_a_fragile_fits_seeds_names_the_first_four_disqualified_and_counts_the_rest() {
        let reports = twelve_seeds(|i| i % 2 == 0);
        assert_eq!(
            reports[0].ineligible.as_deref(),
            Some("not eligible: 6 of 12 seeds of the same fit were disqualified (ss/s2, ss/s4, ss/s6, ss/s8 and 2 more)")
        );
    }

    #[test]
    fn a_nonlinear_fit_no_better_than_the_best_linear_one_is_not_chosen() {
        let candidates = [Candidate::Arx { order: 1 }, seed("ss", 1)];
        let reports: Vec<CandidateReport> = candidates
            .iter()
            .zip([Some(0.5), Some(0.5)])
            .map(|(c, cv)| report(c, cv))
            .collect();
        assert_eq!(choose(&reports, reports.len()).unwrap(), (0, 0));
    }

    #[test]
    fn a_mean_of_linear_models_may_be_chosen_but_the_best_linear_candidate_stays_a_candidate() {
        let candidates = [Candidate::Arx { order: 1 }, Candidate::Oe { order: 2 }];
        let mut reports: Vec<CandidateReport> = candidates
            .iter()
            .zip([Some(0.5), Some(0.4)])
            .map(|(c, cv)| report(c, cv))
            .collect();
        let mut mean = report(&candidates[0], Some(0.3));
        mean.name = ensemble_selection::NAME.into();
        reports.push(mean);
        assert_eq!(choose(&reports, 2).unwrap(), (2, 1));
    }
}
