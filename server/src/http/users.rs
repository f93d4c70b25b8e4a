//! Accounts over HTTP: who am I, creating and listing users (docs/api.md, "Accounts").

use crate::http::error::parse_json;
use crate::http::page::Page;
use crate::http::state::AppState;
use crate::lab::accounts::users::{self, User};
use crate::lab::accounts::{CurrentUser, Role};
use crate::lab::error::{ApiError, ApiResult};
use axum::extract::{Query, State};
use axum::http::StatusCode;
use axum::Json;
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes of users, merged into the server's router and its document by
/// `http::api`.
pub fn routes() -> OpenApiRouter<AppState> {
    crate::http::openapi::module(
        module_path!(),
        OpenApiRouter::new()
            .routes(routes!(me))
            .routes(routes!(create, list)),
    )
}

/// `GET /api/me`
#[utoipa::path(get, path = "/api/me", responses((status = 200, body = User)))]
pub async fn me(State(st): State<AppState>, user: CurrentUser) -> ApiResult<Json<User>> {
    Ok(Json(users::user_json(&st.db, user.id).await?))
}

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewUser {
    pub name: String,
    pub password: String,
    pub role: Role,
}

/// `POST /api/users`: instructors create students; admins anyone.
#[utoipa::path(post, path = "/api/users", request_body = NewUser, responses((status = 201, body = User), (status = 403), (status = 409)))]
pub async fn create(
    State(st): State<AppState>,
    user: CurrentUser,
    body: axum::body::Bytes,
) -> ApiResult<(StatusCode, Json<User>)> {
    user.require(Role::Instructor)?;
    let req: NewUser = parse_json(&body)?;
    if req.role != Role::Student && !user.is_admin() {
        return Err(
            ApiError::forbidden("only an admin creates instructors and admins").with_field("role"),
        );
    }
    let id = users::create_user(&st.db, &req.name, &req.password, req.role).await?;
    Ok((
        StatusCode::CREATED,
        Json(users::user_json(&st.db, id).await?),
    ))
}

/// `GET /api/users?after=ID&limit=N`: by id, a page at a time (docs/api.md, "Pages").
#[utoipa::path(get, path = "/api/users", responses((status = 200, body = [User])))]
pub async fn list(
    State(st): State<AppState>,
    user: CurrentUser,
    Query(q): Query<PageQuery>,
) -> ApiResult<axum::response::Response> {
    user.require(Role::Instructor)?;
    let page = Page::parse(q.after.as_deref(), q.limit.as_deref(), 200, 1000)?;
    let mut rows =
        users::list_visible(&st.db, &user, page.after.unwrap_or(0), page.fetch()).await?;
    let next = page.cut(&mut rows, |u| u.id);
    Ok(page.respond(rows, next, "/api/users", ""))
}

#[derive(Deserialize)]
pub struct PageQuery {
    pub after: Option<String>,
    pub limit: Option<String>,
}
