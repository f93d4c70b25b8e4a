//! The `users` and `credentials` tables: every query on accounts' rows and on
//! their sessions' and API tokens' rows (what a credential means is in `tokens`).
//! The two list queries sit in `sql/` (the query-plan test reads them too).

use super::credentials::{CurrentUser, Role};
use super::tokens::TokenInfo;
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
    let role = role.as_str();
    let now = db::now();
    let res = sqlx::query!(
        "INSERT INTO users (name, role, password_hash, created_at) VALUES (?, ?, ?, ?)",
        name,
        role,
        hash,
        now
    )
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
    sqlx::query_as!(
        User,
        r#"SELECT id AS "id!", name, role, created_at FROM users WHERE id = ?"#,
        id
    )
    .fetch_optional(db)
    .await?
    .ok_or_else(|| ApiError::not_found("user"))
}

pub async fn user_id_by_name(db: &SqlitePool, name: &str) -> ApiResult<Option<(i64, Role)>> {
    let row = sqlx::query!(
        r#"SELECT id AS "id!", role FROM users WHERE name = ?"#,
        name
    )
    .fetch_optional(db)
    .await?;
    row.map(|r| Ok((r.id, r.role.parse().map_err(ApiError::internal)?)))
        .transpose()
}

/// An admin's page of users (?1 after, ?2 limit).
pub const LIST_ALL_SQL: &str = include_str!("sql/users_list_all.sql");

/// An instructor's page of users (?1 instructor, ?2 after, ?3 limit).
pub const LIST_TEACHING_SQL: &str = include_str!("sql/users_list_teaching.sql");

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
        sqlx::query_file_as!(
            User,
            "src/lab/accounts/sql/users_list_all.sql",
            after,
            limit
        )
        .fetch_all(db)
        .await?
    } else {
        sqlx::query_file_as!(
            User,
            "src/lab/accounts/sql/users_list_teaching.sql",
            user.id,
            after,
            limit
        )
        .fetch_all(db)
        .await?
    })
}

/// The id and password hash of the account called `name`, if there is one.
pub async fn password_hash_of(
    db: &sqlx::SqlitePool,
    name: &str,
) -> ApiResult<Option<(i64, String)>> {
    let row = sqlx::query!(
        r#"SELECT id AS "id!", password_hash FROM users WHERE name = ?"#,
        name
    )
    .fetch_optional(db)
    .await?;
    Ok(row.map(|r| (r.id, r.password_hash)))
}

/// A live credential's row with its user's, found by its secret's hash.
pub struct CredentialRow {
    pub id: i64,
    pub kind: String,
    pub last_used_at: Option<String>,
    pub user_id: i64,
    pub name: String,
    pub role: String,
}

/// Store a credential (the secret's hash only; `expires_at` `None`: it never
/// expires) in a transaction or not; returns its id.
pub async fn insert_credential<'e>(
    db: impl sqlx::SqliteExecutor<'e>,
    user_id: i64,
    kind: &str,
    secret_sha256: &str,
    label: Option<&str>,
    expires_at: Option<&str>,
) -> Result<i64, sqlx::Error> {
    let now = db::now();
    Ok(sqlx::query!(
        "INSERT INTO credentials (user_id, kind, secret_sha256, label, created_at, expires_at)
         VALUES (?, ?, ?, ?, ?, ?)",
        user_id,
        kind,
        secret_sha256,
        label,
        now,
        expires_at
    )
    .execute(db)
    .await?
    .last_insert_rowid())
}

/// The credential whose secret hashes to `secret_sha256`, unexpired at `now`.
pub async fn live_credential(
    db: &SqlitePool,
    secret_sha256: &str,
    now: &str,
) -> Result<Option<CredentialRow>, sqlx::Error> {
    sqlx::query_as!(
        CredentialRow,
        r#"SELECT c.id AS "id!", c.kind, c.last_used_at, u.id AS "user_id!", u.name, u.role
         FROM credentials c JOIN users u ON u.id = c.user_id
         WHERE c.secret_sha256 = ? AND (c.expires_at IS NULL OR c.expires_at > ?)"#,
        secret_sha256,
        now
    )
    .fetch_optional(db)
    .await
}

/// Note a credential's use at `at`.
pub async fn set_credential_used(db: &SqlitePool, id: i64, at: &str) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "UPDATE credentials SET last_used_at = ? WHERE id = ?",
        at,
        id
    )
    .execute(db)
    .await?;
    Ok(())
}

/// The API tokens of `user_id` unexpired at `now`, oldest first.
pub async fn live_tokens(
    db: &SqlitePool,
    user_id: i64,
    now: &str,
) -> Result<Vec<TokenInfo>, sqlx::Error> {
    sqlx::query_as!(
        TokenInfo,
        r#"SELECT id AS "id!", label, created_at, expires_at, last_used_at FROM credentials
         WHERE user_id = ? AND kind = 'token' AND (expires_at IS NULL OR expires_at > ?)
         ORDER BY id"#,
        user_id,
        now
    )
    .fetch_all(db)
    .await
}

/// How many API tokens of `user_id` are unexpired at `now`.
pub async fn count_live_tokens(
    db: &SqlitePool,
    user_id: i64,
    now: &str,
) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar!(
        r#"SELECT COUNT(*) AS "n!: i64" FROM credentials
         WHERE user_id = ? AND kind = 'token' AND (expires_at IS NULL OR expires_at > ?)"#,
        user_id,
        now
    )
    .fetch_one(db)
    .await
}

/// Delete API token `id` if `owner` holds it (any owner when `None`); how many rows.
pub async fn delete_token(
    db: &SqlitePool,
    id: i64,
    owner: Option<i64>,
) -> Result<u64, sqlx::Error> {
    Ok(sqlx::query!(
        "DELETE FROM credentials WHERE id = ?1 AND kind = 'token' AND (?2 IS NULL OR user_id = ?2)",
        id,
        owner
    )
    .execute(db)
    .await?
    .rows_affected())
}

/// Delete the credential whose secret hashes to `secret_sha256`.
pub async fn delete_credential_by_secret(
    db: &SqlitePool,
    secret_sha256: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "DELETE FROM credentials WHERE secret_sha256 = ?",
        secret_sha256
    )
    .execute(db)
    .await?;
    Ok(())
}

/// Delete the credentials expired at `now`; how many.
pub async fn delete_expired_credentials(db: &SqlitePool, now: &str) -> Result<u64, sqlx::Error> {
    Ok(sqlx::query!(
        "DELETE FROM credentials WHERE expires_at IS NOT NULL AND expires_at <= ?",
        now
    )
    .execute(db)
    .await?
    .rows_affected())
}
