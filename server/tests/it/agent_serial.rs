//! Rigs on other machines: two rig agents, each on its own emulated board behind a
//! pseudo-terminal, and one server. Jobs queued on both through the HTTP API run
//! and record what the same jobs record on a rig attached to the server itself
//! (a third emulated board), to the emulator's determinism (it advances its plant
//! in lockstep with the host's loop, so a run is reproduced bit for bit).

use crate::agent_support::*;
use crate::common::*;
use reqwest::StatusCode;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread")]
async fn two_agents_on_emulated_boards_record_what_a_local_rig_records() {
    let dir = tempfile::tempdir().unwrap();
    let (_emu_a, pty_a) = emulator();
    let (_emu_b, pty_b) = emulator();
    let (_emu_l, pty_l) = emulator();
    let db = dir.path().join("lab.db");
    let token_a = rig_add(&db, "lab-a");
    let token_b = rig_add(&db, "lab-b");
    let local = format!("local-1={pty_l}");
    let mut args = vec!["--sim-rigs", "0", "--rig-serial", &local];
    args.extend(EMULATED_TIMING);
    let s = Server::start(dir.path(), &args);
    let api = Api::bearer(&s, &add_user(&s.db, "admin", "root", "root-password-1"));
    let url = format!("ws://{}", s.addr);
    let _a = agent(
        &url,
        &token_a,
        "lab-a",
        &serial_args(&pty_a),
        &dir.path().join("a"),
    );
    let _b = agent(
        &url,
        &token_b,
        "lab-b",
        &serial_args(&pty_b),
        &dir.path().join("b"),
    );
    for rig in ["lab-a", "lab-b"] {
        let v = wait_link(&api, rig, "connected", Duration::from_secs(60)).await;
        // The rigs listing says where the rig is attached and how its link is.
        assert_eq!(v["attached"], "agent", "{v}");
        assert_eq!(v["backend"], "serial", "{v}");
        assert!(
            v["link"]["peer"]
                .as_str()
                .unwrap()
                .starts_with("127.0.0.1:"),
            "{v}"
        );
        assert!(v["link"]["capabilities"]["device"]
            .as_str()
            .unwrap()
            .starts_with("/dev/pts/"));
        assert!(v["link"]["last_heartbeat_at"].is_string(), "{v}");
    }
    assert_eq!(rig_view(&api, "local-1").await["attached"], "local");
    // Two jobs queued on lab-a, one on lab-b, one on the local rig.
    let mut ids = Vec::new();
    for target in ["lab-a", "lab-a", "lab-b", "local-1"] {
        ids.push(submit(&api, target, 1.5).await);
    }
    for id in &ids {
        let j = api.wait_job(*id, Duration::from_secs(120)).await;
        assert_eq!(j["status"], "done", "{j}");
    }
    let reference = columns(&api, ids[3]).await;
    assert_eq!(reference.len(), 3001, "1.5 s at 2 kHz");
    let xmax = reference.iter().map(|r| r[1].abs()).fold(0.0, f64::max);
    assert!(xmax > 0.005, "the cart followed the step: max |x| {xmax}");
    for id in &ids[..3] {
        let rec = columns(&api, *id).await;
        let d = max_diff(&rec, &reference);
        assert!(d <= 1e-9, "job {id} differs from the local rig's by {d}");
    }
    let v = rig_view(&api, "lab-a").await;
    assert!(v["link"]["rtt_ms"].as_f64().unwrap() < 100.0, "{v}");
    // The diagnosis and the telemetry see a remote job as a local one.
    let (st, d) = api
        .post(
            &format!("/api/jobs/{}/diagnose", ids[0]),
            serde_json::json!({}),
        )
        .await;
    assert_eq!(st, StatusCode::OK, "{d}");
    let (_, j) = api.get(&format!("/api/jobs/{}", ids[0])).await;
    assert_eq!(j["telemetry"]["rig"], "lab-a", "{j}");
    assert_eq!(j["telemetry"]["driver"], "rt-loop", "{j}");
    assert_eq!(j["telemetry"]["periods"], 3000, "{j}");
}
