//! The budgets of the requests that hold a connection for long: event streams and uploads.
//! The server loop drops idle connections for new ones (`service::http`) but never a request in
//! flight, so what keeps short requests served while others flood is that the long ones have
//! bounds of their own: at most [`STREAMS`] event streams at once, [`STREAMS_PER_CLIENT`] from
//! one address, and at most [`UPLOADS`] request bodies being read or checked, with a weighted
//! budget of their announced sizes that bounds the memory their checks take. A request past a
//! budget is refused at once (429 or 503, with `Retry-After`) instead of waiting on a slot.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::http::StatusCode;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::ApiError;

/// Most event streams open at once.
pub const STREAMS: usize = 64;
/// Most event streams open at once from one address (a page holds one).
pub const STREAMS_PER_CLIENT: usize = 8;
/// Most request bodies being read or checked at once; past it a submission is refused.
pub const UPLOADS: usize = 32;

/// Open event streams, in total and per address.
#[derive(Default)]
pub struct StreamBudget {
    open: Mutex<HashMap<IpAddr, usize>>,
}

/// One open event stream; dropping it (the stream's end) frees its place.
pub struct StreamPermit {
    budget: Arc<StreamBudget>,
    peer: IpAddr,
}

impl StreamBudget {
    /// A place for a stream from `peer`, or the refusal (429) saying which bound is reached.
    pub fn take(self: &Arc<Self>, peer: IpAddr) -> Result<StreamPermit, ApiError> {
        let mut open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        let total: usize = open.values().sum();
        let mine = open.get(&peer).copied().unwrap_or(0);
        let refusal = if total >= STREAMS {
            Some(format!(
                "{total} event streams are open, the service's limit; close one or retry later"
            ))
        } else if mine >= STREAMS_PER_CLIENT {
            Some(format!(
                "{mine} event streams are open from {peer}, the limit for one address ({STREAMS_PER_CLIENT}); /v1/events follows many jobs on one stream"
            ))
        } else {
            None
        };
        if let Some(message) = refusal {
            return Err(ApiError::new(StatusCode::TOO_MANY_REQUESTS, message).retry_after(5));
        }
        *open.entry(peer).or_insert(0) += 1;
        Ok(StreamPermit {
            budget: self.clone(),
            peer,
        })
    }
}

impl Drop for StreamPermit {
    fn drop(&mut self) {
        let mut open = self.budget.open.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(n) = open.get_mut(&self.peer) {
            *n -= 1;
            if *n == 0 {
                open.remove(&self.peer);
            }
        }
    }
}

/// Request bodies in progress: a count, and the announced bytes of those being read and
/// checked (a check holds its data several times over while it parses it).
pub struct UploadBudget {
    uploads: Arc<Semaphore>,
    kib: Arc<Semaphore>,
    capacity_kib: u32,
}

/// One body in progress; dropped when its request is checked (queued or refused).
pub struct UploadPermit {
    _upload: OwnedSemaphorePermit,
    _kib: OwnedSemaphorePermit,
}

impl UploadBudget {
    /// A budget of `capacity` announced bytes at once: a body of `capacity` is read and checked
    /// alone, smaller ones side by side.
    pub fn new(capacity: usize) -> Self {
        let capacity_kib = capacity.div_ceil(1024).clamp(1, u32::MAX as usize) as u32;
        Self {
            uploads: Arc::new(Semaphore::new(UPLOADS)),
            kib: Arc::new(Semaphore::new(capacity_kib as usize)),
            capacity_kib,
        }
    }

    /// A place for a body of `announced` bytes, waiting up to `wait` for the bytes budget;
    /// refused (503) at once when [`UPLOADS`] bodies are in progress, or when the wait ends.
    pub async fn take(&self, announced: usize, wait: Duration) -> Result<UploadPermit, ApiError> {
        let busy = || {
            ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                format!(
                    "{UPLOADS} request bodies are being received or checked, the service's limit; submit again shortly"
                ),
            )
            .retry_after(1)
        };
        let upload = self
            .uploads
            .clone()
            .try_acquire_owned()
            .map_err(|_| busy())?;
        let kib = (announced.div_ceil(1024).max(1) as u32).min(self.capacity_kib);
        let kib = tokio::time::timeout(wait, self.kib.clone().acquire_many_owned(kib))
            .await
            .map_err(|_| busy())?
            .map_err(|_| busy())?;
        Ok(UploadPermit {
            _upload: upload,
            _kib: kib,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_bounded_per_address_and_freed_when_dropped() {
        let budget = Arc::new(StreamBudget::default());
        let me: IpAddr = [127, 0, 0, 1].into();
        let permits: Vec<_> = (0..STREAMS_PER_CLIENT)
            .map(|_| budget.take(me).ok().expect("under the bound"))
            .collect();
        assert!(budget.take(me).is_err());
        assert!(budget.take([127, 0, 0, 2].into()).is_ok());
        drop(permits);
        assert!(budget.take(me).is_ok());
    }

    #[test]
    fn streams_are_bounded_in_total() {
        let budget = Arc::new(StreamBudget::default());
        let permits: Vec<_> = (0..STREAMS)
            .map(|k| budget.take([10, 0, (k / 256) as u8, k as u8].into()))
            .collect::<Result<_, _>>()
            .ok()
            .expect("under the bound");
        assert!(budget.take([10, 1, 0, 0].into()).is_err());
        drop(permits);
    }

    #[tokio::test]
    async fn a_large_body_waits_for_the_bytes_budget_and_the_count_is_refused_at_once() {
        let budget = UploadBudget::new(100 << 10);
        let big = budget.take(80 << 10, Duration::from_secs(1)).await;
        assert!(big.is_ok());
        // 30 KiB more does not fit beside 80 of 100: it waits, and past its wait it is refused.
        let waited = budget.take(30 << 10, Duration::from_millis(50)).await;
        assert!(waited.is_err());
        drop(big);
        assert!(budget
            .take(30 << 10, Duration::from_millis(50))
            .await
            .is_ok());
        let held: Vec<_> = futures_util::future::join_all(
            (0..UPLOADS).map(|_| budget.take(1, Duration::from_millis(50))),
        )
        .await;
        assert!(held.iter().all(Result::is_ok));
        assert!(budget.take(1, Duration::from_secs(5)).await.is_err());
    }
}
