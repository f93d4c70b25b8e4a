//! What the rig-agent tests share: the server on a port of our choosing (to restart
//! it where its agents dial), `rig add`, emulated boards, agent processes whose log
//! the test reads, a TCP proxy that can cut the link, and recording comparison.
#![allow(dead_code)]

use crate::common::*;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;

/// `cartpole-lab rig add --name NAME --db DB`: the printed token.
pub fn rig_add(db: &Path, name: &str) -> String {
    let out = Command::new(BIN)
        .args(["rig", "add", "--name", name, "--db"])
        .arg(db)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "rig add: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

/// A free loopback port (bound, then released for the server to take).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A process whose stderr lines are collected for the test to read.
pub struct Logged {
    pub child: Child,
    pub lines: Arc<Mutex<Vec<String>>>,
}

impl Logged {
    fn collect(mut child: Child) -> Self {
        let lines = Arc::new(Mutex::new(Vec::new()));
        let err = child.stderr.take().unwrap();
        let l = lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                l.lock().unwrap().push(line);
            }
        });
        Self { child, lines }
    }

    /// Lines so far that contain `pat`.
    pub fn count(&self, pat: &str) -> usize {
        self.lines
            .lock()
            .unwrap()
            .iter()
            .filter(|l| l.contains(pat))
            .count()
    }

    pub fn log(&self) -> String {
        self.lines.lock().unwrap().join("\n")
    }

    /// Wait until a line contains `pat`.
    pub async fn wait_for(&self, pat: &str, timeout: Duration) {
        self.wait_count(pat, 1, timeout).await
    }

    /// Wait until `n` lines contain `pat`.
    pub async fn wait_count(&self, pat: &str, n: usize, timeout: Duration) {
        let t0 = Instant::now();
        while self.count(pat) < n {
            assert!(
                t0.elapsed() < timeout,
                "no `{pat}` within {timeout:?}:\n{}",
                self.log()
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    pub fn kill(&mut self) {
        let _ = self.child.kill(); // SIGKILL
        let _ = self.child.wait();
    }

    pub fn is_running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
}

impl Drop for Logged {
    fn drop(&mut self) {
        self.kill();
    }
}

/// `cartpole-lab rig-emulator`: (the process, its pty's path). Its status line
/// (every 0.2 s) tells the board's watchdog trips and its output.
pub fn emulator() -> (Logged, String) {
    let mut child = Command::new(BIN)
        .args(["rig-emulator", "--status-every", "0.2"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    (Logged::collect(child), line.trim().to_string())
}

/// The serial timing for emulated boards on a shared test machine: an answer may
/// take tens of milliseconds (a real board's microseconds), so the host waits
/// longer, and the board's watchdog is longer than that wait.
pub const EMULATED_TIMING: [&str; 4] = [
    "--serial-reply-timeout-us",
    "100000",
    "--board-watchdog-ms",
    "500",
];

/// `cartpole-lab rig-agent --serial PTY` with the emulated boards' timing.
pub fn serial_args(pty: &str) -> Vec<&str> {
    let mut v = vec!["--serial", pty];
    v.extend(EMULATED_TIMING);
    v
}

/// `cartpole-lab rig-agent` for `rig`, on `backend` (`--sim` or `--serial PTY`).
pub fn agent(server: &str, token: &str, rig: &str, backend: &[&str], state: &Path) -> Logged {
    let child = Command::new(BIN)
        .args([
            "rig-agent",
            "--server",
            server,
            "--token",
            token,
            "--rig",
            rig,
        ])
        .args(backend)
        .arg("--state-dir")
        .arg(state)
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    Logged::collect(child)
}

/// The rig `name` as `GET /api/rigs` shows it.
pub async fn rig_view(api: &Api, name: &str) -> Value {
    let (_, rigs) = api.get("/api/rigs").await;
    rigs.as_array()
        .and_then(|a| a.iter().find(|r| r["name"] == name).cloned())
        .unwrap_or(Value::Null)
}

/// Wait until rig `name`'s link is `state` (and, connected, the rig idle).
pub async fn wait_link(api: &Api, name: &str, state: &str, timeout: Duration) -> Value {
    let t0 = Instant::now();
    loop {
        let r = rig_view(api, name).await;
        let ok = r["link"]["state"] == state && (state != "connected" || r["status"] == "idle");
        if ok {
            return r;
        }
        assert!(
            t0.elapsed() < timeout,
            "rig {name} not {state} within {timeout:?}: {r}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Wait until job `id` is `running`.
pub async fn wait_running(api: &Api, id: i64, timeout: Duration) {
    let t0 = Instant::now();
    loop {
        let (_, j) = api.get(&format!("/api/jobs/{id}")).await;
        if j["status"] == "running" {
            return;
        }
        assert!(t0.elapsed() < timeout, "job {id} did not start: {j}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Submit a gantry job (a 3 cm step, the paper's gains) on `target`: its id.
pub async fn submit(api: &Api, target: &str, duration_s: f64) -> i64 {
    let step = serde_json::json!({"kind": "step", "amplitude": 0.03});
    let (st, j) = api
        .post(
            "/api/jobs",
            job(target, "gantry", K_GANTRY, step, duration_s),
        )
        .await;
    assert_eq!(st, reqwest::StatusCode::CREATED, "{j}");
    j["id"].as_i64().unwrap()
}

/// A job's recording as columns t, x, theta, u.
pub async fn columns(api: &Api, id: i64) -> Vec<[f64; 4]> {
    let (st, csv) = api.text(&format!("/api/jobs/{id}/recording.csv")).await;
    assert_eq!(st, reqwest::StatusCode::OK, "job {id}: {csv}");
    csv.lines()
        .skip_while(|l| !l.starts_with("t,"))
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect()
}

/// The largest difference between two recordings, column by column; they must
/// have the same length.
pub fn max_diff(a: &[[f64; 4]], b: &[[f64; 4]]) -> f64 {
    assert_eq!(a.len(), b.len(), "the recordings differ in length");
    a.iter()
        .zip(b)
        .flat_map(|(p, q)| (0..4).map(move |i| (p[i] - q[i]).abs()))
        .fold(0.0, f64::max)
}

/// A TCP proxy between the agents and the server that can cut every link it
/// carries and refuse new ones, as a failing network would.
pub struct Proxy {
    pub addr: String,
    cut: watch::Sender<u64>,
    open: Arc<std::sync::atomic::AtomicBool>,
}

impl Proxy {
    pub async fn start(upstream: &str) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let (cut, cut_rx) = watch::channel(0u64);
        let open = Arc::new(std::sync::atomic::AtomicBool::new(true));
        let (up, o) = (upstream.to_string(), open.clone());
        tokio::spawn(async move {
            while let Ok((mut down, _)) = listener.accept().await {
                if !o.load(std::sync::atomic::Ordering::Acquire) {
                    continue; // dropped: the network is down
                }
                let up = up.clone();
                let mut cut_rx = cut_rx.clone();
                cut_rx.mark_unchanged();
                tokio::spawn(async move {
                    let Ok(mut upstream) = TcpStream::connect(&up).await else {
                        return;
                    };
                    tokio::select! {
                        _ = tokio::io::copy_bidirectional(&mut down, &mut upstream) => {}
                        _ = cut_rx.changed() => {}
                    }
                });
            }
        });
        Self { addr, cut, open }
    }

    /// Cut every link and refuse new ones until [`Proxy::restore`].
    pub fn cut(&self) {
        self.open.store(false, std::sync::atomic::Ordering::Release);
        self.cut.send_modify(|g| *g += 1);
    }

    pub fn restore(&self) {
        self.open.store(true, std::sync::atomic::Ordering::Release);
    }
}
