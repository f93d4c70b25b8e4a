//! Courses: an instructor's group of students, enrolment one by one or from a CSV
//! roster. A course decides who an instructor may see and who may book its slots.

pub mod store;

pub use store::{enrol, instructor_sees_job, is_member, members, teaches};

use crate::lab::accounts::passwords::PasswordPool;
use crate::lab::accounts::users::{
    insert_user, user_id_by_name, validate_name, validate_password, User,
};
use crate::lab::accounts::{CurrentUser, Role};
use crate::lab::error::{ApiError, ApiResult};
use serde::Serialize;
use sqlx::SqlitePool;

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Course {
    pub id: i64,
    pub name: String,
    pub instructor: UserRef,
    pub members: Vec<User>,
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct UserRef {
    pub id: i64,
    pub name: String,
}

pub async fn course_json(db: &SqlitePool, id: i64) -> ApiResult<Course> {
    let (id, name, iid, iname) = store::course_with_instructor(db, id)
        .await?
        .ok_or_else(|| ApiError::not_found("course"))?;
    let members = store::all_members(db, id).await?;
    Ok(Course {
        id,
        name,
        instructor: UserRef {
            id: iid,
            name: iname,
        },
        members,
    })
}

/// The course, if `user` may see it (member, its instructor, admin); else 404.
pub async fn visible_course(db: &SqlitePool, user: &CurrentUser, id: i64) -> ApiResult<Course> {
    access(db, user, id).await?;
    course_json(db, id).await
}

/// The course, if `user` may manage it (its instructor, admin); else 404/403.
pub async fn managed_course(db: &SqlitePool, user: &CurrentUser, id: i64) -> ApiResult<Course> {
    match access(db, user, id).await? {
        CourseAccess::Manage => course_json(db, id).await,
        CourseAccess::Member => Err(ApiError::forbidden(
            "only the course's instructor or an admin manages it",
        )),
    }
}

/// What a caller may do with a course.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CourseAccess {
    /// Its instructor, or an admin.
    Manage,
    /// A member (a student of the course).
    Member,
}

/// What `user` may do with the course, in one query; 404 when they may not see
/// it at all (or it does not exist).
pub async fn access(db: &SqlitePool, user: &CurrentUser, course: i64) -> ApiResult<CourseAccess> {
    match store::instructor_and_membership(db, course, user.id).await? {
        Some((instructor, _)) if user.is_admin() || instructor == user.id => {
            Ok(CourseAccess::Manage)
        }
        Some((_, true)) => Ok(CourseAccess::Member),
        _ => Err(ApiError::not_found("course")),
    }
}

/// May `user` see job `job` owned by `owner` (read, recording, cancel, live)?
/// Its owner, an admin, or an instructor within the courses they teach.
pub async fn may_see_job(
    db: &SqlitePool,
    user: &CurrentUser,
    job: i64,
    owner: i64,
) -> ApiResult<bool> {
    Ok(match user.role {
        Role::Admin => true,
        _ if owner == user.id => true,
        Role::Instructor => store::teaches_job(db, user.id, job).await?.unwrap_or(false),
        Role::Student => false,
    })
}

/// Create a course taught by `instructor`; returns its id.
pub async fn create(db: &SqlitePool, instructor: i64, name: &str) -> ApiResult<i64> {
    let name = name.trim();
    if name.is_empty() || name.len() > 200 {
        return Err(ApiError::validation("name", "must be 1 to 200 characters"));
    }
    store::insert(db, instructor, name).await
}

/// A course in a list: its members counted, not embedded (`GET /api/courses/{id}`
/// and `GET /api/courses/{id}/members` list them).
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct CourseItem {
    pub id: i64,
    pub name: String,
    pub instructor: UserRef,
    pub member_count: i64,
}

/// A page of the courses `user` sees (all for an admin, else those they teach or
/// are in), by id: those after `after`, at most `limit`.
pub async fn list_visible(
    db: &SqlitePool,
    user: &CurrentUser,
    after: i64,
    limit: i64,
) -> ApiResult<Vec<CourseItem>> {
    store::list_visible(db, user.id, user.is_admin(), after, limit).await
}

/// A course's instructor and name, without its members; 404 if there is none.
pub async fn course_head(db: &SqlitePool, id: i64) -> ApiResult<(i64, String)> {
    store::course_head(db, id)
        .await?
        .ok_or_else(|| ApiError::not_found("course"))
}

