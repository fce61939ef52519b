//! `psonn.Swarm`: a swarm on a user's batched objective, ask/tell. The swarm stays resident on
//! its own thread, inside a backend, between calls; its objective hands each batch of positions
//! to Python (`ask`) and waits for their fitness (`tell`). The engine runs one worker thread and
//! asks for the whole batch in one call, so the objective sees every particle at once and the
//! run is the same bits on any machine for the same fitness values. The objective's values,
//! the personal and global bests and the history stay float64 (the engine's own precision);
//! positions and velocities are float32, as the swarm's update computes them.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Mutex;
use std::thread::JoinHandle;

use clap::Parser;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use psonn::backend::{HostObjective, Objective, SwarmJob, SwarmParams, SwarmState};
use psonn::flags::{CommonArgs, TrainArgs};
use psonn::optim::checkpoint::Checkpoint;
use psonn::optim::{PsoConfig, VelocityRule};
use psonn::Error;

use crate::errors::{flag_error, to_py, IntoPy};
use crate::running::warn;

/// The swarm's flags: `psonn train`'s swarm settings (particles, iterations, inertia, velocity,
/// c1, c2, v-max, bounds, init-range, topology, ring-radius, target-error, seed, backend).
#[derive(Parser, Debug)]
#[command(name = "psonn.Swarm", no_binary_name = true, args_override_self = true)]
struct SwarmCommand {
    #[command(flatten)]
    args: TrainArgs,
}

/// What Python asks of the swarm's thread.
enum Command {
    /// Run one more iteration (its moves, then its evaluation), its moves and those after
    /// under new coefficients where given.
    Step(Option<Coefficients>),
    /// The fitness of the positions last handed out.
    Tell(Vec<f64>),
    /// A copy of the whole state.
    State,
}

/// A constant inertia weight and the accelerations c1, c2 (`Swarm.set_coefficients`).
#[derive(Clone, Copy)]
struct Coefficients {
    inertia: f32,
    c1: f32,
    c2: f32,
}

/// What the swarm's thread answers.
enum Event {
    /// Positions to evaluate (rows × dims).
    Ask(Vec<f32>),
    /// An iteration (or the start) is done: iterations so far, finished, the global best after
    /// each iteration run (empty for the start).
    Moved {
        iteration: u32,
        finished: bool,
        gbest: f64,
        history: Vec<f64>,
        /// The velocities after it, when the swarm keeps them (`keep_velocities`).
        velocities: Option<Vec<f32>>,
    },
    /// The state.
    State(Box<SwarmState>),
    /// A line for `warnings.warn`.
    Notice(String),
    /// The swarm could not start or go on.
    Failed(Error),
}

/// How long a waiting side spins before it sleeps: a hand-off between the two threads is then
/// a cache line's trip instead of a futex wake (tens of microseconds on a VM), and a wait longer
/// than this (the user's objective running) costs one spin of it.
const SPIN: std::time::Duration = std::time::Duration::from_micros(50);

/// The next message on `rx`, spinning up to [`SPIN`] before blocking; `None` once the other
/// side has gone.
fn receive<T>(rx: &Receiver<T>) -> Option<T> {
    let start = std::time::Instant::now();
    loop {
        match rx.try_recv() {
            Ok(message) => return Some(message),
            Err(std::sync::mpsc::TryRecvError::Disconnected) => return None,
            Err(std::sync::mpsc::TryRecvError::Empty) if start.elapsed() < SPIN => {
                std::hint::spin_loop()
            }
            Err(std::sync::mpsc::TryRecvError::Empty) => return rx.recv().ok(),
        }
    }
}

/// The objective the engine sees: each batch goes to Python and back.
struct Remote {
    dims: usize,
    particles: usize,
    events: Sender<Event>,
    commands: Mutex<Receiver<Command>>,
    /// Python has gone (the swarm was closed): every further particle scores +∞ and the thread
    /// ends after the iteration it is in.
    closed: AtomicBool,
}

