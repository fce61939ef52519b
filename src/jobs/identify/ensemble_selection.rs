//! Ensemble selection across fits (Caruana et al. 2004, "Ensemble selection from libraries of
//! models"): from every candidate that may be chosen, linear ones included, members are drawn
//! one at a time, with replacement, each time the one whose addition lowers the mean run's score
//! on the blocks most, and only while it does; a member drawn twice weighs twice. Where models
//! of different structures err differently on the same blocks (a linear model on one regime, a
//! nonlinear one on another) their mean cancels part of it, and the blocks say where.
//!
//! Choosing the members on the same blocks that score them would flatter the mean, so its
//! score is nested: block k is scored by the members drawn on the other blocks alone, and the
//! members handed over are those drawn on all of them.

use super::score::{self, FoldScore};
use super::seed_mean::{mean_run, FreeRun};
use super::{CandidateReport, FoldResult};
use crate::data::Column;

/// The most members drawn (with replacement): enough for weights in steps of an eighth, few
/// enough that the refits on the whole estimation part stay a small share of the run.
pub const MAX_DRAWS: usize = 8;

/// The candidate's name in the report (a user's candidate has no '/' in its name).
pub const NAME: &str = "ensemble/selected";

/// The selected ensemble: its members (candidate indices, once per draw) and its report row.
pub struct SelectedEnsemble {
    /// The members drawn on every block, in the order drawn; a member drawn twice appears twice.
    pub members: Vec<usize>,
    /// Its row: its nested folds' scores and CV score.
    pub report: CandidateReport,
}

/// The runs the selection draws from and the blocks it scores on.
pub struct Library<'a> {
    /// `runs[c][k]`: candidate c's free run on block k (its last rows).
    pub runs: &'a [Vec<Option<FreeRun>>],
    /// Every measured row of each held-out block.
    pub blocks: &'a [Vec<Vec<f64>>],
    /// The outputs' measured ranges (for disqualification).
    pub outputs: &'a [Column],
    /// The outputs' standard deviations (for the score).
    pub scale: &'a [f64],
}

impl Library<'_> {
    /// The mean of `members`' runs on block `k`, judged over the rows every member's run covers
    /// (a run of longer lags starts later; each ends at the block's last row).
    pub fn judge(&self, members: &[usize], k: usize) -> FoldResult {
        let runs: Vec<&FreeRun> = members
            .iter()
            .filter_map(|&c| self.runs[c][k].as_ref())
            .collect();
        let mean = mean_run(&runs);
        let block = &self.blocks[k];
        let measured = &block[block.len().saturating_sub(mean.len())..];
        score::judge(self.outputs, self.scale, measured, &mean)
    }

    /// The CV score of `members`' mean over `blocks`; None when a block disqualifies it.
    fn cv(&self, members: &[usize], blocks: &[usize]) -> Option<f64> {
        blocks
            .iter()
            .map(|&k| self.judge(members, k).ok().map(|f: FoldScore| f.score))
            .collect::<Option<Vec<f64>>>()
            .and_then(|s| score::cv_score(&s))
    }

    /// Forward selection with replacement over `pool` on `blocks`: the best single candidate
    /// first, then while some addition lowers the score, the one that lowers it most (ties: the
    /// earliest candidate), up to [`MAX_DRAWS`] members.
    pub fn select(&self, pool: &[usize], blocks: &[usize]) -> Vec<usize> {
        let mut members: Vec<usize> = Vec::new();
        let mut best = f64::INFINITY;
        while members.len() < MAX_DRAWS {
            let mut pick: Option<(usize, f64)> = None;
            for &c in pool {
                members.push(c);
                if let Some(s) = self.cv(&members, blocks) {
                    if pick.is_none_or(|(_, p)| s < p) {
                        pick = Some((c, s));
                    }
                }
                members.pop();
            }
            match pick {
                Some((c, s)) if s < best => {
                    members.push(c);
                    best = s;
                }
                _ => break,
            }
        }
        members
    }
}

