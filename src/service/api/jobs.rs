//! The job routes: list, look up, submit (within the limits) and cancel.

use std::time::Duration;

use axum::extract::{Path, Query, Request, State};
use axum::http::{header, StatusCode};
use axum::Json;
use serde_json::{json, Value};

use super::super::excerpt;
use super::super::request::JobRequest;
use super::super::store::{JobPage, JobProgress, JobRecord, JobState};
use super::super::worker::Shared;
use super::*;

/// Jobs in a page when no `limit` is given…
pub(super) const DEFAULT_PAGE: usize = 100;
/// …and at most.
pub(super) const MAX_PAGE: usize = 1000;

/// `?state=&kind=&after=&limit=`: which jobs a listing shows.
pub(super) fn job_page(query: &std::collections::HashMap<String, String>) -> ApiResult<JobPage> {
    let bad = |m: String| ApiError::new(StatusCode::BAD_REQUEST, m);
    let mut page = JobPage {
        limit: DEFAULT_PAGE,
        ..JobPage::default()
    };
    for (name, value) in query {
        match name.as_str() {
            "state" => {
                page.state = Some(one_of(
                    "state",
                    value,
                    &JobState::ALL.map(JobState::as_str),
                )?);
            }
            "kind" => {
                page.kind = Some(one_of("kind", value, &super::super::request::KINDS)?);
            }
            "after" => {
                page.after = value
                    .parse()
                    .ok()
                    .filter(|a: &i64| *a >= 0)
                    .ok_or_else(|| {
                        bad(format!(
                            "after: expected a job id, got '{}'",
                            excerpt(value, 40)
                        ))
                    })?;
            }
            "limit" => {
                page.limit = value
                    .parse()
                    .ok()
                    .filter(|l| (1..=MAX_PAGE).contains(l))
                    .ok_or_else(|| {
                        bad(format!(
                            "limit: expected 1 to {MAX_PAGE}, got '{}'",
                            excerpt(value, 40)
                        ))
                    })?;
            }
            // A token in the address is the authorisation's business (refused here with a token
            // configured, ignored without one), not a filter; other names are refused before
            // routing (`guard::well_formed`).
            _ => {}
        }
    }
    Ok(page)
}

#[utoipa::path(get, path = "/v1/jobs",
    params(
        ("state" = Option<String>, Query, description = "queued, running, finished, failed or cancelled"),
        ("kind" = Option<String>, Query, description = "train, sweep, identify, reproduce or tune"),
        ("after" = Option<i64>, Query, description = "only ids above this one"),
        ("limit" = Option<usize>, Query, description = "at most this many, 1 to 1000 (default 100)"),
    ),
    responses((status = 200, body = [JobRecord]), (status = 400, body = ErrorBody)))]
pub(super) async fn list(
    State(api): ApiState,
    // Unknown and repeated parameters were refused before routing (`guard::well_formed`).
    Query(query): Query<std::collections::HashMap<String, String>>,
) -> ApiResult<Json<Vec<JobRecord>>> {
    let page = job_page(&query)?;
    let shared = api.shared.clone();
    blocking(move || shared.store.list(&page).map_err(ApiError::storage))
        .await
        .map(Json)
}

#[utoipa::path(get, path = "/v1/jobs/{id}", params(("id" = i64, Path)),
    responses((status = 200, body = JobRecord), (status = 404, body = ErrorBody)))]
pub(super) async fn job(State(api): ApiState, Path(id): Path<i64>) -> ApiResult<Json<JobRecord>> {
    let shared = api.shared.clone();
    blocking(move || find(&shared, id)).await.map(Json)
}

/// Removes an ended job (`?purge=true`).
pub(super) fn purge_job(
    shared: &Shared,
    id: i64,
    state: JobState,
) -> ApiResult<(StatusCode, Json<Value>)> {
    let purged = shared
        .purge(id)
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    if !purged {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            format!(
                "job {id} is {}; only an ended job can be purged (cancel it first)",
                state_name(state)
            ),
        ));
    }
    Ok((StatusCode::OK, Json(json!({"id": id, "purged": true}))))
}

#[utoipa::path(post, path = "/v1/jobs",
    request_body(content = Object, description = "{\"kind\": train|sweep|identify|reproduce|tune, …the command's flags}"),
    responses((status = 201, body = JobRecord), (status = 400, body = ErrorBody),
        (status = 403, body = ErrorBody), (status = 413, body = ErrorBody)))]
