//! What handlers take from a request besides their body: the authenticated caller
//! (bearer token, else the session cookie).

use crate::http::state::AppState;
use crate::lab::accounts::credentials::user_for_secret;
use crate::lab::accounts::CurrentUser;
use crate::lab::error::ApiError;
use axum::extract::FromRequestParts;
use axum::http::header::{AUTHORIZATION, COOKIE};
use axum::http::request::Parts;
use axum::http::HeaderMap;

/// Name of the browser's session cookie.
pub const SESSION_COOKIE: &str = "cartpole_session";

impl FromRequestParts<AppState> for CurrentUser {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        let secret = secret_from_headers(&parts.headers).ok_or_else(|| {
            ApiError::unauthorized("log in, or send `Authorization: Bearer <token>`")
        })?;
        user_for_secret(&state.db, &secret)
            .await?
            .ok_or_else(|| ApiError::unauthorized("the session or token is not valid"))
    }
}

/// The bearer token, else the session cookie.
pub fn secret_from_headers(headers: &HeaderMap) -> Option<String> {
    if let Some(v) = headers.get(AUTHORIZATION).and_then(|v| v.to_str().ok()) {
        if let Some(t) = v.strip_prefix("Bearer ") {
            return Some(t.trim().to_string());
        }
    }
    headers
        .get_all(COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == SESSION_COOKIE)
        .map(|(_, v)| v.to_string())
}
