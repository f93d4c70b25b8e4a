//! Numbers out of their physical range are refused naming the field; a recording
//! holding NaN is not diagnosed (422, not 500).

use crate::common::*;
use reqwest::StatusCode;
use serde_json::{json, Value};
use std::time::Duration;

#[tokio::test(flavor = "multi_thread")]
async fn nonsense_numbers_are_refused_and_bad_recordings_not_diagnosed() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    class(&s, &["alice"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    let base = job("virtual", "gantry", K_GANTRY, json!({"kind": "zero"}), 2.0);
    let with = |k: &str, v: Value| {
        let mut b = base.clone();
        b[k] = v;
        b
    };
    let push =
        |f: f64, d: f64| json!([{"kind": "force_pulse", "at": 0.5, "duration_s": d, "force_n": f}]);
    for (body, field) in [
        (
            with("disturbances", push(1e308, 0.1)),
            "disturbances[0].force_n",
        ),
        (
            with("disturbances", push(5.0, 1e308)),
            "disturbances[0].duration_s",
        ),
        (
            with(
                "reference",
                json!({"kind": "square", "amplitude": 0.05, "period": 1e-300}),
            ),
            "reference.period",
        ),
        (with("duration_s", json!(5e-324)), "duration_s"),
        (
            with("controller", json!({"gains": [1e300, 1.0, 1.0, 1.0, 1.0]})),
            "controller.gains[0]",
        ),
    ] {
        let (st, e) = alice.post("/api/jobs", body).await;
        assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{field}: {e}");
        assert_eq!(e["field"], field, "{e}");
    }
    // A recording holding NaN rows (as the 1e308 push stored) is answered 422.
    let (st, j) = alice.post("/api/jobs", base.clone()).await;
    assert_eq!(st, StatusCode::CREATED, "{j}");
    let id = j["id"].as_i64().unwrap();
    assert_eq!(
        alice.wait_job(id, Duration::from_secs(60)).await["status"],
        "done"
    );
    let (_, csv) = alice.text(&format!("/api/jobs/{id}/recording.csv")).await;
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    let n = lines.len();
    for l in lines[n / 2..].iter_mut().filter(|l| !l.starts_with('#')) {
        let mut cells: Vec<&str> = l.split(',').collect();
        cells[1] = "NaN";
        *l = cells.join(",");
    }
    let mut enc = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::default());
    std::io::Write::write_all(&mut enc, (lines.join("\n") + "\n").as_bytes()).unwrap();
    let db = sqlx::SqlitePool::connect(&format!("sqlite://{}", s.db.display()))
        .await
        .unwrap();
    // Stored as the former codec (the CSV deflated), which the server still reads.
    sqlx::query("UPDATE recordings SET blob = ?, codec = 'csv-deflate' WHERE job_id = ?")
        .bind(enc.finish().unwrap())
        .bind(id)
        .execute(&db)
        .await
        .unwrap();
    let (st, e) = alice
        .post(&format!("/api/jobs/{id}/diagnose"), json!({}))
        .await;
    assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["field"], "recording", "{e}");
}
