//! `/v1/metrics`: the queue, the jobs by state and the workers, in the Prometheus text format.

use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};

use super::super::store::{JobState, Tallies};
use super::*;

/// `GET /v1/metrics` in the Prometheus text format: jobs by state, the queue, finished jobs'
/// run time, the backend.
#[utoipa::path(get, path = "/v1/metrics",
    responses((status = 200, content_type = "text/plain", body = String)))]
pub(super) async fn metrics(State(api): ApiState) -> ApiResult<Response> {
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
    for state in JobState::ALL.map(JobState::as_str) {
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
