//! One-step predictors on normalised regressors: the trait, and the trained network as one.

use crate::net::MlpLayout;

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
