//! The registry of LMS platforms: an admin registers each with its issuer, the
//! client id it gave the lab, its deployment ids and its three URLs (the CLI's
//! `lti add-platform`, or `POST /api/lti/platforms`).

use super::{check_url, store};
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
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Platform {
    pub id: i64,
    pub issuer: String,
    pub client_id: String,
    pub auth_url: String,
    pub token_url: String,
    pub jwks_url: String,
    pub created_at: String,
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
    let mut tx = crate::db::begin_write(db).await?;
    let id = store::upsert_platform(&mut *tx, p).await?;
    for d in &p.deployment_ids {
        store::add_deployment(&mut *tx, id, d).await?;
    }
    tx.commit().await?;
    get(db, id)
        .await?
        .ok_or_else(|| ApiError::internal("the platform just added vanished"))
}

async fn with_deployments(db: &SqlitePool, mut p: Platform) -> ApiResult<Platform> {
    p.deployment_ids = store::deployments(db, p.id).await?;
    Ok(p)
}

pub async fn get(db: &SqlitePool, id: i64) -> ApiResult<Option<Platform>> {
    match store::platform(db, id).await? {
        Some(p) => Ok(Some(with_deployments(db, p).await?)),
        None => Ok(None),
    }
}

/// Every registered platform (an admin's list: a handful).
pub async fn list(db: &SqlitePool) -> ApiResult<Vec<Platform>> {
    let ps = store::platforms(db).await?;
    let mut out = Vec::with_capacity(ps.len());
    for p in ps {
        out.push(with_deployments(db, p).await?);
    }
    Ok(out)
}

/// The platform a login initiation names: by issuer, and by client id when given
/// (required when one issuer registered the lab twice).
pub async fn find(db: &SqlitePool, issuer: &str, client_id: Option<&str>) -> ApiResult<Platform> {
    let rows = store::platforms_of_issuer(db, issuer, client_id).await?;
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
    store::has_deployment(db, platform, deployment).await
}
