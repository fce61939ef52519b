//! The optimisers' runs: PSO-NN (and PSO–LM, its polished variant) through the run driver
//! (checkpoints, resume, pauses), BP-NN and LM-NN from the initial swarm's best particle.

use super::{Gradient, Optimised, Prepared, TrainJob};
use std::path::PathBuf;

use super::selection::Selection;
use super::swarm_run::SwarmRun;
use crate::backend::{
    Backend, HostObjective, Objective, Replacement, ResidentSwarm, StateSpaceSimulation, SwarmJob,
    SwarmState,
};
use crate::data::Samples;
use crate::error::{ConfigError, Error};
use crate::identification::simulation::Fit;
use crate::identification::simulation::SimulationObjective;
use crate::net::MlpLayout;
use crate::optim::bp::Bp;
use crate::optim::checkpoint::Checkpoint;
use crate::optim::driver::{Checkpointer, Driver, Observer, Schedule};
use crate::optim::early_stop::{one_step_error, HeldOutError, Watched};
use crate::optim::lm::Lm;
use crate::optim::lm_sim::LmSimulation;
use crate::optim::outcome::Outcome;
use crate::optim::polish::{self, PolishConfig};
use crate::optim::solver::DescentRun;
use crate::optim::{Descent, Halt, PsoConfig};

impl TrainJob {
    /// The PSO-NN run (PSO–LM's: polished every `polish.every` iterations), or where it paused
    /// (`stop_after`, a stop request) leaving a checkpoint.
    pub(super) fn run_pso(
        &self,
        backend: &dyn Backend,
        layout: &MlpLayout,
        train: &Samples,
        (simulation, state_space, selection): (
            Option<&SimulationObjective>,
            Option<&StateSpaceSimulation>,
            Option<&Selection>,
        ),
        observer: &mut dyn Observer,
    ) -> Result<Outcome<Optimised>, Error> {
        let params = self.pso.swarm_params(self.seed);
        let fingerprint = self.fingerprint(train);
        let (resume, history) = match &self.control.resume {
            Some(dir) => {
                let c = Checkpoint::read(&dir.join(crate::optim::checkpoint::FILE), fingerprint)?;
                if let Some(selection) = selection {
                    selection.resume(dir)?;
                }
                (Some(c.state), c.history)
            }
            None => (None, Vec::new()),
        };
        // What the swarm fits, and what a PSO–LM polish descends: the same objective.
        let fit = match (state_space, simulation) {
            (Some(ss), _) => SwarmFit::StateSpace(ss),
            (None, Some(sim)) => SwarmFit::Narx(sim),
            (None, None) => SwarmFit::Network(layout, train),
        };
        let (objective, dims) = match fit {
            SwarmFit::StateSpace(ss) => (Objective::state_space(ss), ss.layout.params()),
            SwarmFit::Narx(sim) => (Objective::simulation(sim.problem()), sim.problem().params()),
            SwarmFit::Network(layout, train) => {
                (Objective::network(layout, train), layout.params())
            }
        };
        let mut swarm = backend.start_swarm(SwarmJob {
            objective: objective.clone(),
            params,
            resume,
        })?;
        let notice = swarm.notice();
        let mut saver = self
            .control
            .checkpoint_dir
            .clone()
            .map(|dir| CheckpointFile {
                dir,
                fingerprint,
                selection,
            });
        let schedule = Schedule {
            checkpoint_every: self.control.checkpoint_every,
            stop_after: self.control.stop_after,
            ..Schedule::every(self.pso.iterations, Self::REPORT_EVERY)
        };
        let mut run = SwarmRun::new(self, backend, (&objective, fit), &mut *swarm, selection);
        let mut histories = vec![history];
        if histories[0].is_empty() {
            histories.clear();
        }
        let checkpointer = saver.as_mut().map(|s| s as &mut dyn Checkpointer);
        let driver = Driver::new(schedule, &self.control.stop);
        if let Outcome::Paused(pause) =
            driver.run(&mut run, &mut histories, observer, checkpointer)?
        {
            return Ok(Outcome::Paused(pause));
        }
        let polish_evaluations = run.polish_evaluations;
        let history = histories.pop().unwrap_or_default();
        let state = swarm.state()?;
        // With model selection the final global best was checked too ([`SwarmRun`]'s end), and
        // the kept one wins.
        let kept = selection.and_then(|s| s.kept());
        Ok(Outcome::Finished(Optimised {
            weights: match &kept {
                Some(k) => k.position.clone(),
                None => state.gbest_position(dims).to_vec(),
            },
            convergence: history,
            evaluations: self.pso.particles as u64 * (state.iteration as u64 + 1)
                + polish_evaluations,
            halt: None,
            notice,
            kept_epoch: kept.map(|k| k.iteration),
        }))
    }

