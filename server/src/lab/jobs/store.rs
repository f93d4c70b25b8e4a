//! Jobs in the database: insert (committed before the id is returned, the per-student
//! queued limit checked in the same statement), state changes, and recordings stored
//! compactly: the interchange CSV in the column codec (`recording_codec`), not one
//! row per sample.

use super::design::Designed;
use super::recording_codec;
use super::submission::Submission;
use super::JobStatus;
use crate::db;
use crate::lab::error::{ApiError, ApiResult};
use flate2::read::DeflateDecoder;
use grading::metrics::RunMetrics;
use rt_loop::recording::Recording;

use sqlx::{Execute, SqlitePool};
use std::io::Read;

/// A job's row (with its owner's name).
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct JobRow {
    pub id: i64,
    pub owner_id: i64,
    pub owner_name: String,
    pub target: String,
    pub configuration: String,
    pub request_json: String,
    pub gains_json: String,
    pub poles_json: Option<String>,
    pub duration_s: f64,
    pub status: JobStatus,
    pub request_sha256: String,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    pub stopped_json: Option<String>,
    pub metrics_json: Option<String>,
    pub telemetry_json: Option<String>,
    pub error: Option<String>,
}

pub use crate::lab::rigs::driver::Stopped;

impl JobRow {
    pub fn gains(&self) -> ApiResult<[f64; 5]> {
        serde_json::from_str(&self.gains_json).map_err(ApiError::internal)
    }

    pub fn request(&self) -> ApiResult<serde_json::Value> {
        serde_json::from_str(&self.request_json).map_err(ApiError::internal)
    }

    pub fn is_terminal(&self) -> bool {
        self.status.is_terminal()
    }
}

/// Result of an insert.
pub enum Inserted {
    New(i64),
    /// The same idempotency key was used before with the same body.
    Existing(i64),
}

/// Insert a queued job. The queued-limit check and the insert are one statement, so
/// concurrent submissions cannot overshoot the limit.
pub async fn insert(
    pool: &SqlitePool,
    owner: i64,
    sub: &Submission,
    designed: &Designed,
    idempotency_key: Option<&str>,
    queued_limit: i64,
) -> ApiResult<Inserted> {
    let request = serde_json::to_string(&sub.canonical).map_err(ApiError::internal)?;
    let hash = crate::lab::accounts::credentials::sha256_hex(&request);
    if let Some(key) = idempotency_key {
        if let Some(found) = by_idempotency(pool, owner, key, &hash).await? {
            return Ok(found);
        }
    }
    let gains = serde_json::to_string(&designed.k).map_err(ApiError::internal)?;
    let poles = designed
        .closed_loop_poles
        .as_ref()
        .map(serde_json::to_string)
        .transpose()
        .map_err(ApiError::internal)?;
    let (target, configuration) = (sub.target.name(), sub.configuration.name());
    let (now, queued) = (db::now(), JobStatus::Queued);
    let res = sqlx::query!(
        "INSERT INTO jobs (owner_id, target, configuration, request_json, gains_json, poles_json, duration_s,
            status, idempotency_key, request_sha256, created_at)
         SELECT ?1, ?2, ?3, ?4, ?5, ?6, ?7, ?12, ?8, ?9, ?10
         WHERE (SELECT COUNT(*) FROM jobs WHERE owner_id = ?1 AND target = ?2 AND status = ?12) < ?11",
        owner,
        target,
        configuration,
        request,
        gains,
        poles,
        sub.duration_s,
        idempotency_key,
        hash,
        now,
        queued_limit,
        queued
    )
    .execute(pool)
    .await;
    match res {
        Ok(r) if r.rows_affected() == 1 => Ok(Inserted::New(r.last_insert_rowid())),
        Ok(_) => Err(ApiError::queue_full(format!(
            "you already have {queued_limit} jobs queued on {}",
            sub.target.name()
        ))),
        // A concurrent submission with the same key won the race.
        Err(sqlx::Error::Database(e)) if e.is_unique_violation() => match idempotency_key {
            Some(key) => by_idempotency(pool, owner, key, &hash)
                .await?
                .ok_or_else(|| ApiError::internal("idempotency race")),
            None => Err(ApiError::internal(e)),
        },
        Err(e) => Err(e.into()),
    }
}

