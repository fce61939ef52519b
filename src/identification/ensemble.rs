//! An ensemble of trained models of one system (`psonn predict --model A --model B …`): the
//! mean of the members' predictions, every member run on its own (a time-series member
//! simulated from the record's first measured samples, fed its own outputs after them). Models
//! fitted from different seeds err differently where the estimation data do not pin the model
//! down, and the mean cancels part of that (docs/simulation.md).

use std::path::PathBuf;

use crate::data::Table;
use crate::error::{ConfigError, DataError, Error, ModelError};
use crate::identification::model::Model;
use crate::identification::narx::{Evaluation, RecordPredictions};
use crate::net::MlpLayout;

/// One member: its file, its model and its network layout.
pub struct Member {
    /// The `model.json` it was read from (named in errors).
    pub path: PathBuf,
    /// The model.
    pub model: Model,
    /// Its layout.
    pub layout: MlpLayout,
}

impl Member {
    /// Reads a member from `path`.
    pub fn load(path: PathBuf) -> Result<Self, ModelError> {
        let (model, layout) = Model::load(&path)?;
        Ok(Self {
            path,
            model,
            layout,
        })
    }
}

/// Checks that every member models the same system as the first: the same kind (static or
/// time series), the same output columns, and the same input columns (the regressors' columns
/// of a static model, the recorded input series of a time-series one).
pub fn check(members: &[Member]) -> Result<(), Error> {
    let Some(first) = members.first() else {
        return Err(ConfigError::new("model", "an ensemble needs at least one model").into());
    };
    let names = |m: &Member| -> (Vec<String>, Vec<String>) {
        let inputs = match &m.model.narx {
            Some(narx) => narx.inputs.clone(),
            None => m.model.inputs.iter().map(|c| c.name.clone()).collect(),
        };
        (
            inputs,
            m.model.outputs.iter().map(|c| c.name.clone()).collect(),
        )
    };
    let (inputs, outputs) = names(first);
    for m in &members[1..] {
        let mismatch = |reason: String| ModelError::Mismatch {
            path: m.path.clone(),
            reason,
        };
        if m.model.narx.is_some() != first.model.narx.is_some() {
            return Err(mismatch(format!(
                "an ensemble's members are all time-series models or all static, and {} is not of its kind",
                first.path.display()
            ))
            .into());
        }
        let (i, o) = names(m);
        if i != inputs || o != outputs {
            return Err(mismatch(format!(
                "its inputs {i:?} and outputs {o:?} differ from {}'s {inputs:?} and {outputs:?}",
                first.path.display()
            ))
            .into());
        }
    }
    Ok(())
}

/// The mean of the static members' predictions of `table` (sample-major, physical units).
pub fn predict(members: &[Member], table: &Table) -> Vec<f64> {
    let mut sum: Vec<f64> = Vec::new();
    for m in members {
        let p = m.model.predict(&m.layout, table);
        if sum.is_empty() {
            sum = p;
        } else {
            sum.iter_mut().zip(&p).for_each(|(s, v)| *s += v);
        }
    }
    let k = members.len() as f64;
    sum.iter_mut().for_each(|s| *s /= k);
    sum
}

/// Time-series members on a whole record: the mean one-step and free-run predictions (rows from
/// the latest first predicted row of any member), their fits, and each member's own fits on
/// the same rows.
pub struct Simulated {
    /// The mean predictions.
    pub runs: RecordPredictions,
    /// The mean's fits.
    pub fits: Evaluation,
    /// Each member's fits on the same rows, in the members' order.
    pub members: Vec<Evaluation>,
}

/// Simulates every time-series member over `table` and averages them.
pub fn simulate(members: &[Member], table: &Table) -> Result<Simulated, DataError> {
    let mut runs = Vec::with_capacity(members.len());
    for m in members {
        let (r, _) = m
            .model
            .simulate(&m.layout, table)?
            .ok_or_else(|| DataError::Whole {
                path: m.path.display().to_string(),
                message: "not a time-series model".to_string(),
            })?;
        runs.push(r);
    }
    // Every member predicts from its own first row with every regressor; score them all from
    // the latest of those.
    let first = runs
        .iter()
        .filter_map(|r| r.rows.first().copied())
        .max()
        .unwrap_or(0);
    let from = |r: &RecordPredictions| {
        let skip = r.rows.iter().take_while(|&&t| t < first).count();
        RecordPredictions {
            one: r.one[skip..].to_vec(),
            free: r.free[skip..].to_vec(),
            truth: r.truth[skip..].to_vec(),
            rows: r.rows[skip..].to_vec(),
        }
    };
    let aligned: Vec<RecordPredictions> = runs.iter().map(from).collect();
    let mean = |pick: fn(&RecordPredictions) -> &Vec<Vec<f64>>| -> Vec<Vec<f64>> {
        let k = aligned.len() as f64;
        let mut sum = pick(&aligned[0]).clone();
        for r in &aligned[1..] {
            for (s, v) in sum.iter_mut().zip(pick(r)) {
                s.iter_mut().zip(v).for_each(|(a, b)| *a += b);
            }
        }
        for s in &mut sum {
            s.iter_mut().for_each(|a| *a /= k);
        }
        sum
    };
    let runs = RecordPredictions {
        one: mean(|r| &r.one),
        free: mean(|r| &r.free),
        truth: aligned[0].truth.clone(),
        rows: aligned[0].rows.clone(),
    };
    let outputs = &members[0].model.outputs;
    let all = vec![true; runs.rows.len()];
    Ok(Simulated {
        fits: runs.score(outputs, &all),
        members: aligned.iter().map(|r| r.score(outputs, &all)).collect(),
        runs,
    })
}
