//! `cartpole-lab serve --sim-effect RIG/NAME:PARAM=VALUE`: a simulated rig whose plant
//! has an effect its declared model leaves out. A job run on that rig through the HTTP
//! API, then diagnosed: the verdict is `explained`, the concealed effect is named first
//! with its parameter fitted near the truth, and the held-out error drops. A bad value
//! stops the server with a message naming the option.

use crate::common::*;
use serde_json::json;
use std::process::Command;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread")]
async fn the_diagnosis_names_the_effect_a_rig_conceals() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(
        dir.path(),
        &[
            "--sim-rigs",
            "2",
            "--sim-effect",
            "sim-2/force_gain_error:gain=0.8",
        ],
    );
    let token = add_user(&s.db, "student", "alice", "alice-password");
    let alice = Api::bearer(&s, &token);
    let reference = json!({"kind": "square", "amplitude": 0.05, "period": 8});
    let (_, d) = alice
        .run_and_diagnose("sim-2", reference, 12.0, Duration::from_secs(120))
        .await;
    let rep = &d["report"];
    assert_eq!(rep["verdict"], "explained", "{}", d["summary"]);
    let first = &rep["diagnosis"][0];
    assert_eq!(first["effect"], "force_gain_error", "{}", d["summary"]);
    let gain = first["parameters"]["gain"].as_f64().unwrap();
    assert!(
        (gain - 0.8).abs() < 0.04,
        "gain fitted {gain}, concealed 0.8"
    );
    let fit = &rep["fit"];
    let (before, after) = (
        fit["before"]["x"].as_f64().unwrap(),
        fit["after"]["x"].as_f64().unwrap(),
    );
    assert!(after < 0.5 * before, "held-out x RMS {before} -> {after}");
}

#[test]
fn a_bad_sim_effect_is_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    for (value, reason) in [
        ("actuator_lag:tau=0.02", "has no parameter `tau`"),
        (
            "sim-3/actuator_lag:tau_s=0.02",
            "`sim-3` is not a simulated rig",
        ),
    ] {
        let out = Command::new(BIN)
            .args(["serve", "--bind", "127.0.0.1:0", "--sim-effect", value])
            .arg("--db")
            .arg(dir.path().join("lab.db"))
            .output()
            .unwrap();
        assert!(!out.status.success(), "{value} accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--sim-effect"), "{value}: {err}");
        assert!(err.contains(reason), "{value}: {err}");
    }
}
