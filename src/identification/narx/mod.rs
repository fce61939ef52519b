//! Dynamic models of recorded time series: NARX regressors, one-step-ahead and free-run
//! (simulation) errors, and the linear ARX baseline fitted by least squares on the same
//! regressors.
//!
//! With lags (n_u, n_y) and input delay n_k the model is
//! y(t) = f(u(t−n_k), …, u(t−n_k−n_u+1), y(t−1), …, y(t−n_y)); rows are the file's order.
//!
//! One file a part: the lags and the regressor table (`lags`), the predictor trait and the
//! network as one (`predictor`), ARX (`arx`), the fits (`fit`); the one-step and free-run
//! predictions of a record here.

mod arx;
mod fit;
mod lags;
mod predictor;

pub use arx::Arx;
pub(crate) use fit::fits;
pub use fit::{diverged, Evaluation, Fit, DIVERGED_SPANS};
pub use lags::{lagged, Lags};
pub use predictor::{NetPredictor, NormalisedSeries, Predictor};

use serde::Serialize;

use crate::data::{Column, DatasetSpec, Table};

/// A recorded series with its NARX structure: what predictions are made on.
pub struct Series<'a> {
    /// The series, rows in time order.
    pub table: &'a Table,
    /// Its input and output columns.
    pub spec: &'a DatasetSpec,
    /// The lags.
    pub lags: &'a Lags,
    /// The regressor columns with their ranges (the network's inputs).
    pub inputs: &'a [Column],
    /// The output columns with their ranges.
    pub outputs: &'a [Column],
}

/// One-step-ahead and free-run predictions (physical units, one row per time step from
/// [`Lags::start`]) of `model` on the series.
pub fn predictions(model: &dyn Predictor, s: &Series) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let (lags, inputs, outputs) = (s.lags, s.inputs, s.outputs);
    let start = lags.start();
    let col = |name: &str| s.table.column(name).unwrap_or(&[]).to_vec();
    let u: Vec<Vec<f64>> = s.spec.inputs.iter().map(|n| col(n)).collect();
    let y: Vec<Vec<f64>> = s.spec.outputs.iter().map(|n| col(n)).collect();
    let physical = |n: Vec<f64>| -> Vec<f64> {
        n.iter()
            .zip(outputs)
            .map(|(&v, c)| c.range.denormalise(v))
            .collect()
    };
    // A model with its own states: its free run, on the normalised series. The ranges are the
    // regressor columns' (an input's first lag) and the outputs'.
    let normalised = || {
        let norm = |series: &[Vec<f64>], cols: Vec<&Column>| -> Vec<Vec<f32>> {
            series
                .iter()
                .zip(cols)
                .map(|(v, c)| v.iter().map(|&x| c.range.normalise(x) as f32).collect())
                .collect()
        };
        let u_cols = (0..u.len()).map(|m| &inputs[m * lags.inputs]).collect();
        (norm(&u, u_cols), norm(&y, outputs.iter().collect()))
    };
    let own = model.free_run(&normalised, start);
    let mut simulated = y.clone();
    let (mut one, mut free) = (Vec::new(), Vec::new());
    for t in start..s.table.rows() {
        let phi = |ys: &[Vec<f64>]| -> Vec<f32> {
            let mut phi = Vec::with_capacity(inputs.len());
            for series in &u {
                for j in 0..lags.inputs {
                    phi.push(series[t - lags.delay - j]);
                }
            }
            for series in ys {
                for lag in 1..=lags.outputs {
                    phi.push(series[t - lag]);
                }
            }
            phi.iter()
                .zip(inputs)
                .map(|(&v, c)| c.range.normalise(v) as f32)
                .collect()
        };
        one.push(physical(model.predict(&phi(&y))));
        if own.is_none() {
            let sim = physical(model.predict(&phi(&simulated)));
            for (k, v) in sim.iter().enumerate() {
                simulated[k][t] = *v;
            }
            free.push(sim);
        }
    }
    if let Some(own) = own {
        free = own.into_iter().map(physical).collect();
    }
    (one, free)
}

