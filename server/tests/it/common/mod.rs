//! Test harness: the real `cartpole-lab` binary on a real SQLite file in a temp
//! dir, driven through its HTTP and WebSocket API.
#![allow(dead_code)]

use futures_util::StreamExt;
use reqwest::StatusCode;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

pub const BIN: &str = env!("CARGO_BIN_EXE_cartpole-lab");

/// The paper's inverted-pendulum LQR gains (Q = diag{200, 0, 500, 0, 1300}, R = 0.35).
pub const K_INVERTED: [f64; 5] = [-67.25, -38.33, 95.73, 13.07, 60.94];
/// The paper's gantry pole-placement gains.
pub const K_GANTRY: [f64; 5] = [134.67, 45.15, -55.60, 4.09, -146.18];

/// A gantry square-wave assignment on the virtual target (TOML), open until 2099,
/// two attempts, one criterion: `grading_api.rs`'s assignment cut down, for tests
/// that need an assignment to exist rather than a grade to check.
pub const ASSIGNMENT: &str = r#"
title = "Gantry crane: square-wave tracking"
configuration = "gantry"
duration_s = 8.0
runs_on = "virtual"
deadline = "2099-01-01T00:00:00Z"
max_attempts = 2
[reference]
kind = "square"
amplitude = 0.05
period = 8.0
[[criteria]]
metric = "settling_time_s"
weight = 3
full = 3.0
zero = 6.0
"#;

pub struct Server {
    child: Child,
    pub base: String,
    pub addr: String,
    pub db: PathBuf,
}

impl Server {
    /// Start a server on `dir/lab.db`, on a free loopback port.
    pub fn start(dir: &Path, extra: &[&str]) -> Self {
        Self::start_at(dir, "127.0.0.1:0", extra)
    }

    /// Start a server on `dir/lab.db` listening on `bind` (a restart where clients
    /// dial the same address).
    pub fn start_at(dir: &Path, bind: &str, extra: &[&str]) -> Self {
        let db = dir.join("lab.db");
        let mut child = Command::new(BIN)
            .args(["serve", "--bind", bind, "--web-dir", "/nonexistent"])
            .arg("--db")
            .arg(&db)
            .args(extra)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start the server");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let addr = line
            .trim()
            .strip_prefix("listening on http://")
            .expect(&line)
            .to_string();
        Self {
            child,
            base: format!("http://{addr}"),
            addr,
            db,
        }
    }

    /// The server's process id (to read its memory from /proc).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Kill the process at once (SIGKILL: no shutdown handler runs).
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.kill();
    }
}

/// `cartpole-lab user add` with the password on stdin; returns the printed token.
pub fn add_user(db: &Path, role: &str, name: &str, password: &str) -> String {
    let mut child = Command::new(BIN)
        .args([
            "user",
            "add",
            "--role",
            role,
            "--name",
            name,
            "--password-stdin",
            "--db",
        ])
        .arg(db)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    writeln!(child.stdin.take().unwrap(), "{password}").unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "user add failed");
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

/// A client: a bearer token or a cookie session.
#[derive(Clone)]
pub struct Api {
    pub http: reqwest::Client,
    pub base: String,
    pub token: Option<String>,
    pub cookie: Option<String>,
}

impl Api {
    pub fn bearer(s: &Server, token: &str) -> Self {
        Self {
            http: reqwest::Client::new(),
            base: s.base.clone(),
            token: Some(token.to_string()),
            cookie: None,
        }
    }

    pub fn anonymous(s: &Server) -> Self {
        Self {
            http: reqwest::Client::new(),
            base: s.base.clone(),
            token: None,
            cookie: None,
        }
    }

