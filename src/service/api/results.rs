//! A finished job's result, its files, its convergence picture and its curves.

use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use serde_json::value::RawValue;

use super::super::page;
use super::super::store::JobState;
use super::jobs::state_name;
use super::*;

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
pub(super) async fn result(
    State(api): ApiState,
    Path(id): Path<i64>,
) -> ApiResult<Json<JobResult>> {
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
pub(super) fn files_of(dir: &std::path::Path) -> Vec<String> {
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
    responses((status = 200, description = "the file, typed by its extension", content(
            (serde_json::Value = "application/json"), (String = "text/csv"),
            (String = "image/svg+xml"), (Vec<u8> = "image/png"),
            (String = "text/markdown; charset=utf-8"), (Vec<u8> = "application/octet-stream"))),
        (status = 404, body = ErrorBody)))]
pub(super) async fn file(
    State(api): ApiState,
    Path((id, name)): Path<(i64, String)>,
) -> ApiResult<Response> {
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
pub(super) async fn convergence(State(api): ApiState, Path(id): Path<i64>) -> ApiResult<Response> {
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
pub(super) async fn curves(
    State(api): ApiState,
    Path(id): Path<i64>,
) -> ApiResult<Json<page::Curves>> {
    let shared = api.shared.clone();
    blocking(move || {
        let job = find(&shared, id)?;
        let reported = shared.store.curve(id).map_err(ApiError::storage)?;
        Ok(Json(page::curves(&job, &shared.job_dir(id), reported)))
    })
    .await
}
