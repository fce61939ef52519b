//! The default candidates a record cannot take: the swarm fits over the budget's bound and the
//! linear orders too long for the blocks, left out before the first fit and named in the report.

use super::{candidates, folds, Candidate, Data, IdentifyJob, LeftOut, LeftOutWhy};
use crate::error::Error;
use crate::jobs::train::TrainJob;

/// A job within its bounds: its candidates, their train jobs in the same order, and the default
/// candidates the bounds left out.
pub(super) struct Loaded {
    pub(super) job: IdentifyJob,
    pub(super) templates: Vec<TrainJob>,
    pub(super) left_out: Vec<LeftOut>,
}

impl IdentifyJob {
    /// The default candidates this record cannot take, left out; the rest of the job as it is:
    /// the bounded swarm fits whose one fit would take more than `cap`, and the linear orders
    /// whose lags leave a held-out block fewer than [`folds::MIN_BLOCK_ROWS`] rows (the grid's
    /// highest orders on a short record; a user's candidate is never left out, and a record too
    /// short for the lowest order is refused when the blocks are cut). `templates`: the
    /// candidates' train jobs ([`IdentifyJob::validate`]), the kept ones returned with the job;
    /// `rows`: the estimation part's.
    fn within_bounds(&self, templates: Vec<TrainJob>, cap: u64, rows: usize) -> Loaded {
        // A fold's fit trains on every block but one: at most this many rows.
        let (rows, block) = (rows - rows / self.folds.max(1), rows / self.folds.max(1));
        let start = |t: &TrainJob| t.lags.map_or(0, |l| l.start());
        // The lowest order stays, so that a record too short for it is refused with the sizes.
        let lowest = self
            .candidates
            .iter()
            .zip(&templates)
            .filter(|(c, _)| c.is_linear())
            .map(|(_, t)| start(t))
            .min();
        let mut kept = Vec::new();
        let mut kept_templates = Vec::new();
        let mut left_out = Vec::new();
        for (c, t) in self.candidates.iter().zip(templates) {
            let needs = start(&t) + folds::MIN_BLOCK_ROWS;
            if c.is_linear() && needs > block && Some(start(&t)) != lowest {
                let why = LeftOutWhy::Lags {
                    needs,
                    blocks: block,
                };
                left_out.push(LeftOut {
                    name: c.name(),
                    why,
                });
                continue;
            }
            let swarm = t.method.is_plain_swarm();
            if let (Candidate::Train { bounded: true, .. }, true) = (c, swarm) {
                let work = t.pso.particles as u64 * u64::from(t.pso.iterations) * rows as u64;
                if work > cap {
                    let per = candidates::SWARM_WORK_PER_BUDGET;
                    let budget = work.div_ceil(per);
                    let why = LeftOutWhy::Work { work, cap, budget };
                    left_out.push(LeftOut {
                        name: c.name(),
                        why,
                    });
                    continue;
                }
            }
            kept.push(c.clone());
            kept_templates.push(t);
        }
        let job = IdentifyJob {
            candidates: kept,
            swarm_work_cap: None,
            ..self.clone()
        };
        Loaded {
            job,
            templates: kept_templates,
            left_out,
        }
    }

    /// The candidates' flags checked, the parts loaded once, and the job within its swarm bound
    /// where it has one ([`IdentifyJob::within_bounds`]) with what that left out.
    pub(super) fn loaded(&self) -> Result<(Loaded, Data), Error> {
        let templates = self.validate()?;
        let data = self.data()?;
        let loaded = match self.swarm_work_cap {
            Some(cap) => self.within_bounds(templates, cap, data.estimation.rows()),
            None => Loaded {
                job: self.clone(),
                templates,
                left_out: Vec::new(),
            },
        };
        Ok((loaded, data))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jobs::identify::fixtures::default_job;

    /// `job` with a swarm bound of `cap` particle·steps a fit.
    fn bounded(job: &IdentifyJob, cap: u64) -> IdentifyJob {
        IdentifyJob {
            swarm_work_cap: Some(cap),
            ..job.clone()
        }
    }

    #[test]
    fn a_short_record_leaves_out_the_linear_orders_too_long_for_its_blocks_and_names_them() {
        // 290 rows: 145 estimate, four blocks of 36 rows; order n needs n + 30.
        let (_dir, job) = default_job(290);
        let (
            Loaded {
                job: kept,
                templates,
                left_out: left,
            },
            _,
        ) = bounded(&job, u64::MAX).loaded().unwrap();
        let names: Vec<&str> = left.iter().map(|l| l.name.as_str()).collect();
        let expected: Vec<String> = (7..=candidates::LINEAR_ORDERS)
            .flat_map(|n| [format!("arx-{n}"), format!("oe-{n}")])
            .collect();
        assert_eq!(names, expected);
        assert!(matches!(
            left[0].why,
            LeftOutWhy::Lags {
                needs: 37,
                blocks: 36
            }
        ));
        assert!(left[0]
            .why
            .sentence()
            .contains("blocks of 37 rows, the blocks hold 36"));
        assert!(kept.candidates.iter().any(|c| c.name() == "oe-6"));
        assert_eq!(kept.candidates.len(), job.candidates.len() - expected.len());
        assert_eq!(templates.len(), kept.candidates.len());
    }

    #[test]
    fn a_long_record_leaves_out_the_default_swarm_fits_and_keeps_lm_linear_and_a_users_own() {
        let (_dir, mut job) = default_job(400);
        let swarm = "--model ss --lags 2,2 --particles 10 --iterations 10";
        job.candidates
            .extend(candidates::parse_candidate(&format!("mine={swarm}"), &[1]).unwrap());
        // The record's 200 estimation rows against the real bound: every fit stays.
        let (real, _) = job.loaded().unwrap();
        assert!(real.left_out.is_empty());
        assert_eq!(real.job.candidates, job.candidates);
        // A bound of one particle·step: every default swarm fit goes, nothing else.
        let (
            Loaded {
                job: kept,
                templates,
                left_out: left,
            },
            _,
        ) = bounded(&job, 1).loaded().unwrap();
        let left: Vec<&str> = left.iter().map(|l| l.name.as_str()).collect();
        assert_eq!(
            left,
            [
                "ss3-pso/s1",
                "narx3-sim/s1",
                "narx3-onestep/s1",
                "narxlin3-sim/s1"
            ]
        );
        assert_eq!(kept.candidates.len(), job.candidates.len() - 4);
        assert!(kept.candidates.iter().any(|c| c.name() == "mine/s1"));
        assert!(kept.candidates.iter().any(|c| c.name() == "ss3-lm300/s3"));
        assert_eq!(kept.swarm_work_cap, None);
        // The kept candidates' train jobs, in their order: the user's swarm is the last.
        assert_eq!(templates.len(), kept.candidates.len());
        assert_eq!(templates.last().unwrap().pso.particles, 10);
    }
}