/// Enrol the existing student called `name` (the request's field `user`).
pub async fn add_member(db: &SqlitePool, course: i64, name: &str) -> ApiResult<()> {
    let (uid, role) = user_id_by_name(db, name)
        .await?
        .ok_or_else(|| ApiError::validation("user", "no such user"))?;
    if role != Role::Student {
        return Err(ApiError::validation("user", "only students are enrolled"));
    }
    enrol(db, course, uid).await
}

#[derive(Serialize, utoipa::ToSchema)]
pub struct RosterResult {
    pub created: Vec<String>,
    pub enrolled: Vec<String>,
    pub course: Course,
}

/// Most students one roster import holds. Each new student's password is hashed
/// (argon2id, tens of ms of one core each, on every core in parallel): 1000 rows
/// took 104 s on two cores shared with three builds (README, "A semester's data"),
/// under 40 s on two free ones; a bigger class is imported in parts.
pub const MAX_ROSTER_ROWS: usize = 1000;

/// Parse and check a `name,password` roster; the error names the line.
fn parse_roster(text: &str) -> ApiResult<Vec<(String, String)>> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .map_err(|e| ApiError::validation("roster line 1", format!("cannot read the header: {e}")))?
        .clone();
    let col = |n: &str| headers.iter().position(|h| h.eq_ignore_ascii_case(n));
    let (Some(iname), Some(ipw)) = (col("name"), col("password")) else {
        return Err(ApiError::validation(
            "roster line 1",
            "the header must name `name` and `password`",
        ));
    };
    let mut rows = Vec::new();
    for (i, rec) in rdr.records().enumerate() {
        let line = i + 2;
        let field = format!("roster line {line}");
        let rec = rec.map_err(|e| ApiError::validation(&field, format!("malformed row: {e}")))?;
        let name = rec.get(iname).unwrap_or("").to_string();
        let pw = rec.get(ipw).unwrap_or("").to_string();
        validate_name(&field, &name)
            .map_err(|e| ApiError::validation(&field, format!("name: {}", e.reason)))?;
        validate_password(&field, &pw)
            .map_err(|e| ApiError::validation(&field, format!("password: {}", e.reason)))?;
        if rows.len() == MAX_ROSTER_ROWS {
            return Err(ApiError::validation(
                "roster",
                format!("at most {MAX_ROSTER_ROWS} students per import: split the roster"),
            ));
        }
        if rows.iter().any(|(n, _): &(String, String)| *n == name) {
            return Err(ApiError::validation(
                &field,
                format!("`{name}` appears twice"),
            ));
        }
        rows.push((name, pw));
    }
    if rows.is_empty() {
        return Err(ApiError::validation("roster", "no students in the roster"));
    }
    Ok(rows)
}

/// Import a `name,password` roster into a course: every row is checked (against
/// the database too) before any account is created; existing students are
/// enrolled. The new students' passwords are hashed first, in parallel on the
/// password pool and outside the transaction (which would hold SQLite's write lock
/// meanwhile); then one transaction creates and enrols everyone: all or nothing,
/// also when the client gives up half-way (the dropped future rolls it back).
pub async fn import_roster(db: &SqlitePool, id: i64, text: &str) -> ApiResult<RosterResult> {
    let rows = parse_roster(text)?;
    // Check every row against the database before creating anything.
    let mut existing = Vec::new();
    for (i, (name, _)) in rows.iter().enumerate() {
        let found = user_id_by_name(db, name).await?;
        if let Some((_, role)) = found {
            if role != Role::Student {
                return Err(ApiError::validation(
                    format!("roster line {}", i + 2),
                    format!("`{name}` is an existing {} account", role.as_str()),
                ));
            }
        }
        existing.push(found.map(|(uid, _)| uid));
    }
    let new_passwords: Vec<String> = rows
        .iter()
        .zip(&existing)
        .filter(|(_, found)| found.is_none())
        .map(|((_, pw), _)| pw.clone())
        .collect();
    let mut hashes = PasswordPool::global()
        .hash_many(new_passwords)
        .await?
        .into_iter();
    let mut tx = crate::db::begin_write(db).await?;
    let mut created = Vec::new();
    let mut enrolled = Vec::new();
    for ((name, _), found) in rows.iter().zip(existing) {
        let uid = match found {
            Some(uid) => uid,
            None => {
                let hash = hashes
                    .next()
                    .ok_or_else(|| ApiError::internal("a roster hash is missing"))?;
                created.push(name.clone());
                insert_user(&mut *tx, name, &hash, Role::Student).await?
            }
        };
        enrol(&mut *tx, id, uid).await?;
        enrolled.push(name.clone());
    }
    tx.commit().await?;
    Ok(RosterResult {
        created,
        enrolled,
        course: course_json(db, id).await?,
    })
}
