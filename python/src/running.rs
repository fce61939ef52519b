//! Long calls: the work runs on its own thread without the GIL while the caller's thread keeps
//! it, forwarding progress to the Python callback (at most every 50 ms, and the last one) and
//! notices to `warnings.warn`, and checking for Ctrl-C: a signal raises the run's stop signal,
//! the work ends where a stopped run ends (a checkpoint where it keeps them), and the caller
//! gets the `KeyboardInterrupt` back.

use std::sync::mpsc::{channel, RecvTimeoutError, Sender};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

use psonn::optim::stop::StopSignal;
use psonn::optim::{Observer, Progress};

/// How often the callback is called at most, and how often signals are checked.
const TICK: Duration = Duration::from_millis(50);

enum Report {
    Progress(Progress),
    Notice(String),
}

/// The worker's observer: everything goes to the caller's thread.
struct Forward(Sender<Report>);

impl Observer for Forward {
    fn progress(&mut self, p: Progress) {
        let _ = self.0.send(Report::Progress(p));
    }

    fn notice(&mut self, line: &str) {
        let _ = self.0.send(Report::Notice(line.to_string()));
    }
}

/// `progress(iteration, total, best)` for the latest progress.
fn call(progress: Option<&Bound<'_, PyAny>>, p: Progress) -> PyResult<()> {
    match progress {
        Some(f) => f.call1((p.iteration, p.total, p.best)).map(drop),
        None => Ok(()),
    }
}

/// Runs `work` on a thread; returns its result, and the `KeyboardInterrupt` (or the callback's
/// exception) that stopped it, if one did.
pub fn interruptible<R: Send>(
    py: Python<'_>,
    stop: &StopSignal,
    progress: Option<&Bound<'_, PyAny>>,
    work: impl FnOnce(&mut dyn Observer) -> R + Send,
) -> PyResult<(R, Option<PyErr>)> {
    let (tx, rx) = channel();
    // Locked by this thread only; the lock makes the receiver shareable with `detach`.
    let rx = Mutex::new(rx);
    std::thread::scope(|scope| {
        let worker = scope.spawn(move || work(&mut Forward(tx)));
        let mut interrupted: Option<PyErr> = None;
        let mut latest: Option<Progress> = None;
        let mut shown = Instant::now() - TICK;
        loop {
            let ended = match py.detach(|| match rx.lock() {
                Ok(rx) => rx.recv_timeout(TICK),
                Err(_) => Err(RecvTimeoutError::Disconnected),
            }) {
                Ok(Report::Progress(p)) => {
                    latest = Some(p);
                    false
                }
                Ok(Report::Notice(line)) => {
                    warn(py, &line)?;
                    false
                }
                Err(RecvTimeoutError::Timeout) => false,
                Err(RecvTimeoutError::Disconnected) => true,
            };
            if interrupted.is_none() {
                let due = shown.elapsed() >= TICK || ended;
                if let Some(p) = latest.filter(|_| due) {
                    latest = None;
                    shown = Instant::now();
                    if let Err(e) = call(progress, p) {
                        stop.raise();
                        interrupted = Some(e);
                    }
                }
                if let Err(e) = py.check_signals() {
                    stop.raise();
                    interrupted = Some(e);
                }
            }
            if ended {
                break;
            }
        }
        let result = py
            .detach(|| worker.join())
            .map_err(|_| PyRuntimeError::new_err("psonn's worker thread panicked"))?;
        Ok((result, interrupted))
    })
}

/// `line` as a `UserWarning` at the caller's line of code (`psonn._warn`: the first frame
/// outside the package).
pub fn warn(py: Python<'_>, line: &str) -> PyResult<()> {
    py.import("psonn")?
        .call_method1("_warn", (line.to_string(),))?;
    Ok(())
}
