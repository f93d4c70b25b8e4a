//! Cross-site request forgery: a browser attaches the session cookie to requests
//! another site makes it send (a form POST, a `text/plain` fetch, a WebSocket), so
//! every state-changing request and every WebSocket upgrade that does not carry a
//! bearer token must come from the lab's own pages:
//! - `Sec-Fetch-Site`, when the browser sends it, must be `same-origin` or `none`
//!   (typed by the user);
//! - else `Origin`, when sent, must be the lab's origin: `--public-url`'s, or the
//!   request's own `Host` when no public URL is set;
//! - a request with neither header does not come from a browser's cross-site
//!   fetch (browsers send `Origin` on every cross-origin POST and WebSocket), so it
//!   passes, as in Go's `net/http.CrossOriginProtection` whose rule this is.
//!
//! And a non-empty body must be declared `application/json` (or `text/csv`, a
//! roster, or `application/toml`, an assignment): a cross-site page can send
//! `text/plain`, form and multipart bodies without a CORS preflight (the Fetch
//! standard's CORS-safelisted request headers), but not these.
//!
//! Bearer-token clients are untouched: no browser attaches a bearer token by itself.

use crate::lab::error::ApiError;
use axum::extract::{Request, State};
use axum::http::header::{AUTHORIZATION, CONTENT_LENGTH, CONTENT_TYPE, HOST, ORIGIN, UPGRADE};
use axum::http::{HeaderMap, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

/// What the check compares against.
#[derive(Debug, Clone, Default)]
pub struct OriginPolicy {
    /// `scheme://host[:port]` of `--public-url`; `None`: the request's `Host`.
    pub public_origin: Option<String>,
}

/// Body types a cross-site page cannot send without a preflight, that the API reads.
const BODY_TYPES: &[&str] = &["application/json", "text/csv", "application/toml"];

/// The middleware: refuse a forged request with 403 before any handler runs.
pub async fn check(State(policy): State<OriginPolicy>, req: Request, next: Next) -> Response {
    match verdict(&policy, req.method(), req.headers()) {
        Ok(()) => next.run(req).await,
        Err(e) => e.into_response(),
    }
}

fn header(h: &HeaderMap, name: impl axum::http::header::AsHeaderName) -> Option<&str> {
    h.get(name).and_then(|v| v.to_str().ok())
}

/// `Ok` if the request may go on.
pub fn verdict(policy: &OriginPolicy, method: &Method, h: &HeaderMap) -> Result<(), ApiError> {
    let bearer =
        header(h, AUTHORIZATION).is_some_and(|v| v.starts_with("Bearer ") || v == "Bearer");
    let upgrade = header(h, UPGRADE).is_some_and(|v| v.eq_ignore_ascii_case("websocket"));
    let safe = matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS) && !upgrade;
    if bearer || safe {
        return Ok(());
    }
    same_origin(policy, h)?;
    if !upgrade {
        body_type(h)?;
    }
    Ok(())
}

fn forbidden(reason: String) -> ApiError {
    ApiError::new(StatusCode::FORBIDDEN, "cross_site_request", reason)
}

fn same_origin(policy: &OriginPolicy, h: &HeaderMap) -> Result<(), ApiError> {
    if let Some(site) = header(h, "sec-fetch-site") {
        return if matches!(site, "same-origin" | "none") {
            Ok(())
        } else {
            Err(forbidden(format!(
                "a {site} request may not change the lab (Sec-Fetch-Site); use the lab's own pages or a bearer token"
            ))
            .with_field("Sec-Fetch-Site"))
        };
    }
    let Some(origin) = header(h, ORIGIN) else {
        return Ok(());
    };
    let ok = match &policy.public_origin {
        Some(public) => origin.eq_ignore_ascii_case(public),
        None => {
            let authority = origin
                .strip_prefix("http://")
                .or_else(|| origin.strip_prefix("https://"));
            authority.is_some() && authority == header(h, HOST)
        }
    };
    if ok {
        Ok(())
    } else {
        Err(forbidden(format!(
            "requests from `{origin}` may not change the lab; use the lab's own pages or a bearer token"
        ))
        .with_field("Origin"))
    }
}

