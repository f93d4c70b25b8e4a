//! Load benchmark of the lab server, loopback only and bounded.
//!
//! Starts a server in-process on a fresh database in a temp dir, bound to
//! 127.0.0.1 (on its own runtime), then for `--secs` seconds (at most 120):
//! `--viewers` WebSocket viewers watch one long rig run at 100 Hz while
//! `--rate` virtual jobs per second are submitted by 50 students. Reports the
//! delivered frame rate per viewer, the end-to-end frame latency (publish to
//! receipt), the submission latency and outcomes, and the rig loop's overruns.
//!
//! `cargo run --release -p server --example load -- --secs 60 --viewers 200 --rate 50`

use futures_util::StreamExt;
use rt_loop::daq::sim::SimDaq;
use serde_json::{json, Value};
use server::http::state::AppState;
use server::lab::rigs::rt_rig::RtRig;
use server::lab::rigs::{RigSpec, Rigs};
use server::lab::Config;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

struct Opts {
    secs: u64,
    viewers: usize,
    rate: u64,
    job_s: f64,
}

fn opts() -> anyhow::Result<Opts> {
    let mut o = Opts {
        secs: 60,
        viewers: 200,
        rate: 50,
        job_s: 2.0,
    };
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut val = || {
            it.next()
                .ok_or_else(|| anyhow::anyhow!("{a} needs a value"))
        };
        match a.as_str() {
            "--secs" => o.secs = val()?.parse()?,
            "--viewers" => o.viewers = val()?.parse()?,
            "--rate" => o.rate = val()?.parse()?,
            "--job-s" => o.job_s = val()?.parse()?,
            other => anyhow::bail!("unknown argument {other} (--secs, --viewers, --rate, --job-s)"),
        }
    }
    anyhow::ensure!(o.secs >= 1 && o.secs <= 120, "--secs must be 1..=120");
    anyhow::ensure!(o.viewers <= 1000, "--viewers at most 1000");
    anyhow::ensure!(o.rate <= 200, "--rate at most 200");
    anyhow::ensure!(o.job_s > 0.0 && o.job_s <= 60.0, "--job-s in (0, 60]");
    Ok(o)
}

