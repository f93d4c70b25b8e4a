//! Rig tokens: each lets one rig agent serve one named rig, and nothing else (they
//! live in their own table, which no user check reads). Only the SHA-256 of the
//! secret is stored; a revoked token stays listed with its revocation time.

use super::store::tokens as store;
use crate::db;
use crate::lab::error::{ApiError, ApiResult};
use base64::Engine;
use rand::RngCore;
use serde::Serialize;
use sha2::{Digest, Sha256};
use sqlx::SqlitePool;

/// The prefix of every rig token (a user's token starts `cpl_`).
pub const PREFIX: &str = "cpr_";
/// Longest bearer secret looked up (a token is 47 characters).
const MAX_SECRET: usize = 128;

/// A rig token as admins see it (never its secret).
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct RigToken {
    pub id: i64,
    pub rig: String,
    pub created_at: String,
    pub last_used_at: Option<String>,
    pub revoked_at: Option<String>,
}

fn sha256_hex(s: &str) -> String {
    hex::encode(Sha256::digest(s.as_bytes()))
}

/// Store a new token for `rig`: (row id, secret). The secret is shown once.
pub async fn issue(db: &SqlitePool, rig: &str) -> ApiResult<(i64, String)> {
    crate::lab::accounts::users::validate_name("name", rig)?;
    if rig == "virtual" {
        return Err(ApiError::validation(
            "name",
            "`virtual` is the simulator's target",
        ));
    }
    let mut b = [0u8; 32];
    rand::thread_rng().fill_bytes(&mut b);
    let secret = format!(
        "{PREFIX}{}",
        base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(b)
    );
    let id = store::insert(db, rig, &sha256_hex(&secret), &db::now()).await?;
    Ok((id, secret))
}

/// The live token with this secret: (token id, rig name); its last use is noted.
pub async fn authenticate(db: &SqlitePool, secret: &str) -> ApiResult<Option<(i64, String)>> {
    if secret.len() > MAX_SECRET || !secret.starts_with(PREFIX) {
        return Ok(None);
    }
    let row = store::live_by_secret(db, &sha256_hex(secret)).await?;
    if let Some((id, _)) = &row {
        store::set_used(db, *id, &db::now()).await?;
    }
    Ok(row)
}

/// Whether token `id` is still live (checked on every heartbeat of its link).
pub async fn is_live(db: &SqlitePool, id: i64) -> ApiResult<bool> {
    Ok(store::is_live(db, id).await?)
}

/// Every token, newest first.
pub async fn list(db: &SqlitePool) -> ApiResult<Vec<RigToken>> {
    Ok(store::newest(db).await?)
}

/// Revoke token `id` (again is fine); the token as it now is.
pub async fn revoke(db: &SqlitePool, id: i64) -> ApiResult<RigToken> {
    store::revoke(db, id, &db::now()).await?;
    list(db)
        .await?
        .into_iter()
        .find(|t| t.id == id)
        .ok_or_else(|| ApiError::not_found("rig token"))
}

/// The names of the rigs that have a live token (served by agents).
pub async fn rigs_with_tokens(db: &SqlitePool) -> ApiResult<Vec<String>> {
    Ok(store::rigs_with_live_tokens(db).await?)
}
