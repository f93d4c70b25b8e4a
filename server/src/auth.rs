//! Who is asking: argon2id passwords, session cookies for the browser (HttpOnly,
//! SameSite=Lax) and bearer API tokens for scripts. Only the SHA-256 of a session
//! or token secret is stored, so a leaked database reveals no usable credential.

use crate::error::{ApiError, ApiResult};
use crate::login_throttle::Pause;
use crate::state::AppState;
use axum::extract::{FromRequestParts, State};
use axum::http::header::{AUTHORIZATION, COOKIE, SET_COOKIE};
use axum::http::request::Parts;
use axum::http::{HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use std::net::IpAddr;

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

/// Look a session or token secret up (and note its use).
pub async fn user_for_secret(
    db: &sqlx::SqlitePool,
    secret: &str,
) -> ApiResult<Option<CurrentUser>> {
    crate::tokens::lookup(db, secret)
        .await?
        .map(|f| {
            let role = f.role.parse().map_err(ApiError::internal)?;
            Ok(CurrentUser {
                id: f.user_id,
                name: f.name,
                role,
            })
        })
        .transpose()
}

pub use crate::tokens::sha256_hex;

/// Hash a password with argon2id on this thread (the CLI; the server uses the
/// bounded pool, `passwords`).
pub fn hash_password(password: &str) -> Result<String, ApiError> {
    Ok(crate::passwords::hash_blocking(password)?)
}

/// Store a new credential for `user_id` with its kind's default lifetime; returns
/// (row id, secret).
pub async fn issue_credential(
    db: &sqlx::SqlitePool,
    user_id: i64,
    kind: &str,
    label: Option<&str>,
) -> ApiResult<(i64, String)> {
    let (kind, lifetime) = if kind == "token" {
        (
            crate::tokens::Kind::Token,
            time::Duration::days(crate::tokens::TokenPolicy::default().default_days),
        )
    } else {
        (
            crate::tokens::Kind::Session,
            time::Duration::days(SESSION_DAYS),
        )
    };
    Ok(crate::tokens::issue(db, user_id, kind, label, lifetime).await?)
}

/// The client's address: the peer's, or the last `X-Forwarded-For` hop when the
/// server is told it sits behind a proxy (`serve --forwarded-for`).
fn client_addr(st: &AppState, headers: &HeaderMap, ext: &axum::http::Extensions) -> IpAddr {
    let forwarded = st.config.forwarded_for.then(|| {
        headers
            .get_all("x-forwarded-for")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .last()
            .and_then(|a| a.trim().parse::<IpAddr>().ok())
    });
    forwarded
        .flatten()
        .or_else(|| {
            ext.get::<axum::extract::ConnectInfo<std::net::SocketAddr>>()
                .map(|c| c.0.ip())
        })
        .unwrap_or(IpAddr::V4(std::net::Ipv4Addr::UNSPECIFIED))
}

/// `Secure` when the public URL is https.
fn cookie_attrs(st: &AppState) -> &'static str {
    if st.config.secure_cookies() {
        "HttpOnly; Secure; SameSite=Lax; Path=/"
    } else {
        "HttpOnly; SameSite=Lax; Path=/"
    }
}

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LoginRequest {
    pub name: String,
    pub password: String,
}

/// `POST /api/login`
#[utoipa::path(post, path = "/api/login", request_body = LoginRequest,
    responses((status = 200, description = "logged in; sets the session cookie"), (status = 401),
        (status = 429, description = "paused after wrong passwords"),
        (status = 503, description = "too many logins at once; see Retry-After")))]
pub async fn login(
    State(st): State<AppState>,
    headers: HeaderMap,
    ext: axum::http::Extensions,
    body: axum::body::Bytes,
) -> ApiResult<Response> {
    let req: LoginRequest = crate::error::parse_json(&body)?;
    let addr = client_addr(&st, &headers, &ext);
    if let Err(pause) = st
        .login_throttle
        .check(&req.name, addr, std::time::Instant::now())
    {
        let (wait, why) = match pause {
            Pause::Name(w) => (
                w,
                "too many wrong passwords for this name from your address",
            ),
            Pause::Address(w) => (w, "too many wrong passwords from your address"),
        };
        let secs = wait.as_secs_f64().ceil().max(1.0) as u64;
        let mut e = ApiError::new(
            StatusCode::TOO_MANY_REQUESTS,
            "too_many_attempts",
            format!("{why}: try again in {secs} s"),
        )
        .with_field("password");
        e.retry_after_s = Some(secs);
        return Err(e);
    }
    let row: Option<(i64, String)> =
        sqlx::query_as("SELECT id, password_hash FROM users WHERE name = ?")
            .bind(&req.name)
            .fetch_optional(&st.db)
            .await?;
    // An unknown name is checked against a dummy hash: the same time as a known one.
    let (id, hash) = row.unzip();
    let ok = crate::passwords::PasswordPool::global()
        .verify(req.password.clone(), hash)
        .await?;
    let Some(id) = id.filter(|_| ok) else {
        st.login_throttle
            .failed(&req.name, addr, std::time::Instant::now());
        return Err(ApiError::unauthorized("wrong name or password"));
    };
    st.login_throttle.succeeded(&req.name, addr);
    let (_, secret) = issue_credential(&st.db, id, "session", None).await?;
    let user = crate::users::user_json(&st.db, id).await?;
    let cookie = format!(
        "{SESSION_COOKIE}={secret}; {}; Max-Age={}",
        cookie_attrs(&st),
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
    // The credential that authenticated this request ends: a session, or a token.
    if let Some(secret) = secret_from_headers(&headers) {
        crate::tokens::revoke_secret(&st.db, &secret).await?;
    }
    let clear = format!("{SESSION_COOKIE}=; {}; Max-Age=0", cookie_attrs(&st));
    let mut resp = StatusCode::NO_CONTENT.into_response();
    resp.headers_mut().insert(
        SET_COOKIE,
        HeaderValue::from_str(&clear).map_err(ApiError::internal)?,
    );
    Ok(resp)
}

/// `DELETE /api/users/{id}/login-pause`: an admin lifts the pauses wrong passwords
/// put on that account's name (from every address).
#[utoipa::path(delete, path = "/api/users/{id}/login-pause", responses((status = 200), (status = 403), (status = 404)))]
pub async fn lift_login_pause(
    State(st): State<AppState>,
    user: CurrentUser,
    axum::extract::Path(id): axum::extract::Path<i64>,
) -> ApiResult<Json<serde_json::Value>> {
    user.require(Role::Admin)?;
    let name = crate::users::user_json(&st.db, id).await?.name;
    let lifted = st.login_throttle.lift(&name);
    Ok(Json(serde_json::json!({"user": name, "lifted": lifted})))
}
