//! Jobs in the database: insert (committed before the id is returned, the per-student
//! queued limit checked in the same statement), state changes, and recordings stored
//! compactly: the interchange CSV deflated, not one row per sample.

use super::design::Designed;
use super::metrics::Metrics;
use super::submission::Submission;
use crate::db;
use crate::error::{ApiError, ApiResult};
use flate2::read::DeflateDecoder;
use flate2::write::DeflateEncoder;
use flate2::Compression;
use rt_loop::recording::Recording;
use serde::{Deserialize, Serialize};
use sqlx::SqlitePool;
use std::io::{Read, Write};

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
    pub status: String,
    pub request_sha256: String,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    pub stopped_json: Option<String>,
    pub metrics_json: Option<String>,
    pub telemetry_json: Option<String>,
    pub error: Option<String>,
}

const SELECT: &str = "SELECT j.id, j.owner_id, u.name AS owner_name, j.target, j.configuration, j.request_json,
    j.gains_json, j.poles_json, j.duration_s, j.status, j.request_sha256, j.created_at, j.started_at,
    j.finished_at, j.stopped_json, j.metrics_json, j.telemetry_json, j.error
    FROM jobs j JOIN users u ON u.id = j.owner_id";

/// Where a run stopped early, and why.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Stopped {
    pub t: f64,
    /// `soft_limit`, `pendulum_fell`, `diverged` (simulator), or the loop's
    /// supervisor's reason (`force_limit`, `max_run_time`, ...).
    pub reason: String,
}

impl Stopped {
    /// From a simulator's or a supervisor's stop reason (their snake_case name).
    pub fn new(t: f64, reason: &impl Serialize) -> Self {
        let reason = match serde_json::to_value(reason) {
            Ok(serde_json::Value::String(s)) => s,
            Ok(other) => other.to_string(),
            Err(_) => "unknown".into(),
        };
        Self { t, reason }
    }
}

impl JobRow {
    pub fn gains(&self) -> ApiResult<[f64; 5]> {
        serde_json::from_str(&self.gains_json).map_err(ApiError::internal)
    }

    pub fn request(&self) -> ApiResult<serde_json::Value> {
        serde_json::from_str(&self.request_json).map_err(ApiError::internal)
    }

    pub fn is_terminal(&self) -> bool {
        is_terminal(&self.status)
    }
}

pub fn is_terminal(status: &str) -> bool {
    matches!(status, "done" | "failed" | "cancelled" | "interrupted")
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
    let hash = crate::auth::sha256_hex(&request);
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
    let res = sqlx::query(
        "INSERT INTO jobs (owner_id, target, configuration, request_json, gains_json, poles_json, duration_s,
            status, idempotency_key, request_sha256, created_at)
         SELECT ?1, ?2, ?3, ?4, ?5, ?6, ?7, 'queued', ?8, ?9, ?10
         WHERE (SELECT COUNT(*) FROM jobs WHERE owner_id = ?1 AND target = ?2 AND status = 'queued') < ?11",
    )
    .bind(owner)
    .bind(sub.target.name())
    .bind(sub.configuration.name())
    .bind(&request)
    .bind(gains)
    .bind(poles)
    .bind(sub.duration_s)
    .bind(idempotency_key)
    .bind(&hash)
    .bind(db::now())
    .bind(queued_limit)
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
    let row: Option<(i64, String)> = sqlx::query_as(
        "SELECT id, request_sha256 FROM jobs WHERE owner_id = ? AND idempotency_key = ?",
    )
    .bind(owner)
    .bind(key)
    .fetch_optional(pool)
    .await?;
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
    Ok(sqlx::query_as(&format!("{SELECT} WHERE j.id = ?"))
        .bind(id)
        .fetch_optional(pool)
        .await?)
}

/// Jobs by a filter clause over `j` (e.g. "j.owner_id = ?"), newest first.
pub async fn list(
    pool: &SqlitePool,
    visible_to: Option<i64>,
    status: Option<&str>,
    limit: i64,
) -> ApiResult<Vec<JobRow>> {
    let sql = format!(
        "{SELECT} WHERE (?1 IS NULL OR j.owner_id = ?1 OR {})
          AND (?2 IS NULL OR j.status = ?2) ORDER BY j.id DESC LIMIT ?3",
        crate::courses::INSTRUCTOR_SEES_JOB
    );
    Ok(sqlx::query_as(&sql)
        .bind(visible_to)
        .bind(status)
        .bind(limit)
        .fetch_all(pool)
        .await?)
}

