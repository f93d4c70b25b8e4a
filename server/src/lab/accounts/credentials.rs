//! Who is asking: roles, the caller found by a session cookie (browser) or a bearer
//! API token (scripts), and the password checks behind a login. The credentials
//! themselves (stored as SHA-256, expiring, revocable) are `tokens`; password hashing
//! runs on the bounded pool of `passwords`.

use super::passwords;
use super::tokens::{self, Kind, TokenPolicy};
use crate::lab::error::{ApiError, ApiResult};
use serde::{Deserialize, Serialize};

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

/// A role name that is none of the three.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown role `{0}` (student, instructor, admin)")]
pub struct UnknownRole(pub String);

impl std::str::FromStr for Role {
    type Err = UnknownRole;
    fn from_str(s: &str) -> Result<Self, UnknownRole> {
        match s {
            "student" => Ok(Role::Student),
            "instructor" => Ok(Role::Instructor),
            "admin" => Ok(Role::Admin),
            _ => Err(UnknownRole(s.to_string())),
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

/// Look a session or token secret up (and note its use); `None` if it is unknown,
/// expired or revoked.
pub async fn user_for_secret(
    db: &sqlx::SqlitePool,
    secret: &str,
) -> ApiResult<Option<CurrentUser>> {
    tokens::lookup(db, secret)
        .await?
        .map(|f| {
            let role = f.role.parse().map_err(ApiError::internal)?;
            Ok(CurrentUser {
                id: f.user_id,
                name: f.name,
                role,
            })
        })
        .transpose()
}

pub use super::tokens::sha256_hex;

/// Hash a password with argon2id on this thread (the CLI and the benchmarks; the
/// server hashes on the bounded pool, `passwords::PasswordPool`).
pub fn hash_password(password: &str) -> Result<String, ApiError> {
    Ok(passwords::hash_blocking(password)?)
}

/// Check a password against a stored hash on this thread.
pub fn verify_password(password: &str, hash: &str) -> bool {
    passwords::verify_blocking(password, hash)
}

/// Store a new credential (`"session"` or `"token"`) for `user_id` with its kind's
/// default lifetime (a session `SESSION_DAYS`, a token the default of
/// `TokenPolicy`); returns (row id, secret).
pub async fn issue_credential(
    db: &sqlx::SqlitePool,
    user_id: i64,
    kind: &str,
    label: Option<&str>,
) -> ApiResult<(i64, String)> {
    let (kind, days) = if kind == "token" {
        (Kind::Token, TokenPolicy::default().default_days)
    } else {
        (Kind::Session, SESSION_DAYS)
    };
    Ok(tokens::issue(db, user_id, kind, label, time::Duration::days(days)).await?)
}

/// Check a login: the account's id if `password` is right. An unknown name is
/// checked against a dummy hash, so that it takes as long as a known one (no name
/// oracle by timing). 503 (`busy`) when the password pool's queue is full.
pub async fn check_login(
    db: &sqlx::SqlitePool,
    name: &str,
    password: &str,
) -> ApiResult<Option<i64>> {
    let (id, hash) = super::store::password_hash_of(db, name).await?.unzip();
    let ok = passwords::PasswordPool::global()
        .verify(password.to_string(), hash)
        .await?;
    Ok(id.filter(|_| ok))
}

/// End the credential holding `secret` (a logout): the session, or the bearer token.
pub async fn revoke_secret(db: &sqlx::SqlitePool, secret: &str) -> ApiResult<()> {
    Ok(tokens::revoke_secret(db, secret).await?)
}
