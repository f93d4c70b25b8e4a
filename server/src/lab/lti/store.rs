//! LTI's tables (`migrations/0006_lti.sql`): every query of the registered
//! platforms and their deployments, the tool's keys, the logins in flight, what an
//! LMS's users, courses and links map to, the launch codes, the deep-linking
//! requests and the scores waiting for passback; and the rows an LMS's launch or
//! roster writes into the lab's accounts and memberships.

use super::ags::Passback;
use super::platforms::{NewPlatform, Platform};
use crate::db;
use crate::lab::error::ApiResult;
use sqlx::{SqliteExecutor, SqlitePool};

// Platforms and deployments.

/// Insert a platform, or update the URLs of the one with the same issuer and
/// client id; its id.
pub async fn upsert_platform<'e>(db: impl SqliteExecutor<'e>, p: &NewPlatform) -> ApiResult<i64> {
    let now = db::now();
    Ok(sqlx::query_scalar!(
        r#"INSERT INTO lti_platforms (issuer, client_id, auth_url, token_url, jwks_url, created_at)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6)
         ON CONFLICT (issuer, client_id) DO UPDATE SET auth_url = ?3, token_url = ?4, jwks_url = ?5
         RETURNING id AS "id!""#,
        p.issuer,
        p.client_id,
        p.auth_url,
        p.token_url,
        p.jwks_url,
        now
    )
    .fetch_one(db)
    .await?)
}

/// Add a deployment of a platform (nothing if it has it).
pub async fn add_deployment<'e>(
    db: impl SqliteExecutor<'e>,
    platform: i64,
    deployment: &str,
) -> ApiResult<()> {
    sqlx::query!(
        "INSERT OR IGNORE INTO lti_deployments (platform_id, deployment_id) VALUES (?, ?)",
        platform,
        deployment
    )
    .execute(db)
    .await?;
    Ok(())
}

/// A platform's deployment ids, in order.
pub async fn deployments(db: &SqlitePool, platform: i64) -> ApiResult<Vec<String>> {
    Ok(sqlx::query_scalar!(
        "SELECT deployment_id FROM lti_deployments WHERE platform_id = ? ORDER BY deployment_id",
        platform
    )
    .fetch_all(db)
    .await?)
}

/// The platform of a row (its deployments not read).
macro_rules! platform {
    ($r:expr) => {{
        let r = $r;
        Platform {
            id: r.id,
            issuer: r.issuer,
            client_id: r.client_id,
            auth_url: r.auth_url,
            token_url: r.token_url,
            jwks_url: r.jwks_url,
            created_at: r.created_at,
            deployment_ids: Vec::new(),
        }
    }};
}

/// A platform by id, without its deployments.
pub async fn platform(db: &SqlitePool, id: i64) -> ApiResult<Option<Platform>> {
    let row = sqlx::query!(
        r#"SELECT id AS "id!", issuer, client_id, auth_url, token_url, jwks_url, created_at
         FROM lti_platforms WHERE id = ?"#,
        id
    )
    .fetch_optional(db)
    .await?;
    Ok(row.map(|r| platform!(r)))
}

/// Every platform (at most 1000), without their deployments.
pub async fn platforms(db: &SqlitePool) -> ApiResult<Vec<Platform>> {
    let rows = sqlx::query!(
        r#"SELECT id AS "id!", issuer, client_id, auth_url, token_url, jwks_url, created_at
         FROM lti_platforms ORDER BY id LIMIT 1000"#
    )
    .fetch_all(db)
    .await?;
    Ok(rows.into_iter().map(|r| platform!(r)).collect())
}

/// The platforms (at most two) of an issuer, and of a client id when given.
pub async fn platforms_of_issuer(
    db: &SqlitePool,
    issuer: &str,
    client_id: Option<&str>,
) -> ApiResult<Vec<Platform>> {
    let rows = sqlx::query!(
        r#"SELECT id AS "id!", issuer, client_id, auth_url, token_url, jwks_url, created_at
         FROM lti_platforms WHERE issuer = ?1 AND (?2 IS NULL OR client_id = ?2) LIMIT 2"#,
        issuer,
        client_id
    )
    .fetch_all(db)
    .await?;
    Ok(rows.into_iter().map(|r| platform!(r)).collect())
}

