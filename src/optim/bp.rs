//! BP-NN: back-propagation by the generalised delta rule (Rumelhart, Hinton & Williams 1986) with
//! momentum, batch or per-sample, on the same network and E_T as the swarm.
//!
//! The step follows the gradient of the *mean* error E_T / N, so a learning rate means the same
//! on 60 samples as on 90,000 (a per-sample step is an unbiased estimate of the same gradient).
//! The adaptive step is Battiti's "bold driver" (Battiti 1989, *Accelerated backpropagation
//! learning: two optimization methods*): after an epoch that lowered E_T the rate grows by
//! [`BOLD_GROWTH`]; an epoch that raised it is undone, the momentum cleared and the rate halved.
//! A fixed step runs under the divergence guard ([`super::descent::diverges`]).

use serde::{Deserialize, Serialize};

use super::backprop::Net;
use super::descent::{diverges, Descent, Epoch, Halt};
use crate::data::Samples;
use crate::error::ConfigError;
use crate::net::MlpLayout;

/// When the weights change.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BpMode {
    /// Once per epoch, by the gradient of E_T / N over all training samples.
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

/// How the learning rate moves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BpStep {
    /// The bold driver: the rate grows after a better epoch, halves after a worse one (undone).
    #[default]
    Adaptive,
    /// The learning rate stays as given (the paper's generalised delta rule).
    Fixed,
}

impl BpStep {
    /// Parses `adaptive` or `fixed`.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        match text {
            "adaptive" => Ok(Self::Adaptive),
            "fixed" => Ok(Self::Fixed),
            other => Err(ConfigError::new(
                "bp-step",
                format!("expected adaptive or fixed, got '{other}'"),
            )),
        }
    }
}

/// The bold driver's growth of the rate after an epoch that lowered E_T (Battiti's ρ).
pub const BOLD_GROWTH: f64 = 1.01;
/// The bold driver's cut of the rate after an epoch that raised E_T (Battiti's σ).
pub const BOLD_CUT: f64 = 0.5;

/// A BP-NN run. The defaults (η = 0.5 on the mean-error scale, α = 0.9, batch, adaptive) reach a
/// lower E_T than a fixed rate on the built-in data sets and converge on every record in
/// `data/sysid/` (see docs/baselines.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BpConfig {
    /// Epochs (passes over the training set).
    pub epochs: u32,
    /// Learning rate η on the gradient of E_T / N (the adaptive step's starting rate).
    pub learning_rate: f64,
    /// Momentum α.
    pub momentum: f64,
    /// Batch or per-sample updates.
    pub mode: BpMode,
    /// Adaptive (bold driver) or fixed rate.
    #[serde(default)]
    pub step: BpStep,
    /// Stop once E_T is at or below this.
    pub target_error: Option<f64>,
}

impl Default for BpConfig {
    fn default() -> Self {
        Self {
            epochs: 5000,
            learning_rate: DEFAULT_LEARNING_RATE,
            momentum: 0.9,
            mode: BpMode::Batch,
            step: BpStep::Adaptive,
            target_error: None,
        }
    }
}

/// The default learning rate η (mean-error scale).
pub const DEFAULT_LEARNING_RATE: f64 = 0.3;

impl BpConfig {
    /// The defaults with `epochs` epochs.
    pub fn with_epochs(epochs: u32) -> Self {
        Self {
            epochs,
            ..Default::default()
        }
    }

    /// Checks every value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_epochs(self.epochs)?;
        if !(self.learning_rate.is_finite()
            && self.learning_rate > 0.0
            && self.learning_rate <= 1000.0)
        {
            return Err(ConfigError::new(
                "learning-rate",
                format!("must be in (0, 1000], got {}", self.learning_rate),
            ));
        }
        if !(self.momentum.is_finite() && (0.0..1.0).contains(&self.momentum)) {
            return Err(ConfigError::new(
                "momentum",
                format!("must be in [0, 1), got {}", self.momentum),
            ));
        }
        check_target(self.target_error)
    }
}

/// A gradient method's epoch limit is 1 to the swarm's iteration limit (`--iterations`).
pub fn check_epochs(epochs: u32) -> Result<(), ConfigError> {
    let most = crate::optim::pso::MAX_ITERATIONS;
    if epochs == 0 || epochs > most {
        return Err(ConfigError::new(
            "iterations",
            format!("epochs must be 1 to {most}, got {epochs}"),
        ));
    }
    Ok(())
}

