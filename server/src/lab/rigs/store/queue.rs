//! A rig's queue as the `jobs` and `slots` tables hold it: its queued jobs, when
//! each owner last started on it, its running job's times, the slot in effect.

use crate::lab::job_status::JobStatus;
use crate::lab::rigs::queue::QueuedJob;
use sqlx::SqlitePool;

/// The rig's queued jobs, by id.
pub async fn queued(pool: &SqlitePool, rig: &str) -> Result<Vec<QueuedJob>, sqlx::Error> {
    let queued = JobStatus::Queued;
    sqlx::query_as!(
        QueuedJob,
        r#"SELECT id AS "id!", owner_id, duration_s FROM jobs
           WHERE target = ? AND status = ? ORDER BY id"#,
        rig,
        queued
    )
    .fetch_all(pool)
    .await
}

/// Each owner's last start on the rig: (owner, time).
pub async fn last_starts(pool: &SqlitePool, rig: &str) -> Result<Vec<(i64, String)>, sqlx::Error> {
    let rows = sqlx::query!(
        r#"SELECT owner_id, MAX(started_at) AS "last: String" FROM jobs
           WHERE target = ? AND started_at IS NOT NULL GROUP BY owner_id"#,
        rig
    )
    .fetch_all(pool)
    .await?;
    Ok(rows
        .into_iter()
        .filter_map(|r| Some((r.owner_id, r.last?)))
        .collect())
}

/// The running job's start (if it has one) and duration.
pub async fn running_times(
    pool: &SqlitePool,
    rig: &str,
) -> Result<Option<(Option<String>, f64)>, sqlx::Error> {
    let running = JobStatus::Running;
    let row = sqlx::query!(
        "SELECT started_at, duration_s FROM jobs WHERE target = ? AND status = ?",
        rig,
        running
    )
    .fetch_optional(pool)
    .await?;
    Ok(row.map(|r| (r.started_at, r.duration_s)))
}

pub async fn queued_count(pool: &SqlitePool, rig: &str) -> Result<i64, sqlx::Error> {
    let queued = JobStatus::Queued;
    sqlx::query_scalar!(
        r#"SELECT COUNT(*) AS "n!: i64" FROM jobs WHERE target = ? AND status = ?"#,
        rig,
        queued
    )
    .fetch_one(pool)
    .await
}

/// The holder of a booked slot in effect on the rig at `now`, if any.
pub async fn slot_holder(
    pool: &SqlitePool,
    rig: &str,
    now: &str,
) -> Result<Option<i64>, sqlx::Error> {
    Ok(sqlx::query_scalar!(
        r#"SELECT booked_by AS "booked_by?" FROM slots
           WHERE rig = ?1 AND start_at <= ?2 AND end_at > ?2 AND booked_by IS NOT NULL LIMIT 1"#,
        rig,
        now
    )
    .fetch_optional(pool)
    .await?
    .flatten())
}
