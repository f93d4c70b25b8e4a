//! Credentials: browser sessions and bearer API tokens. Only the SHA-256 of a
//! secret is stored, so a leaked database holds no usable credential. Both kinds
//! expire; a token's owner (or an admin) may revoke it, and its last use is kept to
//! the minute (a write per request would serialise every request on SQLite).

use super::store;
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
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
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
    let id = store::insert_credential(
        db,
        user_id,
        kind.as_str(),
        &sha256_hex(&secret),
        label,
        Some(&expires),
    )
    .await?;
    Ok((id, secret))
}

/// The live (unexpired) credential holding `secret`; records its use.
pub async fn lookup(db: &SqlitePool, secret: &str) -> Result<Option<Found>, sqlx::Error> {
    let now = OffsetDateTime::now_utc();
    let Some(row) = store::live_credential(db, &sha256_hex(secret), &db::fmt_time(now)).await?
    else {
        return Ok(None);
    };
    let stale = db::fmt_time(now - LAST_USED_RESOLUTION);
    if row.last_used_at.is_none_or(|t| t < stale) {
        store::set_credential_used(db, row.id, &db::fmt_time(now)).await?;
    }
    let kind = if row.kind == "token" {
        Kind::Token
    } else {
        Kind::Session
    };
    Ok(Some(Found {
        credential_id: row.id,
        kind,
        user_id: row.user_id,
        name: row.name,
        role: row.role,
    }))
}

/// The live tokens of `user_id`, oldest first.
pub async fn list(db: &SqlitePool, user_id: i64) -> Result<Vec<TokenInfo>, sqlx::Error> {
    store::live_tokens(db, user_id, &db::now()).await
}

/// How many live tokens `user_id` holds.
pub async fn count_live(db: &SqlitePool, user_id: i64) -> Result<i64, sqlx::Error> {
    store::count_live_tokens(db, user_id, &db::now()).await
}

/// Revoke token `id` if `owner` holds it (any owner when `None`); true if it did.
pub async fn revoke(db: &SqlitePool, id: i64, owner: Option<i64>) -> Result<bool, sqlx::Error> {
    Ok(store::delete_token(db, id, owner).await? > 0)
}

/// End the credential holding `secret` (a logout), whatever its kind.
pub async fn revoke_secret(db: &SqlitePool, secret: &str) -> Result<(), sqlx::Error> {
    store::delete_credential_by_secret(db, &sha256_hex(secret)).await
}

/// Delete the expired sessions and tokens; returns how many.
pub async fn purge_expired(db: &SqlitePool) -> Result<u64, sqlx::Error> {
    store::delete_expired_credentials(db, &db::now()).await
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
