//! `cartpole-lab bench agents [--agents 20] [--viewers 100] [--seconds 60] [--json]`:
//! rigs on other machines at a lab room's size, all on this machine. One server, N
//! simulated rig agents (`rig-agent --sim`, each its own process with its own 2 kHz
//! loop) running jobs back to back, and M WebSocket viewers spread over the rigs'
//! live streams. Reports the frames each viewer got, the frame latency from the
//! agent to the viewer (viewer's receive time minus the frame's `wall_ms`, the
//! sample's time on the server's clock: the link, the worker and the fan-out), the
//! agents' loop overruns, and the server's CPU and memory.

use crate::http::ws_limits::MAX_CONNECTIONS_PER_USER;
use anyhow::Context;
use futures_util::StreamExt;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Simulated rig agents.
    #[arg(long, default_value_t = 20)]
    pub agents: usize,
    /// WebSocket viewers, spread evenly over the rigs.
    #[arg(long, default_value_t = 100)]
    pub viewers: usize,
    /// Measured seconds.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Each job's duration (s).
    #[arg(long, default_value_t = 10.0)]
    pub job_s: f64,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Children killed when dropped.
struct Kids(Vec<Child>);

impl Drop for Kids {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn exe_output(args: &[&str], db: &Path, stdin: Option<&str>) -> anyhow::Result<String> {
    let mut child = Command::new(std::env::current_exe()?)
        .args(args)
        .arg("--db")
        .arg(db)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()?;
    if let (Some(s), Some(mut i)) = (stdin, child.stdin.take()) {
        writeln!(i, "{s}")?;
    }
    let out = child.wait_with_output()?;
    anyhow::ensure!(
        out.status.success(),
        "cartpole-lab {} failed",
        args.join(" ")
    );
    Ok(String::from_utf8(out.stdout)?.trim().to_string())
}

/// CPU seconds (user + system) a process has used, from /proc.
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // Fields 14 and 15 (utime, stime), counted after the `)`: indexes 11 and 12.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    (ticks(11) + ticks(12)) / hz.max(1.0)
}

fn rss_mb(pid: u32) -> f64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
        .unwrap_or(0.0)
        / 1024.0
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.agents >= 1 && args.agents <= 64, "--agents: 1 to 64");
    anyhow::ensure!(args.viewers <= 1000, "--viewers: at most 1000");
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?
        .block_on(bench(args))
}

