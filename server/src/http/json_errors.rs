//! Every error answers the one JSON shape (docs/api.md, "Errors"), including the ones
//! axum and tower-http make before a handler runs: a body over the limit (413), a
//! path or query string that does not parse (400), a method a route lacks (405).
//! They come as plain text or empty; this middleware rewrites them, keeping the
//! status and the text as the reason.

use crate::lab::error::ApiError;
use axum::extract::Request;
use axum::http::header::{CONTENT_TYPE, RETRY_AFTER};
use axum::http::StatusCode;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

/// Plain-text reasons longer than this are cut (they are framework messages).
const MAX_REASON_BYTES: usize = 1024;

pub async fn rewrite(req: Request, next: Next) -> Response {
    let resp = next.run(req).await;
    let status = resp.status();
    let is_json = resp
        .headers()
        .get(CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    if status.as_u16() < 400 || is_json {
        return resp;
    }
    let (parts, body) = resp.into_parts();
    let text = axum::body::to_bytes(body, MAX_REASON_BYTES * 4)
        .await
        .map(|b| String::from_utf8_lossy(&b).trim().to_string())
        .unwrap_or_default();
    let mut e = ApiError::new(status, code(status), reason(status, &text));
    e.field = field(status, &text);
    let mut out = e.into_response();
    for name in [axum::http::header::ALLOW, RETRY_AFTER] {
        if let Some(v) = parts.headers.get(&name) {
            out.headers_mut().insert(name, v.clone());
        }
    }
    out
}

fn code(status: StatusCode) -> &'static str {
    match status.as_u16() {
        400 => "bad_request",
        401 => "unauthorized",
        403 => "forbidden",
        404 => "not_found",
        405 => "method_not_allowed",
        413 => "payload_too_large",
        415 => "unsupported_media_type",
        422 => "validation_failed",
        429 => "too_many_requests",
        503 => "unavailable",
        s if s >= 500 => "internal",
        _ => "bad_request",
    }
}

fn reason(status: StatusCode, text: &str) -> String {
    let mut t = if text.is_empty() {
        match status.as_u16() {
            405 => "this method is not allowed here (see the Allow header)".to_string(),
            _ => status
                .canonical_reason()
                .unwrap_or("request failed")
                .to_lowercase(),
        }
    } else {
        text.to_string()
    };
    if t.len() > MAX_REASON_BYTES {
        let mut cut = MAX_REASON_BYTES;
        while !t.is_char_boundary(cut) {
            cut -= 1;
        }
        t.truncate(cut);
    }
    t
}

/// The part of the request to blame, where the framework's text tells.
fn field(status: StatusCode, text: &str) -> Option<String> {
    let lower = text.to_ascii_lowercase();
    if status == StatusCode::PAYLOAD_TOO_LARGE || lower.contains("length limit") {
        Some("body".into())
    } else if lower.contains("query string") {
        Some("query".into())
    } else if lower.contains("path") || lower.contains("invalid url") {
        Some("path".into())
    } else {
        None
    }
}

/// A body that is plain text, for the tests below.
#[cfg(test)]
fn text(status: StatusCode, t: &'static str) -> Response {
    (status, axum::body::Body::from(t)).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn plain_errors_become_json() {
        let app = axum::Router::new()
            .route(
                "/q",
                axum::routing::get(|| async {
                    text(
                        StatusCode::BAD_REQUEST,
                        "Failed to deserialize query string: x",
                    )
                }),
            )
            .route(
                "/big",
                axum::routing::post(|| async {
                    text(StatusCode::PAYLOAD_TOO_LARGE, "length limit exceeded")
                }),
            )
            .layer(axum::middleware::from_fn(rewrite));
        use tower::ServiceExt;
        for (m, uri, status, field) in [
            ("GET", "/q", 400, Some("query")),
            ("POST", "/big", 413, Some("body")),
            ("POST", "/q", 405, None),
        ] {
            let req = Request::builder()
                .method(m)
                .uri(uri)
                .body(axum::body::Body::empty())
                .unwrap();
            let resp = app.clone().oneshot(req).await.unwrap();
            assert_eq!(resp.status(), status);
            let b = axum::body::to_bytes(resp.into_body(), 1 << 16)
                .await
                .unwrap();
            let v: serde_json::Value = serde_json::from_slice(&b).unwrap();
            assert!(v["error"].is_string() && v["reason"].is_string(), "{v}");
            assert_eq!(v["field"].as_str(), field, "{v}");
        }
    }
}
