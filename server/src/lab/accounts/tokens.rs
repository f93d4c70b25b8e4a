//! Credentials: browser sessions and bearer API tokens. Only the SHA-256 of a
//! secret is stored, so a leaked database holds no usable credential. Both kinds
//! expire; a token's owner (or an admin) may revoke it, and its last use is kept to
//! the minute (a write per request would serialise every request on SQLite).

use crate::db;
use base64::Engine;
use rand::RngCore;
use serde::Serialize;
use sha2::{Digest, Sha256};
use sqlx::SqlitePool;
use time::{Duration, OffsetDateTime};

/// A session or an API token.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Session,
    Token,
}

impl Kind {
    pub fn as_str(self) -> &'static str {
        match self {
            Kind::Session => "session",
            Kind::Token => "token",
        }
    }
}

/// Live API tokens one user may hold (their list stays one short page).
pub const MAX_TOKENS_PER_USER: i64 = 100;

/// How stale `last_used_at` may get before a request rewrites it.
pub const LAST_USED_RESOLUTION: Duration = Duration::minutes(1);

/// Token lifetimes (from `serve --token-days`, `--token-max-days`).
#[derive(Debug, Clone, Copy)]
pub struct TokenPolicy {
    /// Lifetime of a token that asks for none.
    pub default_days: i64,
    /// Longest lifetime a token may ask for.
    pub max_days: i64,
}

impl Default for TokenPolicy {
    fn default() -> Self {
        Self {
            default_days: 90,
            max_days: 365,
        }
    }
}

/// A credential found by its secret.
#[derive(Debug, Clone)]
pub struct Found {
    pub credential_id: i64,
    pub kind: Kind,
    pub user_id: i64,
    pub name: String,
    pub role: String,
}

/// A token as its owner sees it (never its secret).
#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct TokenInfo {
    pub id: i64,
    pub label: Option<String>,
    pub created_at: String,
    pub expires_at: Option<String>,
    pub last_used_at: Option<String>,
}

pub fn sha256_hex(s: &str) -> String {
    hex::encode(Sha256::digest(s.as_bytes()))
}

/// A fresh random secret (256 bits, URL-safe).
fn new_secret(prefix: &str) -> String {
    let mut b = [0u8; 32];
    rand::thread_rng().fill_bytes(&mut b);
    format!(
        "{prefix}{}",
        base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(b)
    )
}

/// Store a new credential of `user_id` that lasts `lifetime`; returns (id, secret).
pub async fn issue(
    db: &SqlitePool,
    user_id: i64,
    kind: Kind,
    label: Option<&str>,
    lifetime: Duration,
) -> Result<(i64, String), sqlx::Error> {
    let secret = new_secret(if kind == Kind::Token { "cpl_" } else { "" });
    let expires = db::fmt_time(OffsetDateTime::now_utc() + lifetime);
    let id = sqlx::query(
        "INSERT INTO credentials (user_id, kind, secret_sha256, label, created_at, expires_at)
         VALUES (?, ?, ?, ?, ?, ?)",
    )
    .bind(user_id)
    .bind(kind.as_str())
    .bind(sha256_hex(&secret))
    .bind(label)
    .bind(db::now())
    .bind(expires)
    .execute(db)
    .await?
    .last_insert_rowid();
    Ok((id, secret))
}

/// The live (unexpired) credential holding `secret`; records its use.
pub async fn lookup(db: &SqlitePool, secret: &str) -> Result<Option<Found>, sqlx::Error> {
    let now = OffsetDateTime::now_utc();
    let row: Option<(i64, String, Option<String>, i64, String, String)> = sqlx::query_as(
        "SELECT c.id, c.kind, c.last_used_at, u.id, u.name, u.role
         FROM credentials c JOIN users u ON u.id = c.user_id
         WHERE c.secret_sha256 = ? AND (c.expires_at IS NULL OR c.expires_at > ?)",
    )
    .bind(sha256_hex(secret))
    .bind(db::fmt_time(now))
    .fetch_optional(db)
    .await?;
    let Some((cid, kind, last_used, user_id, name, role)) = row else {
        return Ok(None);
    };
    let stale = db::fmt_time(now - LAST_USED_RESOLUTION);
    if last_used.is_none_or(|t| t < stale) {
        sqlx::query("UPDATE credentials SET last_used_at = ? WHERE id = ?")
            .bind(db::fmt_time(now))
            .bind(cid)
            .execute(db)
            .await?;
    }
    let kind = if kind == "token" {
        Kind::Token
    } else {
        Kind::Session
    };
    Ok(Some(Found {
        credential_id: cid,
        kind,
        user_id,
        name,
        role,
    }))
}

/// The live tokens of `user_id`, oldest first.
pub async fn list(db: &SqlitePool, user_id: i64) -> Result<Vec<TokenInfo>, sqlx::Error> {
    sqlx::query_as(
        "SELECT id, label, created_at, expires_at, last_used_at FROM credentials
         WHERE user_id = ? AND kind = 'token' AND (expires_at IS NULL OR expires_at > ?)
         ORDER BY id",
    )
    .bind(user_id)
    .bind(db::now())
    .fetch_all(db)
    .await
}

/// How many live tokens `user_id` holds.
pub async fn count_live(db: &SqlitePool, user_id: i64) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar(
        "SELECT COUNT(*) FROM credentials
         WHERE user_id = ? AND kind = 'token' AND (expires_at IS NULL OR expires_at > ?)",
    )
    .bind(user_id)
    .bind(db::now())
    .fetch_one(db)
    .await
}

/// Revoke token `id` if `owner` holds it (any owner when `None`); true if it did.
pub async fn revoke(db: &SqlitePool, id: i64, owner: Option<i64>) -> Result<bool, sqlx::Error> {
    let n = sqlx::query(
        "DELETE FROM credentials WHERE id = ?1 AND kind = 'token' AND (?2 IS NULL OR user_id = ?2)",
    )
    .bind(id)
    .bind(owner)
    .execute(db)
    .await?
    .rows_affected();
    Ok(n > 0)
}

/// End the credential holding `secret` (a logout), whatever its kind.
pub async fn revoke_secret(db: &SqlitePool, secret: &str) -> Result<(), sqlx::Error> {
    sqlx::query("DELETE FROM credentials WHERE secret_sha256 = ?")
        .bind(sha256_hex(secret))
        .execute(db)
        .await?;
    Ok(())
}

/// Delete the expired sessions and tokens; returns how many.
pub async fn purge_expired(db: &SqlitePool) -> Result<u64, sqlx::Error> {
    Ok(
        sqlx::query("DELETE FROM credentials WHERE expires_at IS NOT NULL AND expires_at <= ?")
            .bind(db::now())
            .execute(db)
            .await?
            .rows_affected(),
    )
}

/// Purge expired credentials now and then every `every`, for as long as the
/// runtime lives.
pub fn spawn_purger(db: SqlitePool, every: std::time::Duration) {
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(every);
        loop {
            tick.tick().await;
            match purge_expired(&db).await {
                Ok(0) => {}
                Ok(n) => tracing::info!("removed {n} expired session(s) and token(s)"),
                Err(e) => tracing::warn!("purging expired credentials: {e}"),
            }
        }
    });
}
