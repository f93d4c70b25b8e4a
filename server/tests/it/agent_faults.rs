//! The rig agent's faults (docs/agent-protocol.md, "Faults"): the link cut mid-run,
//! the server restarted, the agent killed with -9, bad/revoked tokens and a wrong
//! protocol version, garbage from either side.

use crate::agent_support::*;
use crate::common::*;
use futures_util::{SinkExt, StreamExt};
use reqwest::StatusCode;
use serde_json::{json, Value};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

/// Wait until job `id` streams a frame at run time `t` or later.
async fn wait_run_time(api: &Api, id: i64, t: f64) {
    let mut ws = api.ws(&format!("/api/jobs/{id}/live")).await.unwrap();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    while let Ok(Some(Ok(m))) = tokio::time::timeout_at(deadline, ws.next()).await {
        if let Message::Text(txt) = m {
            let v: Value = serde_json::from_str(&txt).unwrap();
            if v["type"] == "frame" && v["t"].as_f64().unwrap_or(0.0) >= t {
                return;
            }
        }
    }
    panic!("job {id} did not reach t = {t} s");
}

/// Wait until the agent's state directory holds no recording (all acknowledged).
async fn wait_empty(dir: &std::path::Path) {
    let t0 = Instant::now();
    while std::fs::read_dir(dir).map(|d| d.count()).unwrap_or(0) > 0 {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "recordings left in {dir:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_link_cut_mid_run_loses_nothing_and_the_job_ends_done() {
    let dir = tempfile::tempdir().unwrap();
    let token = rig_add(&dir.path().join("lab.db"), "lab-a");
    let s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, &add_user(&s.db, "admin", "root", "root-password-1"));
    let proxy = Proxy::start(&s.addr).await;
    let state = dir.path().join("agent");
    let agent = agent(
        &format!("ws://{}", proxy.addr),
        &token,
        "lab-a",
        &["--sim"],
        &state,
    );
    wait_link(&api, "lab-a", "connected", Duration::from_secs(30)).await;
    let id = submit(&api, "lab-a", 3.0).await;
    wait_run_time(&api, id, 0.5).await;
    proxy.cut();
    wait_link(&api, "lab-a", "disconnected", Duration::from_secs(10)).await;
    // The agent retries with growing, jittered delays while its run goes on.
    agent
        .wait_count("reconnecting in", 2, Duration::from_secs(10))
        .await;
    let (_, j) = api.get(&format!("/api/jobs/{id}")).await;
    assert_eq!(
        j["status"], "running",
        "the server waits for the agent: {j}"
    );
    proxy.restore();
    let j = api.wait_job(id, Duration::from_secs(60)).await;
    assert_eq!(j["status"], "done", "{j}");
    // The whole recording arrived, and it is the one a local rig records.
    let remote = columns(&api, id).await;
    assert_eq!(remote.len(), 6001, "3 s at 2 kHz");
    let local = submit(&api, "sim-1", 3.0).await;
    api.wait_job(local, Duration::from_secs(60)).await;
    let d = max_diff(&remote, &columns(&api, local).await);
    assert!(d <= 1e-12, "the cut run differs from the local one by {d}");
    // Acknowledged: the agent deleted its copy.
    wait_empty(&state).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn after_a_server_restart_the_agent_returns_and_the_queue_resumes_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let token = rig_add(&dir.path().join("lab.db"), "lab-a");
    let bind = format!("127.0.0.1:{}", free_port());
    let mut s = Server::start_at(dir.path(), &bind, &[]);
    let user = add_user(&s.db, "admin", "root", "root-password-1");
    let api = Api::bearer(&s, &user);
    let state = dir.path().join("agent");
    let _agent = agent(&format!("ws://{bind}"), &token, "lab-a", &["--sim"], &state);
    wait_link(&api, "lab-a", "connected", Duration::from_secs(30)).await;
    let long = submit(&api, "lab-a", 4.0).await;
    let queued = [
        submit(&api, "lab-a", 1.0).await,
        submit(&api, "lab-a", 1.0).await,
    ];
    wait_run_time(&api, long, 0.3).await;
    s.kill();
    let s = Server::start_at(dir.path(), &bind, &[]);
    let api = Api::bearer(&s, &user);
    let j = api.wait_job(long, Duration::from_secs(5)).await;
    assert_eq!(j["status"], "interrupted", "{j}");
    let a = api.wait_job(queued[0], Duration::from_secs(60)).await;
    let b = api.wait_job(queued[1], Duration::from_secs(60)).await;
    assert_eq!(
        (a["status"].as_str(), b["status"].as_str()),
        (Some("done"), Some("done"))
    );
    assert!(a["finished_at"].as_str().unwrap() <= b["started_at"].as_str().unwrap());
    assert_eq!(columns(&api, queued[1]).await.len(), 2001);
    // The cut run the agent kept was offered and let go.
    wait_empty(&state).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn an_agent_killed_mid_run_leaves_the_board_at_zero_and_the_job_interrupted() {
    let dir = tempfile::tempdir().unwrap();
    let (emu, pty) = emulator();
    let token = rig_add(&dir.path().join("lab.db"), "lab-a");
    let s = Server::start(dir.path(), &["--sim-rigs", "0"]);
    let api = Api::bearer(&s, &add_user(&s.db, "admin", "root", "root-password-1"));
    let url = format!("ws://{}", s.addr);
    let state = dir.path().join("agent");
    let mut a = agent(&url, &token, "lab-a", &serial_args(&pty), &state);
    wait_link(&api, "lab-a", "connected", Duration::from_secs(60)).await;
    let id = submit(&api, "lab-a", 3.0).await;
    wait_run_time(&api, id, 0.5).await;
    a.kill();
    let killed = Instant::now();
    // The board's watchdog (500 ms here) zeroes the output and disarms.
    emu.wait_for(
        "watchdog trips 1 armed false output 0.000 V",
        Duration::from_secs(5),
    )
    .await;
    // Interrupted at the latest 10 s after the run's planned end (3 s).
    let j = api.wait_job(id, Duration::from_secs(20)).await;
    assert_eq!(j["status"], "interrupted", "{j}");
    assert!(
        killed.elapsed() < Duration::from_secs(16),
        "{:?}",
        killed.elapsed()
    );
    let partial = columns(&api, id).await;
    assert!(
        partial.len() > 1000 && partial.len() < 6001,
        "{}",
        partial.len()
    );
    // The agent back on the same board serves the next job.
    let _b = agent(&url, &token, "lab-a", &serial_args(&pty), &state);
    wait_link(&api, "lab-a", "connected", Duration::from_secs(60)).await;
    let next = submit(&api, "lab-a", 0.5).await;
    assert_eq!(
        api.wait_job(next, Duration::from_secs(60)).await["status"],
        "done"
    );
}

/// A raw agent link: (HTTP status if refused, the socket if opened).
async fn raw_link(s: &Server, token: &str, version: &str) -> Result<Ws, (StatusCode, Value)> {
    let mut req = format!("ws://{}/api/agent", s.addr)
        .into_client_request()
        .unwrap();
    let h = req.headers_mut();
    h.insert("authorization", format!("Bearer {token}").parse().unwrap());
    h.insert("x-cartpole-agent-protocol", version.parse().unwrap());
    match tokio_tungstenite::connect_async(req).await {
        Ok((ws, _)) => Ok(ws),
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => {
            let body = r.body().clone().unwrap_or_default();
            Err((
                StatusCode::from_u16(r.status().as_u16()).unwrap(),
                serde_json::from_slice(&body).unwrap_or(Value::Null),
            ))
        }
        Err(e) => panic!("{e}"),
    }
}

fn hello(rig: &str, version: u32) -> String {
    json!({"type": "hello", "version": version, "rig": rig,
           "params": serde_json::to_value(rt_loop::RigParams::default()).unwrap(),
           "capabilities": {"backend": "simulated", "device": null,
               "configurations": ["gantry"], "control_rate_hz": 2000.0, "agent_version": "test"},
           "pending": []})
    .to_string()
}

async fn next_json<S>(ws: &mut S) -> Value
where
    S: StreamExt<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    loop {
        let m = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .expect("an answer")
            .expect("open")
            .expect("ok");
        if let Message::Text(t) = m {
            let v: Value = serde_json::from_str(&t).unwrap();
            if v["type"] != "ping" {
                return v;
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_revoked_or_wrong_version_agents_are_told_why_and_back_off() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("lab.db");
    let token = rig_add(&db, "lab-a");
    let s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, &add_user(&s.db, "admin", "root", "root-password-1"));
    let url = format!("ws://{}", s.addr);
    // A wrong version: refused before the socket opens, and in the hello.
    let (st, e) = raw_link(&s, &token, "2").await.err().unwrap();
    assert_eq!(
        (st, e["field"].as_str()),
        (StatusCode::BAD_REQUEST, Some("version")),
        "{e}"
    );
    let mut ws = raw_link(&s, &token, "1").await.unwrap();
    ws.send(Message::Text(hello("lab-a", 2).into()))
        .await
        .unwrap();
    let r = next_json(&mut ws).await;
    assert_eq!(
        (r["type"].as_str(), r["code"].as_str()),
        (Some("refused"), Some("version")),
        "{r}"
    );
    // A rig token grants nothing but its rig's link.
    let (st, _) = Api::bearer(&s, &token).get("/api/jobs").await;
    assert_eq!(st, StatusCode::UNAUTHORIZED);
    // A bad token: a clear error, retried with growing delays (0.25-0.5, 0.5-1,
    // 1-2 s...), never in a tight loop.
    let t0 = Instant::now();
    let bad = agent(
        &url,
        "cpr_not-a-token",
        "lab-a",
        &["--sim"],
        &dir.path().join("bad"),
    );
    let refused = "unknown or revoked rig token";
    bad.wait_for(refused, Duration::from_secs(10)).await;
    let first = t0.elapsed();
    while bad.count(refused) < 4 {
        assert!(t0.elapsed() < Duration::from_secs(20), "{}", bad.log());
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(
        t0.elapsed() - first >= Duration::from_millis(1750),
        "{:?}",
        t0.elapsed()
    );
    assert!(bad.count(refused) <= 5, "{}", bad.log());
    // A good agent; a second one claiming the same rig is refused.
    let good = agent(&url, &token, "lab-a", &["--sim"], &dir.path().join("good"));
    wait_link(&api, "lab-a", "connected", Duration::from_secs(30)).await;
    let second = rig_add(&db, "lab-a");
    let twin = agent(&url, &second, "lab-a", &["--sim"], &dir.path().join("twin"));
    twin.wait_for("already served by an agent", Duration::from_secs(15))
        .await;
    assert_eq!(rig_view(&api, "lab-a").await["link"]["state"], "connected");
    // Revoked: the agent is cut off at once and told why.
    let (_, list) = api.get("/api/rig-tokens").await;
    // The first token is the good agent's.
    let id = list
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t["id"].as_i64())
        .min()
        .unwrap();
    let (st, t) = api
        .send(
            reqwest::Method::DELETE,
            &format!("/api/rig-tokens/{id}"),
            None,
        )
        .await;
    assert_eq!(st, StatusCode::OK, "{t}");
    assert!(t["revoked_at"].is_string(), "{t}");
    good.wait_for("this rig token was revoked", Duration::from_secs(10))
        .await;
    good.wait_for(refused, Duration::from_secs(10)).await;
    drop(twin);
}

#[tokio::test(flavor = "multi_thread")]
async fn garbage_from_either_side_is_refused_and_both_stay_up() {
    let dir = tempfile::tempdir().unwrap();
    let token = rig_add(&dir.path().join("lab.db"), "lab-a");
    let s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, &add_user(&s.db, "admin", "root", "root-password-1"));
    // Garbage to the server: each refused with an error naming why; the link and
    // the server stay up.
    let mut ws = raw_link(&s, &token, "1").await.unwrap();
    ws.send(Message::Text(hello("lab-a", 1).into()))
        .await
        .unwrap();
    assert_eq!(next_json(&mut ws).await["type"], "welcome");
    let garbage: Vec<Message> = vec![
        Message::Text("{nope".into()),
        Message::Text(r#"{"type":"launch_missiles"}"#.into()),
        Message::Text(
            json!({"type": "error", "reason": "x".repeat(66_000)})
                .to_string()
                .into(),
        ),
        Message::Binary(vec![9u8; 40].into()),
        Message::Binary(vec![1u8; 30].into()),
    ];
    for g in garbage {
        ws.send(g).await.unwrap();
        let e = next_json(&mut ws).await;
        assert_eq!(e["type"], "error", "{e}");
        assert!(!e["reason"].as_str().unwrap().is_empty());
    }
    ws.send(Message::Text(r#"{"type":"pong","seq":1}"#.into()))
        .await
        .unwrap();
    let v = rig_view(&api, "lab-a").await;
    assert_eq!(v["link"]["state"], "connected", "{v}");
    drop(ws);
    // Garbage to the agent, from a server that is not one.
    let fake = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("ws://{}", fake.local_addr().unwrap());
    let mut agent = agent(&url, &token, "lab-a", &["--sim"], &dir.path().join("agent"));
    let (tcp, _) = tokio::time::timeout(Duration::from_secs(20), fake.accept())
        .await
        .unwrap()
        .unwrap();
    let mut srv = tokio_tungstenite::accept_async(tcp).await.unwrap();
    let h = srv.next().await.unwrap().unwrap();
    assert!(h.to_text().unwrap().contains(r#""type":"hello""#));
    srv.send(Message::Text(
        r#"{"type":"welcome","version":1,"heartbeat_ms":1000,"link_timeout_ms":5000}"#.into(),
    ))
    .await
    .unwrap();
    for g in [
        Message::Text("]]]".into()),
        Message::Text(r#"{"type":"job","run":1}"#.into()),
        Message::Binary(vec![0u8; 8].into()),
    ] {
        srv.send(g).await.unwrap();
        let e = next_json(&mut srv).await;
        assert_eq!(e["type"], "error", "{e}");
    }
    srv.send(Message::Text(r#"{"type":"ping","seq":5}"#.into()))
        .await
        .unwrap();
    let pong = loop {
        let m = tokio::time::timeout(Duration::from_secs(10), srv.next())
            .await
            .unwrap()
            .unwrap()
            .unwrap();
        let v: Value = serde_json::from_str(m.to_text().unwrap()).unwrap();
        if v["type"] == "pong" {
            break v;
        }
    };
    assert_eq!(pong["seq"], 5);
    assert!(agent.is_running(), "{}", agent.log());
}
