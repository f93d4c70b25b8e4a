//! What a verified launch creates or updates, in one transaction: the LMS user's
//! lab account (by platform and `sub`, made on first launch, never with a usable
//! password), the course its context maps to (made by the first instructor who
//! launches from it), the student's membership, and the resource link with its
//! assignment and AGS line item. Then a one-time code that the page in the LMS's
//! iframe exchanges for a session (docs/lti.md, "Inside the LMS's iframe").

use super::launch::Verified;
use super::{random_token, refused};
use crate::db;
use crate::lab::accounts::credentials::sha256_hex;
use crate::lab::accounts::Role;
use crate::lab::error::{ApiError, ApiResult};
use sqlx::{Sqlite, SqlitePool, Transaction};

/// The password hash of an LMS account: not a PHC string, so no password matches.
pub const NO_PASSWORD: &str = "!lti: signs in through its LMS";
/// How long a launch code is good for.
pub const CODE_LIFE: time::Duration = time::Duration::seconds(60);

/// What a launch leads to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Opens {
    Assignment(i64),
    Timetable,
    Course,
}

/// Where the launch lands.
#[derive(Debug, Clone)]
pub struct Landing {
    pub user_id: i64,
    pub role: Role,
    pub course_id: i64,
    pub opens: Opens,
}

impl Landing {
    /// The web UI's address (its hash route) for this landing.
    pub fn path(&self) -> String {
        let staff = self.role != Role::Student;
        match (&self.opens, staff) {
            (Opens::Assignment(a), false) => format!("/new?assignment={a}"),
            (Opens::Assignment(a), true) => format!("/gradebook?assignment={a}"),
            (Opens::Timetable, true) => "/timetable".into(),
            (Opens::Timetable, false) => "/rigs".into(),
            (Opens::Course, true) => "/assignments".into(),
            (Opens::Course, false) => "/".into(),
        }
    }
}

/// A lab user name for an LMS user: their LMS name made safe, and a short hash of
/// (issuer, sub) so that two LMS users of one name stay apart.
pub fn user_name(issuer: &str, sub: &str, display: Option<&str>, long: bool) -> String {
    let base: String = display
        .unwrap_or("")
        .chars()
        .map(|c| if c.is_whitespace() { '.' } else { c })
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
        .take(40)
        .collect();
    let base = if base.trim_matches('.').is_empty() {
        "lti".to_string()
    } else {
        base
    };
    let h = sha256_hex(&format!("{issuer}\n{sub}"));
    format!("{base}-{}", &h[..if long { 16 } else { 6 }])
}

/// The lab account of (platform, sub), made if new; an instructor role in any
/// course makes the account an instructor (never the other way).
pub async fn account(
    tx: &mut Transaction<'_, Sqlite>,
    platform: i64,
    issuer: &str,
    sub: &str,
    display: Option<&str>,
    role: Role,
) -> ApiResult<(i64, bool)> {
    let found: Option<(i64, String)> = sqlx::query_as(
        "SELECT u.id, u.role FROM lti_users l JOIN users u ON u.id = l.user_id
         WHERE l.platform_id = ? AND l.sub = ?",
    )
    .bind(platform)
    .bind(sub)
    .fetch_optional(&mut **tx)
    .await?;
    if let Some((id, have)) = found {
        if role == Role::Instructor && have == Role::Student.as_str() {
            sqlx::query("UPDATE users SET role = 'instructor' WHERE id = ?")
                .bind(id)
                .execute(&mut **tx)
                .await?;
        }
        return Ok((id, false));
    }
    let mut id = None;
    for long in [false, true] {
        let r = sqlx::query(
            "INSERT INTO users (name, role, password_hash, created_at) VALUES (?, ?, ?, ?)",
        )
        .bind(user_name(issuer, sub, display, long))
        .bind(role.as_str())
        .bind(NO_PASSWORD)
        .bind(db::now())
        .execute(&mut **tx)
        .await;
        match r {
            Ok(r) => {
                id = Some(r.last_insert_rowid());
                break;
            }
            Err(sqlx::Error::Database(e)) if e.is_unique_violation() => continue,
            Err(e) => return Err(e.into()),
        }
    }
    let id = id.ok_or_else(|| ApiError::internal("no free user name for an LMS user"))?;
    sqlx::query("INSERT INTO lti_users (platform_id, sub, user_id) VALUES (?, ?, ?)")
        .bind(platform)
        .bind(sub)
        .bind(id)
        .execute(&mut **tx)
        .await?;
    Ok((id, true))
}

