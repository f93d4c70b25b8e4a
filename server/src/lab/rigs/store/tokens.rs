//! The `rig_tokens` table (the secrets' hashes only).

use crate::lab::rigs::tokens::RigToken;
use sqlx::SqlitePool;

/// Store a token of `rig`; its id.
pub async fn insert(
    db: &SqlitePool,
    rig: &str,
    secret_sha256: &str,
    now: &str,
) -> Result<i64, sqlx::Error> {
    Ok(sqlx::query!(
        "INSERT INTO rig_tokens (rig, secret_sha256, created_at) VALUES (?, ?, ?)",
        rig,
        secret_sha256,
        now
    )
    .execute(db)
    .await?
    .last_insert_rowid())
}

/// The unrevoked token whose secret hashes to `secret_sha256`: (id, rig).
pub async fn live_by_secret(
    db: &SqlitePool,
    secret_sha256: &str,
) -> Result<Option<(i64, String)>, sqlx::Error> {
    let row = sqlx::query!(
        r#"SELECT id AS "id!", rig FROM rig_tokens WHERE secret_sha256 = ? AND revoked_at IS NULL"#,
        secret_sha256
    )
    .fetch_optional(db)
    .await?;
    Ok(row.map(|r| (r.id, r.rig)))
}

pub async fn set_used(db: &SqlitePool, id: i64, now: &str) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "UPDATE rig_tokens SET last_used_at = ? WHERE id = ?",
        now,
        id
    )
    .execute(db)
    .await?;
    Ok(())
}

/// Whether token `id` exists unrevoked.
pub async fn is_live(db: &SqlitePool, id: i64) -> Result<bool, sqlx::Error> {
    let n = sqlx::query_scalar!(
        r#"SELECT COUNT(*) AS "n!: i64" FROM rig_tokens WHERE id = ? AND revoked_at IS NULL"#,
        id
    )
    .fetch_one(db)
    .await?;
    Ok(n > 0)
}

/// The newest 1000 tokens, newest first.
pub async fn newest(db: &SqlitePool) -> Result<Vec<RigToken>, sqlx::Error> {
    sqlx::query_as!(
        RigToken,
        r#"SELECT id AS "id!", rig, created_at, last_used_at, revoked_at FROM rig_tokens
           ORDER BY id DESC LIMIT 1000"#
    )
    .fetch_all(db)
    .await
}

/// Revoke token `id` at `now` unless it is already.
pub async fn revoke(db: &SqlitePool, id: i64, now: &str) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "UPDATE rig_tokens SET revoked_at = ? WHERE id = ? AND revoked_at IS NULL",
        now,
        id
    )
    .execute(db)
    .await?;
    Ok(())
}

/// The rigs with an unrevoked token, by name.
pub async fn rigs_with_live_tokens(db: &SqlitePool) -> Result<Vec<String>, sqlx::Error> {
    sqlx::query_scalar!("SELECT DISTINCT rig FROM rig_tokens WHERE revoked_at IS NULL ORDER BY rig")
        .fetch_all(db)
        .await
}