/// [`predictions`] on several records of one table, each simulated from its own first measured
/// outputs, end to end: per predicted row (from each record's [`Lags::start`]) the one-step and
/// free-run predictions, the measured outputs and the row of the table.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordPredictions {
    /// One-step-ahead predictions (physical units).
    pub one: Vec<Vec<f64>>,
    /// Free-run predictions.
    pub free: Vec<Vec<f64>>,
    /// Measured outputs.
    pub truth: Vec<Vec<f64>>,
    /// Row of the table.
    pub rows: Vec<usize>,
}

impl RecordPredictions {
    /// `model` on the records `records` (row ranges of `s.table`).
    pub fn of(model: &dyn Predictor, s: &Series, records: &[std::ops::Range<usize>]) -> Self {
        let start = s.lags.start();
        let mut out = Self::default();
        for r in records {
            let part = s.table.slice(r.clone());
            let record = Series { table: &part, ..*s };
            let (one, free) = predictions(model, &record);
            out.one.extend(one);
            out.free.extend(free);
            for t in start..part.rows() {
                out.truth.push(
                    s.spec
                        .outputs
                        .iter()
                        .map(|n| part.column(n).map_or(f64::NAN, |c| c[t]))
                        .collect(),
                );
                out.rows.push(r.start + t);
            }
        }
        out
    }

    /// `model` on the whole of `s.table`, one record.
    pub fn of_whole(model: &dyn Predictor, s: &Series) -> Self {
        let whole: Vec<std::ops::Range<usize>> = std::iter::once(0..s.table.rows()).collect();
        Self::of(model, s, &whole)
    }

    /// The fits on the predicted rows `k` where `mask[k]`.
    pub fn score(&self, outputs: &[Column], mask: &[bool]) -> Evaluation {
        let pick = |v: &[Vec<f64>]| -> Vec<Vec<f64>> {
            v.iter()
                .zip(mask)
                .filter(|(_, &k)| k)
                .map(|(r, _)| r.clone())
                .collect()
        };
        let truth = pick(&self.truth);
        Evaluation {
            one_step: fits(outputs, &truth, &pick(&self.one)),
            free_run: fits(outputs, &truth, &pick(&self.free)),
        }
    }
}