/// Start the server on its own runtime; returns its address and tokens.
fn start_server(
    dir: &std::path::Path,
    students: usize,
) -> anyhow::Result<(String, String, Vec<String>)> {
    let (tx, rx) = std::sync::mpsc::channel();
    let db_path = dir.join("load.db");
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .enable_all()
            .build()
            .expect("runtime");
        rt.block_on(async move {
            let setup = async {
                let pool = server::db::open(&db_path).await?;
                let mut tokens = Vec::new();
                let inst = server::lab::accounts::users::create_user(
                    &pool,
                    "carol",
                    "instructor-pw",
                    server::lab::accounts::Role::Admin,
                )
                .await?;
                let (_, itok) = server::lab::accounts::credentials::issue_credential(
                    &pool, inst, "token", None,
                )
                .await?;
                for i in 0..students {
                    let id = server::lab::accounts::users::create_user(
                        &pool,
                        &format!("s{i}"),
                        "student-pw",
                        server::lab::accounts::Role::Student,
                    )
                    .await?;
                    tokens.push(
                        server::lab::accounts::credentials::issue_credential(
                            &pool, id, "token", None,
                        )
                        .await?
                        .1,
                    );
                }
                let params = rt_loop::RigParams::default();
                let rigs = Rigs::register(
                    &pool,
                    vec![RigSpec {
                        name: "sim-1".into(),
                        backend: "simulated",
                        device: None,
                        params_file: None,
                        params: params.clone(),
                        driver: Some(Box::new(
                            RtRig::spawn(
                                Box::new(SimDaq::new(params.clone(), Default::default())),
                                params.clone(),
                            )
                            .map_err(|e| anyhow::anyhow!(e))?,
                        )),
                        link: None,
                    }],
                )
                .await?;
                let config = Config {
                    queued_limit_virtual: 1000,
                    ..Config::default()
                };
                let st = AppState::new(pool, config, rigs);
                server::lab::jobs::rig_worker::spawn_all(&st.lab);
                let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
                let addr = listener.local_addr()?.to_string();
                anyhow::Ok((listener, st, addr, itok, tokens))
            };
            match setup.await {
                Ok((listener, st, addr, itok, tokens)) => {
                    let _ = tx.send(Ok((addr, itok, tokens)));
                    let _ = axum::serve(listener, server::http::router(st)).await;
                }
                Err(e) => {
                    let _ = tx.send(Err(e));
                }
            }
        });
    });
    rx.recv()?
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn now_ms() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64() * 1e3)
        .unwrap_or(0.0)
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let o = opts()?;
    let dir = tempfile::tempdir()?;
    let (addr, admin, tokens) = start_server(dir.path(), 50)?;
    let base = format!("http://{addr}");
    let http = reqwest::Client::new();
    println!(
        "server on {base}: {} viewers, {} submissions/s of {} s virtual jobs, for {} s",
        o.viewers, o.rate, o.job_s, o.secs
    );

    // The long rig run the viewers watch.
    let run_s = (o.secs as f64 + 5.0).min(60.0);
    let body = json!({"target": "sim-1", "configuration": "inverted",
        "controller": {"gains": [-67.25, -38.33, 95.73, 13.07, 60.94]},
        "reference": {"kind": "square", "amplitude": 0.03, "period": 10}, "duration_s": run_s});
    let r: Value = http
        .post(format!("{base}/api/jobs"))
        .bearer_auth(&admin)
        .json(&body)
        .send()
        .await?
        .json()
        .await?;
    let rig_job = r["id"]
        .as_i64()
        .ok_or_else(|| anyhow::anyhow!("rig job refused: {r}"))?;

    let latencies = Arc::new(Mutex::new(Vec::<f64>::new()));
    let frames = Arc::new(AtomicU64::new(0));
    let lagged = Arc::new(AtomicU64::new(0));
    let t_end = Instant::now() + Duration::from_secs(o.secs);
    let mut viewers = Vec::new();
    for _ in 0..o.viewers {
        let url = format!("ws://{addr}/api/jobs/{rig_job}/live");
        let (lat, fr, lg, admin) = (
            latencies.clone(),
            frames.clone(),
            lagged.clone(),
            admin.clone(),
        );
        viewers.push(tokio::spawn(async move {
            let mut req = url.into_client_request().expect("url");
            req.headers_mut().insert(
                "authorization",
                format!("Bearer {admin}").parse().expect("header"),
            );
            let Ok((mut ws, _)) = tokio_tungstenite::connect_async(req).await else {
                return;
            };
            let mut local = Vec::with_capacity(8192);
            while let Ok(Some(Ok(msg))) = tokio::time::timeout_at(t_end.into(), ws.next()).await {
                if let Message::Text(t) = msg {
                    let Ok(v) = serde_json::from_str::<Value>(&t) else {
                        continue;
                    };
                    match v["type"].as_str() {
                        Some("frame") => {
                            fr.fetch_add(1, Ordering::Relaxed);
                            if let Some(w) = v["wall_ms"].as_f64() {
                                local.push(now_ms() - w);
                            }
                        }
                        Some("lagged") => {
                            lg.fetch_add(v["missed"].as_u64().unwrap_or(0), Ordering::Relaxed);
                        }
                        _ => {}
                    }
                }
            }
            if let Ok(mut l) = lat.lock() {
                l.extend(local);
            }
        }));
    }

    // Submissions at a fixed rate, spread over the students.
    let sub_lat = Arc::new(Mutex::new(Vec::<f64>::new()));
    let outcomes = Arc::new(Mutex::new(std::collections::BTreeMap::<u16, u64>::new()));
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(1.0 / o.rate.max(1) as f64));
    let t0 = Instant::now();
    let mut n = 0usize;
    let mut subs = Vec::new();
    while o.rate > 0 && Instant::now() < t_end {
        ticker.tick().await;
        let tok = tokens[n % tokens.len()].clone();
        n += 1;
        let (http, base, sl, oc) = (
            http.clone(),
            base.clone(),
            sub_lat.clone(),
            outcomes.clone(),
        );
        let body = json!({"target": "virtual", "configuration": "gantry",
            "controller": {"gains": [134.67, 45.15, -55.60, 4.09, -146.18]},
            "reference": {"kind": "step", "amplitude": 0.05}, "duration_s": o.job_s});
        subs.push(tokio::spawn(async move {
            let t = Instant::now();
            let code = match http
                .post(format!("{base}/api/jobs"))
                .bearer_auth(tok)
                .json(&body)
                .send()
                .await
            {
                Ok(r) => r.status().as_u16(),
                Err(_) => 0,
            };
            if let Ok(mut l) = sl.lock() {
                l.push(t.elapsed().as_secs_f64() * 1e3);
            }
            if let Ok(mut m) = oc.lock() {
                *m.entry(code).or_default() += 1;
            }
        }));
    }
    for s in subs {
        let _ = s.await;
    }
    for v in viewers {
        let _ = v.await;
    }
    let elapsed = t0.elapsed().as_secs_f64();

    // What became of the submissions, and the rig's loop telemetry.
    let done: Value = http
        .get(format!("{base}/api/jobs?status=done&limit=1000"))
        .bearer_auth(&admin)
        .send()
        .await?
        .json()
        .await?;
    let queued: Value = http
        .get(format!("{base}/api/jobs?status=queued&limit=1000"))
        .bearer_auth(&admin)
        .send()
        .await?
        .json()
        .await?;
    http.post(format!("{base}/api/jobs/{rig_job}/cancel"))
        .bearer_auth(&admin)
        .send()
        .await?;
    let rig: Value = http
        .get(format!("{base}/api/jobs/{rig_job}"))
        .bearer_auth(&admin)
        .send()
        .await?
        .json()
        .await?;

    let total_frames = frames.load(Ordering::Relaxed) as f64;
    let mut lat = latencies.lock().map(|l| l.clone()).unwrap_or_default();
    let mut sl = sub_lat.lock().map(|l| l.clone()).unwrap_or_default();
    println!("elapsed {elapsed:.1} s");
    println!(
        "viewers: {} connected, delivered {:.1} frames/s per viewer (100 expected), {} frames lost to lag",
        o.viewers,
        total_frames / o.viewers.max(1) as f64 / elapsed,
        lagged.load(Ordering::Relaxed)
    );
    println!(
        "frame latency publish->receipt: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        percentile(&mut lat, 0.5),
        percentile(&mut lat, 0.99),
        percentile(&mut lat, 1.0)
    );
    println!(
        "submissions: {n} sent ({:.1}/s), outcomes {:?}, latency p50 {:.1} ms, p99 {:.1} ms",
        n as f64 / elapsed,
        outcomes.lock().map(|m| m.clone()).unwrap_or_default(),
        percentile(&mut sl, 0.5),
        percentile(&mut sl, 0.99)
    );
    let virt_done = done
        .as_array()
        .map_or(0, |a| a.iter().filter(|j| j["target"] == "virtual").count());
    println!(
        "virtual jobs done {virt_done}, still queued {} (the simulator's throughput is the bound)",
        queued.as_array().map_or(0, Vec::len)
    );
    println!("rig run telemetry: {}", rig["telemetry"]);
    Ok(())
}
