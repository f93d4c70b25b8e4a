//! The `slots` table: rig time opened by instructors, booked by students.

use crate::lab::rigs::slots::SlotRow;
use sqlx::SqlitePool;

// The three reads below share their columns and joins (a fixed text each, since
// the query macros check each text as written).

/// A slot by id.
pub async fn by_id(db: &SqlitePool, id: i64) -> Result<Option<SlotRow>, sqlx::Error> {
    sqlx::query_as!(
        SlotRow,
        r#"SELECT s.id AS "id!", s.rig, s.start_at, s.end_at, s.course_id, s.student_id, st.name AS "student?",
    s.booked_by AS booked_by_id, b.name AS "booked_by?", s.created_by
    FROM slots s LEFT JOIN users st ON st.id = s.student_id LEFT JOIN users b ON b.id = s.booked_by
    WHERE s.id = ?"#,
        id
    )
    .fetch_optional(db)
    .await
}

/// The slot of `rig` in effect at `now` (booked or not).
pub async fn in_effect(
    db: &SqlitePool,
    rig: &str,
    now: &str,
) -> Result<Option<SlotRow>, sqlx::Error> {
    sqlx::query_as!(
        SlotRow,
        r#"SELECT s.id AS "id!", s.rig, s.start_at, s.end_at, s.course_id, s.student_id, st.name AS "student?",
    s.booked_by AS booked_by_id, b.name AS "booked_by?", s.created_by
    FROM slots s LEFT JOIN users st ON st.id = s.student_id LEFT JOIN users b ON b.id = s.booked_by
    WHERE s.rig = ?1 AND s.start_at <= ?2 AND s.end_at > ?2 LIMIT 1"#,
        rig,
        now
    )
    .fetch_optional(db)
    .await
}

/// The slots of `rig` that have not ended at `now`, by start.
pub async fn not_ended(db: &SqlitePool, rig: &str, now: &str) -> Result<Vec<SlotRow>, sqlx::Error> {
    sqlx::query_as!(
        SlotRow,
        r#"SELECT s.id AS "id!", s.rig, s.start_at, s.end_at, s.course_id, s.student_id, st.name AS "student?",
    s.booked_by AS booked_by_id, b.name AS "booked_by?", s.created_by
    FROM slots s LEFT JOIN users st ON st.id = s.student_id LEFT JOIN users b ON b.id = s.booked_by
    WHERE s.rig = ? AND s.end_at > ? ORDER BY s.start_at"#,
        rig,
        now
    )
    .fetch_all(db)
    .await
}

/// How many slots of `rig` but `except` overlap `[start, end)`.
pub async fn count_overlapping(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    rig: &str,
    start: &str,
    end: &str,
    except: i64,
) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar!(
        r#"SELECT COUNT(*) AS "n!: i64" FROM slots
           WHERE rig = ? AND start_at < ? AND end_at > ? AND id != ?"#,
        rig,
        end,
        start,
        except
    )
    .fetch_one(&mut **tx)
    .await
}

/// Insert a slot; its id.
pub async fn insert(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    rig: &str,
    (start, end): (&str, &str),
    (course_id, student_id): (Option<i64>, Option<i64>),
    created_by: i64,
) -> Result<i64, sqlx::Error> {
    Ok(sqlx::query!(
        "INSERT INTO slots (rig, start_at, end_at, course_id, student_id, created_by) VALUES (?, ?, ?, ?, ?, ?)",
        rig,
        start,
        end,
        course_id,
        student_id,
        created_by
    )
    .execute(&mut **tx)
    .await?
    .last_insert_rowid())
}

pub async fn set_times(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    id: i64,
    start: &str,
    end: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "UPDATE slots SET start_at = ?, end_at = ? WHERE id = ?",
        start,
        end,
        id
    )
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// Book slot `id` for `user_id` if no one has; whether it did.
pub async fn book(db: &SqlitePool, id: i64, user_id: i64) -> Result<bool, sqlx::Error> {
    let r = sqlx::query!(
        "UPDATE slots SET booked_by = ? WHERE id = ? AND booked_by IS NULL",
        user_id,
        id
    )
    .execute(db)
    .await?;
    Ok(r.rows_affected() > 0)
}

pub async fn unbook(db: &SqlitePool, id: i64) -> Result<(), sqlx::Error> {
    sqlx::query!("UPDATE slots SET booked_by = NULL WHERE id = ?", id)
        .execute(db)
        .await?;
    Ok(())
}

pub async fn delete(db: &SqlitePool, id: i64) -> Result<(), sqlx::Error> {
    sqlx::query!("DELETE FROM slots WHERE id = ?", id)
        .execute(db)
        .await?;
    Ok(())
}
