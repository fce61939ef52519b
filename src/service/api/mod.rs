//! The HTTP API: routes, the token check, JSON errors with the CLI's messages.

mod streams;

use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, FromRequest, Path, Query, Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use serde::Serialize;
use serde_json::value::RawValue;
use serde_json::{json, Value};

use psonn::backend::BackendInfo;

use super::excerpt;
use super::page;
use super::request::{JobRequest, Refusal};
use super::store::{JobPage, JobProgress, JobRecord, JobState, Tallies};
use super::worker::Shared;
use crate::terminal::note;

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
}

/// An error answer: `{"error": message}` with its status.
pub struct ApiError {
    status: StatusCode,
    message: String,
}

/// Longest error message in characters: a message that quotes a client's input (a field name,
/// a CSV header) never sends back more than an excerpt of it.
const MAX_ERROR_CHARS: usize = 500;

impl ApiError {
    /// The error with the server's folder `dir` taken out of its message: a client sees
    /// `data.csv`, not where the server keeps it.
    fn without_path(self, dir: &std::path::Path) -> Self {
        Self {
            message: super::without_path(&self.message, dir),
            ..self
        }
    }

    fn new(status: StatusCode, message: impl Into<String>) -> Self {
        Self {
            status,
            message: excerpt(&message.into(), MAX_ERROR_CHARS),
        }
    }

    fn not_found(id: i64) -> Self {
        Self::new(StatusCode::NOT_FOUND, format!("no job {id}"))
    }

    fn storage(e: rusqlite::Error) -> Self {
        note!("psonn serve: database: {e}");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, format!("database: {e}"))
    }
}

impl From<Refusal> for ApiError {
    fn from(r: Refusal) -> Self {
        Self::new(
            StatusCode::from_u16(r.status).unwrap_or(StatusCode::BAD_REQUEST),
            r.message,
        )
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = json!({"error": self.message, "code": self.status.as_u16()});
        (self.status, Json(body)).into_response()
    }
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
        .nest("/v1", v1)
        .fallback(|| async { ApiError::new(StatusCode::NOT_FOUND, "no such route") })
        .layer(middleware::map_response(json_errors))
        .layer(middleware::map_response(security_headers))
        .layer(middleware::from_fn_with_state(api.clone(), access_log))
        .with_state(api)
}

/// One line per request on stderr: method, path (never the query, where a token may be),
/// status and time taken; none under `--quiet`.
async fn access_log(State(api): ApiState, request: Request, next: Next) -> Response {
    if api.quiet {
        return next.run(request).await;
    }
    let (method, path) = (request.method().clone(), request.uri().path().to_string());
    let start = std::time::Instant::now();
    let response = next.run(request).await;
    note!(
        "psonn serve: {method} {} {} {:.1} ms",
        excerpt(&path, 200),
        response.status().as_u16(),
        start.elapsed().as_secs_f64() * 1e3
    );
    response
}

/// `GET /v1/metrics` in the Prometheus text format: jobs by state, the queue, finished jobs'
/// run time, the backend.
#[utoipa::path(get, path = "/v1/metrics",
    responses((status = 200, content_type = "text/plain", body = String)))]
