//! LTI 1.3 with LTI Advantage (docs/lti.md): the lab as a tool inside a course's LMS.
//! The platforms an admin registered, the tool's own key set (with rotation), the
//! OIDC login and the verified launch, what an LMS's users, roles and courses map to,
//! deep linking, grade passback (AGS) and roster sync (NRPS).
//!
//! Specifications: IMS LTI 1.3 Core (<https://www.imsglobal.org/spec/lti/v1p3/>),
//! IMS Security Framework 1.0 (<https://www.imsglobal.org/spec/security/v1p0/>),
//! LTI AGS 2.0, LTI NRPS 2.0 and LTI Deep Linking 2.0.

pub mod ags;
pub mod claims;
pub mod deep_linking;
pub mod html;
pub mod jwks_cache;
pub mod keys;
pub mod launch;
pub mod nrps;
pub mod platforms;
pub mod provision;
pub mod roles;
pub mod service_token;
pub mod store;

use crate::lab::error::ApiError;
use ::http::StatusCode;
use base64::Engine;
use rand::RngCore;
use std::time::Duration;

/// Longest wait for an LMS's answer (key set, token, score, roster page).
pub const HTTP_TIMEOUT: Duration = Duration::from_secs(15);

/// What LTI's workers and roster sync use of the lab: its database, LTI's
/// caches, and the grading events (made by `Lab::lti_service`, so that this
/// module needs nothing above it).
#[derive(Clone)]
pub struct Service {
    pub db: sqlx::SqlitePool,
    pub lti: std::sync::Arc<Lti>,
    pub events: crate::lab::events::Events,
}

/// What the lab keeps at run time for LTI: one HTTP client, the platforms' key
/// sets, the access tokens, and the wake-up of the passback worker.
pub struct Lti {
    pub http: reqwest::Client,
    pub jwks: jwks_cache::JwksCache,
    pub tokens: service_token::TokenCache,
    /// Rung when a score is queued, so the worker sends it without waiting.
    pub passback: tokio::sync::Notify,
}

impl Default for Lti {
    fn default() -> Self {
        let http = reqwest::Client::builder()
            .timeout(HTTP_TIMEOUT)
            .redirect(reqwest::redirect::Policy::none())
            .build()
            .unwrap_or_default();
        Self {
            http,
            jwks: Default::default(),
            tokens: Default::default(),
            passback: tokio::sync::Notify::new(),
        }
    }
}

/// A refused LTI request: 400 (or `status`) naming the claim or parameter at fault;
/// the LTI endpoints render it as an error page, the API as the JSON error shape.
pub fn refused(field: &str, reason: impl Into<String>) -> ApiError {
    ApiError::new(StatusCode::BAD_REQUEST, "lti_refused", reason).with_field(field)
}

/// 256 random bits, URL-safe (state, nonce, one-time codes, jti).
pub fn random_token() -> String {
    let mut b = [0u8; 32];
    rand::thread_rng().fill_bytes(&mut b);
    base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(b)
}

/// Seconds since the Unix epoch (JWT times).
pub fn unix_now() -> i64 {
    time::OffsetDateTime::now_utc().unix_timestamp()
}

/// Check a URL an LMS or an admin gave: http(s), at most 2048 bytes.
pub fn check_url(field: &str, s: &str) -> Result<url::Url, ApiError> {
    if s.len() > 2048 {
        return Err(ApiError::validation(field, "must be at most 2048 bytes"));
    }
    let u =
        url::Url::parse(s).map_err(|e| ApiError::validation(field, format!("not a URL: {e}")))?;
    if !matches!(u.scheme(), "http" | "https") || u.host_str().is_none() {
        return Err(ApiError::validation(field, "must be an http(s) URL"));
    }
    Ok(u)
}

/// Spawn the LTI background work of a serving lab: the passback worker (with its
/// catch-up at start) and the scheduled roster sync and key rotation.
pub fn spawn_workers(lab: &Service) {
    ags::spawn_worker(lab.clone());
    nrps::spawn_schedule(lab.clone());
    keys::spawn_rotation(lab.db.clone());
}

/// Why an LMS's answer could not be read.
#[derive(Debug, thiserror::Error)]
pub enum AnswerError {
    #[error(transparent)]
    Transport(#[from] reqwest::Error),
    #[error("the answer is longer than {0} bytes")]
    TooLong(usize),
    #[error("the answer is not JSON: {0}")]
    NotJson(#[from] serde_json::Error),
}

/// Read an LMS's answer as JSON, refusing one longer than `max` bytes.
pub async fn read_json(
    mut resp: reqwest::Response,
    max: usize,
) -> Result<serde_json::Value, AnswerError> {
    let mut body = Vec::new();
    while let Some(chunk) = resp.chunk().await? {
        if body.len() + chunk.len() > max {
            return Err(AnswerError::TooLong(max));
        }
        body.extend_from_slice(&chunk);
    }
    Ok(serde_json::from_slice(&body)?)
}