fn body_type(h: &HeaderMap) -> Result<(), ApiError> {
    let empty = header(h, CONTENT_LENGTH).is_some_and(|n| n.trim() == "0")
        || (h.get(CONTENT_LENGTH).is_none() && h.get("transfer-encoding").is_none());
    if empty {
        return Ok(());
    }
    let essence = header(h, CONTENT_TYPE)
        .and_then(|v| v.split(';').next())
        .map(|v| v.trim().to_ascii_lowercase());
    match essence {
        Some(t) if BODY_TYPES.contains(&t.as_str()) => Ok(()),
        other => Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            format!(
                "the body must be sent as `application/json` (a roster as `text/csv`, an assignment as `application/toml`), not `{}`",
                other.as_deref().unwrap_or("(none)")
            ),
        )
        .with_field("Content-Type")),
    }
}

/// What is wrong with a public URL given as the lab's origin.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OriginError {
    #[error("must start with https:// or http://")]
    Scheme,
    #[error("must name a host (and no user info)")]
    Host,
}

/// The origin (`scheme://host[:port]`) of a public URL such as
/// `https://lab.example.edu/`; an error names what is wrong.
pub fn origin_of(url: &str) -> Result<String, OriginError> {
    let (scheme, rest) = url.split_once("://").ok_or(OriginError::Scheme)?;
    let scheme = scheme.to_ascii_lowercase();
    if scheme != "https" && scheme != "http" {
        return Err(OriginError::Scheme);
    }
    let authority = rest.split(['/', '?', '#']).next().unwrap_or("");
    if authority.is_empty() || authority.contains('@') {
        return Err(OriginError::Host);
    }
    Ok(format!("{scheme}://{}", authority.to_ascii_lowercase()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn headers(pairs: &[(&'static str, &'static str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.insert(*k, HeaderValue::from_static(v));
        }
        h
    }

    #[test]
    fn the_rule() {
        let local = OriginPolicy::default();
        let post = Method::POST;
        let json = [
            ("content-type", "application/json"),
            ("content-length", "2"),
        ];
        // Same host, no browser headers, bearer: pass.
        let mut h = headers(&[("host", "lab:8080"), ("origin", "http://lab:8080")]);
        h.extend(headers(&json));
        assert!(verdict(&local, &post, &h).is_ok());
        assert!(verdict(&local, &post, &headers(&json)).is_ok());
        // A foreign origin, with or without JSON.
        let mut h = headers(&[("host", "lab:8080"), ("origin", "http://evil.example")]);
        h.extend(headers(&json));
        assert_eq!(verdict(&local, &post, &h).unwrap_err().status, 403);
        h.insert("authorization", HeaderValue::from_static("Bearer cpl_x"));
        assert!(verdict(&local, &post, &h).is_ok());
        // Sec-Fetch-Site decides when present.
        let h = headers(&[("sec-fetch-site", "cross-site"), ("content-length", "0")]);
        assert_eq!(verdict(&local, &post, &h).unwrap_err().status, 403);
        // A text/plain body is refused even from the same origin.
        let h = headers(&[("content-type", "text/plain"), ("content-length", "5")]);
        assert_eq!(verdict(&local, &post, &h).unwrap_err().status, 415);
        // An upgrade is checked though it is a GET.
        let h = headers(&[
            ("upgrade", "websocket"),
            ("origin", "https://evil.example"),
            ("host", "lab"),
        ]);
        assert_eq!(verdict(&local, &Method::GET, &h).unwrap_err().status, 403);
        // Behind a proxy the public origin is the one.
        let public = OriginPolicy {
            public_origin: Some(origin_of("https://Lab.example.edu/path").unwrap()),
        };
        let h = headers(&[
            ("host", "127.0.0.1:8080"),
            ("origin", "https://lab.example.edu"),
        ]);
        assert!(verdict(&public, &Method::DELETE, &h).is_ok());
        let h = headers(&[
            ("host", "127.0.0.1:8080"),
            ("origin", "http://127.0.0.1:8080"),
        ]);
        assert!(verdict(&public, &Method::DELETE, &h).is_err());
    }

    #[test]
    fn public_urls() {
        assert_eq!(
            origin_of("https://lab.example.edu").unwrap(),
            "https://lab.example.edu"
        );
        assert_eq!(origin_of("http://h:8443/x?y").unwrap(), "http://h:8443");
        assert!(origin_of("lab.example.edu").is_err());
        assert!(origin_of("ftp://x").is_err());
        assert!(origin_of("https://u@x").is_err());
    }
}
