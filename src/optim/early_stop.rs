//! Early stopping for the gradient methods: the last part of the training samples (in time
//! order, never the test data) is held out, the method fits the rest, and after every epoch the
//! held-out error is computed (its one-step E_T, or on a time series the simulation error of the
//! held-out segment, which a model that predicts one step well and simulates badly cannot
//! pass); when it has not improved for `patience` epochs the run stops, and the weights of the
//! epoch with the lowest held-out error are the ones kept (MATLAB's `trainlm` with a validation
//! set: `max_fail` = 6).

use serde::{Deserialize, Serialize};

use super::backprop::Net;
use super::descent::{Descent, Epoch, Halt};
use crate::data::Samples;
use crate::error::ConfigError;
use crate::net::MlpLayout;

/// How much is held out and how long a run waits for it to improve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EarlyStopping {
    /// The fraction of the training samples held out, the latest ones (`--validation-split`).
    pub fraction: f64,
    /// Epochs without a lower held-out E_T before the run stops (`--patience`).
    pub patience: u32,
}

impl EarlyStopping {
    /// The default for time series (NARX fits): the last 15 % held out (trainlm's validation
    /// ratio), 6 epochs of patience (its `max_fail`).
    pub const NARX: EarlyStopping = EarlyStopping {
        fraction: 0.15,
        patience: 6,
    };

    /// Checks every value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.fraction > 0.0 && self.fraction < 1.0) {
            return Err(ConfigError::new(
                "validation-split",
                format!(
                    "must be a fraction between 0 and 1 (0 turns early stopping off), got {}",
                    self.fraction
                ),
            ));
        }
        if self.patience == 0 {
            return Err(ConfigError::new(
                "patience",
                "must be a positive number of epochs",
            ));
        }
        Ok(())
    }

    /// `data` cut into the samples fitted and the later ones held out (at least one each).
    pub fn split(&self, data: &Samples) -> (Samples, Samples) {
        let held = ((data.len as f64 * self.fraction).ceil() as usize).clamp(1, data.len - 1);
        let fit = data.len - held;
        let part = |range: std::ops::Range<usize>| {
            let (n_in, n_out) = (data.x.len() / data.len, data.y.len() / data.len);
            Samples {
                x: data.x[range.start * n_in..range.end * n_in].to_vec(),
                y: data.y[range.start * n_out..range.end * n_out].to_vec(),
                len: range.len(),
            }
        };
        (part(0..fit), part(fit..data.len))
    }
}

/// The error of weights on the held-out samples.
pub type HeldOutError<'a> = Box<dyn Fn(&[f32]) -> f64 + 'a>;

/// The held-out samples' one-step E_T, in f64 (the gradient methods' arithmetic).
pub fn one_step_error<'a>(layout: &'a MlpLayout, held_out: &'a Samples) -> HeldOutError<'a> {
    Box::new(move |weights| Net::new(layout, weights).error_and_gradient(held_out, None))
}

/// A gradient method watched on held-out samples.
pub struct Watched<'a> {
    inner: Box<dyn Descent + 'a>,
    held_out: HeldOutError<'a>,
    patience: u32,
    epoch: u32,
    /// The lowest held-out E_T so far, its epoch and weights.
    best: (f64, u32, Vec<f32>),
    since_best: u32,
}

impl<'a> Watched<'a> {
    /// `inner` (fitting the samples not held out) watched by `held_out`.
    pub fn new(inner: Box<dyn Descent + 'a>, held_out: HeldOutError<'a>, patience: u32) -> Self {
        let weights = inner.weights();
        let start = held_out(&weights);
        Self {
            inner,
            held_out,
            patience,
            epoch: 0,
            best: (start, 0, weights),
            since_best: 0,
        }
    }

    /// The epoch whose weights are kept (0: the start) and its held-out E_T.
    pub fn kept(&self) -> (u32, f64) {
        (self.best.1, self.best.0)
    }
}

impl Descent for Watched<'_> {
    fn error(&self) -> f64 {
        self.inner.error()
    }

    fn epoch(&mut self) -> Epoch {
        let e = self.inner.epoch();
        self.epoch += 1;
        if e.e_t.is_none() {
            return e;
        }
        let weights = self.inner.weights();
        let held_out = (self.held_out)(&weights);
        // A held-out E_T that is not a number never counts as an improvement.
        if held_out < self.best.0 {
            self.best = (held_out, self.epoch, weights);
            self.since_best = 0;
        } else {
            self.since_best += 1;
        }
        if e.halt.is_none() && self.since_best >= self.patience {
            return Epoch {
                e_t: e.e_t,
                halt: Some(Halt::EarlyStop {
                    epoch: self.epoch,
                    best_epoch: self.best.1,
                    held_out_e_t: self.best.0,
                }),
            };
        }
        e
    }

    /// The weights of the epoch with the lowest held-out E_T.
    fn weights(&self) -> Vec<f32> {
        self.best.2.clone()
    }

    fn evaluations(&self) -> u64 {
        // Each held-out E_T is a fraction of an evaluation over the fitted samples: counted as
        // one per epoch.
        self.inner.evaluations() + self.epoch as u64
    }
}
