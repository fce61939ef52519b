//! What every request passes: the access log, the security headers, the checks of the request's
//! form, the token and the same-machine check.

use axum::extract::{Query, Request, State};
use axum::http::{header, HeaderMap, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::super::excerpt;
use super::*;
use crate::terminal::note;

/// One line per request on stderr: method, path (never the query, where a token may be),
/// status and time taken; none under `--quiet`.
pub(super) async fn access_log(State(api): ApiState, request: Request, next: Next) -> Response {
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

/// On every reply: no content-type sniffing, no referrer (a token in a page's address stays
/// on this machine).
pub(super) async fn security_headers(mut response: Response) -> Response {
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

/// Requests HTTP forbids or this service does not serve, refused (400) before any route sees
/// them: more than one `Host` header (RFC 9110 §7.2: which one names the server would be a
/// guess, and the same-machine check reads it); an absolute-form target (`GET http://…`, a
/// request to a proxy, which this is not); and a query parameter the route does not take, or
/// one given twice (`token` on any route, once).
pub(super) async fn well_formed(request: Request, next: Next) -> Response {
    let refuse = |why: String| ApiError::new(StatusCode::BAD_REQUEST, why).into_response();
    if request.headers().get_all(header::HOST).iter().count() > 1 {
        return refuse("more than one Host header".into());
    }
    let uri = request.uri();
    if uri.scheme().is_some() || uri.authority().is_some() {
        return refuse(
            "an absolute-form request target (GET http://host/…) is a request to a proxy; give the path alone".into(),
        );
    }
    if let Err(why) = query_fits(request.method(), uri.path(), uri.query()) {
        return refuse(why);
    }
    next.run(request).await
}

/// The query parameters a route takes besides `token`.
fn route_parameters(method: &Method, path: &str) -> &'static [&'static str] {
    let parts: Vec<&str> = path.trim_start_matches("/v1").split('/').collect();
    match (method, parts.as_slice()) {
        (&Method::GET, ["", "jobs"]) => &["state", "kind", "after", "limit"],
        (&Method::DELETE, ["", "jobs", _]) => &["purge"],
        (&Method::GET, ["", "events"]) => &["jobs"],
        _ => &[],
    }
}

/// Refuses a parameter the route does not take and one given twice.
fn query_fits(method: &Method, path: &str, query: Option<&str>) -> Result<(), String> {
    let Some(query) = query.filter(|q| !q.is_empty()) else {
        return Ok(());
    };
    let takes = route_parameters(method, path);
    let pairs: Vec<(String, String)> = serde_urlencoded::from_str(query)
        .map_err(|_| "the query is not name=value pairs".to_string())?;
    let mut seen = std::collections::HashSet::new();
    for (name, _) in &pairs {
        if name != "token" && !takes.contains(&name.as_str()) {
            let taken = match takes {
                [] => "this route takes none".to_string(),
                _ => format!("this route takes {}", takes.join(", ")),
            };
            return Err(format!(
                "unknown query parameter '{}' ({taken})",
                excerpt(name, 40)
            ));
        }
        if !seen.insert(name.as_str()) {
            return Err(format!(
                "query parameter '{}' given more than once",
                excerpt(name, 40)
            ));
        }
    }
    Ok(())
}

/// Who may call the API. With a token: whoever presents it (`Authorization: Bearer …`, the
/// scheme in any case; `?token=` only on the event streams, which a page cannot give headers).
/// Without one the service is loopback-only, and trusts only its own machine's clients: a
/// loopback `Host` (a DNS-rebinding page names another) and, when a browser sends one, an
/// `Origin` of that same host (a page of another site submitting jobs).
pub(super) async fn authorise(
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
pub(super) fn is_event_stream(path: &str) -> bool {
    let parts: Vec<&str> = path.trim_start_matches("/v1").split('/').collect();
    matches!(parts.as_slice(), ["", "events"])
        || matches!(parts.as_slice(), ["", "jobs", id, "events"] if id.parse::<i64>().is_ok())
}

/// True for `localhost`, a loopback IP address, with or without a port.
pub(super) fn is_loopback_host(host: &str) -> bool {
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
pub(super) fn same_machine(headers: &HeaderMap) -> Result<(), String> {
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

pub(super) fn unauthorised(message: &str) -> Response {
    let mut r = ApiError::new(StatusCode::UNAUTHORIZED, message).into_response();
    r.headers_mut().insert(
        header::WWW_AUTHENTICATE,
        header::HeaderValue::from_static("Bearer"),
    );
    r
}

/// Compares in time independent of where the first difference is.
pub(super) fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}