async fn by_idempotency(
    pool: &SqlitePool,
    owner: i64,
    key: &str,
    hash: &str,
) -> ApiResult<Option<Inserted>> {
    let row = sqlx::query!(
        r#"SELECT id AS "id!", request_sha256 FROM jobs WHERE owner_id = ? AND idempotency_key = ?"#,
        owner,
        key
    )
    .fetch_optional(pool)
    .await?
    .map(|r| (r.id, r.request_sha256));
    match row {
        Some((id, h)) if h == hash => Ok(Some(Inserted::Existing(id))),
        Some(_) => Err(
            ApiError::conflict("this Idempotency-Key was used with a different body")
                .with_field("Idempotency-Key"),
        ),
        None => Ok(None),
    }
}

pub async fn get(pool: &SqlitePool, id: i64) -> ApiResult<Option<JobRow>> {
    Ok(sqlx::query_as!(
        JobRow,
        r#"SELECT j.id AS "id!", j.owner_id, u.name AS owner_name, j.target, j.configuration, j.request_json,
    j.gains_json, j.poles_json, j.duration_s, j.status AS "status: JobStatus", j.request_sha256, j.created_at,
    j.started_at, j.finished_at, j.stopped_json, j.metrics_json, j.telemetry_json, j.error
    FROM jobs j JOIN users u ON u.id = j.owner_id WHERE j.id = ?"#,
        id
    )
    .fetch_optional(pool)
    .await?)
}

/// Whose jobs a list shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Visible {
    /// Every job (an admin).
    All,
    /// One user's own jobs (a student).
    Own(i64),
    /// An instructor's own, and their students' within the courses they teach
    /// (`courses::instructor_sees_job`).
    Teaching(i64),
}

