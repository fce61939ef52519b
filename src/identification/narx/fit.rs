//! How well a prediction fits: RMS, fit %, and when a run counts as diverged.

use serde::Serialize;

use crate::data::Column;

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
