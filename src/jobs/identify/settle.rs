//! The choice made good. Each refit runs over the test part too, but what is chosen reads only
//! the estimation part: a refit whose free run over it leaves the measured range (the blocks'
//! rule), or a nonlinear refit whose run there misses by more than the output's spread, makes
//! its candidate, and any mean it is a member of, ineligible; a nonlinear choice whose refit (a
//! mean's: its members' runs averaged), started from the later blocks' first samples, does not
//! beat the best linear candidate's CV score there is ineligible itself; and the choice is made
//! again ([`refit_checks`](super::refit_checks)).

use std::collections::btree_map::Entry;
use std::collections::BTreeMap;

use super::choice::choose;
use super::ensemble_selection::Library;
use super::folds::Fold;
use super::parts::Data;
use super::pool::Pool;
use super::refit_checks::{refit_fault, restart_fault, REFIT_REFUSED};
use super::{fitted_on, seed_mean, IdentifyJob, Refitted};
use crate::backend::Backend;
use crate::error::{BackendError, Error};
use crate::identification::model::Model;
use crate::jobs::train::{FreeRunTrace, TrainJob};

/// What the choice settled on, refitted.
pub(super) struct Settled {
    /// The chosen report.
    pub(super) chosen: usize,
    /// The best linear candidate.
    pub(super) best_linear: usize,
    /// The best linear candidate refitted: its model and free run on the test part.
    pub(super) linear: (Model, FreeRunTrace),
    /// A nonlinear choice's distinct members (sorted) and their refits, in that order; None
    /// when a linear model is the answer.
    pub(super) members: Option<(Vec<usize>, Vec<Refitted>)>,
}

impl IdentifyJob {
    /// Chooses from `pool` ([`choose`]), refits the choice and the best linear candidate on
    /// the whole estimation part and checks them, marking ineligible what fails, until a
    /// choice passes. Every refit made is kept, so a choice made again refits only what is new
    /// to it.
    pub(super) fn settle(
        &self,
        backend: &dyn Backend,
        pool: &mut Pool,
        library: &Library<'_>,
        (templates, folds, data): (&[TrainJob], &[Fold], &Data),
    ) -> Result<Settled, Error> {
        let refit = |i: usize| fitted_on(&templates[i], &data.spec, &data.estimation, &data.test);
        let internal = |what: &str| Error::Backend(BackendError::Internal(what.to_string()));
        let mut linear_fits: BTreeMap<usize, (Model, FreeRunTrace)> = BTreeMap::new();
        let mut member_fits: BTreeMap<usize, Refitted> = BTreeMap::new();
        let (chosen, best_linear, distinct) = loop {
            let (chosen, best_linear) = choose(&pool.reports, self.candidates.len())?;
            if let Entry::Vacant(slot) = linear_fits.entry(best_linear) {
                let c = &self.candidates[best_linear];
                slot.insert(self.linear_fit(backend, c, &refit(best_linear))?);
            }
            if let Some(why) = linear_fits
                .get(&best_linear)
                .and_then(|(model, _)| refit_fault(model, data, None))
            {
                pool.reports[best_linear].ineligible = Some(why);
                continue;
            }
            if chosen == best_linear {
                break (chosen, best_linear, None);
            }
            let mut distinct = pool.members_of[chosen].clone();
            distinct.sort_unstable();
            distinct.dedup();
            let new: Vec<usize> = distinct
                .iter()
                .copied()
                .filter(|i| !member_fits.contains_key(i))
                .collect();
            member_fits.extend(
                new.iter()
                    .copied()
                    .zip(self.refit_members(backend, &new, &refit, data)?),
            );
            let faults: Vec<(usize, String)> = distinct
                .iter()
                .filter_map(|&i| {
                    let r = member_fits.get(&i)?;
                    // A linear member (no fit result) is not judged by the drift rule: a
                    // linear model is the answer when nothing nonlinear passes.
                    refit_fault(&r.model, data, r.result.as_ref()).map(|w| (i, w))
                })
                .collect();
            if faults.is_empty() {
                let restart = match (pool.reports[chosen].linear, pool.reports[best_linear].cv) {
                    (false, Some(bar)) => {
                        let models: Vec<&Model> = pool.members_of[chosen]
                            .iter()
                            .filter_map(|i| member_fits.get(i).map(|r| &r.model))
                            .collect();
                        restart_fault(&models, data, folds, bar)
                    }
                    _ => None,
                };
                match restart {
                    None => break (chosen, best_linear, Some(distinct)),
                    Some(why) => {
                        pool.reports[chosen].ineligible = Some(why);
                        continue;
                    }
                }
            }
            for (i, why) in &faults {
                pool.reports[*i].ineligible = Some(why.clone());
            }
            if pool.reports[chosen].ineligible.is_none() {
                let names: Vec<&str> = faults
                    .iter()
                    .map(|(i, _)| pool.reports[*i].name.as_str())
                    .collect();
                pool.reports[chosen].ineligible = Some(format!(
                    "{REFIT_REFUSED}, its member {} failed the refit's checks there",
                    names.join(", ")
                ));
            }
            // A seed mean whose member's refit failed is made again of the seeds whose refits
            // passed (all refitted already), scored on the blocks as the first was, and
            // competes in its place: with more seeds (a larger budget) one bad refit is more
            // likely, and it should cost the fit that seed, not its mean.
            if pool.seed_means.contains(&chosen) {
                let failed: Vec<usize> = faults.iter().map(|(i, _)| *i).collect();
                let members = &pool.members_of[chosen];
                if let Some(mean) =
                    seed_mean::without(&self.candidates, &pool.reports, library, members, &failed)
                {
                    pool.seed_means.insert(pool.reports.len());
                    pool.push(mean.report, mean.members);
                }
            }
        };
        let linear = linear_fits
            .remove(&best_linear)
            .ok_or_else(|| internal("the best linear candidate was not refitted"))?;
        let members = match distinct {
            None => None,
            Some(distinct) => {
                let refits = distinct
                    .iter()
                    .map(|i| {
                        member_fits
                            .remove(i)
                            .ok_or_else(|| internal("a member was not refitted"))
                    })
                    .collect::<Result<Vec<Refitted>, Error>>()?;
                Some((distinct, refits))
            }
        };
        Ok(Settled {
            chosen,
            best_linear,
            linear,
            members,
        })
    }
}
