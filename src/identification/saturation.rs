//! Output saturation: a measured output that sits exactly at its largest (or smallest) value for
//! many rows is held there by its sensor or its plant (a level at an overflow, a sensor at the end
//! of its range). A model of such a record simulates past the limit where the measured output
//! cannot go; `psonn identify --saturation` finds the limits in the estimation part and holds
//! every candidate's simulated output there, a static stage after the model (a NARX model's
//! fed-back outputs are its own, unheld), and `model.json` records them so `psonn predict` holds
//! its runs the same way.

use serde::{Deserialize, Serialize};

use crate::data::table::Table;
use crate::data::Column;

/// Rows that must sit exactly at an output's extreme, as a share of the estimation rows, for the
/// extreme to be a limit: a signal that only touches its maximum now and then (a peak, a
/// quantisation level reached twice) is not held.
pub const SATURATED_SHARE: f64 = 0.01;

/// Fewest rows at the extreme for a limit, whatever the record's length.
pub const SATURATED_ROWS: usize = 3;

/// Where one output is held.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputLimit {
    /// The output column.
    pub output: String,
    /// The value it cannot go below, if it saturates there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    /// The value it cannot go above, if it saturates there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
}

impl OutputLimit {
    /// `value` held inside the limit. A NaN stays a NaN (`f64::min` would turn it into the
    /// limit and hide a run that stopped being a number).
    pub fn hold(&self, value: f64) -> f64 {
        match (self.min, self.max) {
            (_, Some(hi)) if value > hi => hi,
            (Some(lo), _) if value < lo => lo,
            _ => value,
        }
    }

    /// The limit as a report line names it: `y ≤ 10`.
    pub fn describe(&self) -> String {
        match (self.min, self.max) {
            (Some(lo), Some(hi)) => format!("{lo} ≤ {} ≤ {hi}", self.output),
            (Some(lo), None) => format!("{} ≥ {lo}", self.output),
            (None, Some(hi)) => format!("{} ≤ {hi}", self.output),
            (None, None) => format!("{} unlimited", self.output),
        }
    }
}

/// The limits of `outputs` in `table` (the estimation part): an extreme at which at least
/// [`SATURATED_SHARE`] of the rows, and [`SATURATED_ROWS`], sit exactly. Outputs without one are
/// left out.
pub fn detect(outputs: &[String], table: &Table) -> Vec<OutputLimit> {
    let needed = SATURATED_ROWS.max((SATURATED_SHARE * table.rows() as f64).ceil() as usize);
    outputs
        .iter()
        .filter_map(|name| {
            let values = table.column(name)?;
            let at = |extreme: f64| values.iter().filter(|&&v| v == extreme).count();
            let held =
                |extreme: f64| (extreme.is_finite() && at(extreme) >= needed).then_some(extreme);
            let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let limit = OutputLimit {
                output: name.clone(),
                min: held(lo),
                max: held(hi),
            };
            (limit.min.is_some() || limit.max.is_some()).then_some(limit)
        })
        .collect()
}

/// Each of `outputs`' limit, if it has one.
fn per_output<'l>(limits: &'l [OutputLimit], outputs: &[Column]) -> Vec<Option<&'l OutputLimit>> {
    outputs
        .iter()
        .map(|o| limits.iter().find(|l| l.output == o.name))
        .collect()
}

/// `run` (rows × `outputs`, physical units) as the range rule reads it beside the measured
/// rows: held where the measured output itself sits at a limit the run passes (the plant went
/// past it there too, unseen), as simulated everywhere else, so a run that leaves the range
/// where the measured output does not is still caught.
pub fn excused(
    limits: &[OutputLimit],
    outputs: &[Column],
    measured: &[Vec<f64>],
    run: &[Vec<f64>],
) -> Vec<Vec<f64>> {
    let of = per_output(limits, outputs);
    run.iter()
        .zip(measured)
        .map(|(row, m)| {
            row.iter()
                .zip(m)
                .zip(&of)
                .map(|((&v, &at), limit)| match limit {
                    // Only the side the measured output sits at.
                    Some(l) if l.max == Some(at) && v > at => at,
                    Some(l) if l.min == Some(at) && v < at => at,
                    _ => v,
                })
                .collect()
        })
        .collect()
}