/// The lab course of an LMS context, if it has one.
pub async fn mapped_course(
    db: &SqlitePool,
    platform: i64,
    context: &str,
) -> ApiResult<Option<i64>> {
    Ok(sqlx::query_scalar(
        "SELECT course_id FROM lti_contexts WHERE platform_id = ? AND context_id = ?",
    )
    .bind(platform)
    .bind(context)
    .fetch_optional(db)
    .await?)
}

/// What the launch opens, checked against the course (before anything is written).
async fn opens(db: &SqlitePool, v: &Verified, course: Option<i64>) -> ApiResult<Opens> {
    if v.token.custom("lab_page").as_deref() == Some("timetable") {
        return Ok(Opens::Timetable);
    }
    let Some(a) = v.token.custom("assignment_id") else {
        return Ok(Opens::Course);
    };
    let id: i64 = a.parse().map_err(|_| {
        refused(
            "custom.assignment_id",
            format!("`{a}` is not an assignment id"),
        )
    })?;
    let in_course: Option<i64> =
        sqlx::query_scalar("SELECT course_id FROM assignments WHERE id = ?")
            .bind(id)
            .fetch_optional(db)
            .await?;
    match (in_course, course) {
        (Some(c), Some(mine)) if c == mine => Ok(Opens::Assignment(id)),
        _ => Err(refused(
            "custom.assignment_id",
            format!("the lab has no assignment {id} in this course"),
        )),
    }
}

/// Apply a verified launch: account, course, membership, link. `lab_url` is the
/// lab's public origin (links in scores and content items point there).
pub async fn apply(db: &SqlitePool, v: &Verified, lab_url: &str) -> ApiResult<Landing> {
    let pid = v.platform.id;
    let course = mapped_course(db, pid, &v.context.id).await?;
    if course.is_none() && v.role != Role::Instructor {
        return Err(refused(
            "context",
            "this course is not set up in the lab yet: its instructor opens the lab from the course first",
        ));
    }
    let opens = if v.deep_linking {
        Opens::Course
    } else {
        opens(db, v, course).await?
    };
    let mut tx = db.begin().await?;
    let display = v.token.display_name();
    let (user_id, _) = account(
        &mut tx,
        pid,
        &v.platform.issuer,
        &v.sub,
        display.as_deref(),
        v.role,
    )
    .await?;
    let memberships = v
        .token
        .nrps
        .as_ref()
        .map(|n| n.context_memberships_url.clone());
    let course_id = match course {
        Some(c) => {
            sqlx::query(
                "UPDATE lti_contexts SET memberships_url = COALESCE(?, memberships_url) WHERE course_id = ?",
            )
            .bind(&memberships)
            .bind(c)
            .execute(&mut *tx)
            .await?;
            c
        }
        None => {
            let ctx = &v.context;
            let name: String = ctx
                .title
                .clone()
                .or_else(|| ctx.label.clone())
                .unwrap_or_else(|| format!("LMS course {}", ctx.id))
                .chars()
                .filter(|c| !c.is_control())
                .take(200)
                .collect();
            let name = if name.trim().is_empty() {
                "LMS course".to_string()
            } else {
                name
            };
            let c = sqlx::query(
                "INSERT INTO courses (name, instructor_id, created_at) VALUES (?, ?, ?)",
            )
            .bind(name.trim())
            .bind(user_id)
            .bind(db::now())
            .execute(&mut *tx)
            .await?
            .last_insert_rowid();
            sqlx::query(
                "INSERT INTO lti_contexts (platform_id, context_id, course_id, deployment_id, memberships_url)
                 VALUES (?, ?, ?, ?, ?)",
            )
            .bind(pid)
            .bind(&ctx.id)
            .bind(c)
            .bind(&v.deployment_id)
            .bind(&memberships)
            .execute(&mut *tx)
            .await?;
            c
        }
    };
    if v.role == Role::Student {
        sqlx::query("INSERT OR IGNORE INTO course_members (course_id, user_id) VALUES (?, ?)")
            .bind(course_id)
            .bind(user_id)
            .execute(&mut *tx)
            .await?;
    }
    if let Some(link) = &v.token.resource_link {
        let assignment = match opens {
            Opens::Assignment(a) => Some(a),
            _ => None,
        };
        let lineitem = v.token.ags.as_ref().and_then(|a| a.lineitem.clone());
        sqlx::query(
            "INSERT INTO lti_links (platform_id, resource_link_id, course_id, assignment_id, lineitem_url, lab_url)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6)
             ON CONFLICT (platform_id, resource_link_id) DO UPDATE SET
               course_id = ?3, assignment_id = ?4, lineitem_url = COALESCE(?5, lineitem_url), lab_url = ?6",
        )
        .bind(pid)
        .bind(&link.id)
        .bind(course_id)
        .bind(assignment)
        .bind(lineitem)
        .bind(lab_url)
        .execute(&mut *tx)
        .await?;
    }
    tx.commit().await?;
    Ok(Landing {
        user_id,
        role: if v.role == Role::Instructor {
            Role::Instructor
        } else {
            Role::Student
        },
        course_id,
        opens,
    })
}

