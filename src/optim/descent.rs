//! The gradient methods' side of the run driver: BP-NN and LM-NN train one network, epoch by
//! epoch, and the driver runs them like a swarm (progress, stop signal, history).

use std::fmt;

use serde::Serialize;

/// Why a gradient method stopped before its epoch limit.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Halt {
    /// E_T reached the target error.
    TargetError {
        /// The epoch it was reached in.
        epoch: u32,
    },
    /// The gradient's norm (of the mean error E_T / N) fell below the threshold: a minimum.
    SmallGradient {
        /// The epoch that found it (no step was taken).
        epoch: u32,
        /// ‖∇E_T‖ / N.
        norm: f64,
    },
    /// Levenberg–Marquardt's damping μ passed its ceiling without finding a lower E_T.
    MuCeiling {
        /// The epoch that gave up (no step was taken).
        epoch: u32,
        /// The last μ tried.
        mu: f64,
    },
    /// The held-out samples' error stopped falling (early stopping); the weights of its lowest
    /// epoch are kept.
    EarlyStop {
        /// The epoch the run stopped at.
        epoch: u32,
        /// The epoch whose weights are kept (0: the start).
        best_epoch: u32,
        /// The held-out error at that epoch (one-step E_T, or the held-out segment's simulation
        /// error on a time series).
        held_out_e_t: f64,
    },
    /// E_T became non-finite or rose far above its start; the best weights seen are kept.
    Diverged {
        /// The epoch whose E_T was refused.
        epoch: u32,
        /// That E_T (`null` in JSON when not finite).
        e_t: f64,
        /// The E_T before the first epoch.
        initial_e_t: f64,
        /// The learning rate of that epoch.
        learning_rate: f64,
        /// A learning rate to try instead (a tenth of it).
        suggested_learning_rate: f64,
    },
}

impl Halt {
    /// The epoch whose weights the run keeps when it is not the last one (early stopping).
    pub fn kept_epoch(&self) -> Option<u32> {
        match self {
            Halt::EarlyStop { best_epoch, .. } => Some(*best_epoch),
            _ => None,
        }
    }

    /// True for a run that went wrong (rather than one that converged).
    pub fn is_divergence(&self) -> bool {
        matches!(self, Halt::Diverged { .. })
    }
}

impl fmt::Display for Halt {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Halt::EarlyStop {
                epoch,
                best_epoch,
                held_out_e_t,
            } => write!(
                f,
                "stopped early at epoch {epoch}: the held-out samples' error was lowest at epoch \
                 {best_epoch} ({held_out_e_t:.4e}), whose weights are kept"
            ),
            Halt::TargetError { epoch } => write!(f, "reached the target error at epoch {epoch}"),
            Halt::SmallGradient { epoch, norm } => write!(
                f,
                "converged at epoch {epoch}: gradient norm {norm:.3e} below the threshold"
            ),
            Halt::MuCeiling { epoch, mu } => write!(
                f,
                "converged at epoch {epoch}: no lower E_T up to μ = {mu:.1e}"
            ),
            Halt::Diverged {
                epoch,
                e_t,
                initial_e_t,
                learning_rate,
                suggested_learning_rate,
            } => write!(
                f,
                "diverged at epoch {epoch}: E_T {e_t:.4e} against {initial_e_t:.4e} at the start \
                 with learning rate {learning_rate}; the best weights seen are kept; try \
                 --learning-rate {suggested_learning_rate:.3e} or --bp-step adaptive"
            ),
        }
    }
}

/// One epoch's outcome.
#[derive(Clone, Debug, PartialEq)]
pub struct Epoch {
    /// E_T after the epoch, when it produced one to record.
    pub e_t: Option<f64>,
    /// Set when the run ends here.
    pub halt: Option<Halt>,
}

impl Epoch {
    /// An epoch that ran and the run goes on.
    pub fn ran(e_t: f64) -> Self {
        Self {
            e_t: Some(e_t),
            halt: None,
        }
    }

    /// An epoch that reached `e_t`, ending the run when that is at or below `target`.
    pub fn reached(e_t: f64, target: Option<f64>, epoch: u32) -> Self {
        Self {
            e_t: Some(e_t),
            halt: target
                .filter(|&t| e_t <= t)
                .map(|_| Halt::TargetError { epoch }),
        }
    }

    /// An epoch that ends the run without a new E_T.
    pub fn halted(halt: Halt) -> Self {
        Self {
            e_t: None,
            halt: Some(halt),
        }
    }
}

/// A gradient method on one network: BP-NN or LM-NN.
pub trait Descent {
    /// E_T of the current weights (before any epoch: the initial one).
    fn error(&self) -> f64;
    /// Runs one more epoch (BP: one pass over the data; LM: one accepted step).
    fn epoch(&mut self) -> Epoch;
    /// The weights to keep (particle order): the current ones, or the best seen after a
    /// divergence.
    fn weights(&self) -> Vec<f32>;
    /// Evaluations of E_T over the whole training set so far (a Jacobian counts as one).
    fn evaluations(&self) -> u64;
}

/// E_T above this multiple of its start counts as divergence.
pub const DIVERGENCE_FACTOR: f64 = 10.0;

/// The divergence guard: `e_t` refused when non-finite or above [`DIVERGENCE_FACTOR`] × the
/// initial E_T.
pub fn diverges(e_t: f64, initial: f64) -> bool {
    !e_t.is_finite() || e_t > DIVERGENCE_FACTOR * initial
}
