//! Assignments, attempts and grades in SQLite (migrations/0002_grading.sql).

use super::gradebook::{Policy, Tally};
use super::Report;
use crate::db;
use crate::lab::error::{ApiError, ApiResult};
use crate::lab::job_status::JobStatus;
use grading::assignment::Assignment;
use grading::score::Score;
use serde::Serialize;
use sqlx::SqlitePool;

/// An assignment with its current version's spec.
#[derive(Debug, Clone)]
pub struct AssignmentRow {
    pub id: i64,
    pub course_id: i64,
    pub created_by: i64,
    pub version: i64,
    pub policy: Policy,
    pub created_at: String,
    pub spec: Assignment,
}

/// One version of an assignment.
#[derive(Debug, Clone, Serialize, sqlx::FromRow)]
pub struct VersionRow {
    pub version: i64,
    pub created_at: String,
    pub created_by: String,
}

fn spec_from(json: &str) -> ApiResult<Assignment> {
    Assignment::from_json(json).map_err(ApiError::internal)
}

fn to_json<T: Serialize>(v: &T) -> ApiResult<String> {
    serde_json::to_string(v).map_err(ApiError::internal)
}

/// Create an assignment (version 1) in a course.
pub async fn insert(
    pool: &SqlitePool,
    course_id: i64,
    user_id: i64,
    spec: &Assignment,
    policy: Policy,
) -> ApiResult<i64> {
    let now = db::now();
    let mut tx = crate::db::begin_write(pool).await?;
    let policy = policy.as_str();
    let id = sqlx::query_scalar!(
        r#"INSERT INTO assignments (course_id, created_by, current_version, gradebook, created_at)
         VALUES (?, ?, 1, ?, ?) RETURNING id AS "id!""#,
        course_id,
        user_id,
        policy,
        now
    )
    .fetch_one(&mut *tx)
    .await?;
    let spec = to_json(spec)?;
    sqlx::query!(
        "INSERT INTO assignment_versions (assignment_id, version, spec_json, created_by, created_at)
         VALUES (?, 1, ?, ?, ?)",
        id,
        spec,
        user_id,
        now
    )
    .execute(&mut *tx)
    .await?;
    tx.commit().await?;
    Ok(id)
}

/// Add a version (the new current one); returns its number.
pub async fn add_version(
    pool: &SqlitePool,
    id: i64,
    user_id: i64,
    spec: &Assignment,
) -> ApiResult<i64> {
    let mut tx = crate::db::begin_write(pool).await?;
    let v = sqlx::query_scalar!(
        r#"UPDATE assignments SET current_version = current_version + 1 WHERE id = ?
         RETURNING current_version AS "v!: i64""#,
        id
    )
    .fetch_one(&mut *tx)
    .await?;
    let (spec, now) = (to_json(spec)?, db::now());
    sqlx::query!(
        "INSERT INTO assignment_versions (assignment_id, version, spec_json, created_by, created_at)
         VALUES (?, ?, ?, ?, ?)",
        id,
        v,
        spec,
        user_id,
        now
    )
    .execute(&mut *tx)
    .await?;
    tx.commit().await?;
    Ok(v)
}

pub async fn set_policy(pool: &SqlitePool, id: i64, policy: Policy) -> ApiResult<()> {
    let policy = policy.as_str();
    sqlx::query!(
        "UPDATE assignments SET gradebook = ? WHERE id = ?",
        policy,
        id
    )
    .execute(pool)
    .await?;
    Ok(())
}

/// An assignment's row with its current version's spec, as stored.
struct Head {
    id: i64,
    course_id: i64,
    created_by: i64,
    version: i64,
    policy: String,
    created_at: String,
    spec_json: String,
}

fn row(h: Head) -> ApiResult<AssignmentRow> {
    Ok(AssignmentRow {
        id: h.id,
        course_id: h.course_id,
        created_by: h.created_by,
        version: h.version,
        policy: h.policy.parse().map_err(ApiError::internal)?,
        created_at: h.created_at,
        spec: spec_from(&h.spec_json)?,
    })
}

// `get` and `list_for_course` read the same columns (a fixed text each).

