//! The tool's key set (LTI 1.3 Core 6.1, IMS Security Framework 6.3): RSA key pairs
//! in the database, the newest unretired one signing the lab's JWTs (client
//! assertions, deep-linking responses), every one not retired longer than
//! [`GRACE`] published at `/lti/jwks`. Rotation (`cartpole-lab lti rotate-key`, or
//! every [`ROTATE_AFTER`] automatically) adds a key and retires the others, so an
//! LMS that cached the old key set still verifies what the old key signed.

use super::store;
use crate::db;
use crate::lab::error::{ApiError, ApiResult};
use base64::Engine;
use jsonwebtoken::{Algorithm, EncodingKey, Header};
use rsa::pkcs8::{EncodePrivateKey, LineEnding};
use rsa::traits::PublicKeyParts;
use serde_json::{json, Value};
use sha2::{Digest, Sha256};
use sqlx::SqlitePool;
use std::time::Duration;

/// RSA modulus size: 2048 bits, the Security Framework's minimum for RS256.
const BITS: usize = 2048;
/// How long a retired key stays published.
pub const GRACE: time::Duration = time::Duration::days(7);
/// The age at which the signing key is replaced.
pub const ROTATE_AFTER: time::Duration = time::Duration::days(90);

fn b64(bytes: &[u8]) -> String {
    base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(bytes)
}

/// A new key pair: (kid, private PKCS#8 PEM, public JWK). The kid is the key's
/// RFC 7638 thumbprint (SHA-256 of its canonical JWK).
fn generate() -> ApiResult<(String, String, Value)> {
    let key = rsa::RsaPrivateKey::new(&mut rand::rngs::OsRng, BITS).map_err(ApiError::internal)?;
    let pem = key
        .to_pkcs8_pem(LineEnding::LF)
        .map_err(ApiError::internal)?
        .to_string();
    let (n, e) = (b64(&key.n().to_bytes_be()), b64(&key.e().to_bytes_be()));
    let canonical = format!(r#"{{"e":"{e}","kty":"RSA","n":"{n}"}}"#);
    let kid = b64(&Sha256::digest(canonical.as_bytes()));
    let jwk = json!({"kty": "RSA", "alg": "RS256", "use": "sig", "kid": kid, "n": n, "e": e});
    Ok((kid, pem, jwk))
}

async fn insert_new(db: &SqlitePool) -> ApiResult<String> {
    let (kid, pem, jwk) = tokio::task::spawn_blocking(generate)
        .await
        .map_err(ApiError::internal)??;
    store::insert_key(db, &kid, &pem, &jwk.to_string()).await?;
    Ok(kid)
}

/// The signing key (kid, PEM), made on first use.
async fn current(db: &SqlitePool) -> ApiResult<(String, String, String)> {
    if let Some(row) = store::signing_key(db).await? {
        return Ok(row);
    }
    insert_new(db).await?;
    store::signing_key(db)
        .await?
        .ok_or_else(|| ApiError::internal("the new tool key vanished"))
}

/// Sign `claims` as the tool (RS256, with the signing key's kid).
pub async fn sign(db: &SqlitePool, claims: &Value) -> ApiResult<String> {
    let (kid, pem, _) = current(db).await?;
    let key = EncodingKey::from_rsa_pem(pem.as_bytes()).map_err(ApiError::internal)?;
    let mut header = Header::new(Algorithm::RS256);
    header.kid = Some(kid);
    jsonwebtoken::encode(&header, claims, &key).map_err(ApiError::internal)
}

/// The published key set: the signing key and those retired within the grace.
pub async fn jwks(db: &SqlitePool) -> ApiResult<Value> {
    current(db).await?;
    let since = db::fmt_time(time::OffsetDateTime::now_utc() - GRACE);
    let rows = store::published_keys(db, &since).await?;
    let keys: Vec<Value> = rows
        .iter()
        .map(|s| serde_json::from_str(s).map_err(ApiError::internal))
        .collect::<ApiResult<_>>()?;
    Ok(json!({ "keys": keys }))
}

/// Add a signing key and retire the others; returns the new kid.
pub async fn rotate(db: &SqlitePool) -> ApiResult<String> {
    let kid = insert_new(db).await?;
    store::retire_keys_but(db, &kid).await?;
    Ok(kid)
}

/// Rotate when the signing key is older than [`ROTATE_AFTER`]; true if it did.
pub async fn rotate_if_old(db: &SqlitePool) -> ApiResult<bool> {
    let (_, _, created) = current(db).await?;
    let old = db::parse_time(&created)
        .is_some_and(|t| time::OffsetDateTime::now_utc() - t > ROTATE_AFTER);
    if old {
        rotate(db).await?;
    }
    Ok(old)
}

/// Check the key's age once a day.
pub fn spawn_rotation(db: SqlitePool) {
    tokio::spawn(async move {
        loop {
            match rotate_if_old(&db).await {
                Ok(true) => tracing::info!("LTI: the tool's signing key was rotated"),
                Ok(false) => {}
                Err(e) => tracing::error!("LTI key rotation: {e}"),
            }
            tokio::time::sleep(Duration::from_secs(24 * 3600)).await;
        }
    });
}
