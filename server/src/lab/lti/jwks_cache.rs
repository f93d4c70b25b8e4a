//! The platforms' public key sets (JWKS), fetched from each platform's key-set URL
//! and kept for [`FRESH`]; a kid not in the cached set is fetched again (the
//! platform rotated its keys), at most once per [`REFETCH_GAP`] so that tokens with
//! made-up kids cannot make the lab hammer the LMS.

use super::{read_json, refused, AnswerError};
use crate::lab::error::ApiError;
use jsonwebtoken::DecodingKey;
use serde_json::Value;
use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

pub const FRESH: Duration = Duration::from_secs(600);
pub const REFETCH_GAP: Duration = Duration::from_secs(10);
/// Largest key set read.
const MAX_BYTES: usize = 256 * 1024;

#[derive(Default)]
pub struct JwksCache {
    sets: Mutex<HashMap<String, (Value, Instant)>>,
}

fn find_key(set: &Value, kid: &str) -> Option<Value> {
    set["keys"]
        .as_array()?
        .iter()
        .find(|k| k["kid"].as_str() == Some(kid))
        .cloned()
}

fn decoding_key(jwk: &Value) -> Result<DecodingKey, ApiError> {
    if jwk["kty"].as_str() != Some("RSA") {
        return Err(refused(
            "kid",
            "the platform's key for this kid is not an RSA key",
        ));
    }
    let (Some(n), Some(e)) = (jwk["n"].as_str(), jwk["e"].as_str()) else {
        return Err(refused(
            "kid",
            "the platform's key for this kid lacks n or e",
        ));
    };
    DecodingKey::from_rsa_components(n, e).map_err(|e| {
        refused(
            "kid",
            format!("the platform's key for this kid is unusable: {e}"),
        )
    })
}

impl JwksCache {
    fn cached(&self, url: &str) -> Option<(Value, Instant)> {
        self.sets
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(url)
            .cloned()
    }

    /// The platform's key `kid` from the set at `url`.
    pub async fn key(
        &self,
        http: &reqwest::Client,
        url: &str,
        kid: &str,
    ) -> Result<DecodingKey, ApiError> {
        let cached = self.cached(url);
        if let Some((set, at)) = &cached {
            if let Some(k) = find_key(set, kid) {
                if at.elapsed() < FRESH {
                    return decoding_key(&k);
                }
            } else if at.elapsed() < REFETCH_GAP {
                return Err(unknown_kid(kid));
            }
        }
        let set = match fetch(http, url).await {
            Ok(set) => set,
            // The LMS's key set is unreachable: a key fetched earlier still serves.
            Err(e) => match cached.as_ref().and_then(|(s, _)| find_key(s, kid)) {
                Some(k) => return decoding_key(&k),
                None => {
                    return Err(refused(
                        "kid",
                        format!("the platform's key set could not be read: {e}"),
                    ))
                }
            },
        };
        self.sets
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(url.to_string(), (set.clone(), Instant::now()));
        find_key(&set, kid)
            .ok_or_else(|| unknown_kid(kid))
            .and_then(|k| decoding_key(&k))
    }
}

fn unknown_kid(kid: &str) -> ApiError {
    refused(
        "kid",
        format!(
            "the platform's key set has no key `{kid}`: the id_token's signature cannot be checked"
        ),
    )
}

/// Why a platform's key set could not be fetched.
#[derive(Debug, thiserror::Error)]
enum FetchError {
    #[error(transparent)]
    Answer(#[from] AnswerError),
    #[error("{url} answered {status}")]
    Status {
        url: String,
        status: reqwest::StatusCode,
    },
    #[error("{0} is not a key set (no `keys` list)")]
    NotAKeySet(String),
}

async fn fetch(http: &reqwest::Client, url: &str) -> Result<Value, FetchError> {
    let resp = http
        .get(url)
        .header("Accept", "application/json")
        .send()
        .await
        .map_err(AnswerError::from)?;
    if !resp.status().is_success() {
        return Err(FetchError::Status {
            url: url.to_string(),
            status: resp.status(),
        });
    }
    let set = read_json(resp, MAX_BYTES).await?;
    if !set["keys"].is_array() {
        return Err(FetchError::NotAKeySet(url.to_string()));
    }
    Ok(set)
}