pub async fn get(pool: &SqlitePool, id: i64) -> ApiResult<Option<AssignmentRow>> {
    let h = sqlx::query_as!(
        Head,
        r#"SELECT a.id AS "id!", a.course_id, a.created_by, a.current_version AS version,
        a.gradebook AS policy, a.created_at, v.spec_json
    FROM assignments a JOIN assignment_versions v
      ON v.assignment_id = a.id AND v.version = a.current_version
    WHERE a.id = ?"#,
        id
    )
    .fetch_optional(pool)
    .await?;
    h.map(row).transpose()
}

pub async fn list_for_course(pool: &SqlitePool, course_id: i64) -> ApiResult<Vec<AssignmentRow>> {
    let hs = sqlx::query_as!(
        Head,
        r#"SELECT a.id AS "id!", a.course_id, a.created_by, a.current_version AS version,
        a.gradebook AS policy, a.created_at, v.spec_json
    FROM assignments a JOIN assignment_versions v
      ON v.assignment_id = a.id AND v.version = a.current_version
    WHERE a.course_id = ? ORDER BY a.id"#,
        course_id
    )
    .fetch_all(pool)
    .await?;
    hs.into_iter().map(row).collect()
}

pub async fn versions(pool: &SqlitePool, id: i64) -> ApiResult<Vec<VersionRow>> {
    Ok(sqlx::query_as!(
        VersionRow,
        "SELECT v.version, v.created_at, u.name AS created_by FROM assignment_versions v
         JOIN users u ON u.id = v.created_by WHERE v.assignment_id = ? ORDER BY v.version",
        id
    )
    .fetch_all(pool)
    .await?)
}

pub async fn spec_at(pool: &SqlitePool, id: i64, version: i64) -> ApiResult<Assignment> {
    let s = sqlx::query_scalar!(
        "SELECT spec_json FROM assignment_versions WHERE assignment_id = ? AND version = ?",
        id,
        version
    )
    .fetch_one(pool)
    .await?;
    spec_from(&s)
}

/// Why an attempt was refused.
pub enum Reserve {
    Reserved { attempt_id: i64, number: i64 },
    OverLimit { used: i64 },
}

/// Reserve the student's next attempt, unless `limit` attempts are used. An attempt
/// whose job was interrupted (server restart, rig offline) is not the student's
/// doing and does not count. Check and insert are one statement, and the number is
/// unique per student, so concurrent submissions cannot exceed the limit.
pub async fn reserve_attempt(
    pool: &SqlitePool,
    assignment_id: i64,
    student_id: i64,
    limit: Option<u32>,
) -> ApiResult<Reserve> {
    let lim = limit.map_or(i64::MAX, i64::from);
    let (now, interrupted) = (db::now(), JobStatus::Interrupted);
    // The count in the insert's condition is `used` below.
    let r = sqlx::query!(
        r#"INSERT INTO attempts (assignment_id, student_id, number, submitted_at)
         SELECT ?1, ?2, COALESCE((SELECT MAX(number) FROM attempts WHERE assignment_id = ?1 AND student_id = ?2), 0) + 1, ?4
         WHERE (SELECT COUNT(*) FROM attempts t LEFT JOIN jobs j ON j.id = t.job_id
                WHERE t.assignment_id = ?1 AND t.student_id = ?2
                  AND (j.status IS NULL OR j.status != ?5)) < ?3
         RETURNING id AS "id!", number AS "number!: i64""#,
        assignment_id,
        student_id,
        lim,
        now,
        interrupted
    )
    .fetch_optional(pool)
    .await;
    match r {
        Ok(Some(r)) => Ok(Reserve::Reserved {
            attempt_id: r.id,
            number: r.number,
        }),
        Ok(None) => {
            let used = sqlx::query_scalar!(
                r#"SELECT COUNT(*) AS "n!: i64" FROM attempts t LEFT JOIN jobs j ON j.id = t.job_id
                WHERE t.assignment_id = ?1 AND t.student_id = ?2
                  AND (j.status IS NULL OR j.status != ?3)"#,
                assignment_id,
                student_id,
                interrupted
            )
            .fetch_one(pool)
            .await?;
            Ok(Reserve::OverLimit { used })
        }
        // Two submissions raced for the same number: the loser is refused as if
        // over the limit would be wrong; it answers a conflict to retry.
        Err(sqlx::Error::Database(e)) if e.is_unique_violation() => Err(ApiError::conflict(
            "another attempt of yours is being submitted at this moment; try again",
        )),
        Err(e) => Err(e.into()),
    }
}

