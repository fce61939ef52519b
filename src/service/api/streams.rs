//! Server-sent event streams: one job's (`/v1/jobs/{id}/events`), and many jobs' on one
//! connection (`/v1/events`), so that a page following every unfinished job holds one of the
//! six connections a browser allows a host, not one per job.

use std::collections::BTreeSet;
use std::convert::Infallible;

use axum::extract::{Extension, Path, Query, State};
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures_util::stream::{self, Stream};
use futures_util::StreamExt;
use serde_json::{json, Value};
use tokio::sync::broadcast::error::RecvError;
use tokio::sync::broadcast::Receiver;

use super::super::events::JobEvent;
use super::super::http::Peer;
use super::super::store::JobState;
use super::budget::StreamPermit;
use super::{blocking, excerpt, find, ApiError, ApiResult, ApiState, ErrorBody};

/// Most jobs one `/v1/events?jobs=` stream names.
const MAX_STREAM_JOBS: usize = 1000;

/// Whether an event is the end of its job.
fn ends_its_job(e: &JobEvent) -> bool {
    e.event == "state"
        && e.data["state"]
            .as_str()
            .and_then(JobState::named)
            .is_some_and(JobState::is_terminal)
}

fn sse(name: &str, data: &Value) -> Event {
    Event::default()
        .event(name)
        .json_data(data)
        .unwrap_or_default()
}

/// A place in the stream budget for the request's peer (a request that did not come through
/// the server loop, as in a test of the router alone, counts as one unnamed peer).
fn stream_permit(api: &super::Api, peer: Option<Extension<Peer>>) -> ApiResult<StreamPermit> {
    let peer = peer.map_or(std::net::Ipv4Addr::UNSPECIFIED.into(), |p| p.0 .0);
    api.streams.take(peer)
}

/// `events` holding `permit` until the stream ends (or its client goes).
fn holding<S: Stream<Item = Result<Event, Infallible>>>(
    events: S,
    permit: StreamPermit,
) -> impl Stream<Item = Result<Event, Infallible>> {
    events.map(move |event| {
        let _held = &permit;
        event
    })
}

/// Which jobs a stream follows: the named ones until each has ended, or all of them (new
/// ones included) until the service shuts down.
enum Following {
    Jobs(BTreeSet<i64>),
    All,
}

/// The next event of a followed job, in the form `with_job` gives it; None at the end.
async fn next_event(
    rx: &mut Receiver<JobEvent>,
    following: &mut Following,
    with_job: bool,
) -> Option<Event> {
    loop {
        match rx.recv().await {
            Ok(e) if e.event == "shutdown" => return None,
            Ok(e) => {
                if let Following::Jobs(open) = following {
                    if !open.contains(&e.job) {
                        continue;
                    }
                    if ends_its_job(&e) {
                        open.remove(&e.job);
                    }
                }
                let mut data = e.data.clone();
                if with_job {
                    if let Value::Object(fields) = &mut data {
                        fields.insert("job".into(), json!(e.job));
                    }
                }
                return Some(sse(e.event, &data));
            }
            Err(RecvError::Lagged(n)) => return Some(sse("lagged", &json!({"missed": n}))),
            Err(RecvError::Closed) => return None,
        }
    }
}

/// The live part of a stream: followed jobs' events until none is left to follow.
fn live(
    rx: Receiver<JobEvent>,
    following: Following,
    with_job: bool,
) -> impl Stream<Item = Result<Event, Infallible>> {
    stream::unfold((rx, following), move |(mut rx, mut following)| async move {
        if matches!(&following, Following::Jobs(open) if open.is_empty()) {
            return None;
        }
        let event = next_event(&mut rx, &mut following, with_job).await?;
        Some((Ok(event), (rx, following)))
    })
}

/// Server-sent events of one job: its state now, then `progress`, `note`, `error` and
/// `state` events until it ends.
#[utoipa::path(get, path = "/v1/jobs/{id}/events", params(("id" = i64, Path)),
    responses((status = 200, content_type = "text/event-stream", body = String),
        (status = 429, description = "too many event streams open (64 in all, 8 from one address)", body = ErrorBody),
        (status = 404, body = ErrorBody)))]
pub(super) async fn job_events(
    State(api): ApiState,
    peer: Option<Extension<Peer>>,
    Path(id): Path<i64>,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let permit = stream_permit(&api, peer)?;
    // Subscribe before reading the state, so nothing between the two is missed.
    let receiver = api.shared.hub.subscribe();
    let shared = api.shared.clone();
    let job = blocking(move || find(&shared, id)).await?;
    let first = sse(
        "state",
        &json!({"state": job.state, "progress": job.progress}),
    );
    let open = if job.state.is_terminal() {
        BTreeSet::new()
    } else {
        BTreeSet::from([id])
    };
    let all =
        stream::once(async move { Ok(first) }).chain(live(receiver, Following::Jobs(open), false));
    Ok(Sse::new(holding(all, permit)).keep_alive(KeepAlive::default()))
}

/// The ids of `?jobs=1,2,3`.
fn job_ids(text: &str) -> ApiResult<BTreeSet<i64>> {
    let bad = |m: String| ApiError::new(StatusCode::BAD_REQUEST, m);
    let ids = text
        .split(',')
        .map(|id| {
            id.parse::<i64>().ok().filter(|id| *id > 0).ok_or_else(|| {
                bad(format!(
                    "jobs: expected job ids separated by commas, got '{}'",
                    excerpt(id, 40)
                ))
            })
        })
        .collect::<ApiResult<BTreeSet<i64>>>()?;
    if ids.len() > MAX_STREAM_JOBS {
        return Err(bad(format!(
            "jobs: {} ids, over the limit of {MAX_STREAM_JOBS}",
            ids.len()
        )));
    }
    Ok(ids)
}

/// Server-sent events of many jobs on one connection, each event's data naming its `job`.
/// With `?jobs=1,2,3`: each named job's state now, then their events until every one has
/// ended. Without: every job's events (jobs submitted later too) until the service stops.
#[utoipa::path(get, path = "/v1/events",
    params(("jobs" = Option<String>, Query, description = "job ids separated by commas (default: every job, new ones included)")),
    responses((status = 200, content_type = "text/event-stream", body = String),
        (status = 429, description = "too many event streams open (64 in all, 8 from one address)", body = ErrorBody),
        (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn jobs_events(
    State(api): ApiState,
    peer: Option<Extension<Peer>>,
    Query(query): Query<std::collections::HashMap<String, String>>,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let receiver = api.shared.hub.subscribe();
    let Some(text) = query.get("jobs") else {
        let permit = stream_permit(&api, peer)?;
        let all = live(receiver, Following::All, true);
        return Ok(Sse::new(holding(all, permit).boxed()).keep_alive(KeepAlive::default()));
    };
    let permit = stream_permit(&api, peer)?;
    let ids = job_ids(text)?;
    let shared = api.shared.clone();
    let named = ids.clone();
    let jobs: Vec<_> =
        blocking(move || named.iter().map(|id| find(&shared, *id)).collect()).await?;
    let firsts: Vec<Result<Event, Infallible>> = jobs
        .iter()
        .map(|job| {
            Ok(sse(
                "state",
                &json!({"job": job.id, "state": job.state, "progress": job.progress}),
            ))
        })
        .collect();
    let open = jobs
        .iter()
        .filter(|j| !j.state.is_terminal())
        .map(|j| j.id)
        .collect();
    let all = stream::iter(firsts).chain(live(receiver, Following::Jobs(open), true));
    Ok(Sse::new(holding(all, permit).boxed()).keep_alive(KeepAlive::default()))
}
