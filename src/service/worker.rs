//! Workers: each takes the oldest queued job, runs it on its backend (created once, reused by
//! every job) and records the outcome. A train job checkpoints into its folder, so after a
//! restart it resumes there and ends bit-identical to an uninterrupted run; a sweep skips the
//! cells already in its folder; reproduce and tune jobs run again from the start (deterministic
//! from their seeds, so their results are the same too).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

use serde_json::json;

use psonn::backend::Backend;
use psonn::optim::stop::StopSignal;
use psonn::Error;

use super::events::Hub;
use super::request::JobRequest;
use super::store::{JobProgress, JobRecord, JobState, Store};
use crate::commands::session::{Reporter, Session};
use crate::terminal::note;

/// Why an ended job could not be removed.
#[derive(Debug, thiserror::Error)]
pub enum PurgeError {
    /// Its rows could not be deleted.
    #[error("database: {0}")]
    Database(#[from] rusqlite::Error),
    /// Its rows are gone but its folder is not.
    #[error("{}: {source}", dir.display())]
    Folder {
        /// The job's folder.
        dir: PathBuf,
        /// Why it stayed.
        source: std::io::Error,
    },
}

/// Iterations between a train job's checkpoints unless the request says.
pub const CHECKPOINT_EVERY: u32 = 100;

/// What the workers share: the queue, the events, the stop signals of running jobs.
pub struct Shared {
    /// The database.
    pub store: Store,
    /// The events.
    pub hub: Hub,
    /// `jobs/<id>/` folders live here.
    pub data_dir: PathBuf,
    /// Ended jobs kept (the newest); older ones are purged. `None`: all.
    pub keep_finished: Option<u64>,
    running: Mutex<HashMap<i64, StopSignal>>,
    bell: (Mutex<bool>, Condvar),
}

impl Shared {
    /// Shared state over an open store.
    pub fn new(store: Store, data_dir: PathBuf, keep_finished: Option<u64>) -> Self {
        Self {
            store,
            hub: Hub::new(),
            data_dir,
            keep_finished,
            running: Mutex::new(HashMap::new()),
            bell: (Mutex::new(false), Condvar::new()),
        }
    }

    /// A job's folder.
    pub fn job_dir(&self, id: i64) -> PathBuf {
        self.data_dir.join("jobs").join(id.to_string())
    }

    /// A fresh folder name for a request being checked (under `incoming/`, emptied at start).
    pub fn staging_dir(&self) -> PathBuf {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.data_dir.join("incoming").join(n.to_string())
    }

    /// Removes an ended job: its rows, then its folder. `Ok(false)`: it has not ended.
    pub fn purge(&self, id: i64) -> Result<bool, PurgeError> {
        if !self.store.purge(id)? {
            return Ok(false);
        }
        let dir = self.job_dir(id);
        match std::fs::remove_dir_all(&dir) {
            Err(source) if source.kind() != std::io::ErrorKind::NotFound => {
                Err(PurgeError::Folder { dir, source })
            }
            _ => Ok(true),
        }
    }

    /// Purges the ended jobs past `--keep-finished` (at start and after each job).
    pub fn retain(&self) {
        let Some(keep) = self.keep_finished else {
            return;
        };
        match self.store.ended_beyond(keep) {
            Ok(ids) => {
                for id in ids {
                    if let Err(e) = self.purge(id) {
                        note!("psonn serve: job {id}: {e}");
                    }
                }
            }
            Err(e) => note!("psonn serve: database: {e}"),
        }
    }

    /// Wakes the workers (a job was queued).
    pub fn ring(&self) {
        self.bell.1.notify_all();
    }

    /// Asks the workers to end: running jobs stop at their next check (a train job leaving a
    /// checkpoint) and go back to the queue.
    pub fn shut_down(&self) {
        *lock(&self.bell.0) = true;
        for stop in lock(&self.running).values() {
            stop.raise();
        }
        self.bell.1.notify_all();
    }

    /// True when no job is running (after a shutdown: every job is back in the queue).
    pub fn idle(&self) -> bool {
        lock(&self.running).is_empty()
    }

    /// Ends every event stream, so the HTTP server's graceful shutdown can finish.
    pub fn close_streams(&self) {
        self.hub.send(0, "shutdown", json!({}));
    }

    fn shutting_down(&self) -> bool {
        *lock(&self.bell.0)
    }

    /// Raises a running job's stop signal (a cancel).
    pub fn stop(&self, id: i64) {
        if let Some(stop) = lock(&self.running).get(&id) {
            stop.raise();
        }
    }

