//! The `courses` and `course_members` tables: every query of courses and their
//! members, and the one access rule's SQL (who sees whose jobs).

use super::{CourseItem, UserRef};
use crate::db;
use crate::lab::accounts::users::User;
use crate::lab::error::ApiResult;
use sqlx::{Execute, SqliteExecutor, SqlitePool};

/// A course's name and its instructor: (id, name, instructor id, instructor name).
pub async fn course_with_instructor(
    db: &SqlitePool,
    id: i64,
) -> ApiResult<Option<(i64, String, i64, String)>> {
    let row = sqlx::query!(
        r#"SELECT c.id AS "id!", c.name, u.id AS "instructor_id!", u.name AS instructor_name
        FROM courses c JOIN users u ON u.id = c.instructor_id WHERE c.id = ?"#,
        id
    )
    .fetch_optional(db)
    .await?;
    Ok(row.map(|r| (r.id, r.name, r.instructor_id, r.instructor_name)))
}

/// All of a course's members, by name.
pub async fn all_members(db: &SqlitePool, course: i64) -> ApiResult<Vec<User>> {
    Ok(sqlx::query_as!(
        User,
        r#"SELECT u.id AS "id!", u.name, u.role, u.created_at FROM course_members m
        JOIN users u ON u.id = m.user_id
        WHERE m.course_id = ? ORDER BY u.name"#,
        course
    )
    .fetch_all(db)
    .await?)
}

/// A course's instructor and whether `user` is a member of it.
pub async fn instructor_and_membership(
    db: &SqlitePool,
    course: i64,
    user: i64,
) -> ApiResult<Option<(i64, bool)>> {
    let row = sqlx::query!(
        r#"SELECT c.instructor_id,
            EXISTS (SELECT 1 FROM course_members m WHERE m.course_id = c.id AND m.user_id = ?2)
              AS "member!: bool"
         FROM courses c WHERE c.id = ?1"#,
        course,
        user
    )
    .fetch_optional(db)
    .await?;
    Ok(row.map(|r| (r.instructor_id, r.member)))
}

/// SQL condition: the instructor bound at `param` (`?1`, `?2`, ...) may see job
/// `j` of a student. The work belongs to a course: an attempt to its assignment's
/// course; a practice run (no attempt) to the courses its owner had joined when it
/// was made. An instructor sees only the work of the courses they teach, so
/// enrolling a student shows them neither the student's attempts in other courses
/// nor the runs made before the student joined. (`teaches_job` holds it with
/// `?1`, checked by a test below.)
pub fn instructor_sees_job(param: &str) -> String {
    format!(
        "(EXISTS (SELECT 1 FROM attempts a JOIN assignments g ON g.id = a.assignment_id
            JOIN courses c ON c.id = g.course_id
            WHERE a.job_id = j.id AND c.instructor_id = {param})
        OR (NOT EXISTS (SELECT 1 FROM attempts b WHERE b.job_id = j.id)
            AND EXISTS (SELECT 1 FROM course_members m JOIN courses k ON k.id = m.course_id
                WHERE m.user_id = j.owner_id AND k.instructor_id = {param}
                  AND (m.enrolled_at IS NULL OR m.enrolled_at <= j.created_at))))"
    )
}

/// Whether instructor ?1 may see job ?2 (`instructor_sees_job`).
macro_rules! teaches_job {
    ($instructor:expr, $job:expr) => {
        sqlx::query_scalar!(
            r#"SELECT (EXISTS (SELECT 1 FROM attempts a JOIN assignments g ON g.id = a.assignment_id
            JOIN courses c ON c.id = g.course_id
            WHERE a.job_id = j.id AND c.instructor_id = ?1)
        OR (NOT EXISTS (SELECT 1 FROM attempts b WHERE b.job_id = j.id)
            AND EXISTS (SELECT 1 FROM course_members m JOIN courses k ON k.id = m.course_id
                WHERE m.user_id = j.owner_id AND k.instructor_id = ?1
                  AND (m.enrolled_at IS NULL OR m.enrolled_at <= j.created_at)))) AS "seen!: bool" FROM jobs j WHERE j.id = ?2"#,
            $instructor,
            $job
        )
    };
}

/// Whether `instructor` may see job `job`; None if there is no such job.
pub async fn teaches_job(db: &SqlitePool, instructor: i64, job: i64) -> ApiResult<Option<bool>> {
    Ok(teaches_job!(instructor, job).fetch_optional(db).await?)
}

/// The statement of [`teaches_job`] (for the plan test).
pub fn teaches_job_sql() -> String {
    let (instructor, job) = (0i64, 0i64);
    teaches_job!(instructor, job).sql().to_string()
}

/// Whether ?1 teaches a course ?2 is in.
macro_rules! teaches {
    ($instructor:expr, $student:expr) => {
        sqlx::query_scalar!(
            r#"SELECT COUNT(*) AS "n!: i64" FROM course_members m JOIN courses c ON c.id = m.course_id
            WHERE c.instructor_id = ?1 AND m.user_id = ?2"#,
            $instructor,
            $student
        )
    };
}

