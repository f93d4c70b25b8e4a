//! LTI 1.3 over HTTP (docs/lti.md): the tool's endpoints the LMS calls
//! (`/lti/login` GET and POST, `POST /lti/launch`, `GET /lti/jwks`), the deep-linking
//! pick, the configuration page an LMS administrator copies the URLs from, and the
//! API: the launch code's exchange for a session, platform registration and the
//! roster sync. A refused launch is an HTML page naming the claim at fault (the
//! user sees it inside the LMS), never JSON.

use crate::http::error::parse_json;
use crate::http::state::AppState;
use crate::lab::accounts::credentials::issue_credential;
use crate::lab::accounts::users::{self, User};
use crate::lab::accounts::{CurrentUser, Role};
use crate::lab::courses::{self, CourseAccess};
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::lti::html::{error_page, esc, page};
use crate::lab::lti::nrps::{self, SyncReport};
use crate::lab::lti::platforms::{self, NewPlatform, Platform};
use crate::lab::lti::{deep_linking, keys, launch, provision};
use axum::extract::{Path, RawQuery, State};
use axum::http::header::{CACHE_CONTROL, CONTENT_TYPE, HOST, LOCATION, REFERRER_POLICY};
use axum::http::{HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

// The endpoints an LMS sends the browser to (`login_get`, `login_post`,
// `launch_post`, `jwks`, `config_page`, `deep_link_pick`) are routed by
// `http::router` (its `undocumented::lms`) outside the OpenAPI document, the
// cross-site check and the JSON error rewrite: the LMS's site posts forms to them
// by design (OIDC `form_post`), they read no cookie, and each acts only on what
// its form carries (an id_token signed by the platform and bound to a single-use
// state; a single-use deep-linking ticket). Their refusals are HTML pages for the
// user inside the LMS.

/// The LTI API, merged into the server's router and its document by `http::api`.
pub fn routes() -> OpenApiRouter<AppState> {
    crate::http::openapi::module(
        module_path!(),
        OpenApiRouter::new()
            .routes(routes!(session))
            .routes(routes!(add_platform, list_platforms))
            .routes(routes!(roster_sync)),
    )
}

fn form(bytes: &[u8]) -> HashMap<String, String> {
    url::form_urlencoded::parse(bytes).into_owned().collect()
}

/// An HTML answer that no cache keeps and that leaks no address onwards.
fn html(status: StatusCode, body: String) -> Response {
    let mut r = (status, body).into_response();
    let h = r.headers_mut();
    h.insert(
        CONTENT_TYPE,
        HeaderValue::from_static("text/html; charset=utf-8"),
    );
    h.insert(CACHE_CONTROL, HeaderValue::from_static("no-store"));
    h.insert(REFERRER_POLICY, HeaderValue::from_static("no-referrer"));
    r
}

fn refused_page(e: ApiError) -> Response {
    tracing::info!("LTI request refused: {e}");
    html(e.status, error_page(e.field.as_deref(), &e.reason))
}

/// The lab's origin as this request reached it (`X-Forwarded-Proto` honoured).
fn origin(headers: &HeaderMap) -> String {
    let host = headers
        .get(HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("localhost");
    let proto = headers
        .get("x-forwarded-proto")
        .and_then(|v| v.to_str().ok())
        .filter(|p| matches!(*p, "http" | "https"))
        .unwrap_or("http");
    format!("{proto}://{host}")
}

/// The origin of a URL (`https://lab.example.edu`), if it is one.
fn origin_of(u: &str) -> Option<String> {
    let u = url::Url::parse(u).ok()?;
    Some(u.origin().ascii_serialization()).filter(|o| o != "null")
}

/// The lab's public origin: `--public-url`'s, else the one the LMS was given
/// (the target link's), else the request's.
fn lab_origin(st: &AppState, target: Option<&str>, headers: &HeaderMap) -> String {
    st.config
        .public_origin
        .clone()
        .or_else(|| target.and_then(origin_of))
        .unwrap_or_else(|| origin(headers))
}

async fn login(st: &AppState, headers: &HeaderMap, p: HashMap<String, String>) -> Response {
    let base = lab_origin(st, p.get("target_link_uri").map(String::as_str), headers);
    match launch::begin_login(&st.db, &p, &format!("{base}/lti/launch")).await {
        Ok(url) => match HeaderValue::from_str(&url) {
            Ok(v) => (StatusCode::FOUND, [(LOCATION, v)]).into_response(),
            Err(e) => refused_page(ApiError::internal(e)),
        },
        Err(e) => refused_page(e),
    }
}

/// `GET /lti/login`: the LMS's third-party login initiation.
pub(super) async fn login_get(
    State(st): State<AppState>,
    headers: HeaderMap,
    RawQuery(q): RawQuery,
) -> Response {
    login(&st, &headers, form(q.unwrap_or_default().as_bytes())).await
}

/// `POST /lti/login`: the same, as a form.
pub(super) async fn login_post(
    State(st): State<AppState>,
    headers: HeaderMap,
    body: axum::body::Bytes,
) -> Response {
    login(&st, &headers, form(&body)).await
}

/// `POST /lti/launch`: the id_token, verified; the student or instructor signed in
/// on their page, or the deep-linking picker.
pub(super) async fn launch_post(
    State(st): State<AppState>,
    headers: HeaderMap,
    body: axum::body::Bytes,
) -> Response {
    match launch_inner(&st, &headers, &form(&body)).await {
        Ok(r) => r,
        Err(e) => refused_page(e),
    }
}

async fn launch_inner(
    st: &AppState,
    headers: &HeaderMap,
    p: &HashMap<String, String>,
) -> ApiResult<Response> {
    let v = launch::verify(&st.lti, &st.db, p).await?;
    let base = lab_origin(st, v.token.target_link_uri.as_deref(), headers);
    let landing = provision::apply(&st.db, &v, &base).await?;
    if v.deep_linking {
        let ticket = deep_linking::begin(&st.db, &v, landing.course_id, &base).await?;
        let body = deep_linking::picker(&st.db, landing.course_id, &ticket).await?;
        return Ok(html(StatusCode::OK, body));
    }
    let code = provision::issue_code(&st.db, landing.user_id).await?;
    let path = landing.path();
    let sep = if path.contains('?') { '&' } else { '?' };
    // The code rides in the fragment: it never reaches a server log or a Referer.
    let to = format!("/#{path}{sep}lti_code={code}");
    let mut r = html(StatusCode::SEE_OTHER, String::new());
    r.headers_mut().insert(
        LOCATION,
        HeaderValue::from_str(&to).map_err(ApiError::internal)?,
    );
    Ok(r)
}

/// `POST /lti/deep-link`: the instructor's pick, answered to the LMS.
pub(super) async fn deep_link_pick(
    State(st): State<AppState>,
    body: axum::body::Bytes,
) -> Response {
    let p = form(&body);
    let r = async {
        let ticket = launch::param(&p, "ticket", 200)?
            .ok_or_else(|| ApiError::validation("ticket", "missing"))?;
        let item = launch::param(&p, "item", 200)?
            .ok_or_else(|| ApiError::validation("item", "missing"))?;
        deep_linking::respond(&st.db, ticket, item).await
    }
    .await;
    match r {
        Ok(body) => html(StatusCode::OK, body),
        Err(e) => refused_page(e),
    }
}

/// `GET /lti/jwks`: the tool's public keys.
pub(super) async fn jwks(State(st): State<AppState>) -> ApiResult<Response> {
    let set = keys::jwks(&st.db).await?;
    let mut r = Json(set).into_response();
    r.headers_mut().insert(
        CACHE_CONTROL,
        HeaderValue::from_static("public, max-age=3600"),
    );
    Ok(r)
}

/// `GET /lti/config`: what an LMS administrator enters, with this lab's URLs.
pub(super) async fn config_page(State(st): State<AppState>, headers: HeaderMap) -> Response {
    let base = lab_origin(&st, None, &headers);
    let row = |k: &str, v: &str, id: &str| {
        format!(
            "<tr><th scope=\"row\">{}</th><td><code id=\"{id}\">{}</code></td></tr>",
            esc(k),
            esc(v)
        )
    };
    let rows = [
        row(
            "Tool URL / target link URI",
            &format!("{base}/lti/launch"),
            "cfg-launch",
        ),
        row(
            "Initiate login URL (GET or POST)",
            &format!("{base}/lti/login"),
            "cfg-login",
        ),
        row(
            "Redirect URI(s)",
            &format!("{base}/lti/launch"),
            "cfg-redirect",
        ),
        row(
            "Deep linking URL",
            &format!("{base}/lti/launch"),
            "cfg-deep-link",
        ),
        row(
            "Public keyset (JWKS) URL",
            &format!("{base}/lti/jwks"),
            "cfg-jwks",
        ),
        row("Signature method", "RS256", "cfg-alg"),
    ]
    .join("\n");
    html(
        StatusCode::OK,
        page(
            "LTI 1.3 configuration",
            &format!(
                "<h1>Connect an LMS (LTI 1.3)</h1>\n<p>Enter these in the LMS's external-tool \
                 settings; enable Deep Linking, Assignment and Grade Services (scores) and \
                 Names and Role Provisioning. Then register the LMS with the lab: \
                 <code>cartpole-lab lti add-platform --issuer ... --client-id ... --deployment-id ... \
                 --auth-url ... --token-url ... --jwks-url ...</code> (docs/lti.md).</p>\n\
                 <table>{rows}</table>"
            ),
        ),
    )
}

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SessionRequest {
    /// The one-time code of the launch (in the page's address after `lti_code=`).
    pub code: String,
}

#[derive(Serialize, utoipa::ToSchema)]
pub struct SessionResponse {
    /// A session token for `Authorization: Bearer` (kept by the page in memory).
    pub token: String,
    pub user: User,
}

/// `POST /api/lti/session`: a launch's one-time code for a session token.
#[utoipa::path(post, path = "/api/lti/session", request_body = SessionRequest,
    responses((status = 200, body = SessionResponse), (status = 401, description = "the code is unknown, used or expired")))]
