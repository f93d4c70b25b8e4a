//! Courses: an instructor's group of students, enrolment one by one or from a CSV
//! roster. A course decides who an instructor may see and who may book its slots.

use crate::auth::{CurrentUser, Role};
use crate::db;
use crate::error::{parse_json, ApiError, ApiResult};
use crate::state::AppState;
use crate::users::{user_id_by_name, validate_name, validate_password, User};
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::Json;
use serde::{Deserialize, Serialize};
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
    let row: Option<(i64, String, i64, String)> = sqlx::query_as(
        "SELECT c.id, c.name, u.id, u.name FROM courses c JOIN users u ON u.id = c.instructor_id WHERE c.id = ?",
    )
    .bind(id)
    .fetch_optional(db)
    .await?;
    let (id, name, iid, iname) = row.ok_or_else(|| ApiError::not_found("course"))?;
    let members = sqlx::query_as(
        "SELECT u.id, u.name, u.role, u.created_at FROM course_members m JOIN users u ON u.id = m.user_id
         WHERE m.course_id = ? ORDER BY u.name",
    )
    .bind(id)
    .fetch_all(db)
    .await?;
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
async fn visible_course(db: &SqlitePool, user: &CurrentUser, id: i64) -> ApiResult<Course> {
    let c = course_json(db, id).await?;
    if user.is_admin() || c.instructor.id == user.id || c.members.iter().any(|m| m.id == user.id) {
        Ok(c)
    } else {
        Err(ApiError::not_found("course"))
    }
}

/// The course, if `user` may manage it (its instructor, admin); else 404/403.
async fn managed_course(db: &SqlitePool, user: &CurrentUser, id: i64) -> ApiResult<Course> {
    let c = visible_course(db, user, id).await?;
    if user.is_admin() || c.instructor.id == user.id {
        Ok(c)
    } else {
        Err(ApiError::forbidden(
            "only the course's instructor or an admin manages it",
        ))
    }
}

/// SQL condition: instructor `?1` may see job `j`. An attempt belongs to its
/// assignment's course; a practice run (no attempt) to the courses of its owner that
/// the owner had joined when it was made. Enrolling a student therefore shows an
/// instructor neither the student's attempts in other courses nor their earlier runs.
pub const INSTRUCTOR_SEES_JOB: &str = "(EXISTS (SELECT 1 FROM attempts a
        JOIN assignments g ON g.id = a.assignment_id JOIN courses c ON c.id = g.course_id
        WHERE a.job_id = j.id AND c.instructor_id = ?1)
    OR (NOT EXISTS (SELECT 1 FROM attempts a WHERE a.job_id = j.id)
        AND EXISTS (SELECT 1 FROM course_members m JOIN courses c ON c.id = m.course_id
            WHERE m.user_id = j.owner_id AND c.instructor_id = ?1
              AND (m.enrolled_at IS NULL OR m.enrolled_at <= j.created_at))))";

/// True if `instructor` may see job `job` of one of their students.
pub async fn teaches_job(db: &SqlitePool, instructor: i64, job: i64) -> ApiResult<bool> {
    let sql = format!("SELECT {INSTRUCTOR_SEES_JOB} FROM jobs j WHERE j.id = ?2");
    let seen: Option<bool> = sqlx::query_scalar(&sql)
        .bind(instructor)
        .bind(job)
        .fetch_optional(db)
        .await?;
    Ok(seen.unwrap_or(false))
}

/// True if `instructor` teaches a course that `student` is in.
pub async fn teaches(db: &SqlitePool, instructor: i64, student: i64) -> ApiResult<bool> {
    let n: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM course_members m JOIN courses c ON c.id = m.course_id
         WHERE c.instructor_id = ? AND m.user_id = ?",
    )
    .bind(instructor)
    .bind(student)
    .fetch_one(db)
    .await?;
    Ok(n > 0)
}

pub async fn is_member(db: &SqlitePool, course: i64, user: i64) -> ApiResult<bool> {
    let n: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM course_members WHERE course_id = ? AND user_id = ?",
    )
    .bind(course)
    .bind(user)
    .fetch_one(db)
    .await?;
    Ok(n > 0)
}

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewCourse {
    pub name: String,
}

/// `POST /api/courses`
#[utoipa::path(post, path = "/api/courses", request_body = NewCourse, responses((status = 201, body = Course)))]
pub async fn create(
    State(st): State<AppState>,
    user: CurrentUser,
    body: axum::body::Bytes,
) -> ApiResult<(StatusCode, Json<Course>)> {
    user.require(Role::Instructor)?;
    let req: NewCourse = parse_json(&body)?;
    let name = req.name.trim();
    if name.is_empty() || name.len() > 200 {
        return Err(ApiError::validation("name", "must be 1 to 200 characters"));
    }
    let id = sqlx::query("INSERT INTO courses (name, instructor_id, created_at) VALUES (?, ?, ?)")
        .bind(name)
        .bind(user.id)
        .bind(db::now())
        .execute(&st.db)
        .await?
        .last_insert_rowid();
    Ok((StatusCode::CREATED, Json(course_json(&st.db, id).await?)))
}