    /// One PSO–LM polish of `swarm` ([`crate::optim::polish`]): LM from its best personal
    /// bests on the host, the polished positions evaluated by the swarm's backend (so a
    /// replacement's fitness is what the swarm itself would compute), the better ones handed
    /// back. What crosses to a device: the swarm's state out, the polished rows in. Returns the
    /// evaluations spent.
    pub(super) fn polish_swarm(
        &self,
        backend: &dyn Backend,
        objective: &Objective<'_>,
        swarm: &mut dyn ResidentSwarm,
        fit: &SwarmFit<'_>,
        cfg: &PolishConfig,
    ) -> Result<u64, Error> {
        let state = swarm.state()?;
        // A simulation fit's positions are offsets from its origin: LM descends the model's
        // parameters (origin + position) on the same simulation error, and hands back offsets.
        let (polished, evaluations) = match *fit {
            SwarmFit::Network(layout, train) => {
                polish::polish(layout, train, &state, cfg, &self.lm)
            }
            SwarmFit::Narx(sim) => {
                let dims = sim.problem().params();
                let lm_from = |position: &[f32]| {
                    let start = sim.weights_of(position);
                    Box::new(LmSimulation::new(sim.problem(), &start, &self.lm)) as Box<dyn Descent>
                };
                let origin = sim.weights_of(&vec![0.0; dims]);
                offsets_from(&origin, polish::polish_with(&state, cfg, dims, lm_from))
            }
            SwarmFit::StateSpace(ss) => {
                let lm_from = |position: &[f32]| {
                    let start: Vec<f32> =
                        ss.origin.iter().zip(position).map(|(o, x)| o + x).collect();
                    Box::new(LmSimulation::new(ss, &start, &self.lm)) as Box<dyn Descent>
                };
                let dims = ss.layout.params();
                offsets_from(&ss.origin, polish::polish_with(&state, cfg, dims, lm_from))
            }
        };
        let positions: Vec<f32> = polished.iter().flat_map(|r| r.position.clone()).collect();
        let fitness = backend.evaluate(objective, &positions)?;
        swarm.replace(&polish::improvements(&state, polished, &fitness))?;
        Ok(evaluations + fitness.len() as u64)
    }

    /// BP-NN or LM-NN from the initial swarm's best particle (LM on the simulation error from
    /// the warm start's model when given), through the run driver; with early stopping, on the
    /// training samples but the latest ones, which are held out.
    pub(super) fn run_descent(
        &self,
        backend: &dyn Backend,
        prepared: &Prepared,
        observer: &mut dyn Observer,
    ) -> Result<Optimised, Error> {
        let (layout, train) = (&prepared.layout, &prepared.data.train);
        if self.early_stopping.is_some() && train.len < 2 {
            return Err(ConfigError::new(
                "validation-split",
                format!(
                    "holding samples out needs at least 2 training samples, got {}",
                    train.len
                ),
            )
            .into());
        }
        let parts = self.early_stopping.as_ref().map(|es| es.split(train));
        let fitted = parts.as_ref().map_or(train, |(fit, _)| fit);
        // LM on the simulation error fits the training windows that are not held out, from the
        // warm start's model when there is one.
        let simulation = match self.fit {
            Fit::Simulation { horizon } if self.method.gradient() == Some(Gradient::Lm) => {
                Some(self.fitted_simulation(
                    prepared,
                    parts.as_ref().map_or(0, |(_, held)| held.len),
                    horizon,
                )?)
            }
            _ => None,
        };
        let init = match self.simulation_objective(prepared)? {
            Some(warm) if self.init_from.is_some() || self.init_from_arx => {
                warm.weights_of(&vec![0.0; layout.params()])
            }
            _ => initial_best(backend, layout, fitted, &self.pso, self.seed)?,
        };
        let (inner, epochs): (Box<dyn Descent>, u32) = match (self.method.gradient(), &simulation) {
            (Some(Gradient::Lm), Some(sim)) => (
                Box::new(LmSimulation::new(sim.problem(), &init, &self.lm)),
                self.lm.epochs,
            ),
            (Some(Gradient::Lm), None) => (
                Box::new(Lm::new(layout, fitted, &init, &self.lm)),
                self.lm.epochs,
            ),
            _ => (
                Box::new(Bp::new(layout, fitted, &init, &self.bp)),
                self.bp.epochs,
            ),
        };
        // On a time series the held-out segment is simulated; else its one-step E_T.
        let simulated = match &parts {
            Some((_, held_out)) => self.held_out_simulation(prepared, held_out.len)?,
            None => None,
        };
        let criterion: Option<HeldOutError> = match (&parts, &simulated) {
            (None, _) => None,
            (Some(_), Some(sim)) => Some(Box::new(move |w: &[f32]| {
                let mut e = [0.0f32];
                sim.problem().evaluate(w, &mut e);
                e[0] as f64
            })),
            (Some((_, held_out)), None) => Some(one_step_error(layout, held_out)),
        };
        self.descend(inner, epochs, criterion, observer)
    }

