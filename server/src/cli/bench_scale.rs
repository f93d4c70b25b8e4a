//! `cartpole-lab bench scale --students N --jobs M`: the server at the size of a
//! real course, measured through its HTTP API on loopback.
//!
//! 1. A fresh database in a temp dir gets an instructor, an admin and N students
//!    in one course (SQL, one password hash shared by all: the logins below check
//!    it for real), and a gantry assignment (through the API).
//! 2. One student's attempt runs through the API (the real job, recording and
//!    grade); its rows are then copied M times over the N students (SQL), so that
//!    the database holds M graded attempts of realistic size. Only the first
//!    `--recordings` jobs get a copy of the recording: the lists never read them.
//! 3. The server (`cartpole-lab serve`, a child process, so that its memory is
//!    its own) restarts on that database, and every list endpoint, the gradebook
//!    (JSON and CSV) and a recording download are timed, one page at a time:
//!    median and 90th percentile of `--repeat` requests, and the size of the
//!    answer as sent plain and with `Accept-Encoding: zstd` / `gzip`.
//! 4. `--logins` students log in at once; the server's peak RSS, its RSS seconds
//!    later and every answer's status are reported.
//! 5. `--queued` virtual jobs of 60 s are queued by one student; the server's
//!    peak RSS above its idle RSS is reported.
//! 6. Storage: bytes per second of run of the stored recording (the column
//!    codec) against the CSV deflated (the former storage).

use crate::lab::accounts::store::insert_user;
use crate::lab::accounts::Role;
use crate::lab::grading::store as grading;
use crate::lab::jobs::store as jobs;
use anyhow::{bail, ensure, Context};
use serde_json::{json, Value};
use sqlx::SqlitePool;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Students in the course.
    #[arg(long, default_value_t = 200)]
    pub students: usize,
    /// Graded attempts (jobs) in the database.
    #[arg(long, default_value_t = 5000)]
    pub jobs: usize,
    /// Jobs that get a copy of the recording.
    #[arg(long, default_value_t = 200)]
    pub recordings: usize,
    /// Requests timed per endpoint.
    #[arg(long, default_value_t = 30)]
    pub repeat: usize,
    /// Students logging in at once (0: skip).
    #[arg(long, default_value_t = 200)]
    pub logins: usize,
    /// 60 s virtual jobs queued at once by one student (0: skip).
    #[arg(long, default_value_t = 50)]
    pub queued: usize,
    /// Print JSON instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Keep the database here (default: a temp dir, removed at the end).
    #[arg(long)]
    pub dir: Option<PathBuf>,
}

const PASSWORD: &str = "bench-password-1";
const ASSIGNMENT: &str = include_str!("../../../docs/assignments/gantry_square.toml");
const GAINS: [f64; 5] = [134.67, 45.15, -55.60, 4.09, -146.18];

pub fn run(args: Args) -> anyhow::Result<()> {
    ensure!(
        (1..=10_000).contains(&args.students),
        "--students must be 1 to 10000"
    );
    ensure!(
        (1..=1_000_000).contains(&args.jobs),
        "--jobs must be 1 to 1000000"
    );
    ensure!(
        (1..=1000).contains(&args.repeat),
        "--repeat must be 1 to 1000"
    );
    ensure!(args.logins <= args.students, "--logins at most --students");
    ensure!(
        args.queued <= 50,
        "--queued at most 50 (one student's queue)"
    );
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let (dir, _tmp) = match &args.dir {
        Some(d) => {
            std::fs::create_dir_all(d)?;
            (d.clone(), None)
        }
        None => {
            let t = TempDir::new()?;
            (t.0.clone(), Some(t))
        }
    };
    let report = rt.block_on(bench(&args, &dir))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_tables(&report);
    }
    Ok(())
}

/// A temp dir removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> anyhow::Result<Self> {
        let p = std::env::temp_dir().join(format!(
            "cartpole-bench-scale-{}-{}",
            std::process::id(),
            Instant::now().elapsed().as_nanos()
        ));
        std::fs::create_dir_all(&p)?;
        Ok(Self(p))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The server as a child process.
