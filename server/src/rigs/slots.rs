//! Rig time: instructors open bookable slots on a rig for a course or a student;
//! students book and cancel them; while a booked slot is in effect only its holder's
//! jobs start on that rig (see `queue::next_eligible`).

use crate::auth::{CurrentUser, Role};
use crate::courses::is_member;
use crate::db;
use crate::error::{parse_json, ApiError, ApiResult};
use crate::state::AppState;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::Json;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use sqlx::SqlitePool;

/// Longest slot (h).
const MAX_SLOT_H: i64 = 8;

#[derive(Debug, Clone, sqlx::FromRow)]
struct SlotRow {
    id: i64,
    rig: String,
    start_at: String,
    end_at: String,
    course_id: Option<i64>,
    student_id: Option<i64>,
    student: Option<String>,
    booked_by_id: Option<i64>,
    booked_by: Option<String>,
    created_by: i64,
}

const SELECT: &str = "SELECT s.id, s.rig, s.start_at, s.end_at, s.course_id, s.student_id, st.name AS student,
    s.booked_by AS booked_by_id, b.name AS booked_by, s.created_by
    FROM slots s LEFT JOIN users st ON st.id = s.student_id LEFT JOIN users b ON b.id = s.booked_by";

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Slot {
    pub id: i64,
    pub rig: String,
    pub start: String,
    pub end: String,
    pub course_id: Option<i64>,
    pub student: Option<String>,
    pub booked_by: Option<String>,
}

impl From<SlotRow> for Slot {
    fn from(r: SlotRow) -> Self {
        Self {
            id: r.id,
            rig: r.rig,
            start: r.start_at,
            end: r.end_at,
            course_id: r.course_id,
            student: r.student,
            booked_by: r.booked_by,
        }
    }
}

async fn slot_row(db: &SqlitePool, id: i64) -> ApiResult<SlotRow> {
    sqlx::query_as(&format!("{SELECT} WHERE s.id = ?"))
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or_else(|| ApiError::not_found("slot"))
}

/// May `user` book this slot?
async fn may_book(db: &SqlitePool, user: &CurrentUser, s: &SlotRow) -> ApiResult<bool> {
    Ok(match (s.course_id, s.student_id) {
        (_, Some(sid)) => sid == user.id,
        (Some(cid), None) => is_member(db, cid, user.id).await?,
        _ => false,
    })
}

/// May `user` see this slot?
async fn may_see(db: &SqlitePool, user: &CurrentUser, s: &SlotRow) -> ApiResult<bool> {
    Ok(user.role != Role::Student
        || s.booked_by_id == Some(user.id)
        || may_book(db, user, s).await?)
}

