//! Model selection for a swarm's fit (`--model ss --validation-split F`): the latest training
//! rows are held out of the windows the swarm fits, and every [`Selection::EVERY`] iterations
//! the global best is simulated over them (one window from their first row, its state encoded
//! from the measured samples before it); the run keeps the global best whose held-out error was
//! lowest, not the last one. The test rows never decide.
//!
//! The held-out error is the CPU twin's, whatever the backend, so the choice is the same on
//! every backend and thread count; the best so far is saved beside each checkpoint
//! (`selection.json`), so a resumed run keeps the same model as an uninterrupted one.

use std::cell::RefCell;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::backend::{HostObjective, StateSpaceSimulation};
use crate::error::{DataError, Error};
use crate::report::output::{json, write_atomic};

/// The sidecar of a checkpoint that holds the best model so far.
pub const FILE: &str = "selection.json";

/// The global best with the lowest held-out error so far.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Kept {
    /// The iteration whose global best it is.
    pub iteration: u32,
    /// Its held-out error (½ Σ e², normalised scale).
    pub error: f32,
    /// Its position (the swarm's offsets from the problem's origin).
    pub position: Vec<f32>,
}

/// A run's model selection: the held-out rows' problem and the best so far.
pub struct Selection {
    held_out: StateSpaceSimulation,
    kept: RefCell<Option<Kept>>,
}

impl Selection {
    /// Iterations between two checks (the run driver's chunk, so a check costs no extra pause).
    pub const EVERY: u32 = 50;

    /// A selection on `held_out` (the held-out rows, the fitted problem's origin), from nothing.
    pub fn new(held_out: StateSpaceSimulation) -> Self {
        Self {
            held_out,
            kept: RefCell::new(None),
        }
    }

    /// Picks up the best so far of the checkpoint in `dir` (nothing kept yet when the file is
    /// absent: a checkpoint written before the first check).
    pub fn resume(&self, dir: &Path) -> Result<(), Error> {
        let path = dir.join(FILE);
        if !path.exists() {
            return Ok(());
        }
        let bad = |message: String| DataError::Whole {
            path: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(&path).map_err(|e| bad(e.to_string()))?;
        let kept: Kept = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        if kept.position.len() != self.held_out.dims() {
            return Err(bad(format!(
                "{} parameters for a {}-parameter model",
                kept.position.len(),
                self.held_out.dims()
            ))
            .into());
        }
        *self.kept.borrow_mut() = Some(kept);
        Ok(())
    }

    /// Scores the global best `position` of `iteration` on the held-out rows and keeps it when
    /// it is the best so far (a tie keeps the earlier one).
    pub fn check(&self, iteration: u32, position: &[f32]) {
        let mut error = [0.0f32];
        self.held_out.evaluate(position, &mut error);
        let mut kept = self.kept.borrow_mut();
        if kept.as_ref().is_none_or(|k| error[0] < k.error) {
            *kept = Some(Kept {
                iteration,
                error: error[0],
                position: position.to_vec(),
            });
        }
    }

    /// The best so far.
    pub fn kept(&self) -> Option<Kept> {
        self.kept.borrow().clone()
    }

    /// Writes the best so far beside a checkpoint in `dir`.
    pub fn save(&self, dir: &Path) -> Result<(), Error> {
        match &*self.kept.borrow() {
            Some(kept) => write_atomic(&dir.join(FILE), json(kept)?.as_bytes()),
            None => Ok(()),
        }
    }
}
