//! BP-NN: back-propagation by the generalised delta rule (Rumelhart, Hinton & Williams 1986) with
//! momentum, batch or per-sample, on the same network and E_T as the swarm.
//!
//! Training runs in f64 with the library exp (BP is a single network on the CPU and has no GPU
//! twin); the reported errors are recomputed with the same f32 evaluator as PSO-NN's.

use serde::{Deserialize, Serialize};

use crate::data::Samples;
use crate::error::ConfigError;
use crate::net::{MlpLayout, OutputActivation};

/// When the weights change.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BpMode {
    /// Once per epoch, by the gradient of E_T over all training samples.
    Batch,
    /// After every sample, in file order (per-sample, "online" descent).
    Online,
}

impl BpMode {
    /// Parses `batch` or `online`.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        match text {
            "batch" => Ok(Self::Batch),
            "online" => Ok(Self::Online),
            other => Err(ConfigError::new(
                "bp-mode",
                format!("expected batch or online, got '{other}'"),
            )),
        }
    }
}

/// A BP-NN run. The defaults (η = 0.003, α = 0.9, batch) were chosen on the built-in data sets
/// from η ∈ {0.001, 0.002, 0.003, 0.005} with α = 0.9: the lowest final E_T on both. The gradient
/// is of the summed E_T, so the step grows with the sample count: η = 0.005 diverged on the
/// 120 training samples of the circle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BpConfig {
    /// Epochs (passes over the training set).
    pub epochs: u32,
    /// Learning rate η.
    pub learning_rate: f64,
    /// Momentum α.
    pub momentum: f64,
    /// Batch or per-sample updates.
    pub mode: BpMode,
    /// Stop once E_T is at or below this.
    pub target_error: Option<f64>,
}

impl Default for BpConfig {
    fn default() -> Self {
        Self {
            epochs: 5000,
            learning_rate: 0.003,
            momentum: 0.9,
            mode: BpMode::Batch,
            target_error: None,
        }
    }
}

impl BpConfig {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.epochs == 0 || self.epochs > crate::optim::pso::MAX_ITERATIONS {
            return Err(ConfigError::new(
                "iterations",
                format!(
                    "epochs must be 1 to {}, got {}",
                    crate::optim::pso::MAX_ITERATIONS,
                    self.epochs
                ),
            ));
        }
        if !(self.learning_rate.is_finite()
            && self.learning_rate > 0.0
            && self.learning_rate <= 10.0)
        {
            return Err(ConfigError::new(
                "learning-rate",
                format!("must be in (0, 10], got {}", self.learning_rate),
            ));
        }
        if !(self.momentum.is_finite() && (0.0..1.0).contains(&self.momentum)) {
            return Err(ConfigError::new(
                "momentum",
                format!("must be in [0, 1), got {}", self.momentum),
            ));
        }
        if let Some(t) = self.target_error {
            if !(t.is_finite() && t >= 0.0) {
                return Err(ConfigError::new(
                    "target-error",
                    format!("must be a finite number ≥ 0, got {t}"),
                ));
            }
        }
        Ok(())
    }
}

/// A network in f64 with its forward activations and gradient buffers.
pub struct Trainer<'a> {
    layout: &'a MlpLayout,
    /// Parameters in the particle order.
    pub weights: Vec<f64>,
    /// Activations per layer (layer 0 = inputs).
    acts: Vec<Vec<f64>>,
    deltas: Vec<Vec<f64>>,
}