async fn metrics(State(api): ApiState) -> ApiResult<Response> {
    let shared = api.shared.clone();
    let Tallies {
        states,
        finished: runs,
        run_seconds: seconds,
    } = blocking(move || shared.store.tallies().map_err(ApiError::storage)).await?;
    let mut text = String::new();
    let mut line = |s: String| {
        text.push_str(&s);
        text.push('\n');
    };
    line("# HELP psonn_jobs Jobs by state.".into());
    line("# TYPE psonn_jobs gauge".into());
    for state in ["queued", "running", "finished", "failed", "cancelled"] {
        let n = states
            .iter()
            .find(|(s, _)| s == state)
            .map_or(0, |(_, n)| *n);
        line(format!("psonn_jobs{{state=\"{state}\"}} {n}"));
    }
    line("# HELP psonn_queue_limit Most jobs that may wait (--max-queued).".into());
    line("# TYPE psonn_queue_limit gauge".into());
    line(format!("psonn_queue_limit {}", api.limits.queued));
    line("# HELP psonn_job_run_seconds Run time of finished jobs.".into());
    line("# TYPE psonn_job_run_seconds summary".into());
    line(format!("psonn_job_run_seconds_sum {seconds}"));
    line(format!("psonn_job_run_seconds_count {runs}"));
    line("# HELP psonn_workers Jobs run at once.".into());
    line("# TYPE psonn_workers gauge".into());
    line(format!("psonn_workers {}", api.workers));
    line("# HELP psonn_backend_info What runs the jobs.".into());
    line("# TYPE psonn_backend_info gauge".into());
    let label = |v: &str| v.replace('\\', "\\\\").replace('"', "\\\"");
    line(format!(
        "psonn_backend_info{{kind=\"{}\",name=\"{}\"}} 1",
        label(&api.backend.kind),
        label(&api.backend.name)
    ));
    let mut reply = text.into_response();
    reply.headers_mut().insert(
        header::CONTENT_TYPE,
        header::HeaderValue::from_static("text/plain; version=0.0.4"),
    );
    Ok(reply)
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

/// On every reply: no content-type sniffing, no referrer (a token in a page's address stays
/// on this machine).
async fn security_headers(mut response: Response) -> Response {
    let headers = response.headers_mut();
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        header::HeaderValue::from_static("nosniff"),
    );
    headers.insert(
        header::REFERRER_POLICY,
        header::HeaderValue::from_static("no-referrer"),
    );
    response
}

/// Every error reply in one shape, `{"error": …, "code": …}`, the framework's own rejections
/// included (a path that does not parse, a method a route does not take, a body over the
/// limit), their text cut to a short excerpt.
async fn json_errors(response: Response) -> Response {
    let status = response.status();
    let is_json = response
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    if !(status.is_client_error() || status.is_server_error()) || is_json {
        return response;
    }
    let (parts, body) = response.into_parts();
    let bytes = axum::body::to_bytes(body, 4096).await.unwrap_or_default();
    let text = String::from_utf8_lossy(&bytes);
    let message = match text.trim() {
        "" => status.canonical_reason().unwrap_or("error").to_lowercase(),
        text => excerpt(text, 200),
    };
    let mut reply = ApiError::new(status, message).into_response();
    if let Some(allow) = parts.headers.get(header::ALLOW) {
        reply.headers_mut().insert(header::ALLOW, allow.clone());
    }
    reply
}

/// Who may call the API. With a token: whoever presents it (`Authorization: Bearer …`, the
/// scheme in any case; `?token=` only on the event streams, which a page cannot give headers).
/// Without one the service is loopback-only, and trusts only its own machine's clients: a
/// loopback `Host` (a DNS-rebinding page names another) and, when a browser sends one, an
/// `Origin` of that same host (a page of another site submitting jobs).
async fn authorise(
    State(api): ApiState,
    Query(query): Query<std::collections::HashMap<String, String>>,
    headers: HeaderMap,
    request: Request,
    next: Next,
) -> Response {
    let Some(token) = &api.token else {
        return match same_machine(&headers) {
            Ok(()) => next.run(request).await,
            Err(why) => ApiError::new(StatusCode::FORBIDDEN, why).into_response(),
        };
    };
    let path = request.uri().path();
    // Health is public: a load balancer or a monitor asks it without credentials.
    if path == "/health" || path == "/v1/health" {
        return next.run(request).await;
    }
    let stream = is_event_stream(path);
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split_once(' '))
        .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
        .map(|(_, t)| t.trim())
        .or(query.get("token").filter(|_| stream).map(String::as_str));
    match given {
        Some(g) if same(g.as_bytes(), token.as_bytes()) => next.run(request).await,
        Some(_) => unauthorised("wrong token"),
        None => unauthorised("this service needs a bearer token (Authorization: Bearer …)"),
    }
}

/// True for `/events` and `/jobs/{id}/events` (under `/v1` or as the nested router sees it).
fn is_event_stream(path: &str) -> bool {
    let parts: Vec<&str> = path.trim_start_matches("/v1").split('/').collect();
    matches!(parts.as_slice(), ["", "events"])
        || matches!(parts.as_slice(), ["", "jobs", id, "events"] if id.parse::<i64>().is_ok())
}