/// The checked statement of a page of jobs for each visibility and status filter,
/// bound to `$before`, `$user`, `$status` and `$limit`, handed to `$then` (`|q|
/// expr`, one arm per statement: each has its own type). Each case is its own
/// statement so that each uses its index (migrations/0004_scale.sql): the owner's
/// index for one user, the status index for one status, the primary key (from the
/// cursor down, stopping after `limit` rows) for the rest. In the instructor's,
/// `+` keeps the planner off the owner index: merging every visible owner's jobs
/// and sorting them costs O(visible jobs) a page, where walking the primary key
/// down from the cursor stops after `limit` visible rows (each checked through the
/// attempts' and members' indexes); its rule is `courses::instructor_sees_job`
/// (a unit test holds the two the same).
macro_rules! with_list_query {
    ($visible:expr, $before:expr, $user:expr, $status:expr, $limit:expr, |$q:ident| $then:expr) => {
        match ($visible, $status) {
            (Visible::All, None) => {
                let $q = sqlx::query_as!(
                    JobRow,
                    r#"SELECT j.id AS "id!", j.owner_id, u.name AS owner_name, j.target, j.configuration, j.request_json,
    j.gains_json, j.poles_json, j.duration_s, j.status AS "status: JobStatus", j.request_sha256, j.created_at,
    j.started_at, j.finished_at, j.stopped_json, j.metrics_json, j.telemetry_json, j.error
    FROM jobs j JOIN users u ON u.id = j.owner_id
    WHERE j.id < ?1 ORDER BY j.id DESC LIMIT ?2"#,
                    $before,
                    $limit
                );
                $then
            }
            (Visible::All, Some(status)) => {
                let $q = sqlx::query_as!(
                    JobRow,
                    r#"SELECT j.id AS "id!", j.owner_id, u.name AS owner_name, j.target, j.configuration, j.request_json,
    j.gains_json, j.poles_json, j.duration_s, j.status AS "status: JobStatus", j.request_sha256, j.created_at,
    j.started_at, j.finished_at, j.stopped_json, j.metrics_json, j.telemetry_json, j.error
    FROM jobs j JOIN users u ON u.id = j.owner_id
    WHERE j.id < ?1 AND j.status = ?2 ORDER BY j.id DESC LIMIT ?3"#,
                    $before,
                    status,
                    $limit
                );
                $then
            }
            (Visible::Own(_), None) => {
                let $q = sqlx::query_as!(
                    JobRow,
                    r#"SELECT j.id AS "id!", j.owner_id, u.name AS owner_name, j.target, j.configuration, j.request_json,
    j.gains_json, j.poles_json, j.duration_s, j.status AS "status: JobStatus", j.request_sha256, j.created_at,
    j.started_at, j.finished_at, j.stopped_json, j.metrics_json, j.telemetry_json, j.error
    FROM jobs j JOIN users u ON u.id = j.owner_id
    WHERE j.id < ?1 AND j.owner_id = ?2 ORDER BY j.id DESC LIMIT ?3"#,
                    $before,
                    $user,
                    $limit
                );
                $then
            }
            (Visible::Own(_), Some(status)) => {
                let $q = sqlx::query_as!(
                    JobRow,
                    r#"SELECT j.id AS "id!", j.owner_id, u.name AS owner_name, j.target, j.configuration, j.request_json,
    j.gains_json, j.poles_json, j.duration_s, j.status AS "status: JobStatus", j.request_sha256, j.created_at,
    j.started_at, j.finished_at, j.stopped_json, j.metrics_json, j.telemetry_json, j.error
    FROM jobs j JOIN users u ON u.id = j.owner_id
    WHERE j.id < ?1 AND j.owner_id = ?2 AND j.status = ?3 ORDER BY j.id DESC LIMIT ?4"#,
                    $before,
                    $user,
                    status,
                    $limit
                );
                $then
            }
            (Visible::Teaching(_), None) => {
                let $q = sqlx::query_as!(
                    JobRow,
                    r#"SELECT j.id AS "id!", j.owner_id, u.name AS owner_name, j.target, j.configuration, j.request_json,
    j.gains_json, j.poles_json, j.duration_s, j.status AS "status: JobStatus", j.request_sha256, j.created_at,
    j.started_at, j.finished_at, j.stopped_json, j.metrics_json, j.telemetry_json, j.error
    FROM jobs j JOIN users u ON u.id = j.owner_id
    WHERE j.id < ?1 AND (+j.owner_id = ?2 OR (EXISTS (SELECT 1 FROM attempts a JOIN assignments g ON g.id = a.assignment_id
            JOIN courses c ON c.id = g.course_id
            WHERE a.job_id = j.id AND c.instructor_id = ?2)
        OR (NOT EXISTS (SELECT 1 FROM attempts b WHERE b.job_id = j.id)
            AND EXISTS (SELECT 1 FROM course_members m JOIN courses k ON k.id = m.course_id
                WHERE m.user_id = j.owner_id AND k.instructor_id = ?2
                  AND (m.enrolled_at IS NULL OR m.enrolled_at <= j.created_at)))))
    ORDER BY j.id DESC LIMIT ?3"#,
                    $before,
                    $user,
                    $limit
                );
                $then
            }
            (Visible::Teaching(_), Some(status)) => {
                let $q = sqlx::query_as!(
                    JobRow,
                    r#"SELECT j.id AS "id!", j.owner_id, u.name AS owner_name, j.target, j.configuration, j.request_json,
    j.gains_json, j.poles_json, j.duration_s, j.status AS "status: JobStatus", j.request_sha256, j.created_at,
    j.started_at, j.finished_at, j.stopped_json, j.metrics_json, j.telemetry_json, j.error
    FROM jobs j JOIN users u ON u.id = j.owner_id
    WHERE j.id < ?1 AND (+j.owner_id = ?2 OR (EXISTS (SELECT 1 FROM attempts a JOIN assignments g ON g.id = a.assignment_id
            JOIN courses c ON c.id = g.course_id
            WHERE a.job_id = j.id AND c.instructor_id = ?2)
        OR (NOT EXISTS (SELECT 1 FROM attempts b WHERE b.job_id = j.id)
            AND EXISTS (SELECT 1 FROM course_members m JOIN courses k ON k.id = m.course_id
                WHERE m.user_id = j.owner_id AND k.instructor_id = ?2
                  AND (m.enrolled_at IS NULL OR m.enrolled_at <= j.created_at)))))
    AND j.status = ?3 ORDER BY j.id DESC LIMIT ?4"#,
                    $before,
                    $user,
                    status,
                    $limit
                );
                $then
            }
        }
    };
}

/// A page of jobs, newest first: those with an id below `before` (all when
/// `None`), at most `limit`, optionally of one status.
pub async fn list(
    pool: &SqlitePool,
    visible: Visible,
    status: Option<JobStatus>,
    before: Option<i64>,
    limit: i64,
) -> ApiResult<Vec<JobRow>> {
    let user = match visible {
        Visible::All => 0,
        Visible::Own(u) | Visible::Teaching(u) => u,
    };
    let before = before.unwrap_or(i64::MAX);
    Ok(with_list_query!(
        visible,
        before,
        user,
        status,
        limit,
        |q| q.fetch_all(pool).await?
    ))
}

