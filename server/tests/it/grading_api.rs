//! Assignments and grading end to end through the real HTTP API on a real SQLite
//! file: an instructor creates an assignment, two students submit (one good, one
//! poor), the gradebook ranks them as a person would and its CSV matches.

use crate::common::{add_user, Api, Server, K_GANTRY};
use reqwest::StatusCode;
use serde_json::{json, Value};
use std::time::Duration;

const ASSIGNMENT: &str = r#"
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
[metrics]
settling_band = 0.05
[[criteria]]
metric = "settling_time_s"
weight = 3
full = 3.0
zero = 6.0
[[criteria]]
metric = "pendulum_max_dev_rad"
weight = 2
full = 0.05
zero = 0.15
[[criteria]]
metric = "supervisor_stopped"
equals = false
"#;

async fn post_toml(api: &Api, path: &str, toml: &str) -> (StatusCode, Value) {
    send_toml(api, reqwest::Method::POST, path, toml).await
}

/// An assignment's TOML sent with the caller's token; the status and the JSON answer.
async fn send_toml(
    api: &Api,
    method: reqwest::Method,
    path: &str,
    toml: &str,
) -> (StatusCode, Value) {
    let r = api
        .http
        .request(method, format!("{}{path}", api.base))
        .bearer_auth(api.token.as_deref().unwrap())
        .header("content-type", "application/toml")
        .body(toml.to_string())
        .send()
        .await
        .unwrap();
    let st = r.status();
    (st, r.json().await.unwrap_or(Value::Null))
}

async fn put_toml(api: &Api, path: &str, toml: &str) -> (StatusCode, Value) {
    send_toml(api, reqwest::Method::PUT, path, toml).await
}

