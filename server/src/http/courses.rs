//! Courses over HTTP (docs/api.md, "Courses").

use crate::http::error::parse_json;
use crate::http::page::Page;
use crate::http::state::AppState;
use crate::lab::accounts::users::User;
use crate::lab::accounts::{CurrentUser, Role};
use crate::lab::courses::{self, Course, CourseItem, RosterResult};
use crate::lab::error::{ApiError, ApiResult};
use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use axum::response::Response;
use axum::Json;
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes of courses and their members, merged into the server's router and its document by
/// `http::api`.
pub fn routes() -> OpenApiRouter<AppState> {
    crate::http::openapi::module(
        module_path!(),
        OpenApiRouter::new()
            .routes(routes!(create, list))
            .routes(routes!(get))
            .routes(routes!(add_member, members))
            .routes(routes!(import_roster)),
    )
}

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewCourse {
    pub name: String,
}

/// `POST /api/courses`
#[utoipa::path(post, path = "/api/courses", request_body = NewCourse, responses((status = 201, body = Course)))]
pub async fn create(
    State(st): State<AppState>,
    user: CurrentUser,
    body: axum::body::Bytes,
) -> ApiResult<(StatusCode, Json<Course>)> {
    user.require(Role::Instructor)?;
    let req: NewCourse = parse_json(&body)?;
    let id = courses::create(&st.db, user.id, &req.name).await?;
    Ok((
        StatusCode::CREATED,
        Json(courses::course_json(&st.db, id).await?),
    ))
}

#[derive(Deserialize)]
pub struct PageQuery {
    pub after: Option<String>,
    pub limit: Option<String>,
}

/// `GET /api/courses?after=ID&limit=N`: the courses the caller sees (teaches, is in;
/// all for an admin), by id, a page at a time (docs/api.md, "Pages").
#[utoipa::path(get, path = "/api/courses", responses((status = 200, body = [CourseItem])))]
pub async fn list(
    State(st): State<AppState>,
    user: CurrentUser,
    Query(q): Query<PageQuery>,
) -> ApiResult<Response> {
    let page = Page::parse(q.after.as_deref(), q.limit.as_deref(), 100, 500)?;
    let mut rows =
        courses::list_visible(&st.db, &user, page.after.unwrap_or(0), page.fetch()).await?;
    let next = page.cut(&mut rows, |c| c.id);
    Ok(page.respond(rows, next, "/api/courses", ""))
}

/// `GET /api/courses/{id}/members?after=ID&limit=N`: by user id, a page at a time.
#[utoipa::path(get, path = "/api/courses/{id}/members", responses((status = 200, body = [User]), (status = 404)))]
pub async fn members(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    Query(q): Query<PageQuery>,
) -> ApiResult<Response> {
    let page = Page::parse(q.after.as_deref(), q.limit.as_deref(), 200, 1000)?;
    let (instructor, _) = courses::course_head(&st.db, id).await?;
    if !(user.is_admin()
        || instructor == user.id
        || courses::is_member(&st.db, id, user.id).await?)
    {
        return Err(ApiError::not_found("course"));
    }
    let mut rows = courses::members(&st.db, id, page.after.unwrap_or(0), page.fetch()).await?;
    let next = page.cut(&mut rows, |u| u.id);
    Ok(page.respond(rows, next, &format!("/api/courses/{id}/members"), ""))
}

/// `GET /api/courses/{id}`
#[utoipa::path(get, path = "/api/courses/{id}", responses((status = 200, body = Course), (status = 404)))]
pub async fn get(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<Course>> {
    Ok(Json(courses::visible_course(&st.db, &user, id).await?))
}

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewMember {
    /// An existing student's name.
    pub user: String,
}

/// `POST /api/courses/{id}/members`
#[utoipa::path(post, path = "/api/courses/{id}/members", request_body = NewMember, responses((status = 200, body = Course)))]
pub async fn add_member(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    body: axum::body::Bytes,
) -> ApiResult<Json<Course>> {
    courses::managed_course(&st.db, &user, id).await?;
    let req: NewMember = parse_json(&body)?;
    courses::add_member(&st.db, id, &req.user).await?;
    Ok(Json(courses::course_json(&st.db, id).await?))
}

/// `POST /api/courses/{id}/roster` (text/csv `name,password`)
#[utoipa::path(post, path = "/api/courses/{id}/roster", request_body(content = String, content_type = "text/csv"),
    responses((status = 200, body = RosterResult), (status = 422)))]
pub async fn import_roster(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    body: String,
) -> ApiResult<Json<RosterResult>> {
    courses::managed_course(&st.db, &user, id).await?;
    Ok(Json(courses::import_roster(&st.db, id, &body).await?))
}
