//! Logging in and out, and API tokens (docs/api.md, "Accounts"): argon2id passwords,
//! session cookies for the browser (HttpOnly, SameSite=Lax) and bearer API tokens
//! for scripts.

use crate::http::error::parse_json;
use crate::http::extract::{secret_from_headers, SESSION_COOKIE};
use crate::http::state::AppState;
use crate::lab::accounts::credentials::{
    issue_credential, password_hash_of, revoke_session, verify_password, SESSION_DAYS,
};
use crate::lab::accounts::{users, CurrentUser};
use crate::lab::error::{ApiError, ApiResult};
use axum::extract::State;
use axum::http::header::SET_COOKIE;
use axum::http::{HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Deserialize;

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LoginRequest {
    pub name: String,
    pub password: String,
}

/// `POST /api/login`
#[utoipa::path(post, path = "/api/login", request_body = LoginRequest,
    responses((status = 200, description = "logged in; sets the session cookie"), (status = 401)))]
pub async fn login(State(st): State<AppState>, body: axum::body::Bytes) -> ApiResult<Response> {
    let req: LoginRequest = parse_json(&body)?;
    if let Err(wait) = st
        .login_throttle
        .check(&req.name, std::time::Instant::now())
    {
        return Err(ApiError::new(
            StatusCode::TOO_MANY_REQUESTS,
            "too_many_attempts",
            format!(
                "too many wrong passwords for this name: try again in {} s",
                wait.as_secs().max(1)
            ),
        )
        .with_field("password"));
    }
    let row = password_hash_of(&st.db, &req.name).await?;
    // Verify on the blocking pool: argon2 takes tens of ms on purpose.
    let ok_id = match row {
        Some((id, hash)) => {
            let pw = req.password.clone();
            let ok = tokio::task::spawn_blocking(move || verify_password(&pw, &hash))
                .await
                .map_err(ApiError::internal)?;
            ok.then_some(id)
        }
        None => None,
    };
    let Some(id) = ok_id else {
        st.login_throttle
            .failed(&req.name, std::time::Instant::now());
        return Err(ApiError::unauthorized("wrong name or password"));
    };
    st.login_throttle.succeeded(&req.name);
    let (_, secret) = issue_credential(&st.db, id, "session", None).await?;
    let user = users::user_json(&st.db, id).await?;
    let cookie = format!(
        "{SESSION_COOKIE}={secret}; HttpOnly; SameSite=Lax; Path=/; Max-Age={}",
        SESSION_DAYS * 86400
    );
    let mut resp = Json(serde_json::json!({ "user": user })).into_response();
    resp.headers_mut().insert(
        SET_COOKIE,
        HeaderValue::from_str(&cookie).map_err(ApiError::internal)?,
    );
    Ok(resp)
}

/// `POST /api/logout`
#[utoipa::path(post, path = "/api/logout", responses((status = 204)))]
pub async fn logout(
    State(st): State<AppState>,
    _user: CurrentUser,
    headers: HeaderMap,
) -> ApiResult<Response> {
    if let Some(secret) = secret_from_headers(&headers) {
        revoke_session(&st.db, &secret).await?;
    }
    let clear = format!("{SESSION_COOKIE}=; HttpOnly; SameSite=Lax; Path=/; Max-Age=0");
    let mut resp = StatusCode::NO_CONTENT.into_response();
    resp.headers_mut().insert(
        SET_COOKIE,
        HeaderValue::from_str(&clear).map_err(ApiError::internal)?,
    );
    Ok(resp)
}

#[derive(Deserialize, Default, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TokenRequest {
    #[serde(default)]
    pub label: Option<String>,
}

/// `POST /api/tokens`
#[utoipa::path(post, path = "/api/tokens", request_body = TokenRequest, responses((status = 201)))]
pub async fn create_token(
    State(st): State<AppState>,
    user: CurrentUser,
    body: axum::body::Bytes,
) -> ApiResult<(StatusCode, Json<serde_json::Value>)> {
    let req: TokenRequest = if body.is_empty() {
        TokenRequest::default()
    } else {
        parse_json(&body)?
    };
    if let Some(l) = &req.label {
        if l.len() > 100 {
            return Err(ApiError::validation("label", "at most 100 characters"));
        }
    }
    let (id, token) = issue_credential(&st.db, user.id, "token", req.label.as_deref()).await?;
    Ok((
        StatusCode::CREATED,
        Json(serde_json::json!({"id": id, "token": token, "label": req.label})),
    ))
}
