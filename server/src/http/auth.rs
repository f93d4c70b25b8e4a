//! Logging in and out (docs/api.md, "Accounts"): argon2id passwords checked on the
//! bounded pool, session cookies for the browser (HttpOnly, SameSite=Lax, `Secure`
//! behind an https `--public-url`), the login limits per name and client address,
//! and an admin lifting them.

use crate::http::error::parse_json;
use crate::http::extract::{secret_from_headers, SESSION_COOKIE};
use crate::http::state::AppState;
use crate::lab::accounts::credentials::{
    check_login, issue_credential, revoke_secret, SESSION_DAYS,
};
use crate::lab::accounts::login_throttle::Pause;
use crate::lab::accounts::{users, CurrentUser, Role};
use crate::lab::error::{ApiError, ApiResult};
use axum::extract::connect_info::ConnectInfo;
use axum::extract::{Path, State};
use axum::http::header::SET_COOKIE;
use axum::http::{Extensions, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Deserialize;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::time::Instant;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes of logging in and out and of lifting a login pause, merged into the
/// server's router and its document by `http::api`.
pub fn routes() -> OpenApiRouter<AppState> {
    crate::http::openapi::module(
        module_path!(),
        OpenApiRouter::new()
            .routes(routes!(login))
            .routes(routes!(logout))
            .routes(routes!(lift_login_pause)),
    )
}

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LoginRequest {
    pub name: String,
    pub password: String,
}

/// The client's address: the TCP peer's, or the last `X-Forwarded-For` hop (the
/// one the reverse proxy added) when the server is told it sits behind one
/// (`serve --forwarded-for`).
pub fn client_addr(st: &AppState, headers: &HeaderMap, ext: &Extensions) -> IpAddr {
    let forwarded = st.config.forwarded_for.then(|| {
        headers
            .get_all("x-forwarded-for")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .next_back()
            .and_then(|a| a.trim().parse::<IpAddr>().ok())
    });
    forwarded
        .flatten()
        .or_else(|| ext.get::<ConnectInfo<SocketAddr>>().map(|c| c.0.ip()))
        .unwrap_or(IpAddr::V4(Ipv4Addr::UNSPECIFIED))
}

/// The session cookie's attributes: `Secure` when the public URL is https.
fn cookie_attrs(st: &AppState) -> &'static str {
    if st.config.secure_cookies() {
        "HttpOnly; Secure; SameSite=Lax; Path=/"
    } else {
        "HttpOnly; SameSite=Lax; Path=/"
    }
}

/// 429 while the name (from this address) or the address is paused.
fn paused(pause: Pause) -> ApiError {
    let (wait, why) = match pause {
        Pause::Name(w) => (
            w,
            "too many wrong passwords for this name from your address",
        ),
        Pause::Address(w) => (w, "too many wrong passwords from your address"),
    };
    let secs = wait.as_secs_f64().ceil().max(1.0) as u64;
    ApiError::new(
        StatusCode::TOO_MANY_REQUESTS,
        "too_many_attempts",
        format!("{why}: try again in {secs} s"),
    )
    .with_field("password")
    .with_retry_after(secs)
}

/// `POST /api/login`
#[utoipa::path(post, path = "/api/login", request_body = LoginRequest,
    responses((status = 200, description = "logged in; sets the session cookie"), (status = 401),
        (status = 429, description = "paused after wrong passwords; see Retry-After"),
        (status = 503, description = "too many logins at once; see Retry-After")))]
pub async fn login(
    State(st): State<AppState>,
    headers: HeaderMap,
    ext: Extensions,
    body: axum::body::Bytes,
) -> ApiResult<Response> {
    let req: LoginRequest = parse_json(&body)?;
    let addr = client_addr(&st, &headers, &ext);
    st.login_throttle
        .check(&req.name, addr, Instant::now())
        .map_err(paused)?;
    let Some(id) = check_login(&st.db, &req.name, &req.password).await? else {
        st.login_throttle.failed(&req.name, addr, Instant::now());
        return Err(ApiError::unauthorized("wrong name or password"));
    };
    st.login_throttle.succeeded(&req.name, addr);
    let (_, secret) = issue_credential(&st.db, id, "session", None).await?;
    let user = users::user_json(&st.db, id).await?;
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

/// `POST /api/logout`: the credential of the request ends (the session, or the
/// bearer token).
#[utoipa::path(post, path = "/api/logout", responses((status = 204)))]
pub async fn logout(
    State(st): State<AppState>,
    _user: CurrentUser,
    headers: HeaderMap,
) -> ApiResult<Response> {
    if let Some(secret) = secret_from_headers(&headers) {
        revoke_secret(&st.db, &secret).await?;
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
#[utoipa::path(delete, path = "/api/users/{id}/login-pause",
    responses((status = 200, description = "`{\"user\": name, \"lifted\": n}`"), (status = 403), (status = 404)))]
pub async fn lift_login_pause(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<serde_json::Value>> {
    user.require(Role::Admin)?;
    let name = users::user_json(&st.db, id).await?.name;
    let lifted = st.login_throttle.lift(&name);
    Ok(Json(serde_json::json!({"user": name, "lifted": lifted})))
}