    fn wait(&self) {
        let guard = lock(&self.bell.0);
        if !*guard {
            let _ = self.bell.1.wait_timeout(guard, Duration::from_millis(500));
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Runs jobs until shutdown.
pub fn work(shared: &Shared, backend: &dyn Backend) {
    while !shared.shutting_down() {
        match shared.store.claim_next() {
            Ok(Some(job)) => run_job(shared, backend, job),
            Ok(None) => shared.wait(),
            Err(e) => {
                note!("psonn serve: database: {e}");
                shared.wait();
            }
        }
    }
}

fn run_job(shared: &Shared, backend: &dyn Backend, job: JobRecord) {
    let id = job.id;
    let stop = StopSignal::new();
    lock(&shared.running).insert(id, stop.clone());
    // A shutdown that began after this job was claimed did not see its signal.
    if job.cancel_requested || shared.shutting_down() {
        stop.raise();
    }
    shared
        .hub
        .send(id, "state", json!({"state": JobState::Running}));
    let dir = shared.job_dir(id);
    let outcome = execute(shared, backend, &job, &dir, stop);
    end_job(shared, id, outcome);
    lock(&shared.running).remove(&id);
}

/// Records how a job ended and tells its listeners.
fn end_job(shared: &Shared, id: i64, outcome: Result<Option<String>, Error>) {
    let cancelled = shared
        .store
        .get(id)
        .ok()
        .flatten()
        .is_some_and(|j| j.cancel_requested);
    let (state, summary, error) = match outcome {
        Ok(Some(summary)) => (JobState::Finished, Some(summary), None),
        Ok(None) | Err(Error::Stopped) if cancelled => (JobState::Cancelled, None, None),
        Ok(None) | Err(Error::Stopped) => {
            // Shutdown: back to the queue, to resume at the next start.
            if let Err(e) = shared.store.requeue(id) {
                note!("psonn serve: job {id}: database: {e}");
            }
            shared
                .hub
                .send(id, "state", json!({"state": JobState::Queued}));
            return;
        }
        Err(e) => {
            let message = crate::commands::describe_to_service(&e);
            let message = super::without_path(&message, &shared.job_dir(id));
            (JobState::Failed, None, Some(message))
        }
    };
    if let Some(message) = &error {
        shared.hub.send(id, "error", json!({"message": message}));
    }
    if let Err(e) = shared
        .store
        .finish(id, state, summary.as_deref(), error.as_deref())
    {
        note!("psonn serve: job {id}: database: {e}");
    }
    shared.hub.send(id, "state", json!({"state": state}));
    shared.retain();
}

fn execute(
    shared: &Shared,
    backend: &dyn Backend,
    job: &JobRecord,
    dir: &Path,
    stop: StopSignal,
) -> Result<Option<String>, Error> {
    let request = JobRequest::from_stored(&job.request).map_err(internal)?;
    let mut extra = Vec::new();
    if request.is_swarm_training() {
        if !request.has_field("checkpoint_every") {
            extra.push(format!("--checkpoint-every={CHECKPOINT_EVERY}"));
        }
        if dir.join(psonn::optim::checkpoint::FILE).exists() {
            extra.push(format!("--resume={}", dir.display()));
        }
    }
    // A resumed train job keeps its curve (it continues from its checkpoint); others start over.
    if !extra.iter().any(|f| f.starts_with("--resume")) {
        shared.store.restart_curve(job.id).map_err(internal)?;
    }
    let command = request
        .command(dir, &extra)
        .map_err(|r| psonn::Error::from(psonn::ConfigError::new("request", r.message)))?;
    let reporter = JobReporter {
        shared,
        id: job.id,
        last: Mutex::new(None),
        // A sweep's steps are its cells: few, and each one a point of its curve, however
        // close together a batch of them ends.
        every_step: job.kind == "sweep",
    };
    let session = Session {
        backend,
        out: dir.to_path_buf(),
        reporter: &reporter,
        stop,
    };
    command.execute(&session)
}

fn internal(e: impl std::fmt::Display) -> Error {
    psonn::BackendError::Internal(e.to_string()).into()
}

/// Progress into the database (at most every 50 ms, and every last step) and onto the hub.
struct JobReporter<'a> {
    shared: &'a Shared,
    id: i64,
    /// When the last report was passed on, and its step count.
    last: Mutex<Option<(Instant, u32)>>,
    /// Pass on every step (a sweep's cells), not only one each 50 ms.
    every_step: bool,
}

impl Reporter for JobReporter<'_> {
    fn progress(&self, done: u32, total: u32, best: f64) {
        let best = best.is_finite().then_some(best);
        let p = JobProgress { done, total, best };
        {
            let mut last = lock(&self.last);
            // Reports come at most every 50 ms, but never drop the last one of a run, or the
            // first of a run that starts again (a SCARA tune's next joint): curves need both.
            let due = last
                .is_none_or(|(t, step)| t.elapsed() >= Duration::from_millis(50) || done < step);
            if !(due || done >= total || self.every_step) {
                return;
            }
            *last = Some((Instant::now(), done));
        }
        if let Err(e) = self.shared.store.progress(self.id, p) {
            note!("psonn serve: job {}: database: {e}", self.id);
        }
        self.shared.hub.send(
            self.id,
            "progress",
            json!({"done": done, "total": total, "best": best}),
        );
    }

    fn note(&self, line: &str) {
        self.shared.hub.send(self.id, "note", json!({"line": line}));
    }
}
