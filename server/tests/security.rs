//! Security hardening, each defect of the probe proven fixed through the real HTTP
//! and WebSocket API: live-stream limits, cross-site requests, token lifetimes,
//! the atomic roster import, numeric bounds, login limits, error shapes and the
//! memory of a class logging in at once.

mod common;
use common::*;
use futures_util::{SinkExt, StreamExt};
use reqwest::StatusCode;
use serde_json::{json, Value};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::Message;

/// The close code the server ends a WebSocket with (None: it ended without one or
/// did not end before `deadline`).
async fn close_code(ws: &mut Ws, deadline: Duration) -> Option<u16> {
    let until = tokio::time::Instant::now() + deadline;
    while let Ok(Some(msg)) = tokio::time::timeout_at(until, ws.next()).await {
        match msg {
            Ok(Message::Close(Some(f))) => return Some(u16::from(f.code)),
            Ok(Message::Close(None)) | Err(_) => return None,
            _ => {}
        }
    }
    None
}

/// A raw request with chosen headers; (status, JSON body or text).
async fn raw(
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
async fn live_streams_cap_what_viewers_send_and_how_many_they_open() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    class(&s, &["alice"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    // A 64 kB message to a send-only stream: closed with 1009 (message too big).
    let mut ws = alice.ws("/api/rigs/sim-1/live").await.unwrap();
    ws.send(Message::Text("x".repeat(64 * 1024).into()))
        .await
        .unwrap();
    assert_eq!(
        close_code(&mut ws, Duration::from_secs(10)).await,
        Some(1009)
    );
    // Eight connections are fine; the ninth is closed with 1008 (policy).
    let mut open = Vec::new();
    for _ in 0..8 {
        let mut ws = alice.ws("/api/rigs/sim-1/live").await.unwrap();
        let first = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .unwrap();
        assert!(matches!(first, Some(Ok(Message::Text(_)))), "{first:?}");
        open.push(ws);
    }
    let mut ninth = alice.ws("/api/rigs/sim-1/live").await.unwrap();
    assert_eq!(
        close_code(&mut ninth, Duration::from_secs(10)).await,
        Some(1008)
    );
    // Closing one frees a place.
    let mut one = open.pop().unwrap();
    one.close(None).await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let mut ws = alice.ws("/api/rigs/sim-1/live").await.unwrap();
        match tokio::time::timeout(Duration::from_secs(10), ws.next()).await {
            Ok(Some(Ok(Message::Text(_)))) => break,
            _ => assert!(Instant::now() < deadline, "no place freed"),
        }
    }
    let _ = CloseCode::Normal;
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

#[tokio::test(flavor = "multi_thread")]
async fn tokens_expire_are_listed_and_revoked() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Server::start(dir.path(), &["--token-max-days", "30"]);
    let admin = Api::bearer(&s, &add_user(&s.db, "admin", "root", "admin-password"));
    class(&s, &["alice", "bob"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    let bob = Api::login(&s, "bob", "bob-password").await;
    let (st, e) = alice
        .post("/api/tokens", json!({"label": "x", "expires_in_days": 31}))
        .await;
    assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["field"], "expires_in_days");
    let (st, t) = alice
        .post(
            "/api/tokens",
            json!({"label": "laptop", "expires_in_days": 7}),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED, "{t}");
    let id = t["id"].as_i64().unwrap();
    assert!(t["expires_at"].is_string(), "{t}");
    let tok = Api::bearer(&s, t["token"].as_str().unwrap());
    assert_eq!(tok.get("/api/me").await.0, StatusCode::OK);
    let (_, list) = alice.get("/api/tokens").await;
    let mine = &list.as_array().unwrap()[0];
    assert_eq!(mine["id"], id);
    assert!(mine["last_used_at"].is_string(), "{mine}");
    assert!(mine.get("token").is_none(), "{mine}");
    // Bob cannot revoke it, Alice can; then it stops working.
    let (st, _) = bob
        .send(reqwest::Method::DELETE, &format!("/api/tokens/{id}"), None)
        .await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    let (st, _) = alice
        .send(reqwest::Method::DELETE, &format!("/api/tokens/{id}"), None)
        .await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    assert_eq!(tok.get("/api/me").await.0, StatusCode::UNAUTHORIZED);
    // An admin revokes anyone's.
    let (_, t) = bob.post("/api/tokens", json!({})).await;
    let bob_tok = Api::bearer(&s, t["token"].as_str().unwrap());
    let (st, _) = admin
        .send(
            reqwest::Method::DELETE,
            &format!("/api/tokens/{}", t["id"]),
            None,
        )
        .await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    assert_eq!(bob_tok.get("/api/me").await.0, StatusCode::UNAUTHORIZED);
    // Logging out with a bearer token ends that token.
    let (_, t) = bob.post("/api/tokens", json!({})).await;
    let bob_tok = Api::bearer(&s, t["token"].as_str().unwrap());
    let (st, _) = bob_tok.post("/api/logout", json!({})).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    assert_eq!(bob_tok.get("/api/me").await.0, StatusCode::UNAUTHORIZED);
    // Expired credentials stop working and are deleted (at start and hourly).
    let (_, t) = bob.post("/api/tokens", json!({})).await;
    let old = Api::bearer(&s, t["token"].as_str().unwrap());
    let db = sqlx::SqlitePool::connect(&format!("sqlite://{}", s.db.display()))
        .await
        .unwrap();
    sqlx::query("UPDATE credentials SET expires_at = '2000-01-01T00:00:00.000Z' WHERE id = ?")
        .bind(t["id"].as_i64().unwrap())
        .execute(&db)
        .await
        .unwrap();
    assert_eq!(old.get("/api/me").await.0, StatusCode::UNAUTHORIZED);
    s.kill();
    let _s = Server::start(dir.path(), &[]);
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let n: i64 =
            sqlx::query_scalar("SELECT COUNT(*) FROM credentials WHERE expires_at < '2001'")
                .fetch_one(&db)
                .await
                .unwrap();
        if n == 0 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the expired token is still stored"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_roster_import_is_all_or_nothing_and_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (carol, c1) = class(&s, &["alice"]).await;
    let (_, c2) = carol.post("/api/courses", json!({"name": "Second"})).await;
    let c2 = c2["id"].as_i64().unwrap();
    // Two imports racing: each has its own students and both share some new names.
    let roster = |own: &str| {
        let mut csv = String::from("name,password\n");
        for i in 0..12 {
            csv.push_str(&format!("{own}{i},password-{i}\n"));
        }
        for i in 0..12 {
            csv.push_str(&format!("shared{i},password-{i}\n"));
        }
        csv
    };
    let (a, b) = tokio::join!(
        carol.post_csv(&format!("/api/courses/{c1}/roster"), &roster("ann")),
        carol.post_csv(&format!("/api/courses/{c2}/roster"), &roster("ben")),
    );
    let (_, users) = carol.get("/api/users").await;
    let names: Vec<String> = users
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|u| u["name"].as_str().map(String::from))
        .collect();
    for ((st, body), own) in [(a, "ann"), (b, "ben")] {
        let created = (0..12)
            .filter(|i| names.contains(&format!("{own}{i}")))
            .count();
        if st == StatusCode::OK {
            assert_eq!(created, 12, "{body}");
        } else {
            assert_eq!(st, StatusCode::CONFLICT, "{body}");
            assert_eq!(created, 0, "a failed import left {created} of its students");
        }
    }
    // Over the stated size: refused before anything is hashed.
    let mut big = String::from("name,password\n");
    for i in 0..1001 {
        big.push_str(&format!("big{i},password-{i}\n"));
    }
    let (st, e) = carol
        .post_csv(&format!("/api/courses/{c1}/roster"), &big)
        .await;
    assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["field"], "roster", "{e}");
}