pub async fn link_job(pool: &SqlitePool, attempt_id: i64, job_id: i64) -> ApiResult<()> {
    sqlx::query!(
        "UPDATE attempts SET job_id = ? WHERE id = ?",
        job_id,
        attempt_id
    )
    .execute(pool)
    .await?;
    Ok(())
}

pub async fn drop_attempt(pool: &SqlitePool, attempt_id: i64) -> ApiResult<()> {
    sqlx::query!(
        "DELETE FROM attempts WHERE id = ? AND job_id IS NULL",
        attempt_id
    )
    .execute(pool)
    .await?;
    Ok(())
}

/// Every attempt of an assignment whose job has ended (for re-grading).
pub async fn finished(pool: &SqlitePool, assignment_id: i64) -> ApiResult<Vec<i64>> {
    let (queued, running) = (JobStatus::Queued, JobStatus::Running);
    Ok(sqlx::query_scalar!(
        r#"SELECT t.id AS "id!" FROM attempts t JOIN jobs j ON j.id = t.job_id
         WHERE t.assignment_id = ? AND j.status NOT IN (?, ?)
         ORDER BY t.id"#,
        assignment_id,
        queued,
        running
    )
    .fetch_all(pool)
    .await?)
}

/// What grading an attempt produced.
pub struct NewGrade {
    pub version: i64,
    pub report: Option<Report>,
    pub error: Option<String>,
    pub note: Option<String>,
}

/// Store a grade. With `first`, only if the attempt has none yet (the automatic
/// grading on finish and the catch-up may meet); returns whether a row was added.
pub async fn insert_grade(
    pool: &SqlitePool,
    attempt_id: i64,
    g: NewGrade,
    first: bool,
) -> ApiResult<bool> {
    let (total, metrics, score) = match &g.report {
        Some(r) => (
            r.score.as_ref().map(|s| s.total),
            Some(to_json(&r.metrics)?),
            r.score.as_ref().map(to_json).transpose()?,
        ),
        None => (None, None, None),
    };
    let mut tx = crate::db::begin_write(pool).await?;
    let now = db::now();
    let id = sqlx::query_scalar!(
        r#"INSERT INTO grades (attempt_id, version, total, metrics_json, score_json, error, note, graded_at)
         SELECT ?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8
         WHERE ?9 = 0 OR NOT EXISTS (SELECT 1 FROM grades WHERE attempt_id = ?1)
         RETURNING id AS "id!""#,
        attempt_id,
        g.version,
        total,
        metrics,
        score,
        g.error,
        g.note,
        now,
        first
    )
    .fetch_optional(&mut *tx)
    .await?;
    // The attempt points at its current grade, and carries what the gradebook
    // reads of it, so that reads take one narrow row.
    if let Some(id) = id {
        sqlx::query!(
            "UPDATE attempts SET grade_id = g.id, total = g.total, grade_version = g.version,
                 graded_at = g.graded_at
             FROM grades g WHERE g.id = ?1 AND attempts.id = ?2",
            id,
            attempt_id
        )
        .execute(&mut *tx)
        .await?;
    }
    tx.commit().await?;
    Ok(id.is_some())
}

/// An attempt with its job's status.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct AttemptRow {
    pub id: i64,
    pub assignment_id: i64,
    pub student_id: i64,
    pub student: String,
    pub number: i64,
    pub job_id: Option<i64>,
    pub job_status: Option<String>,
    pub submitted_at: String,
}

pub async fn attempt(pool: &SqlitePool, id: i64) -> ApiResult<Option<AttemptRow>> {
    Ok(sqlx::query_as!(
        AttemptRow,
        r#"SELECT t.id AS "id!", t.assignment_id, t.student_id, u.name AS student, t.number, t.job_id,
    j.status AS "job_status?", t.submitted_at
    FROM attempts t JOIN users u ON u.id = t.student_id LEFT JOIN jobs j ON j.id = t.job_id
    WHERE t.id = ?"#,
        id
    )
    .fetch_optional(pool)
    .await?)
}

