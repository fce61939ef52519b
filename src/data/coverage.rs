//! Where a record leaves the ranges a model was fitted on. A model extrapolates there, which
//! neither its fit nor a held-out block tested: a nonlinear model's sigmoids saturate where the
//! plant's nonlinearity may keep growing, so its error there says little about its error inside.

use std::collections::BTreeMap;

use serde::Serialize;

use super::{Range, Table};
use crate::report::plot::tick_label;

/// How far outside its fitted range, as a share of the range's span, a value must lie to count:
/// a last digit past the range is not extrapolation.
pub const MARGIN_SHARE: f64 = 0.01;

/// A column of a record with values outside its fitted range.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OutsideRange {
    /// The column.
    pub column: String,
    /// Rows whose value lies outside the fitted range by more than [`MARGIN_SHARE`] of its
    /// span.
    pub rows: usize,
    /// Rows of the record.
    pub of: usize,
    /// The record's smallest value in the column.
    pub min: f64,
    /// Its largest.
    pub max: f64,
    /// The range the model was fitted on (its normalisation range).
    pub fitted: Range,
}

impl OutsideRange {
    /// `y in 25 of 500 rows (-0.765 … 0.7 against -0.585 … 0.756)`.
    pub fn describe(&self) -> String {
        format!(
            "{} in {} of {} rows ({} … {} against {} … {})",
            self.column,
            self.rows,
            self.of,
            tick_label(self.min),
            tick_label(self.max),
            tick_label(self.fitted.min),
            tick_label(self.fitted.max)
        )
    }
}

/// The columns of `table` named in `fitted` with at least one value outside their range by more
/// than [`MARGIN_SHARE`] of its span, in the order of `fitted`'s names. A column the table lacks
/// is skipped.
pub fn outside_ranges(table: &Table, fitted: &BTreeMap<String, Range>) -> Vec<OutsideRange> {
    fitted
        .iter()
        .filter_map(|(name, range)| {
            let values = table.column(name)?;
            let margin = MARGIN_SHARE * (range.max - range.min);
            let rows = values
                .iter()
                .filter(|&&v| v < range.min - margin || v > range.max + margin)
                .count();
            (rows > 0).then(|| {
                let (min, max) = values
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                        (a.min(v), b.max(v))
                    });
                OutsideRange {
                    column: name.clone(),
                    rows,
                    of: values.len(),
                    min,
                    max,
                    fitted: *range,
                }
            })
        })
        .collect()
}

/// The columns of `outside` in one line (`y in 25 of 500 rows (…), u in 5 of 500 rows (…)`),
/// or `None` when there are none.
pub fn sentence(outside: &[OutsideRange]) -> Option<String> {
    (!outside.is_empty()).then(|| {
        outside
            .iter()
            .map(OutsideRange::describe)
            .collect::<Vec<_>>()
            .join(", ")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(u: Vec<f64>, y: Vec<f64>) -> Table {
        Table::from_columns("t", vec![("u".into(), u), ("y".into(), y)]).unwrap()
    }

    fn fitted(u: (f64, f64), y: (f64, f64)) -> BTreeMap<String, Range> {
        BTreeMap::from([
            ("u".to_string(), Range { min: u.0, max: u.1 }),
            ("y".to_string(), Range { min: y.0, max: y.1 }),
        ])
    }

    #[test]
    fn rows_past_either_end_of_the_fitted_range_are_counted_with_the_records_extremes() {
        let t = table(vec![0.0, 0.5, 1.0], vec![-2.0, 0.0, 3.0]);
        let out = outside_ranges(&t, &fitted((0.0, 1.0), (-1.0, 1.0)));
        assert_eq!(
            out,
            vec![OutsideRange {
                column: "y".into(),
                rows: 2,
                of: 3,
                min: -2.0,
                max: 3.0,
                fitted: Range {
                    min: -1.0,
                    max: 1.0
                },
            }]
        );
    }

    #[test]
    fn a_record_inside_every_fitted_range_and_its_margin_has_nothing_to_say() {
        let t = table(vec![0.0, 1.0 + 0.9 * MARGIN_SHARE], vec![-1.0, 1.0]);
        let out = outside_ranges(&t, &fitted((0.0, 1.0), (-1.0, 1.0)));
        assert!(out.is_empty());
        assert_eq!(sentence(&out), None);
    }

    #[test]
    fn a_fitted_column_the_record_lacks_is_skipped() {
        let t = Table::from_columns("t", vec![("u".into(), vec![5.0])]).unwrap();
        let out = outside_ranges(&t, &fitted((0.0, 1.0), (-1.0, 1.0)));
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].column, "u");
    }

    #[test]
    fn the_sentence_names_each_column_with_its_rows_and_both_ranges() {
        let t = table(vec![-0.5, 2.0], vec![0.0, 0.12345678]);
        let out = outside_ranges(&t, &fitted((0.0, 1.0), (0.0, 0.1)));
        assert_eq!(
            sentence(&out).unwrap(),
            "u in 2 of 2 rows (-0.5 … 2 against 0 … 1), y in 1 of 2 rows (0 … 0.1235 against 0 … 0.1)"
        );
    }
}
