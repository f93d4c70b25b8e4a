//! The rig queue through the API: 50 concurrent submissions to one rig never run two
//! at once, are served round-robin between students, respect the per-student limit;
//! the precheck refuses a controller that would fall, attaching the simulated run;
//! booked slots reserve the rig for their holder.

use crate::common::*;
use reqwest::{Method, StatusCode};
use serde_json::{json, Value};
use std::collections::HashSet;
use std::time::Duration;

fn gantry(duration_s: f64) -> Value {
    job(
        "sim-1",
        "gantry",
        K_GANTRY,
        json!({"kind": "step", "amplitude": 0.02}),
        duration_s,
    )
}

#[tokio::test(flavor = "multi_thread")]
async fn fifty_concurrent_submissions_run_one_at_a_time_round_robin() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let names: Vec<String> = (0..10).map(|i| format!("s{i}")).collect();
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    let (carol, _) = class(&s, &refs).await;
    let mut students = Vec::new();
    for n in &names {
        students.push(Api::login(&s, n, &format!("{n}-password")).await);
    }
    // Hold the queue while it fills, to see its order.
    carol
        .send(
            Method::PATCH,
            "/api/rigs/sim-1",
            Some(json!({"open_queue": false})),
        )
        .await;
    let mut tasks = Vec::new();
    for api in &students {
        for _ in 0..5 {
            let api = api.clone();
            tasks.push(tokio::spawn(async move {
                api.post("/api/jobs", gantry(0.25)).await
            }));
        }
    }
    let mut ids = Vec::new();
    for t in tasks {
        let (st, j) = t.await.unwrap();
        assert_eq!(st, StatusCode::CREATED, "{j}");
        ids.push(j["id"].as_i64().unwrap());
    }
    // The sixth queued job of a student is refused.
    let (st, e) = students[0].post("/api/jobs", gantry(0.25)).await;
    assert_eq!(
        (st, e["error"].as_str(), e["field"].as_str()),
        (
            StatusCode::TOO_MANY_REQUESTS,
            Some("queue_full"),
            Some("target")
        )
    );
    // Positions 0..49, each once; the first ten are ten different students.
    let (_, all) = carol.get("/api/jobs?status=queued").await;
    let all = all.as_array().unwrap();
    assert_eq!(all.len(), 50);
    let mut by_pos: Vec<&Value> = all.iter().collect();
    by_pos.sort_by_key(|j| j["position"].as_i64().unwrap());
    let positions: Vec<i64> = by_pos
        .iter()
        .map(|j| j["position"].as_i64().unwrap())
        .collect();
    assert_eq!(positions, (0..50).collect::<Vec<_>>());
    let first_owners: HashSet<&str> = by_pos[..10]
        .iter()
        .map(|j| j["owner"]["name"].as_str().unwrap())
        .collect();
    assert_eq!(first_owners.len(), 10);
    let est = |j: &Value| j["estimated_start"].as_str().unwrap().to_string();
    assert!(est(by_pos[0]) < est(by_pos[49]));

    // Open the rig; watch it drain.
    carol
        .send(
            Method::PATCH,
            "/api/rigs/sim-1",
            Some(json!({"open_queue": true})),
        )
        .await;
    let mut jobs = Vec::new();
    for id in &ids {
        jobs.push(carol.wait_job(*id, Duration::from_secs(180)).await);
    }
    let mut spans: Vec<(String, String, String)> = jobs
        .iter()
        .map(|j| {
            assert_eq!(j["status"], "done", "{j}");
            assert_eq!(j["telemetry"]["backend"], "rig");
            // Run by the rt-loop's 2 kHz loop, which reports its timing.
            assert_eq!(j["telemetry"]["driver"], "rt-loop", "{j}");
            assert!(j["telemetry"]["periods"].as_u64().unwrap() >= 500, "{j}");
            (
                j["started_at"].as_str().unwrap().into(),
                j["finished_at"].as_str().unwrap().into(),
                j["owner"]["name"].as_str().unwrap().into(),
            )
        })
        .collect();
    spans.sort();
    for w in spans.windows(2) {
        assert!(
            w[0].1 <= w[1].0,
            "two jobs overlapped on the rig: {:?} and {:?}",
            w[0],
            w[1]
        );
    }
    // Round-robin: every run of ten consecutive starts serves ten students.
    for chunk in spans.chunks(10) {
        let owners: HashSet<&str> = chunk.iter().map(|s| s.2.as_str()).collect();
        assert_eq!(owners.len(), 10, "{chunk:?}");
    }
    // Each rig recording has 0.25 s at 2 kHz.
    let (st, csv) = students[3]
        .text(&format!("/api/jobs/{}/recording.csv", ids[17]))
        .await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(csv.lines().count(), 1 + 501);
}

