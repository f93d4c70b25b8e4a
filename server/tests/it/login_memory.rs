//! A class logging in at once: 200 logins, 16 at a time, on a fresh server; the
//! server's peak RSS (from /proc) stays bounded and its memory goes back.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::json;
use std::time::{Duration, Instant};

/// (VmHWM, VmRSS) of a process in bytes.
fn memory(pid: u32) -> (u64, u64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kb = |key: &str| -> u64 {
        status
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or_else(|| panic!("{key} missing"))
    };
    (kb("VmHWM:") * 1024, kb("VmRSS:") * 1024)
}

#[tokio::test(flavor = "multi_thread")]
async fn a_class_logging_in_at_once_keeps_memory_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let names: Vec<String> = (0..16).map(|i| format!("s{i:02}")).collect();
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    class(&s, &refs).await;
    // 200 logins, 16 at a time: each one answered 200 (or 503 with Retry-After).
    let http = reqwest::Client::new();
    let mut ok = 0;
    for round in 0..200 / 16 + 1 {
        let n = (200 - round * 16).min(16);
        let replies = futures_util::future::join_all((0..n).map(|i| {
            let (http, name) = (http.clone(), names[i].clone());
            let url = format!("{}/api/login", s.base);
            async move {
                let r = http
                    .post(url)
                    .json(&json!({"name": name, "password": format!("{name}-password")}))
                    .send()
                    .await
                    .unwrap();
                (r.status(), r.headers().contains_key("retry-after"))
            }
        }))
        .await;
        for (st, retry) in replies {
            match st {
                StatusCode::OK => ok += 1,
                StatusCode::SERVICE_UNAVAILABLE => assert!(retry),
                other => panic!("login answered {other}"),
            }
        }
    }
    // 16 at a time fit in the pool's queue: none was turned away.
    assert_eq!(ok, 200, "only {ok} of 200 logins succeeded");
    // One 19 MiB argon2 check per core at a time on a server idle at ~15 MB: 53 MB
    // measured on two cores, held under 40 MB + 30 MB a core (100 MB on two; the
    // issue's budget is 300 MB; unbounded, this was 2 GB).
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
    let bound = (40 + 30 * cores) << 20;
    let (peak, _) = memory(s.pid());
    eprintln!("200 logins, 16 at a time: peak RSS {} MB", peak >> 20);
    assert!(
        peak < bound,
        "peak RSS {} MB over {} MB",
        peak >> 20,
        bound >> 20
    );
    // And the checks' memory went back (measured: 15 MB, the idle server's).
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let (_, rss) = memory(s.pid());
        if rss < 50 << 20 {
            eprintln!("RSS after the logins: {} MB", rss >> 20);
            break;
        }
        assert!(Instant::now() < deadline, "RSS stays at {} MB", rss >> 20);
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}
