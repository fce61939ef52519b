//! The network in f64 with back-propagated derivatives: the gradient of E_T for BP-NN and the
//! Jacobian of the outputs for LM-NN.
//!
//! The gradient methods train a single network on the CPU in f64 with the library exp (they have
//! no GPU twin); the reported errors are recomputed with the same f32 evaluator as PSO-NN's.

use crate::data::Samples;
use crate::net::{MlpLayout, OutputActivation};

/// A network in f64 with its forward activations and back-propagated deltas.
pub struct Net<'a> {
    layout: &'a MlpLayout,
    /// Parameters in the particle order.
    pub weights: Vec<f64>,
    /// Activations per layer (layer 0 = inputs).
    acts: Vec<Vec<f64>>,
    deltas: Vec<Vec<f64>>,
    /// ∂E/∂d per output, where back-propagation starts.
    seed: Vec<f64>,
}

impl<'a> Net<'a> {
    /// A network with `weights` (particle order).
    pub fn new(layout: &'a MlpLayout, weights: &[f32]) -> Self {
        Self {
            layout,
            weights: weights.iter().map(|&w| w as f64).collect(),
            acts: layout.layers.iter().map(|&n| vec![0.0; n]).collect(),
            deltas: layout.layers.iter().map(|&n| vec![0.0; n]).collect(),
            seed: vec![0.0; layout.outputs()],
        }
    }

    /// The network's layout.
    pub fn layout(&self) -> &MlpLayout {
        self.layout
    }

    /// The weights as f32, particle order.
    pub fn weights_f32(&self) -> Vec<f32> {
        self.weights.iter().map(|&w| w as f32).collect()
    }

    fn sigmoid_layer(&self, l: usize) -> bool {
        l + 2 < self.layout.layers.len() || self.layout.output == OutputActivation::Sigmoid
    }

    /// Forward pass of one sample; returns the outputs.
    pub fn forward(&mut self, x: &[f32]) -> &[f64] {
        for (a, &v) in self.acts[0].iter_mut().zip(x) {
            *a = v as f64;
        }
        let gain = self.layout.gain as f64;
        for l in 0..self.layout.layers.len() - 1 {
            let (n_in, n_out) = (self.layout.layers[l], self.layout.layers[l + 1]);
            let off = self.layout.layer_offset(l);
            let sigmoid = self.sigmoid_layer(l);
            let (before, after) = self.acts.split_at_mut(l + 1);
            let (inp, out) = (&before[l], &mut after[0]);
            for (j, o) in out.iter_mut().enumerate().take(n_out) {
                let row = &self.weights[off + j * (n_in + 1)..off + (j + 1) * (n_in + 1)];
                let net = row[..n_in].iter().zip(inp).map(|(w, a)| w * a).sum::<f64>() - row[n_in];
                // eq. (3) hidden, eq. (4) linear output.
                *o = if sigmoid {
                    1.0 / (1.0 + (-gain * net).exp())
                } else {
                    net
                };
            }
        }
        &self.acts[self.layout.layers.len() - 1]
    }

    /// Adds ∂E/∂w of one sample, E = ½ Σ (d − y)², to `grad` (after a `forward` of that sample).
    pub fn backward(&mut self, y: &[f32], grad: &mut [f64]) {
        let last = self.layout.layers.len() - 1;
        for ((s, &d), &t) in self.seed.iter_mut().zip(&self.acts[last]).zip(y) {
            *s = d - t as f64;
        }
        self.back_propagate(grad);
    }

    /// Overwrites `row` with ∂d_k/∂w, the derivative of output `k` of the last `forward`
    /// sample: one row of the Jacobian.
    pub fn output_derivative(&mut self, k: usize, row: &mut [f64]) {
        self.seed.fill(0.0);
        self.seed[k] = 1.0;
        row.fill(0.0);
        self.back_propagate(row);
    }

    /// Adds Σ_k seed_k ∂d_k/∂w to `grad`: the chain rule from the outputs back to every weight.
    fn back_propagate(&mut self, grad: &mut [f64]) {
        let last = self.layout.layers.len() - 1;
        let gain = self.layout.gain as f64;
        let output_sigmoid = self.sigmoid_layer(last - 1);
        let (acts, deltas) = (&self.acts[last], &mut self.deltas[last]);
        for ((delta, &d), &s) in deltas.iter_mut().zip(acts).zip(&self.seed) {
            let slope = if output_sigmoid {
                gain * d * (1.0 - d)
            } else {
                1.0
            };
            *delta = s * slope;
        }
        for l in (0..last).rev() {
            let (n_in, n_out) = (self.layout.layers[l], self.layout.layers[l + 1]);
            let off = self.layout.layer_offset(l);
            for j in 0..n_out {
                let delta = self.deltas[l + 1][j];
                let base = off + j * (n_in + 1);
                for i in 0..n_in {
                    grad[base + i] += delta * self.acts[l][i];
                }
                grad[base + n_in] -= delta;
            }
            if l > 0 {
                let sigmoid = self.sigmoid_layer(l - 1);
                for i in 0..n_in {
                    let back: f64 = (0..n_out)
                        .map(|j| self.weights[off + j * (n_in + 1) + i] * self.deltas[l + 1][j])
                        .sum();
                    let a = self.acts[l][i];
                    self.deltas[l][i] = back * if sigmoid { gain * a * (1.0 - a) } else { 1.0 };
                }
            }
        }
    }