/// True for `localhost`, a loopback IP address, with or without a port.
fn is_loopback_host(host: &str) -> bool {
    let name = match host.strip_prefix('[') {
        Some(rest) => rest.split(']').next().unwrap_or(""),
        None => match host.rsplit_once(':') {
            Some((name, port)) if port.bytes().all(|b| b.is_ascii_digit()) => name,
            _ => host,
        },
    };
    name.eq_ignore_ascii_case("localhost")
        || name
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// A request from this machine to this service: a loopback `Host`, and an `Origin`, if any, of
/// the same host.
fn same_machine(headers: &HeaderMap) -> Result<(), String> {
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    if !is_loopback_host(host) {
        return Err(format!(
            "Host '{}' is not a loopback name; without --token-file the service answers only requests addressed to localhost, 127.0.0.1 or [::1]",
            excerpt(host, 80)
        ));
    }
    if let Some(origin) = headers.get(header::ORIGIN) {
        let origin = origin.to_str().unwrap_or("");
        if origin != format!("http://{host}") {
            return Err(format!(
                "Origin '{}' is not this service's own (http://{host}); requests from other sites are refused",
                excerpt(origin, 80)
            ));
        }
    }
    Ok(())
}

fn unauthorised(message: &str) -> Response {
    let mut r = ApiError::new(StatusCode::UNAUTHORIZED, message).into_response();
    r.headers_mut().insert(
        header::WWW_AUTHENTICATE,
        header::HeaderValue::from_static("Bearer"),
    );
    r
}

/// Compares in time independent of where the first difference is.
fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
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

/// The API's OpenAPI document, generated from the handlers and types themselves.
#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "psonn serve",
        description = "PSO-NN training jobs: queue, events, results"
    ),
    paths(
        submit,
        list,
        job,
        cancel,
        streams::job_events,
        streams::jobs_events,
        result,
        file,
        convergence,
        curves,
        health,
        metrics,
        openapi
    ),
    components(schemas(
        JobRecord,
        JobState,
        JobProgress,
        JobResult,
        Health,
        ErrorBody,
        page::Curves,
        page::CurveSeries,
        page::CellPoint
    )),
    modifiers(&CommonAnswers)
)]
pub struct ApiDoc;

/// What every route may answer beside its own replies, added to each operation so that no
/// handler's list can forget one: 401 where a token is configured (every route but health),
/// 403 for a foreign `Host` or `Origin` without one, 400 for an `{id}` that is not a number,
/// 408 for a submission's body arriving too slowly; and the bearer scheme.
struct CommonAnswers;

impl utoipa::Modify for CommonAnswers {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{
            Http, HttpAuthScheme, SecurityRequirement, SecurityScheme,
        };
        use utoipa::openapi::{ContentBuilder, Ref, ResponseBuilder};
        let components = doc.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)),
        );
        let error = |what: &str| {
            ResponseBuilder::new()
                .description(what)
                .content(
                    "application/json",
                    ContentBuilder::new()
                        .schema(Some(Ref::from_schema_name("ErrorBody")))
                        .build(),
                )
                .build()
        };
        for (path, item) in doc.paths.paths.iter_mut() {
            let operations = [
                (false, item.get.as_mut()),
                (true, item.post.as_mut()),
                (false, item.delete.as_mut()),
            ];
            for (post, operation) in operations {
                let Some(operation) = operation else { continue };
                let mut add = |status: &str, what: &str| {
                    operation
                        .responses
                        .responses
                        .entry(status.to_string())
                        .or_insert_with(|| error(what).into());
                };
                add(
                    "403",
                    "without a token: a Host or Origin not of this machine",
                );
                if path.contains("{id}") {
                    add("400", "the job id is not a number");
                }
                if post {
                    add(
                        "408",
                        "the request body did not arrive in time (--body-timeout)",
                    );
                }
                if path != "/v1/health" {
                    add(
                        "401",
                        "a token is configured and the request lacks it or has another",
                    );
                    // The token is needed only where the service was started with one.
                    operation.security = Some(vec![
                        SecurityRequirement::new("bearer", Vec::<String>::new()),
                        SecurityRequirement::default(),
                    ]);
                }
            }
        }
    }
}

/// `GET /v1/openapi.json`: this API's OpenAPI 3 document.
#[utoipa::path(get, path = "/v1/openapi.json", responses((status = 200, body = Object)))]
async fn openapi() -> Json<utoipa::openapi::OpenApi> {
    Json(<ApiDoc as utoipa::OpenApi>::openapi())
}

