//! The API's errors: a status and the CLI's message, as JSON on every route.

use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use serde_json::json;

use super::super::excerpt;
use super::super::request::Refusal;
use crate::terminal::note;

/// An error answer: `{"error": message}` with its status.
pub struct ApiError {
    status: StatusCode,
    message: String,
    /// Seconds after which the client may try again (`Retry-After`), for a refusal that is
    /// about the service's load rather than the request.
    retry_after: Option<u32>,
}

/// Longest error message in characters: a message that quotes a client's input (a field name,
/// a CSV header) never sends back more than an excerpt of it.
pub(super) const MAX_ERROR_CHARS: usize = 500;

impl ApiError {
    /// The error with the server's folder `dir` taken out of its message: a client sees
    /// `data.csv`, not where the server keeps it.
    pub(super) fn without_path(self, dir: &std::path::Path) -> Self {
        Self {
            message: super::super::without_path(&self.message, dir),
            ..self
        }
    }

    pub(super) fn new(status: StatusCode, message: impl Into<String>) -> Self {
        Self {
            status,
            message: excerpt(&message.into(), MAX_ERROR_CHARS),
            retry_after: None,
        }
    }

    /// The refusal with `Retry-After: seconds`.
    pub(super) fn retry_after(self, seconds: u32) -> Self {
        Self {
            retry_after: Some(seconds),
            ..self
        }
    }

    pub(super) fn not_found(id: i64) -> Self {
        Self::new(StatusCode::NOT_FOUND, format!("no job {id}"))
    }

    pub(super) fn storage(e: rusqlite::Error) -> Self {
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
        let mut reply = (self.status, Json(body)).into_response();
        if let Some(seconds) = self.retry_after {
            reply
                .headers_mut()
                .insert(header::RETRY_AFTER, header::HeaderValue::from(seconds));
        }
        reply
    }
}

/// Every error reply in one shape, `{"error": …, "code": …}`, the framework's own rejections
/// included (a path that does not parse, a method a route does not take, a body over the
/// limit), their text cut to a short excerpt.
pub(super) async fn json_errors(response: Response) -> Response {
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

/// An error reply.
#[derive(Serialize, utoipa::ToSchema)]
pub struct ErrorBody {
    /// What is wrong, naming the field or limit.
    error: String,
    /// The HTTP status.
    code: u16,
}