pub async fn has_deployment(db: &SqlitePool, platform: i64, deployment: &str) -> ApiResult<bool> {
    let n = sqlx::query_scalar!(
        r#"SELECT COUNT(*) AS "n!: i64" FROM lti_deployments WHERE platform_id = ? AND deployment_id = ?"#,
        platform,
        deployment
    )
    .fetch_one(db)
    .await?;
    Ok(n > 0)
}

// The tool's keys.

pub async fn insert_key(db: &SqlitePool, kid: &str, pem: &str, jwk: &str) -> ApiResult<()> {
    let now = db::now();
    sqlx::query!(
        "INSERT INTO lti_keys (kid, private_pem, public_jwk, created_at) VALUES (?, ?, ?, ?)",
        kid,
        pem,
        jwk,
        now
    )
    .execute(db)
    .await?;
    Ok(())
}

/// The newest unretired key: (kid, private PEM, created_at).
pub async fn signing_key(db: &SqlitePool) -> ApiResult<Option<(String, String, String)>> {
    let row = sqlx::query!(
        r#"SELECT kid AS "kid!", private_pem, created_at FROM lti_keys WHERE retired_at IS NULL
         ORDER BY created_at DESC, kid LIMIT 1"#
    )
    .fetch_optional(db)
    .await?;
    Ok(row.map(|r| (r.kid, r.private_pem, r.created_at)))
}

/// The public JWKs of the keys not retired, or retired after `since` (at most 20).
pub async fn published_keys(db: &SqlitePool, since: &str) -> ApiResult<Vec<String>> {
    Ok(sqlx::query_scalar!(
        "SELECT public_jwk FROM lti_keys WHERE retired_at IS NULL OR retired_at > ?
         ORDER BY created_at DESC LIMIT 20",
        since
    )
    .fetch_all(db)
    .await?)
}

/// Retire every key but `kid`.
pub async fn retire_keys_but(db: &SqlitePool, kid: &str) -> ApiResult<()> {
    let now = db::now();
    sqlx::query!(
        "UPDATE lti_keys SET retired_at = ? WHERE retired_at IS NULL AND kid != ?",
        now,
        kid
    )
    .execute(db)
    .await?;
    Ok(())
}

// Logins in flight.

/// Forget the logins begun before `before`.
pub async fn forget_states(db: &SqlitePool, before: &str) -> ApiResult<()> {
    sqlx::query!("DELETE FROM lti_states WHERE created_at < ?", before)
        .execute(db)
        .await?;
    Ok(())
}

/// How many logins are kept.
pub async fn count_states(db: &SqlitePool) -> ApiResult<i64> {
    Ok(
        sqlx::query_scalar!(r#"SELECT COUNT(*) AS "n!: i64" FROM lti_states"#)
            .fetch_one(db)
            .await?,
    )
}

pub async fn insert_state(
    db: &SqlitePool,
    state: &str,
    nonce: &str,
    platform: i64,
) -> ApiResult<()> {
    let now = db::now();
    sqlx::query!(
        "INSERT INTO lti_states (state, nonce, platform_id, created_at) VALUES (?, ?, ?, ?)",
        state,
        nonce,
        platform,
        now
    )
    .execute(db)
    .await?;
    Ok(())
}

/// A login: (nonce, platform, created_at, used_at).
pub async fn state(
    db: &SqlitePool,
    state: &str,
) -> ApiResult<Option<(String, i64, String, Option<String>)>> {
    let row = sqlx::query!(
        "SELECT nonce, platform_id, created_at, used_at FROM lti_states WHERE state = ?",
        state
    )
    .fetch_optional(db)
    .await?;
    Ok(row.map(|r| (r.nonce, r.platform_id, r.created_at, r.used_at)))
}

/// Mark a login used; false if it already was.
pub async fn use_state(db: &SqlitePool, state: &str) -> ApiResult<bool> {
    let now = db::now();
    let n = sqlx::query!(
        "UPDATE lti_states SET used_at = ? WHERE state = ? AND used_at IS NULL",
        now,
        state
    )
    .execute(db)
    .await?
    .rows_affected();
    Ok(n > 0)
}

// LMS users, courses and links.

/// The lab account of (platform, sub): (id, role).
pub async fn account_of<'e>(
    db: impl SqliteExecutor<'e>,
    platform: i64,
    sub: &str,
) -> ApiResult<Option<(i64, String)>> {
    let row = sqlx::query!(
        r#"SELECT u.id AS "id!", u.role FROM lti_users l JOIN users u ON u.id = l.user_id
         WHERE l.platform_id = ? AND l.sub = ?"#,
        platform,
        sub
    )
    .fetch_optional(db)
    .await?;
    Ok(row.map(|r| (r.id, r.role)))
}

