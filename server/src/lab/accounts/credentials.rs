//! Who is asking: argon2id passwords, session cookies for the browser (HttpOnly,
//! SameSite=Lax) and bearer API tokens for scripts. Only the SHA-256 of a session
//! or token secret is stored, so a leaked database reveals no usable credential.

use crate::db;
use crate::lab::error::{ApiError, ApiResult};
use argon2::password_hash::{
    rand_core::OsRng, PasswordHash, PasswordHasher, PasswordVerifier, SaltString,
};
use argon2::Argon2;
use base64::Engine;
use rand::RngCore;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// How long a session lasts.
pub const SESSION_DAYS: i64 = 7;

/// A user's role.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    Student,
    Instructor,
    Admin,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Student => "student",
            Role::Instructor => "instructor",
            Role::Admin => "admin",
        }
    }
}

impl std::str::FromStr for Role {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "student" => Ok(Role::Student),
            "instructor" => Ok(Role::Instructor),
            "admin" => Ok(Role::Admin),
            _ => Err(format!("unknown role `{s}` (student, instructor, admin)")),
        }
    }
}

/// The authenticated caller (`http::extract` finds it, answering 401 itself).
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct CurrentUser {
    pub id: i64,
    pub name: String,
    pub role: Role,
}

impl CurrentUser {
    /// 403 unless the caller has at least `role` (student < instructor < admin).
    pub fn require(&self, role: Role) -> ApiResult<()> {
        if self.role >= role {
            Ok(())
        } else {
            Err(ApiError::forbidden(format!(
                "this needs the {} role",
                role.as_str()
            )))
        }
    }

    pub fn is_admin(&self) -> bool {
        self.role == Role::Admin
    }
}

/// Look a session or token secret up.
pub async fn user_for_secret(
    db: &sqlx::SqlitePool,
    secret: &str,
) -> ApiResult<Option<CurrentUser>> {
    let row: Option<(i64, String, String)> = sqlx::query_as(
        "SELECT u.id, u.name, u.role FROM credentials c JOIN users u ON u.id = c.user_id
         WHERE c.secret_sha256 = ? AND (c.expires_at IS NULL OR c.expires_at > ?)",
    )
    .bind(sha256_hex(secret))
    .bind(db::now())
    .fetch_optional(db)
    .await?;
    row.map(|(id, name, role)| {
        let role = role.parse().map_err(ApiError::internal)?;
        Ok(CurrentUser { id, name, role })
    })
    .transpose()
}

pub fn sha256_hex(s: &str) -> String {
    hex::encode(Sha256::digest(s.as_bytes()))
}

/// A fresh random secret (256 bits, URL-safe).
fn new_secret(prefix: &str) -> String {
    let mut b = [0u8; 32];
    rand::thread_rng().fill_bytes(&mut b);
    format!(
        "{prefix}{}",
        base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(b)
    )
}

/// Hash a password with argon2id (the crate's default parameters).
pub fn hash_password(password: &str) -> Result<String, ApiError> {
    let salt = SaltString::generate(&mut OsRng);
    Argon2::default()
        .hash_password(password.as_bytes(), &salt)
        .map(|h| h.to_string())
        .map_err(ApiError::internal)
}

pub fn verify_password(password: &str, hash: &str) -> bool {
    PasswordHash::new(hash)
        .map(|h| {
            Argon2::default()
                .verify_password(password.as_bytes(), &h)
                .is_ok()
        })
        .unwrap_or(false)
}

/// Store a new credential for `user_id`; returns (row id, secret).
pub async fn issue_credential(
    db: &sqlx::SqlitePool,
    user_id: i64,
    kind: &str,
    label: Option<&str>,
) -> ApiResult<(i64, String)> {
    let secret = new_secret(if kind == "token" { "cpl_" } else { "" });
    let expires = (kind == "session").then(|| {
        db::fmt_time(time::OffsetDateTime::now_utc() + time::Duration::days(SESSION_DAYS))
    });
    let id = sqlx::query(
        "INSERT INTO credentials (user_id, kind, secret_sha256, label, created_at, expires_at)
         VALUES (?, ?, ?, ?, ?, ?)",
    )
    .bind(user_id)
    .bind(kind)
    .bind(sha256_hex(&secret))
    .bind(label)
    .bind(db::now())
    .bind(expires)
    .execute(db)
    .await?
    .last_insert_rowid();
    Ok((id, secret))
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

/// End the session whose secret this is (an API token is left alone).
pub async fn revoke_session(db: &sqlx::SqlitePool, secret: &str) -> ApiResult<()> {
    sqlx::query("DELETE FROM credentials WHERE secret_sha256 = ? AND kind = 'session'")
        .bind(sha256_hex(secret))
        .execute(db)
        .await?;
    Ok(())
}
