//! `POST /api/jobs/{id}/diagnose` through the real HTTP API: a virtual gantry job,
//! stored, then diagnosed against its declared model: the report of the recording
//! format, no significant mismatch (a virtual run is the model), and the plot data.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::json;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread")]
async fn a_stored_virtual_job_is_diagnosed_through_the_api() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (_inst, _course) = class(&s, &["alice", "bob"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    let reference = json!({"kind": "square", "amplitude": 0.03, "period": 4});
    let (id, d) = alice
        .run_and_diagnose("virtual", reference, 6.0, Duration::from_secs(60))
        .await;
    let rep = &d["report"];
    assert_eq!(
        rep["verdict"], "no_significant_mismatch",
        "{}",
        d["summary"]
    );
    assert_eq!(rep["fit"]["held_out"], true);
    // The virtual run is the declared model's: the held-out residual is the
    // encoders' quantisation (0.11 mm, 1.3 mrad).
    let before = &rep["fit"]["before"];
    assert!(before["x"].as_f64().unwrap() < 0.2e-3, "{rep}");
    assert!(before["theta"].as_f64().unwrap() < 2e-3, "{rep}");
    assert!(rep["diagnosis"].as_array().unwrap().is_empty());
    // The noise floor given is the floor of those errors (the horizon `fit` is
    // measured on), which a run of the declared model itself stays near.
    for s in ["x", "theta"] {
        let floor = d["noise_floor"][s].as_f64().unwrap();
        let err = before[s].as_f64().unwrap();
        assert!(
            floor > 0.0 && err <= 2.0 * floor,
            "{s}: {err} against {floor}"
        );
    }
    assert!(d["method"].as_str().is_some_and(|m| !m.is_empty()));
    let plot = &d["plot"];
    let n = plot["t"].as_array().unwrap().len();
    assert!(n > 100);
    for k in ["recording", "nominal", "corrected"] {
        assert_eq!(plot["signals"]["x"][k].as_array().unwrap().len(), n, "{k}");
    }

    // Bad input is named; someone else's job is not found.
    let (st, e) = alice
        .post(
            &format!("/api/jobs/{id}/diagnose"),
            json!({"train_fraction": 2}),
        )
        .await;
    assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["field"], "train_fraction");
    let bob = Api::login(&s, "bob", "bob-password").await;
    let (st, _) = bob
        .post(&format!("/api/jobs/{id}/diagnose"), json!({}))
        .await;
    assert_eq!(st, StatusCode::NOT_FOUND);
}