/// Make an account an instructor.
pub async fn make_instructor<'e>(db: impl SqliteExecutor<'e>, user: i64) -> ApiResult<()> {
    sqlx::query!("UPDATE users SET role = 'instructor' WHERE id = ?", user)
        .execute(db)
        .await?;
    Ok(())
}

/// Insert an LMS user's account; its id, or None if the name is taken.
pub async fn insert_account<'e>(
    db: impl SqliteExecutor<'e>,
    name: &str,
    role: &str,
    password_hash: &str,
) -> ApiResult<Option<i64>> {
    let now = db::now();
    let r = sqlx::query!(
        "INSERT INTO users (name, role, password_hash, created_at) VALUES (?, ?, ?, ?)",
        name,
        role,
        password_hash,
        now
    )
    .execute(db)
    .await;
    match r {
        Ok(r) => Ok(Some(r.last_insert_rowid())),
        Err(sqlx::Error::Database(e)) if e.is_unique_violation() => Ok(None),
        Err(e) => Err(e.into()),
    }
}

/// Map (platform, sub) to a lab account.
pub async fn insert_lti_user<'e>(
    db: impl SqliteExecutor<'e>,
    platform: i64,
    sub: &str,
    user: i64,
) -> ApiResult<()> {
    sqlx::query!(
        "INSERT INTO lti_users (platform_id, sub, user_id) VALUES (?, ?, ?)",
        platform,
        sub,
        user
    )
    .execute(db)
    .await?;
    Ok(())
}

/// The lab course of an LMS context.
pub async fn mapped_course(
    db: &SqlitePool,
    platform: i64,
    context: &str,
) -> ApiResult<Option<i64>> {
    Ok(sqlx::query_scalar!(
        "SELECT course_id FROM lti_contexts WHERE platform_id = ? AND context_id = ?",
        platform,
        context
    )
    .fetch_optional(db)
    .await?)
}

/// The course of an assignment.
pub async fn assignment_course(db: &SqlitePool, assignment: i64) -> ApiResult<Option<i64>> {
    Ok(
        sqlx::query_scalar!("SELECT course_id FROM assignments WHERE id = ?", assignment)
            .fetch_optional(db)
            .await?,
    )
}

/// Keep a context's roster service URL, when the launch gave one.
pub async fn update_memberships_url<'e>(
    db: impl SqliteExecutor<'e>,
    course: i64,
    url: Option<&str>,
) -> ApiResult<()> {
    sqlx::query!(
        "UPDATE lti_contexts SET memberships_url = COALESCE(?, memberships_url) WHERE course_id = ?",
        url,
        course
    )
    .execute(db)
    .await?;
    Ok(())
}

pub async fn insert_context<'e>(
    db: impl SqliteExecutor<'e>,
    platform: i64,
    context: &str,
    course: i64,
    deployment: &str,
    memberships_url: Option<&str>,
) -> ApiResult<()> {
    sqlx::query!(
        "INSERT INTO lti_contexts (platform_id, context_id, course_id, deployment_id, memberships_url)
         VALUES (?, ?, ?, ?, ?)",
        platform,
        context,
        course,
        deployment,
        memberships_url
    )
    .execute(db)
    .await?;
    Ok(())
}

/// Enrol an LMS student (with no enrolment time: they see the course's whole
/// past); true if new to the course.
pub async fn enrol<'e>(db: impl SqliteExecutor<'e>, course: i64, user: i64) -> ApiResult<bool> {
    let n = sqlx::query!(
        "INSERT OR IGNORE INTO course_members (course_id, user_id) VALUES (?, ?)",
        course,
        user
    )
    .execute(db)
    .await?
    .rows_affected();
    Ok(n > 0)
}