impl HostObjective for Remote {
    fn dims(&self) -> usize {
        self.dims
    }

    /// The rounded values, for a caller that wants f32 (the swarm asks for f64).
    fn evaluate(&self, positions: &[f32], fitness: &mut [f32]) {
        let mut exact = vec![0.0; fitness.len()];
        self.evaluate_f64(positions, &mut exact);
        for (f, e) in fitness.iter_mut().zip(exact) {
            *f = e as f32;
        }
    }

    fn evaluate_f64(&self, positions: &[f32], fitness: &mut [f64]) {
        let answer = match self.closed.load(Ordering::Relaxed) {
            true => None,
            false => self
                .events
                .send(Event::Ask(positions.to_vec()))
                .ok()
                .and_then(|()| receive(&*self.commands.lock().ok()?)),
        };
        match answer {
            Some(Command::Tell(f)) if f.len() == fitness.len() => fitness.copy_from_slice(&f),
            _ => {
                self.closed.store(true, Ordering::Relaxed);
                fitness.fill(f64::INFINITY);
            }
        }
    }

    fn grain(&self) -> usize {
        // The whole swarm in one call: one batch for Python per evaluation.
        self.particles
    }
}

/// The swarm's thread: starts (or resumes) the swarm, then serves commands until Python goes.
fn serve(
    common: CommonArgs,
    job: (SwarmParams, Option<SwarmState>),
    remote: Remote,
    keep_velocities: bool,
) {
    let events = remote.events.clone();
    let failed = |e: Error| {
        let _ = events.send(Event::Failed(e));
    };
    let backend = match common.select_backend() {
        Ok((backend, notice)) => {
            if let Some(n) = notice {
                let _ = events.send(Event::Notice(n));
            }
            backend
        }
        Err(e) => return failed(e),
    };
    let (params, resume) = job;
    let objective = Objective::Host {
        name: "the Python objective",
        objective: &remote,
    };
    let mut swarm = match backend.start_swarm(SwarmJob {
        objective,
        params,
        resume,
    }) {
        Ok(s) => s,
        Err(e) => return failed(e.into()),
    };
    if let Some(n) = swarm.notice() {
        let _ = events.send(Event::Notice(n));
    }
    // The velocities travel with the iteration's own answer, read on this thread: a caller
    // that wants them every iteration (pyswarms' velocity_history) pays no round trip for them.
    let moved = |swarm: &mut dyn psonn::backend::ResidentSwarm, history: Vec<f64>| {
        let velocities = keep_velocities
            .then(|| swarm.state().ok().map(|s| s.velocities))
            .flatten();
        Event::Moved {
            iteration: swarm.iteration(),
            finished: swarm.finished(),
            gbest: swarm.gbest_fitness(),
            history,
            velocities,
        }
    };
    let _ = events.send(moved(swarm.as_mut(), Vec::new()));
    loop {
        if remote.closed.load(Ordering::Relaxed) {
            return;
        }
        // The lock is released before the iteration runs: its evaluation takes it again.
        let command = match remote.commands.lock() {
            Ok(commands) => receive(&commands),
            Err(_) => return,
        };
        let answer = match command {
            Some(Command::Step(coefficients)) => {
                // New coefficients reach the resident swarm in the same round trip as the step
                // they apply to.
                let set = match coefficients {
                    None => Ok(()),
                    Some(Coefficients { inertia, c1, c2 }) => {
                        swarm.set_coefficients(inertia, c1, c2)
                    }
                };
                match set.and_then(|()| swarm.run(1)) {
                    Ok(history) => moved(swarm.as_mut(), history),
                    Err(e) => Event::Failed(e.into()),
                }
            }
            Some(Command::State) => match swarm.state() {
                Ok(state) => Event::State(Box::new(state)),
                Err(e) => Event::Failed(e.into()),
            },
            // The caller tracks what is out; a fitness no batch asked for is a broken protocol.
            Some(Command::Tell(_)) => Event::Failed(
                psonn::BackendError::Internal("a fitness told with no positions out".into()).into(),
            ),
            None => return,
        };
        if events.send(answer).is_err() {
            return;
        }
    }
}