/// An error reply.
#[derive(Serialize, utoipa::ToSchema)]
pub struct ErrorBody {
    /// What is wrong, naming the field or limit.
    error: String,
    /// The HTTP status.
    code: u16,
}

#[utoipa::path(get, path = "/v1/health", responses((status = 200, body = Health)))]
async fn health(State(api): ApiState) -> Json<Health> {
    Json(Health {
        version: env!("CARGO_PKG_VERSION"),
        backend: api.backend.clone(),
        workers: api.workers,
    })
}

/// Jobs in a page when no `limit` is given…
const DEFAULT_PAGE: usize = 100;
/// …and at most.
const MAX_PAGE: usize = 1000;

/// The states a job passes through, and the kinds of job.
const JOB_STATES: [&str; 5] = ["queued", "running", "finished", "failed", "cancelled"];
const JOB_KINDS: [&str; 4] = ["train", "sweep", "reproduce", "tune"];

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

/// A query's parameters by name: each of `known` (or `token`, the authorisation's business) at
/// most once. A repeated parameter is refused rather than one of its values kept.
fn unique_query(
    pairs: Vec<(String, String)>,
    known: &[&str],
) -> ApiResult<std::collections::HashMap<String, String>> {
    let bad = |m: String| ApiError::new(StatusCode::BAD_REQUEST, m);
    let mut query = std::collections::HashMap::new();
    for (name, value) in pairs {
        if name != "token" && !known.contains(&name.as_str()) {
            return Err(bad(format!(
                "unknown query parameter '{}' ({})",
                excerpt(&name, 40),
                known.join(", ")
            )));
        }
        if query.contains_key(&name) {
            return Err(bad(format!(
                "query parameter '{name}' given more than once"
            )));
        }
        query.insert(name, value);
    }
    Ok(query)
}

/// `?state=&kind=&after=&limit=`: which jobs a listing shows.
fn job_page(query: &std::collections::HashMap<String, String>) -> ApiResult<JobPage> {
    let bad = |m: String| ApiError::new(StatusCode::BAD_REQUEST, m);
    let mut page = JobPage {
        limit: DEFAULT_PAGE,
        ..JobPage::default()
    };
    for (name, value) in query {
        match name.as_str() {
            "state" => {
                page.state = Some(one_of("state", value, &JOB_STATES)?);
            }
            "kind" => {
                page.kind = Some(one_of("kind", value, &JOB_KINDS)?);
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
            // configured, ignored without one), not a filter; other names are refused by
            // `unique_query`.
            _ => {}
        }
    }
    Ok(page)
}

#[utoipa::path(get, path = "/v1/jobs",
    params(
        ("state" = Option<String>, Query, description = "queued, running, finished, failed or cancelled"),
        ("kind" = Option<String>, Query, description = "train, sweep, reproduce or tune"),
        ("after" = Option<i64>, Query, description = "only ids above this one"),
        ("limit" = Option<usize>, Query, description = "at most this many, 1 to 1000 (default 100)"),
    ),
    responses((status = 200, body = [JobRecord]), (status = 400, body = ErrorBody)))]
async fn list(
    State(api): ApiState,
    Query(query): Query<Vec<(String, String)>>,
) -> ApiResult<Json<Vec<JobRecord>>> {
    let page = job_page(&unique_query(query, &["state", "kind", "after", "limit"])?)?;
    let shared = api.shared.clone();
    blocking(move || shared.store.list(&page).map_err(ApiError::storage))
        .await
        .map(Json)
}

#[utoipa::path(get, path = "/v1/jobs/{id}", params(("id" = i64, Path)),
    responses((status = 200, body = JobRecord), (status = 404, body = ErrorBody)))]
async fn job(State(api): ApiState, Path(id): Path<i64>) -> ApiResult<Json<JobRecord>> {
    let shared = api.shared.clone();
    blocking(move || find(&shared, id)).await.map(Json)
}

/// Removes an ended job (`?purge=true`).
fn purge_job(shared: &Shared, id: i64, state: JobState) -> ApiResult<(StatusCode, Json<Value>)> {
    let purged = shared
        .purge(id)
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))?;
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