#[tokio::test(flavor = "multi_thread")]
async fn nonsense_numbers_are_refused_and_bad_recordings_not_diagnosed() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    class(&s, &["alice"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    let base = job("virtual", "gantry", K_GANTRY, json!({"kind": "zero"}), 2.0);
    let with = |k: &str, v: Value| {
        let mut b = base.clone();
        b[k] = v;
        b
    };
    let push =
        |f: f64, d: f64| json!([{"kind": "force_pulse", "at": 0.5, "duration_s": d, "force_n": f}]);
    for (body, field) in [
        (
            with("disturbances", push(1e308, 0.1)),
            "disturbances[0].force_n",
        ),
        (
            with("disturbances", push(5.0, 1e308)),
            "disturbances[0].duration_s",
        ),
        (
            with(
                "reference",
                json!({"kind": "square", "amplitude": 0.05, "period": 1e-300}),
            ),
            "reference.period",
        ),
        (with("duration_s", json!(5e-324)), "duration_s"),
        (
            with("controller", json!({"gains": [1e300, 1.0, 1.0, 1.0, 1.0]})),
            "controller.gains[0]",
        ),
    ] {
        let (st, e) = alice.post("/api/jobs", body).await;
        assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{field}: {e}");
        assert_eq!(e["field"], field, "{e}");
    }
    // A recording holding NaN rows (as the 1e308 push stored) is answered 422.
    let (st, j) = alice.post("/api/jobs", base.clone()).await;
    assert_eq!(st, StatusCode::CREATED, "{j}");
    let id = j["id"].as_i64().unwrap();
    assert_eq!(
        alice.wait_job(id, Duration::from_secs(60)).await["status"],
        "done"
    );
    let (_, csv) = alice.text(&format!("/api/jobs/{id}/recording.csv")).await;
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    let n = lines.len();
    for l in lines[n / 2..].iter_mut().filter(|l| !l.starts_with('#')) {
        let mut cells: Vec<&str> = l.split(',').collect();
        cells[1] = "NaN";
        *l = cells.join(",");
    }
    let mut enc = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::default());
    std::io::Write::write_all(&mut enc, (lines.join("\n") + "\n").as_bytes()).unwrap();
    let db = sqlx::SqlitePool::connect(&format!("sqlite://{}", s.db.display()))
        .await
        .unwrap();
    sqlx::query("UPDATE recordings SET csv_deflate = ? WHERE job_id = ?")
        .bind(enc.finish().unwrap())
        .bind(id)
        .execute(&db)
        .await
        .unwrap();
    let (st, e) = alice
        .post(&format!("/api/jobs/{id}/diagnose"), json!({}))
        .await;
    assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["field"], "recording", "{e}");
}

