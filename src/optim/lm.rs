//! LM-NN: Levenberg–Marquardt on E_T = ½ Σ e², the standard trainer of small networks in system
//! identification (MATLAB's `trainlm`). Each epoch forms the Jacobian J of every sample's
//! outputs by back-propagation (one row per sample and output), then tries the step
//! (JᵀJ + μI) δ = −Jᵀe: accepted when it lowers E_T (μ ← μ·[`MU_DECREASE`]), else μ ← μ·
//! [`MU_INCREASE`] and the step is tried again (Levenberg's damping with trainlm's schedule:
//! μ₀ = 10⁻³, ÷10, ×10, ceiling 10¹⁰). All in f64; JᵀJ is accumulated over blocks of samples,
//! so memory stays O(params²) on long records.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::backprop::Net;
use super::bp::{check_epochs, check_target};
use super::descent::{Descent, Epoch, Halt};
use crate::data::Samples;
use crate::error::ConfigError;
use crate::net::MlpLayout;

/// μ after an accepted step.
pub const MU_DECREASE: f64 = 0.1;
/// μ after a refused step.
pub const MU_INCREASE: f64 = 10.0;
/// Samples per block of the Jacobian.
const BLOCK: usize = 1024;

/// An LM-NN run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LmConfig {
    /// Epochs (accepted or final steps).
    pub epochs: u32,
    /// Initial damping μ.
    pub mu: f64,
    /// The run ends when μ passes this without a lower E_T.
    pub mu_max: f64,
    /// The run ends when ‖∇E_T‖ / N falls below this.
    pub min_gradient: f64,
    /// Stop once E_T is at or below this.
    pub target_error: Option<f64>,
    /// Weight decay α of LM on a simulation error: ½ α N ‖w − w₀‖² over the model's nonlinear
    /// part (N simulated steps, w₀ the start) is added to the error, so α weighs a parameter's
    /// squared move against the mean squared simulation error a step. 0: none.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub weight_decay: f64,
}

/// Whether a weight decay is off (so a run without one writes the fields it always wrote).
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for LmConfig {
    fn default() -> Self {
        Self {
            epochs: 5000,
            mu: 1e-3,
            mu_max: 1e10,
            min_gradient: 1e-7,
            target_error: None,
            weight_decay: 0.0,
        }
    }
}

/// The most parameters LM takes: JᵀJ is params² in f64 and is factorised every step.
pub const MAX_PARAMS: usize = 4096;

impl LmConfig {
    /// The defaults with `epochs` epochs.
    pub fn with_epochs(epochs: u32) -> Self {
        Self {
            epochs,
            ..Default::default()
        }
    }

    /// Checks every value; `params` is the network's size.
    pub fn validate(&self, params: usize) -> Result<(), ConfigError> {
        check_epochs(self.epochs)?;
        if params > MAX_PARAMS {
            return Err(ConfigError::new(
                "method",
                format!("LM takes models of up to {MAX_PARAMS} parameters (JᵀJ is parameters² and factorised every step); this one has {params}: use ⟨method=pso⟩ (a network: also ⟨method=bp⟩), or a smaller model"),
            ));
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.mu) {
            return Err(ConfigError::new(
                "mu",
                format!("must be a finite number > 0, got {}", self.mu),
            ));
        }
        if !positive(self.mu_max) || self.mu_max < self.mu {
            return Err(ConfigError::new(
                "mu-max",
                format!(
                    "must be finite and at least ⟨mu⟩ ({}), got {}",
                    self.mu, self.mu_max
                ),
            ));
        }
        if !(self.min_gradient.is_finite() && self.min_gradient >= 0.0) {
            return Err(ConfigError::new(
                "min-gradient",
                format!("must be a finite number ≥ 0, got {}", self.min_gradient),
            ));
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(ConfigError::new(
                "weight-decay",
                format!("must be a finite number ≥ 0, got {}", self.weight_decay),
            ));
        }
        check_target(self.target_error)
    }
}