/// The statement of `list` for a visibility and a status filter (for the plan
/// test).
pub fn list_sql(visible: Visible, by_status: bool) -> String {
    let (before, user, limit) = (0i64, 0i64, 0i64);
    let status = by_status.then_some(JobStatus::Queued);
    with_list_query!(visible, before, user, status, limit, |q| q
        .sql()
        .to_string())
}

/// How many queued virtual jobs are older than job `id` (its place in the pool's queue).
pub async fn virtual_queued_before(pool: &SqlitePool, id: i64) -> ApiResult<i64> {
    let queued = JobStatus::Queued;
    Ok(sqlx::query_scalar!(
        r#"SELECT COUNT(*) AS "n!: i64" FROM jobs WHERE target = 'virtual' AND status = ? AND id < ?"#,
        queued,
        id
    )
    .fetch_one(pool)
    .await?)
}

/// The queued virtual jobs, oldest first.
pub async fn virtual_queued(pool: &SqlitePool) -> ApiResult<Vec<i64>> {
    let queued = JobStatus::Queued;
    Ok(sqlx::query_scalar!(
        r#"SELECT id AS "id!" FROM jobs WHERE target = 'virtual' AND status = ? ORDER BY id"#,
        queued
    )
    .fetch_all(pool)
    .await?)
}

/// Queued -> running. False if the job is no longer queued or (for a rig) another
/// job runs there: the unique index refuses it, whatever the caller believed.
pub async fn mark_running(pool: &SqlitePool, id: i64) -> ApiResult<bool> {
    let (running, now, queued) = (JobStatus::Running, db::now(), JobStatus::Queued);
    let res = sqlx::query!(
        "UPDATE jobs SET status = ?1, started_at = ?2 WHERE id = ?3 AND status = ?4",
        running,
        now,
        id,
        queued
    )
    .execute(pool)
    .await;
    match res {
        Ok(r) => Ok(r.rows_affected() == 1),
        Err(sqlx::Error::Database(e)) if e.is_unique_violation() => Ok(false),
        Err(e) => Err(e.into()),
    }
}

/// How a job ended.
#[derive(Debug)]
pub struct Outcome<'a> {
    pub status: JobStatus,
    pub stopped: Option<Stopped>,
    pub metrics: Option<RunMetrics>,
    pub telemetry: Option<serde_json::Value>,
    pub error: Option<String>,
    pub recording: Option<&'a Recording>,
}

impl Outcome<'_> {
    /// An end with nothing more to record than its status.
    pub fn new(status: JobStatus) -> Self {
        Self {
            status,
            stopped: None,
            metrics: None,
            telemetry: None,
            error: None,
            recording: None,
        }
    }
}

/// Record the end of a running (or queued, for a cancel) job and its recording, in
/// one transaction. False if the job had already ended.
pub async fn finish(pool: &SqlitePool, id: i64, out: Outcome<'_>) -> ApiResult<bool> {
    // No NaN or infinity is stored: such a run failed, and its recording is dropped.
    let mut out = out;
    if let Some(t) = out.recording.and_then(grading::bounds::first_non_finite) {
        out.status = JobStatus::Failed;
        out.error = Some(format!(
            "the run's state left the finite numbers at t = {t:.4} s; its recording is not kept"
        ));
        out.recording = None;
        out.metrics = None;
    }
    // Writing the CSV and encoding it take tens of milliseconds a minute of run:
    // on the blocking pool, not on the threads that answer requests.
    let blob = match out.recording {
        Some(rec) => {
            let rec = rec.clone();
            Some(
                tokio::task::spawn_blocking(move || compress(&rec))
                    .await
                    .map_err(ApiError::internal)??,
            )
        }
        None => None,
    };
    let js = |v: Option<String>| v;
    let stopped = js(out
        .stopped
        .map(|s| serde_json::to_string(&s))
        .transpose()
        .map_err(ApiError::internal)?);
    let metrics = js(out
        .metrics
        .map(|m| serde_json::to_string(&m))
        .transpose()
        .map_err(ApiError::internal)?);
    let telemetry = out.telemetry.map(|t| t.to_string());
    let mut tx = crate::db::begin_write(pool).await?;
    let (now, queued, running) = (db::now(), JobStatus::Queued, JobStatus::Running);
    let r = sqlx::query!(
        "UPDATE jobs SET status = ?1, finished_at = ?2, stopped_json = ?3, metrics_json = ?4, telemetry_json = ?5, error = ?6
         WHERE id = ?7 AND status IN (?8, ?9)",
        out.status,
        now,
        stopped,
        metrics,
        telemetry,
        out.error,
        id,
        queued,
        running
    )
    .execute(&mut *tx)
    .await?;
    if r.rows_affected() == 0 {
        return Ok(false);
    }
    if let (Some(rec), Some((side, csv, raw))) = (out.recording, blob) {
        let (samples, raw) = (rec.len() as i64, raw as i64);
        sqlx::query!(
            "INSERT OR REPLACE INTO recordings (job_id, sidecar_json, codec, blob, samples, raw_bytes) VALUES (?, ?, ?, ?, ?, ?)",
            id,
            side,
            CODEC,
            csv,
            samples,
            raw
        )
        .execute(&mut *tx)
        .await?;
    }
    tx.commit().await?;
    Ok(true)
}

