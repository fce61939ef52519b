//! The job queue and its history in an embedded SQLite database (`psonn.sqlite` in the data
//! dir): jobs, their states, progress and results survive a restart or a `kill -9`. SQLite needs
//! no server, keeps one file, and its transactions make every state change atomic.

use std::path::Path;
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

use rusqlite::{params, Connection, OptionalExtension};
use serde::Serialize;

/// Counts for the metrics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tallies {
    /// Jobs per state.
    pub states: Vec<(String, u64)>,
    /// Finished jobs…
    pub finished: u64,
    /// …and their summed run time, s.
    pub run_seconds: f64,
}

/// Which jobs a listing shows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JobPage {
    /// Only jobs in this state.
    pub state: Option<String>,
    /// Only jobs of this kind.
    pub kind: Option<String>,
    /// Only ids above this one (the last id of the previous page).
    pub after: i64,
    /// At most this many.
    pub limit: usize,
}

/// A job's place in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    /// Waiting for a worker.
    Queued,
    /// A worker runs it.
    Running,
    /// Done; its result is in.
    Finished,
    /// Ended with an error.
    Failed,
    /// Cancelled by a request.
    Cancelled,
}

impl JobState {
    /// Every state, in the order of a job's life.
    pub const ALL: [JobState; 5] = [
        JobState::Queued,
        JobState::Running,
        JobState::Finished,
        JobState::Failed,
        JobState::Cancelled,
    ];

    /// The state's name, as the API and the database spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Finished => "finished",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }

    /// The state named `text`.
    pub fn named(text: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.as_str() == text)
    }

    fn parse(text: &str) -> rusqlite::Result<Self> {
        Self::named(text).ok_or_else(|| {
            rusqlite::Error::FromSqlConversionFailure(
                0,
                rusqlite::types::Type::Text,
                format!("unknown job state '{text}'").into(),
            )
        })
    }

    /// True once the job will not change again.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            JobState::Finished | JobState::Failed | JobState::Cancelled
        )
    }
}

/// Iterations (cells, seeds) done of the total, and the best fitness so far.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, utoipa::ToSchema)]
pub struct JobProgress {
    /// Steps done.
    pub done: u32,
    /// Steps in all.
    pub total: u32,
    /// Best fitness so far (global best E_T, W(K), …); null before the first report.
    pub best: Option<f64>,
}

/// A job as the API shows it.
#[derive(Clone, Debug, PartialEq, Serialize, utoipa::ToSchema)]
pub struct JobRecord {
    /// Its number.
    pub id: i64,
    /// train, sweep, reproduce or tune.
    pub kind: String,
    /// Where it is.
    pub state: JobState,
    /// The request as submitted (inline data left out).
    #[schema(value_type = Object)]
    pub request: serde_json::Value,
    /// Unix seconds.
    pub submitted_at: f64,
    /// Unix seconds, when a worker first took it.
    pub started_at: Option<f64>,
    /// Unix seconds, when it ended.
    pub finished_at: Option<f64>,
    /// The latest report.
    pub progress: JobProgress,
    /// Why it failed.
    pub error: Option<String>,
    /// A cancel was asked for while it ran.
    pub cancel_requested: bool,
}

/// The database.
pub struct Store {
    db: Mutex<Connection>,
}

/// A storage failure; the service answers 500 and logs it.
pub type StoreResult<T> = Result<T, rusqlite::Error>;

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

const COLUMNS: &str = "id, kind, state, request, submitted_at, started_at, finished_at, done, total, best, error, cancel_requested";

fn record(row: &rusqlite::Row) -> rusqlite::Result<JobRecord> {
    let request: String = row.get(3)?;
    Ok(JobRecord {
        id: row.get(0)?,
        kind: row.get(1)?,
        state: JobState::parse(&row.get::<_, String>(2)?)?,
        request: serde_json::from_str(&request).unwrap_or(serde_json::Value::Null),
        submitted_at: row.get(4)?,
        started_at: row.get(5)?,
        finished_at: row.get(6)?,
        progress: JobProgress {
            done: row.get(7)?,
            total: row.get(8)?,
            best: row.get(9)?,
        },
        error: row.get(10)?,
        cancel_requested: row.get(11)?,
    })
}

