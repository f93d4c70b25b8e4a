//! The `users` table: every query on accounts' rows (the API tokens' and sessions'
//! are in `tokens`).

use super::credentials::{CurrentUser, Role};
use super::users::User;
use crate::db;
use crate::lab::error::{ApiError, ApiResult};
use sqlx::SqlitePool;

/// Insert an account with its password hash (in a transaction or not); 409 if the
/// name is taken. Returns its id.
pub async fn insert_user<'e>(
    db: impl sqlx::SqliteExecutor<'e>,
    name: &str,
    hash: &str,
    role: Role,
) -> ApiResult<i64> {
    let res = sqlx::query(
        "INSERT INTO users (name, role, password_hash, created_at) VALUES (?, ?, ?, ?)",
    )
    .bind(name)
    .bind(role.as_str())
    .bind(hash)
    .bind(db::now())
    .execute(db)
    .await;
    match res {
        Ok(r) => Ok(r.last_insert_rowid()),
        Err(sqlx::Error::Database(e)) if e.is_unique_violation() => {
            Err(ApiError::conflict(format!("the name `{name}` is taken")).with_field("name"))
        }
        Err(e) => Err(e.into()),
    }
}

pub async fn user_json(db: &SqlitePool, id: i64) -> ApiResult<User> {
    sqlx::query_as("SELECT id, name, role, created_at FROM users WHERE id = ?")
        .bind(id)
        .fetch_optional(db)
        .await?
        .ok_or_else(|| ApiError::not_found("user"))
}

pub async fn user_id_by_name(db: &SqlitePool, name: &str) -> ApiResult<Option<(i64, Role)>> {
    let row: Option<(i64, String)> = sqlx::query_as("SELECT id, role FROM users WHERE name = ?")
        .bind(name)
        .fetch_optional(db)
        .await?;
    row.map(|(id, r)| Ok((id, r.parse().map_err(ApiError::internal)?)))
        .transpose()
}

/// An admin's page of users (?1 after, ?2 limit).
pub const LIST_ALL_SQL: &str =
    "SELECT id, name, role, created_at FROM users WHERE id > ?1 ORDER BY id LIMIT ?2";

/// An instructor's page of users (?1 instructor, ?2 after, ?3 limit).
pub const LIST_TEACHING_SQL: &str = "SELECT u.id, u.name, u.role, u.created_at FROM users u
    WHERE u.id > ?2 AND (u.id = ?1
       OR u.id IN (SELECT m.user_id FROM courses c JOIN course_members m ON m.course_id = c.id
                   WHERE c.instructor_id = ?1)
       OR (u.role = 'student' AND NOT EXISTS (SELECT 1 FROM course_members n WHERE n.user_id = u.id)))
    ORDER BY u.id LIMIT ?3";

/// A page of the users `user` may list, by id: those after `after`, at most
/// `limit`. Everyone for an admin; for an instructor, the students of their
/// courses, students in no course yet, and themself.
pub async fn list_visible(
    db: &SqlitePool,
    user: &CurrentUser,
    after: i64,
    limit: i64,
) -> ApiResult<Vec<User>> {
    Ok(if user.is_admin() {
        sqlx::query_as(LIST_ALL_SQL)
            .bind(after)
            .bind(limit)
            .fetch_all(db)
            .await?
    } else {
        sqlx::query_as(LIST_TEACHING_SQL)
            .bind(user.id)
            .bind(after)
            .bind(limit)
            .fetch_all(db)
            .await?
    })
}

/// The id and password hash of the account called `name`, if there is one.
pub async fn password_hash_of(
    db: &sqlx::SqlitePool,
    name: &str,
) -> ApiResult<Option<(i64, String)>> {
    Ok(
        sqlx::query_as("SELECT id, password_hash FROM users WHERE name = ?")
            .bind(name)
            .fetch_optional(db)
            .await?,
    )
}
