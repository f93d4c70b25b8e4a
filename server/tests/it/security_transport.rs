//! Every error keeps the JSON shape (413, a bad path or query, 405); with an https
//! `--public-url` the cookie is `Secure` and that origin is the one checked.

use crate::common::*;
use crate::security_csrf::raw;
use reqwest::StatusCode;
use serde_json::{json, Value};
use std::time::Duration;

#[tokio::test(flavor = "multi_thread")]
async fn errors_keep_the_json_shape_and_https_cookies_are_secure() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &["--public-url", "https://lab.example.edu"]);
    class(&s, &["alice"]).await;
    let http = reqwest::Client::new();
    let r = http
        .post(format!("{}/api/login", s.base))
        .json(&json!({"name": "alice", "password": "alice-password"}))
        .send()
        .await
        .unwrap();
    let set = r.headers()["set-cookie"].to_str().unwrap();
    assert!(set.contains("; Secure"), "{set}");
    let cookie = set.split(';').next().unwrap().to_string();
    let auth = [("cookie", cookie.clone())];
    let url = |p: &str| format!("{}{p}", s.base);
    // 413, 400 on the path, 405, 400 on the query: all JSON (`raw` checks the shape).
    let (st, e) = oversized_post(&s.addr, "/api/jobs", &cookie).await;
    assert_eq!(st, 413, "{e}");
    let e: Value = serde_json::from_str(&e).expect("a JSON 413 body");
    assert_eq!(e["field"], "body", "{e}");
    let (st, e) = raw(
        &http,
        reqwest::Method::GET,
        url("/api/jobs/abc"),
        &auth,
        None,
    )
    .await;
    assert_eq!(st, StatusCode::BAD_REQUEST);
    assert_eq!(e["field"], "path", "{e}");
    let (st, _) = raw(
        &http,
        reqwest::Method::DELETE,
        url("/api/login"),
        &auth,
        None,
    )
    .await;
    assert_eq!(st, StatusCode::METHOD_NOT_ALLOWED);
    let (st, e) = raw(
        &http,
        reqwest::Method::GET,
        url("/api/jobs/1/live?since=abc"),
        &auth,
        None,
    )
    .await;
    assert_eq!(st, StatusCode::BAD_REQUEST);
    assert_eq!(e["field"], "query", "{e}");
    // Behind the proxy the public origin is the one that may change things.
    let (st, _) = raw(
        &http,
        reqwest::Method::POST,
        url("/api/logout"),
        &[("cookie", cookie.clone()), ("origin", s.base.clone())],
        None,
    )
    .await;
    assert_eq!(st, StatusCode::FORBIDDEN);
    let (st, _) = raw(
        &http,
        reqwest::Method::POST,
        url("/api/logout"),
        &[
            ("cookie", cookie),
            ("origin", "https://lab.example.edu".into()),
        ],
        None,
    )
    .await;
    assert_eq!(st, StatusCode::NO_CONTENT);
}

/// POST a JSON body just over the 2 MiB limit on a raw connection (an early answer
/// would make a client library report a broken pipe instead): (status, body).
async fn oversized_post(addr: &str, path: &str, cookie: &str) -> (u16, String) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let n = (2 << 20) + 1024;
    let mut tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "POST {path} HTTP/1.1\r\nHost: {addr}\r\nCookie: {cookie}\r\nContent-Type: application/json\r\nContent-Length: {n}\r\nConnection: close\r\n\r\n"
    );
    let mut req = head.into_bytes();
    req.extend(std::iter::repeat_n(b' ', n));
    let (mut rd, mut wr) = tcp.split();
    let mut out = Vec::new();
    let (_, _) = tokio::join!(wr.write_all(&req), async {
        let _ = tokio::time::timeout(Duration::from_secs(20), rd.read_to_end(&mut out)).await;
    });
    let text = String::from_utf8_lossy(&out).to_string();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (status, body)
}
