//! Swarm jobs of one model of a time series run as one batch: a record's folds (each trains on
//! other rows), seeds (each from its own warm start) and swarm sizes, every swarm on its own
//! problem (a simulation error, or a NARX network's one-step error on its own regressors;
//! [`Backend::start_series_batch`]: on a GPU in the same dispatches). Each result equals the
//! job's own run.

use std::time::Instant;

use super::result::Fitted;
use super::{Optimised, Prepared, TrainJob, TrainResult};
use crate::backend::{Backend, NarxSimulation, SeriesBatch, StateSpaceSimulation};
use crate::error::{ConfigError, Error};
use crate::identification::model_kind::ModelKind;
use crate::identification::simulation::{Fit, SimulationObjective};
use crate::net::MlpLayout;
use crate::optim::driver::{Driver, Schedule};
use psonn_fallback::ss_sim::StateSpaceLayout;

/// One job's problem, as its own run would build it.
enum Problem {
    StateSpace(StateSpaceLayout, StateSpaceSimulation),
    Narx(SimulationObjective),
    /// The network's E_T on the job's own training samples (its prepared data).
    Network(MlpLayout),
}

impl TrainJob {
    /// Whether the job is a swarm on a time series that [`TrainJob::run_series_batch`] runs as
    /// its own run would: a plain swarm (no polish, no model selection, no checkpoint or
    /// resume) fitting a state-space model, a NARX network's free run or its one-step error.
    pub fn series_batchable(&self) -> bool {
        let c = &self.control;
        let controlled = c.checkpoint_dir.is_some()
            || c.resume.is_some()
            || c.stop_after.is_some()
            || c.checkpoint_every.is_some();
        let series = matches!(self.model, ModelKind::StateSpace(_))
            || self.model.has_linear_path()
            || matches!(self.fit, Fit::Simulation { .. })
            || self.one_step_network();
        self.method.is_plain_swarm() && self.early_stopping.is_none() && !controlled && series
    }

    /// Whether the job fits a NARX network to a time series' one-step error: a network's E_T on
    /// the lagged samples, which jobs on the same data may share ([`TrainJob::run_batch`]).
    pub fn one_step_network(&self) -> bool {
        self.lags.is_some()
            && self.fit == Fit::OneStep
            && !matches!(self.model, ModelKind::StateSpace(_))
            && !self.model.has_linear_path()
    }

    /// Runs [`TrainJob::series_batchable`] jobs of one model (the same flags on data of the
    /// same columns) as batches, each swarm on its own problem: on the GPU in shared
    /// dispatches. Each result equals the job's own run; the wall time is the batch's. Jobs of
    /// one kind of problem (state space, simulation, one-step) and one network make a batch.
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
                "a series batch takes plain swarms on a time series without selection or checkpoints",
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
        let batch = match problems.first() {
            Some(Problem::StateSpace(..)) => problems
                .iter()
                .map(Problem::state_space)
                .collect::<Option<Vec<_>>>()
                .map(SeriesBatch::StateSpace),
            Some(Problem::Network(layout)) => problems
                .iter()
                .zip(&prepared)
                .map(|(p, prepared)| {
                    matches!(p, Problem::Network(l) if l == layout).then_some(&prepared.data.train)
                })
                .collect::<Option<Vec<_>>>()
                .map(|sets| SeriesBatch::Network(layout, sets)),
            _ => problems
                .iter()
                .map(Problem::narx)
                .collect::<Option<Vec<_>>>()
                .map(SeriesBatch::Narx),
        }
        .ok_or_else(|| {
            ConfigError::new(
                "model",
                "a series batch takes jobs of one model kind and fit (state space, simulation or one-step) and one network",
            )
        })?;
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
            let mut swarms =
                backend.start_series_batch(&batch.part(from..to), &params[from..to])?;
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
                    Problem::Network(_) => (position.to_vec(), job.fitted()),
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
        Ok(match self.simulation_objective(prepared)? {
            Some(sim) => Problem::Narx(sim),
            None => Problem::Network(prepared.layout.clone()),
        })
    }
}

impl Problem {
    /// Parameters a particle.
    fn dims(&self) -> usize {
        match self {
            Self::StateSpace(layout, _) => layout.params(),
            Self::Narx(sim) => sim.problem().params(),
            Self::Network(layout) => layout.params(),
        }
    }

