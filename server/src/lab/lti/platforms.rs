//! The registry of LMS platforms: an admin registers each with its issuer, the
//! client id it gave the lab, its deployment ids and its three URLs (the CLI's
//! `lti add-platform`, or `POST /api/lti/platforms`).

use super::check_url;
use crate::db;
use crate::lab::error::{ApiError, ApiResult};
use serde::{Deserialize, Serialize};
use sqlx::SqlitePool;

/// Most deployments one registration names.
pub const MAX_DEPLOYMENTS: usize = 100;

/// A registration as given.
#[derive(Debug, Clone, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewPlatform {
    /// The platform's issuer (`iss` of its id_tokens), e.g. `https://moodle.example.edu`.
    pub issuer: String,
    /// The client id the platform assigned to the lab (the `aud` of its id_tokens).
    pub client_id: String,
    /// The deployment ids of the lab in this platform (at least one).
    pub deployment_ids: Vec<String>,
    /// The platform's OIDC authorisation endpoint ("authentication request URL").
    pub auth_url: String,
    /// The platform's OAuth 2 token endpoint (for AGS and NRPS).
    pub token_url: String,
    /// The platform's public key set (JWKS) URL.
    pub jwks_url: String,
}

/// A registered platform.
#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Platform {
    pub id: i64,
    pub issuer: String,
    pub client_id: String,
    pub auth_url: String,
    pub token_url: String,
    pub jwks_url: String,
    pub created_at: String,
    #[sqlx(skip)]
    pub deployment_ids: Vec<String>,
}

fn check_text(field: &str, s: &str, max: usize) -> ApiResult<()> {
    if s.trim().is_empty() || s.len() > max || s.chars().any(char::is_control) {
        return Err(ApiError::validation(
            field,
            format!("must be 1 to {max} bytes of text without control characters"),
        ));
    }
    Ok(())
}

fn check(p: &NewPlatform) -> ApiResult<()> {
    check_url("issuer", &p.issuer)?;
    check_text("client_id", &p.client_id, 255)?;
    if p.deployment_ids.is_empty() || p.deployment_ids.len() > MAX_DEPLOYMENTS {
        return Err(ApiError::validation(
            "deployment_ids",
            format!("name 1 to {MAX_DEPLOYMENTS} deployment ids"),
        ));
    }
    for (i, d) in p.deployment_ids.iter().enumerate() {
        check_text(&format!("deployment_ids[{i}]"), d, 255)?;
    }
    check_url("auth_url", &p.auth_url)?;
    check_url("token_url", &p.token_url)?;
    check_url("jwks_url", &p.jwks_url)?;
    Ok(())
}

/// Register a platform, or add deployments to (and update the URLs of) the one
/// with the same issuer and client id. Returns it.
pub async fn add(db: &SqlitePool, p: &NewPlatform) -> ApiResult<Platform> {
    check(p)?;
    let mut tx = db.begin().await?;
    let id: i64 = sqlx::query_scalar(
        "INSERT INTO lti_platforms (issuer, client_id, auth_url, token_url, jwks_url, created_at)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6)
         ON CONFLICT (issuer, client_id) DO UPDATE SET auth_url = ?3, token_url = ?4, jwks_url = ?5
         RETURNING id",
    )
    .bind(&p.issuer)
    .bind(&p.client_id)
    .bind(&p.auth_url)
    .bind(&p.token_url)
    .bind(&p.jwks_url)
    .bind(db::now())
    .fetch_one(&mut *tx)
    .await?;
    for d in &p.deployment_ids {
        sqlx::query(
            "INSERT OR IGNORE INTO lti_deployments (platform_id, deployment_id) VALUES (?, ?)",
        )
        .bind(id)
        .bind(d)
        .execute(&mut *tx)
        .await?;
    }
    tx.commit().await?;
    get(db, id)
        .await?
        .ok_or_else(|| ApiError::internal("the platform just added vanished"))
}

const COLUMNS: &str = "id, issuer, client_id, auth_url, token_url, jwks_url, created_at";

async fn with_deployments(db: &SqlitePool, mut p: Platform) -> ApiResult<Platform> {
    p.deployment_ids = sqlx::query_scalar(
        "SELECT deployment_id FROM lti_deployments WHERE platform_id = ? ORDER BY deployment_id",
    )
    .bind(p.id)
    .fetch_all(db)
    .await?;
    Ok(p)
}

pub async fn get(db: &SqlitePool, id: i64) -> ApiResult<Option<Platform>> {
    let p: Option<Platform> =
        sqlx::query_as(&format!("SELECT {COLUMNS} FROM lti_platforms WHERE id = ?"))
            .bind(id)
            .fetch_optional(db)
            .await?;
    match p {
        Some(p) => Ok(Some(with_deployments(db, p).await?)),
        None => Ok(None),
    }
}

/// Every registered platform (an admin's list: a handful).
pub async fn list(db: &SqlitePool) -> ApiResult<Vec<Platform>> {
    let ps: Vec<Platform> = sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM lti_platforms ORDER BY id LIMIT 1000"
    ))
    .fetch_all(db)
    .await?;
    let mut out = Vec::with_capacity(ps.len());
    for p in ps {
        out.push(with_deployments(db, p).await?);
    }
    Ok(out)
}

/// The platform a login initiation names: by issuer, and by client id when given
/// (required when one issuer registered the lab twice).
pub async fn find(db: &SqlitePool, issuer: &str, client_id: Option<&str>) -> ApiResult<Platform> {
    let rows: Vec<Platform> = sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM lti_platforms WHERE issuer = ?1 AND (?2 IS NULL OR client_id = ?2) LIMIT 2"
    ))
    .bind(issuer)
    .bind(client_id)
    .fetch_all(db)
    .await?;
    match rows.len() {
        0 => Err(super::refused(
            if client_id.is_some() {
                "client_id"
            } else {
                "iss"
            },
            format!(
                "no LMS with the issuer `{issuer}`{} is registered with the lab",
                client_id
                    .map(|c| format!(" and client id `{c}`"))
                    .unwrap_or_default()
            ),
        )),
        1 => with_deployments(db, rows.into_iter().next().expect("one row")).await,
        _ => Err(super::refused(
            "client_id",
            "this issuer registered the lab more than once: the login must name its client_id",
        )),
    }
}

pub async fn has_deployment(db: &SqlitePool, platform: i64, deployment: &str) -> ApiResult<bool> {
    let n: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM lti_deployments WHERE platform_id = ? AND deployment_id = ?",
    )
    .bind(platform)
    .bind(deployment)
    .fetch_one(db)
    .await?;
    Ok(n > 0)
}
