//! The HTTP API: the router and what its handlers share. One file a part: the budgets of long
//! requests (`budget`), errors (`error`), what every request passes (`guard`), the job routes (`jobs`), results and files (`results`),
//! event streams (`streams`), metrics (`metrics`) and the OpenAPI document (`openapi`).

mod budget;
mod error;
mod guard;
mod jobs;
mod metrics;
mod openapi;
mod results;
mod streams;

pub use budget::{StreamBudget, UploadBudget};
pub use error::ApiError;
use error::{json_errors, ErrorBody};
use guard::{access_log, authorise, security_headers, well_formed};
use jobs::{cancel, job, list, submit};
use metrics::metrics;
use openapi::openapi;
use results::{convergence, curves, file, result};

use std::sync::Arc;

use axum::extract::{DefaultBodyLimit, State};
use axum::http::{header, StatusCode};
use axum::middleware::{self};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use serde::Serialize;

use psonn::backend::BackendInfo;

use super::excerpt;
use super::page;
use super::store::JobRecord;
use super::worker::Shared;

/// Per-job limits: a job over one is refused (413) with the reason.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Largest request body, bytes.
    pub body_bytes: usize,
    /// Largest particles × parameters × samples.
    pub size: u64,
    /// Most iterations.
    pub iterations: u64,
    /// Most bytes a job may hold (swarm and data).
    pub memory_bytes: u64,
    /// Most runs in one job (a sweep's cells).
    pub cells: u64,
    /// Most jobs waiting in the queue.
    pub queued: u64,
}

/// What the handlers share.
pub struct Api {
    /// Queue, events, folders.
    pub shared: Arc<Shared>,
    /// What runs the jobs.
    pub backend: BackendInfo,
    /// Workers.
    pub workers: usize,
    /// Job limits.
    pub limits: Limits,
    /// The bearer token, when one is required.
    pub token: Option<String>,
    /// No access log.
    pub quiet: bool,
    /// How long a request body may take to arrive.
    pub body_timeout: std::time::Duration,
    /// The slowest a request body may arrive after its first second, bytes/s (0: no bound).
    pub min_body_rate: u64,
    /// Open event streams.
    pub streams: Arc<StreamBudget>,
    /// Request bodies in progress.
    pub uploads: UploadBudget,
}

type ApiState = State<Arc<Api>>;
type ApiResult<T> = Result<T, ApiError>;

/// Every route.
pub fn router(api: Arc<Api>) -> Router {
    let body_limit = api.limits.body_bytes;
    let v1 = Router::new()
        .route("/health", get(health))
        .route("/metrics", get(metrics))
        .route("/openapi.json", get(openapi))
        .route("/jobs", get(list).post(submit))
        .route("/jobs/{id}", get(job).delete(cancel))
        .route("/events", get(streams::jobs_events))
        .route("/jobs/{id}/events", get(streams::job_events))
        .route("/jobs/{id}/result", get(result))
        .route("/jobs/{id}/files/{name}", get(file))
        .route("/jobs/{id}/convergence.svg", get(convergence))
        .route("/jobs/{id}/curves", get(curves))
        .layer(middleware::from_fn_with_state(api.clone(), authorise))
        .layer(DefaultBodyLimit::max(body_limit));
    Router::new()
        .route("/", get(status_page))
        // The page has no icon; a browser asks anyway, and gets an empty answer, not a 404.
        .route("/favicon.ico", get(|| async { StatusCode::NO_CONTENT }))
        .nest("/v1", v1)
        .fallback(|| async { ApiError::new(StatusCode::NOT_FOUND, "no such route") })
        .layer(middleware::from_fn(well_formed))
        .layer(middleware::map_response(json_errors))
        .layer(middleware::map_response(security_headers))
        .layer(middleware::from_fn_with_state(api.clone(), access_log))
        .with_state(api)
}

/// The status page, allowed to run its own inline script and to reach this service only, and
/// not to be framed by another site.
async fn status_page() -> Response {
    let mut page = Html(page::STATUS_PAGE).into_response();
    page.headers_mut().insert(
        header::CONTENT_SECURITY_POLICY,
        header::HeaderValue::from_static(
            "default-src 'self'; img-src 'self' blob:; script-src 'unsafe-inline'; style-src 'unsafe-inline'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'",
        ),
    );
    page
}

/// `GET /v1/health`.
#[derive(Serialize, utoipa::ToSchema)]
pub struct Health {
    /// psonn's version.
    version: &'static str,
    /// What runs the jobs: kind, name, driver, graphics API, agreement with the CPU.
    #[schema(value_type = Object)]
    backend: BackendInfo,
    /// Jobs run at once.
    workers: usize,
}

#[utoipa::path(get, path = "/v1/health", responses((status = 200, body = Health)))]
async fn health(State(api): ApiState) -> Json<Health> {
    Json(Health {
        version: env!("CARGO_PKG_VERSION"),
        backend: api.backend.clone(),
        workers: api.workers,
    })
}

/// `value` of the query parameter `name` when it is one of `allowed`.
fn one_of(name: &str, value: &str, allowed: &[&str]) -> ApiResult<String> {
    if allowed.contains(&value) {
        return Ok(value.to_string());
    }
    Err(ApiError::new(
        StatusCode::BAD_REQUEST,
        format!(
            "{name}: expected one of {}, got '{}'",
            allowed.join(", "),
            excerpt(value, 40)
        ),
    ))
}

fn find(shared: &Shared, id: i64) -> ApiResult<JobRecord> {
    shared
        .store
        .get(id)
        .map_err(ApiError::storage)?
        .ok_or_else(|| ApiError::not_found(id))
}

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> ApiResult<T> + Send + 'static,
) -> ApiResult<T> {
    tokio::task::spawn_blocking(f).await.unwrap_or_else(|e| {
        Err(ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("handler failed: {e}"),
        ))
    })
}
