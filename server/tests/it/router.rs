//! The router in process (`tower::ServiceExt::oneshot`): no server binary, no port,
//! the lab on a temporary SQLite file with one emulated simulated rig (`sim-1`).
//! The route list against the OpenAPI document, then validation and access as
//! docs/api.md states them: exact statuses, error codes and fields.

use crate::common::{ASSIGNMENT, K_GANTRY};
use axum::body::Body;
use axum::http::header::{AUTHORIZATION, CONTENT_LENGTH, CONTENT_TYPE, COOKIE, ORIGIN};
use axum::http::{Method, Request, StatusCode};
use serde_json::{json, Value};
use server::http::extract::SESSION_COOKIE;
use server::http::state::AppState;
use server::lab::accounts::credentials::issue_credential;
use server::lab::accounts::{store, Role};
use server::lab::rigs::driver::EmulatedRig;
use server::lab::rigs::{RigSpec, Rigs};
use server::lab::Config;
use std::collections::BTreeSet;
use tower::ServiceExt;

/// The routes that are deliberately not in the OpenAPI document (`http::router`'s
/// `undocumented` module says why), as (method, path).
const UNDOCUMENTED: &[(&str, &str)] = &[
    ("GET", "/api/rigs/{name}/live"),
    ("GET", "/api/jobs/{id}/live"),
    ("GET", "/api/openapi.json"),
    ("ANY", "/api/{*rest}"),
    ("GET", "/lti/login"),
    ("POST", "/lti/login"),
    ("POST", "/lti/launch"),
    ("GET", "/lti/jwks"),
    ("GET", "/lti/config"),
    ("POST", "/lti/deep-link"),
];

/// The lab behind its router.
struct Lab {
    router: axum::Router,
    db: sqlx::SqlitePool,
    _dir: tempfile::TempDir,
}

/// Who sends a request.
#[derive(Clone, Copy)]
enum Who<'a> {
    Anonymous,
    Bearer(&'a str),
    /// A browser's session cookie, with the `Origin` it sends (if any).
    Cookie(&'a str, Option<&'a str>),
}

impl Lab {
    async fn new() -> Lab {
        let dir = tempfile::tempdir().unwrap();
        let db = server::db::open(&dir.path().join("lab.db")).await.unwrap();
        let params = rt_loop::RigParams::default();
        let rigs = Rigs::register(
            &db,
            vec![RigSpec {
                name: "sim-1".into(),
                backend: "simulated",
                device: None,
                params_file: None,
                params,
                driver: Some(Box::new(EmulatedRig::default())),
                link: None,
            }],
        )
        .await
        .unwrap();
        let config = Config {
            web_dir: dir.path().join("no-web-ui"),
            ..Config::default()
        };
        let router = server::http::router(AppState::new(db.clone(), config, rigs));
        Lab {
            router,
            db,
            _dir: dir,
        }
    }

    /// An account (no password: these tests never log in) and its API token.
    async fn user(&self, role: Role, name: &str) -> String {
        let id = store::insert_user(&self.db, name, "no-password", role)
            .await
            .unwrap();
        issue_credential(&self.db, id, "token", Some("test"))
            .await
            .unwrap()
            .1
    }

    /// A browser session of the account `name` made by `user`.
    async fn session(&self, name: &str) -> String {
        let (id, _) = store::user_id_by_name(&self.db, name)
            .await
            .unwrap()
            .unwrap();
        issue_credential(&self.db, id, "session", None)
            .await
            .unwrap()
            .1
    }

    /// The answer's status and body (JSON, else the text as a JSON string).
    async fn send(&self, req: Request<Body>) -> (StatusCode, Value) {
        let resp = self.router.clone().oneshot(req).await.unwrap();
        let status = resp.status();
        let bytes = axum::body::to_bytes(resp.into_body(), 64 << 20)
            .await
            .unwrap();
        let body = serde_json::from_slice(&bytes)
            .unwrap_or_else(|_| Value::String(String::from_utf8_lossy(&bytes).into_owned()));
        (status, body)
    }

