//! The access rules: a student cannot read, cancel, download or watch another's job
//! (each answers 404, as for a job that does not exist); the instructor of the
//! student's course can; another instructor cannot; nobody anonymous can. Password
//! guessing is paused per account.

use crate::common::*;
use reqwest::{Method, StatusCode};
use serde_json::json;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread")]
async fn jobs_are_visible_to_their_owner_and_the_owners_instructor_only() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (carol, _course) = class(&s, &["alice", "bob"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    let bob = Api::login(&s, "bob", "bob-password").await;
    let other = Api::bearer(
        &s,
        &add_user(&s.db, "instructor", "oscar", "oscar-password"),
    );
    let admin = Api::bearer(&s, &add_user(&s.db, "admin", "root", "admin-password"));
    let anon = Api::anonymous(&s);

    let body = job(
        "virtual",
        "gantry",
        K_GANTRY,
        json!({"kind": "step", "amplitude": 0.05}),
        1.0,
    );
    let (_, j) = alice.post("/api/jobs", body.clone()).await;
    let id = j["id"].as_i64().unwrap();
    alice.wait_job(id, Duration::from_secs(30)).await;
    // A queued rig job to try cancelling: the rig is closed to the open queue.
    let (st, _) = carol
        .send(
            Method::PATCH,
            "/api/rigs/sim-1",
            Some(json!({"open_queue": false})),
        )
        .await;
    assert_eq!(st, StatusCode::OK);
    let (st, q) = alice
        .post(
            "/api/jobs",
            job("sim-1", "gantry", K_GANTRY, json!({"kind": "zero"}), 1.0),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED, "{q}");
    let qid = q["id"].as_i64().unwrap();

    let paths = |id: i64| {
        vec![
            format!("/api/jobs/{id}"),
            format!("/api/jobs/{id}/recording.csv"),
            format!("/api/jobs/{id}/recording.json"),
        ]
    };
    for p in paths(id) {
        assert_eq!(alice.get(&p).await.0, StatusCode::OK, "{p}");
        assert_eq!(carol.get(&p).await.0, StatusCode::OK, "{p}");
        assert_eq!(admin.get(&p).await.0, StatusCode::OK, "{p}");
        let (st, e) = bob.get(&p).await;
        assert_eq!(
            (st, e["error"].as_str()),
            (StatusCode::NOT_FOUND, Some("not_found")),
            "{p}"
        );
        assert_eq!(other.get(&p).await.0, StatusCode::NOT_FOUND, "{p}");
        assert_eq!(anon.get(&p).await.0, StatusCode::UNAUTHORIZED, "{p}");
    }
    // Same answer as a job that does not exist.
    assert_eq!(bob.get("/api/jobs/99999").await.0, StatusCode::NOT_FOUND);
    // Live: refused before the upgrade.
    for api in [&bob, &other, &anon] {
        let e = api.ws(&format!("/api/jobs/{id}/live")).await.unwrap_err();
        let code = match e {
            tokio_tungstenite::tungstenite::Error::Http(r) => r.status().as_u16(),
            other => panic!("{other}"),
        };
        assert!(code == 404 || code == 401, "{code}");
    }
    assert!(alice.ws(&format!("/api/jobs/{id}/live")).await.is_ok());
    assert!(carol.ws(&format!("/api/jobs/{id}/live")).await.is_ok());
    // Cancel: not bob's, not oscar's.
    assert_eq!(
        bob.post(&format!("/api/jobs/{qid}/cancel"), json!({}))
            .await
            .0,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        other
            .post(&format!("/api/jobs/{qid}/cancel"), json!({}))
            .await
            .0,
        StatusCode::NOT_FOUND
    );
    let (st, c) = alice
        .post(&format!("/api/jobs/{qid}/cancel"), json!({}))
        .await;
    assert_eq!(
        (st, c["status"].as_str()),
        (StatusCode::OK, Some("cancelled"))
    );
    assert_eq!(
        alice
            .post(&format!("/api/jobs/{qid}/cancel"), json!({}))
            .await
            .0,
        StatusCode::CONFLICT
    );
    // Lists: bob sees none of alice's; the instructor sees them.
    let (_, l) = bob.get("/api/jobs").await;
    assert_eq!(l, json!([]));
    let (_, l) = carol.get("/api/jobs").await;
    assert_eq!(l.as_array().unwrap().len(), 2);
    let (_, l) = other.get("/api/jobs").await;
    assert_eq!(l, json!([]));
    // Roles: a student makes no users or courses; an instructor makes no instructors.
    let (st, _) = bob
        .post(
            "/api/users",
            json!({"name": "eve", "password": "12345678", "role": "student"}),
        )
        .await;
    assert_eq!(st, StatusCode::FORBIDDEN);
    let (st, _) = bob.post("/api/courses", json!({"name": "mine"})).await;
    assert_eq!(st, StatusCode::FORBIDDEN);
    let (st, e) = carol
        .post(
            "/api/users",
            json!({"name": "ivan", "password": "12345678", "role": "instructor"}),
        )
        .await;
    assert_eq!(
        (st, e["field"].as_str()),
        (StatusCode::FORBIDDEN, Some("role"))
    );
    let (st, _) = carol
        .post(
            "/api/users",
            json!({"name": "fay", "password": "12345678", "role": "student"}),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED);
    // A bad roster line creates nobody.
    let (st, e) = carol
        .post_csv(
            "/api/courses/1/roster",
            "name,password\ngus,gus-password\nh i,short\n",
        )
        .await;
    assert_eq!(
        (st, e["field"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("roster line 3"))
    );
    assert_eq!(
        Api::anonymous(&s)
            .post(
                "/api/login",
                json!({"name": "gus", "password": "gus-password"})
            )
            .await
            .0,
        StatusCode::UNAUTHORIZED
    );
    // Wrong password.
    let (st, e) = anon
        .post(
            "/api/login",
            json!({"name": "alice", "password": "nope-nope"}),
        )
        .await;
    assert_eq!(
        (st, e["error"].as_str()),
        (StatusCode::UNAUTHORIZED, Some("unauthorized"))
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn password_guessing_is_paused_per_account() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let _ = class(&s, &["alice", "bob"]).await;
    let http = reqwest::Client::new();
    let try_login = |name: &'static str, password: &'static str| {
        let http = http.clone();
        let url = format!("{}/api/login", s.base);
        async move {
            let r = http
                .post(url)
                .json(&json!({"name": name, "password": password}))
                .send()
                .await
                .unwrap();
            let st = r.status();
            (st, r.json::<serde_json::Value>().await.unwrap_or_default())
        }
    };
    for _ in 0..5 {
        let (st, _) = try_login("alice", "not-her-password").await;
        assert_eq!(st, StatusCode::UNAUTHORIZED);
    }
    // The sixth try, even with the right password, waits out the pause.
    let (st, e) = try_login("alice", "alice-password").await;
    assert_eq!(st, StatusCode::TOO_MANY_REQUESTS, "{e}");
    assert_eq!(e["field"], "password", "{e}");
    // Another account is not affected.
    let (st, _) = try_login("bob", "bob-password").await;
    assert_eq!(st, StatusCode::OK);
    // After the pause the right password works, and clears the count.
    tokio::time::sleep(std::time::Duration::from_millis(2100)).await;
    let (st, _) = try_login("alice", "alice-password").await;
    assert_eq!(st, StatusCode::OK);
    let (st, _) = try_login("alice", "not-her-password").await;
    assert_eq!(st, StatusCode::UNAUTHORIZED);
}
