//! Every validation rule of `POST /api/jobs`: a 4xx JSON error naming the field, and
//! nothing stored.

use crate::common::*;
use serde_json::{json, Value};

fn base() -> Value {
    job(
        "virtual",
        "gantry",
        K_GANTRY,
        json!({"kind": "square", "amplitude": 0.05, "period": 8}),
        5.0,
    )
}

fn with(path: &[&str], v: Value) -> Value {
    let mut b = base();
    let mut cur = &mut b;
    for p in &path[..path.len() - 1] {
        cur = &mut cur[*p];
    }
    cur[path[path.len() - 1]] = v;
    b
}

fn without(key: &str) -> Value {
    let mut b = base();
    b.as_object_mut().unwrap().remove(key);
    b
}

#[tokio::test(flavor = "multi_thread")]
async fn every_bad_submission_names_its_field_and_stores_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, &add_user(&s.db, "student", "erin", "erin-password"));
    let samples =
        |values: Vec<f64>, dt: f64| json!({"kind": "samples", "dt": dt, "values": values});
    let cases: Vec<(Value, &str)> = vec![
        (with(&["target"], json!("moon-rig")), "target"),
        (with(&["target"], json!(7)), "target"),
        (without("target"), "target"),
        (
            with(&["configuration"], json!("upside_down")),
            "configuration",
        ),
        (without("configuration"), "configuration"),
        (with(&["controller"], json!({})), "controller"),
        (
            with(
                &["controller"],
                json!({"gains": [1, 2, 3, 4, 5], "poles": []}),
            ),
            "controller",
        ),
        (
            with(&["controller"], json!({"pid": [1, 2, 3]})),
            "controller",
        ),
        (
            with(&["controller"], json!({"gains": [1, 2, 3, 4]})),
            "controller.gains",
        ),
        (
            with(&["controller"], json!({"gains": [1, 2, "x", 4, 5]})),
            "controller.gains[2]",
        ),
        (
            with(&["controller"], json!({"poles": [[-1, 0], [-2, 0]]})),
            "controller.poles",
        ),
        (
            with(
                &["controller"],
                json!({"poles": [[-1, 1], [-2, 0], [-3, 0], [-4, 0], [-5, 0]]}),
            ),
            "controller.poles[0]",
        ),
        (
            with(
                &["controller"],
                json!({"poles": [[-1, 0], [-2], [-3, 0], [-4, 0], [-5, 0]]}),
            ),
            "controller.poles[1]",
        ),
        (
            with(&["controller"], json!({"lqr": {"q": [1, 2, 3], "r": 1}})),
            "controller.lqr.q",
        ),
        (
            with(
                &["controller"],
                json!({"lqr": {"q": [1, -2, 3, 4, 5], "r": 1}}),
            ),
            "controller.lqr.q",
        ),
        (
            with(
                &["controller"],
                json!({"lqr": {"q": [[1,2,0,0,0],[0,1,0,0,0],[0,0,1,0,0],[0,0,0,1,0],[0,0,0,0,1]], "r": 1}}),
            ),
            "controller.lqr.q",
        ),
        (
            with(
                &["controller"],
                json!({"lqr": {"q": [1, 1, 1, 1, 1], "r": 0}}),
            ),
            "controller.lqr.r",
        ),
        (
            with(&["controller"], json!({"lqr": {"q": [1, 1, 1, 1, 1]}})),
            "controller.lqr.r",
        ),
        (
            json!({"target": "virtual", "configuration": "cart_only", "controller": {"lqr": {"q": [1, 1, 0, 0, 1], "r": 1}}, "reference": {"kind": "zero"}, "duration_s": 1}),
            "configuration",
        ),
        (
            with(
                &["controller"],
                json!({"poles": [[-1, 0], [-1, 0], [-1, 0], [-1, 0], [-5000, 0]]}),
            ),
            "controller.poles[4]",
        ),
        (
            with(
                &["controller"],
                json!({"lqr": {"q": [1e12, 1, 1, 1, 1], "r": 1}}),
            ),
            "controller.lqr.q",
        ),
        (
            with(&["reference"], json!({"kind": "triangle"})),
            "reference.kind",
        ),
        (
            with(&["reference"], json!({"amplitude": 0.01})),
            "reference.kind",
        ),
        (with(&["reference", "period"], json!(0)), "reference.period"),
        (
            with(&["reference", "period"], json!(-3)),
            "reference.period",
        ),
        (
            with(&["reference", "amplitude"], json!(0.5)),
            "reference.amplitude",
        ),
        (
            with(&["reference"], json!({"kind": "sine", "amplitude": 0.02})),
            "reference.period",
        ),
        (
            with(
                &["reference"],
                json!({"kind": "step", "amplitude": 0.02, "at": -1}),
            ),
            "reference.at",
        ),
        (
            with(&["reference"], samples(vec![], 0.01)),
            "reference.values",
        ),
        (
            with(&["reference"], samples(vec![0.0, 0.2], 0.01)),
            "reference.values[1]",
        ),
        (
            with(&["reference"], samples(vec![0.0; 10], 0.0)),
            "reference.dt",
        ),
        (
            with(&["reference"], samples(vec![0.0; 10], 0.0001)),
            "reference.dt",
        ),
        (
            with(&["reference"], samples(vec![0.0; 6002], 0.01)),
            "reference.values",
        ),
        (with(&["duration_s"], json!(0)), "duration_s"),
        (with(&["duration_s"], json!(61)), "duration_s"),
        (with(&["duration_s"], json!("ten")), "duration_s"),
        (without("duration_s"), "duration_s"),
        (with(&["colour"], json!("red")), "colour"),
        (with(&["reference", "phase"], json!(1)), "reference.phase"),
    ];
    for (body, field) in &cases {
        let (st, e) = api.post("/api/jobs", body.clone()).await;
        assert!(st.is_client_error(), "{field}: status {st} for {body}");
        assert_eq!(e["field"], *field, "{body} -> {e}");
        assert!(e["reason"].as_str().is_some_and(|r| !r.is_empty()), "{e}");
        assert!(e["error"].is_string(), "{e}");
    }
    // Not JSON at all.
    let r = api
        .http
        .post(format!("{}/api/jobs", s.base))
        .bearer_auth(api.token.as_ref().unwrap())
        .body("{not json")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 400);
    let e: Value = r.json().await.unwrap();
    assert_eq!(e["error"], "bad_request");
    // Nothing was stored.
    let (_, list) = api.get("/api/jobs").await;
    assert_eq!(list, json!([]));
    // A sampled reference of 60 s is fine.
    let (st, j) = api
        .post(
            "/api/jobs",
            with(&["reference"], samples(vec![0.01; 6001], 0.01)),
        )
        .await;
    assert_eq!(st, 201, "{j}");
}
