//! Dynamic models of recorded time series: NARX regressors, one-step-ahead and free-run
//! (simulation) errors, and the linear ARX baseline fitted by least squares on the same
//! regressors.
//!
//! With lags (n_u, n_y) and input delay n_k the model is
//! y(t) = f(u(t−n_k), …, u(t−n_k−n_u+1), y(t−1), …, y(t−n_y)); rows are the file's order.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::data::{Column, DatasetSpec, Table};
use crate::error::{ConfigError, DataError, Error};
use crate::net::MlpLayout;

/// Lag structure of a NARX model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Lags {
    /// Past inputs per input column (n_u).
    pub inputs: usize,
    /// Past outputs per output column (n_y).
    pub outputs: usize,
    /// Input delay n_k (1: the newest input used is u(t−1)).
    pub delay: usize,
}

impl Lags {
    /// Parses `NU,NY` (delay 1) or `NU,NY,NK`.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let bad = || {
            ConfigError::new(
                "lags",
                format!("expected NU,NY or NU,NY,NK such as 2,3, got '{text}'"),
            )
        };
        let v: Vec<usize> = text
            .split(',')
            .map(|s| s.trim().parse().map_err(|_| bad()))
            .collect::<Result<_, _>>()?;
        let lags = match v[..] {
            [inputs, outputs] => Self {
                inputs,
                outputs,
                delay: 1,
            },
            [inputs, outputs, delay] => Self {
                inputs,
                outputs,
                delay,
            },
            _ => return Err(bad()),
        };
        lags.validate()?;
        Ok(lags)
    }

    /// At least one regressor, at most 100 lags each.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.inputs + self.outputs == 0 {
            return Err(ConfigError::new(
                "lags",
                "needs at least one past input or output",
            ));
        }
        if self.inputs > 100 || self.outputs > 100 || self.delay > 100 {
            return Err(ConfigError::new(
                "lags",
                format!(
                    "lags and delay must be at most 100, got {} input lags, {} output lags, delay {}",
                    self.inputs, self.outputs, self.delay
                ),
            ));
        }
        Ok(())
    }

    /// First row that has every regressor.
    pub fn start(&self) -> usize {
        self.outputs.max(if self.inputs > 0 {
            self.delay + self.inputs - 1
        } else {
            0
        })
    }

    /// Regressor names in order: `u@t-k` for the inputs, then `y@t-j` for the outputs.
    pub fn regressors(
        &self,
        inputs: &[String],
        outputs: &[String],
    ) -> Vec<(String, String, usize)> {
        let mut r = Vec::new();
        for u in inputs {
            for j in 0..self.inputs {
                let lag = self.delay + j;
                r.push((format!("{u}@t-{lag}"), u.clone(), lag));
            }
        }
        for y in outputs {
            for lag in 1..=self.outputs {
                r.push((format!("{y}@t-{lag}"), y.clone(), lag));
            }
        }
        r
    }
}