pub(super) async fn submit(
    State(api): ApiState,
    request: Request,
) -> ApiResult<(StatusCode, Json<JobRecord>)> {
    let announced = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<usize>().ok());
    let limit = api.limits.body_bytes;
    if announced.is_some_and(|n| n > limit) {
        return Err(over_the_body_limit(limit));
    }
    // Held until the request is checked: the body and what its check makes of it.
    let _upload = api
        .uploads
        .take(announced.unwrap_or(limit), api.body_timeout)
        .await?;
    let body = receive_body(&api, request.into_body(), limit).await?;
    let request = JobRequest::parse(&body)?;
    let api2 = api.clone();
    let record = blocking(move || queue(&api2, request)).await?;
    api.shared.ring();
    Ok((StatusCode::CREATED, Json(record)))
}

fn over_the_body_limit(limit: usize) -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        format!("request body over the service's limit of {limit} bytes (psonn serve --max-body)"),
    )
}

/// A request's body, at most `limit` bytes. A client that sends it slowly is cut off, not
/// waited for: the whole body within `--body-timeout`, and after its first second at least
/// `--min-body-rate` bytes a second on average, so a trickle holds its connection for about a
/// second, not the whole timeout.
async fn receive_body(api: &Api, body: axum::body::Body, limit: usize) -> ApiResult<Vec<u8>> {
    use futures_util::StreamExt;
    const GRACE: Duration = Duration::from_secs(1);
    let start = tokio::time::Instant::now();
    let timeout = start + api.body_timeout;
    let rate = api.min_body_rate;
    let mut chunks = body.into_data_stream();
    let mut received = Vec::new();
    loop {
        // The moment the bytes so far fall behind the rate, or the whole timeout.
        let behind = if rate == 0 {
            timeout
        } else {
            let seconds = received.len() as f64 / rate as f64;
            start + GRACE + Duration::from_secs_f64(seconds.min(1e6))
        };
        let deadline = behind.min(timeout);
        let next = match tokio::time::timeout_at(deadline, chunks.next()).await {
            Ok(next) => next,
            Err(_) if deadline == timeout => {
                return Err(ApiError::new(
                    StatusCode::REQUEST_TIMEOUT,
                    format!(
                        "the request body did not arrive within {} s (psonn serve --body-timeout)",
                        api.body_timeout.as_secs_f64()
                    ),
                ))
            }
            Err(_) => {
                return Err(ApiError::new(
                    StatusCode::REQUEST_TIMEOUT,
                    format!(
                        "the request body arrived slower than {rate} bytes/s ({} bytes in {:.1} s; psonn serve --min-body-rate)",
                        received.len(),
                        start.elapsed().as_secs_f64()
                    ),
                ))
            }
        };
        match next {
            None => return Ok(received),
            Some(Ok(chunk)) => {
                if received.len() + chunk.len() > limit {
                    return Err(over_the_body_limit(limit));
                }
                received.extend_from_slice(&chunk);
            }
            Some(Err(e)) => {
                return Err(ApiError::new(
                    StatusCode::BAD_REQUEST,
                    format!("the request body could not be read: {e}"),
                ))
            }
        }
    }
}

/// Checks a request as the CLI would (its data loaded, every value validated), against the
/// limits, then queues it.
pub(super) fn queue(api: &Api, request: JobRequest) -> ApiResult<JobRecord> {
    let store = &api.shared.store;
    let waiting = store.queued().map_err(ApiError::storage)?;
    if waiting >= api.limits.queued {
        return Err(ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!(
                "{waiting} jobs are waiting, the service's limit (psonn serve --max-queued); submit again when some have run"
            ),
        ));
    }
    // Checked in a staging folder first, so a refused request takes no job number.
    let dir = api.shared.staging_dir();
    let checked = (|| -> ApiResult<u64> {
        std::fs::create_dir_all(&dir).map_err(|e| {
            ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                format!("{}: {e}", dir.display()),
            )
        })?;
        for inline in &request.inline {
            let text = inline.text.as_deref().unwrap_or_default();
            psonn::report::output::write_atomic(&dir.join(inline.name()), text.as_bytes())
                .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
        }
        let command = request.command(&dir, &[])?;
        let workload = command.check().map_err(|e| {
            let status = if e.is_bad_input() {
                StatusCode::BAD_REQUEST
            } else {
                StatusCode::INTERNAL_SERVER_ERROR
            };
            ApiError::new(status, crate::commands::describe_to_service(&e))
        })?;
        within_limits(&api.limits, &workload)?;
        Ok(workload.steps)
    })();
    let steps = match checked {
        Ok(steps) => steps,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&dir);
            return Err(e.without_path(&dir));
        }
    };
    let id = store
        .reserve(&request.kind, &request.stored())
        .map_err(ApiError::storage)?;
    let job_dir = api.shared.job_dir(id);
    let moved = job_dir
        .parent()
        .map_or(Ok(()), std::fs::create_dir_all)
        .and_then(|()| std::fs::rename(&dir, &job_dir));
    if let Err(e) = moved {
        let _ = std::fs::remove_dir_all(&dir);
        store.release(id).map_err(ApiError::storage)?;
        return Err(ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("{}: {e}", job_dir.display()),
        ));
    }
    // A queued job shows the steps it will count (0/5000), not 0/0.
    if steps > 0 {
        let progress = JobProgress {
            done: 0,
            total: u32::try_from(steps).unwrap_or(u32::MAX),
            best: None,
        };
        store.progress(id, progress).map_err(ApiError::storage)?;
    }
    store.enqueue(id).map_err(ApiError::storage)?;
    api.shared
        .hub
        .send(id, "state", json!({"state": JobState::Queued}));
    find(&api.shared, id)
}

