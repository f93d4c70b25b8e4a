//! Accounts: creating users (the CLI, instructors, admins) and reading them.

use crate::auth::{CurrentUser, Role};
use crate::db;
use crate::error::{parse_json, ApiError, ApiResult};
use crate::state::AppState;
use axum::extract::State;
use axum::http::StatusCode;
use axum::Json;
use serde::{Deserialize, Serialize};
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

/// Create an account; 409 if the name is taken. Returns its id.
pub async fn create_user(
    db: &SqlitePool,
    name: &str,
    password: &str,
    role: Role,
) -> ApiResult<i64> {
    validate_name("name", name)?;
    validate_password("password", password)?;
    let hash = crate::passwords::PasswordPool::global()
        .hash(password.to_string())
        .await?;
    insert_user(db, name, &hash, role).await
}

/// Insert an account with its password hash; 409 if the name is taken.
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

/// `GET /api/me`
#[utoipa::path(get, path = "/api/me", responses((status = 200, body = User)))]
pub async fn me(State(st): State<AppState>, user: CurrentUser) -> ApiResult<Json<User>> {
    Ok(Json(user_json(&st.db, user.id).await?))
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
    let id = create_user(&st.db, &req.name, &req.password, req.role).await?;
    Ok((StatusCode::CREATED, Json(user_json(&st.db, id).await?)))
}

/// `GET /api/users`
#[utoipa::path(get, path = "/api/users", responses((status = 200, body = [User])))]
pub async fn list(State(st): State<AppState>, user: CurrentUser) -> ApiResult<Json<Vec<User>>> {
    user.require(Role::Instructor)?;
    let rows = if user.is_admin() {
        sqlx::query_as("SELECT id, name, role, created_at FROM users ORDER BY id")
            .fetch_all(&st.db)
            .await?
    } else {
        sqlx::query_as(
            "SELECT DISTINCT u.id, u.name, u.role, u.created_at FROM users u
             LEFT JOIN course_members m ON m.user_id = u.id
             LEFT JOIN courses c ON c.id = m.course_id
             WHERE c.instructor_id = ?1 OR u.id = ?1 OR (u.role = 'student' AND m.user_id IS NULL)
             ORDER BY u.id",
        )
        .bind(user.id)
        .fetch_all(&st.db)
        .await?
    };
    Ok(Json(rows))
}