pub async fn session(
    State(st): State<AppState>,
    body: axum::body::Bytes,
) -> ApiResult<Json<SessionResponse>> {
    let req: SessionRequest = parse_json(&body)?;
    if req.code.len() > 200 {
        return Err(ApiError::validation("code", "at most 200 characters"));
    }
    let uid = provision::redeem_code(&st.db, &req.code).await?;
    let (_, token) = issue_credential(&st.db, uid, "session", Some("lti")).await?;
    Ok(Json(SessionResponse {
        token,
        user: users::user_json(&st.db, uid).await?,
    }))
}

/// `POST /api/lti/platforms` (admin): register an LMS.
#[utoipa::path(post, path = "/api/lti/platforms", request_body = NewPlatform,
    responses((status = 201, body = Platform), (status = 403), (status = 422)))]
pub async fn add_platform(
    State(st): State<AppState>,
    user: CurrentUser,
    body: axum::body::Bytes,
) -> ApiResult<(StatusCode, Json<Platform>)> {
    user.require(Role::Admin)?;
    let req: NewPlatform = parse_json(&body)?;
    let p = platforms::add(&st.db, &req).await?;
    keys::jwks(&st.db).await?;
    Ok((StatusCode::CREATED, Json(p)))
}

/// `GET /api/lti/platforms` (admin)
#[utoipa::path(get, path = "/api/lti/platforms", responses((status = 200, body = [Platform]), (status = 403)))]
pub async fn list_platforms(
    State(st): State<AppState>,
    user: CurrentUser,
) -> ApiResult<Json<Vec<Platform>>> {
    user.require(Role::Admin)?;
    Ok(Json(platforms::list(&st.db).await?))
}

/// `POST /api/lti/courses/{id}/roster-sync`: read the LMS roster now.
#[utoipa::path(post, path = "/api/lti/courses/{id}/roster-sync",
    responses((status = 200, body = SyncReport), (status = 403), (status = 404), (status = 422, description = "the course is not linked to an LMS course"), (status = 502, description = "the LMS did not answer")))]
pub async fn roster_sync(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<SyncReport>> {
    if courses::access(&st.db, &user, id).await? != CourseAccess::Manage {
        return Err(ApiError::forbidden(
            "only the course's instructor or an admin syncs its roster",
        ));
    }
    Ok(Json(nrps::sync_course(&st.lti_service(), id).await?))
}