/// A swarm on a batched objective of the caller's: `ask()` the positions, `tell()` their
/// fitness.
#[pyclass(module = "psonn._psonn")]
pub struct Swarm {
    commands: Option<Sender<Command>>,
    /// Locked by the caller's thread only (the lock makes it shareable with `detach`).
    events: Mutex<Receiver<Event>>,
    worker: Option<JoinHandle<()>>,
    dims: usize,
    particles: usize,
    iterations: u32,
    fingerprint: u32,
    /// Positions handed out by `ask` and not yet told.
    pending: Option<Vec<f32>>,
    iteration: u32,
    finished: bool,
    gbest: f64,
    /// The global best: index 0 after the initial evaluation, then after each iteration.
    history: Vec<f64>,
    /// With `keep_velocities`: the velocities after the last iteration that ended.
    velocities: Option<Vec<f32>>,
    /// The velocity rule takes an inertia weight (so `set_coefficients` applies).
    inertia_rule: bool,
    /// Coefficients set for the next step, sent with it.
    coefficients: Option<Coefficients>,
}

/// Identifies a swarm's settings and dimensions (a checkpoint must match them).
fn fingerprint(pso: &PsoConfig, seed: u64, dims: usize) -> u32 {
    let config =
        serde_json::json!({ "swarm": pso, "seed": seed, "dims": dims, "objective": "python" });
    crc32fast::hash(config.to_string().as_bytes())
}

impl Swarm {
    fn send(&self, command: Command) -> PyResult<()> {
        self.commands
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("the swarm is closed"))?
            .send(command)
            .map_err(|_| PyRuntimeError::new_err("the swarm's thread has ended"))
    }

    /// The next event that is not a notice (notices become warnings).
    fn next(&mut self, py: Python<'_>) -> PyResult<Event> {
        loop {
            let event = py
                .detach(|| receive(&*self.events.lock().ok()?))
                .ok_or_else(|| PyRuntimeError::new_err("the swarm's thread has ended"))?;
            match event {
                Event::Notice(line) => warn(py, &line)?,
                Event::Failed(e) => {
                    self.commands = None;
                    return Err(to_py(e));
                }
                Event::Moved {
                    iteration,
                    finished,
                    gbest,
                    history,
                    velocities,
                } => {
                    if self.history.is_empty() {
                        self.history.push(gbest);
                    }
                    self.history.extend(history);
                    (self.iteration, self.finished, self.gbest) = (iteration, finished, gbest);
                    if velocities.is_some() {
                        self.velocities = velocities;
                    }
                    return Ok(Event::Moved {
                        iteration,
                        finished,
                        gbest,
                        history: Vec::new(),
                        velocities: None,
                    });
                }
                other => return Ok(other),
            }
        }
    }

    fn state(&mut self, py: Python<'_>) -> PyResult<SwarmState> {
        if self.pending.is_some() {
            return Err(PyRuntimeError::new_err(
                "positions are out for evaluation: tell() their fitness first",
            ));
        }
        self.send(Command::State)?;
        match self.next(py)? {
            Event::State(state) => Ok(*state),
            _ => Err(PyRuntimeError::new_err("the swarm answered out of turn")),
        }
    }

    fn matrix<'py>(&self, py: Python<'py>, rows: &[f32]) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let values: Vec<f64> = rows.iter().map(|&v| f64::from(v)).collect();
        PyArray1::from_vec(py, values).reshape([rows.len() / self.dims, self.dims])
    }
}

