//! Live streams: a reconnecting viewer picks up where the run is (and `?since=`
//! replays), rig spectators see the rig busy but only the frames they may see,
//! and the OpenAPI document lists the API.

use crate::common::*;
use futures_util::StreamExt;
use reqwest::StatusCode;
use serde_json::{json, Value};
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

async fn next_json(ws: &mut Ws) -> Value {
    loop {
        match tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap()
        {
            Message::Text(t) => return serde_json::from_str(&t).unwrap(),
            _ => continue,
        }
    }
}

async fn next_frame(ws: &mut Ws) -> Value {
    loop {
        let v = next_json(ws).await;
        if v["type"] == "frame" {
            return v;
        }
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn reconnects_pick_up_and_spectators_see_only_what_is_theirs() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (carol, _) = class(&s, &["alice", "bob"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    let bob = Api::login(&s, "bob", "bob-password").await;
    let (st, j) = alice
        .post(
            "/api/jobs",
            job(
                "sim-1",
                "gantry",
                K_GANTRY,
                json!({"kind": "square", "amplitude": 0.03, "period": 2}),
                4.0,
            ),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED);
    let id = j["id"].as_i64().unwrap();

    let mut first = alice.ws(&format!("/api/jobs/{id}/live")).await.unwrap();
    let f1 = next_frame(&mut first).await;
    // Spectators of the rig: the instructor gets frames, bob only the rig's state.
    let mut inst = carol.ws("/api/rigs/sim-1/live").await.unwrap();
    let rig_msg = next_json(&mut inst).await;
    assert_eq!(
        (
            rig_msg["type"].as_str(),
            rig_msg["status"].as_str(),
            rig_msg["job"].as_i64()
        ),
        (Some("rig"), Some("busy"), Some(id))
    );
    let fi = next_frame(&mut inst).await;
    assert!(fi["t"].as_f64().unwrap() >= f1["t"].as_f64().unwrap());
    let mut spy = bob.ws("/api/rigs/sim-1/live").await.unwrap();
    let spy_msg = next_json(&mut spy).await;
    assert_eq!(
        (spy_msg["status"].as_str(), &spy_msg["job"]),
        (Some("busy"), &Value::Null)
    );

    tokio::time::sleep(Duration::from_millis(800)).await;
    drop(first);
    // Reconnect: the stream resumes at the run's present, not at its start.
    let mut again = alice.ws(&format!("/api/jobs/{id}/live")).await.unwrap();
    let f2 = next_frame(&mut again).await;
    assert!(
        f2["t"].as_f64().unwrap() > f1["t"].as_f64().unwrap() + 0.5,
        "{f1} then {f2}"
    );
    // `?since=0` replays from the start first.
    let mut replay = alice
        .ws(&format!("/api/jobs/{id}/live?since=0"))
        .await
        .unwrap();
    let f3 = next_frame(&mut replay).await;
    assert_eq!(f3["t"].as_f64().unwrap(), 0.0);
    let (frames, statuses) = read_live(&mut replay, Duration::from_secs(20)).await;
    assert!(
        frames.len() >= 390,
        "{} frames after the first of 4 s at 100 Hz",
        frames.len()
    );
    assert_eq!(statuses.last().unwrap()["status"], "done");
    // Bob saw no frame of alice's run.
    let (bob_frames, _) = read_live(&mut spy, Duration::from_millis(500)).await;
    assert!(bob_frames.is_empty());
}

#[tokio::test(flavor = "multi_thread")]
async fn queued_viewers_see_their_position_then_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, &add_user(&s.db, "student", "hana", "hana-password"));
    let body = job("sim-1", "gantry", K_GANTRY, json!({"kind": "zero"}), 1.0);
    let (_, a) = api.post("/api/jobs", body.clone()).await;
    let (_, b) = api.post("/api/jobs", body).await;
    let (aid, bid) = (a["id"].as_i64().unwrap(), b["id"].as_i64().unwrap());
    let mut ws = api.ws(&format!("/api/jobs/{bid}/live")).await.unwrap();
    let first = next_json(&mut ws).await;
    assert_eq!(
        (first["status"].as_str(), first["position"].as_i64()),
        (Some("queued"), Some(0)),
        "{first}"
    );
    assert!(first["estimated_start"].is_string());
    let (frames, statuses) = read_live(&mut ws, Duration::from_secs(20)).await;
    let seq: Vec<&str> = statuses
        .iter()
        .filter_map(|s| s["status"].as_str())
        .collect();
    assert_eq!(seq.first(), Some(&"running"), "{seq:?}");
    assert_eq!(seq.last(), Some(&"done"));
    assert!(frames.len() >= 95);
    assert_eq!(
        api.wait_job(aid, Duration::from_secs(5)).await["status"],
        "done"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn the_openapi_document_lists_the_endpoints() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (st, doc) = Api::anonymous(&s).get("/api/openapi.json").await;
    assert_eq!(st, StatusCode::OK);
    let paths = doc["paths"].as_object().unwrap();
    for p in [
        "/api/jobs",
        "/api/jobs/{id}",
        "/api/login",
        "/api/rigs/{name}/slots",
        "/api/courses/{id}/roster",
        "/api/jobs/{id}/diagnose",
        "/api/courses/{id}/assignments",
        "/api/assignments/{id}",
        "/api/assignments/{id}/attempts",
        "/api/assignments/{id}/regrade",
        "/api/assignments/{id}/gradebook",
        "/api/assignments/{id}/gradebook.csv",
        "/api/students/{name}/grades",
        "/api/students/{name}/grades.csv",
    ] {
        assert!(paths.contains_key(p), "{p} missing");
    }
    // Each method of a path with several is listed.
    let a = &paths["/api/assignments/{id}"];
    for m in ["get", "put", "patch"] {
        assert!(a.get(m).is_some(), "/api/assignments/{{id}} {m} missing");
    }
    assert!(paths["/api/jobs/{id}/diagnose"].get("post").is_some());
    // Unknown API paths answer JSON 404, the rest the web UI.
    let (st, e) = Api::anonymous(&s).get("/api/nope").await;
    assert_eq!(
        (st, e["error"].as_str()),
        (StatusCode::NOT_FOUND, Some("not_found"))
    );
    let (st, page) = Api::anonymous(&s).text("/courses/1").await;
    assert_eq!(st, StatusCode::OK);
    assert!(page.contains("<html"));
}
