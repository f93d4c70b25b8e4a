//! Disturbances on `POST /api/jobs`: the simulator applies a force pulse on the
//! cart of a virtual job (the recording says so and the cart is pushed), a bad one
//! is refused naming its field, and a rig target refuses them.

use crate::common::*;
use serde_json::json;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread")]
async fn a_force_pulse_pushes_the_cart_of_a_virtual_job() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, &add_user(&s.db, "student", "dora", "dora-password"));
    let reference = json!({"kind": "step", "amplitude": 0.0});
    let plain = job("virtual", "gantry", K_GANTRY, reference.clone(), 4.0);
    let mut pushed = plain.clone();
    pushed["disturbances"] =
        json!([{"kind": "force_pulse", "at": 1.0, "duration_s": 0.1, "force_n": 8.0}]);

    let mut peaks = Vec::new();
    for body in [plain, pushed] {
        let (st, j) = api.post("/api/jobs", body).await;
        assert_eq!(st.as_u16(), 201, "{j}");
        let id = j["id"].as_i64().unwrap();
        let done = api.wait_job(id, Duration::from_secs(60)).await;
        assert_eq!(done["status"], "done", "{done}");
        let (_, side) = api.get(&format!("/api/jobs/{id}/recording.json")).await;
        let (_, csv) = api.text(&format!("/api/jobs/{id}/recording.csv")).await;
        let peak = csv
            .lines()
            .skip(1)
            .filter_map(|l| l.split(',').nth(1)?.parse::<f64>().ok())
            .fold(0.0f64, |a, x| a.max(x.abs()));
        peaks.push((peak, side.get("disturbances").is_some()));
    }
    // At rest with r = 0 the undisturbed cart does not move; 8 N for 0.1 s does.
    assert!(peaks[0].0 < 1e-3 && !peaks[0].1, "{peaks:?}");
    assert!(peaks[1].0 > 5e-3 && peaks[1].1, "{peaks:?}");

    let mut bad = job("virtual", "gantry", K_GANTRY, reference.clone(), 4.0);
    bad["disturbances"] =
        json!([{"kind": "force_pulse", "at": 9.0, "duration_s": 0.1, "force_n": 8.0}]);
    let (st, e) = api.post("/api/jobs", bad).await;
    assert_eq!(st.as_u16(), 422, "{e}");
    assert_eq!(e["field"], "disturbances[0].at", "{e}");

    let mut rig = job("sim-1", "gantry", K_GANTRY, reference, 4.0);
    rig["disturbances"] =
        json!([{"kind": "rod_tap", "at": 1.0, "duration_s": 0.05, "torque_nm": 0.05}]);
    let (st, e) = api.post("/api/jobs", rig).await;
    assert_eq!(st.as_u16(), 422, "{e}");
    assert_eq!(e["field"], "disturbances", "{e}");
}