/// A page of an assignment's attempts, of one student or all, in submission order:
/// those after attempt `after`, at most `limit`.
pub async fn attempts(
    pool: &SqlitePool,
    assignment_id: i64,
    student: Option<i64>,
    after: i64,
    limit: i64,
) -> ApiResult<Vec<AttemptRow>> {
    Ok(match student {
        None => {
            sqlx::query_file_as!(
                AttemptRow,
                "src/lab/grading/sql/attempts.sql",
                assignment_id,
                after,
                limit
            )
            .fetch_all(pool)
            .await?
        }
        Some(student) => {
            sqlx::query_file_as!(
                AttemptRow,
                "src/lab/grading/sql/attempts_of_student.sql",
                assignment_id,
                after,
                limit,
                student
            )
            .fetch_all(pool)
            .await?
        }
    })
}

/// The statement of `attempts` (?1 assignment, ?2 after, ?3 limit, ?4 student).
pub fn attempts_sql(one_student: bool) -> String {
    if one_student {
        include_str!("sql/attempts_of_student.sql")
    } else {
        include_str!("sql/attempts.sql")
    }
    .to_string()
}

/// The attempts (ids) whose job has not been graded yet, with their job: what the
/// grader has to do at start-up (a restart loses the grading tasks).
pub async fn pending(pool: &SqlitePool) -> ApiResult<Vec<(i64, i64)>> {
    let rows = sqlx::query!(
        r#"SELECT t.id AS "id!", t.job_id AS "job_id!" FROM attempts t
           WHERE t.grade_id IS NULL AND t.job_id IS NOT NULL ORDER BY t.id"#
    )
    .fetch_all(pool)
    .await?;
    Ok(rows.into_iter().map(|r| (r.id, r.job_id)).collect())
}

/// A stored grade.
#[derive(Debug, Clone, Serialize)]
pub struct GradeRow {
    pub id: i64,
    pub version: i64,
    pub total: Option<f64>,
    pub metrics: Option<serde_json::Value>,
    pub score: Option<Score>,
    pub error: Option<String>,
    pub note: Option<String>,
    pub graded_at: String,
}

type GradeTuple = (
    i64,
    i64,
    Option<f64>,
    Option<String>,
    Option<String>,
    Option<String>,
    Option<String>,
    String,
);

/// Every grade of an attempt, oldest first (the last is current).
pub async fn grades(pool: &SqlitePool, attempt_id: i64) -> ApiResult<Vec<GradeRow>> {
    let rows = sqlx::query!(
        r#"SELECT id AS "id!", version, total, metrics_json, score_json, error, note, graded_at
         FROM grades WHERE attempt_id = ? ORDER BY id"#,
        attempt_id
    )
    .fetch_all(pool)
    .await?;
    rows.into_iter()
        .map(|r| {
            grade_row((
                r.id,
                r.version,
                r.total,
                r.metrics_json,
                r.score_json,
                r.error,
                r.note,
                r.graded_at,
            ))
        })
        .collect()
}

/// The current grade of each of these attempts (by attempt id), one query.
pub async fn current_grades(
    pool: &SqlitePool,
    attempt_ids: &[i64],
) -> ApiResult<std::collections::HashMap<i64, GradeRow>> {
    let mut out = std::collections::HashMap::with_capacity(attempt_ids.len());
    if attempt_ids.is_empty() {
        return Ok(out);
    }
    let ids = serde_json::to_string(attempt_ids).map_err(ApiError::internal)?;
    let rows = sqlx::query_file!("src/lab/grading/sql/current_grades.sql", ids)
        .fetch_all(pool)
        .await?;
    for r in rows {
        out.insert(
            r.attempt_id,
            grade_row((
                r.id,
                r.version,
                r.total,
                r.metrics_json,
                r.score_json,
                r.error,
                r.note,
                r.graded_at,
            ))?,
        );
    }
    Ok(out)
}

/// The grading history of each of these attempts (by attempt id), oldest first,
/// as summaries: `{id, version, total, error, graded_at}`. One query.
pub async fn grade_history(
    pool: &SqlitePool,
    attempt_ids: &[i64],
) -> ApiResult<std::collections::HashMap<i64, Vec<serde_json::Value>>> {
    let mut out: std::collections::HashMap<i64, Vec<serde_json::Value>> = Default::default();
    if attempt_ids.is_empty() {
        return Ok(out);
    }
    let ids = serde_json::to_string(attempt_ids).map_err(ApiError::internal)?;
    let rows = sqlx::query_file!("src/lab/grading/sql/grade_history.sql", ids)
        .fetch_all(pool)
        .await?;
    for r in rows {
        out.entry(r.attempt_id)
            .or_default()
            .push(serde_json::json!({
                "id": r.id, "version": r.version, "total": r.total, "error": r.error,
                "graded_at": r.graded_at,
            }));
    }
    Ok(out)
}

