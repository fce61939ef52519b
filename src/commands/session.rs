//! Where a job command runs: the backend, the results folder, who hears its progress and who
//! may stop it. The CLI builds one from its flags; the service from its warm backend, the job's
//! folder and its event stream, so both run the same code after the same validation.

use std::path::PathBuf;

use psonn::backend::Backend;
use psonn::optim::stop::StopSignal;
use psonn::optim::{Observer, Progress};

/// Hears a job's progress.
pub trait Reporter: Sync {
    /// `done` of `total` steps (iterations, cells, seeds), with the best fitness so far.
    fn progress(&self, done: u32, total: u32, best: f64);
    /// A line of news for a person watching.
    fn note(&self, line: &str);
}

/// A run driver's observer that passes only the notices on (for runs inside a job whose
/// progress is counted otherwise).
pub struct NotesOf<'a>(pub &'a dyn Reporter);

impl Observer for NotesOf<'_> {
    fn progress(&mut self, _: Progress) {}

    fn notice(&mut self, line: &str) {
        self.0.note(line);
    }
}

/// One job's surroundings.
pub struct Session<'a> {
    /// Where swarms run.
    pub backend: &'a dyn Backend,
    /// The results folder.
    pub out: PathBuf,
    /// Progress and news.
    pub reporter: &'a dyn Reporter,
    /// Raised to end the job early.
    pub stop: StopSignal,
}

/// The size of a job, checked against the service's limits before it is queued.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Workload {
    /// Particles of the largest swarm.
    pub particles: u64,
    /// Parameters per particle.
    pub params: u64,
    /// Training samples (or simulation steps) per evaluation.
    pub samples: u64,
    /// Iterations of the longest run.
    pub iterations: u64,
    /// Values per sample held for the run (inputs + outputs).
    pub columns: u64,
    /// Runs in the job (a sweep's cells; 0 counts as one).
    pub runs: u64,
    /// The whole job's work, particles × parameters × samples × iterations summed over its
    /// runs (0: one run of [`Workload::size`] × iterations).
    pub work: u64,
    /// The steps its progress will count (a training's iterations, a sweep's cells, a SCARA
    /// tune's iterations per joint); 0 where the run finds them out itself.
    pub steps: u64,
}

impl Workload {
    /// particles × parameters × samples: the work of one iteration.
    pub fn size(&self) -> u64 {
        self.particles
            .saturating_mul(self.params)
            .saturating_mul(self.samples)
    }

    /// The whole job's work (see [`Workload::work`]).
    pub fn total_work(&self) -> u64 {
        if self.work > 0 {
            self.work
        } else {
            self.size().saturating_mul(self.iterations)
        }
    }

    /// Bytes the run holds: position, velocity, personal best (f32) and fitness per particle,
    /// and the data set.
    pub fn bytes(&self) -> u64 {
        let swarm = self
            .particles
            .saturating_mul(self.params.saturating_mul(3).saturating_add(2))
            .saturating_mul(4);
        swarm.saturating_add(self.samples.saturating_mul(self.columns).saturating_mul(4))
    }
}