    /// A request with a body of `content_type` (its length declared, as a client does).
    async fn raw(
        &self,
        method: Method,
        path: &str,
        who: Who<'_>,
        body: Option<(&str, Vec<u8>)>,
    ) -> (StatusCode, Value) {
        let mut req = Request::builder().method(method).uri(path);
        match who {
            Who::Anonymous => {}
            Who::Bearer(token) => req = req.header(AUTHORIZATION, format!("Bearer {token}")),
            Who::Cookie(secret, origin) => {
                req = req
                    .header(COOKIE, format!("{SESSION_COOKIE}={secret}"))
                    .header("host", "lab.test");
                if let Some(o) = origin {
                    req = req.header(ORIGIN, o);
                }
            }
        }
        let req = match body {
            Some((content_type, bytes)) => req
                .header(CONTENT_TYPE, content_type)
                .header(CONTENT_LENGTH, bytes.len())
                .body(Body::from(bytes)),
            None => req.body(Body::empty()),
        };
        self.send(req.unwrap()).await
    }

    async fn json(
        &self,
        method: Method,
        path: &str,
        who: Who<'_>,
        body: Option<Value>,
    ) -> (StatusCode, Value) {
        let body = body.map(|b| ("application/json", serde_json::to_vec(&b).unwrap()));
        self.raw(method, path, who, body).await
    }

    async fn get(&self, path: &str, who: Who<'_>) -> (StatusCode, Value) {
        self.json(Method::GET, path, who, None).await
    }

    async fn post(&self, path: &str, who: Who<'_>, body: Value) -> (StatusCode, Value) {
        self.json(Method::POST, path, who, Some(body)).await
    }

    /// The OpenAPI document the router serves.
    async fn document(&self) -> Value {
        let (status, doc) = self.get("/api/openapi.json", Who::Anonymous).await;
        assert_eq!(status, StatusCode::OK, "{doc}");
        doc
    }
}

/// Every (METHOD, path) of the document.
fn operations(doc: &Value) -> Vec<(Method, String)> {
    let mut out = Vec::new();
    for (path, item) in doc["paths"].as_object().expect("paths") {
        for key in item.as_object().expect("path item").keys() {
            let methods = [
                "get", "put", "post", "delete", "options", "head", "patch", "trace",
            ];
            if methods.contains(&key.as_str()) {
                out.push((
                    Method::from_bytes(key.to_uppercase().as_bytes()).unwrap(),
                    path.clone(),
                ));
            }
        }
    }
    out
}

/// A documented path with its parameters filled in: `sim-1` for a name, `1` else.
fn concrete(path: &str) -> String {
    path.split('/')
        .map(|seg| match seg {
            "{name}" => "sim-1",
            p if p.starts_with('{') => "1",
            p => p,
        })
        .collect::<Vec<_>>()
        .join("/")
}

fn has_body(m: &Method) -> bool {
    matches!(*m, Method::POST | Method::PUT | Method::PATCH)
}

/// `(status, error, field)` of an answer, for one exact comparison.
fn err(answer: &(StatusCode, Value)) -> (StatusCode, &str, Option<&str>) {
    let (status, body) = answer;
    (
        *status,
        body["error"].as_str().unwrap_or("(no error code)"),
        body["field"].as_str(),
    )
}

/// Every operation of the document is routed: the same request to a path no route
/// has gets the API's JSON 404; this one gets an answer of its own, and never 405.
#[tokio::test]
async fn every_documented_operation_is_routed() {
    let lab = Lab::new().await;
    let doc = lab.document().await;
    let ops = operations(&doc);
    assert!(ops.len() >= 50, "{} operations documented", ops.len());
    let mut ids = BTreeSet::new();
    for (m, path) in &ops {
        let op = &doc["paths"][path][m.as_str().to_lowercase()];
        let id = op["operationId"].as_str().unwrap_or("");
        assert!(ids.insert(id.to_string()), "operationId `{id}` repeated");
        let body = has_body(m).then(|| json!({}));
        let unrouted = lab
            .json(
                m.clone(),
                "/api/no-such-route/1",
                Who::Anonymous,
                body.clone(),
            )
            .await;
        assert_eq!(
            err(&unrouted),
            (StatusCode::NOT_FOUND, "not_found", None),
            "{unrouted:?}"
        );
        let answer = lab
            .json(m.clone(), &concrete(path), Who::Anonymous, body)
            .await;
        assert_ne!(answer.0, StatusCode::METHOD_NOT_ALLOWED, "{m} {path}");
        assert_ne!(answer, unrouted, "{m} {path} is documented but not routed");
    }
}

