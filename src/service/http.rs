//! The HTTP server loop: the API's router on hyper, with what a service open to slow or hostile
//! clients needs and `axum::serve` does not expose: a deadline for a request's headers (a
//! client that opens a connection and sends half a request is dropped), a cap on the
//! connections served at once that idle clients cannot fill (at the cap, a new connection
//! takes the place of the one that has been idle longest: no request in flight, the oldest
//! last activity), each request's peer address for the API's budgets, and a graceful shutdown
//! that lets answers in flight finish.
//!
//! A connection is busy from a request's start until its answer's body has ended (an event
//! stream's whole life), so the connections that cannot be dropped are the requests in flight;
//! the API bounds the long ones (event streams, uploads) with budgets of their own
//! (`api::budget`), and the rest of the cap is always free for short requests.

use std::collections::BTreeMap;
use std::convert::Infallible;
use std::future::Future;
use std::net::IpAddr;
use std::pin::{pin, Pin};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::Router;
use hyper::body::Incoming;
use hyper::service::Service;
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto::Builder;
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use tokio::net::TcpListener;
use tokio::sync::{oneshot, Notify};

/// Most connections served at once; past it the one idle longest is dropped for the new one,
/// and when every one is busy, new ones wait in the listen backlog.
pub const MAX_CONNECTIONS: usize = 512;
/// How long a failed accept (out of file descriptors) waits before the next.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(50);

/// The address a request came from (a request extension every handler can read).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Peer(pub IpAddr);

/// A connection's activity: its requests in flight, answers included, and when it last started
/// or ended one (milliseconds since the server started).
struct Activity {
    in_flight: AtomicUsize,
    last: AtomicU64,
    epoch: Instant,
}

impl Activity {
    fn new(epoch: Instant) -> Self {
        let activity = Self {
            in_flight: AtomicUsize::new(0),
            last: AtomicU64::new(0),
            epoch,
        };
        activity.touch();
        activity
    }

    fn touch(&self) {
        let ms = self.epoch.elapsed().as_millis() as u64;
        self.last.store(ms, Ordering::Relaxed);
    }

    /// None while a request is in flight, else when it was last active.
    fn idle_since(&self) -> Option<u64> {
        (self.in_flight.load(Ordering::Acquire) == 0).then(|| self.last.load(Ordering::Relaxed))
    }
}

/// One request in flight on its connection, until dropped (its answer's body ended, or the
/// request was abandoned).
struct InFlight(Arc<Activity>);

impl InFlight {
    fn begin(activity: &Arc<Activity>) -> Self {
        activity.touch();
        activity.in_flight.fetch_add(1, Ordering::AcqRel);
        Self(activity.clone())
    }
}

impl Drop for InFlight {
    fn drop(&mut self) {
        self.0.touch();
        self.0.in_flight.fetch_sub(1, Ordering::AcqRel);
    }
}

/// An answer's body that keeps its request in flight until it ends.
struct Tracked {
    inner: Body,
    _in_flight: InFlight,
}

impl http_body::Body for Tracked {
    type Data = <Body as http_body::Body>::Data;
    type Error = <Body as http_body::Body>::Error;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Self::Data>, Self::Error>>> {
        Pin::new(&mut self.get_mut().inner).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.inner.size_hint()
    }
}

/// A connection being served: its activity, and how to drop it.
struct Open {
    activity: Arc<Activity>,
    drop: oneshot::Sender<()>,
}

/// The connections being served, by id.
#[derive(Default)]
struct Connections {
    open: Mutex<BTreeMap<u64, Open>>,
    /// Rung when one closes.
    closed: Notify,
}

impl Connections {
    fn lock(&self) -> std::sync::MutexGuard<'_, BTreeMap<u64, Open>> {
        self.open.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Whether `id` may be served now: under the cap, or once the connection idle longest (no
    /// request in flight, the oldest last activity; never `id` itself) was dropped for it.
    fn admit(&self, id: u64) -> bool {
        let mut open = self.lock();
        if open.len() <= MAX_CONNECTIONS {
            return true;
        }
        let idlest = open
            .iter()
            .filter(|(k, _)| **k != id)
            .filter_map(|(k, c)| c.activity.idle_since().map(|since| (since, *k)))
            .min()
            .map(|(_, k)| k);
        match idlest.and_then(|k| open.remove(&k)) {
            Some(dropped) => {
                let _ = dropped.drop.send(());
                true
            }
            None => false,
        }
    }

    fn close(&self, id: u64) {
        self.lock().remove(&id);
        self.closed.notify_waiters();
    }
}

/// The router as a hyper service that follows its connection's requests and tells each
/// request its peer.
#[derive(Clone)]
struct Followed {
    inner: TowerToHyperService<Router>,
    activity: Arc<Activity>,
    peer: Peer,
}

type Answer = hyper::Response<Body>;

impl Service<hyper::Request<Incoming>> for Followed {
    type Response = Answer;
    type Error = Infallible;
    type Future = Pin<Box<dyn Future<Output = Result<Answer, Infallible>> + Send>>;

    fn call(&self, mut request: hyper::Request<Incoming>) -> Self::Future {
        request.extensions_mut().insert(self.peer);
        let in_flight = InFlight::begin(&self.activity);
        let answer = self.inner.call(request);
        Box::pin(async move {
            let answer = answer.await?;
            Ok(answer.map(|inner| {
                Body::new(Tracked {
                    inner,
                    _in_flight: in_flight,
                })
            }))
        })
    }
}

/// Serves `app` on `listener` until `shutdown` completes, then lets open connections finish.
/// A client gets `header_timeout` to send a request's headers (on a kept-alive connection, to
/// start its next request).
pub async fn serve(
    listener: TcpListener,
    app: Router,
    header_timeout: Duration,
    shutdown: impl Future<Output = ()>,
) {
    let graceful = GracefulShutdown::new();
    let connections = Arc::new(Connections::default());
    let epoch = Instant::now();
    let mut shutdown = pin!(shutdown);
    let mut builder = Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        .header_read_timeout(header_timeout);
    let mut next_id = 0u64;
    loop {
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(accepted) => accepted,
                Err(_) => {
                    tokio::time::sleep(ACCEPT_BACKOFF).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let id = next_id;
        next_id += 1;
        let activity = Arc::new(Activity::new(epoch));
        let (drop_tx, drop_rx) = oneshot::channel();
        connections.lock().insert(
            id,
            Open {
                activity: activity.clone(),
                drop: drop_tx,
            },
        );
        // At the cap with every connection busy: wait for one to close or go idle (the new one
        // waits unserved, as it would in the backlog).
        while !connections.admit(id) {
            let closed = connections.closed.notified();
            tokio::select! {
                () = closed => {}
                () = tokio::time::sleep(ACCEPT_BACKOFF) => {}
                () = &mut shutdown => {
                    drop(listener);
                    graceful.shutdown().await;
                    return;
                }
            }
        }
        let service = Followed {
            inner: TowerToHyperService::new(app.clone()),
            activity,
            peer: Peer(peer.ip()),
        };
        let connection = builder
            .serve_connection(TokioIo::new(stream), service)
            .into_owned();
        let connection = graceful.watch(connection);
        let connections = connections.clone();
        tokio::spawn(async move {
            // Dropped for a newer connection: it had no request in flight, so nothing is cut
            // off but the wait for its next one.
            tokio::select! {
                _ = connection => {}
                _ = drop_rx => {}
            }
            connections.close(id);
        });
    }
    drop(listener);
    graceful.shutdown().await;
}