/// `GET /api/courses`
#[utoipa::path(get, path = "/api/courses", responses((status = 200, body = [Course])))]
pub async fn list(State(st): State<AppState>, user: CurrentUser) -> ApiResult<Json<Vec<Course>>> {
    let ids: Vec<i64> = sqlx::query_scalar(
        "SELECT c.id FROM courses c WHERE ?2 OR c.instructor_id = ?1
            OR EXISTS (SELECT 1 FROM course_members m WHERE m.course_id = c.id AND m.user_id = ?1)
         ORDER BY c.id",
    )
    .bind(user.id)
    .bind(user.is_admin())
    .fetch_all(&st.db)
    .await?;
    let mut out = Vec::with_capacity(ids.len());
    for id in ids {
        out.push(course_json(&st.db, id).await?);
    }
    Ok(Json(out))
}

/// `GET /api/courses/{id}`
#[utoipa::path(get, path = "/api/courses/{id}", responses((status = 200, body = Course), (status = 404)))]
pub async fn get(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
) -> ApiResult<Json<Course>> {
    Ok(Json(visible_course(&st.db, &user, id).await?))
}

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewMember {
    /// An existing student's name.
    pub user: String,
}

async fn enrol<'e>(db: impl sqlx::SqliteExecutor<'e>, course: i64, user: i64) -> ApiResult<()> {
    sqlx::query(
        "INSERT OR IGNORE INTO course_members (course_id, user_id, enrolled_at) VALUES (?, ?, ?)",
    )
    .bind(course)
    .bind(user)
    .bind(db::now())
    .execute(db)
    .await?;
    Ok(())
}

/// `POST /api/courses/{id}/members`
#[utoipa::path(post, path = "/api/courses/{id}/members", request_body = NewMember, responses((status = 200, body = Course)))]
pub async fn add_member(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    body: axum::body::Bytes,
) -> ApiResult<Json<Course>> {
    managed_course(&st.db, &user, id).await?;
    let req: NewMember = parse_json(&body)?;
    let (uid, role) = user_id_by_name(&st.db, &req.user)
        .await?
        .ok_or_else(|| ApiError::validation("user", "no such user"))?;
    if role != Role::Student {
        return Err(ApiError::validation("user", "only students are enrolled"));
    }
    enrol(&st.db, id, uid).await?;
    Ok(Json(course_json(&st.db, id).await?))
}

#[derive(Serialize, utoipa::ToSchema)]
pub struct RosterResult {
    pub created: Vec<String>,
    pub enrolled: Vec<String>,
    pub course: Course,
}

/// Most students one roster import holds. Each new student's password is hashed
/// (argon2id, tens of ms of one core each, on every core in parallel), so 1000 rows
/// take about 15 s on two cores; a bigger class is imported in parts.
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

/// `POST /api/courses/{id}/roster` (text/csv `name,password`)
#[utoipa::path(post, path = "/api/courses/{id}/roster", request_body(content = String, content_type = "text/csv"),
    responses((status = 200, body = RosterResult), (status = 422)))]
pub async fn import_roster(
    State(st): State<AppState>,
    user: CurrentUser,
    Path(id): Path<i64>,
    body: String,
) -> ApiResult<Json<RosterResult>> {
    managed_course(&st.db, &user, id).await?;
    let rows = parse_roster(&body)?;
    // Check every row against the database before creating anything.
    let mut existing = Vec::new();
    for (i, (name, _)) in rows.iter().enumerate() {
        let found = user_id_by_name(&st.db, name).await?;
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
    // Hash the new students' passwords first, in parallel on the password pool and
    // outside the transaction (which would hold SQLite's write lock meanwhile).
    let new_pw: Vec<String> = rows
        .iter()
        .zip(&existing)
        .filter(|(_, found)| found.is_none())
        .map(|((_, pw), _)| pw.clone())
        .collect();
    let mut hashes = crate::passwords::PasswordPool::global()
        .hash_many(new_pw)
        .await?
        .into_iter();
    // One import, one transaction: every student is created and enrolled, or none.
    let mut tx = st.db.begin().await?;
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
                crate::users::insert_user(&mut *tx, name, &hash, Role::Student).await?
            }
        };
        enrol(&mut *tx, id, uid).await?;
        enrolled.push(name.clone());
    }
    tx.commit().await?;
    Ok(Json(RosterResult {
        created,
        enrolled,
        course: course_json(&st.db, id).await?,
    }))
}
