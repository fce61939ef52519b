//! `/v1/openapi.json`: the API's OpenAPI document, with what every route may answer.

use axum::Json;

use super::super::page;
use super::super::store::{JobProgress, JobRecord, JobState};
use super::results::JobResult;
use super::*;

/// The API's OpenAPI document, generated from the handlers and types themselves.
#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "psonn serve",
        description = "PSO-NN training jobs: queue, events, results"
    ),
    paths(
        super::jobs::submit,
        super::jobs::list,
        super::jobs::job,
        super::jobs::cancel,
        super::streams::job_events,
        super::streams::jobs_events,
        super::results::result,
        super::results::file,
        super::results::convergence,
        super::results::curves,
        super::health,
        super::metrics::metrics,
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
/// 408 for a submission's body arriving too slowly and 503 when too many bodies are in
/// progress; and the bearer scheme.
pub(super) struct CommonAnswers;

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
                        "the request body did not arrive in time (--body-timeout) or fell behind --min-body-rate",
                    );
                    add(
                        "503",
                        "too many request bodies are being received or checked; Retry-After says when to submit again",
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
pub(super) async fn openapi() -> Json<utoipa::openapi::OpenApi> {
    Json(<ApiDoc as utoipa::OpenApi>::openapi())
}