#[utoipa::path(post, path = "/v1/jobs",
    request_body(content = Object, description = "{\"kind\": train|sweep|reproduce|tune, …the command's flags}"),
    responses((status = 201, body = JobRecord), (status = 400, body = ErrorBody),
        (status = 403, body = ErrorBody), (status = 413, body = ErrorBody)))]
async fn submit(
    State(api): ApiState,
    request: Request,
) -> ApiResult<(StatusCode, Json<JobRecord>)> {
    // A client that announces a body and sends it slowly is cut off, not waited for.
    let read = tokio::time::timeout(api.body_timeout, Bytes::from_request(request, &())).await;
    let body: Result<Bytes, BytesRejection> = read.map_err(|_| {
        ApiError::new(
            StatusCode::REQUEST_TIMEOUT,
            format!(
                "the request body did not arrive within {} s (psonn serve --body-timeout)",
                api.body_timeout.as_secs_f64()
            ),
        )
    })?;
    let body = body.map_err(|r| {
        let status = r.status();
        let message = if status == StatusCode::PAYLOAD_TOO_LARGE {
            format!(
                "request body over the service's limit of {} bytes (psonn serve --max-body)",
                api.limits.body_bytes
            )
        } else {
            r.body_text()
        };
        ApiError::new(status, message)
    })?;
    let request = JobRequest::parse(&body)?;
    let api2 = api.clone();
    let record = blocking(move || queue(&api2, request)).await?;
    api.shared.ring();
    Ok((StatusCode::CREATED, Json(record)))
}

/// Checks a request as the CLI would (its data loaded, every value validated), against the
/// limits, then queues it.
fn queue(api: &Api, request: JobRequest) -> ApiResult<JobRecord> {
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
    let checked = (|| -> ApiResult<()> {
        std::fs::create_dir_all(&dir).map_err(|e| {
            ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                format!("{}: {e}", dir.display()),
            )
        })?;
        for (file, text) in &request.inline {
            let text = text.as_deref().unwrap_or_default();
            psonn::report::output::write_atomic(&dir.join(file.file), text.as_bytes())
                .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
        }
        let command = request.command(&dir, &[])?;
        let workload = command.check().map_err(|e| {
            let status = if e.is_bad_input() {
                StatusCode::BAD_REQUEST
            } else {
                StatusCode::INTERNAL_SERVER_ERROR
            };
            ApiError::new(status, crate::commands::describe(&e))
        })?;
        within_limits(&api.limits, &workload)
    })();
    if let Err(e) = checked {
        let _ = std::fs::remove_dir_all(&dir);
        return Err(e.without_path(&dir));
    }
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
    store.enqueue(id).map_err(ApiError::storage)?;
    api.shared
        .hub
        .send(id, "state", json!({"state": JobState::Queued}));
    find(&api.shared, id)
}

fn within_limits(limits: &Limits, w: &crate::commands::session::Workload) -> ApiResult<()> {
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
async fn cancel(
    State(api): ApiState,
    Path(id): Path<i64>,
    Query(query): Query<Vec<(String, String)>>,
) -> ApiResult<(StatusCode, Json<Value>)> {
    let query = unique_query(query, &["purge"])?;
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
                    Json(json!({"id": id, "state": "cancelled"})),
                ))
            }
            Some(false) => {
                shared.stop(id);
                Ok((
                    StatusCode::ACCEPTED,
                    Json(json!({"id": id, "state": "running", "cancel_requested": true})),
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

fn state_name(s: JobState) -> String {
    serde_json::to_value(s)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// `GET /v1/jobs/{id}/result`: the summary and the model as the job wrote them (the same text,
/// every number as in `summary.json` and `model.json`), and the folder's files.
#[derive(Serialize, utoipa::ToSchema)]
pub struct JobResult {
    /// The job.
    id: i64,
    /// `summary.json` as written.
    #[schema(value_type = Option<Object>)]
    summary: Option<Box<RawValue>>,
    /// `model.json` as written (train jobs).
    #[schema(value_type = Option<Object>)]
    model: Option<Box<RawValue>>,
    /// The files of the job's folder.
    files: Vec<String>,
}

#[utoipa::path(get, path = "/v1/jobs/{id}/result", params(("id" = i64, Path)),
    responses((status = 200, body = JobResult), (status = 404, body = ErrorBody),
        (status = 409, body = ErrorBody)))]
async fn result(State(api): ApiState, Path(id): Path<i64>) -> ApiResult<Json<JobResult>> {
    let shared = api.shared.clone();
    blocking(move || {
        let job = find(&shared, id)?;
        if job.state != JobState::Finished {
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                format!(
                    "job {id} is {}; a result exists once it has finished",
                    state_name(job.state)
                ),
            ));
        }
        let raw = |text: String| RawValue::from_string(text).ok();
        let summary = shared.store.summary(id).map_err(ApiError::storage)?;
        let dir = shared.job_dir(id);
        let model = std::fs::read_to_string(dir.join("model.json")).ok();
        Ok(Json(JobResult {
            id,
            summary: summary.and_then(raw),
            model: model.and_then(raw),
            files: files_of(&dir),
        }))
    })
    .await
}