/// Holds every row of `run` (rows × `outputs`, physical units) inside `limits`.
pub fn hold(limits: &[OutputLimit], outputs: &[Column], run: &mut [Vec<f64>]) {
    let of = per_output(limits, outputs);
    for row in run.iter_mut() {
        for (v, limit) in row.iter_mut().zip(&of) {
            if let Some(l) = limit {
                *v = l.hold(*v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The output column y (its range is not read here).
    fn output_y() -> [Column; 1] {
        [Column {
            name: "y".into(),
            range: crate::data::Range { min: 0.0, max: 1.0 },
        }]
    }

    fn table(y: Vec<f64>) -> Table {
        let rows = y.len();
        Table {
            source: "test".into(),
            columns: vec![("u".into(), vec![0.0; rows]), ("y".into(), y)],
            labels: None,
            lines: (2..rows as u64 + 2).collect(),
        }
    }

    #[test]
    fn an_output_that_sits_at_its_maximum_for_many_rows_is_held_there() {
        let mut y: Vec<f64> = (0..200).map(|t| (t as f64 * 0.1).sin() * 5.0).collect();
        for v in y.iter_mut().skip(50).take(4) {
            *v = 10.0;
        }
        let limits = detect(&["y".into()], &table(y));
        assert_eq!(
            limits,
            vec![OutputLimit {
                output: "y".into(),
                min: None,
                max: Some(10.0)
            }]
        );
        let mut run = vec![vec![12.5], vec![9.0], vec![-20.0], vec![f64::NAN]];
        hold(&limits, &output_y(), &mut run);
        assert_eq!(run[..3], [vec![10.0], vec![9.0], vec![-20.0]]);
        assert!(
            run[3][0].is_nan(),
            "a NaN stays one, so the blocks' rule still sees it"
        );
    }

    #[test]
    fn the_range_rule_excuses_a_run_past_a_limit_only_where_the_measured_output_sits_there() {
        let limits = [OutputLimit {
            output: "y".into(),
            min: None,
            max: Some(10.0),
        }];
        let measured = [vec![10.0], vec![9.0], vec![10.0]];
        let run = [vec![14.0], vec![14.0], vec![8.0]];
        let seen = excused(&limits, &output_y(), &measured, &run);
        assert_eq!(seen, [vec![10.0], vec![14.0], vec![8.0]]);
        // With a limit at each end, a run past the other end from the measured one is seen.
        let both = [OutputLimit {
            min: Some(0.0),
            ..limits[0].clone()
        }];
        let seen = excused(&both, &output_y(), &[vec![10.0]], &[vec![-5.0]]);
        assert_eq!(seen, [vec![-5.0]]);
    }

    #[test]
    fn an_output_that_touches_its_extremes_now_and_then_has_no_limit() {
        // Two rows at the maximum and one at the minimum of 400: under 1 %.
        let mut y: Vec<f64> = (0..400).map(|t| (t as f64 * 0.37).sin()).collect();
        y[10] = 3.0;
        y[300] = 3.0;
        y[20] = -3.0;
        assert!(detect(&["y".into()], &table(y)).is_empty());
    }

    #[test]
    fn a_limit_at_both_ends_holds_both() {
        let y: Vec<f64> = (0..100)
            .map(|t| ((t as f64 * 0.3).sin() * 2.0).clamp(-1.0, 1.0))
            .collect();
        let limits = detect(&["y".into()], &table(y));
        assert_eq!(limits.len(), 1);
        assert_eq!((limits[0].min, limits[0].max), (Some(-1.0), Some(1.0)));
        assert_eq!(limits[0].describe(), "-1 ≤ y ≤ 1");
    }
}