/// The statement of `attempt_of_job` (?1 job, ?2 assignment, ?3 student or null).
pub fn attempt_of_job_sql() -> String {
    include_str!("sql/attempt_of_job.sql").to_string()
}

/// The attempt of an assignment that ran a job (of one student, or anyone's).
pub async fn attempt_of_job(
    pool: &SqlitePool,
    assignment_id: i64,
    job_id: i64,
    student: Option<i64>,
) -> ApiResult<Vec<AttemptRow>> {
    Ok(sqlx::query_file_as!(
        AttemptRow,
        "src/lab/grading/sql/attempt_of_job.sql",
        job_id,
        assignment_id,
        student
    )
    .fetch_all(pool)
    .await?)
}

/// The statement of `current_grades` (?1 the attempts' ids, a JSON array).
pub fn current_grades_sql() -> String {
    include_str!("sql/current_grades.sql").to_string()
}

/// The statement of `grade_history` (?1 the attempts' ids, a JSON array).
pub fn grade_history_sql() -> String {
    include_str!("sql/grade_history.sql").to_string()
}

fn grade_row(t: GradeTuple) -> ApiResult<GradeRow> {
    let (id, version, total, m, s, error, note, graded_at) = t;
    Ok(GradeRow {
        id,
        version,
        total,
        metrics: m
            .map(|m| serde_json::from_str(&m))
            .transpose()
            .map_err(ApiError::internal)?,
        score: s
            .map(|s| serde_json::from_str(&s))
            .transpose()
            .map_err(ApiError::internal)?,
        error,
        note,
        graded_at,
    })
}

/// Each student's tally of an assignment (how many attempts, and the one that
/// counts under `policy`), one row per student who made an attempt; with
/// `student`, that student's only.
pub async fn gradebook_tallies(
    pool: &SqlitePool,
    assignment_id: i64,
    student: Option<i64>,
    policy: Policy,
) -> ApiResult<Vec<Tally>> {
    let mut rows = match (policy, student) {
        (Policy::Best, None) => {
            sqlx::query_file_as!(
                Tally,
                "src/lab/grading/sql/gradebook_best_all.sql",
                assignment_id
            )
            .fetch_all(pool)
            .await?
        }
        (Policy::Best, Some(s)) => {
            sqlx::query_file_as!(
                Tally,
                "src/lab/grading/sql/gradebook_best_student.sql",
                assignment_id,
                s
            )
            .fetch_all(pool)
            .await?
        }
        (Policy::Last, None) => {
            sqlx::query_file_as!(
                Tally,
                "src/lab/grading/sql/gradebook_last_all.sql",
                assignment_id
            )
            .fetch_all(pool)
            .await?
        }
        (Policy::Last, Some(s)) => {
            sqlx::query_file_as!(
                Tally,
                "src/lab/grading/sql/gradebook_last_student.sql",
                assignment_id,
                s
            )
            .fetch_all(pool)
            .await?
        }
    };
    // No graded attempt: nothing counts (the row's other columns are any attempt's).
    for r in rows.iter_mut().filter(|r| r.total.is_none()) {
        (r.number, r.job_id, r.version, r.graded_at) = (None, None, None, None);
    }
    Ok(rows)
}

/// The statement of `gradebook_tallies` (?1 assignment, ?2 student). The attempts
/// carry their current grade's total, version and time, so both passes read the
/// covering index `attempts_gradebook` and no grade row. SQLite takes a grouped
/// query's bare columns from the row that gives its one `MIN` or `MAX`
/// (sqlite.org/lang_select.html, "bare columns in an aggregate query").
pub fn gradebook_sql(one_student: bool, policy: Policy) -> String {
    match (policy, one_student) {
        // The highest total; on a tie the earlier attempt (the lowest number).
        (Policy::Best, false) => include_str!("sql/gradebook_best_all.sql"),
        (Policy::Best, true) => include_str!("sql/gradebook_best_student.sql"),
        // The graded attempt with the highest number.
        (Policy::Last, false) => include_str!("sql/gradebook_last_all.sql"),
        (Policy::Last, true) => include_str!("sql/gradebook_last_student.sql"),
    }
    .to_string()
}