/// The plain files of a job's folder (its results and pictures), sorted.
fn files_of(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| !n.starts_with('.'))
        // The service's own resume point, not a result.
        .filter(|n| n != "checkpoint.bin")
        .collect();
    names.sort();
    names
}

/// A file of the job's folder, by a name in its listing: nothing outside it is reachable.
#[utoipa::path(get, path = "/v1/jobs/{id}/files/{name}", params(("id" = i64, Path), ("name" = String, Path)),
    responses((status = 200, content_type = "application/octet-stream", body = Vec<u8>),
        (status = 404, body = ErrorBody)))]
async fn file(State(api): ApiState, Path((id, name)): Path<(i64, String)>) -> ApiResult<Response> {
    let shared = api.shared.clone();
    blocking(move || {
        find(&shared, id)?;
        let dir = shared.job_dir(id);
        if !files_of(&dir).contains(&name) {
            return Err(ApiError::new(
                StatusCode::NOT_FOUND,
                format!("job {id} has no file '{name}'"),
            ));
        }
        let bytes = std::fs::read(dir.join(&name)).map_err(|e| {
            ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, format!("{name}: {e}"))
        })?;
        let kind = match name.rsplit('.').next() {
            Some("svg") => "image/svg+xml",
            Some("png") => "image/png",
            Some("json") => "application/json",
            Some("csv") => "text/csv",
            Some("md") => "text/markdown; charset=utf-8",
            _ => "application/octet-stream",
        };
        Ok(([(header::CONTENT_TYPE, kind)], bytes).into_response())
    })
    .await
}

/// The job's convergence curve so far, as SVG.
#[utoipa::path(get, path = "/v1/jobs/{id}/convergence.svg", params(("id" = i64, Path)),
    responses((status = 200, content_type = "image/svg+xml", body = String),
        (status = 404, body = ErrorBody)))]
async fn convergence(State(api): ApiState, Path(id): Path<i64>) -> ApiResult<Response> {
    let shared = api.shared.clone();
    blocking(move || {
        let job = find(&shared, id)?;
        let reported = shared.store.curve(id).map_err(ApiError::storage)?;
        let curves = page::curves(&job, &shared.job_dir(id), reported);
        let svg = page::convergence_svg(&job, &curves).ok_or_else(|| {
            ApiError::new(
                StatusCode::NOT_FOUND,
                format!("job {id} has no progress to draw yet"),
            )
        })?;
        Ok(([(header::CONTENT_TYPE, "image/svg+xml")], svg).into_response())
    })
    .await
}

/// The job's curves so far, ready to draw: per kind, what its progress means (a training's
/// E_T per iteration, a SCARA tune's W per joint, a press tune's error, a sweep's best cell so
/// far and its finished cells).
#[utoipa::path(get, path = "/v1/jobs/{id}/curves", params(("id" = i64, Path)),
    responses((status = 200, body = page::Curves), (status = 404, body = ErrorBody)))]
async fn curves(State(api): ApiState, Path(id): Path<i64>) -> ApiResult<Json<page::Curves>> {
    let shared = api.shared.clone();
    blocking(move || {
        let job = find(&shared, id)?;
        let reported = shared.store.curve(id).map_err(ApiError::storage)?;
        Ok(Json(page::curves(&job, &shared.job_dir(id), reported)))
    })
    .await
}
