//! The HTTP server loop: the API's router on hyper, with what a service open to slow or hostile
//! clients needs and `axum::serve` does not expose: a deadline for a request's headers (a
//! client that opens a connection and sends half a request is dropped), a cap on the
//! connections served at once that slow clients cannot fill (at the cap, a new connection
//! takes the place of the oldest one that has not yet sent a request), and a graceful shutdown
//! that lets answers in flight finish.

use std::collections::BTreeMap;
use std::future::Future;
use std::pin::pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::Router;
use hyper::body::Incoming;
use hyper::service::Service;
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto::Builder;
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use tokio::net::TcpListener;
use tokio::sync::{oneshot, Notify};

/// Most connections served at once; past it the oldest that has sent no request yet is dropped
/// for the new one, and when every one has, new ones wait in the listen backlog.
pub const MAX_CONNECTIONS: usize = 512;
/// How long a failed accept (out of file descriptors) waits before the next.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(50);

/// A connection being served: whether it has sent a request, and how to drop it.
struct Open {
    asked: Arc<AtomicBool>,
    drop: oneshot::Sender<()>,
}

/// The connections being served, oldest first.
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

    /// Whether `id` may be served now: under the cap, or once the oldest connection that has
    /// sent no request was dropped for it.
    fn admit(&self, id: u64) -> bool {
        let mut open = self.lock();
        if open.len() <= MAX_CONNECTIONS {
            return true;
        }
        let idle = open
            .iter()
            .find(|(k, c)| **k != id && !c.asked.load(Ordering::Relaxed))
            .map(|(k, _)| *k);
        match idle.and_then(|k| open.remove(&k)) {
            Some(oldest) => {
                let _ = oldest.drop.send(());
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

/// The router as a hyper service that marks its connection as having sent a request.
#[derive(Clone)]
struct Marked {
    inner: TowerToHyperService<Router>,
    asked: Arc<AtomicBool>,
}

impl Service<hyper::Request<Incoming>> for Marked {
    type Response = <TowerToHyperService<Router> as Service<hyper::Request<Incoming>>>::Response;
    type Error = <TowerToHyperService<Router> as Service<hyper::Request<Incoming>>>::Error;
    type Future = <TowerToHyperService<Router> as Service<hyper::Request<Incoming>>>::Future;

    fn call(&self, request: hyper::Request<Incoming>) -> Self::Future {
        self.asked.store(true, Ordering::Relaxed);
        self.inner.call(request)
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
    let mut shutdown = pin!(shutdown);
    let mut builder = Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        .header_read_timeout(header_timeout);
    let mut next_id = 0u64;
    loop {
        let stream = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => stream,
                Err(_) => {
                    tokio::time::sleep(ACCEPT_BACKOFF).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let id = next_id;
        next_id += 1;
        let asked = Arc::new(AtomicBool::new(false));
        let (drop_tx, drop_rx) = oneshot::channel();
        connections.lock().insert(
            id,
            Open {
                asked: asked.clone(),
                drop: drop_tx,
            },
        );
        // At the cap with every connection busy: wait for one to close (the new one waits
        // unserved, as it would in the backlog).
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
        let service = Marked {
            inner: TowerToHyperService::new(app.clone()),
            asked,
        };
        let connection = builder
            .serve_connection(TokioIo::new(stream), service)
            .into_owned();
        let connection = graceful.watch(connection);
        let connections = connections.clone();
        tokio::spawn(async move {
            // Dropped for a newer connection: it never sent a request, so nothing is cut off.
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