/// The regressor table: one row per time step from [`Lags::start`], columns the regressors and
/// the current outputs; and the spec that trains on it (base ranges carried to lagged columns).
pub fn lagged(
    table: &Table,
    spec: &DatasetSpec,
    lags: &Lags,
) -> Result<(Table, DatasetSpec), Error> {
    let start = lags.start();
    if table.rows() < start + 2 {
        return Err(DataError::Whole {
            path: table.source.clone(),
            message: format!(
                "{} rows are too few for lags {},{} (delay {}): at least {} are needed",
                table.rows(),
                lags.inputs,
                lags.outputs,
                lags.delay,
                start + 2
            ),
        }
        .into());
    }
    // A column the table lacks is refused by name (the regressors slice every one).
    if let Some(missing) = spec
        .inputs
        .iter()
        .chain(&spec.outputs)
        .find(|name| table.column(name).is_none())
    {
        return Err(DataError::Whole {
            path: table.source.clone(),
            message: format!(
                "no column '{missing}' (columns: {})",
                table
                    .columns
                    .iter()
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }
        .into());
    }
    let col = |name: &str| table.column(name).unwrap_or(&[]);
    let regs = lags.regressors(&spec.inputs, &spec.outputs);
    let mut columns: Vec<(String, Vec<f64>)> = regs
        .iter()
        .map(|(name, base, lag)| {
            (
                name.clone(),
                col(base)[start - lag..table.rows() - lag].to_vec(),
            )
        })
        .collect();
    for y in &spec.outputs {
        columns.push((y.clone(), col(y)[start..].to_vec()));
    }
    let mut ranges = spec.ranges.clone();
    for (name, base, _) in &regs {
        if let Some(r) = spec.ranges.get(base) {
            ranges.insert(name.clone(), *r);
        }
    }
    ranges.retain(|n, _| regs.iter().any(|(r, _, _)| r == n) || spec.outputs.contains(n));
    let out = Table {
        source: table.source.clone(),
        columns,
        labels: table.labels.as_ref().map(|l| l[start..].to_vec()),
        lines: table.lines[start..].to_vec(),
    };
    let new_spec = DatasetSpec {
        inputs: regs.into_iter().map(|(n, _, _)| n).collect(),
        outputs: spec.outputs.clone(),
        ranges,
        split: spec.split,
    };
    Ok((out, new_spec))
}

/// A one-step predictor on normalised regressors: the network or the ARX baseline.
pub trait Predictor {
    /// Normalised outputs for one normalised regressor vector.
    fn predict(&self, phi: &[f32]) -> Vec<f64>;

    /// A model with states of its own simulates itself: its normalised outputs at every step
    /// from `start` of the normalised series `series()` gives (inputs, outputs; the measured
    /// outputs before `start` only). `None`: the free run feeds [`Predictor::predict`] its own
    /// past outputs (the series are then never normalised).
    fn free_run(&self, _series: NormalisedSeries<'_>, _start: usize) -> Option<Vec<Vec<f64>>> {
        None
    }
}

/// The normalised input and output series of a record, computed when a model asks for them.
pub type NormalisedSeries<'a> = &'a dyn Fn() -> (Vec<Vec<f32>>, Vec<Vec<f32>>);

/// The trained network as a predictor; weights past the network's are a linear path beside it
/// (per output one coefficient a regressor, added to the network's output in f32, as the
/// simulation kernel adds them).
pub struct NetPredictor<'a> {
    /// Its layout.
    pub layout: &'a MlpLayout,
    /// Its weights.
    pub weights: &'a [f32],
}

impl Predictor for NetPredictor<'_> {
    fn predict(&self, phi: &[f32]) -> Vec<f64> {
        let (n_in, n_out) = (self.layout.inputs(), self.layout.outputs());
        let y = vec![0.0; n_out];
        let block = psonn_fallback::SampleBlocks::new(n_in, n_out, phi, &y);
        let (net, skip) = self.weights.split_at(self.layout.params());
        let mut out = psonn_fallback::mlp_eval::predict(self.layout, net, &block);
        if skip.len() == n_in * n_out {
            for (k, o) in out.iter_mut().enumerate() {
                let mut lin = 0.0f32;
                for (s, p) in skip[k * n_in..(k + 1) * n_in].iter().zip(phi) {
                    lin += s * p;
                }
                *o += lin;
            }
        }
        out.iter().map(|&v| v as f64).collect()
    }
}

/// A linear ARX model y = Θᵀ [φ; 1] on the normalised scale.
pub struct Arx {
    /// (regressors + 1) × outputs.
    pub theta: DMatrix<f64>,
}

impl Arx {
    /// Least squares (SVD) on rows `x` (samples × regressors) and `y` (samples × outputs).
    pub fn fit(x: &[f32], y: &[f32], regressors: usize, outputs: usize) -> Result<Self, Error> {
        let n = y.len() / outputs.max(1);
        let a = DMatrix::from_fn(n, regressors + 1, |r, c| {
            if c < regressors {
                x[r * regressors + c] as f64
            } else {
                1.0
            }
        });
        let b = DMatrix::from_fn(n, outputs, |r, c| y[r * outputs + c] as f64);
        let theta = a
            .svd(true, true)
            .solve(&b, 1e-12)
            .map_err(|e| DataError::Whole {
                path: "ARX baseline".into(),
                message: format!("least squares failed: {e}"),
            })?;
        Ok(Self { theta })
    }

    /// The model as the weights of a network without hidden layers (inputs, outputs; linear
    /// output d = Σ w·φ − θ): per output its coefficients, then minus its constant.
    pub fn as_weights(&self) -> Vec<f32> {
        let n = self.theta.nrows() - 1;
        (0..self.theta.ncols())
            .flat_map(|k| {
                (0..n)
                    .map(move |i| self.theta[(i, k)] as f32)
                    .chain(std::iter::once(-self.theta[(n, k)] as f32))
            })
            .collect()
    }

