//! The whole path through the real API: users from the CLI and a roster, a cookie
//! login, a submission, the live stream, and the recording read back and checked
//! against a direct simulation of the same job.

use crate::common::*;
use reqwest::StatusCode;
use rt_loop::recording::Recording;
use rt_loop::reference::Reference;
use rt_loop::sim::{simulate, Experiment};
use rt_loop::{Configuration, RigParams};
use serde_json::json;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread")]
async fn submit_watch_and_read_back_a_virtual_job() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (_inst, _course) = class(&s, &["alice", "bob"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    let (st, me) = alice.get("/api/me").await;
    assert_eq!((st, me["role"].as_str()), (StatusCode::OK, Some("student")));

    // The issue's example submission (shorter): LQR designed on the server.
    let body = json!({"target": "virtual", "configuration": "inverted",
        "controller": {"lqr": {"q": [200, 0, 500, 0, 1300], "r": 0.35}},
        "reference": {"kind": "square", "amplitude": 0.03, "period": 4}, "duration_s": 3});
    let (st, job) = alice.post("/api/jobs", body).await;
    assert_eq!(st, StatusCode::CREATED, "{job}");
    assert_eq!(job["status"], "queued");
    let id = job["id"].as_i64().unwrap();
    // The gains are the paper's LQR (within 0.5 %), its poles the paper's.
    let k: Vec<f64> = job["gains"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    for (got, paper) in k.iter().zip(K_INVERTED) {
        assert!((got - paper).abs() <= 0.005 * paper.abs(), "K {k:?}");
    }
    let re: Vec<f64> = job["closed_loop_poles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["re"].as_f64().unwrap())
        .collect();
    assert!(
        (re[0] + 11.7).abs() < 0.1 && re.iter().all(|r| *r < 0.0),
        "{re:?}"
    );
    let k: [f64; 5] = k.try_into().unwrap();

    // Watch it live: running, frames at 100 Hz, then done.
    let mut ws = alice.ws(&format!("/api/jobs/{id}/live")).await.unwrap();
    let (frames, statuses) = read_live(&mut ws, Duration::from_secs(30)).await;
    let names: Vec<&str> = statuses
        .iter()
        .filter_map(|s| s["status"].as_str())
        .collect();
    assert!(names.contains(&"running"), "{names:?}");
    assert_eq!(names.last(), Some(&"done"), "{names:?}");
    assert!(
        frames.len() >= 280 && frames.len() <= 301,
        "{} frames for 3 s at 100 Hz",
        frames.len()
    );
    let ts: Vec<f64> = frames.iter().map(|f| f["t"].as_f64().unwrap()).collect();
    assert!(ts.windows(2).all(|w| w[1] > w[0]), "frames in time order");
    let dt = (ts[ts.len() - 1] - ts[0]) / (ts.len() - 1) as f64;
    assert!((dt - 0.01).abs() < 1e-3, "frame spacing {dt} s");

    let job = alice.wait_job(id, Duration::from_secs(30)).await;
    assert_eq!(job["status"], "done", "{job}");
    let m = &job["metrics"];
    assert_eq!(m["samples"], 6001);
    // The paper's LQR balances: the rod stays within 0.1 rad of upright.
    assert!(m["max_abs_angle_rad"].as_f64().unwrap() < 0.1, "{m}");
    assert!(job["telemetry"]["realtime_factor"].as_f64().unwrap() > 0.0);

    // The recording, in the interchange format, equals a direct simulation of the job.
    let (st, csv) = alice.text(&format!("/api/jobs/{id}/recording.csv")).await;
    assert_eq!(st, StatusCode::OK);
    let (st, side) = alice.text(&format!("/api/jobs/{id}/recording.json")).await;
    assert_eq!(st, StatusCode::OK);
    let rec = Recording::from_reader(&side, csv.as_bytes(), "job").unwrap();
    assert_eq!(rec.meta.configuration, Configuration::Inverted);
    let mut exp = Experiment::state_feedback(
        RigParams::default(),
        Configuration::Inverted,
        k,
        Reference::Square {
            amplitude: 0.03,
            period: 4.0,
        },
        3.0,
    );
    exp.soft_limit_m = Some(0.13);
    exp.fall_limit_rad = Some(0.6);
    let direct = simulate(&exp).recording;
    assert_eq!(rec.len(), direct.len());
    let worst = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    // Equal to the CSV's printed precision (0.1 um, 0.1 urad, 10 uN).
    assert!(worst(&rec.x, &direct.x) <= 1e-7, "x");
    assert!(worst(&rec.theta, &direct.theta) <= 1e-7, "theta");
    assert!(worst(&rec.u, &direct.u) <= 1e-5, "u");
    // The live frames are the recording's samples every 10 ms.
    let f = &frames[150];
    let i = (f["t"].as_f64().unwrap() * 2000.0).round() as usize;
    assert!((f["x"].as_f64().unwrap() - direct.x[i]).abs() < 1e-6);

    // A finished job's live stream answers its final status at once.
    let mut ws = alice.ws(&format!("/api/jobs/{id}/live")).await.unwrap();
    let (frames, statuses) = read_live(&mut ws, Duration::from_secs(5)).await;
    assert!(frames.is_empty());
    assert_eq!(statuses[0]["status"], "done");

    // Logging out ends the session.
    let (st, _) = alice.post("/api/logout", json!({})).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    let stale = Api {
        http: reqwest::Client::new(),
        ..alice.clone()
    };
    let r = stale
        .http
        .get(format!("{}/api/me", s.base))
        .header("cookie", alice.cookie.clone().unwrap())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
}

#[tokio::test(flavor = "multi_thread")]
async fn idempotency_key_returns_the_first_job() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, &add_user(&s.db, "student", "dora", "dora-password"));
    let body = job(
        "virtual",
        "gantry",
        K_GANTRY,
        json!({"kind": "step", "amplitude": 0.05}),
        1.0,
    );
    let send = |b: serde_json::Value| {
        let api = api.clone();
        async move {
            let r = api
                .http
                .post(format!("{}/api/jobs", api.base))
                .bearer_auth(api.token.as_ref().unwrap())
                .header("idempotency-key", "abc-1")
                .json(&b)
                .send()
                .await
                .unwrap();
            (r.status(), r.json::<serde_json::Value>().await.unwrap())
        }
    };
    let (st1, j1) = send(body.clone()).await;
    let (st2, j2) = send(body.clone()).await;
    assert_eq!((st1, st2), (StatusCode::CREATED, StatusCode::OK));
    assert_eq!(j1["id"], j2["id"]);
    let mut other = body.clone();
    other["duration_s"] = json!(2.0);
    let (st3, e) = send(other).await;
    assert_eq!(st3, StatusCode::CONFLICT, "{e}");
    let (_, list) = api.get("/api/jobs").await;
    assert_eq!(list.as_array().unwrap().len(), 1);
}
