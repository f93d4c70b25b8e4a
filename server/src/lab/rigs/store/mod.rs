//! The rigs' tables: every query on `rigs` here, the jobs of a rig's queue in
//! `queue`, `slots` in `slots`, `rig_tokens` in `tokens`.

pub mod queue;
pub mod slots;
pub mod tokens;

use crate::lab::error::ApiResult;
use crate::lab::job_status::JobStatus;
use sqlx::SqlitePool;

/// Where the rig `name` was last attached (`local` or `agent`), if it is known.
pub async fn attached(pool: &SqlitePool, name: &str) -> ApiResult<Option<String>> {
    Ok(
        sqlx::query_scalar!("SELECT attached FROM rigs WHERE name = ?", name)
            .fetch_optional(pool)
            .await?,
    )
}

/// The model an agent declared for rig `name` (and its backend and device).
pub async fn set_declared(
    db: &SqlitePool,
    name: &str,
    params_json: &str,
    backend: &str,
    device: Option<&str>,
) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "UPDATE rigs SET params_json = ?, backend = ?, device = ? WHERE name = ?",
        params_json,
        backend,
        device,
        name
    )
    .execute(db)
    .await?;
    Ok(())
}

pub async fn set_status(db: &SqlitePool, name: &str, status: &str) -> Result<(), sqlx::Error> {
    sqlx::query!("UPDATE rigs SET status = ? WHERE name = ?", status, name)
        .execute(db)
        .await?;
    Ok(())
}

/// The model stored for rig `name` (as JSON), if it has a row.
pub async fn params_json(db: &SqlitePool, name: &str) -> Result<Option<String>, sqlx::Error> {
    sqlx::query_scalar!("SELECT params_json FROM rigs WHERE name = ?", name)
        .fetch_optional(db)
        .await
}

/// A rig's row as registered at start (or when its agent's token appears).
pub struct NewRig<'a> {
    pub name: &'a str,
    pub backend: &'a str,
    pub device: Option<&'a str>,
    pub params_file: Option<&'a str>,
    pub params_json: &'a str,
    pub status: &'a str,
    pub attached: &'a str,
}

/// Insert a rig's row or update every column but `open_queue` (kept across restarts).
pub async fn upsert(db: &SqlitePool, r: &NewRig<'_>) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "INSERT INTO rigs (name, backend, device, params_file, params_json, status, attached) VALUES (?, ?, ?, ?, ?, ?, ?)
         ON CONFLICT(name) DO UPDATE SET backend = excluded.backend, device = excluded.device,
            params_file = excluded.params_file, params_json = excluded.params_json, status = excluded.status,
            attached = excluded.attached",
        r.name,
        r.backend,
        r.device,
        r.params_file,
        r.params_json,
        r.status,
        r.attached
    )
    .execute(db)
    .await?;
    Ok(())
}

/// A rig's row as the API shows it.
pub struct RigRow {
    pub name: String,
    pub backend: String,
    pub device: Option<String>,
    pub params_file: Option<String>,
    pub status: String,
    pub open_queue: bool,
    pub attached: String,
}

pub async fn row(db: &SqlitePool, name: &str) -> Result<Option<RigRow>, sqlx::Error> {
    sqlx::query_as!(
        RigRow,
        r#"SELECT name AS "name!", backend, device, params_file, status,
            open_queue AS "open_queue: bool", attached FROM rigs WHERE name = ?"#,
        name
    )
    .fetch_optional(db)
    .await
}

/// The job running on rig `name`, if any.
pub async fn running_job(db: &SqlitePool, name: &str) -> Result<Option<i64>, sqlx::Error> {
    let running = JobStatus::Running;
    sqlx::query_scalar!(
        r#"SELECT id AS "id!" FROM jobs WHERE target = ? AND status = ?"#,
        name,
        running
    )
    .fetch_optional(db)
    .await
}

/// Whether rig `name`'s queue is open to everyone (`None`: no such rig).
pub async fn open_queue(db: &SqlitePool, name: &str) -> Result<Option<bool>, sqlx::Error> {
    sqlx::query_scalar!(
        r#"SELECT open_queue AS "open_queue: bool" FROM rigs WHERE name = ?"#,
        name
    )
    .fetch_optional(db)
    .await
}

pub async fn set_open_queue(db: &SqlitePool, name: &str, open: bool) -> Result<(), sqlx::Error> {
    sqlx::query!("UPDATE rigs SET open_queue = ? WHERE name = ?", open, name)
        .execute(db)
        .await?;
    Ok(())
}