/// The routes outside the document are the known ones (`UNDOCUMENTED`), each routed
/// and none in the document; and the source has no other: every plain axum route
/// (`.route(...)`, `.route_service`, `.nest`, `.nest_service`) of `server/src/http`
/// is one of them, in `http::router`'s `undocumented` module, so every other route
/// is a `routes!(...)` of a documented handler.
#[tokio::test]
async fn the_undocumented_routes_are_the_known_ones() {
    let lab = Lab::new().await;
    let doc = lab.document().await;
    let documented: BTreeSet<(String, String)> = operations(&doc)
        .into_iter()
        .map(|(m, p)| (m.to_string(), p))
        .collect();
    for (m, path) in UNDOCUMENTED {
        assert!(
            !documented.contains(&(m.to_string(), path.to_string())),
            "{m} {path} is documented"
        );
    }
    // Each is routed: its own answer, not the router's 404 or 405.
    let token = lab.user(Role::Student, "sam").await;
    let who = Who::Bearer(&token);
    for (m, path, want) in [
        // Not a WebSocket upgrade (the live views' own tests open them).
        (Method::GET, "/api/rigs/sim-1/live", StatusCode::BAD_REQUEST),
        (Method::GET, "/api/jobs/1/live", StatusCode::BAD_REQUEST),
        (Method::GET, "/api/openapi.json", StatusCode::OK),
        (Method::GET, "/api/anything/else", StatusCode::NOT_FOUND),
        (Method::DELETE, "/api/anything/else", StatusCode::NOT_FOUND),
        (Method::GET, "/lti/jwks", StatusCode::OK),
        (Method::GET, "/lti/config", StatusCode::OK),
        (Method::GET, "/lti/login", StatusCode::BAD_REQUEST),
        (Method::POST, "/lti/login", StatusCode::BAD_REQUEST),
        (Method::POST, "/lti/launch", StatusCode::BAD_REQUEST),
        (
            Method::POST,
            "/lti/deep-link",
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
    ] {
        let (status, body) = lab.json(m.clone(), path, who, None).await;
        assert_eq!(status, want, "{m} {path}: {body}");
    }

    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/http");
    let mut found = BTreeSet::new();
    for file in std::fs::read_dir(&src).unwrap() {
        let file = file.unwrap().path();
        if file.extension().is_none_or(|x| x != "rs") {
            continue;
        }
        let ast = syn::parse_file(&std::fs::read_to_string(&file).unwrap()).unwrap();
        let mut v = PlainRoutes {
            modules: vec![file.file_stem().unwrap().to_string_lossy().into_owned()],
            found: Vec::new(),
        };
        syn::visit::Visit::visit_file(&mut v, &ast);
        for (at, call, path) in v.found {
            assert_eq!(
                at, "mod::undocumented",
                "`.{call}({path})` in {at}: a plain route outside `http::undocumented` \
                 (list a documented handler with `routes!`, or an undocumented one there)"
            );
            assert_eq!(call, "route", "`.{call}({path})` in {at}");
            found.insert(path);
        }
    }
    let known: BTreeSet<String> = UNDOCUMENTED.iter().map(|(_, p)| p.to_string()).collect();
    assert_eq!(found, known);
}

/// The plain axum routes a file adds: (module, method name, path literal).
struct PlainRoutes {
    modules: Vec<String>,
    found: Vec<(String, String, String)>,
}

impl<'a> syn::visit::Visit<'a> for PlainRoutes {
    fn visit_item_mod(&mut self, m: &'a syn::ItemMod) {
        if m.ident == "tests" {
            return; // a module's unit tests build routers of their own
        }
        self.modules.push(m.ident.to_string());
        syn::visit::visit_item_mod(self, m);
        self.modules.pop();
    }

    fn visit_expr_method_call(&mut self, call: &'a syn::ExprMethodCall) {
        let name = call.method.to_string();
        if ["route", "route_service", "nest", "nest_service"].contains(&name.as_str()) {
            let path = match call.args.first() {
                Some(syn::Expr::Lit(syn::ExprLit {
                    lit: syn::Lit::Str(s),
                    ..
                })) => s.value(),
                _ => "(not a literal)".into(),
            };
            self.found.push((self.modules.join("::"), name, path));
        }
        syn::visit::visit_expr_method_call(self, call);
    }
}

/// Without a session or token every operation but the public ones answers 401
/// `unauthorized`, before looking at its body; a token that is not one too.
#[tokio::test]
async fn without_a_session_every_operation_is_401() {
    let lab = Lab::new().await;
    let doc = lab.document().await;
    // Public: logging in, the LTI launch's exchange for a session; the rig agent's
    // link authenticates with a rig token, after the WebSocket upgrade's headers.
    let public = [
        (Method::POST, "/api/login"),
        (Method::POST, "/api/lti/session"),
        (Method::GET, "/api/agent"),
    ];
    let mut checked = 0;
    for (m, path) in operations(&doc) {
        if public.iter().any(|(pm, pp)| *pm == m && *pp == path) {
            continue;
        }
        let body = has_body(&m).then(|| json!({}));
        for who in [Who::Anonymous, Who::Bearer("cpl_not-a-token")] {
            let answer = lab
                .json(m.clone(), &concrete(&path), who, body.clone())
                .await;
            assert_eq!(
                err(&answer),
                (StatusCode::UNAUTHORIZED, "unauthorized", None),
                "{m} {path}: {answer:?}"
            );
        }
        checked += 1;
    }
    assert!(checked >= 45, "{checked}");
}

/// A job body that is valid (the virtual target, so that no rig is involved).
fn job() -> Value {
    json!({
        "target": "virtual",
        "configuration": "gantry",
        "controller": {"gains": K_GANTRY},
        "reference": {"kind": "square", "amplitude": 0.05, "period": 8},
        "duration_s": 1.0,
    })
}

/// `job()` with the value at `path` replaced.
fn job_with(path: &[&str], v: Value) -> Value {
    let mut b = job();
    let (last, parents) = path.split_last().unwrap();
    let mut cur = &mut b;
    for p in parents {
        cur = &mut cur[*p];
    }
    cur[*last] = v;
    b
}

/// A bad value answers 422 `validation_failed` naming the field; an unknown key is
/// the body's shape, 400 `bad_request` naming it; neither stores a job.
#[tokio::test]
async fn bad_job_bodies_name_their_field() {
    let lab = Lab::new().await;
    let token = lab.user(Role::Student, "erin").await;
    let who = Who::Bearer(&token);
    let unprocessable = StatusCode::UNPROCESSABLE_ENTITY;
    let cases = [
        (
            job_with(&["controller", "gains"], json!([1, 2, 3, 4])),
            (unprocessable, "validation_failed", "controller.gains"),
        ),
        (
            job_with(&["controller"], json!({"poles": [[-1, 0], [-2, 0]]})),
            (unprocessable, "validation_failed", "controller.poles"),
        ),
        (
            job_with(&["controller"], json!({"lqr": {"q": [1, 2, 3], "r": 1}})),
            (unprocessable, "validation_failed", "controller.lqr.q"),
        ),
        (
            job_with(
                &["controller"],
                json!({"lqr": {"q": [1, 1, 1, 1, 1], "r": 0}}),
            ),
            (unprocessable, "validation_failed", "controller.lqr.r"),
        ),
        (
            job_with(&["reference", "amplitude"], json!(0.5)),
            (unprocessable, "validation_failed", "reference.amplitude"),
        ),
        (
            job_with(&["duration_s"], json!(61)),
            (unprocessable, "validation_failed", "duration_s"),
        ),
        (
            job_with(&["duration_s"], json!("ten")),
            (unprocessable, "validation_failed", "duration_s"),
        ),
        (
            job_with(&["colour"], json!("red")),
            (StatusCode::BAD_REQUEST, "bad_request", "colour"),
        ),
        (
            job_with(&["reference", "phase"], json!(1)),
            (StatusCode::BAD_REQUEST, "bad_request", "reference.phase"),
        ),
    ];
    for (body, (status, code, field)) in cases {
        let answer = lab.post("/api/jobs", who, body.clone()).await;
        assert_eq!(err(&answer), (status, code, Some(field)), "{body}");
        assert!(answer.1["reason"].is_string(), "{answer:?}");
    }
    // Not JSON at all.
    let answer = lab
        .raw(
            Method::POST,
            "/api/jobs",
            who,
            Some(("application/json", b"{\"target\": ".to_vec())),
        )
        .await;
    assert_eq!(answer.0, StatusCode::BAD_REQUEST, "{answer:?}");
    assert_eq!(answer.1["error"], "bad_request", "{answer:?}");
    let (status, jobs) = lab.get("/api/jobs", who).await;
    assert_eq!((status, jobs), (StatusCode::OK, json!([])));
}

/// A student reaches none of the instructors' routes: 403 `forbidden` where the
/// route is theirs to know of (their course's assignments, gradebook), as
/// docs/api.md and docs/grading.md give the roles.
#[tokio::test]
async fn a_student_is_refused_the_instructors_routes() {
    let lab = Lab::new().await;
    let carol = lab.user(Role::Instructor, "carol").await;
    let bob = lab.user(Role::Student, "bob").await;
    let (carol, bob) = (Who::Bearer(&carol), Who::Bearer(&bob));
    let (status, course) = lab
        .post("/api/courses", carol, json!({"name": "Control 2026"}))
        .await;
    assert_eq!(status, StatusCode::CREATED, "{course}");
    let cid = course["id"].as_i64().unwrap();
    let (status, v) = lab
        .post(
            &format!("/api/courses/{cid}/members"),
            carol,
            json!({"user": "bob"}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{v}");
    let (status, a) = lab
        .raw(
            Method::POST,
            &format!("/api/courses/{cid}/assignments"),
            carol,
            Some(("application/toml", ASSIGNMENT.as_bytes().to_vec())),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{a}");
    let aid = a["id"].as_i64().unwrap();

    let forbidden = (StatusCode::FORBIDDEN, "forbidden", None);
    for (m, path, body) in [
        (
            Method::POST,
            "/api/courses".to_string(),
            Some(json!({"name": "Mine"})),
        ),
        (Method::GET, "/api/users".to_string(), None),
        (
            Method::POST,
            "/api/users".to_string(),
            Some(json!({"name": "eve", "password": "eve-password", "role": "student"})),
        ),
        (
            Method::POST,
            format!("/api/courses/{cid}/members"),
            Some(json!({"user": "bob"})),
        ),
        (
            Method::POST,
            format!("/api/courses/{cid}/assignments"),
            Some(json!({})),
        ),
        (
            Method::PUT,
            format!("/api/assignments/{aid}"),
            Some(json!({})),
        ),
        (
            Method::POST,
            format!("/api/assignments/{aid}/regrade"),
            None,
        ),
        (
            Method::GET,
            format!("/api/assignments/{aid}/gradebook"),
            None,
        ),
        (
            Method::GET,
            format!("/api/assignments/{aid}/gradebook.csv"),
            None,
        ),
        (
            Method::PATCH,
            "/api/rigs/sim-1".to_string(),
            Some(json!({"open_queue": false})),
        ),
        (Method::GET, "/api/rig-tokens".to_string(), None),
    ] {
        let answer = lab.json(m.clone(), &path, bob, body).await;
        assert_eq!(err(&answer), forbidden, "{m} {path}: {answer:?}");
    }
    // The same student reads the course and its assignment.
    assert_eq!(
        lab.get(&format!("/api/courses/{cid}"), bob).await.0,
        StatusCode::OK
    );
    assert_eq!(
        lab.get(&format!("/api/assignments/{aid}"), bob).await.0,
        StatusCode::OK
    );
}

/// docs/api.md: "A job you may not see answers 404 on every endpoint (read,
/// recording, cancel, live), exactly as a job that does not exist."
#[tokio::test]
async fn a_student_cannot_reach_another_students_job() {
    let lab = Lab::new().await;
    let alice = lab.user(Role::Student, "alice").await;
    let bob = lab.user(Role::Student, "bob").await;
    let (alice, bob) = (Who::Bearer(&alice), Who::Bearer(&bob));
    let (status, j) = lab.post("/api/jobs", alice, job()).await;
    assert_eq!(status, StatusCode::CREATED, "{j}");
    let id = j["id"].as_i64().unwrap();
    assert_eq!(
        lab.get(&format!("/api/jobs/{id}"), alice).await.0,
        StatusCode::OK
    );
    let missing = 1_000_000;
    for job_id in [id, missing] {
        for (m, path) in [
            (Method::GET, format!("/api/jobs/{job_id}")),
            (Method::GET, format!("/api/jobs/{job_id}/recording.csv")),
            (Method::GET, format!("/api/jobs/{job_id}/recording.json")),
            (Method::POST, format!("/api/jobs/{job_id}/cancel")),
            (Method::POST, format!("/api/jobs/{job_id}/diagnose")),
        ] {
            let answer = lab.json(m.clone(), &path, bob, None).await;
            assert_eq!(
                err(&answer),
                (StatusCode::NOT_FOUND, "not_found", None),
                "{m} {path}: {answer:?}"
            );
        }
    }
    let (status, list) = lab.get("/api/jobs", bob).await;
    assert_eq!((status, list), (StatusCode::OK, json!([])));
}

/// docs/api.md "Security": a change that a cookie authenticates must come from the
/// lab's origin. A foreign `Origin` or `Sec-Fetch-Site` is 403 `cross_site_request`
/// naming the header; a body another site could send (`text/plain`) is 415 naming
/// `Content-Type`; a request with neither header is no browser's cross-site
/// request and passes (to the handler, which then judges the body); the same
/// origin passes; a bearer token is not checked.
#[tokio::test]
async fn cookie_changes_from_another_site_are_refused() {
    let lab = Lab::new().await;
    let token = lab.user(Role::Student, "dora").await;
    let session = lab.session("dora").await;
    let bad = job_with(&["duration_s"], json!(61));
    let json_body = || Some(("application/json", serde_json::to_vec(&bad).unwrap()));
    let foreign = Who::Cookie(&session, Some("https://evil.example"));
    let answer = lab
        .raw(Method::POST, "/api/jobs", foreign, json_body())
        .await;
    assert_eq!(
        err(&answer),
        (StatusCode::FORBIDDEN, "cross_site_request", Some("Origin")),
        "{answer:?}"
    );
    let req = Request::post("/api/jobs")
        .header(COOKIE, format!("{SESSION_COOKIE}={session}"))
        .header("sec-fetch-site", "cross-site")
        .header(CONTENT_TYPE, "application/json")
        .header(CONTENT_LENGTH, 2)
        .body(Body::from("{}"))
        .unwrap();
    let answer = lab.send(req).await;
    assert_eq!(
        err(&answer),
        (
            StatusCode::FORBIDDEN,
            "cross_site_request",
            Some("Sec-Fetch-Site")
        ),
        "{answer:?}"
    );
    // A DELETE too (no body), and a cookie logout.
    let answer = lab
        .raw(Method::DELETE, "/api/tokens/1", foreign, None)
        .await;
    assert_eq!(err(&answer).1, "cross_site_request", "{answer:?}");
    let answer = lab.raw(Method::POST, "/api/logout", foreign, None).await;
    assert_eq!(err(&answer).1, "cross_site_request", "{answer:?}");

    let no_origin = Who::Cookie(&session, None);
    let text = Some(("text/plain", serde_json::to_vec(&bad).unwrap()));
    let answer = lab.raw(Method::POST, "/api/jobs", no_origin, text).await;
    assert_eq!(
        err(&answer),
        (
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            Some("Content-Type")
        ),
        "{answer:?}"
    );
    let passes = (
        StatusCode::UNPROCESSABLE_ENTITY,
        "validation_failed",
        Some("duration_s"),
    );
    for who in [
        no_origin,
        Who::Cookie(&session, Some("http://lab.test")),
        Who::Bearer(&token),
    ] {
        let answer = lab.raw(Method::POST, "/api/jobs", who, json_body()).await;
        assert_eq!(err(&answer), passes, "{answer:?}");
    }
    // Nothing was stored, and the session still works.
    let (status, list) = lab.get("/api/jobs", no_origin).await;
    assert_eq!((status, list), (StatusCode::OK, json!([])));
}

/// A body over 2 MiB answers 413 `payload_too_large` naming `body`, before any
/// handler reads it.
#[tokio::test]
async fn an_oversized_body_is_413() {
    let lab = Lab::new().await;
    let token = lab.user(Role::Student, "fay").await;
    let who = Who::Bearer(&token);
    let big = format!("{{\"pad\": \"{}\"}}", "x".repeat(3 << 20)).into_bytes();
    for path in ["/api/jobs", "/api/tokens", "/api/jobs/1/diagnose"] {
        let answer = lab
            .raw(
                Method::POST,
                path,
                who,
                Some(("application/json", big.clone())),
            )
            .await;
        assert_eq!(
            err(&answer),
            (
                StatusCode::PAYLOAD_TOO_LARGE,
                "payload_too_large",
                Some("body")
            ),
            "{path}: {answer:?}"
        );
    }
}