/// (sidecar, the CSV in the stored codec, raw CSV size).
fn compress(rec: &Recording) -> ApiResult<(String, Vec<u8>, usize)> {
    let csv = rec.csv_string();
    let blob = recording_codec::encode(&csv).map_err(ApiError::internal)?;
    Ok((rec.sidecar_json(), blob, csv.len()))
}

/// The stored codec of recordings written now (migrations/0004_scale.sql).
pub const CODEC: &str = "cpr1";
/// The codec of recordings written before it: the CSV deflated.
const CODEC_DEFLATE: &str = "csv-deflate";

/// The CSV text of a stored blob.
fn blob_csv(codec: &str, blob: &[u8]) -> ApiResult<String> {
    match codec {
        CODEC => recording_codec::decode(blob).map_err(ApiError::internal),
        CODEC_DEFLATE => {
            let mut csv = String::new();
            DeflateDecoder::new(blob)
                .take(recording_codec::MAX_DECODED_BYTES as u64)
                .read_to_string(&mut csv)
                .map_err(ApiError::internal)?;
            Ok(csv)
        }
        other => Err(ApiError::internal(format!(
            "unknown recording codec `{other}`"
        ))),
    }
}

/// A job's recording as stored: (sidecar JSON, CSV text).
pub async fn recording_texts(pool: &SqlitePool, id: i64) -> ApiResult<Option<(String, String)>> {
    let row = sqlx::query!(
        "SELECT sidecar_json, codec, blob FROM recordings WHERE job_id = ?",
        id
    )
    .fetch_optional(pool)
    .await?;
    row.map(|r| Ok((r.sidecar_json, blob_csv(&r.codec, &r.blob)?)))
        .transpose()
}

/// A job's recording's sidecar (`recording.json`), without reading its samples.
pub async fn recording_sidecar(pool: &SqlitePool, id: i64) -> ApiResult<Option<String>> {
    Ok(
        sqlx::query_scalar!("SELECT sidecar_json FROM recordings WHERE job_id = ?", id)
            .fetch_optional(pool)
            .await?,
    )
}

/// Rewrite recordings stored before the column codec into it, `batch` rows per
/// transaction, until none is left; returns how many were rewritten. Idempotent
/// (a row is rewritten once, whatever stops the server in between) and safe while
/// the server runs: readers take either codec.
pub async fn migrate_recordings(pool: &SqlitePool, batch: i64) -> ApiResult<u64> {
    let mut done = 0u64;
    loop {
        let rows: Vec<(i64, Vec<u8>)> = sqlx::query!(
            r#"SELECT job_id AS "job_id!", blob FROM recordings WHERE codec = ? LIMIT ?"#,
            CODEC_DEFLATE,
            batch
        )
        .fetch_all(pool)
        .await?
        .into_iter()
        .map(|r| (r.job_id, r.blob))
        .collect();
        if rows.is_empty() {
            return Ok(done);
        }
        let encoded = tokio::task::spawn_blocking(move || {
            rows.into_iter()
                .map(|(id, blob)| {
                    let csv = blob_csv(CODEC_DEFLATE, &blob)?;
                    let enc = recording_codec::encode(&csv).map_err(ApiError::internal)?;
                    Ok((id, enc))
                })
                .collect::<ApiResult<Vec<_>>>()
        })
        .await
        .map_err(ApiError::internal)??;
        let mut tx = crate::db::begin_write(pool).await?;
        for (id, blob) in encoded {
            sqlx::query!(
                "UPDATE recordings SET blob = ?, codec = ? WHERE job_id = ? AND codec = ?",
                blob,
                CODEC,
                id,
                CODEC_DEFLATE
            )
            .execute(&mut *tx)
            .await?;
            done += 1;
        }
        tx.commit().await?;
    }
}