/// Take an LMS user (platform, sub) out of a course; how many left it.
pub async fn unenrol<'e>(
    db: impl SqliteExecutor<'e>,
    course: i64,
    platform: i64,
    sub: &str,
) -> ApiResult<u64> {
    Ok(sqlx::query!(
        "DELETE FROM course_members WHERE course_id = ? AND user_id =
           (SELECT user_id FROM lti_users WHERE platform_id = ? AND sub = ?)",
        course,
        platform,
        sub
    )
    .execute(db)
    .await?
    .rows_affected())
}

/// Insert or update a resource link.
pub async fn upsert_link<'e>(
    db: impl SqliteExecutor<'e>,
    platform: i64,
    resource_link: &str,
    course: i64,
    assignment: Option<i64>,
    lineitem_url: Option<&str>,
    lab_url: &str,
) -> ApiResult<()> {
    sqlx::query!(
        "INSERT INTO lti_links (platform_id, resource_link_id, course_id, assignment_id, lineitem_url, lab_url)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6)
         ON CONFLICT (platform_id, resource_link_id) DO UPDATE SET
           course_id = ?3, assignment_id = ?4, lineitem_url = COALESCE(?5, lineitem_url), lab_url = ?6",
        platform,
        resource_link,
        course,
        assignment,
        lineitem_url,
        lab_url
    )
    .execute(db)
    .await?;
    Ok(())
}

/// A linked course's platform and roster service URL.
pub async fn context_of_course(
    db: &SqlitePool,
    course: i64,
) -> ApiResult<Option<(i64, Option<String>)>> {
    let row = sqlx::query!(
        "SELECT platform_id, memberships_url FROM lti_contexts WHERE course_id = ?",
        course
    )
    .fetch_optional(db)
    .await?;
    Ok(row.map(|r| (r.platform_id, r.memberships_url)))
}

pub async fn mark_synced<'e>(db: impl SqliteExecutor<'e>, course: i64) -> ApiResult<()> {
    let now = db::now();
    sqlx::query!(
        "UPDATE lti_contexts SET synced_at = ? WHERE course_id = ?",
        now,
        course
    )
    .execute(db)
    .await?;
    Ok(())
}

/// The courses with a roster service not synced since `before` (at most 100).
pub async fn unsynced_courses(db: &SqlitePool, before: &str) -> ApiResult<Vec<i64>> {
    Ok(sqlx::query_scalar!(
        "SELECT course_id FROM lti_contexts WHERE memberships_url IS NOT NULL
         AND (synced_at IS NULL OR synced_at < ?) LIMIT 100",
        before
    )
    .fetch_all(db)
    .await?)
}

// Launch codes.

pub async fn forget_expired_codes(db: &SqlitePool) -> ApiResult<()> {
    let now = db::now();
    sqlx::query!("DELETE FROM lti_launch_codes WHERE expires_at < ?", now)
        .execute(db)
        .await?;
    Ok(())
}

pub async fn insert_code(
    db: &SqlitePool,
    code_sha256: &str,
    user: i64,
    expires_at: &str,
) -> ApiResult<()> {
    sqlx::query!(
        "INSERT INTO lti_launch_codes (code_sha256, user_id, expires_at) VALUES (?, ?, ?)",
        code_sha256,
        user,
        expires_at
    )
    .execute(db)
    .await?;
    Ok(())
}

/// Delete a launch code; its (user, expires_at) if it was there.
pub async fn take_code(db: &SqlitePool, code_sha256: &str) -> ApiResult<Option<(i64, String)>> {
    let row = sqlx::query!(
        r#"DELETE FROM lti_launch_codes WHERE code_sha256 = ?
         RETURNING user_id AS "user_id!: i64", expires_at AS "expires_at!: String""#,
        code_sha256
    )
    .fetch_optional(db)
    .await?;
    Ok(row.map(|r| (r.user_id, r.expires_at)))
}

// Deep-linking requests.

/// A deep-linking request kept for its answer.
pub struct DeepLink {
    pub platform_id: i64,
    pub deployment_id: String,
    pub course_id: i64,
    pub return_url: String,
    pub data: Option<String>,
    pub lab_url: String,
    pub expires_at: String,
}

