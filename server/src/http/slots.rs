//! Rig time over HTTP: opening, moving, listing, booking and deleting slots
//! (docs/api.md, "Rig time").

use crate::http::error::parse_json;
use crate::http::state::AppState;
use crate::lab::accounts::{users, CurrentUser, Role};
use crate::lab::courses;
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::rigs::slots::{self, Slot};
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::Json;
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes of rig time, merged into the server's router and its document by
/// `http::api`.
pub fn routes() -> OpenApiRouter<AppState> {
    crate::http::openapi::module(
        module_path!(),
        OpenApiRouter::new()
            .routes(routes!(create, list))
            .routes(routes!(delete, move_slot))
            .routes(routes!(book, unbook)),
    )
}

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewSlot {
    pub start: String,
    pub end: String,
    pub course_id: Option<i64>,
    pub student: Option<String>,
}

/// `POST /api/rigs/{name}/slots`
#[utoipa::path(post, path = "/api/rigs/{name}/slots", request_body = NewSlot, responses((status = 201, body = Slot), (status = 422)))]
pub async fn create(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(rig): Path<String>,
    body: axum::body::Bytes,
) -> ApiResult<(StatusCode, Json<Slot>)> {
    user.require(Role::Instructor)?;
    st.rigs
        .get(&rig)
        .ok_or_else(|| ApiError::not_found("rig"))?;
    let req: NewSlot = parse_json(&body)?;
    let (s, e) = slots::slot_times(&req.start, &req.end)?;
    let (course_id, student_id) = match (req.course_id, &req.student) {
        (Some(c), None) => {
            let (instructor, _) = courses::course_head(&st.db, c)
                .await
                .map_err(|_| ApiError::validation("course_id", "no such course"))?;
            if !user.is_admin() && instructor != user.id {
                return Err(ApiError::validation("course_id", "not a course you teach"));
            }
            (Some(c), None)
        }
        (None, Some(name)) => match users::user_id_by_name(&st.db, name).await? {
            // An instructor gives rig time only to the students of their own courses.
            Some((id, Role::Student))
                if user.is_admin() || courses::teaches(&st.db, user.id, id).await? =>
            {
                (None, Some(id))
            }
            _ => {
                return Err(ApiError::validation(
                    "student",
                    "no such student in a course you teach",
                ))
            }
        },
        _ => {
            return Err(ApiError::validation(
                "course_id",
                "give exactly one of `course_id` and `student`",
            ))
        }
    };
    let id = slots::create(&st.db, &rig, (&s, &e), (course_id, student_id), user.id).await?;
    Ok((
        StatusCode::CREATED,
        Json(slots::slot_row(&st.db, id).await?.into()),
    ))
}

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MoveSlot {
    pub start: String,
    pub end: String,
}

/// `PATCH /api/slots/{id}`: move a slot in time. Its course or student and its
/// booking stay; the new times are checked as a new slot's are.
#[utoipa::path(patch, path = "/api/slots/{id}", request_body = MoveSlot,
    responses((status = 200, body = Slot), (status = 403), (status = 404), (status = 422)))]
pub async fn move_slot(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    body: axum::body::Bytes,
) -> ApiResult<Json<Slot>> {
    user.require(Role::Instructor)?;
    let req: MoveSlot = parse_json(&body)?;
    let (s, e) = slots::slot_times(&req.start, &req.end)?;
    let old = slots::slot_row(&st.db, id).await?;
    if !user.is_admin() && old.created_by != user.id {
        return Err(ApiError::forbidden(
            "only the instructor who made the slot, or an admin, moves it",
        ));
    }
    slots::move_to(&st.db, id, &old.rig, &s, &e).await?;
    st.rigs.wake(&old.rig);
    Ok(Json(slots::slot_row(&st.db, id).await?.into()))
}

/// `GET /api/rigs/{name}/slots`
#[utoipa::path(get, path = "/api/rigs/{name}/slots", responses((status = 200, body = [Slot])))]
pub async fn list(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(rig): Path<String>,
) -> ApiResult<Json<Vec<Slot>>> {
    st.rigs
        .get(&rig)
        .ok_or_else(|| ApiError::not_found("rig"))?;
    Ok(Json(slots::upcoming_visible(&st.db, &rig, &user).await?))
}

/// `POST /api/slots/{id}/book`
#[utoipa::path(post, path = "/api/slots/{id}/book", responses((status = 200, body = Slot), (status = 404), (status = 409)))]
pub async fn book(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<Slot>> {
    let s = slots::slot_row(&st.db, id).await?;
    if !slots::may_book(&st.db, &user, &s).await? {
        return Err(ApiError::not_found("slot"));
    }
    slots::book(&st.db, &s, &user).await?;
    st.rigs.wake(&s.rig);
    Ok(Json(slots::slot_row(&st.db, id).await?.into()))
}

/// `DELETE /api/slots/{id}/book`
#[utoipa::path(delete, path = "/api/slots/{id}/book", responses((status = 200, body = Slot), (status = 404)))]
pub async fn unbook(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<Slot>> {
    let s = slots::slot_row(&st.db, id).await?;
    let allowed = s.booked_by_id == Some(user.id) || user.is_admin() || s.created_by == user.id;
    if !allowed {
        return Err(ApiError::not_found("booking"));
    }
    slots::unbook(&st.db, id).await?;
    st.rigs.wake(&s.rig);
    Ok(Json(slots::slot_row(&st.db, id).await?.into()))
}

/// `DELETE /api/slots/{id}`
#[utoipa::path(delete, path = "/api/slots/{id}", responses((status = 204), (status = 404)))]
pub async fn delete(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<StatusCode> {
    user.require(Role::Instructor)?;
    let s = slots::slot_row(&st.db, id).await?;
    if !user.is_admin() && s.created_by != user.id {
        return Err(ApiError::forbidden(
            "only the instructor who made the slot, or an admin, deletes it",
        ));
    }
    slots::delete(&st.db, id).await?;
    st.rigs.wake(&s.rig);
    Ok(StatusCode::NO_CONTENT)
}
