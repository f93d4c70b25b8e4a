//! Rig time: instructors open bookable slots on a rig for a course or a student;
//! students book and cancel them; while a booked slot is in effect only its holder's
//! jobs start on that rig (see `queue::next_eligible`).

use super::store::slots as store;
use crate::db;
use crate::lab::accounts::{CurrentUser, Role};
use crate::lab::courses::is_member;
use crate::lab::error::{ApiError, ApiResult};
use serde::Serialize;
use serde_json::Value;
use sqlx::SqlitePool;

/// Longest slot (h).
const MAX_SLOT_H: i64 = 8;

#[derive(Debug, Clone)]
pub struct SlotRow {
    pub id: i64,
    pub rig: String,
    pub start_at: String,
    pub end_at: String,
    pub course_id: Option<i64>,
    pub student_id: Option<i64>,
    pub student: Option<String>,
    pub booked_by_id: Option<i64>,
    pub booked_by: Option<String>,
    pub created_by: i64,
}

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

/// A slot by id; 404 if there is none.
pub async fn slot_row(db: &SqlitePool, id: i64) -> ApiResult<SlotRow> {
    store::by_id(db, id)
        .await?
        .ok_or_else(|| ApiError::not_found("slot"))
}

/// May `user` book this slot?
pub async fn may_book(db: &SqlitePool, user: &CurrentUser, s: &SlotRow) -> ApiResult<bool> {
    Ok(match (s.course_id, s.student_id) {
        (_, Some(sid)) => sid == user.id,
        (Some(cid), None) => is_member(db, cid, user.id).await?,
        _ => false,
    })
}

/// May `user` see this slot?
pub async fn may_see(db: &SqlitePool, user: &CurrentUser, s: &SlotRow) -> ApiResult<bool> {
    Ok(user.role != Role::Student
        || s.booked_by_id == Some(user.id)
        || may_book(db, user, s).await?)
}

/// The slot in effect on a rig now (booked or not), as JSON.
pub async fn current_slot(db: &SqlitePool, rig: &str) -> ApiResult<Option<Value>> {
    let row = store::in_effect(db, rig, &db::now()).await?;
    Ok(row.map(|r| serde_json::to_value(Slot::from(r)).unwrap_or_default()))
}

/// A slot's start and end, checked: RFC 3339, end after start, at most
/// [`MAX_SLOT_H`]; in the database's format.
pub fn slot_times(start: &str, end: &str) -> ApiResult<(String, String)> {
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
    let overlap = store::count_overlapping(tx, rig, start, end, except.unwrap_or(-1)).await?;
    if overlap > 0 {
        return Err(ApiError::validation(
            "start",
            "overlaps another slot of this rig",
        ));
    }
    Ok(())
}

/// Open a slot `[start, end)` on `rig` for a course or a student (checked times,
/// no overlap with another slot of the rig); returns its id.
pub async fn create(
    db: &SqlitePool,
    rig: &str,
    (start, end): (&str, &str),
    (course_id, student_id): (Option<i64>, Option<i64>),
    created_by: i64,
) -> ApiResult<i64> {
    let mut tx = crate::db::begin_write(db).await?;
    refuse_overlap(&mut tx, rig, start, end, None).await?;
    let id = store::insert(
        &mut tx,
        rig,
        (start, end),
        (course_id, student_id),
        created_by,
    )
    .await?;
    tx.commit().await?;
    Ok(id)
}

/// Move a slot of `rig` to `[start, end)`, refusing an overlap with another one.
pub async fn move_to(db: &SqlitePool, id: i64, rig: &str, start: &str, end: &str) -> ApiResult<()> {
    let mut tx = crate::db::begin_write(db).await?;
    refuse_overlap(&mut tx, rig, start, end, Some(id)).await?;
    store::set_times(&mut tx, id, start, end).await?;
    tx.commit().await?;
    Ok(())
}

/// The slots of a rig that have not ended, by start, that `user` may see.
pub async fn upcoming_visible(
    db: &SqlitePool,
    rig: &str,
    user: &CurrentUser,
) -> ApiResult<Vec<Slot>> {
    let rows = store::not_ended(db, rig, &db::now()).await?;
    let mut out = Vec::new();
    for r in rows {
        if may_see(db, user, &r).await? {
            out.push(r.into());
        }
    }
    Ok(out)
}

/// Book a slot for `user` (who may book it); atomic: of two students booking at
/// once, one wins, the other gets 409.
pub async fn book(db: &SqlitePool, s: &SlotRow, user: &CurrentUser) -> ApiResult<()> {
    if s.end_at <= db::now() {
        return Err(ApiError::conflict("the slot is over"));
    }
    if !store::book(db, s.id, user.id).await? {
        return Err(ApiError::conflict("the slot is already booked"));
    }
    Ok(())
}

/// Free a slot's booking.
pub async fn unbook(db: &SqlitePool, id: i64) -> ApiResult<()> {
    Ok(store::unbook(db, id).await?)
}

/// Delete a slot.
pub async fn delete(db: &SqlitePool, id: i64) -> ApiResult<()> {
    Ok(store::delete(db, id).await?)
}
