//! Access tokens for the LMS's services (IMS Security Framework 4.1): the OAuth 2
//! client-credentials grant with a JWT client assertion signed by the tool's key
//! (RFC 7523), kept per platform and scope set until a minute before it expires.

use super::platforms::Platform;
use super::{keys, random_token, read_json, unix_now, Lti};
use serde_json::json;
use sqlx::SqlitePool;
use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Tokens are renewed this long before the LMS says they expire.
const MARGIN: Duration = Duration::from_secs(60);
/// Longest a token is kept, whatever the LMS says.
const MAX_KEEP: Duration = Duration::from_secs(3600);

/// The cached tokens, by (platform, scopes).
#[derive(Default)]
pub struct TokenCache {
    tokens: Mutex<HashMap<(i64, String), (String, Instant)>>,
}

/// Why a service call failed: `retry` when trying again later may succeed.
#[derive(Debug, Clone)]
pub struct ServiceError {
    pub reason: String,
    pub retry: bool,
}

impl ServiceError {
    pub fn transient(reason: impl Into<String>) -> Self {
        Self {
            reason: reason.into(),
            retry: true,
        }
    }
    pub fn permanent(reason: impl Into<String>) -> Self {
        Self {
            reason: reason.into(),
            retry: false,
        }
    }
    /// From an LMS's HTTP status: 5xx, 408, 429 and 401 (a token to renew) pass.
    pub fn from_status(what: &str, status: reqwest::StatusCode, body: &str) -> Self {
        let reason = format!(
            "{what}: the LMS answered {status} {}",
            body.chars().take(200).collect::<String>()
        );
        let retry = status.is_server_error() || matches!(status.as_u16(), 401 | 408 | 429);
        Self { reason, retry }
    }
}

impl TokenCache {
    fn get(&self, key: &(i64, String)) -> Option<String> {
        let map = self.tokens.lock().unwrap_or_else(|e| e.into_inner());
        map.get(key)
            .filter(|(_, until)| Instant::now() < *until)
            .map(|(t, _)| t.clone())
    }

    /// Forget a platform's tokens (the LMS refused one).
    pub fn forget(&self, platform: i64) {
        self.tokens
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|(p, _), _| *p != platform);
    }
}

/// An access token for `scopes` on `platform`, from the cache or the LMS.
pub async fn token(
    lti: &Lti,
    db: &SqlitePool,
    platform: &Platform,
    scopes: &[&str],
) -> Result<String, ServiceError> {
    let scope = scopes.join(" ");
    let key = (platform.id, scope.clone());
    if let Some(t) = lti.tokens.get(&key) {
        return Ok(t);
    }
    let now = unix_now();
    let assertion = keys::sign(
        db,
        &json!({
            "iss": platform.client_id, "sub": platform.client_id, "aud": platform.token_url,
            "iat": now, "exp": now + 300, "jti": random_token(),
        }),
    )
    .await
    .map_err(|e| ServiceError::transient(format!("signing the client assertion: {e}")))?;
    let resp = lti
        .http
        .post(&platform.token_url)
        .form(&[
            ("grant_type", "client_credentials"),
            (
                "client_assertion_type",
                "urn:ietf:params:oauth:client-assertion-type:jwt-bearer",
            ),
            ("client_assertion", assertion.as_str()),
            ("scope", scope.as_str()),
        ])
        .send()
        .await
        .map_err(|e| ServiceError::transient(format!("token request: {e}")))?;
    let status = resp.status();
    if !status.is_success() {
        let body = resp.text().await.unwrap_or_default();
        // A refused grant is the registration's fault, but the admin may fix it:
        // the score waits (transient) rather than being dropped.
        let mut e = ServiceError::from_status("token request", status, &body);
        e.retry = true;
        return Err(e);
    }
    let v = read_json(resp, 64 * 1024)
        .await
        .map_err(|e| ServiceError::transient(format!("token answer: {e}")))?;
    let t = v["access_token"]
        .as_str()
        .filter(|t| !t.is_empty() && t.len() <= 8192)
        .ok_or_else(|| ServiceError::transient("the token answer has no access_token"))?
        .to_string();
    let life = v["expires_in"]
        .as_u64()
        .map_or(MAX_KEEP, Duration::from_secs)
        .min(MAX_KEEP);
    let until = Instant::now() + life.saturating_sub(MARGIN);
    lti.tokens
        .tokens
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .insert(key, (t.clone(), until));
    Ok(t)
}