/// True if `instructor` teaches a course that `student` is in.
pub async fn teaches(db: &SqlitePool, instructor: i64, student: i64) -> ApiResult<bool> {
    Ok(teaches!(instructor, student).fetch_one(db).await? > 0)
}

/// The statement of [`teaches`] (for the plan test).
pub fn teaches_sql() -> String {
    let (instructor, student) = (0i64, 0i64);
    teaches!(instructor, student).sql().to_string()
}

pub async fn is_member(db: &SqlitePool, course: i64, user: i64) -> ApiResult<bool> {
    let n = sqlx::query_scalar!(
        r#"SELECT COUNT(*) AS "n!: i64" FROM course_members WHERE course_id = ? AND user_id = ?"#,
        course,
        user
    )
    .fetch_one(db)
    .await?;
    Ok(n > 0)
}

/// Insert a course taught by `instructor`; its id.
pub async fn insert<'e>(
    db: impl SqliteExecutor<'e>,
    instructor: i64,
    name: &str,
) -> ApiResult<i64> {
    let now = db::now();
    Ok(sqlx::query!(
        "INSERT INTO courses (name, instructor_id, created_at) VALUES (?, ?, ?)",
        name,
        instructor,
        now
    )
    .execute(db)
    .await?
    .last_insert_rowid())
}

/// A page of the courses a user sees (?1 user, ?2 admin, ?3 after, ?4 limit).
macro_rules! list {
    ($user:expr, $admin:expr, $after:expr, $limit:expr) => {
        sqlx::query!(
            r#"SELECT c.id AS "id!", c.name, u.id AS "instructor_id!", u.name AS instructor_name,
               (SELECT COUNT(*) FROM course_members n WHERE n.course_id = c.id) AS "member_count!: i64"
            FROM courses c JOIN users u ON u.id = c.instructor_id
            WHERE c.id > ?3 AND (?2 OR c.instructor_id = ?1
               OR c.id IN (SELECT m.course_id FROM course_members m WHERE m.user_id = ?1))
            ORDER BY c.id LIMIT ?4"#,
            $user,
            $admin,
            $after,
            $limit
        )
    };
}

/// A page of the courses `user` sees (all for an admin), after `after`.
pub async fn list_visible(
    db: &SqlitePool,
    user: i64,
    admin: bool,
    after: i64,
    limit: i64,
) -> ApiResult<Vec<CourseItem>> {
    let rows = list!(user, admin, after, limit).fetch_all(db).await?;
    Ok(rows
        .into_iter()
        .map(|r| CourseItem {
            id: r.id,
            name: r.name,
            instructor: UserRef {
                id: r.instructor_id,
                name: r.instructor_name,
            },
            member_count: r.member_count,
        })
        .collect())
}

/// The statement of [`list_visible`] (for the plan test).
pub fn list_sql() -> String {
    let (user, admin, after, limit) = (0i64, false, 0i64, 0i64);
    list!(user, admin, after, limit).sql().to_string()
}

/// A page of a course's members (?1 course, ?2 after, ?3 limit).
macro_rules! members {
    ($course:expr, $after:expr, $limit:expr) => {
        sqlx::query_as!(
            User,
            r#"SELECT u.id AS "id!", u.name, u.role, u.created_at FROM course_members m
            JOIN users u ON u.id = m.user_id
            WHERE m.course_id = ?1 AND m.user_id > ?2 ORDER BY m.user_id LIMIT ?3"#,
            $course,
            $after,
            $limit
        )
    };
}

/// A page of a course's members, by user id.
pub async fn members(db: &SqlitePool, course: i64, after: i64, limit: i64) -> ApiResult<Vec<User>> {
    Ok(members!(course, after, limit).fetch_all(db).await?)
}

/// The statement of [`members`] (for the plan test).
pub fn members_sql() -> String {
    let (course, after, limit) = (0i64, 0i64, 0i64);
    members!(course, after, limit).sql().to_string()
}

/// A course's instructor and name.
pub async fn course_head(db: &SqlitePool, id: i64) -> ApiResult<Option<(i64, String)>> {
    let row = sqlx::query!("SELECT instructor_id, name FROM courses WHERE id = ?", id)
        .fetch_optional(db)
        .await?;
    Ok(row.map(|r| (r.instructor_id, r.name)))
}

/// Enrol `user` in `course` from now (`enrolled_at`); nothing if already in it.
pub async fn enrol<'e>(db: impl SqliteExecutor<'e>, course: i64, user: i64) -> ApiResult<()> {
    let now = db::now();
    sqlx::query!(
        "INSERT OR IGNORE INTO course_members (course_id, user_id, enrolled_at) VALUES (?, ?, ?)",
        course,
        user,
        now
    )
    .execute(db)
    .await?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checked_job_rule_is_the_access_rule() {
        assert_eq!(
            teaches_job_sql(),
            format!(
                r#"SELECT {} AS "seen!: bool" FROM jobs j WHERE j.id = ?2"#,
                instructor_sees_job("?1")
            )
        );
    }
}
