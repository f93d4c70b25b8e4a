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
use axum::routing::{any, delete, get, post};
use axum::Router;
use state::AppState;
use std::path::Path;
use tower_http::compression::CompressionLayer;
use tower_http::services::{ServeDir, ServeFile};

/// The whole application. Around the routes, innermost first: the cross-site
/// check (before any handler runs), the rewrite of the framework's plain-text
/// errors into the JSON shape, and compression (outermost, so that the rewrite
/// reads plain bodies).
pub fn router(state: AppState) -> Router {
    let web_dir = state.config.web_dir.clone();
    let origins = csrf::OriginPolicy {
        public_origin: state.config.public_origin.clone(),
    };
    api_routes()
        .merge(extra_routes())
        .route("/api/openapi.json", get(openapi::document))
        .route("/api/{*rest}", any(api_not_found))
        .fallback_service(web(&web_dir))
        .layer(axum::middleware::from_fn_with_state(origins, csrf::check))
        .layer(axum::middleware::from_fn(json_errors::rewrite))
        // What an LMS posts from its own site (LTI's login and launch): outside
        // the cross-site check, each authenticated by what it carries (lti.rs).
        .merge(lti::lms_routes())
        .layer(compression())
        .with_state(state)
}

/// Responses compressed as the client accepts (`Accept-Encoding`: zstd or gzip):
/// recordings and JSON lists shrink 5-20x. Bodies under 32 bytes, images and
/// WebSocket upgrades pass as they are (tower-http's default predicate).
fn compression() -> CompressionLayer {
    CompressionLayer::new().zstd(true).gzip(true)
}

/// The routes of this module's API (docs/api.md).
fn api_routes() -> Router<AppState> {
    Router::new()
        .route("/api/login", post(auth::login))
        .route("/api/logout", post(auth::logout))
        .route("/api/tokens", post(tokens::create).get(tokens::list))
        .route("/api/tokens/{id}", delete(tokens::revoke))
        .route(
            "/api/users/{id}/login-pause",
            delete(auth::lift_login_pause),
        )
        .route("/api/me", get(users::me))
        .route("/api/users", post(users::create).get(users::list))
        .route("/api/courses", post(courses::create).get(courses::list))
        .route("/api/courses/{id}", get(courses::get))
        .route(
            "/api/courses/{id}/members",
            post(courses::add_member).get(courses::members),
        )
        .route("/api/courses/{id}/roster", post(courses::import_roster))
        .route("/api/rigs", get(rigs::list))
        .route("/api/rigs/{name}", axum::routing::patch(rigs::patch))
        .route(
            "/api/rigs/{name}/slots",
            post(slots::create).get(slots::list),
        )
        .route("/api/rigs/{name}/live", get(live::rig_live))
        .route(
            "/api/slots/{id}",
            delete(slots::delete).patch(slots::move_slot),
        )
        .route(
            "/api/slots/{id}/book",
            post(slots::book).delete(slots::unbook),
        )
        .route("/api/jobs", post(jobs::submit).get(jobs::list))
        .route("/api/jobs/{id}", get(jobs::get))
        .route("/api/jobs/{id}/cancel", post(jobs::cancel))
        .route("/api/jobs/{id}/recording.csv", get(jobs::recording_csv))
        .route("/api/jobs/{id}/recording.json", get(jobs::recording_json))
        .route("/api/jobs/{id}/live", get(live::job_live))
}

/// Routes other modules add (grading, diagnosis): one `.merge(...)` line each.
pub fn extra_routes() -> Router<AppState> {
    Router::new()
        .merge(grading::routes())
        .merge(diagnosis::routes())
        .merge(agent::routes())
        .merge(lti::routes())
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