/// The statement of `students`.
pub const STUDENTS_SQL: &str = include_str!("sql/students.sql");

/// The students of a course (id, name), by name.
pub async fn students(pool: &SqlitePool, course_id: i64) -> ApiResult<Vec<(i64, String)>> {
    let rows = sqlx::query_file!("src/lab/grading/sql/students.sql", course_id)
        .fetch_all(pool)
        .await?;
    Ok(rows.into_iter().map(|r| (r.id, r.name)).collect())
}

/// The statement of `courses_of`.
pub const COURSES_OF_SQL: &str = include_str!("sql/courses_of.sql");

/// The courses a student is in (ids).
pub async fn courses_of(pool: &SqlitePool, student_id: i64) -> ApiResult<Vec<(i64, i64)>> {
    let rows = sqlx::query_file!("src/lab/grading/sql/courses_of.sql", student_id)
        .fetch_all(pool)
        .await?;
    Ok(rows.into_iter().map(|r| (r.id, r.instructor_id)).collect())
}

// The scale benchmark's semester (`cartpole-lab bench scale`): the template job's
// attempt and grade copied in bulk beside the jobs `jobs::store::copy_jobs` made.

/// The largest attempt id and the largest grade id (0 when there is none).
pub async fn max_ids(pool: &SqlitePool) -> Result<(i64, i64), sqlx::Error> {
    let a = sqlx::query_scalar!(r#"SELECT COALESCE(MAX(id), 0) AS "n!: i64" FROM attempts"#)
        .fetch_one(pool)
        .await?;
    let g = sqlx::query_scalar!(r#"SELECT COALESCE(MAX(id), 0) AS "n!: i64" FROM grades"#)
        .fetch_one(pool)
        .await?;
    Ok((a, g))
}

/// The ids the copies start after: attempts, jobs, grades.
pub struct CopyBases {
    pub attempt: i64,
    pub job: i64,
    pub grade: i64,
}

/// `m` copies of the attempt of job `template_job` and of its grade: attempt
/// `b.attempt + i` of assignment `assignment`, by the `students` users after
/// `first_student` in turn (numbers from 2: the template is attempt 1), for job
/// `b.job + i`, graded by grade `b.grade + i` (a little lower each); then the
/// grade's figures written beside each copied attempt.
pub async fn copy_attempts(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    template_job: i64,
    m: i64,
    b: &CopyBases,
    assignment: i64,
    (first_student, students): (i64, i64),
) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < ?1)
         INSERT INTO attempts (id, assignment_id, student_id, number, job_id, submitted_at, grade_id)
         SELECT ?2 + i, ?3, ?4 + (i - 1) % ?5, (i - 1) / ?5 + 2, ?6 + i, t.submitted_at, ?7 + i
         FROM n, attempts t WHERE t.job_id = ?8 ORDER BY i",
        m,
        b.attempt,
        assignment,
        first_student,
        students,
        b.job,
        b.grade,
        template_job
    )
    .execute(&mut **tx)
    .await?;
    sqlx::query!(
        "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < ?1)
         INSERT INTO grades (id, attempt_id, version, total, metrics_json, score_json, error, note, graded_at)
         SELECT ?2 + i, ?3 + i, g.version, g.total - (i % 17), g.metrics_json, g.score_json, g.error, g.note, g.graded_at
         FROM n, attempts t JOIN grades g ON g.id = t.grade_id WHERE t.job_id = ?4 ORDER BY i",
        m,
        b.grade,
        b.attempt,
        template_job
    )
    .execute(&mut **tx)
    .await?;
    // What the grading writes beside the grade (the gradebook reads the attempt).
    sqlx::query!(
        "UPDATE attempts SET total = g.total, grade_version = g.version, graded_at = g.graded_at
         FROM grades g WHERE g.id = attempts.grade_id AND attempts.id > ?1",
        b.attempt
    )
    .execute(&mut **tx)
    .await?;
    Ok(())
}
