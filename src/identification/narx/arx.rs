//! The linear ARX baseline, fitted by least squares on the NARX regressors.

use nalgebra::{DMatrix, DVector};

use crate::error::{DataError, Error};
use crate::net::MlpLayout;

use super::Predictor;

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
