//! The run driver, the executor of the solver seam ([`crate::optim::solver`]): every optimiser
//! in psonn runs through [`Driver::run`], whatever its objective or backend (a training's swarm
//! with its polish and model selection, a sweep's batch of cells, both tunes, the controller, a
//! service job, BP-NN and LM-NN).
//! The driver owns the iteration loop, the stop signal, the checkpoint cadence, progress and
//! the history; the caller configures it with a [`Schedule`] and gets back each swarm's
//! global-best history and how the run ended.

use std::time::Instant;

use std::path::PathBuf;

use crate::backend::{ResidentBatch, ResidentSwarm, SwarmState};
use crate::error::Error;
use crate::optim::outcome::{Outcome, Pause};
use crate::optim::solver::{Batch, Solver, Swarm, Termination};
use crate::optim::stop::StopSignal;

/// Where a run stands, for a progress bar or an event stream.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Iterations (epochs) done.
    pub iteration: u32,
    /// The iteration limit.
    pub total: u32,
    /// Best fitness so far (of the first swarm of a batch).
    pub best: f64,
}

/// Who watches a run: progress after every chunk of iterations, and one-line notices.
pub trait Observer {
    /// Called when the run starts and after every chunk of iterations.
    fn progress(&mut self, progress: Progress);
    /// A line for the user (where a swarm runs, when not where asked).
    fn notice(&mut self, line: &str) {
        let _ = line;
    }
}

/// A closure is an observer of progress that drops notices.
impl<F: FnMut(Progress)> Observer for F {
    fn progress(&mut self, progress: Progress) {
        self(progress)
    }
}

/// Keeps a run's state where it can be resumed from.
pub trait Checkpointer {
    /// Saves every swarm's state and history (a checkpointed run is one swarm); returns where.
    fn save(&mut self, states: Vec<SwarmState>, histories: &[Vec<f64>]) -> Result<PathBuf, Error>;
}

/// How a run is cut into chunks, and when it saves and pauses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    /// The iteration limit, for progress.
    pub total: u32,
    /// Iterations per backend call without `min_call_seconds` (a gradient method's epochs per
    /// report): how often progress is reported and the stop signal seen.
    pub report_every: u32,
    /// With a checkpointer: save every this many iterations.
    pub checkpoint_every: Option<u32>,
    /// With a checkpointer: save and pause after this many more iterations (a time slice).
    pub stop_after: Option<u32>,
    /// Calls timed instead: the first is one iteration, and each next one doubles while calls
    /// take less than this many seconds. A fast swarm then starts its workers a few times a
    /// run, progress still comes about this often, and a swarm whose one iteration takes
    /// seconds (hundreds of thousands of particles) still sees a stop request after the
    /// iteration it is in, not after a fixed count of them.
    pub min_call_seconds: Option<f64>,
}

/// The shortest swarm call a [`Schedule::every`] keeps before lengthening the next one: progress
/// about every 50–100 ms.
pub const MIN_CALL_SECONDS: f64 = 0.05;

impl Schedule {
    /// Calls timed by [`MIN_CALL_SECONDS`] up to `total` (`report_every` for a gradient
    /// method's epochs), no checkpoints.
    pub fn every(total: u32, report_every: u32) -> Self {
        Self {
            total,
            report_every: report_every.max(1),
            checkpoint_every: None,
            stop_after: None,
            min_call_seconds: Some(MIN_CALL_SECONDS),
        }
    }
}

/// Where `solver` stands: its iteration and its (first run's) best so far.
fn progress(solver: &dyn Solver, total: u32) -> Progress {
    Progress {
        iteration: solver.iteration(),
        total,
        best: solver.best().first().copied().unwrap_or(f64::NAN),
    }
}

/// The executor: drives a [`Solver`] to the end of its schedule.
pub struct Driver<'s> {
    schedule: Schedule,
    stop: &'s StopSignal,
}

impl<'s> Driver<'s> {
    /// A driver of `schedule` that ends early when `stop` is raised.
    pub fn new(schedule: Schedule, stop: &'s StopSignal) -> Self {
        Self { schedule, stop }
    }