/// A target error is finite and ≥ 0.
pub fn check_target(target: Option<f64>) -> Result<(), ConfigError> {
    match target {
        Some(t) if !(t.is_finite() && t >= 0.0) => Err(ConfigError::new(
            "target-error",
            format!("must be a finite number ≥ 0, got {t}"),
        )),
        _ => Ok(()),
    }
}

/// A BP-NN run in progress.
pub struct Bp<'a> {
    net: Net<'a>,
    data: &'a Samples,
    cfg: BpConfig,
    /// ∂E_T/∂w at the current weights (batch mode).
    grad: Vec<f64>,
    /// The gradient an epoch produces, kept once the epoch is.
    next: Vec<f64>,
    /// The last weight change (momentum).
    velocity: Vec<f64>,
    /// The weights before this epoch (adaptive step: an epoch that raised E_T is undone), or the
    /// best ones seen (fixed step: a divergence keeps them).
    kept: Vec<f64>,
    /// E_T of the best weights seen (fixed step).
    best: f64,
    rate: f64,
    e_t: f64,
    initial: f64,
    epoch: u32,
    evaluations: u64,
}

impl<'a> Bp<'a> {
    /// BP from `init` (particle order) on `data`.
    pub fn new(layout: &'a MlpLayout, data: &'a Samples, init: &[f32], cfg: &BpConfig) -> Self {
        let mut net = Net::new(layout, init);
        let mut grad = vec![0.0; layout.params()];
        let e_t = net.error_and_gradient(data, Some(&mut grad));
        Self {
            kept: net.weights.clone(),
            best: e_t,
            net,
            data,
            cfg: cfg.clone(),
            velocity: vec![0.0; grad.len()],
            next: vec![0.0; grad.len()],
            grad,
            rate: cfg.learning_rate,
            e_t,
            initial: e_t,
            epoch: 0,
            evaluations: 1,
        }
    }

    /// Generalised delta rule with momentum: Δw(t) = −η ∂(E/N)/∂w + α Δw(t−1).
    fn apply(&mut self, grad: &[f64], scale: f64) {
        let (eta, alpha) = (self.rate * scale, self.cfg.momentum);
        for ((w, v), g) in self
            .net
            .weights
            .iter_mut()
            .zip(&mut self.velocity)
            .zip(grad)
        {
            *v = -eta * g + alpha * *v;
            *w += *v;
        }
    }

    /// One epoch of weight changes; returns E_T after it (and, batch, its gradient in `next`).
    fn pass(&mut self, next: &mut [f64]) -> f64 {
        let data = self.data;
        let n = data.len.max(1) as f64;
        self.evaluations += 1;
        match self.cfg.mode {
            BpMode::Batch => {
                let grad = std::mem::take(&mut self.grad);
                self.apply(&grad, 1.0 / n);
                self.grad = grad;
                self.net.error_and_gradient(data, Some(next))
            }
            BpMode::Online => {
                let (n_in, n_out) = (self.net.layout().inputs(), self.net.layout().outputs());
                for s in 0..data.len {
                    next.fill(0.0);
                    self.net.forward(&data.x[s * n_in..(s + 1) * n_in]);
                    self.net.backward(&data.y[s * n_out..(s + 1) * n_out], next);
                    self.apply(next, 1.0);
                }
                self.net.error_and_gradient(data, None)
            }
        }
    }
}