    /// Runs a gradient method through the run driver for up to `epochs` epochs; with a
    /// held-out error, stops early on it (`--patience`) and keeps its best epoch's weights.
    pub(super) fn descend<'a>(
        &self,
        inner: Box<dyn Descent + 'a>,
        epochs: u32,
        held_out: Option<HeldOutError<'a>>,
        observer: &mut dyn Observer,
    ) -> Result<Optimised, Error> {
        let driver = Driver::new(
            Schedule::every(epochs, Self::REPORT_EVERY),
            &self.control.stop,
        );
        let (Some(criterion), Some(es)) = (held_out, &self.early_stopping) else {
            let mut descent = inner;
            let (convergence, halt) = descend_with(&driver, &mut *descent, epochs, observer)?;
            return Ok(Optimised {
                weights: descent.weights(),
                convergence,
                evaluations: descent.evaluations(),
                halt,
                notice: None,
                kept_epoch: None,
            });
        };
        let mut watched = Watched::new(inner, criterion, es.patience);
        let (convergence, halt) = descend_with(&driver, &mut watched, epochs, observer)?;
        Ok(Optimised {
            weights: watched.weights(),
            convergence,
            evaluations: watched.evaluations(),
            halt,
            notice: None,
            kept_epoch: Some(watched.kept().0),
        })
    }
}

/// A gradient method through the executor: its E_T history (index 0: before the first epoch)
/// and why it stopped early, if it did.
fn descend_with(
    driver: &Driver<'_>,
    descent: &mut dyn Descent,
    epochs: u32,
    observer: &mut dyn Observer,
) -> Result<(Vec<f64>, Option<Halt>), Error> {
    let mut histories = Vec::new();
    let ended = driver.run(
        &mut DescentRun::new(descent, epochs),
        &mut histories,
        observer,
        None,
    )?;
    match ended {
        Outcome::Finished(termination) => {
            Ok((histories.pop().unwrap_or_default(), termination.halt()))
        }
        // A gradient run takes no time slice and keeps no checkpoint: a pause is a stop.
        Outcome::Paused(_) => Err(Error::Stopped),
    }
}

/// What a swarm fits and a PSO–LM polish descends: a network's static error, a NARX network's
/// simulation error, a state-space model's simulation error.
#[derive(Clone, Copy)]
pub(super) enum SwarmFit<'a> {
    Network(&'a MlpLayout, &'a Samples),
    Narx(&'a SimulationObjective),
    StateSpace(&'a StateSpaceSimulation),
}

/// Polished parameters as offsets from `origin`, the swarm's positions.
fn offsets_from(
    origin: &[f32],
    (mut polished, evaluations): (Vec<Replacement>, u64),
) -> (Vec<Replacement>, u64) {
    for r in &mut polished {
        for (x, o) in r.position.iter_mut().zip(origin) {
            *x -= o;
        }
    }
    (polished, evaluations)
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
struct CheckpointFile<'s> {
    dir: PathBuf,
    fingerprint: u32,
    /// A run with model selection saves its best so far beside the checkpoint.
    selection: Option<&'s Selection>,
}

impl Checkpointer for CheckpointFile<'_> {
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
        if let Some(selection) = self.selection {
            selection.save(&self.dir)?;
        }
        Ok(path)
    }
}