    /// Runs one swarm to the end (or a pause): how it ended, its history (index 0: the
    /// initial global best) and final state.
    pub fn run_swarm<'a>(
        &self,
        mut swarm: Box<dyn ResidentSwarm + 'a>,
        observer: &mut dyn Observer,
        checkpointer: Option<&mut dyn Checkpointer>,
    ) -> Result<(Outcome<Termination>, Vec<f64>, SwarmState), Error> {
        let mut histories = Vec::new();
        let outcome = self.run(
            &mut Swarm(&mut *swarm),
            &mut histories,
            observer,
            checkpointer,
        )?;
        let state = swarm.state()?;
        Ok((outcome, histories.pop().unwrap_or_default(), state))
    }

    /// Runs a batch of swarms to the end: each one's history (index 0: the initial global best)
    /// and final state.
    pub fn run_batch(
        &self,
        batch: &mut dyn ResidentBatch,
        observer: &mut dyn Observer,
    ) -> Result<Vec<(Vec<f64>, SwarmState)>, Error> {
        let mut histories = Vec::new();
        self.run(&mut Batch(batch), &mut histories, observer, None)?;
        Ok(histories.into_iter().zip(batch.states()?).collect())
    }

    /// The loop, for every solver: `histories` continues resumed runs (empty: each starts
    /// with the solver's best now). A raised stop saves and pauses where there is a
    /// checkpointer, else ends the run with [`Error::Stopped`]; `stop_after` pauses (saving
    /// first where there is a checkpointer), and the caller may work on the solver's runs
    /// (replace particles) and call again; `checkpoint_every` applies with a checkpointer only.
    /// A solver that ends gets its [`Solver::end`] and the run is finished with its
    /// [`Termination`].
    pub fn run(
        &self,
        solver: &mut dyn Solver,
        histories: &mut Vec<Vec<f64>>,
        observer: &mut dyn Observer,
        mut checkpointer: Option<&mut dyn Checkpointer>,
    ) -> Result<Outcome<Termination>, Error> {
        if let Some(line) = solver.notice() {
            observer.notice(&line);
        }
        if histories.is_empty() {
            *histories = solver.best().into_iter().map(|f| vec![f]).collect();
        }
        let s = &self.schedule;
        // Where the run starts, before the first (possibly long) call: a watcher sees the total
        // at once.
        observer.progress(progress(solver, s.total));
        let saving = checkpointer.is_some();
        let every = s.checkpoint_every.or(s.stop_after).filter(|_| saving);
        let stop_at = s.stop_after.map(|n| solver.iteration().saturating_add(n));
        let mut call = match s.min_call_seconds {
            Some(_) => 1,
            None => s.report_every.max(1),
        };
        while solver.terminated().is_none() {
            let it = solver.iteration();
            let requested = self.stop.is_raised();
            if requested || stop_at.is_some_and(|at| it >= at) {
                let checkpoint = match checkpointer.as_deref_mut() {
                    Some(c) => Some(c.save(solver.states()?, histories)?),
                    None if requested => return Err(Error::Stopped),
                    None => None,
                };
                return Ok(Outcome::Paused(Pause {
                    iteration: it,
                    checkpoint,
                }));
            }
            let mut step = call;
            if let Some(e) = every {
                step = step.min(e - it % e);
            }
            if let Some(at) = stop_at {
                step = step.min(at - it);
            }
            let began = Instant::now();
            let chunks = solver.next_iters(step)?;
            if solver.iteration() == it && chunks.iter().all(|c| c.is_empty()) {
                break;
            }
            if s.min_call_seconds
                .is_some_and(|t| began.elapsed().as_secs_f64() < t)
            {
                call = call.saturating_mul(2);
            }
            for (h, c) in histories.iter_mut().zip(chunks) {
                h.extend(c);
            }
            if let (Some(e), Some(c)) = (every, checkpointer.as_deref_mut()) {
                if solver.iteration().is_multiple_of(e) {
                    c.save(solver.states()?, histories)?;
                }
            }
            observer.progress(progress(solver, s.total));
        }
        solver.end(histories)?;
        Ok(Outcome::Finished(
            solver.terminated().unwrap_or(Termination::Completed),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::CpuBackend;
    use crate::backend::{Backend, HostObjective, Objective, SwarmJob};
    use crate::optim::PsoConfig;

    /// Σ x²: a host objective with its minimum at the origin.
    struct Sphere;

    impl HostObjective for Sphere {
        fn dims(&self) -> usize {
            4
        }

        fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
            for (x, f) in positions.chunks_exact(4).zip(fitness) {
                *f = x.iter().map(|v| v * v).sum();
            }
        }
    }

    fn swarm<'a>(backend: &'a CpuBackend, iterations: u32) -> Box<dyn ResidentSwarm + 'a> {
        let cfg = PsoConfig {
            particles: 12,
            iterations,
            ..Default::default()
        };
        backend
            .start_swarm(SwarmJob {
                objective: Objective::Host {
                    name: "the sphere",
                    objective: &Sphere,
                },
                params: cfg.swarm_params(3),
                resume: None,
            })
            .unwrap()
    }

    /// Keeps every save: the iteration and the history's length.
    #[derive(Default)]
    struct Saves(Vec<(u32, usize)>);

    impl Checkpointer for Saves {
        fn save(
            &mut self,
            states: Vec<SwarmState>,
            histories: &[Vec<f64>],
        ) -> Result<PathBuf, Error> {
            self.0.push((states[0].iteration, histories[0].len()));
            Ok(PathBuf::from("saved"))
        }
    }

    fn paused(iteration: u32, checkpoint: Option<&str>) -> Outcome<Termination> {
        Outcome::Paused(Pause {
            iteration,
            checkpoint: checkpoint.map(PathBuf::from),
        })
    }

    #[test]
    fn stop_after_without_a_checkpointer_pauses_and_the_kept_swarm_runs_on_unchanged() {
        let cpu = CpuBackend::new(1).unwrap();
        let stop = StopSignal::new();
        let schedule = Schedule {
            stop_after: Some(12),
            ..Schedule::every(40, 5)
        };
        let driver = Driver::new(schedule, &stop);
        let mut kept = swarm(&cpu, 40);
        let mut histories = Vec::new();
        let mut outcomes = Vec::new();
        for _ in 0..4 {
            outcomes.push(
                driver
                    .run(&mut Swarm(&mut *kept), &mut histories, &mut |_| {}, None)
                    .unwrap(),
            );
        }
        let history = histories.pop().unwrap();
        let paused_at: Vec<_> = [12, 24, 36].map(|i| paused(i, None)).into();
        assert_eq!(outcomes[..3], paused_at[..]);
        assert_eq!(outcomes[3], Outcome::Finished(Termination::Completed));
        let whole = Driver::new(Schedule::every(40, 5), &stop)
            .run_swarm(swarm(&cpu, 40), &mut |_| {}, None)
            .unwrap();
        assert_eq!(history, whole.1);
        assert_eq!(kept.state().unwrap(), whole.2);
    }

    #[test]
    fn a_run_reports_progress_at_its_start_and_after_every_call_and_keeps_the_whole_history() {
        let cpu = CpuBackend::new(1).unwrap();
        let stop = StopSignal::new();
        let mut seen = Vec::new();
        let cadence = Schedule {
            min_call_seconds: None,
            ..Schedule::every(25, 10)
        };
        let (ended, history, state) = Driver::new(cadence, &stop)
            .run_swarm(
                swarm(&cpu, 25),
                &mut |p: Progress| seen.push(p.iteration),
                None,
            )
            .unwrap();
        assert_eq!(ended, Outcome::Finished(Termination::Completed));
        assert_eq!(seen, [0, 10, 20, 25]);
        assert_eq!(history.len(), 26, "the initial best and one per iteration");
        assert_eq!(state.iteration, 25);
        assert!(history.windows(2).all(|w| w[1] <= w[0]));
    }

    #[test]
    fn chunking_does_not_change_the_run() {
        let cpu = CpuBackend::new(1).unwrap();
        let stop = StopSignal::new();
        let run = |every| {
            Driver::new(Schedule::every(40, every), &stop)
                .run_swarm(swarm(&cpu, 40), &mut |_| {}, None)
                .unwrap()
        };
        let (a, b) = (run(7), run(40));
        assert_eq!(a.1, b.1);
        assert_eq!(a.2, b.2);
    }

    #[test]
    fn a_raised_stop_without_a_checkpointer_ends_the_run_with_stopped() {
        let cpu = CpuBackend::new(1).unwrap();
        let stop = StopSignal::new();
        stop.raise();
        let r = Driver::new(Schedule::every(30, 10), &stop).run_swarm(
            swarm(&cpu, 30),
            &mut |_| {},
            None,
        );
        assert!(matches!(r, Err(Error::Stopped)));
    }

    #[test]
    fn a_raised_stop_with_a_checkpointer_saves_and_pauses() {
        let cpu = CpuBackend::new(1).unwrap();
        let stop = StopSignal::new();
        let mut saves = Saves::default();
        let stop_after_first = &mut |p: Progress| {
            if p.iteration >= 10 {
                stop.raise();
            }
        };
        let fixed = Schedule {
            min_call_seconds: None,
            ..Schedule::every(30, 10)
        };
        let (ended, _, state) = Driver::new(fixed, &stop)
            .run_swarm(swarm(&cpu, 30), stop_after_first, Some(&mut saves))
            .unwrap();
        assert_eq!(ended, paused(10, Some("saved")));
        assert_eq!(state.iteration, 10);
        assert_eq!(saves.0, [(10, 11)]);
    }

    #[test]
    fn timed_calls_start_at_one_iteration_and_double_while_short_and_the_history_stays_whole() {
        let cpu = CpuBackend::new(1).unwrap();
        let stop = StopSignal::new();
        let mut seen = Vec::new();
        let schedule = Schedule {
            min_call_seconds: Some(3600.0),
            ..Schedule::every(100, 10)
        };
        let (_, history, state) = Driver::new(schedule, &stop)
            .run_swarm(
                swarm(&cpu, 100),
                &mut |p: Progress| seen.push(p.iteration),
                None,
            )
            .unwrap();
        assert_eq!(seen, [0, 1, 3, 7, 15, 31, 63, 100]);
        assert_eq!((history.len(), state.iteration), (101, 100));
    }

    #[test]
    fn a_stop_is_seen_after_the_iteration_in_progress_when_iterations_are_slow() {
        /// An objective of which one evaluation of the swarm takes longer than a timed call,
        /// and which raises the stop during the first iteration (Ctrl-C then).
        struct Slow {
            calls: std::sync::atomic::AtomicUsize,
            stop: StopSignal,
        }
        impl HostObjective for Slow {
            fn dims(&self) -> usize {
                1
            }
            fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
                if self
                    .calls
                    .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
                    == 1
                {
                    self.stop.raise();
                }
                std::thread::sleep(std::time::Duration::from_millis(60));
                for (x, f) in positions.iter().zip(fitness) {
                    *f = x * x;
                }
            }
            fn grain(&self) -> usize {
                4
            }
        }
        let cpu = CpuBackend::new(1).unwrap();
        let stop = StopSignal::new();
        let slow = Slow {
            calls: Default::default(),
            stop: stop.clone(),
        };
        let cfg = PsoConfig {
            particles: 4,
            iterations: 1000,
            ..Default::default()
        };
        let swarm = cpu
            .start_swarm(SwarmJob {
                objective: Objective::Host {
                    name: "a slow objective",
                    objective: &slow,
                },
                params: cfg.swarm_params(1),
                resume: None,
            })
            .unwrap();
        let mut saves = Saves::default();
        // `every`'s 50 is a gradient method's report cadence; a swarm's calls are timed.
        let (ended, _, state) = Driver::new(Schedule::every(1000, 50), &stop)
            .run_swarm(swarm, &mut |_| {}, Some(&mut saves))
            .unwrap();
        assert_eq!(ended, paused(1, Some("saved")));
        assert_eq!(state.iteration, 1);
    }

    #[test]
    fn a_time_slice_saves_on_the_cadence_and_pauses_at_its_end() {
        let cpu = CpuBackend::new(1).unwrap();
        let stop = StopSignal::new();
        let mut saves = Saves::default();
        let schedule = Schedule {
            total: 100,
            report_every: 50,
            checkpoint_every: Some(8),
            stop_after: Some(20),
            min_call_seconds: None,
        };
        let (ended, history, _) = Driver::new(schedule, &stop)
            .run_swarm(swarm(&cpu, 100), &mut |_| {}, Some(&mut saves))
            .unwrap();
        assert_eq!(ended, paused(20, Some("saved")));
        assert_eq!(history.len(), 21);
        assert_eq!(saves.0, [(8, 9), (16, 17), (20, 21)]);
    }

    #[test]
    fn a_swarm_that_runs_elsewhere_than_asked_tells_the_observer() {
        struct Notes(Vec<String>);
        impl Observer for Notes {
            fn progress(&mut self, _: Progress) {}
            fn notice(&mut self, line: &str) {
                self.0.push(line.to_string());
            }
        }
        struct Elsewhere<'a>(Box<dyn ResidentSwarm + 'a>);
        impl ResidentSwarm for Elsewhere<'_> {
            fn run(&mut self, k: u32) -> Result<Vec<f64>, crate::BackendError> {
                self.0.run(k)
            }
            fn iteration(&self) -> u32 {
                self.0.iteration()
            }
            fn finished(&self) -> bool {
                self.0.finished()
            }
            fn gbest_fitness(&self) -> f64 {
                self.0.gbest_fitness()
            }
            fn state(&mut self) -> Result<SwarmState, crate::BackendError> {
                self.0.state()
            }
            fn replace(
                &mut self,
                replacements: &[crate::backend::Replacement],
            ) -> Result<(), crate::BackendError> {
                self.0.replace(replacements)
            }
            fn set_coefficients(
                &mut self,
                inertia: f32,
                c1: f32,
                c2: f32,
            ) -> Result<(), crate::BackendError> {
                self.0.set_coefficients(inertia, c1, c2)
            }
            fn notice(&self) -> Option<String> {
                Some("notice: on the host".into())
            }
        }
        let cpu = CpuBackend::new(1).unwrap();
        let stop = StopSignal::new();
        let mut notes = Notes(Vec::new());
        Driver::new(Schedule::every(5, 5), &stop)
            .run_swarm(Box::new(Elsewhere(swarm(&cpu, 5))), &mut notes, None)
            .unwrap();
        assert_eq!(notes.0, ["notice: on the host"]);
    }
}
