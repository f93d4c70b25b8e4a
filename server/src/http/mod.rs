//! The HTTP layer (axum lives here only): the router, the API under `/api`, the web
//! UI's built files everywhere else. Handlers parse, check who asks, call the lab
//! and render; the lab does the work.

pub mod agent;
pub mod auth;
pub mod courses;
pub mod csrf;
pub mod diagnosis;
pub mod error;
pub mod extract;
pub mod grading;
pub mod jobs;
pub mod json_errors;
pub mod live;
pub mod lti;
pub mod openapi;
pub mod page;
pub mod rigs;
pub mod slots;
pub mod state;
pub mod tokens;
pub mod users;
pub mod ws_limits;

use axum::http::StatusCode;
use axum::response::{Html, IntoResponse};
use axum::routing::{any, get};
use axum::Router;
use state::AppState;
use std::path::Path;
use tower_http::compression::CompressionLayer;
use tower_http::services::{ServeDir, ServeFile};
use utoipa_axum::router::OpenApiRouter;

/// The whole application. Around the routes, innermost first: the cross-site
/// check (before any handler runs), the rewrite of the framework's plain-text
/// errors into the JSON shape, and compression (outermost, so that the rewrite
/// reads plain bodies).
pub fn router(state: AppState) -> Router {
    let web_dir = state.config.web_dir.clone();
    let origins = csrf::OriginPolicy {
        public_origin: state.config.public_origin.clone(),
    };
    let (documented, api) = api().split_for_parts();
    documented
        .merge(undocumented::api(openapi::document(api)))
        .fallback_service(web(&web_dir))
        .layer(axum::middleware::from_fn_with_state(origins, csrf::check))
        .layer(axum::middleware::from_fn(json_errors::rewrite))
        // What an LMS posts from its own site (LTI's login and launch): outside
        // the cross-site check, each authenticated by what it carries (lti.rs).
        .merge(undocumented::lms())
        .layer(compression())
        .with_state(state)
}

/// Responses compressed as the client accepts (`Accept-Encoding`: zstd or gzip):
/// recordings and JSON lists shrink 5-20x. Bodies under 32 bytes, images and
/// WebSocket upgrades pass as they are (tower-http's default predicate).
fn compression() -> CompressionLayer {
    CompressionLayer::new().zstd(true).gzip(true)
}

/// The API (docs/api.md): every route here is in the OpenAPI document, from the
/// same list. Each module lists its routes with `routes!(...)` (one call per path,
/// the handlers' `#[utoipa::path]` naming path and method).
fn api() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .merge(auth::routes())
        .merge(tokens::routes())
        .merge(users::routes())
        .merge(courses::routes())
        .merge(rigs::routes())
        .merge(slots::routes())
        .merge(jobs::routes())
        .merge(grading::routes())
        .merge(diagnosis::routes())
        .merge(agent::routes())
        .merge(lti::routes())
}

/// The routes deliberately outside the OpenAPI document, all of them here (a test,
/// `tests/it/router.rs`, holds the list): no JSON API to describe.
mod undocumented {
    use super::*;

    /// Under `/api`, inside the cross-site check and the JSON errors:
    /// - the live views' WebSocket upgrades (docs/api.md "Live"): a stream of
    ///   frames, not a request and an answer;
    /// - the document itself;
    /// - any other `/api` path: the JSON 404 (not the web UI's page).
    pub(super) fn api(doc: utoipa::openapi::OpenApi) -> Router<AppState> {
        let doc = std::sync::Arc::new(doc);
        Router::new()
            .route("/api/rigs/{name}/live", get(live::rig_live))
            .route("/api/jobs/{id}/live", get(live::job_live))
            .route("/api/openapi.json", get(move || openapi_json(doc.clone())))
            .route("/api/{*rest}", any(api_not_found))
    }

    /// The endpoints an LMS sends the browser to (docs/lti.md): HTML pages and
    /// form posts from the LMS's site, merged by `router` outside the cross-site
    /// check and the JSON error rewrite (lti.rs says why).
    pub(super) fn lms() -> Router<AppState> {
        Router::new()
            .route("/lti/login", get(lti::login_get).post(lti::login_post))
            .route("/lti/launch", axum::routing::post(lti::launch_post))
            .route("/lti/jwks", get(lti::jwks))
            .route("/lti/config", get(lti::config_page))
            .route("/lti/deep-link", axum::routing::post(lti::deep_link_pick))
    }

    async fn openapi_json(
        doc: std::sync::Arc<utoipa::openapi::OpenApi>,
    ) -> axum::Json<utoipa::openapi::OpenApi> {
        axum::Json(utoipa::openapi::OpenApi::clone(&doc))
    }
}

async fn api_not_found() -> crate::lab::error::ApiError {
    crate::lab::error::ApiError::not_found("API endpoint")
}

/// The built web UI, unknown paths falling back to its `index.html` (client-side
/// routing); a small built-in page when the UI is not built.
fn web(dir: &Path) -> Router {
    if dir.join("index.html").is_file() {
        Router::new()
            .fallback_service(ServeDir::new(dir).fallback(ServeFile::new(dir.join("index.html"))))
    } else {
        Router::new().fallback(|| async { (StatusCode::OK, Html(BUILTIN_PAGE)).into_response() })
    }
}

const BUILTIN_PAGE: &str = r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>cart-pendulum lab</title></head>
<body style="font-family: sans-serif; max-width: 40em; margin: 2em auto">
<h1>Cart-pendulum remote lab</h1>
<p>The web UI is not built on this server (<code>web/dist</code> is missing).
The API is up: see <a href="/api/openapi.json">/api/openapi.json</a>.</p>
</body></html>"#;
