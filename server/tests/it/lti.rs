//! LTI 1.3 against a platform this project did not write: `tests/lti/lms.py`, a
//! small LMS on the `lti1p3platform` package (PyPI), in a venv under target/
//! (`tests/lti/venv.sh`). Each test starts the lab and the LMS, registers the LMS
//! with `cartpole-lab lti add-platform`, and launches the lab from it as a browser
//! would: the LMS's login initiation, the lab's OIDC request, the LMS's auto-posted
//! id_token. Checked: a student lands signed in on the assignment of the mapped
//! course, an instructor on the gradebook; deep linking returns an item the
//! platform accepts; a graded attempt's score reaches the LMS's AGS endpoint, also
//! when the LMS was down at grading time; a roster sync creates the members;
//! refused launches (bad signature, wrong iss or aud, expired, replayed nonce,
//! unknown deployment, no or unknown role) answer an error page naming the claim
//! and create nothing.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const ASSIGNMENT: &str = r#"
title = "Gantry crane: square-wave tracking"
configuration = "gantry"
duration_s = 6.0
runs_on = "virtual"
[reference]
kind = "square"
amplitude = 0.05
period = 6.0
[[criteria]]
metric = "pendulum_max_dev_rad"
weight = 1
full = 0.05
zero = 0.15
"#;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The test LMS, a child process.
struct Lms {
    child: Child,
    base: String,
    http: reqwest::Client,
}

impl Lms {
    fn start(tool: &str) -> Self {
        let out = Command::new(repo().join("tests/lti/venv.sh"))
            .stderr(Stdio::inherit())
            .output()
            .expect("tests/lti/venv.sh (needs python3)");
        assert!(out.status.success(), "tests/lti/venv.sh failed");
        let python = String::from_utf8(out.stdout).unwrap().trim().to_string();
        let mut child = Command::new(python)
            .arg(repo().join("tests/lti/lms.py"))
            .args(["--tool", tool])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start the test LMS");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let base = line
            .trim()
            .strip_prefix("listening on ")
            .unwrap_or_else(|| panic!("the LMS said {line:?}"))
            .to_string();
        Self {
            child,
            base,
            http: reqwest::Client::new(),
        }
    }

    async fn state(&self) -> Value {
        let r = self
            .http
            .get(format!("{}/admin/state", self.base))
            .send()
            .await
            .unwrap();
        r.json().await.unwrap()
    }

    async fn set_down(&self, down: bool) {
        let r = self
            .http
            .post(format!("{}/admin/down?on={}", self.base, u8::from(down)))
            .send()
            .await
            .unwrap();
        assert!(r.status().is_success());
    }

    async fn set_roster(&self, ctx: &str, members: Value) {
        let r = self
            .http
            .post(format!("{}/admin/roster/{ctx}", self.base))
            .json(&members)
            .send()
            .await
            .unwrap();
        assert!(r.status().is_success());
    }
}

