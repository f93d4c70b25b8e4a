//! Courses over HTTP (docs/api.md, "Courses").

use crate::http::error::parse_json;
use crate::http::state::AppState;
use crate::lab::accounts::{CurrentUser, Role};
use crate::lab::courses::{self, Course, RosterResult};
use crate::lab::error::ApiResult;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::Json;
use serde::Deserialize;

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

/// `GET /api/courses`
#[utoipa::path(get, path = "/api/courses", responses((status = 200, body = [Course])))]
pub async fn list(State(st): State<AppState>, user: CurrentUser) -> ApiResult<Json<Vec<Course>>> {
    Ok(Json(courses::list_visible(&st.db, &user).await?))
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