impl<'a> Trainer<'a> {
    /// A trainer starting from `weights` (particle order).
    pub fn new(layout: &'a MlpLayout, weights: &[f32]) -> Self {
        Self {
            layout,
            weights: weights.iter().map(|&w| w as f64).collect(),
            acts: layout.layers.iter().map(|&n| vec![0.0; n]).collect(),
            deltas: layout.layers.iter().map(|&n| vec![0.0; n]).collect(),
        }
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
        let gain = self.layout.gain as f64;
        let output_sigmoid = self.sigmoid_layer(last - 1);
        let (acts, deltas) = (&self.acts[last], &mut self.deltas[last]);
        for ((delta, &d), &t) in deltas.iter_mut().zip(acts).zip(y) {
            let slope = if output_sigmoid {
                gain * d * (1.0 - d)
            } else {
                1.0
            };
            *delta = (d - t as f64) * slope;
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

/// Result of a BP-NN run.
#[derive(Clone, Debug, PartialEq)]
pub struct BpRun {
    /// Final weights, particle order.
    pub weights: Vec<f32>,
    /// E_T before training (index 0) and after each epoch.
    pub history: Vec<f64>,
}

/// Trains from `init` for `cfg.epochs` epochs; `progress(epoch, E_T)` is called now and then.
pub fn train(
    layout: &MlpLayout,
    data: &Samples,
    init: &[f32],
    cfg: &BpConfig,
    progress: &mut dyn FnMut(u32, f64),
) -> BpRun {
    let mut net = Trainer::new(layout, init);
    let dims = layout.params();
    let mut grad = vec![0.0; dims];
    let mut step = vec![0.0; dims];
    let (n_in, n_out) = (layout.inputs(), layout.outputs());
    let mut history = vec![net.error_and_gradient(data, Some(&mut grad))];
    let apply = |w: &mut [f64], step: &mut [f64], g: &[f64]| {
        for ((w, s), g) in w.iter_mut().zip(step.iter_mut()).zip(g) {
            // Generalised delta rule with momentum: Δw(t) = −η ∂E/∂w + α Δw(t−1).
            *s = -cfg.learning_rate * g + cfg.momentum * *s;
            *w += *s;
        }
    };
    for epoch in 1..=cfg.epochs {
        let e = match cfg.mode {
            BpMode::Batch => {
                apply(&mut net.weights, &mut step, &grad);
                net.error_and_gradient(data, Some(&mut grad))
            }
            BpMode::Online => {
                for s in 0..data.len {
                    grad.fill(0.0);
                    net.forward(&data.x[s * n_in..(s + 1) * n_in]);
                    net.backward(&data.y[s * n_out..(s + 1) * n_out], &mut grad);
                    apply(&mut net.weights, &mut step, &grad);
                }
                net.error_and_gradient(data, None)
            }
        };
        history.push(e);
        if epoch % 100 == 0 || epoch == cfg.epochs {
            progress(epoch, e);
        }
        if !e.is_finite() || cfg.target_error.is_some_and(|t| e <= t) {
            break;
        }
    }
    BpRun {
        weights: net.weights.iter().map(|&w| w as f32).collect(),
        history,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples() -> Samples {
        let x: Vec<f32> = (0..20)
            .flat_map(|i| [i as f32 / 20.0, (i * 7 % 20) as f32 / 20.0])
            .collect();
        let y: Vec<f32> = x
            .chunks(2)
            .flat_map(|p| [0.3 * p[0] + 0.5 * p[1], (p[0] * p[1]).sqrt()])
            .collect();
        Samples { x, y, len: 20 }
    }

    fn check_gradient(layers: &[usize], output: OutputActivation) {
        let layout = crate::net::layout(layers, 1.3, output).unwrap();
        let init: Vec<f32> = (0..layout.params())
            .map(|i| ((i * 37 % 17) as f32 / 8.5) - 1.0)
            .collect();
        let data = samples();
        let mut net = Trainer::new(&layout, &init);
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
    fn batch_descent_lowers_the_error() {
        let layout = crate::net::layout(&[2, 6, 2], 1.0, OutputActivation::Linear).unwrap();
        let init: Vec<f32> = (0..layout.params())
            .map(|i| ((i * 13 % 11) as f32 / 5.5) - 1.0)
            .collect();
        let cfg = BpConfig {
            epochs: 300,
            ..Default::default()
        };
        let run = train(&layout, &samples(), &init, &cfg, &mut |_, _| {});
        assert_eq!(run.history.len(), 301);
        assert!(
            run.history[300] < 0.2 * run.history[0],
            "{} → {}",
            run.history[0],
            run.history[300]
        );
    }

    #[test]
    fn online_descent_lowers_the_error() {
        let layout = crate::net::layout(&[2, 6, 2], 1.0, OutputActivation::Linear).unwrap();
        let init: Vec<f32> = (0..layout.params())
            .map(|i| ((i * 13 % 11) as f32 / 5.5) - 1.0)
            .collect();
        let cfg = BpConfig {
            epochs: 100,
            mode: BpMode::Online,
            learning_rate: 0.02,
            ..Default::default()
        };
        let run = train(&layout, &samples(), &init, &cfg, &mut |_, _| {});
        assert!(
            run.history[100] < 0.5 * run.history[0],
            "{} → {}",
            run.history[0],
            run.history[100]
        );
    }
}