impl Drop for Lms {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The lab, the LMS registered with it by the CLI, and an admin.
struct World {
    lab: Server,
    lms: Lms,
    admin: Api,
    _dir: tempfile::TempDir,
}

async fn world() -> World {
    let dir = tempfile::tempdir().unwrap();
    let lab = Server::start(dir.path(), &[]);
    let admin = Api::bearer(&lab, &add_user(&lab.db, "admin", "root", "admin-password"));
    let lms = Lms::start(&lab.base);
    let out = Command::new(BIN)
        .args([
            "lti",
            "add-platform",
            "--client-id",
            "cartpole-lab",
            "--deployment-id",
            "deployment-1",
        ])
        .arg("--issuer")
        .arg(&lms.base)
        .arg("--auth-url")
        .arg(format!("{}/authorize", lms.base))
        .arg("--token-url")
        .arg(format!("{}/token", lms.base))
        .arg("--jwks-url")
        .arg(format!("{}/jwks", lms.base))
        .arg("--db")
        .arg(&lab.db)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    World {
        lab,
        lms,
        admin,
        _dir: dir,
    }
}

/// What the LMS posted to the lab, and the lab's answer.
struct Launched {
    status: StatusCode,
    location: String,
    body: String,
    form: Vec<(String, String)>,
    action: String,
}

/// `name="NAME" value="VALUE"` pairs and the action of an auto-posting form.
fn form_of(html: &str) -> (String, Vec<(String, String)>) {
    let attr = |s: &str, name: &str| -> Option<String> {
        let i = s.find(&format!("{name}=\""))? + name.len() + 2;
        Some(
            s[i..i + s[i..].find('"')?]
                .replace("&amp;", "&")
                .replace("&quot;", "\""),
        )
    };
    let action = attr(html, "action").unwrap_or_default();
    let fields = html
        .split("<input")
        .skip(1)
        .filter_map(|i| Some((attr(i, "name")?, attr(i, "value")?)))
        .collect();
    (action, fields)
}

impl World {
    /// Launch from the LMS (`/launch?QUERY`) and post its form to the lab.
    async fn launch(&self, query: &str) -> Launched {
        let http = reqwest::Client::new(); // follows the login's redirects
        let r = http
            .get(format!("{}/launch?{query}", self.lms.base))
            .send()
            .await
            .unwrap();
        let html = r.text().await.unwrap();
        let (action, form) = form_of(&html);
        assert!(
            action.ends_with("/lti/launch"),
            "the LMS did not post to the lab: {html}"
        );
        self.post_launch(action, form).await
    }

    async fn post_launch(&self, action: String, form: Vec<(String, String)>) -> Launched {
        let http = reqwest::Client::builder()
            .redirect(reqwest::redirect::Policy::none())
            .build()
            .unwrap();
        let r = http.post(&action).form(&form).send().await.unwrap();
        let status = r.status();
        let location = r
            .headers()
            .get("location")
            .map(|v| v.to_str().unwrap().to_string())
            .unwrap_or_default();
        Launched {
            status,
            location,
            body: r.text().await.unwrap(),
            form,
            action,
        }
    }

    /// A launch that must land on the web UI: its route and the signed-in client.
    async fn land(&self, query: &str) -> (String, Api) {
        let l = self.launch(query).await;
        assert_eq!(l.status, StatusCode::SEE_OTHER, "{}", l.body);
        let (route, code) = l.location.split_once("lti_code=").expect(&l.location);
        let (st, s) = Api::anonymous(&self.lab)
            .post("/api/lti/session", json!({"code": code}))
            .await;
        assert_eq!(st, StatusCode::OK, "{s}");
        // A code serves once.
        let (st, _) = Api::anonymous(&self.lab)
            .post("/api/lti/session", json!({"code": code}))
            .await;
        assert_eq!(st, StatusCode::UNAUTHORIZED);
        let route = route.trim_end_matches(['&', '?']).to_string();
        (route, Api::bearer(&self.lab, s["token"].as_str().unwrap()))
    }

    /// The instructor's first launch (the course is made), an assignment, and
    /// deep linking it into the LMS course: (instructor, course id, assignment id, LMS item).
    async fn linked_assignment(&self) -> (Api, i64, i64, usize) {
        let (route, prof) = self.land("user=prof&role=Instructor").await;
        assert_eq!(route, "/#/assignments");
        let (_, me) = prof.get("/api/me").await;
        assert_eq!(me["role"], "instructor");
        let (_, courses) = prof.get("/api/courses").await;
        let course = &courses.as_array().unwrap()[0];
        assert_eq!(course["name"], "Control engineering (course-1)");
        let cid = course["id"].as_i64().unwrap();
        let r = prof
            .http
            .post(format!("{}/api/courses/{cid}/assignments", self.lab.base))
            .bearer_auth(prof.token.as_deref().unwrap())
            .header("content-type", "application/toml")
            .body(ASSIGNMENT)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::CREATED);
        let aid = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();

