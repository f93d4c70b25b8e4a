//! Accounts: creating users (the CLI, instructors, admins) and reading them.

use super::credentials::{CurrentUser, Role};
use super::passwords::PasswordPool;
use crate::db;
use crate::lab::error::{ApiError, ApiResult};
use serde::Serialize;
use sqlx::SqlitePool;

/// A user as the API shows it.
#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct User {
    pub id: i64,
    pub name: String,
    pub role: String,
    pub created_at: String,
}

/// Check a user name: 1-64 of `A-Z a-z 0-9 . _ -`.
pub fn validate_name(field: &str, name: &str) -> ApiResult<()> {
    if name.is_empty() || name.len() > 64 {
        return Err(ApiError::validation(field, "must be 1 to 64 characters"));
    }
    if !name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
    {
        return Err(ApiError::validation(
            field,
            "may hold only A-Z, a-z, 0-9, `.`, `_` and `-`",
        ));
    }
    Ok(())
}

pub fn validate_password(field: &str, pw: &str) -> ApiResult<()> {
    if pw.chars().count() < 8 {
        return Err(ApiError::validation(field, "must be at least 8 characters"));
    }
    if pw.len() > 1024 {
        return Err(ApiError::validation(field, "must be at most 1024 bytes"));
    }
    Ok(())
}

/// Create an account; 409 if the name is taken. Returns its id. The password is
/// hashed on the bounded pool (503 `busy` when it is full).
pub async fn create_user(
    db: &SqlitePool,
    name: &str,
    password: &str,
    role: Role,
) -> ApiResult<i64> {
    validate_name("name", name)?;
    validate_password("password", password)?;
    let hash = PasswordPool::global().hash(password.to_string()).await?;
    insert_user(db, name, &hash, role).await
}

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