/// Submit an attempt and wait for its grade.
async fn attempt(api: &Api, aid: i64, gains: [f64; 5]) -> Value {
    let (st, v) = api
        .post(
            &format!("/api/assignments/{aid}/attempts"),
            json!({"controller": {"gains": gains}}),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    let job = v["job_id"].as_i64().unwrap();
    api.wait_job(job, Duration::from_secs(60)).await;
    let t0 = std::time::Instant::now();
    loop {
        let (st, list) = api.get(&format!("/api/assignments/{aid}/attempts")).await;
        assert_eq!(st, StatusCode::OK, "{list}");
        if let Some(a) = list.as_array().unwrap().iter().find(|a| a["job_id"] == job) {
            if !a["grade"].is_null() {
                return a.clone();
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "attempt on job {job} not graded"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn instructor_assigns_students_submit_gradebook_ranks() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("lab.db");
    // The instructor account exists before the server starts (the CLI's job).
    let token = add_user(&db, "instructor", "carol", "carol-password");
    let server = Server::start(dir.path(), &[]);
    let carol = Api::bearer(&server, &token);
    let (st, course) = carol
        .post("/api/courses", json!({"name": "Control 2026"}))
        .await;
    assert_eq!(st, StatusCode::CREATED, "{course}");
    let cid = course["id"].as_i64().unwrap();
    for name in ["alice", "bob"] {
        let (st, v) = carol
            .post(
                "/api/users",
                json!({"name": name, "password": format!("{name}-password"), "role": "student"}),
            )
            .await;
        assert_eq!(st, StatusCode::CREATED, "{v}");
        let (st, v) = carol
            .post(
                &format!("/api/courses/{cid}/members"),
                json!({"user": name}),
            )
            .await;
        assert_eq!(st, StatusCode::OK, "{v}");
    }
    let token_of = |name: &'static str| {
        let s = &server;
        async move {
            let api = Api::login(s, name, &format!("{name}-password")).await;
            let (st, t) = api.post("/api/tokens", json!({"label": "test"})).await;
            assert_eq!(st, StatusCode::CREATED, "{t}");
            Api::bearer(s, t["token"].as_str().unwrap())
        }
    };
    let alice = token_of("alice").await;
    let bob = token_of("bob").await;

    // A bad assignment is refused naming the field; a good one is stored.
    let (st, e) = post_toml(
        &carol,
        &format!("/api/courses/{cid}/assignments"),
        &ASSIGNMENT.replace("duration_s = 8.0", "duration_s = 80.0"),
    )
    .await;
    assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["field"], "duration_s");
    let (st, e) = post_toml(
        &alice,
        &format!("/api/courses/{cid}/assignments"),
        ASSIGNMENT,
    )
    .await;
    assert_eq!(st, StatusCode::FORBIDDEN, "{e}");
    let (st, a) = post_toml(
        &carol,
        &format!("/api/courses/{cid}/assignments"),
        ASSIGNMENT,
    )
    .await;
    assert_eq!(st, StatusCode::CREATED, "{a}");
    let aid = a["id"].as_i64().unwrap();
    assert_eq!(a["version"], 1);
    let (st, seen) = alice.get(&format!("/api/assignments/{aid}")).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(seen["spec"]["title"], "Gantry crane: square-wave tracking");

    // Alice submits the paper's design; Bob a sluggish one.
    let good = attempt(&alice, aid, K_GANTRY).await;
    let poor = attempt(&bob, aid, [40.0, 20.0, -10.0, 1.0, -30.0]).await;
    let (gt, pt) = (
        good["grade"]["total"].as_f64().unwrap(),
        poor["grade"]["total"].as_f64().unwrap(),
    );
    assert!(gt > pt + 20.0, "alice {gt}, bob {pt}");
    assert_eq!(good["grade"]["version"], 1);
    assert_eq!(
        good["grade"]["metrics"]["steps"].as_array().unwrap().len(),
        2
    );
    assert_eq!(
        good["grade"]["score"]["criteria"].as_array().unwrap().len(),
        3
    );
    // The grade links to the recording, which the student can read.
    let link = good["links"]["recording_csv"].as_str().unwrap();
    let (st, csv) = alice.text(link).await;
    assert_eq!(st, StatusCode::OK);
    assert!(csv.starts_with("t,x,theta,u"));
    // Each student sees only their own attempts.
    let (_, mine) = bob.get(&format!("/api/assignments/{aid}/attempts")).await;
    assert_eq!(mine.as_array().unwrap().len(), 1);
    assert_eq!(mine[0]["student"]["name"], "bob");

    // The gradebook ranks Alice first, and the CSV says the same.
    let (st, gb) = carol
        .get(&format!("/api/assignments/{aid}/gradebook"))
        .await;
    assert_eq!(st, StatusCode::OK, "{gb}");
    let rows = gb["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(
        (rows[0]["student"].as_str(), rows[0]["rank"].as_i64()),
        (Some("alice"), Some(1))
    );
    assert_eq!(
        (rows[1]["student"].as_str(), rows[1]["rank"].as_i64()),
        (Some("bob"), Some(2))
    );
    let (st, csv) = carol
        .text(&format!("/api/assignments/{aid}/gradebook.csv"))
        .await;
    assert_eq!(st, StatusCode::OK);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "rank,student,total,attempt,attempts,job_id,version,graded_at"
    );
    for (line, row) in lines[1..].iter().zip(rows) {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells[1], row["student"].as_str().unwrap());
        // Two decimals in the CSV (JSON floats may differ from it in the last bit).
        let (c, j) = (
            cells[2].parse::<f64>().unwrap(),
            row["total"].as_f64().unwrap(),
        );
        assert!((c - j).abs() <= 0.005 + 1e-9, "{c} vs {j}");
        assert_eq!(cells[0], row["rank"].to_string());
        assert_eq!(cells[5], row["job_id"].to_string());
    }
    let (st, _) = alice
        .get(&format!("/api/assignments/{aid}/gradebook"))
        .await;
    assert_eq!(st, StatusCode::FORBIDDEN);

    // Bob tries again, better; then he is over the limit of 2 attempts.
    let second = attempt(&bob, aid, K_GANTRY).await;
    assert_eq!(second["number"], 2);
    let (st, e) = bob
        .post(
            &format!("/api/assignments/{aid}/attempts"),
            json!({"controller": {"gains": K_GANTRY}}),
        )
        .await;
    assert_eq!(st, StatusCode::CONFLICT, "{e}");
    assert_eq!(e["field"], "max_attempts");
    // Best attempt (default) vs last attempt.
    let (_, gb) = carol
        .get(&format!("/api/assignments/{aid}/gradebook?gradebook=best"))
        .await;
    let bob_row = gb["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["student"] == "bob")
        .unwrap()
        .clone();
    assert_eq!(bob_row["attempt"], 2);
    assert_eq!(bob_row["attempts"], 2);
    // Alice's second attempt is poor: her best still counts, unless the
    // instructor chooses the last attempt, which then ranks her below Bob.
    let alice_poor = attempt(&alice, aid, [40.0, 20.0, -10.0, 1.0, -30.0]).await;
    assert_eq!(alice_poor["number"], 2);
    let (_, gb) = carol
        .get(&format!("/api/assignments/{aid}/gradebook"))
        .await;
    assert_eq!(gb["gradebook"], "best");
    assert_eq!(
        (
            gb["rows"][0]["student"].as_str(),
            gb["rows"][0]["attempt"].as_i64()
        ),
        (Some("alice"), Some(1))
    );
    let (st, v) = carol
        .send(
            reqwest::Method::PATCH,
            &format!("/api/assignments/{aid}"),
            Some(json!({"gradebook": "last"})),
        )
        .await;
    assert_eq!(st, StatusCode::OK, "{v}");
    let (_, gb) = carol
        .get(&format!("/api/assignments/{aid}/gradebook"))
        .await;
    assert_eq!(gb["gradebook"], "last");
    let rows = gb["rows"].as_array().unwrap();
    assert_eq!(
        (rows[0]["student"].as_str(), rows[0]["attempt"].as_i64()),
        (Some("bob"), Some(2))
    );
    assert_eq!(
        (rows[1]["student"].as_str(), rows[1]["attempt"].as_i64()),
        (Some("alice"), Some(2))
    );

    // The criteria change (a stricter band): a new version, re-graded, history kept.
    let stricter = ASSIGNMENT.replace("full = 3.0\nzero = 6.0", "full = 2.0\nzero = 3.0");
    let (st, v2) = put_toml(&carol, &format!("/api/assignments/{aid}"), &stricter).await;
    assert_eq!(st, StatusCode::OK, "{v2}");
    assert_eq!(v2["version"], 2);
    assert_eq!(v2["versions"].as_array().unwrap().len(), 2);
    let (st, r) = carol
        .post(&format!("/api/assignments/{aid}/regrade"), json!({}))
        .await;
    assert_eq!(st, StatusCode::OK, "{r}");
    assert_eq!(r["regraded"], 4);
    let (_, mine) = alice.get(&format!("/api/assignments/{aid}/attempts")).await;
    let hist = mine[0]["history"].as_array().unwrap();
    assert_eq!(hist.len(), 2);
    assert_eq!(
        (hist[0]["version"].as_i64(), hist[1]["version"].as_i64()),
        (Some(1), Some(2))
    );
    // The paper's gains settle in 2.02-2.06 s: a full score needs 2 s now.
    let (v1, v2) = (
        hist[0]["total"].as_f64().unwrap(),
        hist[1]["total"].as_f64().unwrap(),
    );
    assert!(v2 < v1, "stricter criteria, total {v1} -> {v2}");
    assert_eq!(mine[0]["grade"]["version"], 2);
    // The gradebook counts the new grades: every row's grade is of version 2.
    let (_, gb) = carol
        .get(&format!("/api/assignments/{aid}/gradebook"))
        .await;
    let versions: Vec<_> = gb["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["version"].as_i64())
        .collect();
    assert_eq!(versions, [Some(2), Some(2)], "{gb}");

    // The deadline moves into the past: a late attempt is refused with the reason.
    let late = ASSIGNMENT.replace("2099-01-01T00:00:00Z", "2020-01-01T00:00:00Z");
    let (st, _) = put_toml(&carol, &format!("/api/assignments/{aid}"), &late).await;
    assert_eq!(st, StatusCode::OK);
    let (st, e) = alice
        .post(
            &format!("/api/assignments/{aid}/attempts"),
            json!({"controller": {"gains": K_GANTRY}}),
        )
        .await;
    assert_eq!(st, StatusCode::CONFLICT, "{e}");
    assert_eq!(e["field"], "deadline");
    assert!(e["reason"].as_str().unwrap().contains("2020-01-01"), "{e}");

    // Per student: Alice's own grades, and the instructor's view of them.
    let (st, g) = alice.get("/api/students/alice/grades").await;
    assert_eq!(st, StatusCode::OK, "{g}");
    assert_eq!(g["rows"][0]["assignment_id"], aid);
    let (st, _) = bob.get("/api/students/alice/grades").await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    let (st, csv) = carol.text("/api/students/bob/grades.csv").await;
    assert_eq!(st, StatusCode::OK);
    assert!(
        csv.lines().nth(1).unwrap().contains("Gantry crane"),
        "{csv}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn outsiders_see_nothing_and_the_limit_holds_under_concurrency() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("lab.db");
    let carol_token = add_user(&db, "instructor", "carol", "carol-password");
    let dave_token = add_user(&db, "instructor", "dave", "dave-password");
    let server = Server::start(dir.path(), &[]);
    let carol = Api::bearer(&server, &carol_token);
    let dave = Api::bearer(&server, &dave_token);
    let (_, course) = carol.post("/api/courses", json!({"name": "Control"})).await;
    let cid = course["id"].as_i64().unwrap();
    for (name, enrol) in [("erin", true), ("mallory", false)] {
        let (st, v) = carol
            .post(
                "/api/users",
                json!({"name": name, "password": format!("{name}-password"), "role": "student"}),
            )
            .await;
        assert_eq!(st, StatusCode::CREATED, "{v}");
        if enrol {
            carol
                .post(
                    &format!("/api/courses/{cid}/members"),
                    json!({"user": name}),
                )
                .await;
        }
    }
    let login = |name: &'static str| {
        let s = &server;
        async move {
            let api = Api::login(s, name, &format!("{name}-password")).await;
            let (_, t) = api.post("/api/tokens", json!({})).await;
            Api::bearer(s, t["token"].as_str().unwrap())
        }
    };
    let erin = login("erin").await;
    let mallory = login("mallory").await;
    let (st, a) = post_toml(
        &carol,
        &format!("/api/courses/{cid}/assignments"),
        ASSIGNMENT,
    )
    .await;
    assert_eq!(st, StatusCode::CREATED, "{a}");
    let aid = a["id"].as_i64().unwrap();

    // Not in the course: the assignment does not exist for them.
    for api in [&mallory, &dave] {
        for path in [
            format!("/api/assignments/{aid}"),
            format!("/api/assignments/{aid}/attempts"),
            format!("/api/assignments/{aid}/gradebook"),
        ] {
            let (st, v) = api.get(&path).await;
            assert_eq!(st, StatusCode::NOT_FOUND, "{path}: {v}");
        }
        let (st, _) = api
            .post(
                &format!("/api/assignments/{aid}/attempts"),
                json!({"controller": {"gains": K_GANTRY}}),
            )
            .await;
        assert_eq!(st, StatusCode::NOT_FOUND);
    }
    let (st, _) = put_toml(&dave, &format!("/api/assignments/{aid}"), ASSIGNMENT).await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    // A bad controller is refused naming the field, and uses no attempt.
    let (st, e) = erin
        .post(
            &format!("/api/assignments/{aid}/attempts"),
            json!({"controller": {"gains": [1, 2]}}),
        )
        .await;
    assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["field"], "controller.gains");

    // Ten submissions at once against a limit of two: never more than two attempts.
    let mut tasks = Vec::new();
    for _ in 0..10 {
        let api = erin.clone();
        tasks.push(tokio::spawn(async move {
            api.post(
                &format!("/api/assignments/{aid}/attempts"),
                json!({"controller": {"gains": K_GANTRY}}),
            )
            .await
        }));
    }
    let mut created = 0;
    for t in tasks {
        let (st, v) = t.await.unwrap();
        match st {
            StatusCode::CREATED => created += 1,
            StatusCode::CONFLICT => assert!(v["reason"].is_string(), "{v}"),
            other => panic!("{other}: {v}"),
        }
    }
    // SQLite serialises writers and the check is in the insert: exactly two.
    assert_eq!(created, 2, "{created} attempts created");
    let (_, mine) = erin.get(&format!("/api/assignments/{aid}/attempts")).await;
    assert_eq!(mine.as_array().unwrap().len(), created);
}