impl Store {
    /// Opens (or creates) `dir/psonn.sqlite`. Jobs a crash left running go back to the front
    /// of the queue (they resume from their checkpoints); half-submitted ones are dropped.
    pub fn open(dir: &Path) -> StoreResult<Self> {
        let db = Connection::open(dir.join("psonn.sqlite"))?;
        db.execute_batch(
            "PRAGMA journal_mode = WAL;
             PRAGMA synchronous = NORMAL;
             PRAGMA busy_timeout = 5000;
             CREATE TABLE IF NOT EXISTS jobs (
                 id INTEGER PRIMARY KEY AUTOINCREMENT,
                 kind TEXT NOT NULL,
                 state TEXT NOT NULL,
                 request TEXT NOT NULL,
                 submitted_at REAL NOT NULL,
                 started_at REAL,
                 finished_at REAL,
                 done INTEGER NOT NULL DEFAULT 0,
                 total INTEGER NOT NULL DEFAULT 0,
                 best REAL,
                 error TEXT,
                 cancel_requested INTEGER NOT NULL DEFAULT 0,
                 summary TEXT
             );
             CREATE TABLE IF NOT EXISTS progress (
                 job INTEGER NOT NULL REFERENCES jobs(id),
                 done INTEGER NOT NULL,
                 best REAL NOT NULL
             );
             CREATE INDEX IF NOT EXISTS progress_job ON progress(job);
             DELETE FROM progress WHERE job IN (SELECT id FROM jobs WHERE state = 'submitting');
             DELETE FROM jobs WHERE state = 'submitting';
             UPDATE jobs SET state = 'queued' WHERE state = 'running';",
        )?;
        Ok(Self { db: Mutex::new(db) })
    }

    fn db(&self) -> std::sync::MutexGuard<'_, Connection> {
        // A panic while holding the lock leaves SQLite consistent (each statement is atomic).
        self.db.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Reserves a job number for a request being checked; not visible to workers yet.
    pub fn reserve(&self, kind: &str, request: &serde_json::Value) -> StoreResult<i64> {
        let db = self.db();
        db.execute(
            "INSERT INTO jobs (kind, state, request, submitted_at) VALUES (?1, 'submitting', ?2, ?3)",
            params![kind, request.to_string(), now()],
        )?;
        Ok(db.last_insert_rowid())
    }

    /// Puts a reserved job in the queue.
    pub fn enqueue(&self, id: i64) -> StoreResult<()> {
        self.db().execute(
            "UPDATE jobs SET state = 'queued', submitted_at = ?2 WHERE id = ?1 AND state = 'submitting'",
            params![id, now()],
        )?;
        Ok(())
    }

    /// Jobs per state, and the finished jobs' count and summed run time, for metrics.
    pub fn tallies(&self) -> StoreResult<Tallies> {
        let db = self.db();
        let mut st = db.prepare(
            "SELECT state, COUNT(*) FROM jobs WHERE state != 'submitting' GROUP BY state ORDER BY state",
        )?;
        let states = st
            .query_map([], |r| {
                Ok((r.get::<_, String>(0)?, r.get::<_, i64>(1)?.max(0) as u64))
            })?
            .collect::<StoreResult<Vec<_>>>()?;
        let (runs, seconds) = db.query_row(
            "SELECT COUNT(*), COALESCE(SUM(finished_at - started_at), 0) FROM jobs
             WHERE state = 'finished' AND started_at IS NOT NULL",
            [],
            |r| Ok((r.get::<_, i64>(0)?.max(0) as u64, r.get::<_, f64>(1)?)),
        )?;
        Ok(Tallies {
            states,
            finished: runs,
            run_seconds: seconds,
        })
    }

    /// Jobs waiting in the queue.
    pub fn queued(&self) -> StoreResult<u64> {
        self.db()
            .query_row(
                "SELECT COUNT(*) FROM jobs WHERE state = 'queued'",
                [],
                |r| r.get::<_, i64>(0),
            )
            .map(|n| n.max(0) as u64)
    }

    /// Forgets a reserved job whose request was refused.
    pub fn release(&self, id: i64) -> StoreResult<()> {
        self.db().execute(
            "DELETE FROM jobs WHERE id = ?1 AND state = 'submitting'",
            params![id],
        )?;
        Ok(())
    }

    /// The oldest queued job, now running.
    pub fn claim_next(&self) -> StoreResult<Option<JobRecord>> {
        let db = self.db();
        let id: Option<i64> = db
            .query_row(
                "UPDATE jobs SET state = 'running', started_at = COALESCE(started_at, ?1)
                 WHERE id = (SELECT id FROM jobs WHERE state = 'queued' ORDER BY id LIMIT 1)
                 RETURNING id",
                params![now()],
                |r| r.get(0),
            )
            .optional()?;
        match id {
            Some(id) => Self::get_in(&db, id),
            None => Ok(None),
        }
    }

    fn get_in(db: &Connection, id: i64) -> StoreResult<Option<JobRecord>> {
        db.query_row(
            &format!("SELECT {COLUMNS} FROM jobs WHERE id = ?1 AND state != 'submitting'"),
            params![id],
            record,
        )
        .optional()
    }

    /// One job.
    pub fn get(&self, id: i64) -> StoreResult<Option<JobRecord>> {
        Self::get_in(&self.db(), id)
    }

