//! The estimation and test parts as identify loads them: the columns' ranges fixed from the
//! estimation part, the outputs' spread and limits, and how a free run is judged and scored
//! against the measured rows.

use std::collections::BTreeMap;
use std::sync::Arc;

use super::seed_mean::FreeRun;
use super::{score, Disqualified, IdentifyJob, TestFit};
use crate::data::{Column, DatasetSpec, Range, Split, Table};
use crate::error::{DataError, Error};
use crate::identification::model::Model;
use crate::identification::saturation::{self, OutputLimit};

/// The estimation and test parts with the columns' ranges, the outputs' spread and where they
/// saturate.
pub(super) struct Data {
    pub(super) estimation: Arc<Table>,
    pub(super) test: Arc<Table>,
    pub(super) spec: DatasetSpec,
    pub(super) outputs: Vec<Column>,
    pub(super) scale: Vec<f64>,
    pub(super) limits: Vec<OutputLimit>,
}

impl Data {
    /// `model` with the outputs' limits, so that its runs are held as identify's are.
    pub(super) fn limited(&self, model: Model) -> Model {
        Model {
            output_limits: self.limits.clone(),
            ..model
        }
    }

    /// `run` (rows × outputs) held at the outputs' limits.
    pub(super) fn held(&self, mut run: FreeRun) -> FreeRun {
        saturation::hold(&self.limits, &self.outputs, &mut run);
        run
    }

    /// A free run (as simulated) judged against `measured` by the blocks' rule and scored held
    /// at the outputs' limits: it may pass a limit only where the measured output sits at it.
    /// Returns the judgement and the held run (both runs checked, the held one scored).
    pub(super) fn judge(
        &self,
        measured: &[Vec<f64>],
        run: FreeRun,
    ) -> (Result<score::FoldScore, Disqualified>, FreeRun) {
        let seen = saturation::excused(&self.limits, &self.outputs, measured, &run);
        let held = self.held(run);
        let judged = score::check(&self.outputs, &seen)
            .and_then(|()| score::check(&self.outputs, &held))
            .map(|()| score::fold_score(&self.outputs, &self.scale, measured, &held));
        (judged, held)
    }
}

impl IdentifyJob {
    /// Loads the parts: estimation and test, ranges fixed from the estimation part.
    pub(super) fn data(&self) -> Result<Data, Error> {
        let plain = DatasetSpec {
            inputs: self.inputs.clone(),
            outputs: self.outputs.clone(),
            ranges: BTreeMap::new(),
            split: Split::Interleaved,
        };
        let record = self.source.load(&plain)?;
        let (estimation, test) = match &self.test_source {
            Some(t) => (record, t.load(&plain)?),
            None => {
                let half = record.rows().div_ceil(2);
                let (mut e, mut t) = (record.slice(0..half), record.slice(half..record.rows()));
                e.source = format!("{} (first half)", record.source);
                t.source = format!("{} (second half)", record.source);
                (e, t)
            }
        };
        let mut spec = plain;
        for name in spec.numeric_columns() {
            let range = match self.ranges.get(&name) {
                Some(r) => *r,
                None => {
                    let v = estimation.column(&name).unwrap_or(&[]);
                    let (lo, hi) = v
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                            (a.min(x), b.max(x))
                        });
                    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
                        return Err(DataError::Whole {
                            path: estimation.source.clone(),
                            message: format!(
                                "column '{name}' is constant in the estimation part ({} rows): nothing to identify from it",
                                estimation.rows()
                            ),
                        }
                        .into());
                    }
                    Range { min: lo, max: hi }
                }
            };
            spec.ranges.insert(name, range);
        }
        let outputs: Vec<Column> = self
            .outputs
            .iter()
            .map(|n| Column {
                name: n.clone(),
                range: spec.ranges[n],
            })
            .collect();
        let measured = rows_of(&estimation, &self.outputs);
        let scale = score::spread(&measured, outputs.len());
        let limits = if self.saturation {
            saturation::detect(&self.outputs, &estimation)
        } else {
            Vec::new()
        };
        Ok(Data {
            estimation: Arc::new(estimation),
            test: Arc::new(test),
            spec,
            outputs,
            scale,
            limits,
        })
    }
}

/// The rows of `columns` in `table`.
pub(super) fn rows_of(table: &Table, columns: &[String]) -> Vec<Vec<f64>> {
    let cols: Vec<&[f64]> = columns
        .iter()
        .map(|n| table.column(n).unwrap_or(&[]))
        .collect();
    (0..table.rows())
        .map(|r| {
            cols.iter()
                .map(|c| c.get(r).copied().unwrap_or(f64::NAN))
                .collect()
        })
        .collect()
}

/// The fit of `simulated` against the test part's `measured` outputs.
pub(super) fn test_fit(
    name: &str,
    data: &Data,
    measured: &[Vec<f64>],
    simulated: &[Vec<f64>],
) -> TestFit {
    // The fits and the divergence rule of every psonn free run.
    let fits = crate::identification::narx::fits(&data.outputs, measured, simulated);
    TestFit {
        name: name.to_string(),
        rms: fits.iter().map(|f| f.rms).collect(),
        fit_percent: fits.iter().map(|f| f.fit_percent).collect(),
        diverged: fits.iter().any(|f| f.diverged),
    }
}