#[pymethods]
impl Swarm {
    /// A swarm of particles of `dims` dimensions with the swarm flags `argv` (as `psonn
    /// train`'s), resumed from the checkpoint `resume` when given; `keep_velocities`: every
    /// iteration's answer carries the velocities after it.
    #[new]
    #[pyo3(signature = (dims, argv, resume=None, keep_velocities=false))]
    fn new(
        py: Python<'_>,
        dims: usize,
        argv: Vec<String>,
        resume: Option<PathBuf>,
        keep_velocities: bool,
    ) -> PyResult<Self> {
        let args = SwarmCommand::try_parse_from(argv).map_err(flag_error)?.args;
        if dims == 0 {
            return Err(PyValueError::new_err("dimensions: must be at least 1"));
        }
        let pso = args.pso().py()?;
        pso.validate(dims).py()?;
        let seed = args.common.seed_or(1);
        let fingerprint = fingerprint(&pso, seed, dims);
        let (state, history) = match &resume {
            Some(path) => {
                let saved = Checkpoint::read(path, fingerprint).py()?;
                (Some(saved.state), saved.history)
            }
            None => (None, Vec::new()),
        };
        let mut common = args.common.clone();
        // One engine thread: the objective is called once per batch, from one thread.
        common.threads = 1;
        let (commands, worker_commands) = channel();
        let (worker_events, events) = channel();
        let remote = Remote {
            dims,
            particles: pso.particles,
            events: worker_events,
            commands: Mutex::new(worker_commands),
            closed: AtomicBool::new(false),
        };
        let params = pso.swarm_params(seed);
        let worker = std::thread::Builder::new()
            .name("psonn-swarm".into())
            .spawn(move || serve(common, (params, state), remote, keep_velocities))
            .map_err(|e| {
                PyRuntimeError::new_err(format!("cannot start the swarm's thread: {e}"))
            })?;
        let mut swarm = Self {
            commands: Some(commands),
            events: Mutex::new(events),
            worker: Some(worker),
            dims,
            particles: pso.particles,
            iterations: pso.iterations,
            fingerprint,
            pending: None,
            iteration: 0,
            finished: false,
            gbest: f64::INFINITY,
            history,
            velocities: None,
            inertia_rule: matches!(
                pso.inertia,
                VelocityRule::Constant { .. } | VelocityRule::Linear { .. }
            ),
            coefficients: None,
        };
        // A new swarm's first event is its initial positions; a resumed one's, its state.
        match swarm.next(py)? {
            Event::Ask(positions) => swarm.pending = Some(positions),
            Event::Moved { .. } => {}
            _ => return Err(PyRuntimeError::new_err("the swarm answered out of turn")),
        }
        Ok(swarm)
    }