    fn state_space(&self) -> Option<&StateSpaceSimulation> {
        match self {
            Self::StateSpace(_, ss) => Some(ss),
            Self::Narx(_) | Self::Network(_) => None,
        }
    }

    fn narx(&self) -> Option<&NarxSimulation> {
        match self {
            Self::Narx(sim) => Some(sim.problem()),
            Self::StateSpace(..) | Self::Network(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::CpuBackend;
    use clap::Parser;

    #[derive(Parser)]
    struct Flags {
        #[command(flatten)]
        train: crate::flags::TrainArgs,
    }

    /// A job of `psonn train` with `flags` on a nonlinear first-order series of 160 rows in
    /// `dir`.
    fn job(dir: &std::path::Path, flags: &[&str]) -> TrainJob {
        job_on(dir, 160, flags)
    }

    /// The same on the series' first `rows` rows.
    fn job_on(dir: &std::path::Path, rows: usize, flags: &[&str]) -> TrainJob {
        let data = dir.join(format!("series-{rows}.csv"));
        let mut csv = String::from("u,y\n");
        let mut y = 0.0f64;
        for t in 0..rows {
            let u = (t as f64 * 0.37).sin() + 0.5 * (t as f64 * 0.11).cos();
            csv.push_str(&format!("{u},{y}\n"));
            y = 0.5 * y + 0.3 * u * u;
        }
        std::fs::write(&data, csv).unwrap();
        let path = data.display().to_string();
        let common = ["train", "--data", &path, "--inputs", "u", "--outputs", "y"];
        let rest = ["--split", "halves", "--lags", "2,2", "--iterations", "25"];
        let args: Vec<&str> = [&common[..], &rest, flags].concat();
        Flags::parse_from(args).train.job().unwrap()
    }

    #[test]
    fn a_series_batch_gives_every_job_its_own_runs_result() {
        let dir = tempfile::tempdir().unwrap();
        let cpu = CpuBackend::new(2).unwrap();
        let ss = |seed: &str, particles: &str| {
            job(
                dir.path(),
                &[
                    "--model",
                    "ss",
                    "--hidden",
                    "3",
                    "--seed",
                    seed,
                    "--particles",
                    particles,
                ],
            )
        };
        let narx = |seed: &str| {
            job(
                dir.path(),
                &[
                    "--layers",
                    "4,3,1",
                    "--fit",
                    "simulation",
                    "--seed",
                    seed,
                    "--particles",
                    "9",
                ],
            )
        };
        // One-step fits on records of their own (a record's folds train on different rows).
        let one_step = |rows: usize, seed: &str| {
            job_on(
                dir.path(),
                rows,
                &["--layers", "4,3,1", "--seed", seed, "--particles", "7"],
            )
        };
        for jobs in [
            vec![ss("1", "8"), ss("2", "13")],
            vec![narx("1"), narx("2")],
            vec![one_step(160, "1"), one_step(90, "2"), one_step(131, "3")],
        ] {
            assert!(jobs.iter().all(TrainJob::series_batchable));
            let batched = TrainJob::run_series_batch(&jobs, &cpu).unwrap();
            for (j, b) in jobs.iter().zip(batched) {
                let alone = j.run(&cpu, &mut |_| {}).unwrap();
                assert_eq!(alone.model.weights, b.model.weights);
                assert_eq!(alone.convergence, b.convergence);
            }
        }
    }

    #[test]
    fn a_series_batch_refuses_gradient_fits() {
        let dir = tempfile::tempdir().unwrap();
        let cpu = CpuBackend::new(1).unwrap();
        let ss = job(dir.path(), &["--model", "ss", "--method", "lm"]);
        let narx = job(dir.path(), &["--layers", "4,3,1", "--method", "lm"]);
        for j in [ss, narx] {
            assert!(!j.series_batchable());
            assert!(TrainJob::run_series_batch(&[j.clone(), j], &cpu).is_err());
        }
    }

    #[test]
    fn a_series_batch_refuses_one_step_fits_of_different_networks() {
        let dir = tempfile::tempdir().unwrap();
        let cpu = CpuBackend::new(1).unwrap();
        let small = job(dir.path(), &["--layers", "4,3,1"]);
        let wide = job(dir.path(), &["--layers", "4,5,1"]);
        assert!(small.series_batchable() && wide.series_batchable());
        assert!(TrainJob::run_series_batch(&[small, wide], &cpu).is_err());
    }
}