pub async fn forget_expired_deep_links(db: &SqlitePool) -> ApiResult<()> {
    let now = db::now();
    sqlx::query!("DELETE FROM lti_deep_links WHERE expires_at < ?", now)
        .execute(db)
        .await?;
    Ok(())
}

pub async fn insert_deep_link(db: &SqlitePool, ticket_sha256: &str, d: &DeepLink) -> ApiResult<()> {
    sqlx::query!(
        "INSERT INTO lti_deep_links (ticket_sha256, platform_id, deployment_id, course_id, return_url, data, lab_url, expires_at)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
        ticket_sha256,
        d.platform_id,
        d.deployment_id,
        d.course_id,
        d.return_url,
        d.data,
        d.lab_url,
        d.expires_at
    )
    .execute(db)
    .await?;
    Ok(())
}

/// Delete a deep-linking request; it, if it was there.
pub async fn take_deep_link(db: &SqlitePool, ticket_sha256: &str) -> ApiResult<Option<DeepLink>> {
    Ok(sqlx::query_as!(
        DeepLink,
        r#"DELETE FROM lti_deep_links WHERE ticket_sha256 = ?
         RETURNING platform_id AS "platform_id!: i64", deployment_id AS "deployment_id!: String",
           course_id AS "course_id!: i64", return_url AS "return_url!: String",
           data AS "data?: String", lab_url AS "lab_url!: String", expires_at AS "expires_at!: String""#,
        ticket_sha256
    )
    .fetch_optional(db)
    .await?)
}

// Grade passback.

/// The LMS links of an assignment with a line item, on the platforms `student`
/// came from: (link, lab_url).
pub async fn score_links(
    db: &SqlitePool,
    assignment: i64,
    student: i64,
) -> ApiResult<Vec<(i64, String)>> {
    let rows = sqlx::query!(
        r#"SELECT l.id AS "id!", l.lab_url FROM lti_links l
         JOIN lti_users u ON u.platform_id = l.platform_id AND u.user_id = ?2
         WHERE l.assignment_id = ?1 AND l.lineitem_url IS NOT NULL"#,
        assignment,
        student
    )
    .fetch_all(db)
    .await?;
    Ok(rows.into_iter().map(|r| (r.id, r.lab_url)).collect())
}

/// Queue a student's score (out of 100) on a link, unless it is the one queued;
/// true if it changed.
pub async fn queue_score(
    db: &SqlitePool,
    link: i64,
    student: i64,
    score: f64,
    comment: &str,
) -> ApiResult<bool> {
    let now = db::now();
    let n = sqlx::query!(
        "INSERT INTO lti_scores (link_id, user_id, score_given, score_maximum, comment, timestamp, state, tries, next_try_at)
         VALUES (?1, ?2, ?3, 100, ?4, ?5, 'pending', 0, ?5)
         ON CONFLICT (link_id, user_id) DO UPDATE SET score_given = ?3, comment = ?4,
           timestamp = ?5, state = 'pending', tries = 0, next_try_at = ?5, last_error = NULL
         WHERE lti_scores.score_given != ?3 OR lti_scores.comment != ?4",
        link,
        student,
        score,
        comment,
        now
    )
    .execute(db)
    .await?
    .rows_affected();
    Ok(n > 0)
}

/// An attempt's (assignment, student).
pub async fn attempt_of(db: &SqlitePool, attempt: i64) -> ApiResult<Option<(i64, i64)>> {
    let row = sqlx::query!(
        "SELECT assignment_id, student_id FROM attempts WHERE id = ?",
        attempt
    )
    .fetch_optional(db)
    .await?;
    Ok(row.map(|r| (r.assignment_id, r.student_id)))
}

/// The linked (assignment, student) pairs: of one assignment, or all.
pub async fn linked_pairs(db: &SqlitePool, assignment: Option<i64>) -> ApiResult<Vec<(i64, i64)>> {
    let rows = sqlx::query!(
        r#"SELECT DISTINCT l.assignment_id AS "assignment_id!: i64", u.user_id FROM lti_links l
         JOIN lti_users u ON u.platform_id = l.platform_id
         JOIN course_members m ON m.course_id = l.course_id AND m.user_id = u.user_id
         WHERE l.assignment_id IS NOT NULL AND l.lineitem_url IS NOT NULL
           AND (?1 IS NULL OR l.assignment_id = ?1)"#,
        assignment
    )
    .fetch_all(db)
    .await?;
    Ok(rows
        .into_iter()
        .map(|r| (r.assignment_id, r.user_id))
        .collect())
}

