//! The optimisers' runs: PSO-NN through the run driver (checkpoints, resume, pauses), BP-NN
//! and LM-NN from the initial swarm's best particle.

use super::{Method, Optimised, TrainJob};
use std::path::PathBuf;

use crate::backend::{Backend, Objective, SwarmJob, SwarmState};
use crate::data::Samples;
use crate::error::Error;
use crate::identification::simulation::SimulationObjective;
use crate::net::MlpLayout;
use crate::optim::bp::Bp;
use crate::optim::checkpoint::Checkpoint;
use crate::optim::driver::{Checkpointer, Driver, Observer, Schedule};
use crate::optim::lm::Lm;
use crate::optim::outcome::Outcome;
use crate::optim::{Descent, PsoConfig};

impl TrainJob {
    /// The PSO-NN run, or the iteration where it stopped early (`stop_after`) leaving a
    /// checkpoint.
    pub(super) fn run_pso(
        &self,
        backend: &dyn Backend,
        layout: &MlpLayout,
        train: &Samples,
        simulation: Option<&SimulationObjective>,
        observer: &mut dyn Observer,
    ) -> Result<Outcome<Optimised>, Error> {
        let params = self.pso.swarm_params(self.seed);
        let fingerprint = self.fingerprint(train);
        let (resume, history) = match &self.control.resume {
            Some(dir) => {
                let c = Checkpoint::read(&dir.join(crate::optim::checkpoint::FILE), fingerprint)?;
                (Some(c.state), c.history)
            }
            None => (None, Vec::new()),
        };
        let objective = match simulation {
            Some(sim) => Objective::simulation(sim.problem()),
            None => Objective::network(layout, train),
        };
        let swarm = backend.start_swarm(SwarmJob {
            objective,
            params,
            resume,
        })?;
        let notice = swarm.notice();
        let schedule = Schedule {
            checkpoint_every: self.control.checkpoint_every,
            stop_after: self.control.stop_after,
            ..Schedule::every(self.pso.iterations, Self::REPORT_EVERY)
        };
        let mut saver = self
            .control
            .checkpoint_dir
            .clone()
            .map(|dir| CheckpointFile { dir, fingerprint });
        let driver = Driver::new(schedule, &self.control.stop);
        let checkpointer = saver.as_mut().map(|s| s as &mut dyn Checkpointer);
        let (ended, history, state) = driver.run_swarm(swarm, history, observer, checkpointer)?;
        Ok(ended.map(|()| Optimised {
            weights: state.gbest_position(layout.params()).to_vec(),
            convergence: history,
            evaluations: self.pso.particles as u64 * (state.iteration as u64 + 1),
            halt: None,
            notice,
        }))
    }

    /// BP-NN or LM-NN from the initial swarm's best particle, through the run driver.
    pub(super) fn run_descent(
        &self,
        backend: &dyn Backend,
        layout: &MlpLayout,
        train: &Samples,
        observer: &mut dyn Observer,
    ) -> Result<Optimised, Error> {
        let init = initial_best(backend, layout, train, &self.pso, self.seed)?;
        let (mut descent, epochs): (Box<dyn Descent>, u32) = match self.method {
            Method::Lm => (
                Box::new(Lm::new(layout, train, &init, &self.lm)),
                self.lm.epochs,
            ),
            _ => (
                Box::new(Bp::new(layout, train, &init, &self.bp)),
                self.bp.epochs,
            ),
        };
        let driver = Driver::new(
            Schedule::every(epochs, Self::REPORT_EVERY),
            &self.control.stop,
        );
        let (convergence, halt) = driver.run_descent(&mut *descent, observer)?;
        Ok(Optimised {
            weights: descent.weights(),
            convergence,
            evaluations: descent.evaluations(),
            halt,
            notice: None,
        })
    }
}

/// The best particle of the initial swarm of a PSO run from `seed`: the paper's protocol starts
/// BP-NN from the same initial weights as PSO-NN, so both curves start at the same E_T.
pub fn initial_best(
    backend: &dyn Backend,
    layout: &MlpLayout,
    train: &Samples,
    pso: &PsoConfig,
    seed: u64,
) -> Result<Vec<f32>, Error> {
    let mut swarm = backend.start_swarm(SwarmJob {
        objective: Objective::network(layout, train),
        params: pso.swarm_params(seed),
        resume: None,
    })?;
    Ok(swarm.state()?.gbest_position(layout.params()).to_vec())
}

/// A training's checkpoint file in its folder.
struct CheckpointFile {
    dir: PathBuf,
    fingerprint: u32,
}

impl Checkpointer for CheckpointFile {
    fn save(
        &mut self,
        mut states: Vec<SwarmState>,
        histories: &[Vec<f64>],
    ) -> Result<PathBuf, Error> {
        crate::report::output::create_dir(&self.dir)?;
        let path = self.dir.join(crate::optim::checkpoint::FILE);
        Checkpoint {
            fingerprint: self.fingerprint,
            state: states.swap_remove(0),
            history: histories.first().cloned().unwrap_or_default(),
        }
        .write(&path)?;
        Ok(path)
    }
}
