//! Who is asking: argon2id passwords, session cookies for the browser (HttpOnly,
//! SameSite=Lax) and bearer API tokens for scripts. Only the SHA-256 of a session
//! or token secret is stored, so a leaked database reveals no usable credential.

use crate::db;
use crate::error::{ApiError, ApiResult};
use crate::state::AppState;
use argon2::password_hash::{
    rand_core::OsRng, PasswordHash, PasswordHasher, PasswordVerifier, SaltString,
};
use argon2::Argon2;
use axum::extract::{FromRequestParts, State};
use axum::http::header::{AUTHORIZATION, COOKIE, SET_COOKIE};
use axum::http::request::Parts;
use axum::http::{HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use base64::Engine;
use rand::RngCore;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Name of the browser's session cookie.
pub const SESSION_COOKIE: &str = "cartpole_session";
/// How long a session lasts.
pub const SESSION_DAYS: i64 = 7;

/// A user's role.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    Student,
    Instructor,
    Admin,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Student => "student",
            Role::Instructor => "instructor",
            Role::Admin => "admin",
        }
    }
}

impl std::str::FromStr for Role {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "student" => Ok(Role::Student),
            "instructor" => Ok(Role::Instructor),
            "admin" => Ok(Role::Admin),
            _ => Err(format!("unknown role `{s}` (student, instructor, admin)")),
        }
    }
}

/// The authenticated caller. As an extractor it answers 401 itself.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct CurrentUser {
    pub id: i64,
    pub name: String,
    pub role: Role,
}

impl CurrentUser {
    /// 403 unless the caller has at least `role` (student < instructor < admin).
    pub fn require(&self, role: Role) -> ApiResult<()> {
        if self.role >= role {
            Ok(())
        } else {
            Err(ApiError::forbidden(format!(
                "this needs the {} role",
                role.as_str()
            )))
        }
    }

    pub fn is_admin(&self) -> bool {
        self.role == Role::Admin
    }
}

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
fn secret_from_headers(headers: &HeaderMap) -> Option<String> {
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

/// Look a session or token secret up.
pub async fn user_for_secret(
    db: &sqlx::SqlitePool,
    secret: &str,
) -> ApiResult<Option<CurrentUser>> {
    let row: Option<(i64, String, String)> = sqlx::query_as(
        "SELECT u.id, u.name, u.role FROM credentials c JOIN users u ON u.id = c.user_id
         WHERE c.secret_sha256 = ? AND (c.expires_at IS NULL OR c.expires_at > ?)",
    )
    .bind(sha256_hex(secret))
    .bind(db::now())
    .fetch_optional(db)
    .await?;
    row.map(|(id, name, role)| {
        let role = role.parse().map_err(ApiError::internal)?;
        Ok(CurrentUser { id, name, role })
    })
    .transpose()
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

/// Hash a password with argon2id (the crate's default parameters).
pub fn hash_password(password: &str) -> Result<String, ApiError> {
    let salt = SaltString::generate(&mut OsRng);
    Argon2::default()
        .hash_password(password.as_bytes(), &salt)
        .map(|h| h.to_string())
        .map_err(ApiError::internal)
}

fn verify_password(password: &str, hash: &str) -> bool {
    PasswordHash::new(hash)
        .map(|h| {
            Argon2::default()
                .verify_password(password.as_bytes(), &h)
                .is_ok()
        })
        .unwrap_or(false)
}

/// Store a new credential for `user_id`; returns (row id, secret).
pub async fn issue_credential(
    db: &sqlx::SqlitePool,
    user_id: i64,
    kind: &str,
    label: Option<&str>,
) -> ApiResult<(i64, String)> {
    let secret = new_secret(if kind == "token" { "cpl_" } else { "" });
    let expires = (kind == "session").then(|| {
        db::fmt_time(time::OffsetDateTime::now_utc() + time::Duration::days(SESSION_DAYS))
    });
    let id = sqlx::query(
        "INSERT INTO credentials (user_id, kind, secret_sha256, label, created_at, expires_at)
         VALUES (?, ?, ?, ?, ?, ?)",
    )
    .bind(user_id)
    .bind(kind)
    .bind(sha256_hex(&secret))
    .bind(label)
    .bind(db::now())
    .bind(expires)
    .execute(db)
    .await?
    .last_insert_rowid();
    Ok((id, secret))
}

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
    let req: LoginRequest = crate::error::parse_json(&body)?;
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
    let row: Option<(i64, String)> =
        sqlx::query_as("SELECT id, password_hash FROM users WHERE name = ?")
            .bind(&req.name)
            .fetch_optional(&st.db)
            .await?;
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
    let user = crate::users::user_json(&st.db, id).await?;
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
        sqlx::query("DELETE FROM credentials WHERE secret_sha256 = ? AND kind = 'session'")
            .bind(sha256_hex(&secret))
            .execute(&st.db)
            .await?;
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
        crate::error::parse_json(&body)?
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