        // Deep linking: the picker lists the assignment; the pick goes back to the LMS.
        let l = self.launch("user=prof&role=Instructor&deep_link=1").await;
        assert_eq!(l.status, StatusCode::OK, "{}", l.body);
        let pick = l
            .body
            .split("<form")
            .find(|f| f.contains(&format!("value=\"assignment:{aid}\"")))
            .unwrap_or_else(|| panic!("the picker does not offer assignment {aid}: {}", l.body));
        let (_, fields) = form_of(pick);
        let r = reqwest::Client::new()
            .post(format!("{}/lti/deep-link", self.lab.base))
            .form(&fields)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::OK);
        let (action, jwt) = form_of(&r.text().await.unwrap());
        assert_eq!(action, format!("{}/deeplink/return", self.lms.base));
        let r = reqwest::Client::new()
            .post(&action)
            .form(&jwt)
            .send()
            .await
            .unwrap();
        let answer = r.text().await.unwrap();
        assert!(
            answer.contains("lms-added"),
            "the LMS refused the content item: {answer}"
        );
        let items = self.lms.state().await["items"].as_array().unwrap().clone();
        let item = items.last().unwrap();
        assert_eq!(item["type"], "ltiResourceLink");
        assert_eq!(item["custom"]["assignment_id"], aid.to_string());
        assert_eq!(item["lineItem"]["scoreMaximum"], 100);
        // The pick is single-use.
        let again = reqwest::Client::new()
            .post(format!("{}/lti/deep-link", self.lab.base))
            .form(&fields)
            .send()
            .await
            .unwrap();
        assert_eq!(again.status(), StatusCode::BAD_REQUEST);
        (prof, cid, aid, items.len())
    }

    async fn counts(&self) -> (usize, usize) {
        let (_, users) = self.admin.get("/api/users").await;
        let (_, courses) = self.admin.get("/api/courses").await;
        (
            users.as_array().unwrap().len(),
            courses.as_array().unwrap().len(),
        )
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn students_land_on_the_assignment_and_instructors_on_the_gradebook() {
    let w = world().await;
    let (prof, cid, aid, item) = w.linked_assignment().await;

    let (route, bob) = w.land(&format!("user=bob&role=Learner&item={item}")).await;
    assert_eq!(route, format!("/#/new?assignment={aid}"));
    let (_, me) = bob.get("/api/me").await;
    assert_eq!(me["role"], "student");
    assert!(me["name"].as_str().unwrap().starts_with("Bob-"), "{me}");
    let (st, a) = bob.get(&format!("/api/assignments/{aid}")).await;
    assert_eq!(st, StatusCode::OK, "the student sees the assignment: {a}");
    let (_, members) = prof.get(&format!("/api/courses/{cid}/members")).await;
    assert!(
        members
            .as_array()
            .unwrap()
            .iter()
            .any(|m| m["id"] == me["id"]),
        "{members}"
    );
    // The account is by (platform, sub): a second launch is the same account.
    let (_, bob2) = w.land(&format!("user=bob&role=Learner&item={item}")).await;
    assert_eq!(bob2.get("/api/me").await.1["id"], me["id"]);
    // An LMS account has no password to log in with.
    let (st, _) = Api::anonymous(&w.lab)
        .post(
            "/api/login",
            json!({"name": me["name"], "password": "!lti: signs in through its LMS"}),
        )
        .await;
    assert_eq!(st, StatusCode::UNAUTHORIZED);

    let (route, prof2) = w
        .land(&format!("user=prof&role=Instructor&item={item}"))
        .await;
    assert_eq!(route, format!("/#/gradebook?assignment={aid}"));
    let (st, gb) = prof2
        .get(&format!("/api/assignments/{aid}/gradebook"))
        .await;
    assert_eq!(st, StatusCode::OK, "{gb}");

    // A student launching into a course no instructor has opened is turned away.
    let l = w.launch("user=eve&role=Learner&context=course-2").await;
    assert_eq!(l.status, StatusCode::BAD_REQUEST);
    assert!(
        l.body.contains("id=\"lti-error-field\">context<"),
        "{}",
        l.body
    );

    // The tool's key set and configuration page.
    let (st, jwks) = Api::anonymous(&w.lab).get("/lti/jwks").await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(jwks["keys"][0]["alg"], "RS256");
    let (_, cfg) = Api::anonymous(&w.lab).text("/lti/config").await;
    assert!(cfg.contains(&format!("{}/lti/login", w.lab.base)), "{cfg}");
}

/// Poll `f` until it answers `Some`, at most `timeout`.
async fn until<T, F, Fut>(timeout: Duration, what: &str, mut f: F) -> T
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Option<T>>,
{
    let t0 = Instant::now();
    loop {
        if let Some(v) = f().await {
            return v;
        }
        assert!(t0.elapsed() < timeout, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_graded_score_reaches_the_lms_after_it_recovers() {
    let w = world().await;
    let (prof, _, aid, item) = w.linked_assignment().await;
    let (_, bob) = w.land(&format!("user=bob&role=Learner&item={item}")).await;

    w.lms.set_down(true).await;
    let (st, att) = bob
        .post(
            &format!("/api/assignments/{aid}/attempts"),
            json!({"controller": {"gains": K_GANTRY}}),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED, "{att}");
    // Graded while the LMS is down: the score waits, tried again and again.
    let row = until(
        Duration::from_secs(120),
        "a pending score tried twice",
        || async {
            let (_, gb) = prof.get(&format!("/api/assignments/{aid}/gradebook")).await;
            let row = gb["rows"][0].clone();
            let p = &row["passback"];
            (p["state"] == "pending" && p["tries"].as_i64() >= Some(2)).then_some(row)
        },
    )
    .await;
    assert!(
        row["passback"]["last_error"]
            .as_str()
            .unwrap()
            .contains("503"),
        "{row}"
    );
    assert!(w.lms.state().await["refused_while_down"].as_i64().unwrap() >= 2);
    assert!(w.lms.state().await["scores"].as_array().unwrap().is_empty());

    // The tool's key rotates meanwhile: the LMS checks the next client assertion
    // against the new key, and the old one stays published.
    let out = Command::new(BIN)
        .args(["lti", "rotate-key", "--db"])
        .arg(&w.lab.db)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let new_kid = String::from_utf8(out.stdout).unwrap().trim().to_string();
    let (_, jwks) = Api::anonymous(&w.lab).get("/lti/jwks").await;
    let kids: Vec<&str> = jwks["keys"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k["kid"].as_str().unwrap())
        .collect();
    assert_eq!(kids.len(), 2, "{jwks}");
    assert_eq!(kids[0], new_kid, "the signing key is listed first");

    w.lms.set_down(false).await;
    let scores = until(Duration::from_secs(60), "the score at the LMS", || async {
        let s = w.lms.state().await["scores"].as_array().unwrap().clone();
        (!s.is_empty()).then_some(s)
    })
    .await;
    let total = row["total"].as_f64().unwrap();
    let s = &scores[0];
    assert_eq!(s["userId"], "sub-bob");
    assert!(
        (s["scoreGiven"].as_f64().unwrap() - total).abs() < 1e-9,
        "{s} vs {total}"
    );
    assert_eq!(s["scoreMaximum"], 100.0);
    assert_eq!(s["gradingProgress"], "FullyGraded");
    let job = row["job_id"].as_i64().unwrap();
    assert!(
        s["comment"]
            .as_str()
            .unwrap()
            .contains(&format!("/#/jobs/{job}")),
        "{s}"
    );
    let (_, gb) = prof.get(&format!("/api/assignments/{aid}/gradebook")).await;
    assert_eq!(gb["rows"][0]["passback"]["state"], "sent", "{gb}");
    assert_eq!(scores.len(), 1, "sent once: {scores:?}");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_roster_sync_creates_the_members() {
    let w = world().await;
    let (route, prof) = w.land("user=prof&role=Instructor").await;
    assert_eq!(route, "/#/assignments");
    let cid = prof.get("/api/courses").await.1[0]["id"].as_i64().unwrap();
    let learner = "http://purl.imsglobal.org/vocab/lis/v2/membership#Learner";
    w.lms
        .set_roster(
            "course-1",
            json!([
                {"user_id": "sub-carl", "name": "Carl", "roles": [learner]},
                {"user_id": "sub-dana", "name": "Dana", "roles": [learner], "status": "Active"},
                {"user_id": "sub-prof", "name": "Prof", "roles": ["http://purl.imsglobal.org/vocab/lis/v2/membership#Instructor"]},
                {"user_id": "sub-zed", "name": "Zed", "roles": ["http://example.org/Janitor"]},
            ]),
        )
        .await;
    let (st, r) = prof
        .post(&format!("/api/lti/courses/{cid}/roster-sync"), json!({}))
        .await;
    assert_eq!(st, StatusCode::OK, "{r}");
    assert_eq!(
        (
            r["members"].as_u64(),
            r["created"].as_u64(),
            r["enrolled"].as_u64(),
            r["skipped"].as_u64()
        ),
        (Some(4), Some(2), Some(2), Some(1)),
        "{r}"
    );
    let (_, members) = prof.get(&format!("/api/courses/{cid}/members")).await;
    let names: Vec<&str> = members
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    assert!(
        names[0].starts_with("Carl-") && names[1].starts_with("Dana-"),
        "{names:?}"
    );
    // Carl launching later is the account the sync made.
    let (_, carl) = w.land("user=carl&role=Learner").await;
    assert_eq!(carl.get("/api/me").await.1["name"], names[0]);
    // A second sync creates nobody; Dana leaving the LMS course leaves the lab's.
    w.lms
        .set_roster(
            "course-1",
            json!([
                {"user_id": "sub-carl", "name": "Carl", "roles": [learner]},
                {"user_id": "sub-dana", "name": "Dana", "roles": [learner], "status": "Deleted"},
            ]),
        )
        .await;
    let (_, r) = prof
        .post(&format!("/api/lti/courses/{cid}/roster-sync"), json!({}))
        .await;
    assert_eq!(
        (r["created"].as_u64(), r["removed"].as_u64()),
        (Some(0), Some(1)),
        "{r}"
    );
    // A student may not sync.
    let (st, _) = carl
        .post(&format!("/api/lti/courses/{cid}/roster-sync"), json!({}))
        .await;
    assert_eq!(st, StatusCode::FORBIDDEN);
}

#[tokio::test(flavor = "multi_thread")]
async fn refused_launches_name_the_claim_and_create_nothing() {
    let w = world().await;
    let before = w.counts().await;
    for (mode, field) in [
        ("bad_signature", "signature"),
        ("wrong_iss", "iss"),
        ("wrong_aud", "aud"),
        ("expired", "exp"),
        ("unknown_deployment", "deployment_id"),
        ("no_role", "roles"),
        ("unknown_role", "roles"),
    ] {
        let l = w
            .launch(&format!("user=mallory&role=Instructor&mode={mode}"))
            .await;
        assert_eq!(l.status, StatusCode::BAD_REQUEST, "{mode}: {}", l.body);
        assert!(
            l.body.contains(&format!("id=\"lti-error-field\">{field}<")),
            "{mode}: the page should name `{field}`: {}",
            l.body
        );
        assert!(
            l.body.contains("The lab could not open this link"),
            "{}",
            l.body
        );
        assert_eq!(w.counts().await, before, "{mode} created something");
    }
    // A replayed launch: the same id_token and state posted twice.
    let ok = w.launch("user=prof&role=Instructor").await;
    assert_eq!(ok.status, StatusCode::SEE_OTHER, "{}", ok.body);
    let after_ok = w.counts().await;
    assert_eq!(after_ok, (before.0 + 1, before.1 + 1));
    let replay = w.post_launch(ok.action.clone(), ok.form.clone()).await;
    assert_eq!(replay.status, StatusCode::BAD_REQUEST);
    assert!(
        replay.body.contains("id=\"lti-error-field\">nonce<"),
        "{}",
        replay.body
    );
    assert_eq!(w.counts().await, after_ok);
    // A launch code that was never issued.
    let (st, e) = Api::anonymous(&w.lab)
        .post("/api/lti/session", json!({"code": "made-up"}))
        .await;
    assert_eq!(
        (st, e["field"].as_str()),
        (StatusCode::UNAUTHORIZED, Some("code"))
    );
}