async fn bench(args: Args) -> anyhow::Result<()> {
    let dir = std::env::temp_dir().join(format!("cartpole-bench-agents-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let _cleanup = RemoveOnDrop(dir.clone());
    let db = dir.join("lab.db");
    let admin = exe_output(
        &[
            "user",
            "add",
            "--role",
            "admin",
            "--name",
            "bench",
            "--password-stdin",
        ],
        &db,
        Some("bench-password-1"),
    )?;
    // Viewers sign in as admins (a spectator sees the frames of jobs it may see:
    // its own, its students', or all for staff), a few to an account: the server
    // allows a user only so many live connections at once.
    let mut viewer_tokens = Vec::new();
    for i in 0..args.viewers.div_ceil(MAX_CONNECTIONS_PER_USER) {
        viewer_tokens.push(exe_output(
            &[
                "user",
                "add",
                "--role",
                "admin",
                "--name",
                &format!("viewer-{i:03}"),
                "--password-stdin",
            ],
            &db,
            Some("bench-password-1"),
        )?);
    }
    let names: Vec<String> = (1..=args.agents).map(|i| format!("agent-{i:02}")).collect();
    let mut tokens = Vec::new();
    for n in &names {
        tokens.push(exe_output(&["rig", "add", "--name", n], &db, None)?);
    }
    let mut server = Command::new(std::env::current_exe()?)
        .args([
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--web-dir",
            "/nonexistent",
            "--sim-rigs",
            "0",
        ])
        .arg("--db")
        .arg(&db)
        .env("RUST_LOG", "error")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .context("starting the server")?;
    let mut line = String::new();
    BufReader::new(server.stdout.take().context("stdout")?).read_line(&mut line)?;
    let addr = line
        .trim()
        .strip_prefix("listening on http://")
        .with_context(|| format!("the server said {line:?}"))?
        .to_string();
    let pid = server.id();
    let mut kids = Kids(vec![server]);
    for (n, t) in names.iter().zip(&tokens) {
        let c = Command::new(std::env::current_exe()?)
            .args([
                "rig-agent",
                "--server",
                &format!("ws://{addr}"),
                "--token",
                t,
                "--rig",
                n,
                "--sim",
            ])
            .arg("--state-dir")
            .arg(dir.join(n))
            .env("RUST_LOG", "error")
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()?;
        kids.0.push(c);
    }
    let http = reqwest::Client::new();
    let base = format!("http://{addr}");
    let get = |path: String| {
        let (http, admin) = (http.clone(), admin.clone());
        async move {
            http.get(path)
                .bearer_auth(admin)
                .send()
                .await?
                .json::<Value>()
                .await
        }
    };
    // All agents connected and idle.
    let t0 = Instant::now();
    loop {
        let rigs = get(format!("{base}/api/rigs")).await?;
        let ready = rigs
            .as_array()
            .map_or(0, |a| a.iter().filter(|r| r["status"] == "idle").count());
        if ready == args.agents {
            break;
        }
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(60),
            "only {ready} agents connected"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let deadline = Instant::now() + Duration::from_secs_f64(args.seconds);
    // Viewers on the rigs' live streams.
    let latencies = Arc::new(Mutex::new(Vec::<f64>::new()));
    let mut viewers = Vec::new();
    for v in 0..args.viewers {
        let rig = names[v % names.len()].clone();
        let url = format!("ws://{addr}/api/rigs/{rig}/live");
        let lat = latencies.clone();
        let token = viewer_tokens[v / MAX_CONNECTIONS_PER_USER].clone();
        viewers.push(tokio::spawn(async move {
            use tokio_tungstenite::tungstenite::client::IntoClientRequest;
            let mut req = url.into_client_request().ok()?;
            req.headers_mut()
                .insert("authorization", format!("Bearer {token}").parse().ok()?);
            let (mut ws, _) = tokio_tungstenite::connect_async(req).await.ok()?;
            let mut frames = 0u64;
            let mut mine = Vec::new();
            let until = tokio::time::Instant::from_std(deadline);
            while let Ok(Some(Ok(m))) = tokio::time::timeout_at(until, ws.next()).await {
                let now = crate::lab::live::unix_ms();
                let Ok(text) = m.to_text() else { continue };
                if !text.starts_with(r#"{"type":"frame""#) {
                    continue;
                }
                if let Ok(f) = serde_json::from_str::<Value>(text) {
                    if let Some(w) = f["wall_ms"].as_f64() {
                        mine.push(now - w);
                    }
                    frames += 1;
                }
            }
            lat.lock().ok()?.extend(mine);
            Some(frames)
        }));
    }
    // Jobs back to back: two in each rig's queue at any time.
    let (cpu0, wall0) = (cpu_s(pid), Instant::now());
    let peak_rss = Arc::new(Mutex::new(rss_mb(pid)));
    let sampler = {
        let peak = peak_rss.clone();
        tokio::spawn(async move {
            while Instant::now() < deadline {
                tokio::time::sleep(Duration::from_millis(500)).await;
                if let Ok(mut p) = peak.lock() {
                    *p = p.max(rss_mb(pid));
                }
            }
        })
    };
    let mut drivers = Vec::new();
    for n in names.clone() {
        let (http, admin, base) = (http.clone(), admin.clone(), base.clone());
        let job_s = args.job_s;
        drivers.push(tokio::spawn(async move {
            let body = json!({"target": n, "configuration": "gantry",
                "controller": {"gains": [134.67, 45.15, -55.60, 4.09, -146.18]},
                "reference": {"kind": "step", "amplitude": 0.03}, "duration_s": job_s});
            let mut ids: Vec<i64> = Vec::new();
            let mut done: Vec<i64> = Vec::new();
            while Instant::now() < deadline {
                let mut open = Vec::new();
                for id in ids.drain(..) {
                    let j: Value = http
                        .get(format!("{base}/api/jobs/{id}"))
                        .bearer_auth(&admin)
                        .send()
                        .await
                        .ok()?
                        .json()
                        .await
                        .ok()?;
                    match j["status"].as_str() {
                        Some("queued" | "running") => open.push(id),
                        _ => done.push(id),
                    }
                }
                ids = open;
                while ids.len() < 2 {
                    let j: Value = http
                        .post(format!("{base}/api/jobs"))
                        .bearer_auth(&admin)
                        .json(&body)
                        .send()
                        .await
                        .ok()?
                        .json()
                        .await
                        .ok()?;
                    ids.push(j["id"].as_i64()?);
                }
                tokio::time::sleep(Duration::from_millis(500)).await;
            }
            Some(done)
        }));
    }
    let mut frames = Vec::new();
    for v in viewers {
        frames.push(v.await?.unwrap_or(0));
    }
    let cpu = (cpu_s(pid) - cpu0) / wall0.elapsed().as_secs_f64();
    let _ = sampler.await;
    let peak = *peak_rss.lock().map_err(|_| anyhow::anyhow!("rss lock"))?;
    let mut finished = Vec::new();
    for d in drivers {
        finished.extend(d.await?.unwrap_or_default());
    }
    let (mut overruns, mut periods, mut jobs_done) = (0u64, 0u64, 0usize);
    for id in &finished {
        let j = get(format!("{base}/api/jobs/{id}")).await?;
        if j["status"] == "done" {
            jobs_done += 1;
        }
        overruns += j["telemetry"]["overruns"].as_u64().unwrap_or(0);
        periods += j["telemetry"]["periods"].as_u64().unwrap_or(0);
    }
    let mut lat = latencies
        .lock()
        .map_err(|_| anyhow::anyhow!("lock"))?
        .clone();
    lat.sort_by(f64::total_cmp);
    frames.sort_unstable();
    let mean_frames = frames.iter().sum::<u64>() as f64 / frames.len().max(1) as f64;
    let out = json!({
        "agents": args.agents, "viewers": args.viewers, "seconds": args.seconds, "job_s": args.job_s,
        "jobs_finished": finished.len(), "jobs_done": jobs_done,
        "frames_per_viewer": {"mean": mean_frames, "min": frames.first(), "max": frames.last(),
                              "per_s": mean_frames / args.seconds},
        "latency_ms": {"p50": percentile(&lat, 0.5), "p99": percentile(&lat, 0.99), "max": lat.last()},
        "loop": {"periods": periods, "overruns": overruns},
        "server": {"cpu_cores": cpu, "rss_peak_mb": peak},
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!("| agents | viewers | jobs done | frames/viewer/s (least) | latency p50 | latency p99 | overruns / periods | server CPU | server RSS |");
        println!("|---|---|---|---|---|---|---|---|---|");
        println!(
            "| {} | {} | {}/{} | {:.1} ({:.1}) | {:.1} ms | {:.1} ms | {} / {} | {:.0} % of a core | {:.0} MB |",
            args.agents, args.viewers, jobs_done, finished.len(), mean_frames / args.seconds,
            frames.first().copied().unwrap_or(0) as f64 / args.seconds,
            percentile(&lat, 0.5), percentile(&lat, 0.99), overruns, periods, cpu * 100.0, peak
        );
    }
    drop(kids);
    Ok(())
}

struct RemoveOnDrop(PathBuf);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
