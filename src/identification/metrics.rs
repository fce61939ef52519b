//! Fit measures on the normalised scale: E_T (eqs. 5–6), MSE and the correction rate.

use serde::Serialize;

/// Errors of a network's outputs against targets, both samples × outputs on the normalised scale.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Metrics {
    /// E_T = ½ ΣΣ (d_actual − d_desired)², eqs. (5)–(6).
    pub e_t: f64,
    /// Mean squared error per output.
    pub mse: Vec<f64>,
    /// Correction rate per output, CR = 100·(1 − mean |error|), in percent. The paper reports
    /// correction rates without defining them; this definition is psonn's.
    pub correction_rate: Vec<f64>,
}

impl Metrics {
    /// Compares `predicted` with `target` (samples × `outputs`, row-major).
    pub fn of(predicted: &[f32], target: &[f32], outputs: usize) -> Self {
        assert_eq!(predicted.len(), target.len());
        let samples = predicted.len() / outputs.max(1);
        let mut sq = vec![0.0f64; outputs];
        let mut abs = vec![0.0f64; outputs];
        for (p, t) in predicted
            .chunks_exact(outputs)
            .zip(target.chunks_exact(outputs))
        {
            for k in 0..outputs {
                let e = p[k] as f64 - t[k] as f64;
                sq[k] += e * e;
                abs[k] += e.abs();
            }
        }
        let n = samples.max(1) as f64;
        Self {
            e_t: 0.5 * sq.iter().sum::<f64>(),
            mse: sq.iter().map(|s| s / n).collect(),
            correction_rate: abs.iter().map(|a| 100.0 * (1.0 - a / n)).collect(),
        }
    }
}

/// Mean and sample standard deviation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Stat {
    /// Mean.
    pub mean: f64,
    /// Standard deviation (n − 1; 0 for one value).
    pub std: f64,
}

impl Stat {
    /// Of `values`.
    pub fn of(values: &[f64]) -> Self {
        let n = values.len().max(1) as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = if values.len() > 1 {
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        Self {
            mean,
            std: var.sqrt(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_prediction_scores_one_hundred_percent() {
        let m = Metrics::of(&[0.1, 0.2, 0.3, 0.4], &[0.1, 0.2, 0.3, 0.4], 2);
        assert_eq!(m.e_t, 0.0);
        assert_eq!(m.correction_rate, vec![100.0, 100.0]);
    }

    #[test]
    fn errors_are_reported_per_output() {
        // Output 0 off by 0.1 on both samples, output 1 exact (f32 inputs: 1e-6 tolerance).
        let m = Metrics::of(&[0.6, 0.0, 0.4, 1.0], &[0.5, 0.0, 0.5, 1.0], 2);
        assert!((m.mse[0] - 0.01).abs() < 1e-6);
        assert_eq!(m.mse[1], 0.0);
        assert!((m.correction_rate[0] - 90.0).abs() < 1e-6);
        assert!((m.e_t - 0.01).abs() < 1e-6);
    }
}