    /// The positions to evaluate next (rows × dims, float64): the initial swarm first, then
    /// each iteration's moved particles; the same rows again until they are told.
    fn ask<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if self.pending.is_none() {
            if self.finished {
                return Err(PyRuntimeError::new_err(format!(
                    "the swarm has run its {} iterations (or reached its target)",
                    self.iterations
                )));
            }
            let coefficients = self.coefficients.take();
            self.send(Command::Step(coefficients))?;
            match self.next(py)? {
                Event::Ask(positions) => self.pending = Some(positions),
                _ => return Err(PyRuntimeError::new_err("the swarm answered out of turn")),
            }
        }
        let rows = self.pending.as_deref().unwrap_or_default();
        self.matrix(py, rows)
    }

    /// The fitness of the rows `ask` gave (one finite value each; +inf for an infeasible
    /// point): personal and global bests are updated, and the iteration ends.
    fn tell(&mut self, py: Python<'_>, fitness: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        let Some(rows) = &self.pending else {
            return Err(PyRuntimeError::new_err(
                "tell() without ask(): no positions are out for evaluation",
            ));
        };
        let expected = rows.len() / self.dims;
        let values = fitness.as_slice()?;
        if values.len() != expected {
            return Err(PyValueError::new_err(format!(
                "fitness: {} values for {expected} positions",
                values.len()
            )));
        }
        if let Some(i) = values.iter().position(|v| v.is_nan()) {
            return Err(PyValueError::new_err(format!(
                "fitness: NaN at row {i} (return inf for a point that cannot be scored)"
            )));
        }
        self.send(Command::Tell(values.to_vec()))?;
        self.pending = None;
        match self.next(py)? {
            Event::Moved { .. } => Ok(()),
            // A rule that evaluates in two batches in one iteration asks again.
            Event::Ask(positions) => {
                self.pending = Some(positions);
                Ok(())
            }
            _ => Err(PyRuntimeError::new_err("the swarm answered out of turn")),
        }
    }

    /// From the next move on, a constant inertia weight `inertia` and accelerations `c1`, `c2`
    /// (a schedule of the caller's, one call an iteration: pyswarms' options handler). Only
    /// between a tell and the next ask, and only under `--velocity inertia`.
    fn set_coefficients(&mut self, inertia: f32, c1: f32, c2: f32) -> PyResult<()> {
        if self.pending.is_some() {
            return Err(PyRuntimeError::new_err(
                "positions are out for evaluation: tell() their fitness first",
            ));
        }
        if !self.inertia_rule {
            return Err(PyValueError::new_err(
                "set_coefficients: the swarm's velocity rule is not velocity='inertia'",
            ));
        }
        for (name, v) in [("inertia", inertia), ("c1", c1), ("c2", c2)] {
            if !v.is_finite() {
                return Err(PyValueError::new_err(format!(
                    "{name}: expected a finite number, got {v}"
                )));
            }
        }
        self.coefficients = Some(Coefficients { inertia, c1, c2 });
        Ok(())
    }

    /// Writes the swarm's whole state to `path` (psonn's checkpoint format); `Swarm(...,
    /// resume=path)` with the same settings continues bit for bit.
    fn checkpoint(&mut self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let state = self.state(py)?;
        let saved = Checkpoint {
            fingerprint: self.fingerprint,
            state,
            history: self.history.clone(),
        };
        py.detach(|| saved.write(&path)).py()
    }

    /// The global best's position (float64).
    #[getter]
    fn best_position<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let s = self.state(py)?;
        let at = s.gbest_index as usize * self.dims;
        let row: Vec<f64> = s.pbest_positions[at..at + self.dims]
            .iter()
            .map(|&v| f64::from(v))
            .collect();
        Ok(PyArray1::from_vec(py, row))
    }

    /// The global best's fitness (+inf before the first tell).
    #[getter]
    fn best_fitness(&self) -> f64 {
        self.gbest
    }

    /// The positions now (rows × dims).
    #[getter]
    fn positions<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let s = self.state(py)?;
        self.matrix(py, &s.positions)
    }

    /// The velocities now (rows × dims).
    #[getter]
    fn velocities<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        // Kept from the last iteration's answer, and still the swarm's while nothing is out.
        if let (Some(v), None) = (&self.velocities, &self.pending) {
            return self.matrix(py, v);
        }
        let s = self.state(py)?;
        self.matrix(py, &s.velocities)
    }

    /// Personal best fitness per particle.
    #[getter]
    fn personal_best_fitness<'py>(
        &mut self,
        py: Python<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let s = self.state(py)?;
        Ok(PyArray1::from_vec(py, s.pbest_fitness.clone()))
    }

    /// The global best after the initial evaluation (index 0) and after each iteration.
    #[getter]
    fn history<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.history.clone())
    }

    /// Iterations done.
    #[getter]
    fn iteration(&self) -> u32 {
        self.iteration
    }

    /// True once the iterations are run or the target reached.
    #[getter]
    fn finished(&self) -> bool {
        self.finished
    }

    /// Particles in the swarm.
    #[getter]
    fn particles(&self) -> usize {
        self.particles
    }

    /// Dimensions of a particle.
    #[getter]
    fn dimensions(&self) -> usize {
        self.dims
    }

    /// Ends the swarm's thread (also when the object is collected).
    fn close(&mut self, py: Python<'_>) {
        self.commands = None;
        if let Some(worker) = self.worker.take() {
            let _ = py.detach(|| worker.join());
        }
    }
}

impl Drop for Swarm {
    fn drop(&mut self) {
        self.commands = None;
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
    }
}