    /// E_T over `data` and, when `grad` is given, its gradient (overwritten).
    pub fn error_and_gradient(&mut self, data: &Samples, mut grad: Option<&mut [f64]>) -> f64 {
        if let Some(g) = grad.as_deref_mut() {
            g.fill(0.0);
        }
        let (n_in, n_out) = (self.layout.inputs(), self.layout.outputs());
        let mut e = 0.0;
        for s in 0..data.len {
            let y = &data.y[s * n_out..(s + 1) * n_out];
            let out = self.forward(&data.x[s * n_in..(s + 1) * n_in]);
            e += out
                .iter()
                .zip(y)
                .map(|(d, &t)| (d - t as f64).powi(2))
                .sum::<f64>();
            if let Some(g) = grad.as_deref_mut() {
                self.backward(y, g);
            }
        }
        0.5 * e
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// 20 samples of two smooth functions of two inputs, for the gradient methods' tests.
    pub(crate) fn samples() -> Samples {
        let x: Vec<f32> = (0..20)
            .flat_map(|i| [i as f32 / 20.0, (i * 7 % 20) as f32 / 20.0])
            .collect();
        let y: Vec<f32> = x
            .chunks(2)
            .flat_map(|p| [0.3 * p[0] + 0.5 * p[1], (p[0] * p[1]).sqrt()])
            .collect();
        Samples { x, y, len: 20 }
    }

    fn init(layout: &MlpLayout) -> Vec<f32> {
        (0..layout.params())
            .map(|i| ((i * 37 % 17) as f32 / 8.5) - 1.0)
            .collect()
    }

    fn check_gradient(layers: &[usize], output: OutputActivation) {
        let layout = crate::net::layout(layers, 1.3, output).unwrap();
        let data = samples();
        let mut net = Net::new(&layout, &init(&layout));
        let mut grad = vec![0.0; layout.params()];
        net.error_and_gradient(&data, Some(&mut grad));
        for (p, &analytic) in grad.iter().enumerate() {
            let h = 1e-6;
            let w0 = net.weights[p];
            net.weights[p] = w0 + h;
            let up = net.error_and_gradient(&data, None);
            net.weights[p] = w0 - h;
            let down = net.error_and_gradient(&data, None);
            net.weights[p] = w0;
            let numeric = (up - down) / (2.0 * h);
            let scale = numeric.abs().max(analytic.abs()).max(1e-3);
            assert!(
                (numeric - analytic).abs() / scale < 1e-5,
                "parameter {p}: analytic {analytic} vs finite difference {numeric}"
            );
        }
    }

    #[test]
    fn gradient_matches_finite_differences_for_the_paper_net() {
        check_gradient(&[2, 20, 2], OutputActivation::Linear);
    }

    #[test]
    fn gradient_matches_finite_differences_for_a_deep_sigmoid_net() {
        check_gradient(&[2, 5, 4, 2], OutputActivation::Sigmoid);
    }

    #[test]
    fn output_derivative_matches_finite_differences() {
        let layout = crate::net::layout(&[2, 4, 3, 2], 1.1, OutputActivation::Sigmoid).unwrap();
        let mut net = Net::new(&layout, &init(&layout));
        let x = [0.3f32, 0.8];
        let mut row = vec![0.0; layout.params()];
        for k in 0..2 {
            net.forward(&x);
            net.output_derivative(k, &mut row);
            for (p, &analytic) in row.iter().enumerate() {
                let h = 1e-6;
                let w0 = net.weights[p];
                net.weights[p] = w0 + h;
                let up = net.forward(&x)[k];
                net.weights[p] = w0 - h;
                let down = net.forward(&x)[k];
                net.weights[p] = w0;
                let numeric = (up - down) / (2.0 * h);
                let scale = numeric.abs().max(analytic.abs()).max(1e-3);
                assert!(
                    (numeric - analytic).abs() / scale < 1e-5,
                    "output {k}, parameter {p}: {analytic} vs {numeric}"
                );
            }
        }
    }
}
