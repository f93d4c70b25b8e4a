//! Durability: a server killed (SIGKILL) during a rig run restarts with nothing
//! lost: the running job is `interrupted`, the rig is idle, finished jobs and their
//! recordings are intact, and the queued jobs run afterwards in their order.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::json;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread")]
async fn a_server_killed_during_a_run_restarts_with_the_job_interrupted() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Server::start(dir.path(), &[]);
    let token = add_user(&s.db, "student", "gail", "gail-password");
    let api = Api::bearer(&s, &token);
    let step = json!({"kind": "step", "amplitude": 0.02});
    // A finished virtual job, to find again after the crash.
    let (_, v) = api
        .post(
            "/api/jobs",
            job("virtual", "gantry", K_GANTRY, step.clone(), 1.0),
        )
        .await;
    let vid = v["id"].as_i64().unwrap();
    let v = api.wait_job(vid, Duration::from_secs(30)).await;
    let (_, csv_before) = api.text(&format!("/api/jobs/{vid}/recording.csv")).await;
    // A long rig run, and two queued behind it.
    let (_, long) = api
        .post(
            "/api/jobs",
            job("sim-1", "gantry", K_GANTRY, step.clone(), 30.0),
        )
        .await;
    let lid = long["id"].as_i64().unwrap();
    let mut queued = Vec::new();
    for _ in 0..2 {
        let (st, q) = api
            .post(
                "/api/jobs",
                job("sim-1", "gantry", K_GANTRY, step.clone(), 0.5),
            )
            .await;
        assert_eq!(st, StatusCode::CREATED);
        queued.push(q["id"].as_i64().unwrap());
    }
    // Wait until it runs and streams.
    let mut ws = api.ws(&format!("/api/jobs/{lid}/live")).await.unwrap();
    let (frames, _) = read_live(&mut ws, Duration::from_secs(2)).await;
    assert!(!frames.is_empty(), "the run streams before the crash");
    let (_, j) = api.get(&format!("/api/jobs/{lid}")).await;
    assert_eq!(j["status"], "running");

    s.kill();
    let s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, &token);
    let (st, j) = api.get(&format!("/api/jobs/{lid}")).await;
    assert_eq!(st, StatusCode::OK, "the token survives the restart");
    assert_eq!(j["status"], "interrupted", "{j}");
    assert!(j["error"].as_str().unwrap().contains("server stopped"));
    // Finished work is intact.
    let (_, v2) = api.get(&format!("/api/jobs/{vid}")).await;
    assert_eq!(v2["metrics"], v["metrics"]);
    let (_, csv_after) = api.text(&format!("/api/jobs/{vid}/recording.csv")).await;
    assert_eq!(csv_before, csv_after);
    // The queued jobs run, in their order, one at a time.
    let a = api.wait_job(queued[0], Duration::from_secs(60)).await;
    let b = api.wait_job(queued[1], Duration::from_secs(60)).await;
    assert_eq!(
        (a["status"].as_str(), b["status"].as_str()),
        (Some("done"), Some("done"))
    );
    assert!(a["finished_at"].as_str().unwrap() <= b["started_at"].as_str().unwrap());
    let (_, rigs) = api.get("/api/rigs").await;
    assert_eq!(rigs[0]["status"], "idle", "{rigs}");
}
