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

    // Watch 0.8 s of the run go by, then leave.
    let t1 = f1["t"].as_f64().unwrap();
    let mut seen = t1;
    while seen < t1 + 0.8 {
        seen = next_frame(&mut first).await["t"].as_f64().unwrap();
    }
    drop(first);
    // Reconnect: the stream resumes at the run's present, not at its start.
    let mut again = alice.ws(&format!("/api/jobs/{id}/live")).await.unwrap();
    let f2 = next_frame(&mut again).await;
    assert!(
        f2["t"].as_f64().unwrap() >= seen,
        "left at t = {seen} s, resumed at {f2}"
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
    // Bob saw no frame of alice's run, up to the rig's going idle after it.
    loop {
        let m = next_json(&mut spy).await;
        assert_ne!(m["type"], "frame", "bob got a frame of alice's run: {m}");
        if m["type"] == "rig" && m["status"] == "idle" {
            break;
        }
    }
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
    // Still queued, maybe more than once (the position or the estimate moved),
    // then the run, then its end.
    let waiting = seq.iter().take_while(|s| **s == "queued").count();
    assert_eq!(seq[waiting..], ["running", "done"], "{seq:?}");
    for q in &statuses[..waiting] {
        assert_eq!(q["position"], 0, "{q}");
        assert!(q["estimated_start"].is_string(), "{q}");
    }
    // 1 s at 100 frames per second.
    assert!(frames.len() >= 95, "{} frames", frames.len());
    assert_eq!(
        api.wait_job(aid, Duration::from_secs(5)).await["status"],
        "done"
    );
}

/// Every operation the OpenAPI document lists is routed: a request to it (anonymous,
/// an empty JSON body, `sim-1` for a name and `1` for any other path parameter)
/// gets an answer of its own, not the unknown route's 404 nor a 405.
#[tokio::test(flavor = "multi_thread")]
async fn every_operation_of_the_openapi_document_is_routed() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let anon = Api::anonymous(&s);
    let (st, doc) = anon.get("/api/openapi.json").await;
    assert_eq!(st, StatusCode::OK);
    let paths = doc["paths"].as_object().expect("paths");
    let mut operations = 0;
    for (path, item) in paths {
        let concrete = path
            .split('/')
            .map(|seg| match seg {
                "{name}" => "sim-1",
                p if p.starts_with('{') => "1",
                p => p,
            })
            .collect::<Vec<_>>()
            .join("/");
        for (method, _) in item.as_object().expect("path item") {
            let Ok(m) = reqwest::Method::from_bytes(method.to_uppercase().as_bytes()) else {
                continue; // "parameters", "summary", ...
            };
            let body = matches!(
                m,
                reqwest::Method::POST | reqwest::Method::PUT | reqwest::Method::PATCH
            )
            .then(|| json!({}));
            // The same request to a path no route has: the router's own answer.
            let unrouted = anon
                .send(m.clone(), "/api/no-such-route/1", body.clone())
                .await;
            let (st, answer) = anon.send(m.clone(), &concrete, body).await;
            assert_ne!(
                st,
                StatusCode::METHOD_NOT_ALLOWED,
                "{method} {path} is documented, but the path has no such method"
            );
            assert_ne!(
                (st, &answer),
                (unrouted.0, &unrouted.1),
                "{method} {path} is documented but not routed"
            );
            operations += 1;
        }
    }
    // The document is the whole API, not a part of it: the routes docs/api.md
    // describes, jobs, rigs, slots, courses, assignments, gradebooks, diagnosis.
    assert!(operations >= 38, "{operations} operations documented");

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