impl Descent for Bp<'_> {
    fn error(&self) -> f64 {
        self.e_t
    }

    fn epoch(&mut self) -> Epoch {
        self.epoch += 1;
        let adaptive = self.cfg.step == BpStep::Adaptive;
        if adaptive {
            self.kept.copy_from_slice(&self.net.weights);
        }
        let mut next = std::mem::take(&mut self.next);
        let e = self.pass(&mut next);
        self.next = next;
        let worse = e.is_nan() || e > self.e_t;
        match self.cfg.step {
            BpStep::Adaptive if worse => {
                // Undo the epoch, forget the momentum, halve the rate.
                self.net.weights.copy_from_slice(&self.kept);
                self.velocity.fill(0.0);
                self.rate *= BOLD_CUT;
                return Epoch::ran(self.e_t);
            }
            BpStep::Adaptive => self.rate *= BOLD_GROWTH,
            BpStep::Fixed if diverges(e, self.initial) => {
                self.net.weights.copy_from_slice(&self.kept);
                return Epoch::halted(Halt::Diverged {
                    epoch: self.epoch,
                    e_t: e,
                    initial_e_t: self.initial,
                    learning_rate: self.rate,
                    suggested_learning_rate: self.rate / 10.0,
                });
            }
            BpStep::Fixed => {
                if e < self.best {
                    self.best = e;
                    self.kept.copy_from_slice(&self.net.weights);
                }
            }
        }
        self.e_t = e;
        std::mem::swap(&mut self.grad, &mut self.next);
        Epoch::reached(e, self.cfg.target_error, self.epoch)
    }

    fn weights(&self) -> Vec<f32> {
        self.net.weights_f32()
    }

    fn evaluations(&self) -> u64 {
        self.evaluations
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::net::OutputActivation;
    use crate::optim::backprop::tests::samples;

    fn init(layout: &MlpLayout) -> Vec<f32> {
        (0..layout.params())
            .map(|i| ((i * 13 % 11) as f32 / 5.5) - 1.0)
            .collect()
    }

    fn run(cfg: &BpConfig) -> (Vec<f64>, Option<Halt>) {
        let layout = crate::net::layout(&[2, 6, 2], 1.0, OutputActivation::Linear).unwrap();
        let data = samples();
        let mut bp = Bp::new(&layout, &data, &init(&layout), cfg);
        let mut history = vec![bp.error()];
        for _ in 0..cfg.epochs {
            let e = bp.epoch();
            history.extend(e.e_t);
            if e.halt.is_some() {
                return (history, e.halt);
            }
        }
        (history, None)
    }

    #[test]
    fn batch_descent_lowers_the_error() {
        for step in [BpStep::Adaptive, BpStep::Fixed] {
            let (h, halt) = run(&BpConfig {
                epochs: 300,
                step,
                ..Default::default()
            });
            assert_eq!((h.len(), halt), (301, None));
            assert!(h[300] < 0.2 * h[0], "{step:?}: {} → {}", h[0], h[300]);
        }
    }

    #[test]
    fn online_descent_lowers_the_error() {
        let (h, _) = run(&BpConfig {
            epochs: 100,
            mode: BpMode::Online,
            learning_rate: 0.05,
            ..Default::default()
        });
        assert!(h[100] < 0.5 * h[0], "{} → {}", h[0], h[100]);
    }

    #[test]
    fn the_adaptive_step_never_raises_the_error() {
        let (h, halt) = run(&BpConfig {
            epochs: 200,
            learning_rate: 50.0,
            ..Default::default()
        });
        assert_eq!(halt, None);
        assert!(h.windows(2).all(|w| w[1] <= w[0]), "{h:?}");
        assert!(h[200] < h[0]);
    }

    #[test]
    fn a_fixed_rate_far_too_large_is_stopped_as_divergence_keeping_the_best_weights() {
        let (h, halt) = run(&BpConfig {
            epochs: 200,
            learning_rate: 200.0,
            step: BpStep::Fixed,
            ..Default::default()
        });
        let Some(Halt::Diverged {
            epoch,
            learning_rate,
            suggested_learning_rate,
            ..
        }) = halt
        else {
            panic!("expected divergence, got {halt:?} after {h:?}");
        };
        assert_eq!(
            h.len() as u32,
            epoch,
            "every epoch before the refused one is recorded"
        );
        assert_eq!((learning_rate, suggested_learning_rate), (200.0, 20.0));
    }

    #[test]
    fn the_weights_after_a_divergence_are_the_best_seen() {
        let layout = crate::net::layout(&[2, 6, 2], 1.0, OutputActivation::Linear).unwrap();
        let data = samples();
        let cfg = BpConfig {
            learning_rate: 200.0,
            step: BpStep::Fixed,
            ..Default::default()
        };
        let mut bp = Bp::new(&layout, &data, &init(&layout), &cfg);
        let mut best = bp.error();
        while let Epoch { e_t, halt: None } = bp.epoch() {
            best = best.min(e_t.unwrap());
        }
        let mut net = Net::new(&layout, &bp.weights());
        let kept = net.error_and_gradient(&data, None);
        assert!((kept - best).abs() <= 1e-6 * best, "{kept} vs {best}");
    }

    #[test]
    fn the_target_error_ends_the_run() {
        let (h, halt) = run(&BpConfig {
            epochs: 5000,
            target_error: Some(0.05),
            ..Default::default()
        });
        assert_eq!(
            halt,
            Some(Halt::TargetError {
                epoch: h.len() as u32 - 1
            })
        );
        assert!(*h.last().unwrap() <= 0.05);
    }
}
