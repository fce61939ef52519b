//! How a run ended, one type for every layer (the driver, a job, a command): finished with its
//! result, or paused with the rest still to run. Why a finished run ended early (the target
//! error, a gradient method's halt) is part of its result.

use std::path::PathBuf;

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome<T> {
    /// Every iteration ran, or the run ended early for a reason its result names.
    Finished(T),
    /// Paused before the end: `stop_after` iterations ran, or a stop request came to a run that
    /// saves its state.
    Paused(Pause),
}

/// Where a paused run stands.
#[derive(Clone, Debug, PartialEq)]
pub struct Pause {
    /// Iterations done.
    pub iteration: u32,
    /// The checkpoint that holds the state, when the run saves one; without one the state stays
    /// in the resident swarm, for a caller that continues it in the same process.
    pub checkpoint: Option<PathBuf>,
}

impl<T> Outcome<T> {
    /// The finished result mapped by `f`; a pause stays a pause.
    pub fn map<U>(self, f: impl FnOnce(T) -> U) -> Outcome<U> {
        match self {
            Self::Finished(t) => Outcome::Finished(f(t)),
            Self::Paused(p) => Outcome::Paused(p),
        }
    }

    /// True for a finished run.
    pub fn is_finished(&self) -> bool {
        matches!(self, Self::Finished(_))
    }
}