#[tokio::test(flavor = "multi_thread")]
async fn the_precheck_refuses_a_falling_controller_with_the_simulated_run() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, &add_user(&s.db, "student", "finn", "finn-password"));
    // The gantry gains on the inverted pendulum: it falls at once.
    let body = job("sim-1", "inverted", K_GANTRY, json!({"kind": "zero"}), 5.0);
    let (st, e) = api.post("/api/jobs", body).await;
    assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["error"], "refused_by_precheck");
    assert_eq!(e["field"], "controller");
    let sim = &e["simulation"];
    assert_eq!(sim["stopped"]["reason"], "pendulum_fell", "{sim}");
    let frames = &sim["frames"];
    assert_eq!(frames["t"].as_array().unwrap().len(), 501);
    assert!(sim["metrics"]["max_abs_angle_rad"].as_f64().unwrap() > 0.6);
    // Leaving the soft limit: a 13 cm step on a twitchy gain set.
    let body = job(
        "sim-1",
        "gantry",
        [400.0, 0.0, 0.0, 0.0, 0.0],
        json!({"kind": "zero"}),
        2.0,
    );
    let (st, e) = api.post("/api/jobs", body.clone()).await;
    // Pure proportional cart gain with no reference does nothing: accepted.
    assert_eq!(st, StatusCode::CREATED, "{e}");
    let (st, e) = api
        .post(
            "/api/jobs",
            job(
                "sim-1",
                "gantry",
                [-50.0, 0.0, 0.0, 0.0, -50.0],
                json!({"kind": "step", "amplitude": 0.05}),
                5.0,
            ),
        )
        .await;
    assert_eq!(
        (st, e["simulation"]["stopped"]["reason"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("soft_limit")),
        "{e}"
    );
    // Nothing stored for the refused ones; the same job is fine on the virtual target.
    let (_, list) = api.get("/api/jobs").await;
    assert_eq!(list.as_array().unwrap().len(), 1);
    let (st, _) = api
        .post(
            "/api/jobs",
            job(
                "virtual",
                "inverted",
                K_GANTRY,
                json!({"kind": "zero"}),
                2.0,
            ),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_booked_slot_reserves_the_rig_for_its_holder() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (carol, course) = class(&s, &["alice", "bob"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    let bob = Api::login(&s, "bob", "bob-password").await;
    let now = time::OffsetDateTime::now_utc();
    let fmt = |t: time::OffsetDateTime| {
        t.format(&time::format_description::well_known::Rfc3339)
            .unwrap()
    };
    let (st, slot) = carol
        .post("/api/rigs/sim-1/slots", json!({"start": fmt(now - time::Duration::minutes(1)), "end": fmt(now + time::Duration::minutes(30)), "course_id": course}))
        .await;
    assert_eq!(st, StatusCode::CREATED, "{slot}");
    let sid = slot["id"].as_i64().unwrap();
    // Overlapping and inverted slots are refused.
    let (st, e) = carol
        .post("/api/rigs/sim-1/slots", json!({"start": fmt(now), "end": fmt(now + time::Duration::hours(1)), "student": "bob"}))
        .await;
    assert_eq!(
        (st, e["field"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("start"))
    );
    let (st, e) = carol
        .post("/api/rigs/sim-1/slots", json!({"start": fmt(now + time::Duration::hours(2)), "end": fmt(now + time::Duration::hours(1)), "student": "bob"}))
        .await;
    assert_eq!(
        (st, e["field"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("end"))
    );
    // Alice books; bob cannot book it too.
    let (st, b) = alice
        .post(&format!("/api/slots/{sid}/book"), json!({}))
        .await;
    assert_eq!(
        (st, b["booked_by"].as_str()),
        (StatusCode::OK, Some("alice"))
    );
    assert_eq!(
        bob.post(&format!("/api/slots/{sid}/book"), json!({}))
            .await
            .0,
        StatusCode::CONFLICT
    );
    // Bob's job waits; alice's, submitted after, runs.
    let (_, jb) = bob.post("/api/jobs", gantry(0.3)).await;
    let (_, ja) = alice.post("/api/jobs", gantry(0.3)).await;
    let ja = alice
        .wait_job(ja["id"].as_i64().unwrap(), Duration::from_secs(30))
        .await;
    assert_eq!(ja["status"], "done");
    let bid = jb["id"].as_i64().unwrap();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let (_, jb) = bob.get(&format!("/api/jobs/{bid}")).await;
    assert_eq!(jb["status"], "queued", "{jb}");
    // Alice cancels her booking: the open queue resumes and bob's job runs.
    let (st, _) = alice
        .send(Method::DELETE, &format!("/api/slots/{sid}/book"), None)
        .await;
    assert_eq!(st, StatusCode::OK);
    let jb = bob.wait_job(bid, Duration::from_secs(30)).await;
    assert_eq!(jb["status"], "done");
}

#[tokio::test(flavor = "multi_thread")]
async fn cancelling_a_running_rig_job_stops_the_loop_and_keeps_what_ran() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, &add_user(&s.db, "student", "ines", "ines-password"));
    let (_, j) = api.post("/api/jobs", gantry(20.0)).await;
    let id = j["id"].as_i64().unwrap();
    let mut ws = api.ws(&format!("/api/jobs/{id}/live")).await.unwrap();
    let (frames, _) = read_live(&mut ws, Duration::from_millis(1500)).await;
    assert!(!frames.is_empty());
    let (st, c) = api.post(&format!("/api/jobs/{id}/cancel"), json!({})).await;
    assert_eq!(
        (st, c["status"].as_str()),
        (StatusCode::OK, Some("cancelled")),
        "{c}"
    );
    assert_eq!(c["telemetry"]["driver"], "rt-loop", "{c}");
    // The samples taken before the abort are kept: about 1.5 s of the 20 s.
    let n = c["metrics"]["samples"].as_u64().unwrap();
    assert!(n > 1000 && n < 20_000, "{n} samples");
    let (st, _) = api.text(&format!("/api/jobs/{id}/recording.csv")).await;
    assert_eq!(st, StatusCode::OK);
    let (_, rigs) = api.get("/api/rigs").await;
    assert_eq!(rigs[0]["status"], "idle");
}

/// `PATCH /api/slots/{id}` to `[start, end)`.
async fn move_slot(api: &Api, id: i64, start: String, end: String) -> (StatusCode, Value) {
    api.send(
        Method::PATCH,
        &format!("/api/slots/{id}"),
        Some(json!({"start": start, "end": end})),
    )
    .await
}

#[tokio::test(flavor = "multi_thread")]
async fn an_instructor_moves_a_booked_slot_and_the_booking_stays() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (carol, course) = class(&s, &["alice", "bob"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    let at = |h: i64| {
        (time::OffsetDateTime::now_utc() + time::Duration::hours(h))
            .format(&time::format_description::well_known::Rfc3339)
            .unwrap()
    };
    let (_, a) = carol
        .post(
            "/api/rigs/sim-1/slots",
            json!({"start": at(2), "end": at(3), "course_id": course}),
        )
        .await;
    let (_, b) = carol
        .post(
            "/api/rigs/sim-1/slots",
            json!({"start": at(5), "end": at(6), "course_id": course}),
        )
        .await;
    let (aid, bid) = (a["id"].as_i64().unwrap(), b["id"].as_i64().unwrap());
    let (st, _) = alice
        .post(&format!("/api/slots/{aid}/book"), json!({}))
        .await;
    assert_eq!(st, StatusCode::OK);

    // Moved an hour later: same slot, new times, still alice's.
    let (st, moved) = move_slot(&carol, aid, at(3), at(4)).await;
    assert_eq!(st, StatusCode::OK, "{moved}");
    assert_eq!(moved["id"].as_i64(), Some(aid));
    assert_eq!(moved["booked_by"], "alice");
    let (_, list) = carol.get("/api/rigs/sim-1/slots").await;
    let listed = list
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["id"].as_i64() == Some(aid))
        .cloned()
        .unwrap();
    assert_eq!(listed["start"], moved["start"]);

    // Onto the other slot: refused, naming the field; nothing changes.
    let (st, e) = move_slot(&carol, aid, at(5), at(6)).await;
    assert_eq!(
        (st, e["field"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("start")),
        "{e}"
    );
    let (st, e) = move_slot(&carol, bid, at(7), at(6)).await;
    assert_eq!(
        (st, e["field"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("end"))
    );
    // A student may not move slots.
    let (st, _) = move_slot(&alice, bid, at(8), at(9)).await;
    assert_eq!(st, StatusCode::FORBIDDEN);
    let (_, list) = carol.get("/api/rigs/sim-1/slots").await;
    assert_eq!(list.as_array().unwrap().len(), 2, "{list}");
}
