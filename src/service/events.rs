//! Job events fanned out to every listener (server-sent event streams, the status page).

use serde::Serialize;
use tokio::sync::broadcast;

/// What happened to a job.
#[derive(Clone, Debug, Serialize)]
pub struct JobEvent {
    /// The job.
    pub job: i64,
    /// `progress`, `note`, `state` or `error`.
    pub event: &'static str,
    /// The event's fields.
    pub data: serde_json::Value,
}

/// The fan-out. Slow listeners miss old events (they are told so) rather than slow a job.
#[derive(Clone)]
pub struct Hub {
    sender: broadcast::Sender<JobEvent>,
}

impl Hub {
    /// A hub keeping the last 4096 events for slow listeners.
    pub fn new() -> Self {
        Self {
            sender: broadcast::channel(4096).0,
        }
    }

    /// Sends to whoever listens (nobody is fine).
    pub fn send(&self, job: i64, event: &'static str, data: serde_json::Value) {
        let _ = self.sender.send(JobEvent { job, event, data });
    }

    /// A new listener.
    pub fn subscribe(&self) -> broadcast::Receiver<JobEvent> {
        self.sender.subscribe()
    }
}