/// A login from `addr` (the server trusts X-Forwarded-For here): its status.
async fn login_from(s: &Server, addr: &str, name: &str, pw: &str) -> StatusCode {
    reqwest::Client::new()
        .post(format!("{}/api/login", s.base))
        .header("x-forwarded-for", addr)
        .json(&json!({"name": name, "password": pw}))
        .send()
        .await
        .unwrap()
        .status()
}

#[tokio::test(flavor = "multi_thread")]
async fn login_limits_are_per_name_and_address_and_an_admin_lifts_them() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &["--forwarded-for"]);
    let admin = Api::bearer(&s, &add_user(&s.db, "admin", "root", "admin-password"));
    class(&s, &["alice"]).await;
    let mallory = "10.0.0.66";
    for _ in 0..5 {
        assert_eq!(
            login_from(&s, mallory, "alice", "guess").await,
            StatusCode::UNAUTHORIZED
        );
    }
    assert_eq!(
        login_from(&s, mallory, "alice", "guess").await,
        StatusCode::TOO_MANY_REQUESTS
    );
    // Alice, from her own address, is not locked out.
    assert_eq!(
        login_from(&s, "10.0.0.5", "alice", "alice-password").await,
        StatusCode::OK
    );
    // An admin lifts the pause.
    let (_, me) = Api::login(&s, "alice", "alice-password")
        .await
        .get("/api/me")
        .await;
    let (st, r) = admin
        .send(
            reqwest::Method::DELETE,
            &format!("/api/users/{}/login-pause", me["id"]),
            None,
        )
        .await;
    assert_eq!(st, StatusCode::OK, "{r}");
    assert_eq!(
        login_from(&s, mallory, "alice", "guess").await,
        StatusCode::UNAUTHORIZED
    );
    // Spraying names from one address: 30 wrong logins, then a pause.
    let sprayer = "10.0.0.77";
    for i in 0..30 {
        assert_eq!(
            login_from(&s, sprayer, &format!("user{i}"), "guess").await,
            StatusCode::UNAUTHORIZED
        );
    }
    assert_eq!(
        login_from(&s, sprayer, "user99", "guess").await,
        StatusCode::TOO_MANY_REQUESTS
    );
    assert_eq!(
        login_from(&s, "10.0.0.78", "user99", "guess").await,
        StatusCode::UNAUTHORIZED
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn an_unknown_name_costs_a_password_check() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    class(&s, &["alice"]).await;
    // Interleaved, so that the machine's load weighs on both alike; medians.
    let (mut known, mut unknown) = (Vec::new(), Vec::new());
    for i in 0..9 {
        for (name, out) in [("alice", &mut known), ("nobody", &mut unknown)] {
            let t0 = Instant::now();
            let st = login_from(&s, &format!("10.1.0.{i}"), name, "wrong-password").await;
            out.push(t0.elapsed().as_secs_f64());
            assert_eq!(st, StatusCode::UNAUTHORIZED);
        }
    }
    known.sort_by(f64::total_cmp);
    unknown.sort_by(f64::total_cmp);
    let (k, u) = (known[4], unknown[4]);
    // An argon2 check is ~10x a database miss: a name oracle would show 10x.
    assert!(u > k / 3.0, "unknown {u:.4} s vs known {k:.4} s");
}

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
        url("/api/jobs?limit=abc"),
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