/// Queued -> running. False if the job is no longer queued or (for a rig) another
/// job runs there: the unique index refuses it, whatever the caller believed.
pub async fn mark_running(pool: &SqlitePool, id: i64) -> ApiResult<bool> {
    let res = sqlx::query(
        "UPDATE jobs SET status = 'running', started_at = ? WHERE id = ? AND status = 'queued'",
    )
    .bind(db::now())
    .bind(id)
    .execute(pool)
    .await;
    match res {
        Ok(r) => Ok(r.rows_affected() == 1),
        Err(sqlx::Error::Database(e)) if e.is_unique_violation() => Ok(false),
        Err(e) => Err(e.into()),
    }
}

/// How a job ended.
#[derive(Debug, Default)]
pub struct Outcome<'a> {
    pub status: &'static str,
    pub stopped: Option<Stopped>,
    pub metrics: Option<Metrics>,
    pub telemetry: Option<serde_json::Value>,
    pub error: Option<String>,
    pub recording: Option<&'a Recording>,
}

/// Record the end of a running (or queued, for a cancel) job and its recording, in
/// one transaction. False if the job had already ended.
pub async fn finish(pool: &SqlitePool, id: i64, out: Outcome<'_>) -> ApiResult<bool> {
    // No NaN or infinity is stored: such a run failed, and its recording is dropped.
    let mut out = out;
    if let Some(t) = out.recording.and_then(crate::bounds::first_non_finite) {
        out.status = "failed";
        out.error = Some(format!(
            "the run's state left the finite numbers at t = {t:.4} s; its recording is not kept"
        ));
        out.recording = None;
    }
    let blob = out.recording.map(compress).transpose()?;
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
    let mut tx = pool.begin().await?;
    let r = sqlx::query(
        "UPDATE jobs SET status = ?, finished_at = ?, stopped_json = ?, metrics_json = ?, telemetry_json = ?, error = ?
         WHERE id = ? AND status IN ('queued', 'running')",
    )
    .bind(out.status)
    .bind(db::now())
    .bind(stopped)
    .bind(metrics)
    .bind(telemetry)
    .bind(out.error)
    .bind(id)
    .execute(&mut *tx)
    .await?;
    if r.rows_affected() == 0 {
        return Ok(false);
    }
    if let (Some(rec), Some((side, csv, raw))) = (out.recording, blob) {
        sqlx::query(
            "INSERT OR REPLACE INTO recordings (job_id, sidecar_json, csv_deflate, samples, raw_bytes) VALUES (?, ?, ?, ?, ?)",
        )
        .bind(id)
        .bind(side)
        .bind(csv)
        .bind(rec.len() as i64)
        .bind(raw as i64)
        .execute(&mut *tx)
        .await?;
    }
    tx.commit().await?;
    Ok(true)
}

/// (sidecar, deflated CSV, raw CSV size).
fn compress(rec: &Recording) -> ApiResult<(String, Vec<u8>, usize)> {
    let csv = rec.csv_string();
    let mut enc = DeflateEncoder::new(Vec::with_capacity(csv.len() / 4), Compression::default());
    enc.write_all(csv.as_bytes()).map_err(ApiError::internal)?;
    let blob = enc.finish().map_err(ApiError::internal)?;
    Ok((rec.sidecar_json(), blob, csv.len()))
}

/// A job's recording as stored: (sidecar JSON, CSV text).
pub async fn recording_texts(pool: &SqlitePool, id: i64) -> ApiResult<Option<(String, String)>> {
    let row: Option<(String, Vec<u8>)> =
        sqlx::query_as("SELECT sidecar_json, csv_deflate FROM recordings WHERE job_id = ?")
            .bind(id)
            .fetch_optional(pool)
            .await?;
    row.map(|(side, blob)| {
        let mut csv = String::new();
        DeflateDecoder::new(blob.as_slice())
            .read_to_string(&mut csv)
            .map_err(ApiError::internal)?;
        Ok((side, csv))
    })
    .transpose()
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
    Ok(sqlx::query(
        "UPDATE jobs SET status = 'interrupted', finished_at = ?, error = 'the server stopped during the run'
         WHERE status = 'running'",
    )
    .bind(db::now())
    .execute(pool)
    .await?
    .rows_affected())
}
