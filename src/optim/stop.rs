//! A stop request from another thread (the service's cancel, a shutdown): long jobs check it
//! between chunks of work and end early, a PSO run leaving a checkpoint where it has a folder.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use crate::Error;

/// Raised once by whoever wants the job to end; shared by clones.
#[derive(Clone, Debug, Default)]
pub struct StopSignal(Arc<AtomicBool>);

impl StopSignal {
    /// A signal nobody has raised.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks every holder to stop at its next check.
    pub fn raise(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// True once raised.
    pub fn is_raised(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }

    /// `Err(Error::Stopped)` once raised.
    pub fn check(&self) -> Result<(), Error> {
        if self.is_raised() {
            Err(Error::Stopped)
        } else {
            Ok(())
        }
    }
}

/// A stop signal is run control, not part of a job's identity: any two compare equal.
impl PartialEq for StopSignal {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_raised_signal_is_seen_by_every_clone() {
        let a = StopSignal::new();
        let b = a.clone();
        assert!(b.check().is_ok());
        a.raise();
        assert!(b.is_raised());
        assert!(matches!(b.check(), Err(Error::Stopped)));
    }
}