/// A one-time code for `user_id`, good for [`CODE_LIFE`].
pub async fn issue_code(db: &SqlitePool, user_id: i64) -> ApiResult<String> {
    let code = random_token();
    let expires = db::fmt_time(time::OffsetDateTime::now_utc() + CODE_LIFE);
    sqlx::query("DELETE FROM lti_launch_codes WHERE expires_at < ?")
        .bind(db::now())
        .execute(db)
        .await?;
    sqlx::query("INSERT INTO lti_launch_codes (code_sha256, user_id, expires_at) VALUES (?, ?, ?)")
        .bind(sha256_hex(&code))
        .bind(user_id)
        .bind(expires)
        .execute(db)
        .await?;
    Ok(code)
}

/// Use a launch code: the user it was issued to, if it is good (once only).
pub async fn redeem_code(db: &SqlitePool, code: &str) -> ApiResult<i64> {
    let row: Option<(i64, String)> = sqlx::query_as(
        "DELETE FROM lti_launch_codes WHERE code_sha256 = ? RETURNING user_id, expires_at",
    )
    .bind(sha256_hex(code))
    .fetch_optional(db)
    .await?;
    match row {
        Some((uid, exp)) if exp > db::now() => Ok(uid),
        Some(_) => Err(ApiError::unauthorized(
            "the launch code expired: open the link in the LMS again",
        )
        .with_field("code")),
        None => Err(
            ApiError::unauthorized("the launch code is not valid (each is used once)")
                .with_field("code"),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn user_names_are_valid_and_apart() {
        let a = user_name("https://lms", "1", Some("Ada Lovelace"), false);
        let b = user_name("https://lms", "2", Some("Ada Lovelace"), false);
        assert!(a.starts_with("Ada.Lovelace-") && a != b, "{a} {b}");
        crate::lab::accounts::users::validate_name("n", &a).unwrap();
        let c = user_name("https://lms", "3", Some("<>李"), true);
        assert!(c.starts_with("lti-") && c.len() == 20, "{c}");
        crate::lab::accounts::users::validate_name("n", &c).unwrap();
    }
}
