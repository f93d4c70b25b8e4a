//! Accounts: creating users (the CLI, instructors, admins) and reading them.

use super::credentials::Role;
use super::passwords::PasswordPool;
use crate::lab::error::{ApiError, ApiResult};
use serde::Serialize;
use sqlx::SqlitePool;

pub use super::store::{
    insert_user, list_visible, user_id_by_name, user_json, LIST_ALL_SQL, LIST_TEACHING_SQL,
};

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
