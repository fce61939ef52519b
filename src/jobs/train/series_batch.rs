//! Swarm jobs of one simulation model run as one batch: a record's folds (each trains on other
//! rows), seeds (each from its own warm start) and swarm sizes, every swarm on its own problem
//! ([`Backend::start_series_batch`]: on a GPU in the same dispatches). Each result equals the
//! job's own run.

use std::time::Instant;

use super::result::Fitted;
use super::{Optimised, Prepared, TrainJob, TrainResult};
use crate::backend::{Backend, SeriesBatch, StateSpaceSimulation};
use crate::error::{ConfigError, Error};
use crate::identification::model_kind::ModelKind;
use crate::identification::simulation::{Fit, SimulationObjective};
use crate::optim::driver::{Driver, Schedule};
use psonn_fallback::ss_sim::StateSpaceLayout;

/// One job's problem, as its own run would build it.
enum Problem {
    StateSpace(StateSpaceLayout, StateSpaceSimulation),
    Narx(SimulationObjective),
}

impl TrainJob {
    /// Whether the job is a swarm on a simulation error that [`TrainJob::run_series_batch`]
    /// runs as its own run would: a plain swarm (no polish, no model selection, no checkpoint
    /// or resume) fitting a state-space model or a NARX network's free run.
    pub fn series_batchable(&self) -> bool {
        let c = &self.control;
        let controlled = c.checkpoint_dir.is_some()
            || c.resume.is_some()
            || c.stop_after.is_some()
            || c.checkpoint_every.is_some();
        let series = matches!(self.model, ModelKind::StateSpace(_))
            || self.model.has_linear_path()
            || matches!(self.fit, Fit::Simulation { .. });
        self.method.is_plain_swarm() && self.early_stopping.is_none() && !controlled && series
    }

    /// Runs [`TrainJob::series_batchable`] jobs of one model (the same flags on data of the
    /// same columns) as batches, each swarm on its own problem: on the GPU in shared
    /// dispatches. Each result equals the job's own run; the wall time is the batch's.
    pub fn run_series_batch(
        jobs: &[TrainJob],
        backend: &dyn Backend,
    ) -> Result<Vec<TrainResult>, Error> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        if !jobs.iter().all(TrainJob::series_batchable) {
            return Err(ConfigError::new(
                "method",
                "a series batch takes plain swarms on a simulation error without selection or checkpoints",
            )
            .into());
        }
        let prepared: Vec<Prepared> = jobs
            .iter()
            .map(TrainJob::prepare_series)
            .collect::<Result<_, _>>()?;
        let problems: Vec<Problem> = jobs
            .iter()
            .zip(&prepared)
            .map(|(j, p)| j.series_problem(p))
            .collect::<Result<_, _>>()?;
        let batch = match &problems[..] {
            [Problem::StateSpace(..), ..] => SeriesBatch::StateSpace(
                problems
                    .iter()
                    .filter_map(|p| match p {
                        Problem::StateSpace(_, ss) => Some(ss),
                        Problem::Narx(_) => None,
                    })
                    .collect(),
            ),
            _ => SeriesBatch::Narx(
                problems
                    .iter()
                    .filter_map(|p| match p {
                        Problem::Narx(sim) => Some(sim.problem()),
                        Problem::StateSpace(..) => None,
                    })
                    .collect(),
            ),
        };
        if batch.len() != jobs.len() {
            return Err(ConfigError::new(
                "model",
                "a series batch takes jobs of one model kind (state space or NARX)",
            )
            .into());
        }
        for (j, p) in jobs.iter().zip(&problems) {
            j.pso.validate(p.dims())?;
        }
        let params: Vec<_> = jobs.iter().map(|j| j.pso.swarm_params(j.seed)).collect();
        let start = Instant::now();
        let total = jobs.iter().map(|j| j.pso.iterations).max().unwrap_or(0);
        let driver = Driver::new(
            Schedule::every(total, Self::REPORT_EVERY),
            &jobs[0].control.stop,
        );
        let mut runs = Vec::with_capacity(jobs.len());
        let most = backend.max_batch().max(1);
        for from in (0..jobs.len()).step_by(most) {
            let to = (from + most).min(jobs.len());
            let part = match &batch {
                SeriesBatch::StateSpace(p) => SeriesBatch::StateSpace(p[from..to].to_vec()),
                SeriesBatch::Narx(p) => SeriesBatch::Narx(p[from..to].to_vec()),
            };
            let mut swarms = backend.start_series_batch(&part, &params[from..to])?;
            runs.extend(driver.run_batch(&mut *swarms, &mut |_| {})?);
        }
        let wall = start.elapsed().as_secs_f64();
        jobs.iter()
            .zip(&prepared)
            .zip(&problems)
            .zip(runs)
            .map(|(((job, prepared), problem), (history, state))| {
                let position = state.gbest_position(problem.dims());
                // The swarm's positions are offsets from the problem's warm start.
                let (weights, fitted) = match problem {
                    Problem::StateSpace(layout, ss) => (
                        ss.origin.iter().zip(position).map(|(o, x)| o + x).collect(),
                        Fitted::StateSpace(layout),
                    ),
                    Problem::Narx(sim) => (sim.weights_of(position), job.fitted()),
                };
                let trained = Optimised {
                    weights,
                    evaluations: job.pso.particles as u64 * (state.iteration as u64 + 1),
                    convergence: history,
                    halt: None,
                    notice: None,
                    kept_epoch: None,
                };
                job.result(backend, prepared, (trained, fitted), wall)
            })
            .collect()
    }

    /// The job's problem, as its own run builds it.
    fn series_problem(&self, prepared: &Prepared) -> Result<Problem, Error> {
        if let ModelKind::StateSpace(_) = self.model {
            let (layout, problem, _) = self.state_space_problem(prepared)?;
            return Ok(Problem::StateSpace(layout, problem));
        }
        self.simulation_objective(prepared)?
            .map(Problem::Narx)
            .ok_or_else(|| ConfigError::new("fit", "a series batch takes simulation fits").into())
    }
}

impl Problem {
    /// Parameters a particle.
    fn dims(&self) -> usize {
        match self {
            Self::StateSpace(layout, _) => layout.params(),
            Self::Narx(sim) => sim.problem().params(),
        }
    }
}
