//! How a candidate's free runs on the held-out blocks are judged: disqualified when a run leaves
//! the measured range or stops being a number, otherwise scored by its normalised RMS, and the
//! folds combined by their geometric mean.

use serde::{Deserialize, Serialize};

use crate::data::Column;

/// How far outside the estimation part's measured range, in spans of it, a free run may go
/// before its candidate is disqualified: beyond the overshoot of a plausible model, and well
/// inside the band a simulated output is held in (one span past the range, where a diverging
/// run sits clamped and would otherwise keep a finite error).
pub const RANGE_MARGIN_SPANS: f64 = 0.5;

/// Why a candidate's free run on a held-out block does not count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "kebab-case")]
pub enum Disqualified {
    /// A simulated output stopped being a number at this step of the block.
    NotANumber {
        /// The output column.
        output: String,
        /// The step (row of the held-out block).
        step: usize,
    },
    /// A simulated output left the measured range by more than [`RANGE_MARGIN_SPANS`].
    LeftRange {
        /// The output column.
        output: String,
        /// The step.
        step: usize,
        /// The value there.
        value: f64,
    },
    /// The fit itself failed (its error, one line).
    Failed {
        /// The message.
        message: String,
    },
}

impl std::fmt::Display for Disqualified {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotANumber { output, step } => {
                write!(f, "{output} is not a number at step {step}")
            }
            Self::LeftRange {
                output,
                step,
                value,
            } => write!(
                f,
                "{output} left the measured range at step {step} ({value:.4e})"
            ),
            Self::Failed { message } => write!(f, "the fit failed: {message}"),
        }
    }
}

/// One held-out block's free run: its RMS per output (physical units) and the score, the mean
/// over outputs of RMS divided by the output's standard deviation in the estimation part.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FoldScore {
    /// Free-run RMS per output.
    pub rms: Vec<f64>,
    /// Normalised RMS, averaged over the outputs.
    pub score: f64,
}

/// Judges a free run (`simulated` and `measured`, one row per step, physical units) against the
/// estimation part's `outputs` (their measured ranges) and standard deviations `scale`.
pub fn judge(
    outputs: &[Column],
    scale: &[f64],
    measured: &[Vec<f64>],
    simulated: &[Vec<f64>],
) -> Result<FoldScore, Disqualified> {
    check(outputs, simulated)?;
    Ok(fold_score(outputs, scale, measured, simulated))
}

/// The disqualifications of [`judge`]: a step that is not a number or leaves an output's
/// measured range by more than the margin.
pub fn check(outputs: &[Column], simulated: &[Vec<f64>]) -> Result<(), Disqualified> {
    for (step, row) in simulated.iter().enumerate() {
        for (&v, c) in row.iter().zip(outputs) {
            if !v.is_finite() {
                return Err(Disqualified::NotANumber {
                    output: c.name.clone(),
                    step,
                });
            }
            let (lo, hi) = (c.range.min.min(c.range.max), c.range.min.max(c.range.max));
            let margin = RANGE_MARGIN_SPANS * (hi - lo);
            if v < lo - margin || v > hi + margin {
                return Err(Disqualified::LeftRange {
                    output: c.name.clone(),
                    step,
                    value: v,
                });
            }
        }
    }
    Ok(())
}

/// The score of [`judge`]: RMS per output against `measured`, and their mean over `scale`.
pub fn fold_score(
    outputs: &[Column],
    scale: &[f64],
    measured: &[Vec<f64>],
    simulated: &[Vec<f64>],
) -> FoldScore {
    let steps = measured.len().max(1) as f64;
    let rms: Vec<f64> = (0..outputs.len())
        .map(|k| {
            let e: f64 = measured
                .iter()
                .zip(simulated)
                .map(|(m, s)| (m[k] - s[k]).powi(2))
                .sum();
            (e / steps).sqrt()
        })
        .collect();
    let score = rms
        .iter()
        .zip(scale)
        .map(|(r, s)| r / s.max(f64::MIN_POSITIVE))
        .sum::<f64>()
        / rms.len().max(1) as f64;
    FoldScore { rms, score }
}

/// The cross-validation score of a candidate's folds: the geometric mean of their scores.
/// A block that is hard for every model (a regime the others do not show) multiplies every
/// candidate's score alike, so it cannot reorder them, where an arithmetic mean lets that one
/// block decide. `None` when a fold is missing or zero (a perfect fit scores by the others).
pub fn cv_score(folds: &[f64]) -> Option<f64> {
    if folds.is_empty() || folds.iter().any(|s| !s.is_finite() || *s < 0.0) {
        return None;
    }
    let floor = 1e-12;
    let mean_log = folds.iter().map(|s| s.max(floor).ln()).sum::<f64>() / folds.len() as f64;
    Some(mean_log.exp())
}

/// Standard deviation of each output over `measured` rows.
pub fn spread(measured: &[Vec<f64>], outputs: usize) -> Vec<f64> {
    let n = measured.len().max(1) as f64;
    (0..outputs)
        .map(|k| {
            let mean = measured.iter().map(|r| r[k]).sum::<f64>() / n;
            (measured.iter().map(|r| (r[k] - mean).powi(2)).sum::<f64>() / n).sqrt()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Range;

    fn y() -> Vec<Column> {
        vec![Column {
            name: "y".into(),
            range: Range { min: 0.0, max: 2.0 },
        }]
    }

    #[test]
    fn a_free_run_inside_the_range_scores_its_rms_over_the_spread() {
        let s = judge(
            &y(),
            &[0.5],
            &[vec![1.0], vec![1.0]],
            &[vec![1.1], vec![0.9]],
        )
        .unwrap();
        assert!((s.rms[0] - 0.1).abs() < 1e-12);
        assert!((s.score - 0.2).abs() < 1e-12);
    }

    #[test]
    fn a_free_run_past_half_a_span_outside_the_range_is_disqualified_at_its_step() {
        let e = judge(
            &y(),
            &[1.0],
            &vec![vec![1.0]; 3],
            &[vec![1.0], vec![2.9], vec![3.1]],
        );
        assert!(
            matches!(e, Err(Disqualified::LeftRange { step: 2, .. })),
            "{e:?}"
        );
        let e = judge(&y(), &[1.0], &[vec![1.0]], &[vec![f64::NAN]]);
        assert!(
            matches!(e, Err(Disqualified::NotANumber { step: 0, .. })),
            "{e:?}"
        );
    }

    #[test]
    fn one_hard_fold_cannot_reorder_candidates_under_the_geometric_mean() {
        // B is better on three folds; the fourth is five times harder for both.
        let a = cv_score(&[0.30, 0.30, 0.30, 1.50]).unwrap();
        let b = cv_score(&[0.20, 0.20, 0.20, 1.65]).unwrap();
        assert!(b < a);
        assert_eq!(cv_score(&[]), None);
        assert_eq!(cv_score(&[0.1, f64::NAN]), None);
    }
}