/// Levenberg's damped search of one epoch, shared by every LM in psonn: solves
/// (JᵀJ + μI) δ = −Jᵀe by Cholesky, `trial(δ)` gives the error after the step (a failed
/// factorisation counts as a refused step), and a finite error below `current` is accepted
/// (μ ← μ·[`MU_DECREASE`]); otherwise μ ← μ·[`MU_INCREASE`] and the step is solved again.
/// Returns the accepted error, or `None` once μ passes `mu_max`; `evaluations` counts the
/// trials.
pub fn damped_step(
    (jtj, jte): (&DMatrix<f64>, &DVector<f64>),
    mu: &mut f64,
    mu_max: f64,
    current: f64,
    evaluations: &mut u64,
    mut trial: impl FnMut(&DVector<f64>) -> f64,
) -> Option<f64> {
    loop {
        let mut damped = jtj.clone();
        for i in 0..damped.nrows() {
            damped[(i, i)] += *mu;
        }
        if let Some(chol) = damped.cholesky() {
            let e = trial(&chol.solve(&(-jte)));
            *evaluations += 1;
            if e.is_finite() && e < current {
                *mu *= MU_DECREASE;
                return Some(e);
            }
        }
        *mu *= MU_INCREASE;
        if *mu > mu_max {
            return None;
        }
    }
}

/// An LM-NN run in progress.
pub struct Lm<'a> {
    net: Net<'a>,
    data: &'a Samples,
    cfg: LmConfig,
    mu: f64,
    e_t: f64,
    epoch: u32,
    evaluations: u64,
}

impl<'a> Lm<'a> {
    /// LM from `init` (particle order) on `data`.
    pub fn new(layout: &'a MlpLayout, data: &'a Samples, init: &[f32], cfg: &LmConfig) -> Self {
        let mut net = Net::new(layout, init);
        let e_t = net.error_and_gradient(data, None);
        Self {
            net,
            data,
            cfg: cfg.clone(),
            mu: cfg.mu,
            e_t,
            epoch: 0,
            evaluations: 1,
        }
    }

    /// JᵀJ and Jᵀe at the current weights, e = d − y, so that ∇E_T = Jᵀe.
    fn normal_equations(&mut self) -> (DMatrix<f64>, DVector<f64>) {
        let layout = self.net.layout();
        let (n_in, n_out, p) = (layout.inputs(), layout.outputs(), layout.params());
        let mut jtj = DMatrix::<f64>::zeros(p, p);
        let mut jte = DVector::<f64>::zeros(p);
        let mut rows = Vec::with_capacity(BLOCK * n_out * p);
        let mut residuals = Vec::with_capacity(BLOCK * n_out);
        let mut row = vec![0.0; p];
        let data = self.data;
        for start in (0..data.len).step_by(BLOCK) {
            let end = (start + BLOCK).min(data.len);
            rows.clear();
            residuals.clear();
            for s in start..end {
                let out = self.net.forward(&data.x[s * n_in..(s + 1) * n_in]);
                let e: Vec<f64> = out
                    .iter()
                    .zip(&data.y[s * n_out..(s + 1) * n_out])
                    .map(|(&d, &t)| d - t as f64)
                    .collect();
                for (k, e_k) in e.into_iter().enumerate() {
                    self.net.output_derivative(k, &mut row);
                    rows.extend_from_slice(&row);
                    residuals.push(e_k);
                }
            }
            let j = DMatrix::from_row_slice(residuals.len(), p, &rows);
            let r = DVector::from_column_slice(&residuals);
            jtj.gemm_tr(1.0, &j, &j, 1.0);
            jte.gemv_tr(1.0, &j, &r, 1.0);
        }
        (jtj, jte)
    }
}