struct Server {
    child: Child,
    base: String,
}

impl Server {
    fn start(db: &Path) -> anyhow::Result<Self> {
        let exe = std::env::current_exe()?;
        let mut child = Command::new(exe)
            .args([
                "serve",
                "--bind",
                "127.0.0.1:0",
                "--web-dir",
                "/nonexistent",
            ])
            .arg("--db")
            .arg(db)
            .env("RUST_LOG", "error")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .context("starting the server")?;
        let mut line = String::new();
        let out = child.stdout.take().context("server stdout")?;
        BufReader::new(out).read_line(&mut line)?;
        let addr = line
            .trim()
            .strip_prefix("listening on ")
            .with_context(|| format!("the server said {line:?}"))?
            .to_string();
        Ok(Self { child, base: addr })
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    fn stop(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Resident memory of a process (bytes), from /proc.
fn rss_bytes(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

/// Samples a process's RSS every 5 ms until stopped; the peak.
struct RssWatch {
    peak: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl RssWatch {
    fn start(pid: u32) -> Self {
        let peak = Arc::new(AtomicU64::new(rss_bytes(pid)));
        let stop = Arc::new(AtomicBool::new(false));
        let (p, s) = (peak.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            while !s.load(Ordering::Relaxed) {
                p.fetch_max(rss_bytes(pid), Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(5));
            }
        });
        Self {
            peak,
            stop,
            thread: Some(thread),
        }
    }

    fn finish(mut self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.peak.load(Ordering::Relaxed)
    }
}

struct Ids {
    instructor: i64,
    students: Vec<(i64, String)>,
    course: i64,
    admin_token: String,
    instructor_token: String,
    student_token: String,
    queue_token: String,
}

/// Accounts, a course, tokens: straight into the database.
async fn seed_accounts(pool: &SqlitePool, n: usize) -> anyhow::Result<Ids> {
    let hash = crate::lab::accounts::credentials::hash_password(PASSWORD)
        .map_err(|e| anyhow::anyhow!(e.reason))?;
    let mut tx = crate::db::begin_write(pool).await?;
    let admin = insert_user(&mut *tx, "root", &hash, Role::Admin).await?;
    let instructor = insert_user(&mut *tx, "carol", &hash, Role::Instructor).await?;
    let mut students = Vec::with_capacity(n);
    for i in 0..n {
        let name = format!("s{:05}", i + 1);
        students.push((
            insert_user(&mut *tx, &name, &hash, Role::Student).await?,
            name,
        ));
    }
    let queue_student = insert_user(&mut *tx, "queue-student", &hash, Role::Student).await?;
    tx.commit().await?;
    let course =
        crate::lab::courses::create(pool, instructor, "Control engineering, bench semester")
            .await?;
    let mut tx = crate::db::begin_write(pool).await?;
    for (id, _) in &students {
        crate::lab::courses::enrol(&mut *tx, course, *id).await?;
    }
    let mut tokens = Vec::new();
    for (who, uid) in [
        ("admin", admin),
        ("instructor", instructor),
        ("student", students[0].0),
        ("queue", queue_student),
    ] {
        let secret = format!("bench-{who}-token-{}", std::process::id());
        // A token that never expires.
        crate::lab::accounts::store::insert_credential(
            &mut *tx,
            uid,
            "token",
            &crate::lab::accounts::credentials::sha256_hex(&secret),
            Some("bench"),
            None,
        )
        .await?;
        tokens.push(secret);
    }
    tx.commit().await?;
    let mut t = tokens.into_iter();
    let mut next = || t.next().unwrap_or_default();
    Ok(Ids {
        instructor,
        students,
        course,
        admin_token: next(),
        instructor_token: next(),
        student_token: next(),
        queue_token: next(),
    })
}

struct Client {
    http: reqwest::Client,
    base: String,
}

impl Client {
    fn new(base: &str) -> anyhow::Result<Self> {
        Ok(Self {
            http: reqwest::Client::builder()
                .timeout(Duration::from_secs(120))
                .build()?,
            base: base.to_string(),
        })
    }

    async fn send(
        &self,
        method: reqwest::Method,
        token: &str,
        path: &str,
        body: Option<(String, &str)>,
        encoding: Option<&str>,
    ) -> anyhow::Result<(u16, reqwest::header::HeaderMap, Vec<u8>)> {
        let mut r = self
            .http
            .request(method, format!("{}{path}", self.base))
            .bearer_auth(token);
        if let Some(e) = encoding {
            r = r.header("accept-encoding", e);
        }
        if let Some((b, ct)) = body {
            r = r.header("content-type", ct).body(b);
        }
        let resp = r.send().await?;
        let status = resp.status().as_u16();
        let headers = resp.headers().clone();
        Ok((status, headers, resp.bytes().await?.to_vec()))
    }

    async fn json(&self, token: &str, path: &str) -> anyhow::Result<Value> {
        let (st, _, b) = self
            .send(reqwest::Method::GET, token, path, None, None)
            .await?;
        ensure!(
            st == 200,
            "GET {path}: {st} {}",
            String::from_utf8_lossy(&b)
        );
        Ok(serde_json::from_slice(&b)?)
    }

    async fn post(&self, token: &str, path: &str, body: String, ct: &str) -> anyhow::Result<Value> {
        let (st, _, b) = self
            .send(reqwest::Method::POST, token, path, Some((body, ct)), None)
            .await?;
        ensure!(
            (200..300).contains(&st),
            "POST {path}: {st} {}",
            String::from_utf8_lossy(&b)
        );
        Ok(serde_json::from_slice(&b)?)
    }
}

/// The template: one real attempt, run and graded through the API.
async fn template_attempt(c: &Client, ids: &Ids) -> anyhow::Result<(i64, i64)> {
    let toml = ASSIGNMENT.replace("2026-12-20T23:59:00Z", "2099-01-01T00:00:00Z");
    let a = c
        .post(
            &ids.instructor_token,
            &format!("/api/courses/{}/assignments", ids.course),
            toml,
            "application/toml",
        )
        .await?;
    let aid = a["id"].as_i64().context("assignment id")?;
    let att = c
        .post(
            &ids.student_token,
            &format!("/api/assignments/{aid}/attempts"),
            json!({"controller": {"gains": GAINS}}).to_string(),
            "application/json",
        )
        .await?;
    let job = att["job_id"].as_i64().context("job id")?;
    let t0 = Instant::now();
    loop {
        let list = c
            .json(
                &ids.student_token,
                &format!("/api/assignments/{aid}/attempts?job_id={job}"),
            )
            .await?;
        if list[0]["grade"].is_object() {
            return Ok((aid, job));
        }
        ensure!(
            t0.elapsed() < Duration::from_secs(300),
            "the template attempt was not graded in 5 min"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// Copy the template job, attempt and grade `m` times over the students.
async fn clone_rows(
    pool: &SqlitePool,
    ids: &Ids,
    aid: i64,
    job: i64,
    m: usize,
    recordings: usize,
) -> anyhow::Result<()> {
    let n = ids.students.len() as i64;
    let first = ids.students[0].0;
    let jb = jobs::max_id(pool).await?;
    let (ab, gb) = grading::max_ids(pool).await?;
    let mut tx = crate::db::begin_write(pool).await?;
    // Rows i = 1..m: student first + (i-1) % n, attempt number (i-1) / n + 2 (the
    // template is the first student's attempt 1).
    jobs::copy_jobs(&mut tx, job, m as i64, jb, (first, n)).await?;
    let bases = grading::CopyBases {
        attempt: ab,
        job: jb,
        grade: gb,
    };
    grading::copy_attempts(&mut tx, job, m as i64, &bases, aid, (first, n)).await?;
    jobs::copy_recordings(&mut tx, job, recordings.min(m) as i64, jb).await?;
    tx.commit().await?;
    crate::db::analyze(pool).await?;
    Ok(())
}

/// One endpoint's figures.
struct Timing {
    name: String,
    path: String,
    median_ms: f64,
    p90_ms: f64,
    bytes: usize,
    zstd_bytes: usize,
    gzip_bytes: usize,
    rows: Option<usize>,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

async fn time_endpoint(
    c: &Client,
    name: &str,
    token: &str,
    path: &str,
    repeat: usize,
) -> anyhow::Result<Timing> {
    let get = |enc: Option<&'static str>| c.send(reqwest::Method::GET, token, path, None, enc);
    let (st, _, body) = get(None).await?;
    ensure!(
        st == 200,
        "GET {path}: {st} {}",
        String::from_utf8_lossy(&body)
    );
    for _ in 0..3 {
        get(None).await?;
    }
    let mut ms = Vec::with_capacity(repeat);
    for _ in 0..repeat {
        let t0 = Instant::now();
        let (st, _, _) = get(None).await?;
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
        ensure!(st == 200, "GET {path}: {st}");
    }
    ms.sort_by(f64::total_cmp);
    let (_, hz, zb) = get(Some("zstd")).await?;
    let (_, hg, gzb) = get(Some("gzip")).await?;
    let enc = |h: &reqwest::header::HeaderMap| {
        h.get("content-encoding")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_string()
    };
    ensure!(
        body.len() < 64 || (enc(&hz) == "zstd" && enc(&hg) == "gzip"),
        "GET {path}: not compressed (zstd: `{}`, gzip: `{}`)",
        enc(&hz),
        enc(&hg)
    );
    let rows = serde_json::from_slice::<Value>(&body).ok().and_then(|v| {
        v.as_array()
            .or_else(|| v["rows"].as_array())
            .map(|a| a.len())
    });
    Ok(Timing {
        name: name.to_string(),
        path: path.to_string(),
        median_ms: percentile(&ms, 0.5),
        p90_ms: percentile(&ms, 0.9),
        bytes: body.len(),
        zstd_bytes: zb.len(),
        gzip_bytes: gzb.len(),
        rows,
    })
}

/// Logins at once: statuses, time, RSS.
async fn logins(c: &Client, pid: u32, names: &[String]) -> anyhow::Result<Value> {
    let before = rss_bytes(pid);
    let watch = RssWatch::start(pid);
    let t0 = Instant::now();
    let mut tasks = Vec::with_capacity(names.len());
    for name in names {
        let http = c.http.clone();
        let url = format!("{}/api/login", c.base);
        let body = json!({"name": name, "password": PASSWORD}).to_string();
        tasks.push(tokio::spawn(async move {
            let t = Instant::now();
            let r = http
                .post(url)
                .header("content-type", "application/json")
                .body(body)
                .send()
                .await;
            let ms = t.elapsed().as_secs_f64() * 1e3;
            match r {
                Ok(r) => (
                    r.status().as_u16(),
                    r.headers().contains_key("retry-after"),
                    ms,
                ),
                Err(_) => (0, false, ms),
            }
        }));
    }
    let mut statuses = std::collections::BTreeMap::<String, usize>::new();
    let mut ms = Vec::new();
    let mut unanswered = 0;
    let mut busy_without_retry_after = 0;
    for t in tasks {
        let (st, retry, m) = t.await?;
        if st == 0 {
            unanswered += 1;
        }
        if st == 503 && !retry {
            busy_without_retry_after += 1;
        }
        *statuses.entry(st.to_string()).or_default() += 1;
        ms.push(m);
    }
    let wall = t0.elapsed().as_secs_f64();
    let peak = watch.finish();
    ms.sort_by(f64::total_cmp);
    let mut after = Vec::new();
    for s in [1u64, 3, 5] {
        let at = Duration::from_secs(s);
        let since = t0.elapsed().saturating_sub(Duration::from_secs_f64(wall));
        if at > since {
            tokio::time::sleep(at - since).await;
        }
        after.push(json!({"s": s, "rss_mb": mb(rss_bytes(pid))}));
    }
    Ok(json!({
        "logins": names.len(), "wall_s": wall, "statuses": statuses,
        "unanswered": unanswered, "busy_without_retry_after": busy_without_retry_after,
        "median_ms": percentile(&ms, 0.5), "max_ms": ms.last().copied().unwrap_or(0.0),
        "rss_before_mb": mb(before), "rss_peak_mb": mb(peak), "rss_after": after,
    }))
}

/// `n` 60 s virtual jobs queued at once; the server's peak RSS above idle.
async fn queued_jobs(c: &Client, pid: u32, token: &str, n: usize) -> anyhow::Result<Value> {
    let before = rss_bytes(pid);
    let watch = RssWatch::start(pid);
    let t0 = Instant::now();
    let mut ids = Vec::new();
    for _ in 0..n {
        let j = c
            .post(
                token,
                "/api/jobs",
                json!({"target": "virtual", "configuration": "gantry",
                       "controller": {"gains": GAINS},
                       "reference": {"kind": "square", "amplitude": 0.05, "period": 8.0},
                       "duration_s": 60.0})
                .to_string(),
                "application/json",
            )
            .await?;
        ids.push(j["id"].as_i64().context("job id")?);
    }
    // Done when every job is stored and its real-time replay has ended (the last
    // one finishes about 60 s after it was computed).
    let mut computed_s = None;
    loop {
        let mut done = 0;
        for id in &ids {
            let j = c.json(token, &format!("/api/jobs/{id}")).await?;
            if j["status"] == "done" {
                done += 1;
            } else if j["status"] != "queued" && j["status"] != "running" {
                bail!("queued job {id} ended {}", j["status"]);
            }
        }
        if done == ids.len() && computed_s.is_none() {
            computed_s = Some(t0.elapsed().as_secs_f64());
        }
        if let Some(cs) = computed_s {
            if t0.elapsed().as_secs_f64() > cs + 62.0 {
                break;
            }
        }
        ensure!(
            t0.elapsed() < Duration::from_secs(900),
            "the queued jobs took over 15 min"
        );
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    let peak = watch.finish();
    Ok(json!({
        "jobs": n, "duration_s": 60.0, "all_computed_s": computed_s,
        "rss_before_mb": mb(before), "rss_peak_mb": mb(peak),
        "added_peak_mb": mb(peak.saturating_sub(before)),
        "rss_after_mb": mb(rss_bytes(pid)),
    }))
}

fn mb(b: u64) -> f64 {
    (b as f64 / 1e6 * 10.0).round() / 10.0
}

/// Stored bytes per second of a recording: the column codec against the CSV
/// deflated.
async fn storage(pool: &SqlitePool, job: i64) -> anyhow::Result<Value> {
    let (csv, duration, rate) = {
        let rec = crate::lab::jobs::store::recording(pool, job)
            .await
            .map_err(|e| anyhow::anyhow!(e.reason))?
            .context("the template has no recording")?;
        (rec.csv_string(), rec.duration(), rec.meta.sample_rate_hz)
    };
    let t0 = Instant::now();
    let codec = crate::lab::jobs::recording_codec::encode(&csv)?;
    let encode_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t0 = Instant::now();
    let back = crate::lab::jobs::recording_codec::decode(&codec)?;
    let decode_ms = t0.elapsed().as_secs_f64() * 1e3;
    ensure!(back == csv, "the codec changed the CSV");
    let deflate = {
        use std::io::Write;
        let mut e = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::default());
        e.write_all(csv.as_bytes())?;
        e.finish()?
    };
    let stored = jobs::recording_stored_bytes(pool, job).await?;
    Ok(json!({
        "run_s": duration, "sample_rate_hz": rate, "csv_bytes": csv.len(),
        "stored_bytes": stored,
        "codec_bytes_per_s": codec.len() as f64 / duration,
        "deflate_bytes_per_s": deflate.len() as f64 / duration,
        "encode_ms": encode_ms, "decode_ms": decode_ms,
    }))
}

async fn bench(args: &Args, dir: &Path) -> anyhow::Result<Value> {
    let db = dir.join("scale.db");
    let _ = std::fs::remove_file(&db);
    let t_fill = Instant::now();
    let pool = crate::db::open(&db).await?;
    let ids = seed_accounts(&pool, args.students).await?;
    let (aid, job) = {
        let server = Server::start(&db)?;
        let c = Client::new(&server.base)?;
        let r = template_attempt(&c, &ids).await;
        server.stop();
        r?
    };
    clone_rows(&pool, &ids, aid, job, args.jobs - 1, args.recordings).await?;
    let storage = storage(&pool, job).await?;
    pool.close().await;
    let fill_s = t_fill.elapsed().as_secs_f64();
    let db_mb = mb(std::fs::metadata(&db)?.len());

    let server = Server::start(&db)?;
    let pid = server.pid();
    let c = Client::new(&server.base)?;
    let idle_mb = mb(rss_bytes(pid));
    let deep_job = (args.jobs / 2) as i64 + job;
    let student = &ids.students[0].1;
    let cid = ids.course;
    let first_attempts = c
        .json(
            &ids.instructor_token,
            &format!("/api/assignments/{aid}/attempts"),
        )
        .await?;
    let deep_attempt = first_attempts
        .as_array()
        .and_then(|a| a.first())
        .and_then(|a| a["id"].as_i64())
        .unwrap_or(0)
        + (args.jobs / 2) as i64;
    let endpoints: Vec<(&str, &String, String)> = vec![
        ("jobs, student", &ids.student_token, "/api/jobs".into()),
        (
            "jobs, instructor",
            &ids.instructor_token,
            "/api/jobs".into(),
        ),
        (
            "jobs, instructor, a middle page",
            &ids.instructor_token,
            format!("/api/jobs?after={deep_job}"),
        ),
        ("jobs, admin", &ids.admin_token, "/api/jobs".into()),
        (
            "jobs, admin, status=done",
            &ids.admin_token,
            "/api/jobs?status=done".into(),
        ),
        (
            "attempts, instructor",
            &ids.instructor_token,
            format!("/api/assignments/{aid}/attempts"),
        ),
        (
            "attempts, instructor, a middle page",
            &ids.instructor_token,
            format!("/api/assignments/{aid}/attempts?after={deep_attempt}"),
        ),
        (
            "attempts, student",
            &ids.student_token,
            format!("/api/assignments/{aid}/attempts"),
        ),
        ("users, admin", &ids.admin_token, "/api/users".into()),
        (
            "users, instructor",
            &ids.instructor_token,
            "/api/users".into(),
        ),
        (
            "courses, instructor",
            &ids.instructor_token,
            "/api/courses".into(),
        ),
        (
            "course members",
            &ids.instructor_token,
            format!("/api/courses/{cid}/members"),
        ),
        (
            "a student's grades",
            &ids.instructor_token,
            format!("/api/students/{student}/grades"),
        ),
        (
            "gradebook (JSON)",
            &ids.instructor_token,
            format!("/api/assignments/{aid}/gradebook"),
        ),
        (
            "gradebook (CSV)",
            &ids.instructor_token,
            format!("/api/assignments/{aid}/gradebook.csv"),
        ),
        (
            "recording.csv",
            &ids.student_token,
            format!("/api/jobs/{job}/recording.csv"),
        ),
        (
            "recording.json",
            &ids.student_token,
            format!("/api/jobs/{job}/recording.json"),
        ),
    ];
    let mut timings = Vec::new();
    for (name, token, path) in &endpoints {
        timings.push(time_endpoint(&c, name, token, path, args.repeat).await?);
    }
    let names: Vec<String> = ids
        .students
        .iter()
        .take(args.logins)
        .map(|(_, n)| n.clone())
        .collect();
    let logins = if names.is_empty() {
        Value::Null
    } else {
        logins(&c, pid, &names).await?
    };
    let queued = if args.queued == 0 {
        Value::Null
    } else {
        queued_jobs(&c, pid, &ids.queue_token, args.queued).await?
    };
    server.stop();
    let _ = ids.instructor;
    Ok(json!({
        "students": args.students, "jobs": args.jobs, "graded_attempts": args.jobs,
        "recordings_stored": args.recordings.min(args.jobs), "database_mb": db_mb, "fill_s": fill_s,
        "server_idle_rss_mb": idle_mb, "repeat": args.repeat,
        "endpoints": timings.iter().map(|t| json!({
            "name": t.name, "path": t.path, "median_ms": t.median_ms, "p90_ms": t.p90_ms,
            "bytes": t.bytes, "zstd_bytes": t.zstd_bytes, "gzip_bytes": t.gzip_bytes, "rows": t.rows,
        })).collect::<Vec<_>>(),
        "logins": logins, "queued_virtual_jobs": queued, "storage": storage,
    }))
}

fn print_tables(r: &Value) {
    println!(
        "{} students, {} graded attempts ({} jobs), database {} MB, filled in {:.1} s; server idle {} MB RSS; {} requests per endpoint",
        r["students"], r["graded_attempts"], r["jobs"], r["database_mb"],
        r["fill_s"].as_f64().unwrap_or(0.0), r["server_idle_rss_mb"], r["repeat"]
    );
    println!();
    println!("| endpoint (one page) | rows | median | p90 | bytes | zstd | gzip |");
    println!("|---|---|---|---|---|---|---|");
    for e in r["endpoints"].as_array().into_iter().flatten() {
        println!(
            "| {} | {} | {:.2} ms | {:.2} ms | {} | {} | {} |",
            e["name"].as_str().unwrap_or(""),
            e["rows"].as_u64().map_or("-".into(), |n| n.to_string()),
            e["median_ms"].as_f64().unwrap_or(f64::NAN),
            e["p90_ms"].as_f64().unwrap_or(f64::NAN),
            e["bytes"],
            e["zstd_bytes"],
            e["gzip_bytes"]
        );
    }
    let l = &r["logins"];
    if !l.is_null() {
        println!();
        println!(
            "logins at once: {} in {:.2} s, statuses {}, unanswered {}, 503 without Retry-After {}; median {:.0} ms, slowest {:.0} ms; RSS {} MB before, {} MB peak, after: {}",
            l["logins"], l["wall_s"].as_f64().unwrap_or(0.0), l["statuses"], l["unanswered"],
            l["busy_without_retry_after"], l["median_ms"].as_f64().unwrap_or(0.0),
            l["max_ms"].as_f64().unwrap_or(0.0), l["rss_before_mb"], l["rss_peak_mb"],
            l["rss_after"].as_array().into_iter().flatten()
                .map(|a| format!("{} MB at {} s", a["rss_mb"], a["s"]))
                .collect::<Vec<_>>().join(", ")
        );
    }
    let q = &r["queued_virtual_jobs"];
    if !q.is_null() {
        println!(
            "{} queued 60 s virtual jobs: RSS {} MB before, {} MB peak (+{} MB), {} MB after; all computed in {:.1} s",
            q["jobs"], q["rss_before_mb"], q["rss_peak_mb"], q["added_peak_mb"], q["rss_after_mb"],
            q["all_computed_s"].as_f64().unwrap_or(0.0)
        );
    }
    let s = &r["storage"];
    println!(
        "storage of a {:.0} s run at {} Hz: {:.0} B/s in the column codec (stored {} B; encoded in {:.0} ms, decoded in {:.1} ms), {:.0} B/s as deflated CSV (CSV {} B)",
        s["run_s"].as_f64().unwrap_or(0.0), s["sample_rate_hz"],
        s["codec_bytes_per_s"].as_f64().unwrap_or(0.0), s["stored_bytes"],
        s["encode_ms"].as_f64().unwrap_or(0.0), s["decode_ms"].as_f64().unwrap_or(0.0),
        s["deflate_bytes_per_s"].as_f64().unwrap_or(0.0), s["csv_bytes"]
    );
}