/// A score due to be sent.
pub struct Due {
    pub id: i64,
    pub score_given: f64,
    pub score_maximum: f64,
    pub comment: String,
    pub timestamp: String,
    pub tries: i64,
    pub lineitem_url: String,
    pub platform_id: i64,
    pub sub: String,
}

/// The pending scores due by `now`, the longest waiting first (at most `limit`).
pub async fn due_scores(db: &SqlitePool, now: &str, limit: i64) -> ApiResult<Vec<Due>> {
    Ok(sqlx::query_as!(
        Due,
        r#"SELECT s.id AS "id!", s.score_given, s.score_maximum, s.comment, s.timestamp, s.tries,
                l.lineitem_url AS "lineitem_url!", l.platform_id, u.sub
         FROM lti_scores s JOIN lti_links l ON l.id = s.link_id
         JOIN lti_users u ON u.user_id = s.user_id AND u.platform_id = l.platform_id
         WHERE s.state = 'pending' AND s.next_try_at <= ? AND l.lineitem_url IS NOT NULL
         ORDER BY s.next_try_at LIMIT ?"#,
        now,
        limit
    )
    .fetch_all(db)
    .await?)
}

// Each update names the score's timestamp: a newer score queued while this one
// was in flight stays pending.

/// A score the LMS took.
pub async fn score_sent(
    db: &SqlitePool,
    id: i64,
    timestamp: &str,
    error: Option<&str>,
) -> ApiResult<()> {
    let now = db::now();
    sqlx::query!(
        "UPDATE lti_scores SET state = 'sent', sent_at = ?1, last_error = ?4, tries = tries + 1
         WHERE id = ?2 AND timestamp = ?3",
        now,
        id,
        timestamp,
        error
    )
    .execute(db)
    .await?;
    Ok(())
}

/// A score to try again at `next`.
pub async fn score_retry(
    db: &SqlitePool,
    id: i64,
    timestamp: &str,
    error: Option<&str>,
    next: &str,
) -> ApiResult<()> {
    sqlx::query!(
        "UPDATE lti_scores SET tries = tries + 1, next_try_at = ?1, last_error = ?4
         WHERE id = ?2 AND timestamp = ?3",
        next,
        id,
        timestamp,
        error
    )
    .execute(db)
    .await?;
    Ok(())
}

/// A score the LMS refused for good.
pub async fn score_failed(
    db: &SqlitePool,
    id: i64,
    timestamp: &str,
    error: Option<&str>,
) -> ApiResult<()> {
    let now = db::now();
    sqlx::query!(
        "UPDATE lti_scores SET state = 'failed', tries = tries + 1, next_try_at = ?1, last_error = ?4
         WHERE id = ?2 AND timestamp = ?3",
        now,
        id,
        timestamp,
        error
    )
    .execute(db)
    .await?;
    Ok(())
}

/// When the next pending score is due.
pub async fn next_due(db: &SqlitePool) -> ApiResult<Option<String>> {
    Ok(sqlx::query_scalar!(
        r#"SELECT MIN(next_try_at) AS "next?: String" FROM lti_scores WHERE state = 'pending'"#
    )
    .fetch_one(db)
    .await?)
}

/// The passback of each student's score in an assignment.
pub async fn passbacks(db: &SqlitePool, assignment: i64) -> ApiResult<Vec<Passback>> {
    Ok(sqlx::query_as!(
        Passback,
        r#"SELECT s.user_id, s.state, s.score_given AS score, s.tries, s.last_error,
                CASE WHEN s.state = 'pending' THEN s.next_try_at END AS "next_try_at?: String",
                s.sent_at
         FROM lti_scores s JOIN lti_links l ON l.id = s.link_id WHERE l.assignment_id = ?
         ORDER BY s.timestamp"#,
        assignment
    )
    .fetch_all(db)
    .await?)
}