    /// Log in with name and password: a cookie session, as a browser would.
    pub async fn login(s: &Server, name: &str, password: &str) -> Self {
        let http = reqwest::Client::builder()
            .cookie_store(true)
            .build()
            .unwrap();
        let r = http
            .post(format!("{}/api/login", s.base))
            .json(&json!({"name": name, "password": password}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::OK);
        let set = r.headers()["set-cookie"].to_str().unwrap().to_string();
        assert!(
            set.contains("HttpOnly") && set.contains("SameSite=Lax"),
            "{set}"
        );
        let cookie = set.split(';').next().unwrap().to_string();
        Self {
            http,
            base: s.base.clone(),
            token: None,
            cookie: Some(cookie),
        }
    }

    fn auth(&self, rb: reqwest::RequestBuilder) -> reqwest::RequestBuilder {
        match &self.token {
            Some(t) => rb.bearer_auth(t),
            None => rb,
        }
    }

    pub async fn send(
        &self,
        method: reqwest::Method,
        path: &str,
        body: Option<Value>,
    ) -> (StatusCode, Value) {
        let mut rb = self.auth(self.http.request(method, format!("{}{path}", self.base)));
        if let Some(b) = body {
            rb = rb.json(&b);
        }
        let r = rb.send().await.unwrap();
        let st = r.status();
        let text = r.text().await.unwrap();
        (
            st,
            serde_json::from_str(&text).unwrap_or(Value::String(text)),
        )
    }

    pub async fn get(&self, path: &str) -> (StatusCode, Value) {
        self.send(reqwest::Method::GET, path, None).await
    }

    pub async fn post(&self, path: &str, body: Value) -> (StatusCode, Value) {
        self.send(reqwest::Method::POST, path, Some(body)).await
    }

    pub async fn text(&self, path: &str) -> (StatusCode, String) {
        let r = self
            .auth(self.http.get(format!("{}{path}", self.base)))
            .send()
            .await
            .unwrap();
        (r.status(), r.text().await.unwrap())
    }

    pub async fn post_csv(&self, path: &str, csv: &str) -> (StatusCode, Value) {
        let r = self
            .auth(self.http.post(format!("{}{path}", self.base)))
            .header("content-type", "text/csv")
            .body(csv.to_string())
            .send()
            .await
            .unwrap();
        let st = r.status();
        (st, r.json().await.unwrap_or(Value::Null))
    }

    /// Open a WebSocket on `path` with this client's credentials.
    pub async fn ws(&self, path: &str) -> Result<Ws, tokio_tungstenite::tungstenite::Error> {
        let url = format!("{}{path}", self.base.replace("http://", "ws://"));
        let mut req = url.into_client_request().unwrap();
        if let Some(t) = &self.token {
            req.headers_mut()
                .insert("authorization", format!("Bearer {t}").parse().unwrap());
        }
        if let Some(c) = &self.cookie {
            req.headers_mut().insert("cookie", c.parse().unwrap());
        }
        let (ws, _) = tokio_tungstenite::connect_async(req).await?;
        Ok(ws)
    }

    /// Poll a job until it is finished (or `timeout`).
    pub async fn wait_job(&self, id: i64, timeout: Duration) -> Value {
        let t0 = std::time::Instant::now();
        loop {
            let (st, job) = self.get(&format!("/api/jobs/{id}")).await;
            assert_eq!(st, StatusCode::OK, "{job}");
            if matches!(
                job["status"].as_str(),
                Some("done" | "failed" | "cancelled" | "interrupted")
            ) {
                return job;
            }
            assert!(t0.elapsed() < timeout, "job {id} did not finish: {job}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    /// Submit a gantry job with the paper's gains to `target`, wait until it is
    /// done, and ask for its diagnosis: (job id, the diagnose answer).
    pub async fn run_and_diagnose(
        &self,
        target: &str,
        reference: Value,
        duration_s: f64,
        timeout: Duration,
    ) -> (i64, Value) {
        let (st, job) = self
            .post(
                "/api/jobs",
                job(target, "gantry", K_GANTRY, reference, duration_s),
            )
            .await;
        // The precheck uses the declared model: the controller is accepted.
        assert_eq!(st, StatusCode::CREATED, "{job}");
        let id = job["id"].as_i64().expect("job id");
        let done = self.wait_job(id, timeout).await;
        assert_eq!(done["status"], "done", "{done}");
        let (st, d) = self
            .post(&format!("/api/jobs/{id}/diagnose"), serde_json::json!({}))
            .await;
        assert_eq!(st, StatusCode::OK, "{d}");
        (id, d)
    }
}

pub type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Read the live stream to its end: (frames, status messages).
pub async fn read_live(ws: &mut Ws, timeout: Duration) -> (Vec<Value>, Vec<Value>) {
    let mut frames = Vec::new();
    let mut statuses = Vec::new();
    let deadline = tokio::time::Instant::now() + timeout;
    while let Ok(Some(msg)) = tokio::time::timeout_at(deadline, ws.next()).await {
        match msg {
            Ok(Message::Text(t)) => {
                let v: Value = serde_json::from_str(&t).unwrap();
                match v["type"].as_str() {
                    Some("frame") => frames.push(v),
                    Some("status") => statuses.push(v),
                    _ => {}
                }
            }
            Ok(Message::Close(_)) | Err(_) => break,
            _ => {}
        }
    }
    (frames, statuses)
}

/// A job body with gains.
pub fn job(
    target: &str,
    configuration: &str,
    k: [f64; 5],
    reference: Value,
    duration_s: f64,
) -> Value {
    json!({"target": target, "configuration": configuration, "controller": {"gains": k},
           "reference": reference, "duration_s": duration_s})
}

/// An instructor (made by the CLI) with a course holding `students` (made from a roster).
pub async fn class(s: &Server, students: &[&str]) -> (Api, i64) {
    let token = add_user(&s.db, "instructor", "carol", "instructor-pw");
    let inst = Api::bearer(s, &token);
    let (st, course) = inst
        .post("/api/courses", json!({"name": "Control 2026"}))
        .await;
    assert_eq!(st, StatusCode::CREATED, "{course}");
    let id = course["id"].as_i64().unwrap();
    let mut csv = String::from("name,password\n");
    for n in students {
        csv.push_str(&format!("{n},{n}-password\n"));
    }
    let (st, r) = inst
        .post_csv(&format!("/api/courses/{id}/roster"), &csv)
        .await;
    assert_eq!(st, StatusCode::OK, "{r}");
    (inst, id)
}
