//! The solver seam, in argmin's shape: every optimiser psonn runs is a [`Solver`] — a swarm or a
//! batch of swarms on a backend, a training's swarm with its polish and model selection, BP-NN
//! and LM-NN epoch by epoch — and one executor, [`Driver::run`](super::driver::Driver::run),
//! advances it: the loop, the stop signal, checkpoints, time slices, progress and the history
//! are the executor's; what an iteration does, and why the run ended ([`Termination`]), are the
//! solver's.

use crate::backend::{ResidentBatch, ResidentSwarm, SwarmState};
use crate::error::{BackendError, Error};

use super::descent::{Descent, Halt};

/// One optimiser as the executor drives it.
pub trait Solver {
    /// Iterations (epochs) done; of a batch, by the run furthest along.
    fn iteration(&self) -> u32;
    /// Runs up to `max` more iterations, fewer where the solver ends or reaches a point of its
    /// own (a polish, a selection check); returns the new history entries of each run it holds
    /// (one list for a single run).
    fn next_iters(&mut self, max: u32) -> Result<Vec<Vec<f64>>, Error>;
    /// Each run's best error now: before any iteration, the history's first entry.
    fn best(&self) -> Vec<f64>;
    /// Why the solver ended; `None` while it has iterations to run.
    fn terminated(&self) -> Option<Termination>;
    /// Every run's state, for a checkpoint.
    fn states(&mut self) -> Result<Vec<SwarmState>, Error>;
    /// Called once when the solver has ended (not at a pause), with the whole histories: a
    /// last step of its own (PSO–LM's final polish, selection's last check).
    fn end(&mut self, histories: &mut [Vec<f64>]) -> Result<(), Error> {
        let _ = histories;
        Ok(())
    }
    /// A line for the user (where it runs, when not where asked).
    fn notice(&self) -> Option<String> {
        None
    }
}

/// Why a solver ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Termination {
    /// It ran to its iteration limit, or (a swarm) its global best reached the target error.
    Completed,
    /// A gradient method stopped before its epoch limit, for the reason given.
    Halted(Halt),
}

impl Termination {
    /// The gradient method's reason, if it halted.
    pub fn halt(self) -> Option<Halt> {
        match self {
            Self::Halted(h) => Some(h),
            Self::Completed => None,
        }
    }
}

/// Swarms on one objective run together on a backend ([`ResidentBatch`]).
pub struct Batch<'s, 'a>(pub &'s mut (dyn ResidentBatch + 'a));

impl Solver for Batch<'_, '_> {
    fn iteration(&self) -> u32 {
        self.0.iteration()
    }

    fn next_iters(&mut self, max: u32) -> Result<Vec<Vec<f64>>, Error> {
        Ok(self.0.run(max)?)
    }

    fn best(&self) -> Vec<f64> {
        self.0.gbest_fitness()
    }

    fn terminated(&self) -> Option<Termination> {
        self.0.finished().then_some(Termination::Completed)
    }

    fn states(&mut self) -> Result<Vec<SwarmState>, Error> {
        Ok(self.0.states()?)
    }

    fn notice(&self) -> Option<String> {
        self.0.notice()
    }
}

/// One swarm the caller keeps ([`ResidentSwarm`]).
pub struct Swarm<'s, 'a>(pub &'s mut (dyn ResidentSwarm + 'a));

impl Solver for Swarm<'_, '_> {
    fn iteration(&self) -> u32 {
        self.0.iteration()
    }

    fn next_iters(&mut self, max: u32) -> Result<Vec<Vec<f64>>, Error> {
        Ok(vec![self.0.run(max)?])
    }

    fn best(&self) -> Vec<f64> {
        vec![self.0.gbest_fitness()]
    }

    fn terminated(&self) -> Option<Termination> {
        self.0.finished().then_some(Termination::Completed)
    }

    fn states(&mut self) -> Result<Vec<SwarmState>, Error> {
        Ok(vec![self.0.state()?])
    }

    fn notice(&self) -> Option<String> {
        self.0.notice()
    }
}

/// A gradient method ([`Descent`]) for up to `epochs` epochs. Its history is E_T before the
/// first epoch and after each that produced one; its best, the lowest of them.
pub struct DescentRun<'d> {
    descent: &'d mut dyn Descent,
    epochs: u32,
    epoch: u32,
    lowest: f64,
    halt: Option<Halt>,
}

impl<'d> DescentRun<'d> {
    /// `descent` for up to `epochs` epochs.
    pub fn new(descent: &'d mut dyn Descent, epochs: u32) -> Self {
        let lowest = descent.error();
        Self {
            descent,
            epochs,
            epoch: 0,
            lowest,
            halt: None,
        }
    }
}

impl Solver for DescentRun<'_> {
    fn iteration(&self) -> u32 {
        self.epoch
    }

    fn next_iters(&mut self, max: u32) -> Result<Vec<Vec<f64>>, Error> {
        let mut entries = Vec::new();
        for _ in 0..max.min(self.epochs - self.epoch) {
            self.epoch += 1;
            let e = self.descent.epoch();
            if let Some(e_t) = e.e_t {
                self.lowest = self.lowest.min(e_t);
                entries.push(e_t);
            }
            if e.halt.is_some() {
                self.halt = e.halt;
                break;
            }
        }
        Ok(vec![entries])
    }

    fn best(&self) -> Vec<f64> {
        vec![self.lowest]
    }

    fn terminated(&self) -> Option<Termination> {
        match &self.halt {
            Some(h) => Some(Termination::Halted(h.clone())),
            None => (self.epoch >= self.epochs).then_some(Termination::Completed),
        }
    }

    fn states(&mut self) -> Result<Vec<SwarmState>, Error> {
        // A gradient run has no checkpoint: it is short, and a rerun repeats it (validation
        // refuses --checkpoint-every, --resume and --stop-after for it).
        Err(BackendError::Internal("a gradient method keeps no swarm state".into()).into())
    }
}