/// (VmHWM, VmRSS) of a process in bytes.
fn memory(pid: u32) -> (u64, u64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kb = |key: &str| -> u64 {
        status
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or_else(|| panic!("{key} missing"))
    };
    (kb("VmHWM:") * 1024, kb("VmRSS:") * 1024)
}

#[tokio::test(flavor = "multi_thread")]
async fn a_class_logging_in_at_once_keeps_memory_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let names: Vec<String> = (0..16).map(|i| format!("s{i:02}")).collect();
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    class(&s, &refs).await;
    // 200 logins, 16 at a time: each one answered 200 (or 503 with Retry-After).
    let http = reqwest::Client::new();
    let mut ok = 0;
    for round in 0..200 / 16 + 1 {
        let n = (200 - round * 16).min(16);
        let replies = futures_util::future::join_all((0..n).map(|i| {
            let (http, name) = (http.clone(), names[i].clone());
            let url = format!("{}/api/login", s.base);
            async move {
                let r = http
                    .post(url)
                    .json(&json!({"name": name, "password": format!("{name}-password")}))
                    .send()
                    .await
                    .unwrap();
                (r.status(), r.headers().contains_key("retry-after"))
            }
        }))
        .await;
        for (st, retry) in replies {
            match st {
                StatusCode::OK => ok += 1,
                StatusCode::SERVICE_UNAVAILABLE => assert!(retry),
                other => panic!("login answered {other}"),
            }
        }
    }
    // 16 at a time fit in the pool's queue: none was turned away.
    assert_eq!(ok, 200, "only {ok} of 200 logins succeeded");
    // Two 19 MiB argon2 checks at a time on a ~20 MB server: well under 150 MB
    // (unbounded, this was 2 GB).
    let (peak, _) = memory(s.pid());
    assert!(peak < 150 << 20, "peak RSS {} MB", peak >> 20);
    // And the checks' memory went back.
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let (_, rss) = memory(s.pid());
        if rss < 100 << 20 {
            break;
        }
        assert!(Instant::now() < deadline, "RSS stays at {} MB", rss >> 20);
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn enrolling_a_student_does_not_open_their_other_work() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (carol, _) = class(&s, &["alice", "bob"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    let practice = job("virtual", "gantry", K_GANTRY, json!({"kind": "zero"}), 0.5);
    let (st, j) = alice.post("/api/jobs", practice.clone()).await;
    assert_eq!(st, StatusCode::CREATED, "{j}");
    let id = j["id"].as_i64().unwrap();
    // Another instructor enrols Alice in their own course.
    let dan = Api::bearer(&s, &add_user(&s.db, "instructor", "dan", "instructor-pw"));
    let (_, course) = dan.post("/api/courses", json!({"name": "Robotics"})).await;
    let (st, c) = dan
        .post(
            &format!("/api/courses/{}/members", course["id"]),
            json!({"user": "alice"}),
        )
        .await;
    assert_eq!(st, StatusCode::OK, "{c}");
    // Her work from before is still not his to read or cancel.
    assert_eq!(
        dan.get(&format!("/api/jobs/{id}")).await.0,
        StatusCode::NOT_FOUND
    );
    let (st, _) = dan.post(&format!("/api/jobs/{id}/cancel"), json!({})).await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    let (_, list) = dan.get("/api/jobs").await;
    assert!(
        !list.as_array().unwrap().iter().any(|j| j["id"] == id),
        "{list}"
    );
    // Her own instructor still sees it.
    assert_eq!(
        carol.get(&format!("/api/jobs/{id}")).await.0,
        StatusCode::OK
    );
    // Runs she makes in his course from now on are his to see.
    let (_, later) = alice.post("/api/jobs", practice).await;
    assert_eq!(
        dan.get(&format!("/api/jobs/{}", later["id"])).await.0,
        StatusCode::OK
    );
    // And he gives rig time only to students of his own courses.
    let (st, e) = dan
        .post(
            "/api/rigs/sim-1/slots",
            json!({"start": "2030-01-01T09:00:00Z", "end": "2030-01-01T10:00:00Z", "student": "bob"}),
        )
        .await;
    assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["field"], "student", "{e}");
    let (st, e) = dan
        .post(
            "/api/rigs/sim-1/slots",
            json!({"start": "2030-01-01T09:00:00Z", "end": "2030-01-01T10:00:00Z", "student": "alice"}),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED, "{e}");
}