/// A job's recording, parsed.
pub async fn recording(pool: &SqlitePool, id: i64) -> ApiResult<Option<Recording>> {
    match recording_texts(pool, id).await? {
        Some((side, csv)) => Recording::from_reader(&side, csv.as_bytes(), &format!("job {id}"))
            .map(Some)
            .map_err(ApiError::internal),
        None => Ok(None),
    }
}

/// At start: whatever was running when the server stopped did not finish.
pub async fn interrupt_running(pool: &SqlitePool) -> ApiResult<u64> {
    let (interrupted, now, running) = (JobStatus::Interrupted, db::now(), JobStatus::Running);
    Ok(sqlx::query!(
        "UPDATE jobs SET status = ?1, finished_at = ?2, error = 'the server stopped during the run'
         WHERE status = ?3",
        interrupted,
        now,
        running
    )
    .execute(pool)
    .await?
    .rows_affected())
}

// The scale benchmark's semester (`cartpole-lab bench scale`): rows copied from
// one template job in bulk, with ids from `base + 1`.

/// The largest job id (0 when there is none).
pub async fn max_id(pool: &SqlitePool) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar!(r#"SELECT COALESCE(MAX(id), 0) AS "n!: i64" FROM jobs"#)
        .fetch_one(pool)
        .await
}

/// `m` copies of job `template`, ids `base + i` (i = 1..m), owned in turn by the
/// `owners` users whose ids follow `first_owner`.
pub async fn copy_jobs(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    template: i64,
    m: i64,
    base: i64,
    (first_owner, owners): (i64, i64),
) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < ?1)
         INSERT INTO jobs (id, owner_id, target, configuration, request_json, gains_json, poles_json,
            duration_s, status, idempotency_key, request_sha256, created_at, started_at, finished_at,
            stopped_json, metrics_json, telemetry_json, error)
         SELECT ?2 + i, ?3 + (i - 1) % ?4, t.target, t.configuration, t.request_json, t.gains_json,
            t.poles_json, t.duration_s, t.status, NULL, t.request_sha256, t.created_at, t.started_at,
            t.finished_at, t.stopped_json, t.metrics_json, t.telemetry_json, t.error
         FROM n, jobs t WHERE t.id = ?5 ORDER BY i",
        m,
        base,
        first_owner,
        owners,
        template
    )
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// `count` copies of job `template`'s recording, for jobs `base + i` (i = 1..count).
pub async fn copy_recordings(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    template: i64,
    count: i64,
    base: i64,
) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < ?1)
         INSERT INTO recordings (job_id, sidecar_json, blob, samples, raw_bytes, codec)
         SELECT ?2 + i, r.sidecar_json, r.blob, r.samples, r.raw_bytes, r.codec
         FROM n, recordings r WHERE r.job_id = ?3 ORDER BY i",
        count,
        base,
        template
    )
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// The stored size (bytes) of job `id`'s recording.
pub async fn recording_stored_bytes(pool: &SqlitePool, id: i64) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar!(
        r#"SELECT LENGTH(blob) AS "n!: i64" FROM recordings WHERE job_id = ?"#,
        id
    )
    .fetch_one(pool)
    .await
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whitespace-normalised SQL.
    fn words(sql: &str) -> String {
        sql.split_whitespace().collect::<Vec<_>>().join(" ")
    }

    #[test]
    fn the_instructors_checked_list_holds_the_access_rule() {
        let rule = words(&crate::lab::courses::instructor_sees_job("?2"));
        for by_status in [false, true] {
            let sql = words(&list_sql(Visible::Teaching(1), by_status));
            assert!(sql.contains(&rule), "{sql}\nlacks\n{rule}");
        }
    }
}