    /// A page of jobs, oldest first: of `state` and `kind` where given, ids after `after`, at
    /// most `limit`.
    pub fn list(&self, page: &JobPage) -> StoreResult<Vec<JobRecord>> {
        let db = self.db();
        let mut st = db.prepare(&format!(
            "SELECT {COLUMNS} FROM jobs WHERE state != 'submitting'
               AND (?1 IS NULL OR state = ?1) AND (?2 IS NULL OR kind = ?2) AND id > ?3
             ORDER BY id LIMIT ?4"
        ))?;
        let rows = st.query_map(
            params![page.state, page.kind, page.after, page.limit as i64],
            record,
        )?;
        rows.collect()
    }

    /// Ended jobs past the newest `keep` of them, oldest first.
    pub fn ended_beyond(&self, keep: u64) -> StoreResult<Vec<i64>> {
        let db = self.db();
        let mut st = db.prepare(
            "SELECT id FROM jobs WHERE state IN ('finished', 'failed', 'cancelled')
             ORDER BY id DESC LIMIT -1 OFFSET ?1",
        )?;
        let mut ids = st
            .query_map(params![keep as i64], |r| r.get::<_, i64>(0))?
            .collect::<StoreResult<Vec<_>>>()?;
        ids.reverse();
        Ok(ids)
    }

    /// Removes an ended job's rows; false when it has not ended (or does not exist).
    pub fn purge(&self, id: i64) -> StoreResult<bool> {
        let db = self.db();
        // Under the lock no worker can change an ended job; its curve goes first (it refers to
        // the job's row).
        let ended: bool = db
            .query_row(
                "SELECT state IN ('finished', 'failed', 'cancelled') FROM jobs WHERE id = ?1",
                params![id],
                |r| r.get(0),
            )
            .optional()?
            .unwrap_or(false);
        if ended {
            db.execute("DELETE FROM progress WHERE job = ?1", params![id])?;
            db.execute("DELETE FROM jobs WHERE id = ?1", params![id])?;
        }
        Ok(ended)
    }

    /// Records a progress report (and a point of the convergence curve).
    pub fn progress(&self, id: i64, p: JobProgress) -> StoreResult<()> {
        let db = self.db();
        db.execute(
            "UPDATE jobs SET done = ?2, total = ?3, best = COALESCE(?4, best) WHERE id = ?1",
            params![id, p.done, p.total, p.best],
        )?;
        if let Some(best) = p.best {
            db.execute(
                "INSERT INTO progress (job, done, best) VALUES (?1, ?2, ?3)",
                params![id, p.done, best],
            )?;
        }
        Ok(())
    }

    /// The reports so far, (step, best), in the order they came (a SCARA tune's joints one
    /// after the other).
    pub fn curve(&self, id: i64) -> StoreResult<Vec<(f64, f64)>> {
        let db = self.db();
        let mut st = db.prepare("SELECT done, best FROM progress WHERE job = ?1 ORDER BY rowid")?;
        let rows = st.query_map(params![id], |r| Ok((r.get::<_, f64>(0)?, r.get(1)?)))?;
        rows.collect()
    }

    /// Drops the curve points of a run that starts over (a resumed run reports them again).
    pub fn restart_curve(&self, id: i64) -> StoreResult<()> {
        self.db()
            .execute("DELETE FROM progress WHERE job = ?1", params![id])?;
        Ok(())
    }

    /// Ends a running job.
    pub fn finish(
        &self,
        id: i64,
        state: JobState,
        summary: Option<&str>,
        error: Option<&str>,
    ) -> StoreResult<()> {
        self.db().execute(
            "UPDATE jobs SET state = ?2, finished_at = ?3, summary = ?4, error = ?5 WHERE id = ?1",
            params![id, state.as_str(), now(), summary, error],
        )?;
        Ok(())
    }

    /// A running job goes back to the queue (service shutdown); it resumes at the next start.
    pub fn requeue(&self, id: i64) -> StoreResult<()> {
        self.db().execute(
            "UPDATE jobs SET state = 'queued' WHERE id = ?1 AND state = 'running'",
            params![id],
        )?;
        Ok(())
    }

    /// Cancels a queued job (true), or marks a running one for cancelling (false); None when
    /// the job is no longer either.
    pub fn cancel(&self, id: i64) -> StoreResult<Option<bool>> {
        let db = self.db();
        let queued = db.execute(
            "UPDATE jobs SET state = 'cancelled', finished_at = ?2, cancel_requested = 1
             WHERE id = ?1 AND state = 'queued'",
            params![id, now()],
        )?;
        if queued > 0 {
            return Ok(Some(true));
        }
        let running = db.execute(
            "UPDATE jobs SET cancel_requested = 1 WHERE id = ?1 AND state = 'running'",
            params![id],
        )?;
        Ok((running > 0).then_some(false))
    }

    /// A finished job's summary, the JSON text as the job wrote it.
    pub fn summary(&self, id: i64) -> StoreResult<Option<String>> {
        let text: Option<Option<String>> = self
            .db()
            .query_row("SELECT summary FROM jobs WHERE id = ?1", params![id], |r| {
                r.get(0)
            })
            .optional()?;
        Ok(text.flatten())
    }
}
