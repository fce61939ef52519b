//! A training's swarm as a [`Solver`]: the swarm on its backend, with PSO–LM's polish every
//! `polish.every` iterations and at the end, and model selection's check every
//! [`Selection::EVERY`] iterations and at the end, each where the iteration count reaches it.

use super::methods::SwarmFit;
use super::selection::Selection;
use super::TrainJob;
use crate::backend::{Backend, Objective, ResidentSwarm, SwarmState};
use crate::error::Error;
use crate::optim::polish::PolishConfig;
use crate::optim::{Solver, Termination};

/// The swarm of a training run and what it does besides moving.
pub(super) struct SwarmRun<'r, 'a> {
    job: &'r TrainJob,
    backend: &'r dyn Backend,
    objective: &'r Objective<'r>,
    fit: SwarmFit<'r>,
    swarm: &'r mut (dyn ResidentSwarm + 'a),
    /// Model selection on held-out data.
    selection: Option<&'r Selection>,
    /// Evaluations the polishes spent.
    pub polish_evaluations: u64,
    /// The iteration last checked by the selection, and last polished: a run resumed or paused
    /// at a boundary does each once.
    checked: Option<u32>,
    polished: Option<u32>,
}

impl<'r, 'a> SwarmRun<'r, 'a> {
    /// The run of `swarm` for `job` on `objective` (what `fit` describes), with its model
    /// selection where given; PSO–LM's polish is the job's.
    pub fn new(
        job: &'r TrainJob,
        backend: &'r dyn Backend,
        (objective, fit): (&'r Objective<'r>, SwarmFit<'r>),
        swarm: &'r mut (dyn ResidentSwarm + 'a),
        selection: Option<&'r Selection>,
    ) -> Self {
        Self {
            job,
            backend,
            objective,
            fit,
            swarm,
            selection,
            polish_evaluations: 0,
            checked: None,
            polished: None,
        }
    }

    /// PSO–LM's polish settings; `None` for a swarm alone.
    fn polish(&self) -> Option<&'r PolishConfig> {
        let job = self.job;
        job.method.polishes().then_some(&job.polish)
    }

    fn polish_now(&mut self, cfg: &PolishConfig) -> Result<(), Error> {
        self.polish_evaluations += self.job.polish_swarm(
            self.backend,
            self.objective,
            &mut *self.swarm,
            &self.fit,
            cfg,
        )?;
        Ok(())
    }
}

impl Solver for SwarmRun<'_, '_> {
    fn iteration(&self) -> u32 {
        self.swarm.iteration()
    }

    fn next_iters(&mut self, max: u32) -> Result<Vec<Vec<f64>>, Error> {
        let it = self.swarm.iteration();
        if let Some(s) = self
            .selection
            .filter(|_| it.is_multiple_of(Selection::EVERY) && self.checked != Some(it))
        {
            s.check(
                it,
                self.swarm.state()?.gbest_position(self.objective.dims()),
            );
            self.checked = Some(it);
        }
        if let Some(p) = self
            .polish()
            .filter(|p| it > 0 && it.is_multiple_of(p.every) && self.polished != Some(it))
        {
            if !self.swarm.finished() {
                self.polish_now(p)?;
            }
            self.polished = Some(it);
        }
        // Up to the next polish or selection check, whichever comes first.
        let to_polish = self.polish().map(|p| (it / p.every + 1) * p.every - it);
        let to_check = self
            .selection
            .map(|_| (it / Selection::EVERY + 1) * Selection::EVERY - it);
        let n = [Some(max), to_polish, to_check]
            .into_iter()
            .flatten()
            .min()
            .unwrap_or(max);
        Ok(vec![self.swarm.run(n)?])
    }

    fn best(&self) -> Vec<f64> {
        vec![self.swarm.gbest_fitness()]
    }

    fn terminated(&self) -> Option<Termination> {
        self.swarm.finished().then_some(Termination::Completed)
    }

    fn states(&mut self) -> Result<Vec<SwarmState>, Error> {
        Ok(vec![self.swarm.state()?])
    }

    /// The run ends with a polish of where the swarm ended (the convergence's last entry is the
    /// global best after it), then the selection's check of the final global best.
    fn end(&mut self, histories: &mut [Vec<f64>]) -> Result<(), Error> {
        if let Some(p) = self.polish() {
            self.polish_now(p)?;
            if let Some(last) = histories.first_mut().and_then(|h| h.last_mut()) {
                *last = self.swarm.gbest_fitness();
            }
        }
        if let Some(s) = self.selection {
            let state = self.swarm.state()?;
            s.check(state.iteration, state.gbest_position(self.objective.dims()));
        }
        Ok(())
    }

    fn notice(&self) -> Option<String> {
        self.swarm.notice()
    }
}