impl Descent for Lm<'_> {
    fn error(&self) -> f64 {
        self.e_t
    }

    fn epoch(&mut self) -> Epoch {
        self.epoch += 1;
        let epoch = self.epoch;
        let (jtj, jte) = self.normal_equations();
        self.evaluations += 1;
        let norm = jte.norm() / self.data.len.max(1) as f64;
        if norm < self.cfg.min_gradient {
            return Epoch::halted(Halt::SmallGradient { epoch, norm });
        }
        let start = self.net.weights.clone();
        let (net, data) = (&mut self.net, self.data);
        let accepted = damped_step(
            (&jtj, &jte),
            &mut self.mu,
            self.cfg.mu_max,
            self.e_t,
            &mut self.evaluations,
            |delta| {
                for ((w, w0), d) in net.weights.iter_mut().zip(&start).zip(delta.iter()) {
                    *w = w0 + d;
                }
                net.error_and_gradient(data, None)
            },
        );
        match accepted {
            Some(e) => {
                self.e_t = e;
                Epoch::reached(e, self.cfg.target_error, epoch)
            }
            None => {
                self.net.weights = start;
                Epoch::halted(Halt::MuCeiling { epoch, mu: self.mu })
            }
        }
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

    fn run(
        layout: &MlpLayout,
        data: &Samples,
        init: &[f32],
        cfg: &LmConfig,
    ) -> (Vec<f32>, Vec<f64>, Option<Halt>) {
        let mut lm = Lm::new(layout, data, init, cfg);
        let mut history = vec![lm.error()];
        for _ in 0..cfg.epochs {
            let e = lm.epoch();
            history.extend(e.e_t);
            if e.halt.is_some() {
                return (lm.weights(), history, e.halt);
            }
        }
        (lm.weights(), history, None)
    }

    /// A 1-1-1 net with a linear output, y = w₂·σ(w₀x − w₁) − w₃: with the hidden unit's weights
    /// fixed by the data (one input value), the output layer is a linear least-squares problem
    /// whose answer is written down by hand.
    #[test]
    fn reaches_the_hand_computed_minimum_of_a_linear_least_squares_net() {
        let layout = crate::net::layout(&[1, 1, 1], 1.0, OutputActivation::Linear).unwrap();
        // Two samples with the same input: only the mean target is reachable, E_T = ¼ (t₁ − t₂)².
        let data = Samples {
            x: vec![0.5, 0.5],
            y: vec![0.2, 0.6],
            len: 2,
        };
        // No gradient threshold: the run ends at μ's ceiling, at the minimum to round-off.
        let cfg = LmConfig {
            min_gradient: 0.0,
            ..Default::default()
        };
        let (weights, history, halt) = run(&layout, &data, &[0.3, -0.2, 0.7, 0.1], &cfg);
        let expected = 0.25 * (0.6f32 as f64 - 0.2f32 as f64).powi(2);
        let e = *history.last().unwrap();
        assert!(
            (e - expected).abs() < 1e-12,
            "E_T {e} against {expected} ({halt:?})"
        );
        assert!(
            matches!(
                halt,
                Some(Halt::SmallGradient { .. } | Halt::MuCeiling { .. })
            ),
            "{halt:?}"
        );
        let mut net = Net::new(&layout, &weights);
        let out = net.forward(&[0.5])[0];
        assert!(
            (out - 0.4).abs() < 1e-5,
            "the output is the mean target: {out}"
        );
    }

    #[test]
    fn fits_an_exactly_representable_target_to_round_off() {
        let layout = crate::net::layout(&[2, 3, 1], 1.0, OutputActivation::Linear).unwrap();
        let teacher = [
            0.8f32, -0.5, 0.1, -0.3, 0.9, 0.2, 0.5, 0.4, -0.6, 1.2, -0.7, 0.4, 0.3,
        ];
        let x: Vec<f32> = (0..40)
            .flat_map(|i| [(i % 8) as f32 / 7.0, (i / 8) as f32 / 4.0])
            .collect();
        let mut net = Net::new(&layout, &teacher);
        let y: Vec<f32> = x.chunks(2).map(|p| net.forward(p)[0] as f32).collect();
        let data = Samples { x, y, len: 40 };
        let start: Vec<f32> = teacher.iter().map(|w| w + 0.15).collect();
        let (_, history, _) = run(
            &layout,
            &data,
            &start,
            &LmConfig {
                epochs: 200,
                ..Default::default()
            },
        );
        assert!(
            history[0] > 1e-3,
            "starts away from the teacher: {}",
            history[0]
        );
        assert!(*history.last().unwrap() < 1e-10, "{:?}", history.last());
        assert!(
            history.windows(2).all(|w| w[1] < w[0]),
            "every accepted step lowers E_T"
        );
    }

    #[test]
    fn the_target_error_ends_the_run() {
        let layout = crate::net::layout(&[1, 1, 1], 1.0, OutputActivation::Linear).unwrap();
        let data = Samples {
            x: vec![0.1, 0.9],
            y: vec![0.2, 0.6],
            len: 2,
        };
        let cfg = LmConfig {
            target_error: Some(1e-4),
            ..Default::default()
        };
        let (_, history, halt) = run(&layout, &data, &[0.3, -0.2, 0.7, 0.1], &cfg);
        assert_eq!(
            halt,
            Some(Halt::TargetError {
                epoch: history.len() as u32 - 1
            })
        );
    }

    #[test]
    fn a_network_too_large_for_the_normal_equations_is_refused() {
        let e = LmConfig::default().validate(MAX_PARAMS + 1).unwrap_err();
        assert!(e.to_string().contains("--method bp"), "{e}");
    }
}
