//! The chosen model handed over when it is nonlinear: its members' refits (the fit itself, a
//! fit's seeds or a selected ensemble's candidates), their test runs averaged with a member once
//! per draw, the member `model.json` holds, and the picture's trace beside the best linear run.

use std::collections::BTreeMap;

use super::parts::{test_fit, Data};
use super::seed_mean::{self, FreeRun};
use super::{CandidateReport, Refitted, TestFit};
use crate::error::{BackendError, Error};
use crate::identification::model::Model;
use crate::jobs::train::{FreeRunTrace, TrainResult};

/// What a nonlinear choice hands over.
pub(super) struct HandedOver {
    /// `model.json`'s model, with the outputs' limits.
    pub(super) model: Model,
    /// Its run (`run/`).
    pub(super) run: Option<Box<TrainResult>>,
    /// The chosen model's test run beside the best linear one's, on the steps both cover.
    pub(super) trace: FreeRunTrace,
    /// The chosen model's fit on the test part.
    pub(super) test: TestFit,
    /// A mean's members, each with its name, once per draw (empty for a single fit).
    pub(super) ensemble: Vec<(String, Model)>,
}

/// The chosen candidate `chosen` of `reports` handed over from `refits`, the refits of its
/// `distinct` members (sorted, in that order); `members`: each member once per draw. `linear`:
/// the best linear candidate's refit trace and its free run over the test part, held at the
/// outputs' limits.
pub(super) fn hand_over(
    (chosen, reports): (usize, &[CandidateReport]),
    (distinct, members): (&[usize], &[usize]),
    mut refits: Vec<Refitted>,
    data: &Data,
    (linear_trace, linear_run): (&FreeRunTrace, &FreeRun),
) -> Result<HandedOver, Error> {
    let internal = |what: &str| Error::Backend(BackendError::Internal(what.to_string()));
    let at_member = |i: usize| distinct.binary_search(&i).unwrap_or(0);
    // Every run ends at the test part's last row; a member of longer lags starts later.
    let steps = refits.iter().map(|r| r.steps.len()).min().unwrap_or(0);
    let tail = |v: &[Vec<f64>]| v[v.len() - steps..].to_vec();
    let first = refits
        .first()
        .ok_or_else(|| internal("a nonlinear choice has no refitted member"))?;
    if refits
        .iter()
        .any(|r| r.steps[r.steps.len() - steps..] != first.steps[first.steps.len() - steps..])
    {
        return Err(internal("the members' test runs end on different steps"));
    }
    let drawn: Vec<&FreeRun> = members.iter().map(|&i| &refits[at_member(i)].run).collect();
    let own = FreeRunTrace {
        steps: first.steps[first.steps.len() - steps..].to_vec(),
        measured: tail(&first.measured),
        network: seed_mean::mean_run(&drawn),
        arx: Vec::new(),
        oe: Vec::new(),
        model: "chosen model",
        outputs: first.outputs.clone(),
    };
    let test = test_fit(&reports[chosen].name, data, &own.measured, &own.network);
    let ensemble = if members.len() > 1 {
        members
            .iter()
            .map(|&i| {
                let model = data.limited(refits[at_member(i)].model.clone());
                (reports[i].name.clone(), model)
            })
            .collect()
    } else {
        Vec::new()
    };
    // model.json and run/: the member drawn most often, of those the one with the lowest CV
    // score (a seed mean's: its best seed).
    let weight = |i: usize| members.iter().filter(|&&m| m == i).count();
    let cv = |i: usize| reports[i].cv.unwrap_or(f64::INFINITY);
    let best = distinct
        .iter()
        .copied()
        .min_by(|&a, &b| weight(b).cmp(&weight(a)).then(cv(a).total_cmp(&cv(b))))
        .unwrap_or(chosen);
    let best = refits.swap_remove(at_member(best));
    // The picture: the steps both runs cover, the best linear run looked up by step.
    let at: BTreeMap<usize, &Vec<f64>> =
        linear_trace.steps.iter().copied().zip(linear_run).collect();
    let rows: Vec<usize> = (0..own.steps.len())
        .filter(|&i| at.contains_key(&own.steps[i]))
        .collect();
    let trace = FreeRunTrace {
        steps: rows.iter().map(|&i| own.steps[i]).collect(),
        measured: rows.iter().map(|&i| own.measured[i].clone()).collect(),
        network: rows.iter().map(|&i| own.network[i].clone()).collect(),
        arx: rows.iter().map(|&i| at[&own.steps[i]].clone()).collect(),
        oe: Vec::new(),
        model: "chosen model",
        outputs: own.outputs.clone(),
    };
    Ok(HandedOver {
        model: data.limited(best.model),
        run: best.result.map(Box::new),
        trace,
        test,
        ensemble,
    })
}
