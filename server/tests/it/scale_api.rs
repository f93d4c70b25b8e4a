//! A semester's data through the real API: lists a page at a time (every row once,
//! the next page named in `Link` / `X-Next-After`), answers compressed as the
//! client accepts, recordings stored in the column codec and given back byte for
//! byte, and recordings of the former storage rewritten at start-up.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::{json, Value};
use std::io::{Read, Write};
use std::time::Duration;

/// GET with optional `Accept-Encoding`: (status, headers, body bytes as sent).
async fn raw(
    api: &Api,
    path: &str,
    encoding: Option<&str>,
) -> (StatusCode, reqwest::header::HeaderMap, Vec<u8>) {
    let mut rb = api.http.get(format!("{}{path}", api.base));
    if let Some(t) = &api.token {
        rb = rb.bearer_auth(t);
    }
    if let Some(e) = encoding {
        rb = rb.header("accept-encoding", e);
    }
    let r = rb.send().await.unwrap();
    let (st, h) = (r.status(), r.headers().clone());
    (st, h, r.bytes().await.unwrap().to_vec())
}

/// Every page of a list: the ids in the order given, and the pages' sizes.
async fn all_pages(api: &Api, path: &str, limit: usize) -> (Vec<i64>, Vec<usize>) {
    let sep = if path.contains('?') { '&' } else { '?' };
    let mut url = format!("{path}{sep}limit={limit}");
    let (mut ids, mut sizes) = (Vec::new(), Vec::new());
    for _ in 0..100 {
        let (st, h, body) = raw(api, &url, None).await;
        assert_eq!(
            st,
            StatusCode::OK,
            "{url}: {}",
            String::from_utf8_lossy(&body)
        );
        let v: Value = serde_json::from_slice(&body).unwrap();
        let rows = v
            .as_array()
            .or_else(|| v["rows"].as_array())
            .unwrap()
            .clone();
        sizes.push(rows.len());
        ids.extend(
            rows.iter()
                .map(|r| r["id"].as_i64().or(r["assignment_id"].as_i64()).unwrap()),
        );
        let Some(next) = h.get("x-next-after") else {
            assert!(
                h.get("link").is_none(),
                "{url}: a Link without X-Next-After"
            );
            return (ids, sizes);
        };
        let next = next.to_str().unwrap();
        assert_eq!(
            next,
            ids.last().unwrap().to_string(),
            "{url}: the cursor is the last row"
        );
        let link = h["link"].to_str().unwrap();
        assert!(
            link.contains(&format!("after={next}")) && link.ends_with("rel=\"next\""),
            "{link}"
        );
        url = format!("{path}{sep}after={next}&limit={limit}");
    }
    panic!("{path}: more than 100 pages");
}