/// The NARX part of `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NarxReport {
    /// The lags.
    pub lags: Lags,
    /// The trained network on the test rows.
    pub network: Evaluation,
    /// The ARX baseline (least squares on the same regressors) on the test rows.
    pub arx: Evaluation,
    /// The output-error baseline (ARX refined on the simulation error) on the test rows.
    pub oe: Evaluation,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An output of range −1…1 and two measured values.
    fn output_in_unit_band() -> (Column, Vec<Vec<f64>>) {
        let c = Column {
            name: "y".into(),
            range: Range {
                min: -1.0,
                max: 1.0,
            },
        };
        (c, vec![vec![0.5], vec![-0.5]])
    }

    #[test]
    fn a_prediction_far_outside_its_range_or_not_a_number_is_diverged() {
        let (c, truth) = output_in_unit_band();
        assert!(!fits(std::slice::from_ref(&c), &truth, &[vec![0.4], vec![-0.3]])[0].diverged);
        for bad in [250.0, -1e77, f64::INFINITY, f64::NAN] {
            let f = &fits(std::slice::from_ref(&c), &truth, &[vec![0.4], vec![bad]])[0];
            assert!(f.diverged, "{bad}");
        }
    }

    #[test]
    fn a_prediction_that_misses_by_more_than_the_outputs_spread_is_diverged() {
        let (c, truth) = output_in_unit_band();
        // Swinging between the band's edges, inside the range's 100 spans.
        let f = &fits(std::slice::from_ref(&c), &truth, &[vec![-3.0], vec![3.0]])[0];
        assert!(f.diverged && f.fit_percent < 0.0, "{f:?}");
    }

    /// Predictions and their fits on the scored rows.
    fn evaluate(model: &dyn Predictor, s: &Series, scored: &[bool]) -> Evaluation {
        RecordPredictions::of_whole(model, s).score(s.outputs, scored)
    }
    use crate::data::{Range, Split};

    fn series(n: usize) -> Table {
        let u: Vec<f64> = (0..n)
            .map(|t| ((t as f64) * 0.37).sin() + 0.5 * ((t as f64) * 0.11).cos())
            .collect();
        let mut y = vec![0.0; n];
        for t in 2..n {
            // A known nonlinear system.
            y[t] =
                0.6 * y[t - 1] - 0.1 * y[t - 2] + 0.4 * u[t - 1].tanh() + 0.1 * u[t - 2] * u[t - 2];
        }
        Table {
            source: "test".into(),
            columns: vec![("u".into(), u), ("y".into(), y)],
            labels: None,
            lines: (2..n as u64 + 2).collect(),
        }
    }

    fn spec() -> DatasetSpec {
        DatasetSpec {
            inputs: vec!["u".into()],
            outputs: vec!["y".into()],
            ranges: [
                (
                    "u".to_string(),
                    Range {
                        min: -2.0,
                        max: 2.0,
                    },
                ),
                (
                    "y".to_string(),
                    Range {
                        min: -1.0,
                        max: 1.0,
                    },
                ),
            ]
            .into_iter()
            .collect(),
            split: Split::Halves,
        }
    }

    #[test]
    fn regressors_hold_the_right_past_values() {
        let t = series(20);
        let lags = Lags::parse("2,3").unwrap();
        let (l, s) = lagged(&t, &spec(), &lags).unwrap();
        assert_eq!(s.inputs, ["u@t-1", "u@t-2", "y@t-1", "y@t-2", "y@t-3"]);
        assert_eq!(l.rows(), 17);
        let (u, y) = (t.column("u").unwrap(), t.column("y").unwrap());
        assert_eq!(l.column("u@t-2").unwrap()[0], u[1]);
        assert_eq!(l.column("y@t-3").unwrap()[0], y[0]);
        assert_eq!(l.column("y").unwrap()[0], y[3]);
        assert_eq!(
            s.ranges["u@t-1"],
            Range {
                min: -2.0,
                max: 2.0
            }
        );
    }

    #[test]
    fn an_exact_linear_system_is_fitted_exactly_by_arx_in_free_run() {
        let n = 200;
        let u: Vec<f64> = (0..n).map(|t| ((t as f64) * 0.3).sin()).collect();
        let mut y = vec![0.0; n];
        for t in 1..n {
            y[t] = 0.5 * y[t - 1] + 0.3 * u[t - 1];
        }
        let table = Table {
            source: "lin".into(),
            columns: vec![("u".into(), u), ("y".into(), y)],
            labels: None,
            lines: (2..n as u64 + 2).collect(),
        };
        let lags = Lags::parse("1,1").unwrap();
        let (l, s) = lagged(&table, &spec(), &lags).unwrap();
        let d = crate::data::Dataset::build(&l, &s).unwrap();
        let arx = Arx::fit(&d.train.x, &d.train.y, 2, 1).unwrap();
        let score: Vec<bool> = (0..l.rows()).map(|r| r >= l.rows().div_ceil(2)).collect();
        let spec = spec();
        let e = evaluate(
            &arx,
            &Series {
                table: &table,
                spec: &spec,
                lags: &lags,
                inputs: &d.inputs,
                outputs: &d.outputs,
            },
            &score,
        );
        assert!(e.free_run[0].fit_percent > 99.9, "{:?}", e.free_run);
        assert!(e.one_step[0].rms < 1e-5);
    }

    #[test]
    fn free_run_of_the_nonlinear_system_is_worse_for_a_poor_model() {
        // A model that predicts y(t) = y(t−1): fine one step ahead, useless in free run.
        struct Persistence;
        impl Predictor for Persistence {
            fn predict(&self, phi: &[f32]) -> Vec<f64> {
                vec![phi[2] as f64]
            }
        }
        let t = series(300);
        let lags = Lags::parse("2,1").unwrap();
        let (l, s) = lagged(&t, &spec(), &lags).unwrap();
        let d = crate::data::Dataset::build(&l, &s).unwrap();
        let score = vec![true; l.rows()];
        let spec = spec();
        let series = Series {
            table: &t,
            spec: &spec,
            lags: &lags,
            inputs: &d.inputs,
            outputs: &d.outputs,
        };
        let e = evaluate(&Persistence, &series, &score);
        assert!(e.free_run[0].fit_percent < e.one_step[0].fit_percent);
    }

    #[test]
    fn lag_flags_are_validated() {
        assert!(Lags::parse("0,0").is_err());
        assert!(Lags::parse("2").is_err());
        assert!(Lags::parse("2,x").is_err());
        assert_eq!(
            Lags::parse("1,2,0").unwrap(),
            Lags {
                inputs: 1,
                outputs: 2,
                delay: 0
            }
        );
    }
}