/// The slot in effect on a rig now (booked or not), as JSON.
pub async fn current_slot(db: &SqlitePool, rig: &str) -> ApiResult<Option<Value>> {
    let now = db::now();
    let row: Option<SlotRow> = sqlx::query_as(&format!(
        "{SELECT} WHERE s.rig = ? AND s.start_at <= ?2 AND s.end_at > ?2 LIMIT 1"
    ))
    .bind(rig)
    .bind(now)
    .fetch_optional(db)
    .await?;
    Ok(row.map(|r| serde_json::to_value(Slot::from(r)).unwrap_or_default()))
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
    let (s, e) = slot_times(&req.start, &req.end)?;
    let (course_id, student_id) = match (req.course_id, &req.student) {
        (Some(c), None) => {
            let c = crate::courses::course_json(&st.db, c)
                .await
                .map_err(|_| ApiError::validation("course_id", "no such course"))?;
            if !user.is_admin() && c.instructor.id != user.id {
                return Err(ApiError::validation("course_id", "not a course you teach"));
            }
            (Some(c.id), None)
        }
        (None, Some(name)) => match crate::users::user_id_by_name(&st.db, name).await? {
            // An instructor gives rig time only to students of their own courses.
            Some((id, Role::Student))
                if user.is_admin() || crate::courses::teaches(&st.db, user.id, id).await? =>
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
    let mut tx = st.db.begin().await?;
    refuse_overlap(&mut tx, &rig, &s, &e, None).await?;
    let id = sqlx::query(
        "INSERT INTO slots (rig, start_at, end_at, course_id, student_id, created_by) VALUES (?, ?, ?, ?, ?, ?)",
    )
    .bind(&rig)
    .bind(&s)
    .bind(&e)
    .bind(course_id)
    .bind(student_id)
    .bind(user.id)
    .execute(&mut *tx)
    .await?
    .last_insert_rowid();
    tx.commit().await?;
    Ok((
        StatusCode::CREATED,
        Json(slot_row(&st.db, id).await?.into()),
    ))
}

/// A slot's start and end, checked: RFC 3339, end after start, at most
/// [`MAX_SLOT_H`]; in the database's format.
fn slot_times(start: &str, end: &str) -> ApiResult<(String, String)> {
    let s = db::parse_time(start)
        .ok_or_else(|| ApiError::validation("start", "must be an RFC 3339 time"))?;
    let e = db::parse_time(end)
        .ok_or_else(|| ApiError::validation("end", "must be an RFC 3339 time"))?;
    if e <= s {
        return Err(ApiError::validation("end", "must be after start"));
    }
    if e - s > time::Duration::hours(MAX_SLOT_H) {
        return Err(ApiError::validation(
            "end",
            format!("a slot lasts at most {MAX_SLOT_H} h"),
        ));
    }
    Ok((db::fmt_time(s), db::fmt_time(e)))
}

/// Refuse `[start, end)` on `rig` if another slot (not `except`) overlaps it.
async fn refuse_overlap(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    rig: &str,
    start: &str,
    end: &str,
    except: Option<i64>,
) -> ApiResult<()> {
    let overlap: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM slots WHERE rig = ? AND start_at < ? AND end_at > ? AND id != ?",
    )
    .bind(rig)
    .bind(end)
    .bind(start)
    .bind(except.unwrap_or(-1))
    .fetch_one(&mut **tx)
    .await?;
    if overlap > 0 {
        return Err(ApiError::validation(
            "start",
            "overlaps another slot of this rig",
        ));
    }
    Ok(())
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
    let (s, e) = slot_times(&req.start, &req.end)?;
    let old = slot_row(&st.db, id).await?;
    if !user.is_admin() && old.created_by != user.id {
        return Err(ApiError::forbidden(
            "only the instructor who made the slot, or an admin, moves it",
        ));
    }
    let mut tx = st.db.begin().await?;
    refuse_overlap(&mut tx, &old.rig, &s, &e, Some(id)).await?;
    sqlx::query("UPDATE slots SET start_at = ?, end_at = ? WHERE id = ?")
        .bind(&s)
        .bind(&e)
        .bind(id)
        .execute(&mut *tx)
        .await?;
    tx.commit().await?;
    st.rigs.wake(&old.rig);
    Ok(Json(slot_row(&st.db, id).await?.into()))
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
    let rows: Vec<SlotRow> = sqlx::query_as(&format!(
        "{SELECT} WHERE s.rig = ? AND s.end_at > ? ORDER BY s.start_at"
    ))
    .bind(&rig)
    .bind(db::now())
    .fetch_all(&st.db)
    .await?;
    let mut out = Vec::new();
    for r in rows {
        if may_see(&st.db, &user, &r).await? {
            out.push(r.into());
        }
    }
    Ok(Json(out))
}

/// `POST /api/slots/{id}/book`
#[utoipa::path(post, path = "/api/slots/{id}/book", responses((status = 200, body = Slot), (status = 404), (status = 409)))]
pub async fn book(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<Slot>> {
    let s = slot_row(&st.db, id).await?;
    if !may_book(&st.db, &user, &s).await? {
        return Err(ApiError::not_found("slot"));
    }
    if s.end_at <= db::now() {
        return Err(ApiError::conflict("the slot is over"));
    }
    // Atomic: of two students booking at once, one wins.
    let r = sqlx::query("UPDATE slots SET booked_by = ? WHERE id = ? AND booked_by IS NULL")
        .bind(user.id)
        .bind(id)
        .execute(&st.db)
        .await?;
    if r.rows_affected() == 0 {
        return Err(ApiError::conflict("the slot is already booked"));
    }
    st.rigs.wake(&s.rig);
    Ok(Json(slot_row(&st.db, id).await?.into()))
}

/// `DELETE /api/slots/{id}/book`
#[utoipa::path(delete, path = "/api/slots/{id}/book", responses((status = 200, body = Slot), (status = 404)))]
pub async fn unbook(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<Slot>> {
    let s = slot_row(&st.db, id).await?;
    let allowed = s.booked_by_id == Some(user.id) || user.is_admin() || s.created_by == user.id;
    if !allowed {
        return Err(ApiError::not_found("booking"));
    }
    sqlx::query("UPDATE slots SET booked_by = NULL WHERE id = ?")
        .bind(id)
        .execute(&st.db)
        .await?;
    st.rigs.wake(&s.rig);
    Ok(Json(slot_row(&st.db, id).await?.into()))
}

/// `DELETE /api/slots/{id}`
#[utoipa::path(delete, path = "/api/slots/{id}", responses((status = 204), (status = 404)))]
pub async fn delete(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<StatusCode> {
    user.require(Role::Instructor)?;
    let s = slot_row(&st.db, id).await?;
    if !user.is_admin() && s.created_by != user.id {
        return Err(ApiError::forbidden(
            "only the instructor who made the slot, or an admin, deletes it",
        ));
    }
    sqlx::query("DELETE FROM slots WHERE id = ?")
        .bind(id)
        .execute(&st.db)
        .await?;
    st.rigs.wake(&s.rig);
    Ok(StatusCode::NO_CONTENT)
}