fn once_each(ids: &[i64]) -> bool {
    let mut s = ids.to_vec();
    s.sort_unstable();
    s.dedup();
    s.len() == ids.len()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lists_come_a_page_at_a_time_every_row_once() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let (inst, course) = class(&s, &["ann", "ben", "cat"]).await;
    let admin = Api::bearer(&s, &add_user(&s.db, "admin", "root", "root-password"));
    let ann = Api::login(&s, "ann", "ann-password").await;

    // Seven jobs: three pages of three, newest first.
    let mut made = Vec::new();
    for _ in 0..7 {
        let (st, j) = ann
            .post(
                "/api/jobs",
                job(
                    "virtual",
                    "gantry",
                    K_GANTRY,
                    json!({"kind": "step", "amplitude": 0.02, "at": 0.1}),
                    0.3,
                ),
            )
            .await;
        assert_eq!(st, StatusCode::CREATED, "{j}");
        made.push(j["id"].as_i64().unwrap());
    }
    for api in [&ann, &inst, &admin] {
        let (ids, sizes) = all_pages(api, "/api/jobs", 3).await;
        let mut newest_first = made.clone();
        newest_first.reverse();
        assert_eq!(ids, newest_first);
        assert_eq!(sizes, [3, 3, 1]);
    }
    // A status filter pages too, keeping the filter in the next page's link.
    for id in &made {
        ann.wait_job(*id, Duration::from_secs(60)).await;
    }
    let (_, h, _) = raw(&admin, "/api/jobs?status=done&limit=2", None).await;
    assert!(
        h["link"].to_str().unwrap().contains("status=done&after="),
        "{:?}",
        h["link"]
    );
    let (ids, _) = all_pages(&admin, "/api/jobs?status=done", 2).await;
    assert_eq!(ids.len(), 7);

    // Users (admin: everyone), courses, a course's members: by id, once each.
    let (users, sizes) = all_pages(&admin, "/api/users", 2).await;
    assert_eq!(users.len(), 5, "root, carol and three students");
    assert!(once_each(&users) && users.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(sizes, [2, 2, 1]);
    for name in ["Control 2027", "Control 2028"] {
        let (st, c) = inst.post("/api/courses", json!({"name": name})).await;
        assert_eq!(st, StatusCode::CREATED, "{c}");
    }
    let (courses, _) = all_pages(&inst, "/api/courses", 2).await;
    assert_eq!(courses.len(), 3);
    let (_, list) = inst.get("/api/courses").await;
    assert_eq!(list[0]["member_count"], 3, "{list}");
    assert!(
        list[0].get("members").is_none(),
        "a list counts members, not embeds them"
    );
    let (members, _) = all_pages(&inst, &format!("/api/courses/{course}/members"), 2).await;
    assert_eq!(members.len(), 3);

    // An assignment's attempts: the instructor pages through all of them.
    let (st, a) = inst
        .post(
            &format!("/api/courses/{course}/assignments"),
            json!({"title": "step", "configuration": "gantry", "duration_s": 0.5, "runs_on": "virtual",
                   "reference": {"kind": "step", "amplitude": 0.02, "at": 0.1},
                   "criteria": [{"metric": "supervisor_stopped", "weight": 1, "equals": false}]}),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED, "{a}");
    let aid = a["id"].as_i64().unwrap();
    let mut attempt_jobs = Vec::new();
    for who in ["ben", "cat", "ben"] {
        let api = Api::login(&s, who, &format!("{who}-password")).await;
        let (st, t) = api
            .post(
                &format!("/api/assignments/{aid}/attempts"),
                json!({"controller": {"gains": K_GANTRY}}),
            )
            .await;
        assert_eq!(st, StatusCode::CREATED, "{t}");
        attempt_jobs.push(t["job_id"].as_i64().unwrap());
    }
    let (attempts, sizes) = all_pages(&inst, &format!("/api/assignments/{aid}/attempts"), 2).await;
    assert_eq!(sizes, [2, 1]);
    assert!(once_each(&attempts) && attempts.windows(2).all(|w| w[0] < w[1]));
    // The attempt that ran one job, without the list.
    let (st, one) = inst
        .get(&format!(
            "/api/assignments/{aid}/attempts?job_id={}",
            attempt_jobs[1]
        ))
        .await;
    assert_eq!(st, StatusCode::OK, "{one}");
    assert_eq!(one.as_array().unwrap().len(), 1);
    assert_eq!(one[0]["student"]["name"], "cat");

    // Bad cursors and page sizes are refused, naming the field.
    for (path, field) in [
        ("/api/jobs?limit=0", "limit"),
        ("/api/jobs?limit=1001", "limit"),
        ("/api/jobs?after=yesterday", "after"),
        ("/api/users?after=-3", "after"),
        ("/api/courses?limit=many", "limit"),
    ] {
        let (st, e) = admin.get(path).await;
        assert_eq!(st, StatusCode::UNPROCESSABLE_ENTITY, "{path}: {e}");
        assert_eq!(e["field"], field, "{path}: {e}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn answers_are_compressed_as_the_client_accepts() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, &add_user(&s.db, "student", "ann", "ann-password"));
    let (st, j) = api
        .post(
            "/api/jobs",
            job(
                "virtual",
                "gantry",
                K_GANTRY,
                json!({"kind": "square", "amplitude": 0.05, "period": 8.0}),
                4.0,
            ),
        )
        .await;
    assert_eq!(st, StatusCode::CREATED, "{j}");
    let id = j["id"].as_i64().unwrap();
    api.wait_job(id, Duration::from_secs(60)).await;
    let csv_path = format!("/api/jobs/{id}/recording.csv");
    let (st, h, plain) = raw(&api, &csv_path, None).await;
    assert_eq!(st, StatusCode::OK);
    assert!(
        h.get("content-encoding").is_none(),
        "not compressed unless asked"
    );
    assert!(
        plain.len() > 100_000,
        "a 4 s run at 2 kHz: {} bytes",
        plain.len()
    );

    let (_, h, z) = raw(&api, &csv_path, Some("zstd")).await;
    assert_eq!(h["content-encoding"], "zstd");
    assert_eq!(zstd::decode_all(z.as_slice()).unwrap(), plain);
    assert!(
        z.len() * 4 < plain.len(),
        "zstd {} of {}",
        z.len(),
        plain.len()
    );

    let (_, h, g) = raw(&api, &csv_path, Some("gzip")).await;
    assert_eq!(h["content-encoding"], "gzip");
    let mut back = Vec::new();
    flate2::read::GzDecoder::new(g.as_slice())
        .read_to_end(&mut back)
        .unwrap();
    assert_eq!(back, plain);

    // The client's preference among what it accepts; JSON too.
    let (_, h, _) = raw(&api, &csv_path, Some("gzip;q=0.5, zstd")).await;
    assert_eq!(h["content-encoding"], "zstd");
    let (_, h, body) = raw(&api, "/api/jobs", Some("gzip")).await;
    assert_eq!(h["content-encoding"], "gzip");
    let mut json = Vec::new();
    flate2::read::GzDecoder::new(body.as_slice())
        .read_to_end(&mut json)
        .unwrap();
    let list: Value = serde_json::from_slice(&json).unwrap();
    assert_eq!(list[0]["id"], id);
}

/// A recording as the server stored it: (codec, blob bytes).
async fn stored(db: &std::path::Path, id: i64) -> (String, i64) {
    let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", db.display()))
        .await
        .unwrap();
    let row: (String, i64) =
        sqlx::query_as("SELECT codec, LENGTH(blob) FROM recordings WHERE job_id = ?")
            .bind(id)
            .fetch_one(&pool)
            .await
            .unwrap();
    pool.close().await;
    row
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recordings_come_back_byte_for_byte_and_old_rows_are_rewritten() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, &add_user(&s.db, "student", "ann", "ann-password"));
    let (_, j) = api
        .post(
            "/api/jobs",
            job(
                "virtual",
                "gantry",
                K_GANTRY,
                json!({"kind": "square", "amplitude": 0.05, "period": 8.0}),
                10.0,
            ),
        )
        .await;
    let id = j["id"].as_i64().unwrap();
    api.wait_job(id, Duration::from_secs(60)).await;
    let (_, csv) = api.text(&format!("/api/jobs/{id}/recording.csv")).await;
    let (_, side) = api.text(&format!("/api/jobs/{id}/recording.json")).await;
    // The download is the recording's CSV export: parsed and written again, the
    // same bytes.
    let rec =
        rt_loop::recording::Recording::from_reader(&side, csv.as_bytes(), "download").unwrap();
    assert_eq!(rec.csv_string(), csv);
    assert_eq!(rec.len(), 20_001);
    // Stored in the column codec, at most 5 kB per second of run.
    let (codec, bytes) = stored(&s.db, id).await;
    assert_eq!(codec, "cpr1");
    assert!(
        bytes as f64 / rec.duration() <= 5000.0,
        "{bytes} B for {} s",
        rec.duration()
    );

    // A row of the former storage (the CSV deflated): a reference-rig recording
    // from tests/data, written as the server before the codec wrote it.
    s.kill();
    let data = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/data/gantry_square_p1"
    );
    let old_csv = std::fs::read_to_string(format!("{data}.csv")).unwrap();
    let old_side = std::fs::read_to_string(format!("{data}.json")).unwrap();
    let mut enc = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(old_csv.as_bytes()).unwrap();
    let deflated = enc.finish().unwrap();
    {
        let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", s.db.display()))
            .await
            .unwrap();
        sqlx::query("UPDATE recordings SET codec = 'csv-deflate', blob = ?, sidecar_json = ? WHERE job_id = ?")
            .bind(&deflated)
            .bind(&old_side)
            .bind(id)
            .execute(&pool)
            .await
            .unwrap();
        pool.close().await;
    }
    let s = Server::start(dir.path(), &[]);
    let api = Api::bearer(&s, api.token.as_deref().unwrap());
    // Readers take either codec, so the download is right at once and stays so.
    let t0 = std::time::Instant::now();
    loop {
        let (st, got) = api.text(&format!("/api/jobs/{id}/recording.csv")).await;
        assert_eq!(st, StatusCode::OK);
        assert!(got == old_csv, "the download differs from the stored CSV");
        if stored(&s.db, id).await.0 == "cpr1" {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the old row was not rewritten"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (_, got) = api.text(&format!("/api/jobs/{id}/recording.csv")).await;
    assert_eq!(got, old_csv);
    let (_, got_side) = api.text(&format!("/api/jobs/{id}/recording.json")).await;
    assert_eq!(got_side, old_side);
    let (_, bytes) = stored(&s.db, id).await;
    assert!(
        (bytes as usize) * 2 < deflated.len(),
        "codec {bytes} B against deflate {} B",
        deflated.len()
    );
}