/// The selected ensemble of the candidates `reports[..candidates]` (seed means, which come
/// after them, are not drawn: their seeds are), or None when the selection on every block
/// draws fewer than two different candidates. A candidate may be drawn when it was scored on
/// every block, may be chosen, and left a run on each.
pub fn select_ensemble(
    reports: &[CandidateReport],
    candidates: usize,
    library: &Library<'_>,
) -> Option<SelectedEnsemble> {
    let pool: Vec<usize> = (0..candidates)
        .filter(|&c| {
            reports[c].cv.is_some()
                && reports[c].ineligible.is_none()
                && library.runs[c].iter().all(Option::is_some)
        })
        .collect();
    let blocks = library.blocks.len();
    if pool.len() < 2 || blocks < 2 {
        return None;
    }
    let all: Vec<usize> = (0..blocks).collect();
    let members = library.select(&pool, &all);
    let mut distinct = members.clone();
    distinct.sort_unstable();
    distinct.dedup();
    if distinct.len() < 2 {
        return None;
    }
    // Block k scored by the members drawn on the others.
    let folds: Vec<FoldResult> = (0..blocks)
        .map(|k| {
            let others: Vec<usize> = all.iter().copied().filter(|&j| j != k).collect();
            library.judge(&library.select(&pool, &others), k)
        })
        .collect();
    let cv = folds
        .iter()
        .map(|f| f.as_ref().ok().map(|f| f.score))
        .collect::<Option<Vec<f64>>>()
        .and_then(|s| score::cv_score(&s));
    let shares: Vec<String> = distinct
        .iter()
        .map(|&c| {
            let n = members.iter().filter(|&&m| m == c).count();
            format!("{n}/{} {}", members.len(), reports[c].name)
        })
        .collect();
    Some(SelectedEnsemble {
        report: CandidateReport {
            name: NAME.to_string(),
            linear: distinct.iter().all(|&c| reports[c].linear),
            flags: format!(
                "the mean of {} (drawn on every block; each block scored by the members drawn on the others)",
                shares.join(", ")
            ),
            folds,
            cv,
            seconds: distinct.iter().map(|&c| reports[c].seconds).sum(),
            ineligible: None,
        },
        members,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Range;

    fn report(name: &str, linear: bool, cv: Option<f64>) -> CandidateReport {
        CandidateReport {
            name: name.into(),
            linear,
            flags: String::new(),
            folds: Vec::new(),
            cv,
            seconds: 1.0,
            ineligible: None,
        }
    }

    /// Held-out blocks and the candidates' runs on them, with one output y in [0, `max`].
    struct Fixture {
        runs: Vec<Vec<Option<FreeRun>>>,
        blocks: Vec<Vec<Vec<f64>>>,
        outputs: [Column; 1],
    }

    impl Fixture {
        /// Blocks of `rows` measured 1s; candidate c's run a constant `values[c][k]` on block k.
        fn constant(values: &[&[f64]], rows: usize) -> Self {
            let runs = values
                .iter()
                .map(|v| v.iter().map(|&x| Some(vec![vec![x]; rows])).collect())
                .collect();
            Self::new(runs, vec![vec![vec![1.0]; rows]; values[0].len()], 2.0)
        }

        fn new(runs: Vec<Vec<Option<FreeRun>>>, blocks: Vec<Vec<Vec<f64>>>, max: f64) -> Self {
            let outputs = [Column {
                name: "y".into(),
                range: Range { min: 0.0, max },
            }];
            Self {
                runs,
                blocks,
                outputs,
            }
        }

        fn library(&self) -> Library<'_> {
            Library {
                runs: &self.runs,
                blocks: &self.blocks,
                outputs: &self.outputs,
                scale: &[1.0],
            }
        }
    }

    #[test]
    fn a_linear_and_a_nonlinear_fit_that_err_on_opposite_sides_are_drawn_together() {
        // Three blocks of a constant 1: the linear model reads 1.2, the nonlinear one 0.8, a
        // third candidate 1.5 everywhere.
        let f = Fixture::constant(&[&[1.2; 3], &[0.8; 3], &[1.5; 3]], 5);
        let reports = [
            report("oe-2", true, Some(0.2)),
            report("ss/s1", false, Some(0.2)),
            report("narx/s1", false, Some(0.5)),
        ];
        let library = f.library();
        let e = select_ensemble(&reports, 3, &library).unwrap();
        assert_eq!(e.members, vec![0, 1]);
        assert!(!e.report.linear);
        assert!(e.report.cv.unwrap() < 1e-9, "{:?}", e.report.cv);
        assert!(
            e.report.flags.contains("1/2 oe-2, 1/2 ss/s1"),
            "{}",
            e.report.flags
        );
    }

    #[test]
    fn a_member_drawn_twice_weighs_twice() {
        // Measured 1; runs 1.3 and 0.4: two of the first and one of the second average to 1.
        let f = Fixture::constant(&[&[1.3; 2], &[0.4; 2]], 4);
        let reports = [report("a", true, Some(0.3)), report("b", true, Some(0.6))];
        let library = f.library();
        let e = select_ensemble(&reports, 2, &library).unwrap();
        assert_eq!(e.members, vec![0, 1, 0]);
        assert!(e.report.linear);
    }

    #[test]
    fn the_selection_on_some_blocks_reads_those_blocks_alone() {
        // a is right on block 0 and far off on block 1, b the other way round: drawn on block
        // 0 alone the selection is a, on block 1 alone b (a nested score of block 1 then
        // reads a's error there).
        let f = Fixture::constant(&[&[1.0, 1.5], &[1.5, 1.0]], 4);
        let library = f.library();
        assert_eq!(library.select(&[0, 1], &[0]), vec![0]);
        assert_eq!(library.select(&[0, 1], &[1]), vec![1]);
    }

    #[test]
    fn runs_of_different_lags_are_scored_over_the_rows_both_cover() {
        let f = Fixture::new(
            vec![
                vec![Some(vec![vec![1.2]; 3]); 2],
                vec![Some(vec![vec![0.8]; 2]); 2],
            ],
            vec![vec![vec![5.0], vec![1.0], vec![1.0], vec![1.0]]; 2],
            6.0,
        );
        let library = f.library();
        let s = library.judge(&[0, 1], 0).unwrap();
        assert!(
            s.score < 1e-9,
            "the first rows (5.0) are outside both: {s:?}"
        );
    }

    #[test]
    fn an_ineligible_or_disqualified_candidate_is_never_drawn() {
        let f = Fixture::constant(&[&[1.2; 2], &[0.8; 2], &[0.9; 2]], 3);
        let mut reports = [
            report("a", true, Some(0.2)),
            report("b", false, None),
            report("c", false, Some(0.1)),
        ];
        reports[2].ineligible = Some("not eligible".into());
        let library = f.library();
        assert!(select_ensemble(&reports, 3, &library).is_none());
    }
}
