//! Cookie-authenticated changes and WebSocket upgrades from other sites are
//! refused; bodies must be JSON (or a CSV roster); bearer clients are untouched.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// A raw request with chosen headers; (status, JSON body or text).
pub(crate) async fn raw(
    http: &reqwest::Client,
    method: reqwest::Method,
    url: String,
    headers: &[(&str, String)],
    body: Option<String>,
) -> (StatusCode, Value) {
    let mut rb = http.request(method, url);
    for (k, v) in headers {
        rb = rb.header(*k, v);
    }
    if let Some(b) = body {
        rb = rb.body(b);
    }
    let r = rb.send().await.unwrap();
    let st = r.status();
    let ct = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string());
    let text = r.text().await.unwrap();
    let v = serde_json::from_str(&text).unwrap_or(Value::String(text));
    if st.is_client_error() || st.is_server_error() {
        assert_eq!(
            ct.as_deref(),
            Some("application/json"),
            "error {st} is not JSON: {v}"
        );
        assert!(v["error"].is_string() && v["reason"].is_string(), "{v}");
    }
    (st, v)
}

#[tokio::test(flavor = "multi_thread")]
async fn cookie_requests_from_other_sites_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (carol_bearer, course) = class(&s, &["alice"]).await;
    let carol = Api::login(&s, "carol", "instructor-pw").await;
    let cookie = carol.cookie.clone().unwrap();
    let http = reqwest::Client::new();
    let evil = "http://evil.example".to_string();
    let url = |p: &str| format!("{}{p}", s.base);
    let user_body =
        |n: &str| json!({"name": n, "password": "password-1", "role": "student"}).to_string();
    // A foreign Origin with a text/plain body (a form-like cross-site POST).
    for (path, body) in [
        ("/api/users", user_body("mallory1")),
        ("/api/tokens", "{}".to_string()),
        (
            &format!("/api/courses/{course}/roster") as &str,
            "name,password\nmallory2,password-2\n".to_string(),
        ),
    ] {
        let (st, e) = raw(
            &http,
            reqwest::Method::POST,
            url(path),
            &[
                ("cookie", cookie.clone()),
                ("origin", evil.clone()),
                ("content-type", "text/plain".into()),
            ],
            Some(body),
        )
        .await;
        assert_eq!(st, StatusCode::FORBIDDEN, "{path}: {e}");
        assert_eq!(e["field"], "Origin", "{e}");
    }
    // Sec-Fetch-Site: cross-site is refused even without an Origin.
    let (st, _) = raw(
        &http,
        reqwest::Method::POST,
        url("/api/users"),
        &[
            ("cookie", cookie.clone()),
            ("sec-fetch-site", "cross-site".into()),
            ("content-type", "application/json".into()),
        ],
        Some(user_body("mallory3")),
    )
    .await;
    assert_eq!(st, StatusCode::FORBIDDEN);
    // From the lab's own origin, JSON is accepted, text/plain is not.
    let own = [
        ("cookie", cookie.clone()),
        ("origin", s.base.clone()),
        ("sec-fetch-site", "same-origin".into()),
    ];
    let mut json_h = own.to_vec();
    json_h.push(("content-type", "application/json".into()));
    let (st, u) = raw(
        &http,
        reqwest::Method::POST,
        url("/api/users"),
        &json_h,
        Some(user_body("dave")),
    )
    .await;
    assert_eq!(st, StatusCode::CREATED, "{u}");
    let mut text_h = own.to_vec();
    text_h.push(("content-type", "text/plain".into()));
    let (st, e) = raw(
        &http,
        reqwest::Method::POST,
        url("/api/users"),
        &text_h,
        Some(user_body("erin")),
    )
    .await;
    assert_eq!(st, StatusCode::UNSUPPORTED_MEDIA_TYPE, "{e}");
    // None of the forged requests did anything.
    let (_, users) = carol_bearer.get("/api/users").await;
    let names: Vec<&str> = users
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|u| u["name"].as_str())
        .collect();
    assert!(!names.iter().any(|n| n.starts_with("mallory")), "{names:?}");
    // A bearer client is not affected by a foreign Origin.
    let (st, _) = raw(
        &http,
        reqwest::Method::POST,
        url("/api/users"),
        &[
            (
                "authorization",
                format!("Bearer {}", carol_bearer.token.as_ref().unwrap()),
            ),
            ("origin", evil.clone()),
            ("content-type", "application/json".into()),
        ],
        Some(user_body("frank")),
    )
    .await;
    assert_eq!(st, StatusCode::CREATED);
    // A WebSocket upgrade from a foreign origin with the cookie: refused.
    let ws_url = format!("ws://{}/api/rigs/sim-1/live", s.addr);
    let mut req = ws_url.clone().into_client_request().unwrap();
    req.headers_mut().insert("cookie", cookie.parse().unwrap());
    req.headers_mut().insert("origin", evil.parse().unwrap());
    match tokio_tungstenite::connect_async(req).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => {
            assert_eq!(r.status(), StatusCode::FORBIDDEN)
        }
        other => panic!("a cross-site upgrade got through: {:?}", other.map(|_| ())),
    }
    let mut req = ws_url.into_client_request().unwrap();
    req.headers_mut().insert("cookie", cookie.parse().unwrap());
    req.headers_mut().insert("origin", s.base.parse().unwrap());
    assert!(tokio_tungstenite::connect_async(req).await.is_ok());
}