    /// The weights of a one-hidden-layer network (sigmoid gain λ, linear outputs, at least as
    /// many hidden neurons as outputs) that reproduces this model to about 0.1 %: hidden neuron
    /// k carries output k's linear combination at a small scale ε, where the sigmoid is nearly
    /// linear (σ(x) ≈ ½ + x/4 − x³/48), and output k scales it back: d_k = (4/λε)·σ(λε Σθφ) −
    /// (2/λε − c_k) ≈ Σθφ + c_k. The other hidden neurons start at zero.
    pub fn as_network(&self, layout: &MlpLayout) -> Vec<f32> {
        const EPSILON: f64 = 0.1;
        let (n_in, hidden, n_out) = (layout.layers[0], layout.layers[1], layout.layers[2]);
        let scale = 1.0 / (layout.gain as f64 * EPSILON);
        let mut w = vec![0.0f32; layout.params()];
        for k in 0..n_out {
            let row = k * (n_in + 1);
            for i in 0..n_in {
                w[row + i] = (EPSILON * self.theta[(i, k)]) as f32;
            }
        }
        let off = layout.layer_offset(1);
        for k in 0..n_out {
            let row = off + k * (hidden + 1);
            w[row + k] = (4.0 * scale) as f32;
            w[row + hidden] = (2.0 * scale - self.theta[(n_in, k)]) as f32;
        }
        w
    }
}

impl Predictor for Arx {
    fn predict(&self, phi: &[f32]) -> Vec<f64> {
        let mut v: Vec<f64> = phi.iter().map(|&p| p as f64).collect();
        v.push(1.0);
        let phi = DVector::from_vec(v);
        (self.theta.transpose() * phi).iter().copied().collect()
    }
}

/// Fit of one output: RMS in physical units and 100·(1 − ‖y − ŷ‖/‖y − ȳ‖).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Fit {
    /// The output column.
    pub output: String,
    /// Root-mean-square error, physical units.
    pub rms: f64,
    /// Fit percentage.
    pub fit_percent: f64,
    /// The prediction left the output's range by more than [`DIVERGED_SPANS`] of its span,
    /// stopped being a number, or missed by more than the measured output's own spread (RMS
    /// above its standard deviation, a negative fit: a run that sits at the band's clamp or
    /// swings between its edges): its RMS and fit say how far, not how good.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub diverged: bool,
}

/// How far outside an output's range (in spans of it) a prediction counts as diverged: a stable
/// model's free run stays near the data; an unstable one's grows without bound.
pub const DIVERGED_SPANS: f64 = 100.0;

/// True when `value` of output `c` is not a number or lies more than [`DIVERGED_SPANS`] spans
/// outside its range.
pub fn diverged(c: &Column, value: f64) -> bool {
    let span = (c.range.max - c.range.min).abs().max(f64::MIN_POSITIVE);
    let (lo, hi) = (c.range.min.min(c.range.max), c.range.min.max(c.range.max));
    !value.is_finite() || value < lo - DIVERGED_SPANS * span || value > hi + DIVERGED_SPANS * span
}

/// Each output's fit of `predicted` against `truth` (rows of outputs, physical units).
pub(crate) fn fits(outputs: &[Column], truth: &[Vec<f64>], predicted: &[Vec<f64>]) -> Vec<Fit> {
    outputs
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let y: Vec<f64> = truth.iter().map(|r| r[k]).collect();
            let e: f64 = truth
                .iter()
                .zip(predicted)
                .map(|(t, p)| (t[k] - p[k]).powi(2))
                .sum();
            let mean = y.iter().sum::<f64>() / y.len().max(1) as f64;
            let spread: f64 = y.iter().map(|v| (v - mean).powi(2)).sum();
            Fit {
                output: c.name.clone(),
                rms: (e / y.len().max(1) as f64).sqrt(),
                fit_percent: 100.0 * (1.0 - (e / spread.max(f64::MIN_POSITIVE)).sqrt()),
                diverged: predicted.iter().any(|p| diverged(c, p[k]))
                    || (spread > 0.0 && e > spread),
            }
        })
        .collect()
}

/// One-step-ahead and free-run fits of a predictor on the rows `rows` of the lagged series.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Evaluation {
    /// Each output's one-step-ahead fit (true past outputs in the regressors).
    pub one_step: Vec<Fit>,
    /// Each output's free-run fit (the model fed its own past outputs from the first lagged
    /// row on; the true outputs only as initial conditions).
    pub free_run: Vec<Fit>,
}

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