pub(super) fn within_limits(
    limits: &Limits,
    w: &crate::commands::session::Workload,
) -> ApiResult<()> {
    let too_large = |m: String| ApiError::new(StatusCode::PAYLOAD_TOO_LARGE, m);
    if w.size() > limits.size {
        return Err(too_large(format!(
            "the job's size, particles × parameters × samples = {} × {} × {} = {}, is over the service's limit of {} (psonn serve --max-size)",
            w.particles, w.params, w.samples, w.size(), limits.size
        )));
    }
    if w.runs > limits.cells {
        return Err(too_large(format!(
            "the sweep has {} cells, over the service's limit of {} (psonn serve --max-cells)",
            w.runs, limits.cells
        )));
    }
    // A whole job may do what one job of the largest size may do over the most iterations.
    let most_work = limits.size.saturating_mul(limits.iterations);
    if w.total_work() > most_work {
        return Err(too_large(format!(
            "the job's work, particles × parameters × samples × iterations over all its runs = {}, is over the service's limit of {} (--max-size × --max-iterations)",
            w.total_work(),
            most_work
        )));
    }
    if w.iterations > limits.iterations {
        return Err(too_large(format!(
            "the job runs {} iterations, over the service's limit of {} (psonn serve --max-iterations)",
            w.iterations, limits.iterations
        )));
    }
    if w.bytes() > limits.memory_bytes {
        return Err(too_large(format!(
            "the job needs {} bytes of memory but the service allows {} per job (psonn serve --max-memory)",
            w.bytes(),
            limits.memory_bytes
        )));
    }
    Ok(())
}

/// `DELETE /v1/jobs/{id}`: cancels a queued or running job; with `?purge=true`, removes an
/// ended job's rows and folder.
#[utoipa::path(delete, path = "/v1/jobs/{id}",
    params(("id" = i64, Path), ("purge" = Option<bool>, Query, description = "remove an ended job")),
    responses((status = 200, body = Object), (status = 202, body = Object),
        (status = 400, body = ErrorBody, description = "purge is not true or false"),
        (status = 404, body = ErrorBody), (status = 409, body = ErrorBody)))]
pub(super) async fn cancel(
    State(api): ApiState,
    Path(id): Path<i64>,
    Query(query): Query<std::collections::HashMap<String, String>>,
) -> ApiResult<(StatusCode, Json<Value>)> {
    let purge = match query.get("purge").map(String::as_str) {
        None | Some("false") => false,
        Some("true") => true,
        Some(other) => {
            return Err(ApiError::new(
                StatusCode::BAD_REQUEST,
                format!(
                    "purge: expected true or false, got '{}'",
                    excerpt(other, 40)
                ),
            ))
        }
    };
    let shared = api.shared.clone();
    blocking(move || {
        let job = find(&shared, id)?;
        if purge {
            return purge_job(&shared, id, job.state);
        }
        match shared.store.cancel(id).map_err(ApiError::storage)? {
            Some(true) => {
                shared
                    .hub
                    .send(id, "state", json!({"state": JobState::Cancelled}));
                Ok((
                    StatusCode::OK,
                    Json(json!({"id": id, "state": JobState::Cancelled})),
                ))
            }
            Some(false) => {
                shared.stop(id);
                Ok((
                    StatusCode::ACCEPTED,
                    Json(json!({"id": id, "state": JobState::Running, "cancel_requested": true})),
                ))
            }
            None => Err(ApiError::new(
                StatusCode::CONFLICT,
                format!("job {id} is already {}", state_name(job.state)),
            )),
        }
    })
    .await
}

pub(super) fn state_name(s: JobState) -> String {
    serde_json::to_value(s)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}
